"""Built-in scenes: the default periodic wave field used by the demo, CLI and benchmark."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._surfaces import SineWaves

# The default scene: 6 waves, max slope 0.15, size 1 m, depth 1 m (caustic folds reach the
# floor). Same wave list as the independent reference tests/data/waves1.npz.
DEFAULT_WAVES = (
    (0.0005931354528476475, 6, 3, 0.9057815605287021),
    (0.0005517704885205594, 6, 4, 1.9592947975887585),
    (0.0007803213081830034, -1, 5, 5.200608776207033),
    (0.0012582303026121757, -1, -3, 3.453198983306014),
    (0.0005094425584845973, -6, -5, 4.734462493192759),
    (0.0009947183943243459, 0, 4, 2.0717654764182005),
)  # (amplitude m, ky/(2 pi), kx/(2 pi), phase) per wave, size 1
DEFAULT_SIZE = 1.0
DEFAULT_DEPTH = 1.0


def default_waves(resolution: int = 256, dtype=float) -> SineWaves:
    """The default scene as analytic :class:`SineWaves` (size 1 m)."""
    a, iy, ix, ph = (np.array(c, float) for c in zip(*DEFAULT_WAVES))
    two_pi = 2 * np.pi / DEFAULT_SIZE
    arr = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    return SineWaves(arr(a), arr(ix * two_pi), arr(iy * two_pi), arr(ph), size=DEFAULT_SIZE, resolution=resolution)


def random_waves(seed: int, count: int = 6, max_slope: float = 0.15, kmax: int = 6, size: float = 1.0, resolution: int = 256, dtype=float) -> SineWaves:
    """A random periodic sum of ``count`` waves with integer wave numbers up to ``kmax`` per
    side, amplitudes ~ 1/|k|, scaled so the maximum slope is ``max_slope``."""
    rng = np.random.default_rng(seed)
    ks = []
    while len(ks) < count:
        k = tuple(rng.integers(-kmax, kmax + 1, 2))
        if k != (0, 0) and k not in ks and (-k[0], -k[1]) not in ks:
            ks.append(k)
    ix, iy = (np.array(c, float) for c in zip(*ks))
    kx, ky = 2 * np.pi * ix / size, 2 * np.pi * iy / size
    amp = rng.uniform(0.5, 1.0, count) / np.hypot(kx, ky)
    ph = rng.uniform(0, 2 * np.pi, count)
    t = -size / 2 + np.arange(512) * size / 512
    x, y = np.meshgrid(t, t)
    c = np.cos(kx[:, None, None] * x + ky[:, None, None] * y + ph[:, None, None])
    slope = np.hypot(np.tensordot(amp * kx, c, 1), np.tensordot(amp * ky, c, 1)).max()
    amp *= max_slope / slope
    arr = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    return SineWaves(arr(amp), arr(kx), arr(ky), arr(ph), size=size, resolution=resolution)
