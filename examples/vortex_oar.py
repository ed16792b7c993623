"""An oar stroke sheds a vortex pair; it drifts downstream and spreads, and its shadows fade.

Berry & Hajnal (1983): each vortex casts a dark disk inside a bright caustic ring on the bed.
The caustic's radius ``(4/3)(3K)^¼`` depends on ``depth Γ²`` only, so it stays put while the
core spreads, ``a(t)² = a0² + 4 ν t``; the bright ring between it and the edge ``a + K/a³`` of
the core's light shrinks, and once the critical depth ``D* ∝ a⁴`` passes the floor the fold
vanishes abruptly and a soft dark disk remains.

    python examples/vortex_oar.py     # writes docs/vortex_oar.gif and docs/vortex_oar.png
"""

import pathlib

import imageio.v3 as iio
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxcaustics as jc
from jaxcaustics.internal import tone_map

SIZE, DEPTH, M, N = 0.4, 0.5, 128, 256  # m, m, map pixels, mesh nodes per side
GAMMA = 0.05  # m²/s, each vortex (opposite senses: invisible, only Γ² matters)
A0, NU = 0.02, 2e-5  # initial core radius (m); eddy viscosity (m²/s)
DRIFT = 0.01  # m/s downstream (+x)
HALF_GAP = 0.07  # m: the pair's half separation (the oar blade's half width)
TIMES = np.linspace(0.0, 24.0, 20)  # s
WHITE = 2.5  # fixed tone-mapping white (W/m²) so the frames compare

out = pathlib.Path(__file__).resolve().parents[1] / "docs"


def scene(t):
    a = float(jc.dissipating_core_radius(A0, NU, t))
    x = -0.12 + DRIFT * t
    centers = jnp.array([[x, -HALF_GAP], [x, HALF_GAP]], jnp.float32)
    v = jc.Vortices(centers, jnp.full(2, a, jnp.float32), jnp.array([GAMMA, -GAMMA], jnp.float32), SIZE, N)
    return v, a, x


frames, info = [], []
for t in TIMES:
    v, a, x = scene(t)
    e = np.asarray(jc.render(v, floor=jc.Floor(DEPTH, M)).irradiance)
    frames.append(e)
    info.append((t, a, x, jc.rankine_shadow(a, GAMMA, DEPTH)))
    sh = info[-1][3]
    print(f"t {t:5.1f} s: a {1e3 * a:5.1f} mm, D* {float(sh.critical_depth):6.3f} m, caustic "
          f"{'r = %.1f mm' % (1e3 * float(sh.caustic_radius)) if bool(sh.has_caustic) else 'gone':>12}, max E {e.max():5.2f}")

iio.imwrite(out / "vortex_oar.gif", [tone_map(e, WHITE)[0] for e in frames], duration=200, loop=0)

picks = [0, 5, 10, 14, 19]
fig, axes = plt.subplots(1, len(picks), figsize=(3.2 * len(picks), 3.6))
ext = [-SIZE / 2, SIZE / 2, -SIZE / 2, SIZE / 2]
for ax, k in zip(axes, picks):
    t, a, x, sh = info[k]
    ax.imshow(np.clip(frames[k] / WHITE, 0, 1) ** (1 / 2.2), origin="lower", extent=ext, cmap="gray", vmin=0, vmax=1)
    for y in (-HALF_GAP, HALF_GAP):
        if bool(sh.has_caustic):
            ax.add_patch(plt.Circle((x, y), float(sh.caustic_radius), fill=False, ls="--", lw=0.8, color="tab:orange"))
        ax.add_patch(plt.Circle((x, y), float(sh.core_disk_radius), fill=False, ls=":", lw=0.8, color="tab:cyan"))
    ax.set_title(f"t = {t:.0f} s, a = {1e3 * a:.0f} mm\nD* = {float(sh.critical_depth):.2f} m (floor {DEPTH} m)", fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
fig.suptitle("Vortex pair from an oar, drifting and spreading. Paraxial Rankine shadow: dashed, the caustic "
             "(4/3)(3K)^¼; dotted, the core light's edge a + K/a³", fontsize=10)
fig.tight_layout(rect=(0, 0, 1, 0.9))
fig.savefig(out / "vortex_oar.png", dpi=80)
print(f"wrote {out / 'vortex_oar.gif'} and {out / 'vortex_oar.png'}")
