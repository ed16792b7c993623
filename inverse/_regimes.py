"""Synthetic test cases for the fits: random periodic waves, a floor placed relative to the
first focus, and an observation rendered from the analytic surface on a much finer mesh; a sun
given by its elevation and azimuth; the sRGB encoding curve and an 8-bit image through it; a
ripple field with a continuous spectrum (the uncertainty checks' scene). Shared by the
benchmark (``inverse/_bench.py``), the tests and the examples."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

import jaxcaustics as jc
from jaxcaustics.internal import random_waves

from ._linear import OVERHEAD, _k
from ._photo import relative_rmse as rel_rmse  # noqa: F401  (re-exported for the benchmark and tests)
from ._photo import srgb_decode, srgb_decode_slope, srgb_encode  # noqa: F401  (the curve; re-exported)

REGIMES = {"weak": 0.3, "moderate": 0.8, "strong": 1.6}  # floor depth / first focal depth


def first_focus_depth(waves: jc.SineWaves, ior: float = 1.333, samples: int = 512) -> float:
    """Depth (m) of the first focus under an overhead sun in the small-slope model: rays land
    at ``x + D grad h`` with ``D = depth (1 - 1/n)``, so the map folds first where
    ``1 + D lambda_min(Hess h) = 0``. Returns ``1 / ((1 - 1/n) max(-lambda_min))``."""
    a, kx, ky, ph = (np.asarray(v, np.float64) for v in (waves.amplitude, waves.kx, waves.ky, waves.phase))
    t = -waves.size / 2 + np.arange(samples) * waves.size / samples
    x, y = np.meshgrid(t, t)
    s = np.sin(kx[:, None, None] * x + ky[:, None, None] * y + ph[:, None, None])
    hxx = -np.tensordot(a * kx * kx, s, 1)
    hyy = -np.tensordot(a * ky * ky, s, 1)
    hxy = -np.tensordot(a * kx * ky, s, 1)
    lam_min = 0.5 * (hxx + hyy) - np.sqrt(0.25 * (hxx - hyy) ** 2 + hxy**2)
    return float(1.0 / ((1 - 1 / ior) * np.max(-lam_min)))


def case(regime: str, seed: int = 0, *, n: int = 128, mesh: int = 1024, max_slope: float = 0.05, kmax: int = 6, ior: float = 1.333,
         sun=OVERHEAD):
    """``(waves, depth, image, heights)``: random waves (size 1 m), the floor depth of
    ``regime`` (``REGIMES``, in units of the *overhead* first focal depth; wave numbers up to
    ``kmax`` per side), the caustic map under ``sun`` (direction of travel) rendered at ``n x n``
    from the analytic surface on a ``mesh x mesh`` node grid, and the true heights on the
    ``n x n`` grid of docs/design.md. Renders in the precision JAX is in (the benchmark and the
    examples call it under ``jax.enable_x64(True)``)."""
    waves = random_waves(seed, max_slope=max_slope, kmax=kmax, resolution=mesh, dtype=jnp.float64)
    depth = REGIMES[regime] * first_focus_depth(waves, ior)
    res = jc.render(waves, jc.Sun(sun), jc.Water(ior), jc.Floor(depth, n))
    return waves, depth, np.asarray(res.irradiance, np.float64), np.asarray(waves.sample(n), np.float64)


def sun_vector(elevation_deg: float, azimuth_deg: float):
    """Direction of travel of a sun ``elevation_deg`` above the horizon, ``azimuth_deg`` from +x
    towards +y (it travels down and away from where it stands)."""
    el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
    return (float(np.cos(el) * np.cos(az)), float(np.cos(el) * np.sin(az)), float(-np.sin(el)))


OBLIQUE = (62.0, 25.0)  # issue 15's oblique sun: 62 degrees high (28 from vertical), 25 degrees round from +x


# --- sRGB -------------------------------------------------------------------------------------


def srgb_8bit(irradiance, peak: float = 0.9) -> np.ndarray:
    """An 8-bit grey image (``uint8``, same orientation) of an irradiance map through the sRGB
    curve, exposed so that the brightest pixel is at ``peak`` of full scale in linear units."""
    e = np.asarray(irradiance, np.float64)
    return np.round(255 * srgb_encode(peak * e / e.max())).astype(np.uint8)


# --- a ripple field with a continuous spectrum --------------------------------------------------


RIPPLES = {"size": 2.0, "depth": 1.2, "ior": 1.333, "sun": (0.40, 0.22, -0.89)}  # examples/uncertainty.py's scene (sun 27 deg from vertical)


def ripple_field(n: int, size: float, depth: float, ior: float = 1.333, *, seed: int = 0, contrast: float = 0.03,
                 kmin: float = 2.5, kmax: float = 120.0) -> np.ndarray:
    """Heights (m, ``(n, n)``, mean 0) on a square of side `size`: amplitude ~ ``k^-2`` per Fourier
    mode for ``kmin <= |k| <= kmax`` (rad/m), random phases (`seed`), scaled to an RMS linear
    contrast ``D |lap h|`` of `contrast` (``D = depth (1 - 1/ior)``)."""
    rng = np.random.default_rng(seed)
    kx, ky = _k(n, size)
    k = np.hypot(kx, ky)
    sel = (k >= kmin) & (k <= kmax)
    amp = np.where(sel, np.where(sel, k, 1.0) ** -2.0, 0.0)
    h = np.fft.ifft2(amp * (rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n)))).real
    lap = np.fft.ifft2(-(k**2) * np.fft.fft2(h)).real
    h *= contrast / np.std(depth * (1 - 1 / ior) * lap)
    return h - h.mean()
