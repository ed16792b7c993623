"""Two interfaces: the caustics of one wavy surface as water, as a glass slab, and as water over
a glass bottom (:class:`jaxcaustics.Layer`).

    python examples/glass_slab.py          # writes docs/glass_slab.png

One surface (six waves on a 30 cm square, slopes up to 0.155), the sun overhead, Fresnel on at
every interface, maps of 256² pixels on a common grey scale (W/m² for E0 = 1):

1. water (n = 1.333), the floor 15 cm down;
2. a glass slab (n = 1.5) 2 cm thick with that wavy top face, on supports: its flat bottom face
   at z = -2 cm, the floor 15 cm below the top (13 cm of air);
3. the same slab with the floor 6.2 cm under its bottom face;
4. water 12 cm deep over a glass pool bottom 2 cm thick, 1 cm of air under the glass.

For small slopes a ray leaves the surface turned by (n0 - 1)/n_i times the slope in the medium
of index n_i below it (n0: the index right under the surface; Snell at the flat interfaces keeps
n sin θ), so the floor sees the waves through the *reduced depth* Σ t_i (n0 - 1)/n_i: 3.75 cm
for (1) and (4) (3.78), 7.17 cm for (2) (nearly twice as far towards the first foci: sharper
lines, darker cells), and 3.75 cm again for (3), chosen so. So (3) and (4) look like (1) to
first order, with their own Fresnel losses; their differences from (1) are the nonlinear
(large-angle) terms, which the script prints (relative RMS difference of the maps).

Each scene structure (number of layers) is compiled once, for this one call, at LLVM -O0 as the
command line compiles its one-shot programs (panels 2 and 3 share a program: the depths and
indices are its arguments).
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxcaustics as jc

S = 0.3  # m
K = 2 * np.pi / S
WAVES = [(6e-4, 3, 1, 0.0), (5e-4, -2, 4, 1.0), (4e-4, 5, -2, 2.0), (3e-4, 1, 6, 0.5), (3e-4, -6, -1, 4.0),
         (2e-4, 4, 5, 3.0)]  # amplitude (m), wave numbers (cycles per side), phase


def heights(n):
    t = -S / 2 + np.arange(n) * S / n
    x, y = np.meshgrid(t, t, indexing="xy")
    return sum(a * np.sin(K * (i * x + j * y) + ph) for a, i, j, ph in WAVES).astype(np.float32)


GAP = 2 * (0.15 / 4 - 0.02 / 3)  # air under the slab of panel 3: 0.5 (0.02/1.5 + GAP) = 0.15 (1 - 1/1.333)


# (title, index under the surface, floor depth (m), layers as (z_top (m), index) from the top down)
SCENES = [
    ("water, floor 15 cm down", 1.333, 0.15, ()),
    ("glass slab 2 cm, floor 13 cm below it", 1.5, 0.15, ((-0.02, 1.0),)),
    (f"glass slab 2 cm, floor {100 * GAP:.1f} cm below it", 1.5, 0.02 + GAP, ((-0.02, 1.0),)),
    ("water 12 cm over glass 2 cm, 1 cm air", 1.333, 0.15, ((-0.12, 1.5), (-0.14, 1.0))),
]
ONE_SHOT = {"xla_backend_optimization_level": 0}


def floor_map(h, ior, depth, layers):
    """The floor's map of the heights ``h`` under ``Water(ior, fresnel=True)`` and ``layers``
    (``(z_top, ior)`` pairs; all traced, so one program per number of layers)."""
    return jc.render(jc.HeightField(h, S), jc.Sun(), jc.Water(ior, fresnel=True), jc.Floor(depth, h.shape[0]),
                     layers=tuple(jc.Layer(z, n) for z, n in layers))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=256, help="surface samples and map pixels per side")
    p.add_argument("--out", default="docs/glass_slab.png")
    a = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = jnp.asarray(heights(a.n))
    mesh = jc.HeightField(h, S).mesh()
    slope = float(jnp.max(jnp.hypot(mesh.hx, mesh.hy)))
    print(f"surface: {a.n}^2 samples, max slope {slope:.3f}")
    panels, programs = [], {}
    for title, ior, depth, layers in SCENES:
        t = time.perf_counter()
        args = (h, jnp.float32(ior), jnp.float32(depth), jnp.asarray(layers, jnp.float32).reshape(-1, 2))
        if len(layers) not in programs:
            programs[len(layers)] = jax.jit(floor_map).lower(*args).compile(compiler_options=ONE_SHOT)
        res = programs[len(layers)](*args)
        img = np.asarray(jax.block_until_ready(res.irradiance))
        print(f"{title}: {time.perf_counter() - t:.1f} s (with compilation), mean {img.mean():.4f} W/m², "
              f"escaped {float(res.escaped):.1e} W")
        panels.append((title, img))
    base = panels[0][1]
    for title, img in panels[1:]:
        d = img / img.mean() - base / base.mean()
        print(f"relative RMS difference from the water's map (each over its mean): {np.sqrt(np.mean(d * d)):.4f} "
              f"({title})")
    vmax = max(np.percentile(img, 99.5) for _, img in panels)
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.4))
    for ax, (title, img) in zip(axes, panels):
        ax.imshow(img, origin="lower", cmap="gray", vmin=0, vmax=vmax, extent=(-S / 2, S / 2, -S / 2, S / 2))
        ax.set_title(f"{title}\nmean {img.mean():.3f} W/m²", fontsize=9)
        ax.set_xticks([]), ax.set_yticks([])
    fig.suptitle("one wavy surface, sun overhead, Fresnel at every interface (30 cm square): water, a glass slab, "
                 "water over a glass bottom", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    fig.savefig(a.out, dpi=90)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
