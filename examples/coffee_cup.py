"""The coffee cup's caustic: a low sun reflected by the inside wall of a cup onto the liquid.

The wall is a mirror cylinder of radius R (``jc.CylinderWall``); the sun, 20° above the horizon,
travels +y, so the far wall (y > 0) is lit above the shadow of the near rim (self-shadowing on).
Each small triangle of the wall is a beam, reflected at its vertices and spread over its
triangle on the liquid's surface z = 0 (``jc.reflection_map``). The bright curve is the nephroid
x = R(3 sin t - sin 3t)/4, y = R(3 cos t - cos 3t)/4 (dashed), the envelope of the reflected rays'
horizontal projections, with its cusp R/2 from the axis. Light that would meet the wall a second
time is dropped (one reflection only), as is the sun's direct light on the liquid.

    python examples/coffee_cup.py          # writes docs/coffee_cup.png
"""

import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import jaxcaustics as jc

R = 0.04  # m, the cup's radius
ELEV = np.radians(20.0)  # the sun above the horizon
H = 0.8 * R * np.tan(ELEV)  # the wall above the liquid (its top's rays land 0.8 R from the wall)
M = 300  # pixels per side of the liquid's square (side 2.2 R)
SIDE = 2.2 * R

wall = jc.CylinderWall(R, 0.0, H, resolution=(600, 48))
sun = jc.Sun((0.0, np.cos(ELEV), -np.sin(ELEV)))  # E0 = 1 W/m² normal to the rays
liquid = jc.Rect("liquid", (-SIDE / 2, -SIDE / 2, 0.0), (SIDE, 0.0, 0.0), (0.0, SIDE, 0.0), (M, M))

t0 = time.perf_counter()
res = jc.reflection_render(wall, sun, liquid)
img = np.asarray(res.irradiance)
print(f"map {M}x{M} from a {wall.resolution[0]}x{wall.resolution[1]}-node wall: {time.perf_counter() - t0:.1f} s "
      f"(with compiling)")
print(f"reflected by the lit wall {float(res.reflected) * 1e6:.2f} µW, on the liquid {float(res.received) * 1e6:.2f} µW "
      f"(the rest would meet the wall again)")

pix = SIDE / M
c = -SIDE / 2 + (np.arange(M) + 0.5) * pix
j0 = M // 2 - 1  # columns M/2 - 1 and M/2 straddle the axis x = 0
axis = img[:, j0:j0 + 2].mean(1)
y_max = c[np.argmax(axis)]
print(f"brightest pixel on the axis at y = {y_max / R:.4f} R (the cusp: 0.5 R; pixel {pix / R:.4f} R)")

direct = np.sin(ELEV)  # the sun's own irradiance on the liquid, for scale
fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11.5, 5.2), gridspec_kw={"width_ratios": [1.15, 1]})
shown = np.clip(img / direct, 0, None) ** 0.5
im = ax.imshow(shown, origin="lower", extent=np.array([-1, 1, -1, 1]) * SIDE / 2 / R, cmap="inferno",
               vmax=np.percentile(shown, 99.7))
t = np.linspace(-np.pi / 2, np.pi / 2, 801)
ax.plot((3 * np.sin(t) - np.sin(3 * t)) / 4, (3 * np.cos(t) - np.cos(3 * t)) / 4, "--", color="cyan", lw=0.8,
        label="nephroid (closed form)")
a = np.linspace(0, 2 * np.pi, 400)
ax.plot(np.cos(a), np.sin(a), color="0.6", lw=1.0, label="cup wall")
ax.plot([0], [0.5], "+", color="cyan", ms=9)
ax.annotate("sun (20° up)", xy=(0.0, -0.75), xytext=(0.0, -1.02), color="w", ha="center", fontsize=8,
            arrowprops={"arrowstyle": "->", "color": "w"})
ax.set_xlabel("x / R")
ax.set_ylabel("y / R")
ax.set_title("reflected light on the liquid (√ irradiance / E0 sin e)")
ax.legend(loc="lower left", fontsize=7)
fig.colorbar(im, ax=ax, fraction=0.046)
ax2.plot(c / R, axis / direct, color="k", lw=1)
ax2.axvline(0.5, color="tab:blue", ls="--", lw=1, label="cusp y = R/2")
ax2.set_xlim(-0.1, 1.05)
ax2.set_xlabel("y / R along the axis x = 0")
ax2.set_ylabel("irradiance / E0 sin e")
ax2.set_title(f"axis profile: brightest pixel at y = {y_max / R:.3f} R")
ax2.legend(fontsize=8)
fig.tight_layout()
out = pathlib.Path(__file__).resolve().parent.parent / "docs" / "coffee_cup.png"
fig.savefig(out, dpi=90)
print(f"wrote {out}")
