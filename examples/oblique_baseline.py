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
from inverse._regimes import OBLIQUE, REGIMES, case, sun_vector


def scene(n: int, sun, regime: str = "weak", seed: int = 0):
    """``(depth, image, heights)`` of ``regime`` under ``sun``: :func:`inverse._regimes.case` on
    a mesh 8x finer than the image (float64 render)."""
    with jax.enable_x64(True):
        _, depth, img, h = case(regime, seed, n=n, mesh=8 * n, sun=sun)
    return depth, img, h


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=64)
    p.add_argument("--elevation", type=float, default=OBLIQUE[0])
    p.add_argument("--azimuth", type=float, default=OBLIQUE[1])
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
