"""Watt's Fig. 4: parallel light reflected inside a spherical mirror of radius R.

Every reflected ray has two foci. The nearer (s1 = R cos(theta)/2, the tangential focus) traces
the *trumpet*, the surface of revolution of a nephroid; the other (s2 = R / (2 cos(theta)),
the sagittal focus) lies on the axis: the second sheet degenerates to a line. Both meet at the
cusp, the paraxial focus R/2 from the centre.

Left: the meridional section. The map (theta, s) -> M(theta) + s r(theta) of the rays in the
plane has a critical curve s = s1(theta); its image (dots, from ``critical_curves``) is the
nephroid x = R(3 sin t - sin 3t)/4, z = -R(3 cos t - cos 3t)/4 (line), with one cusp, found
and classified, at z = -R/2. Right: the two sheets in 3-D from ``ray_field_from_function``.

    python examples/envelope_mirror.py          # writes docs/envelope_mirror.png
"""

import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxcaustics as jc
from jaxcaustics import envelope as env

R = 1.0
DOWN = jnp.array([0.0, 0.0, -1.0])


def bowl(theta, phi):
    """Point of the lower hemisphere and the reflected direction of light travelling down."""
    p = R * jnp.stack([jnp.sin(theta) * jnp.cos(phi), jnp.sin(theta) * jnp.sin(phi), -jnp.cos(theta)])
    return p, jc.reflect(DOWN, -p / R)


def meridional(theta, s):
    """Point at distance s along the reflected ray from M(theta) in the plane y = 0 (x, z)."""
    p, r = bowl(theta, 0.0)
    return (p + s * r)[jnp.array([0, 2])]


# --- the section: critical curve of (theta, s) -> plane ---------------------------------------
th = np.linspace(-1.4, 1.4, 281)
s = np.linspace(0.02, 0.95, 187) * R
ss, tt = np.meshgrid(s, th, indexing="ij")
pts = jax.vmap(meridional)(tt.ravel(), ss.ravel()).reshape(ss.shape + (2,))
d_th, d_s = jax.vmap(jax.jacfwd(meridional, argnums=(0, 1)))(tt.ravel(), ss.ravel())
jac = np.stack([d_th * (th[1] - th[0]), d_s * (s[1] - s[0])], -1).reshape(ss.shape + (2, 2))
section = env.critical_curves(np.asarray(pts), jac)
curve = np.concatenate([c.points for c in section.curves])
t = np.linspace(-np.pi / 2, np.pi / 2, 100001)
nephroid = R * np.stack([3 * np.sin(t) - np.sin(3 * t), -(3 * np.cos(t) - np.cos(3 * t))], -1) / 4
err = max(np.min(np.hypot(*(q - nephroid).T)) for q in curve)
print(f"section: {len(curve)} critical-value points, max distance to the nephroid {err / R:.1e} R")
print(f"cusps found: {section.cusps.round(6).tolist()} (expected [[0, {-R / 2}]])")

# --- the sheets in 3-D ------------------------------------------------------------------------
field = env.ray_field_from_function(bowl, jnp.linspace(1e-3, np.radians(80), 60), jnp.linspace(0, 1.5 * np.pi, 55))  # cut away a quarter
(q1, q2), (s1, s2) = field.sheets(), field.foci()
theta = np.asarray(jnp.linspace(1e-3, np.radians(80), 60))
print(f"s1 = R cos(theta)/2 to {np.max(np.abs(np.asarray(s1) - R * np.cos(theta) / 2)):.1e} m, "
      f"s2 = R/(2 cos(theta)) to {np.max(np.abs(np.asarray(s2) / (R / (2 * np.cos(theta))) - 1)):.1e} (relative)")

fig = plt.figure(figsize=(11, 5.2))
ax = fig.add_subplot(1, 2, 1)
for a in np.linspace(-1.04, 1.04, 24):  # reflected rays up to their axis focus (inside for theta < 60°)
    p, r = (np.asarray(v) for v in bowl(abs(a), 0.0 if a >= 0 else np.pi))
    end = p + (R / (2 * np.cos(a))) * r
    ax.plot([p[0], p[0], end[0]], [0.9 * R, p[2], end[2]], color="0.75", lw=0.6)
circ = np.linspace(np.pi, 2 * np.pi, 200)
ax.plot(R * np.cos(circ), R * np.sin(circ), "k", lw=2, label="mirror")
ax.plot(nephroid[:, 0], nephroid[:, 1], color="tab:blue", lw=1.2, label="nephroid (analytic)")
ax.plot(curve[::3, 0], curve[::3, 1], ".", color="tab:orange", ms=3, label="critical values (computed)")
ax.plot(section.cusps[:, 0], section.cusps[:, 1], "r*", ms=12, label="cusp (computed)")
ax.plot([0, 0], [-R / 2, -R], color="tab:green", lw=2.5, label="axis sheet")
ax.set_aspect("equal")
ax.set_xlim(-1.05 * R, 1.05 * R)
ax.set_ylim(-1.05 * R, 0.95 * R)
ax.set_xlabel("x (m)")
ax.set_ylabel("z (m)")
ax.set_title(f"meridional section: nephroid, cusp at z = {section.cusps[0, 1]:.4f} m")
ax.legend(loc="upper right", fontsize=7)

ax3 = fig.add_subplot(1, 2, 2, projection="3d")
q1 = np.asarray(q1)
ax3.plot_surface(q1[..., 0], q1[..., 1], q1[..., 2], cmap="viridis", alpha=0.85, linewidth=0, rstride=2, cstride=2)
inside = theta <= np.radians(60)  # the axis foci inside the bowl (z >= -R)
q2 = np.asarray(q2)
ax3.plot(q2[0, inside, 0], q2[0, inside, 1], q2[0, inside, 2], color="tab:green", lw=3, label="axis sheet")
ax3.scatter([0], [0], [-R / 2], color="r", s=40, label="cusp R/2")
ax3.set_xlabel("x")
ax3.set_ylabel("y")
ax3.set_zlabel("z")
ax3.set_title("trumpet sheet (s1) and axis sheet (s2)")
ax3.legend(loc="upper left", fontsize=7)
ax3.view_init(elev=28, azim=-35)
fig.tight_layout()
out = pathlib.Path(__file__).resolve().parent.parent / "docs" / "envelope_mirror.png"
fig.savefig(out, dpi=80)
print(f"wrote {out}")
