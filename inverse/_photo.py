"""Observations from files (photos, synthetic maps) and quality metrics, with scikit-image.

What the user must supply to fit a photo: the side of the imaged floor square (``size``, m) and
the floor depth below the mean water level (``depth``, m), the sun direction and the water's
refractive index; the photo must look straight down at the floor (or be rectified first) and
be cropped to the square. What the fit estimates: the image gain (exposure, sun irradiance) and,
on request, an offset (ambient light, black level), besides the heights.
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np

from jaxcaustics.internal import check_choice, check_float_dtype, check_image, check_integer, check_positive_number, load_npy

DENOISERS = ("tv", "nl-means")
RGB_WEIGHTS = np.array([0.2125, 0.7154, 0.0721])  # skimage.color.rgb2gray's luminance weights


@dataclasses.dataclass
class Observation:
    """An image ready for :func:`fit_heights`.

    - `image`: ``(M, M)`` float64, linear in irradiance, divided by its mean (valid pixels),
      docs/design.md orientation (row 0 at ``y = -size/2``).
    - `mask`: ``(M, M)`` weights from an alpha channel (1 opaque), or None.
    - `source_shape`, `source_dtype`: of the file's pixel array.
    - `quantum`: for an 8-bit file, the quantisation step of `image` (its units: 1/255 of full
      scale over the image mean) whose rounding noise, ``quantum / sqrt(12)`` per pixel, is the
      image's: the step's RMS over the pixels after the gamma decoding (which scales it by the
      curve's slope), the luminance's channel weights and a downscaling by ``f`` (means of ``f²``
      pixels: ``1/f``); 0 for other files (a 16-bit step is 256 times smaller). Pass it to
      :func:`fit_heights` (``quantum=``), which adds that noise to its noise level.
    """

    image: np.ndarray
    mask: np.ndarray | None
    source_shape: tuple
    source_dtype: str
    quantum: float = 0.0


def _read(path) -> np.ndarray:
    p = pathlib.Path(path)
    if p.suffix.lower() == ".npy":
        return load_npy(p, "observation")
    if not p.is_file():
        raise ValueError(f"observation file {str(p)!r} does not exist")
    try:
        import io as _io
        import warnings

        from skimage import io

        data = p.read_bytes()  # no file handle left open when a reader plugin gives up
        with warnings.catch_warnings():  # imageio tries its plugins in turn; some warn while failing
            warnings.simplefilter("ignore", DeprecationWarning)
            return io.imread(_io.BytesIO(data))
    except (OSError, ValueError, RuntimeError, SyntaxError, EOFError) as e:  # corrupt or unsupported file
        raise ValueError(f"observation file {str(p)!r} is not a readable image or .npy ({type(e).__name__})") from None


def srgb_encode(linear):
    """The sRGB encoding curve (IEC 61966-2-1) of linear values in [0, 1]: ``12.92 L`` up to
    ``L = 0.0031308``, ``1.055 L^(1/2.4) - 0.055`` above."""
    lo = linear <= 0.0031308
    return np.where(lo, 12.92 * linear, 1.055 * np.where(lo, 1.0, linear) ** (1 / 2.4) - 0.055)


def srgb_decode(encoded):
    """The inverse of :func:`srgb_encode` (encoded values in [0, 1] to linear ones)."""
    v = np.asarray(encoded, np.float64)
    lo = v <= 0.04045
    return np.where(lo, v / 12.92, ((np.where(lo, 0.0, v) + 0.055) / 1.055) ** 2.4)


def srgb_decode_slope(encoded):
    """``d srgb_decode / dV`` at encoded values ``V`` in [0, 1] (the rounding step's size in linear units)."""
    v = np.asarray(encoded, np.float64)
    lo = v <= 0.04045
    return np.where(lo, 1 / 12.92, 2.4 / 1.055 * ((np.where(lo, 0.0, v) + 0.055) / 1.055) ** 1.4)


def load_observation(path, *, resolution=None, max_resolution=None, crop=None, gamma=1.0, flip=None, denoise=None, denoise_weight=None):
    """Read an observed caustic image and prepare it for fitting.

    **Arguments:**

    - `path`: ``.npy`` (2-D array, docs/design.md orientation) or an image file scikit-image reads
      (PNG, TIFF, JPEG, ...): grey, RGB or RGBA; 8-bit, 16-bit or float.
    - `resolution`: resize to ``resolution x resolution`` (box means for integer factors,
      anti-aliased interpolation otherwise), at most 4 x the cropped size; default: keep the
      cropped size.
    - `max_resolution`: with ``resolution=None``, resize (as above) to ``max_resolution`` per
      side only when the cropped square is larger (``jaxcaustics fit`` passes 256: a fit's
      memory and time grow with the pixel count).
    - `crop`: ``(row, col, side)`` square to cut out, in file pixels (top-left origin); default
      the centred largest square.
    - `gamma`: the encoding to undo: an exponent (linear irradiance is ``value ** gamma``; 1 for
      raw, 16-bit or float data; 2.2 for a PNG written by ``jaxcaustics render --png``), or
      ``"srgb"``: the sRGB curve (:func:`srgb_decode`, IEC 61966-2-1), which phones and most
      cameras write into JPEG and PNG files. It is not a power law (a linear toe, then ``1.055
      L^(1/2.4) - 0.055``): a pure exponent fitted to it (``fit_heights(response="gamma")``)
      leaves the heights 4-8 % off where the decoded image fits to 0.8-0.9 % (``jaxcaustics bench
      --inverse``, sRGB rows).
    - `flip`: turn the file's top row into ``y = +size/2`` (picture convention); default True
      for picture files, False for ``.npy``.
    - `denoise`: ``"tv"`` (Chambolle) or ``"nl-means"`` (scikit-image), or None;
      `denoise_weight`: the TV weight (default 0.02) or ``h`` factor of nl-means (default 0.8).

    **Returns:** an :class:`Observation`. RGB is converted to luminance
    (``skimage.color.rgb2gray``, on linearised values); an alpha channel becomes the mask.
    """
    from skimage import color, restoration, transform, util

    if resolution is not None:
        check_integer("resolution", resolution, 16)
    if max_resolution is not None:
        check_integer("max_resolution", max_resolution, 16)
    srgb = isinstance(gamma, str)
    if srgb and gamma.lower() != "srgb":
        raise ValueError(f"gamma must be a positive number or 'srgb', got {gamma!r}")
    if not srgb and gamma != 1.0:
        check_positive_number("gamma", gamma)
    if denoise is not None:
        check_choice("denoise", denoise, DENOISERS)
    raw = _read(path)
    if not isinstance(raw, np.ndarray):
        raise ValueError(f"observation file {str(path)!r} must hold a numeric image")
    check_float_dtype(f"the image in observation file {str(path)!r}", raw.dtype)
    src_shape, src_dtype = tuple(raw.shape), str(raw.dtype)
    is_npy = pathlib.Path(path).suffix.lower() == ".npy"
    a = util.img_as_float64(raw) if raw.dtype.kind in "ub" else raw.astype(np.float64)
    alpha = None
    if a.ndim == 3 and a.shape[2] in (2, 4):  # grey + alpha, RGB + alpha
        a, alpha = a[..., :-1], a[..., -1]
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    # the rounding step of each value (8-bit files), carried through the same operations
    step = np.full(a.shape, 1 / 255 if raw.dtype == np.uint8 else 0.0)
    if srgb:
        a = np.clip(a, 0.0, 1.0)
        step, a = step * srgb_decode_slope(a), srgb_decode(a)  # the decoding curve's slope
    elif gamma != 1.0:
        step = step * gamma * np.clip(a, 0.0, None) ** (gamma - 1)  # the decoding curve's slope
        a = np.clip(a, 0.0, None) ** gamma
    if a.ndim == 3 and a.shape[2] == 3:
        a = color.rgb2gray(a)
        step = np.sqrt(step**2 @ RGB_WEIGHTS**2)  # independent channels' rounding, weighted as rgb2gray weighs them
    if a.ndim != 2:
        raise ValueError(f"observation must be a grey, RGB or RGBA image, got array shape {src_shape}")
    h, w = a.shape
    if crop is None:
        side = min(h, w)
        r0, c0 = (h - side) // 2, (w - side) // 2
    else:
        try:
            r0, c0, side = (int(v) for v in crop)
        except (TypeError, ValueError):
            raise ValueError(f"crop must be three integers (row, col, side), got {crop!r}") from None
        if side < 1 or r0 < 0 or c0 < 0 or r0 + side > h or c0 + side > w:
            raise ValueError(f"crop {crop!r} does not fit in the {h} x {w} image")
    a = a[r0 : r0 + side, c0 : c0 + side]
    step = step[r0 : r0 + side, c0 : c0 + side]
    alpha = None if alpha is None else alpha[r0 : r0 + side, c0 : c0 + side]
    if (not is_npy) if flip is None else flip:
        a = a[::-1]
        step = step[::-1]
        alpha = None if alpha is None else alpha[::-1]
    check_image(a)  # NaN, all zero, tiny: before resizing hides it
    if resolution is None and max_resolution is not None and side > max_resolution:
        resolution = max_resolution
    if resolution is not None and resolution > 4 * side:
        raise ValueError(f"resolution must be at most 4 x the image's {side} pixels per side (upsampling adds nothing), got {resolution}")
    if resolution is not None and resolution != side:
        if side % resolution == 0:
            f = side // resolution
            a = transform.downscale_local_mean(a, (f, f))
            alpha = None if alpha is None else transform.downscale_local_mean(alpha, (f, f))
        else:
            a = transform.resize(a, (resolution, resolution), order=1, anti_aliasing=resolution < side)
            alpha = None if alpha is None else transform.resize(alpha, (resolution, resolution), order=1)
    if denoise is not None:
        scale = a.max()
        b = a / scale
        if denoise == "tv":
            b = restoration.denoise_tv_chambolle(b, weight=0.02 if denoise_weight is None else denoise_weight)
        else:
            sigma = float(np.median(np.abs(np.diff(b, axis=1)))) / (0.6745 * np.sqrt(2))  # MAD of differences
            hf = 0.8 if denoise_weight is None else denoise_weight
            b = restoration.denoise_nl_means(b, h=hf * sigma, sigma=sigma, fast_mode=True, patch_size=5, patch_distance=6)
        a = b * scale
    a = check_image(a)
    mean = a.mean() if alpha is None else (a * alpha).sum() / max(alpha.sum(), 1e-300)
    shrink = max(1.0, side / a.shape[0])  # a mean of shrink² values rounds shrink times less
    quantum = float(np.sqrt(np.mean(step**2))) / shrink / mean
    return Observation(a / mean, alpha, src_shape, src_dtype, quantum)


def image_metrics(observed, rendered, mask=None) -> dict:
    """SSIM and PSNR (``skimage.metrics``, data range of the observation) and the relative
    RMS misfit ``|rendered - observed| / |observed|`` of two same-shape images."""
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

    o = np.asarray(observed, np.float64)
    r = np.asarray(rendered, np.float64)
    if o.shape != r.shape:
        raise ValueError(f"observed and rendered must have the same shape, got {o.shape} and {r.shape}")
    rng = float(o.max() - o.min()) or 1.0
    w = np.ones_like(o) if mask is None else np.asarray(mask, np.float64)
    same = bool(np.array_equal(o, r))
    return {
        "ssim": float(structural_similarity(o, r, data_range=rng)),
        "psnr": float("inf") if same else float(peak_signal_noise_ratio(o, r, data_range=rng)),
        "rel_rmse": float(np.sqrt(np.sum(w * (r - o) ** 2) / np.sum(w * o**2))),
    }


def relative_rmse(estimate, truth) -> float:
    """Relative RMS error of heights, ``|est - truth| / |truth|``, both means removed (the
    constant offset is invisible to the image)."""
    e = np.asarray(estimate, np.float64)
    t = np.asarray(truth, np.float64)
    if e.shape != t.shape:
        raise ValueError(f"estimate and truth must have the same shape, got {e.shape} and {t.shape}")
    e, t = e - e.mean(), t - t.mean()
    return float(np.linalg.norm(e - t) / np.linalg.norm(t))
