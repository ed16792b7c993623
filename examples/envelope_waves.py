"""A random wave field: caustic sections at several floor depths beside caustic_map at those depths.

The focal sheets of a 2-D wave field are folded surfaces below the water. A floor at depth D cuts
them in the caustic curves: folds (the bright lines of the pattern) joined at cusps. Above the
shallowest focus there is no caustic at all; the curves are born as small cusped closed curves
(lips) and grow into the familiar network.

    python examples/envelope_waves.py          # writes docs/envelope_waves.png
"""

import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxcaustics as jc
from jaxcaustics import envelope as env
from jaxcaustics.internal import random_waves

SIZE, N, M = 1.0, 128, 192
waves = random_waves(3, count=6, max_slope=0.15, kmax=5, size=SIZE)
heights = waves.sample(N)
field = env.surface_ray_field(jc.HeightField(heights, SIZE), oversample=2)
s1 = field.foci()[0]
focus_depth = -(field.p[..., 2] + s1 * field.r[..., 2])
first = float(jnp.min(jnp.where(s1 > 0, focus_depth, jnp.inf)))
print(f"shallowest focus (first caustic) at depth {first:.3f} m")

depths = [1.3, 2.0, 3.5]
fig, axes = plt.subplots(2, len(depths), figsize=(4.3 * len(depths), 8.6))
ext = [-SIZE / 2, SIZE / 2, -SIZE / 2, SIZE / 2]
colours = {1: "tab:blue", 2: "tab:green"}
for k, depth in enumerate(depths):
    sec = env.caustic_section(field, depth)
    img = np.asarray(jc.caustic_map(heights, size=SIZE, depth=depth, resolution=M, oversample=2))
    top, bottom = axes[0, k], axes[1, k]
    for c in sec.curves:
        top.plot(c.points[:, 0], c.points[:, 1], color=colours[c.sheet], lw=0.8)
    top.plot(sec.cusps[:, 0], sec.cusps[:, 1], "r.", ms=5)
    top.set_xlim(-SIZE / 2, SIZE / 2)
    top.set_ylim(-SIZE / 2, SIZE / 2)
    top.set_aspect("equal")
    top.set_title(f"section at {depth} m: {len(sec.cusps)} cusps (red)", fontsize=10)
    bottom.imshow(img, origin="lower", extent=ext, cmap="gray", vmin=0, vmax=np.percentile(img, 99.5))
    bottom.set_title(f"caustic_map at {depth} m (max {img.max():.1f} W/m²)", fontsize=10)
    for a in (top, bottom):
        a.set_xlabel("x (m)")
    print(f"depth {depth} m: {len(sec.curves)} curve pieces, {len(sec.cusps)} cusps")
axes[0, 0].plot([], [], color="tab:blue", label="sheet 1 (nearer focus)")
axes[0, 0].plot([], [], color="tab:green", label="sheet 2")
axes[0, 0].legend(loc="upper right", fontsize=7)
for a in axes[:, 0]:
    a.set_ylabel("y (m)")
fig.suptitle(f"random waves (max slope 0.15), first caustic at {first:.2f} m", fontsize=11)
fig.tight_layout()
out = pathlib.Path(__file__).resolve().parent.parent / "docs" / "envelope_waves.png"
fig.savefig(out, dpi=70)
print(f"wrote {out}")
