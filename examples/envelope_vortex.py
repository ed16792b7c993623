"""Watt's Fig. 5 (after Berry & Hajnal 1983): the shadow of a vortex, two concentric caustic circles.

The free surface of a vortex of circulation Gamma is a depression. A Rankine vortex (solid core
of radius a) has eta' = C r / a^4 inside and C / r^3 outside, C = Gamma^2 / (4 pi^2 g); here the
two are joined smoothly, eta'(r) = C r / (a^4 + r^4), i.e.

    eta(r) = C / (2 a^2) * (arctan(r^2 / a^2) - pi / 2),

the same core and far field. (The exact Rankine profile has a jump in curvature at r = a,
which would make one circle a crease of the map with finite brightness rather than a caustic.)
Under the overhead sun a floor point at radius r moves to R(r) = r + D (1 - 1/n) eta'(r)
(paraxially): the core spreads light out (the dark shadow), the flank where eta'' < 0 focuses
it. When D (1 - 1/n) 9 C / (16 a^4) > 1, dR/dr vanishes twice, at r1 < r2: a local maximum and
minimum of R, so the floor shows two fold circles, R(r2) < R(r1), bounding a bright ring that
is covered three times.

    python examples/envelope_vortex.py         # writes docs/envelope_vortex.png
"""

import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxcaustics as jc
from jaxcaustics import envelope as env

G, N_IOR = 9.81, 1.333
A_CORE = 0.05  # core radius a (m)
GAMMA = 0.15  # circulation (m^2/s)
C = GAMMA**2 / (4 * np.pi**2 * G)
SIZE, N, DEPTH = 0.6, 256, 2.0


def eta(x, y):
    r2 = x * x + y * y
    return C / (2 * A_CORE**2) * (jnp.arctan(r2 / A_CORE**2) - jnp.pi / 2)


strength = DEPTH * (1 - 1 / N_IOR) * 9 * C / (16 * A_CORE**4)
print(f"Gamma = {GAMMA} m²/s, a = {A_CORE} m: depth at the centre {float(-eta(0.0, 0.0)) * 1e3:.1f} mm, "
      f"focusing strength D(1-1/n)·9C/(16a⁴) = {strength:.2f} (> 1: two circles)")

# the ray field on the (bounded) square, exact slopes and curvatures from the analytic profile
t = -SIZE / 2 + np.arange(N) * SIZE / N
field = env.ray_field_from_function(env.height_function_rays(eta, ior=N_IOR), jnp.asarray(t), jnp.asarray(t))
section = env.caustic_section(field, DEPTH)
radii = sorted(float(np.median(np.hypot(*c.points.T))) for c in section.curves if len(c.points) > 50)
print(f"caustic circles on the floor at radii {[round(r, 4) for r in radii]} m; cusps: {len(section.cusps)}")

# paraxial check: the critical radii of R(r) = r + D (1 - 1/n) eta'(r)
r = np.linspace(1e-4, SIZE / 2, 200001)
big_r = r + DEPTH * (1 - 1 / N_IOR) * C * r / (A_CORE**4 + r**4)
crit = np.nonzero(np.diff(np.sign(np.diff(big_r))))[0]
print(f"paraxial fold radii: {[round(float(big_r[i]), 4) for i in crit]} m")

heights = np.asarray(eta(*np.meshgrid(jnp.asarray(t), jnp.asarray(t))))
img = np.asarray(jc.caustic_map(heights, size=SIZE, depth=DEPTH, resolution=256, periodic=False, oversample=2))

fig, (ax, bx, cx) = plt.subplots(1, 3, figsize=(14, 4.6))
rr = np.linspace(0, SIZE / 2, 400)
ax.plot(rr * 100, np.asarray(eta(jnp.asarray(rr), 0.0)) * 1e3, "k")
ax.set_xlabel("r (cm)")
ax.set_ylabel("η (mm)")
ax.set_title(f"surface: smoothed Rankine vortex, a = {A_CORE * 100:.0f} cm", fontsize=10)
ext = [-SIZE / 2, SIZE / 2, -SIZE / 2, SIZE / 2]
bx.imshow(img, origin="lower", extent=ext, cmap="gray", vmin=0, vmax=np.percentile(img, 99.5))
bx.set_title(f"caustic_map, floor at {DEPTH} m: shadow, bright ring", fontsize=10)
cx.imshow(img, origin="lower", extent=ext, cmap="gray", vmin=0, vmax=np.percentile(img, 99.5))
for c in section.curves:
    cx.plot(c.points[:, 0], c.points[:, 1], color="tab:orange", lw=1)
cx.set_xlim(-0.2, 0.2)
cx.set_ylim(-0.2, 0.2)
cx.set_title(f"computed fold circles: r = {', '.join(f'{v:.3f}' for v in radii)} m", fontsize=10)
for a in (bx, cx):
    a.set_xlabel("x (m)")
    a.set_ylabel("y (m)")
fig.tight_layout()
out = pathlib.Path(__file__).resolve().parent.parent / "docs" / "envelope_vortex.png"
fig.savefig(out, dpi=75)
print(f"wrote {out}")
