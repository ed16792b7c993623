"""The linear baseline under an oblique sun: height errors with and without its ``sun``, and of
the fits started from each.

    python examples/oblique_baseline.py [--n 64] [--elevation 62] [--azimuth 25] [--noise 0.0] [--regime weak]

A scene of random waves (floor at the regime's fraction of the overhead first focal depth:
weak 0.3) is rendered
(float64) under a sun ``--elevation`` degrees high and ``--azimuth`` degrees round from +x,
from the analytic surface on a mesh 8x finer than the ``n x n`` image. The baseline
(:func:`inverse.linear_heights`) is run with the scene's sun and with the default overhead one;
then :func:`inverse.fit_heights` (under the scene's sun, float32) is started from each. Takes
about a minute at 64^2.
"""

import argparse

import jax
import numpy as np

import inverse as inv
import jaxcaustics as jc
from inverse._regimes import REGIMES, first_focus_depth
from jaxcaustics.internal import random_waves


def sun_vector(elevation_deg: float, azimuth_deg: float):
    """Direction of travel of a sun ``elevation_deg`` above the horizon, ``azimuth_deg`` from +x
    towards +y (it travels down and away from where it stands)."""
    el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
    return (float(np.cos(el) * np.cos(az)), float(np.cos(el) * np.sin(az)), float(-np.sin(el)))


def scene(n: int, sun, regime: str = "weak", seed: int = 0):
    """``(depth, image, heights)`` of ``regime`` under ``sun`` (float64 render)."""
    with jax.enable_x64(True):
        waves = random_waves(seed, max_slope=0.05, kmax=6, resolution=8 * n, dtype=jax.numpy.float64)
        depth = REGIMES[regime] * first_focus_depth(waves)
        img = jc.render(waves, jc.Sun(sun), jc.Water(), jc.Floor(depth, n)).irradiance
        return depth, np.asarray(img, np.float64), np.asarray(waves.sample(n), np.float64)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=64)
    p.add_argument("--elevation", type=float, default=62.0)
    p.add_argument("--azimuth", type=float, default=25.0)
    p.add_argument("--noise", type=float, default=0.0)
    p.add_argument("--regime", default="weak", choices=sorted(REGIMES))
    a = p.parse_args()
    sun = sun_vector(a.elevation, a.azimuth)
    depth, clean, h = scene(a.n, sun, a.regime)
    img = clean + a.noise * clean.mean() * np.random.default_rng(1).standard_normal(clean.shape)
    noise = a.noise or None
    print(f"{a.n}^2 {a.regime} scene, depth {depth:.3f} m, sun {a.elevation:g} deg high, {a.azimuth:g} deg round "
          f"(direction {tuple(round(v, 4) for v in sun)}), contrast {np.std(clean / clean.mean()):.3f}, noise {a.noise:g}")
    starts = {"with sun": inv.linear_heights(img, size=1.0, depth=depth, sun=sun, noise=noise),
              "without sun": inv.linear_heights(img, size=1.0, depth=depth, noise=noise)}
    # compile the solver step once (a 1-step fit), so the two timings below compare like with like
    inv.fit_heights(img, size=1.0, depth=depth, sun=sun, noise=noise, max_steps=1, levels=1)
    for name, h0 in starts.items():
        r = inv.fit_heights(img, size=1.0, depth=depth, sun=sun, noise=noise, init=h0)
        print(f"linear baseline {name:11s}: heights {inv.relative_rmse(h0, h):.4f}; fit_heights from it: "
              f"heights {inv.relative_rmse(r.heights, h):.4f}, misfit {r.misfit:.4f}, {r.steps} steps, "
              f"{r.seconds:.1f} s ({r.message.split(':')[0]})")


if __name__ == "__main__":
    main()
