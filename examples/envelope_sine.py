"""A sine wave h = A cos(kx) under the overhead sun: its caustic sheet and the depth of the first caustic.

Each crest is a cylindrical lens. Below it the refracted rays cross on one focal sheet (the
other is at infinity: the wave does not vary along y); the sheet has a cusp under the crest,
the depth at which the caustic first appears on a floor. For small slopes that depth is
1 / ((1 - 1/n) A k^2) (the lens formula with curvature A k^2 and power (n - 1)/n); the exact
(Snell) focus of the crest ray sits at that distance below the crest, i.e. A higher, and the
relative difference, (1 - 1/n) (A k)^2, vanishes as A k -> 0.

    python examples/envelope_sine.py           # writes docs/envelope_sine.png
"""

import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxcaustics as jc
from jaxcaustics import envelope as env

N_IOR, SIZE, N = 1.333, 1.0, 128
K = 2 * np.pi * 2 / SIZE  # two wavelengths across the square
x = -SIZE / 2 + np.arange(N) * SIZE / N


def heights(amp):
    return jnp.asarray(np.broadcast_to(amp * np.cos(K * x)[None, :], (N, N)).copy())


def first_caustic_depth(amp):
    """Shallowest point of the real (s > 0) focal sheet, below the mean level z = 0 (m)."""
    field = env.surface_ray_field(jc.HeightField(heights(amp), SIZE), jc.Sun(), jc.Water(N_IOR))
    s1 = field.foci()[0][0]
    depth = -(field.p[0, :, 2] + s1 * field.r[0, :, 2])
    return float(jnp.min(jnp.where(s1 > 0, depth, jnp.inf))), field


amp = 0.15 / K  # A k = 0.15: max slope 0.15
d_first, field = first_caustic_depth(amp)
paraxial = 1 / ((1 - 1 / N_IOR) * amp * K**2)
print(f"A k = 0.15: first caustic at depth {d_first:.4f} m; paraxial {paraxial:.4f} m")

fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.6), gridspec_kw={"width_ratios": [1.6, 1]})
p, r = np.asarray(field.p[0]), np.asarray(field.r[0])
bottom = 2.5 * paraxial
for j in range(0, N, 2):  # rays down to z = -bottom
    s = (-bottom - p[j, 2]) / r[j, 2]
    ax.plot([p[j, 0], p[j, 0] + s * r[j, 0]], [p[j, 2], -bottom], color="0.7", lw=0.5)
fine = np.linspace(-SIZE / 2, SIZE / 2, 1000)
ax.plot(fine, 15 * amp * np.cos(K * fine), "k", lw=1.5, label="surface (height x15)")
# the sheet from the analytic surface on a fine 1-D grid of rays (v = y = 0)
fn = env.height_function_rays(lambda xx, yy: amp * jnp.cos(K * xx), ior=N_IOR)
q1 = np.asarray(env.ray_field_from_function(fn, jnp.asarray(fine), jnp.zeros(1)).sheets()[0][0])
ok = np.isfinite(q1[:, 0]) & (q1[:, 2] > -bottom)
ax.plot(q1[ok, 0], q1[ok, 2], ".", color="tab:orange", ms=2, label="focal sheet s1 (computed)")
ax.axhline(-paraxial, color="tab:blue", ls="--", lw=1, label=f"paraxial 1/((1-1/n)Ak²) = {paraxial:.3f} m")
ax.plot([-SIZE / 2, 0, SIZE / 2], [-d_first] * 3, "r*", ms=11, label=f"cusps: first caustic, {d_first:.3f} m")
ax.set_xlim(-SIZE / 2, SIZE / 2)
ax.set_ylim(-bottom, 0.25)
ax.set_xlabel("x (m)")
ax.set_ylabel("z (m)")
ax.set_title("h = A cos kx, A k = 0.15: refracted rays and their caustic")
ax.legend(loc="lower left", fontsize=7)

aks = np.geomspace(0.003, 0.3, 12)
rel = []
for ak in aks:
    d, _ = first_caustic_depth(ak / K)
    rel.append(abs(d * (1 - 1 / N_IOR) * (ak / K) * K**2 - 1))
bx.loglog(aks, rel, "o", label="exact (Snell) vs paraxial")
bx.loglog(aks, (1 - 1 / N_IOR) * aks**2, "k--", lw=1, label="(1 - 1/n)(A k)²")
bx.set_xlabel("A k (max slope)")
bx.set_ylabel("relative difference of the first-caustic depth")
bx.set_title("the paraxial depth is the small-slope limit")
bx.legend(fontsize=8)
fig.tight_layout()
out = pathlib.Path(__file__).resolve().parent.parent / "docs" / "envelope_sine.png"
fig.savefig(out, dpi=80)
print(f"wrote {out}")
