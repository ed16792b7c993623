"""A pencil through the water and a block under it: Watt's shadow cases (i) and (ii) together.

    python examples/pencil_shadows.py        # writes docs/pencil_shadows.png

The pool of examples/pool_walls.py (2 m, 1.2 m deep, the sun 50° from the zenith travelling
towards +x and a little +y) with a "pencil" (a cylinder 8 cm across, tilted, crossing the
surface) and a block lying under the water. The pencil casts two shadows on the floor: its dry
part's along the sun (cut out of the beams before they enter the water, then carried by the
refracted rays: case (i)) and its wet part's along the refracted rays (case (ii)); the block's
is case (ii) too. Left: calm water; the outlines drawn over it are the bodies projected in
NumPy (the dry part along the sun onto the surface, then moved by the flat refraction; the
wet part and the block along the refracted direction onto the floor). Right: the waves of
examples/pool_walls.py: the shadows move and their edges follow the refracted grazing rays.
The floor's map only (the walls are not modelled with these occluders); one grey scale (W/m²
for E0 = 1).
"""

import argparse
import itertools
import time

import equinox as eqx
import jax
import numpy as np
from pool_walls import SUN, H, S, waves

import jaxcaustics as jc
from jaxcaustics.cli import ONE_SHOT

PENCIL = ((-0.3, 0.25, -0.7), (-0.1, 0.4, 0.25), 0.04)  # start, end (m), radius (m): crosses z = 0
BLOCK = ((-0.35, -0.55, -0.95), (0.05, -0.15, -0.65))  # lo, hi (m): under the water


def outlines(ior):
    """The three shadows' outlines on the floor of calm water (NumPy, independent of the
    renderer): convex hulls of sampled body points projected along the sun or the refracted ray."""
    from scipy.spatial import ConvexHull

    s = np.asarray(SUN, float) / np.linalg.norm(SUN)
    eta, c = 1 / ior, -s[2]
    t = eta * s + (eta * c - np.sqrt(1 - eta * eta * (1 - c * c))) * np.array([0, 0, 1.0])
    shift = H * t[:2] / -t[2]

    def project(pts, d, z):
        return pts[:, :2] + ((z - pts[:, 2]) / d[2])[:, None] * d[:2]

    (p, q), r = (np.asarray(v, float) for v in PENCIL[:2]), PENCIL[2]
    a = (q - p) / np.linalg.norm(q - p)
    u = np.cross(a, [1.0, 0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    th = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    c0 = p + r * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)
    c1 = c0 + (q - p)
    w = c0 + (-c0[:, 2] / (c1[:, 2] - c0[:, 2]))[:, None] * (c1 - c0)  # the generators at z = 0
    dry = project(np.concatenate([w, c1]), s, 0.0) + shift
    wet = project(np.concatenate([c0, w]), t, -H)
    block = project(np.array(list(itertools.product(*zip(*BLOCK)))), t, -H)
    out = []
    for pts in (dry, wet, block):
        hull = pts[ConvexHull(pts).vertices]
        out.append(np.concatenate([hull, hull[:1]]))
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=64, help="mesh nodes per side")
    p.add_argument("--pixels", type=int, default=128, help="floor pixels per side")
    p.add_argument("--out", default="docs/pencil_shadows.png")
    a = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    occluders = (jc.Cylinder(*PENCIL), jc.Box(*BLOCK))
    print("levels:", [o.level for o in occluders])
    floor = jc.pool(S, H, a.pixels)[:1]  # the floor alone
    wavy = waves(a.n)
    calm = eqx.tree_at(lambda w: w.amplitude, wavy, 0 * wavy.amplitude)
    scenes = [jc.Scene(surface, jc.Sun(SUN), jc.Water(1.333), floor, occluders=occluders) for surface in (calm, wavy)]
    t = time.perf_counter()
    # one program for both scenes, compiled for a few calls (as the command line does: -O0)
    # the memory estimate covers a gradient too (about 1.3 GiB here); this forward map alone
    # takes about 0.1 GiB of XLA's temporaries
    fn = lambda scene: jc.caustic_maps(scene, memory_budget="2G")["floor"]  # noqa: E731
    run = jax.jit(fn).lower(scenes[0]).compile(compiler_options=ONE_SHOT)
    print(f"compiled in {time.perf_counter() - t:.1f} s")
    panels = []
    for title, scene in zip(("calm water", "water with waves"), scenes):
        t = time.perf_counter()
        img = np.asarray(run(scene))
        print(f"{title}: {time.perf_counter() - t:.2f} s, power on the floor "
              f"{img.sum() * (S / a.pixels) ** 2:.6f} W")
        panels.append((title, img))
    vmax = max(np.percentile(img, 99.5) for _, img in panels)
    lines = outlines(1.333)
    fig, axes = plt.subplots(1, 2, figsize=(10, 5.3))
    ext = (-S / 2, S / 2, -S / 2, S / 2)
    for ax, (title, img) in zip(axes, panels):
        ax.imshow(img, origin="lower", cmap="gray", vmin=0, vmax=vmax, extent=ext)
        for line, colour in zip(lines, ("tab:orange", "tab:cyan", "tab:green")):
            ax.plot(line[:, 0], line[:, 1], color=colour, lw=0.6, ls="--" if title == "calm water" else ":")
        ax.set_title(title + ("" if title == "calm water" else " (outlines: calm water's)"), fontsize=9)
        ax.set_xlim(-S / 2, S / 2), ax.set_ylim(-S / 2, S / 2)  # the floor (an outline may run past it)
        ax.set_xticks([]), ax.set_yticks([])
    fig.suptitle("a pencil through the surface and a block under it: floor map (orange: the pencil's dry part "
                 "along the sun; cyan: its wet part; green: the block), sun 50° from zenith", fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out, dpi=100)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
