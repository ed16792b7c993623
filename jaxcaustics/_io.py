"""Reading height fields and writing caustic pictures (tone mapping stated in `to_png`)."""

from __future__ import annotations

import pathlib

import numpy as np


def load_heights(path) -> np.ndarray:
    """Load an ``(N, N)`` float height array (metres) from a ``.npy`` file."""
    p = pathlib.Path(path)
    if not p.is_file():
        raise ValueError(f"heights file {str(p)!r} does not exist")
    try:
        a = np.load(p, allow_pickle=False)
    except Exception as e:  # corrupt or not an .npy
        raise ValueError(f"heights file {str(p)!r} is not a readable .npy array ({type(e).__name__})") from None
    if not isinstance(a, np.ndarray) or a.dtype.kind not in "fiu":
        raise ValueError(f"heights file {str(p)!r} must hold a numeric array")
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"heights must be a square (N, N) array, got shape {a.shape} from {str(p)!r}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"heights in {str(p)!r} contain NaN or inf")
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
