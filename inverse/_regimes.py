"""Synthetic test cases for the fits: random periodic waves, a floor placed relative to the
first focus, and an observation rendered from the analytic surface on a much finer mesh."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

import jaxcaustics as jc
from jaxcaustics.internal import random_waves

from ._photo import relative_rmse as rel_rmse  # noqa: F401  (re-exported for the benchmark and tests)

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


def case(regime: str, seed: int = 0, *, n: int = 128, mesh: int = 1024, max_slope: float = 0.05, kmax: int = 6, ior: float = 1.333):
    """``(waves, depth, image, heights)``: random waves (size 1 m), the floor depth of
    ``regime`` (``REGIMES``; wave numbers up to ``kmax`` per side), the caustic map rendered at ``n x n`` from the analytic surface
    on a ``mesh x mesh`` node grid, and the true heights on the ``n x n`` grid of docs/design.md."""
    waves = random_waves(seed, max_slope=max_slope, kmax=kmax, resolution=mesh, dtype=jnp.float64)
    depth = REGIMES[regime] * first_focus_depth(waves, ior)
    res = jc.render(waves, jc.Sun(), jc.Water(ior), jc.Floor(depth, n))
    return waves, depth, np.asarray(res.irradiance, np.float64), np.asarray(waves.sample(n), np.float64)
