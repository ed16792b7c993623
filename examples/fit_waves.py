"""Recover a wave field from its caustic image, compare with the linear baseline, write a report.

    python examples/fit_waves.py [--n 64] [--regime moderate] [--noise 0.01] [--out docs/inverse_fit.png]

The observation is rendered (float64) from analytic random waves on a mesh 8x finer than the
fit's grid; the floor sits at the regime's fraction of the first focal depth.
"""

import argparse

import jax
import numpy as np

import inverse as inv
from inverse._regimes import REGIMES, case
from inverse._report import write_report


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=64)
    p.add_argument("--regime", default="moderate", choices=sorted(REGIMES))
    p.add_argument("--noise", type=float, default=0.01)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="docs/inverse_fit.png")
    a = p.parse_args()
    with jax.enable_x64(True):
        _, depth, clean, h = case(a.regime, a.seed, n=a.n, mesh=8 * a.n)
    img = clean + a.noise * clean.mean() * np.random.default_rng(1).standard_normal(clean.shape)
    lin = inv.linear_heights(img, size=1.0, depth=depth, noise=a.noise or None)
    r = inv.fit_heights(img, size=1.0, depth=depth, noise=a.noise or None, log=print)
    print(r.message)
    print(f"depth {depth:.3f} m; linear baseline height error {inv.relative_rmse(lin, h):.4f}; "
          f"nonlinear {inv.relative_rmse(r.heights, h):.4f} in {r.seconds:.1f} s ({r.steps} steps)")
    write_report(a.out, img, r, size=1.0, truth=h)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
