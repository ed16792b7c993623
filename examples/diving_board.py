"""Watt's Fig. 9: a diving board's shadow in a pool, without and with the water.

    python examples/diving_board.py          # writes docs/diving_board.png

The pool of examples/pool_walls.py (2 m, 1.2 m deep) with a board 0.5 m wide reaching 1.3 m
over the water from wall_x0, 0.3 m above it, the sun 50° from the zenith. Left: the pool
empty (ior 1, calm: the board's straight shadow where straight rays put it). Right: water
with waves: the shadow moves (refraction bends the sun's rays towards the normal) and its
edges curve with the refracted boundary rays, while the caustic net runs up to them. Floor
and walls unfolded as in examples/pool_walls.py; one grey scale (W/m² for E0 = 1).
"""

import argparse
import time

import equinox as eqx
import jax
import numpy as np
from pool_walls import SUN, H, S, power, unfold, waves

import jaxcaustics as jc

BOARD = jc.Box((-S / 2 - 0.2, -0.25, 0.3), (-S / 2 + 1.3, 0.25, 0.36))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=192, help="mesh nodes and floor pixels per side")
    p.add_argument("--out", default="docs/diving_board.png")
    a = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sun = jc.Sun(SUN)
    run = jax.jit(jc.caustic_maps)
    panels = []
    wavy = waves(a.n)
    calm = eqx.tree_at(lambda w: w.amplitude, wavy, 0 * wavy.amplitude)
    for title, surface, water in (("empty pool (straight rays)", calm, jc.Water(1.0)),
                                  ("water with waves", wavy, jc.Water(1.333))):
        t = time.perf_counter()
        maps = {k: np.asarray(v) for k, v in run(jc.Scene(surface, sun, water, jc.pool(S, H, a.n),
                                                          occluders=(BOARD,))).items()}
        print(f"{title}: {time.perf_counter() - t:.1f} s (with compilation), "
              f"power on floor + walls {power(maps):.6f} W")
        panels.append((title, unfold(maps)))
    vmax = max(np.nanpercentile(img, 99.5) for _, img in panels)
    fig, axes = plt.subplots(1, 2, figsize=(10, 5.2))
    for ax, (title, img) in zip(axes, panels):
        ax.imshow(img, origin="lower", cmap="gray", vmin=0, vmax=vmax)
        ax.set_title(title, fontsize=9)
        ax.set_xticks([]), ax.set_yticks([])
    fig.suptitle("a diving board's shadow (Watt 1990, Fig. 9): floor and unfolded walls, sun 50° from zenith",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(a.out, dpi=100)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
