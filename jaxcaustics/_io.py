"""Reading height fields and writing caustic pictures (tone mapping stated in `to_png`)."""

from __future__ import annotations

import pathlib

import numpy as np

from . import _checks


def load_npy(path, what: str) -> np.ndarray:
    """The array in the ``.npy`` file ``path`` (no pickles), or a ValueError that starts with
    ``"{what} file"``: missing, unreadable or corrupt, not one array, not real numbers
    (complex, object, float16: see :func:`jaxcaustics._checks.float_dtype`)."""
    p = pathlib.Path(path)
    if not p.is_file():
        raise ValueError(f"{what} file {str(p)!r} does not exist")
    try:
        a = np.load(p, allow_pickle=False)
    except Exception as e:  # corrupt, truncated, a pickle, or not an .npy at all
        raise ValueError(f"{what} file {str(p)!r} is not a readable .npy array ({type(e).__name__})") from None
    if not isinstance(a, np.ndarray):  # an .npz archive
        raise ValueError(f"{what} file {str(p)!r} must hold one numeric array")
    _checks.float_dtype(f"the array in {what} file {str(p)!r}", a.dtype)
    return a


def load_heights(path) -> np.ndarray:
    """Load an ``(N, N)`` float height array (metres) from a ``.npy`` file, as float64."""
    a = load_npy(path, "heights")
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"heights must be a square (N, N) array, got shape {a.shape} from {str(path)!r}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"heights in {str(path)!r} contain NaN or inf")
    return a.astype(np.float64)


def tone_map(irradiance, white=None):
    """8-bit grey: ``(E / white) ** (1/2.2)`` clipped to [0, 1]; ``white`` defaults to the
    99.5th percentile of E. Row 0 (y = -size/2) is put at the *bottom* of the picture."""
    e = np.asarray(irradiance, np.float64)
    white = float(np.percentile(e, 99.5)) if white is None else float(white)
    v = np.clip(e / max(white, 1e-30), 0.0, 1.0) ** (1 / 2.2)
    return (np.flipud(v) * 255 + 0.5).astype(np.uint8), white


def to_png(irradiance, path, white=None) -> float:
    """Write the map as a PNG with :func:`tone_map`; returns the white level used."""
    import imageio.v3 as iio

    img, white = tone_map(irradiance, white)
    iio.imwrite(path, img)
    return white


def check_output(path, suffix: str, flag: str) -> pathlib.Path:
    """An output path to be written later: it ends in ``suffix`` (``".npy"``, ``".png"``), its
    folder exists and it is not itself a folder. Checked before any work, so a bad path
    costs nothing and leaves nothing behind."""
    p = pathlib.Path(path)
    if p.suffix.lower() != suffix:
        raise ValueError(f"{flag} must name a {suffix} file, got {str(path)!r}")
    if p.is_dir():
        raise ValueError(f"{flag} {str(path)!r} is a folder")
    if not p.parent.is_dir():
        raise ValueError(f"{flag}: folder {str(p.parent)!r} does not exist")
    return p


def write_files(writers) -> None:
    """Write every ``(path, write)`` of ``writers`` (``write(binary_file)``) or none of them:
    each goes to a temporary file beside its path and all are renamed at the end; on an error
    the temporary files are removed and the error is raised again."""
    import contextlib
    import os

    temps = []
    try:
        for path, write in writers:
            p = pathlib.Path(path)
            tmp = p.with_name(f".{p.name}.{os.getpid()}.part")
            temps.append((tmp, p))
            with open(tmp, "xb") as f:
                write(f)
        for tmp, p in temps:
            os.replace(tmp, p)
    except BaseException:
        for tmp, _ in temps:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        raise


def png_bytes(irradiance, white=None):
    """The PNG of :func:`tone_map` as bytes, and the white level used."""
    import imageio.v3 as iio

    img, white = tone_map(irradiance, white)
    return iio.imwrite("<bytes>", img, extension=".png"), white
