"""Recover two vortices from a noisy caustic image and print them against the truth.

The "photo" is rendered from a 1024² surface mesh with 2 % Gaussian noise and an unknown camera
gain and offset; the fit renders its default mesh (``inverse.vortex.fit_mesh``: 512² here, 32
nodes on the smaller core radius) inside Levenberg–Marquardt.

    python examples/vortex_fit.py [out.png]    # prints the table, writes docs/vortex_fit.png
"""

import pathlib
import sys
import time

import jax
import matplotlib.pyplot as plt
import numpy as np

import inverse
import jaxcaustics as jc

jax.config.update("jax_enable_x64", True)

SIZE, DEPTH, M = 0.3, 0.5, 64
true = inverse.vortex.VortexParams(np.array([[-0.06, -0.05], [0.055, 0.04]]), np.array([0.025, 0.03]),
                                   np.array([0.045, 0.055]))
v = jc.Vortices(true.center, true.core_radius, true.circulation, SIZE, 1024)
clean = np.asarray(jax.jit(lambda v: jc.render(v, floor=jc.Floor(DEPTH, M)).irradiance)(v))
photo = 0.8 * clean + 0.1 + 0.02 * np.random.default_rng(3).standard_normal(clean.shape)

t = time.perf_counter()
fit = inverse.fit_vortex(photo, size=SIZE, depth=DEPTH, count=2)
dt = time.perf_counter() - t
print(f"{fit.message}: {fit.steps} steps on a {fit.resolution}² mesh in {dt:.1f} s (incl. compile); "
      f"gain {fit.gain:.3f} (true 0.8), offset {fit.offset:.3f} (true 0.1), rms {fit.rms:.4f} (noise 0.02)")
print(f"{'':10s}{'true':>10s}{'initial':>10s}{'fitted':>10s}{'± s.e.':>10s}{'error':>9s}")
for i in range(2):
    rows = [("x (mm)", true.center[i, 0], fit.initial.center[i, 0], fit.center[i, 0], fit.uncertainty.center[i, 0], 1e3),
            ("y (mm)", true.center[i, 1], fit.initial.center[i, 1], fit.center[i, 1], fit.uncertainty.center[i, 1], 1e3),
            ("a (mm)", true.core_radius[i], fit.initial.core_radius[i], fit.core_radius[i],
             fit.uncertainty.core_radius[i], 1e3),
            ("Γ (cm²/s)", true.circulation[i], fit.initial.circulation[i], fit.circulation[i],
             fit.uncertainty.circulation[i], 1e4)]
    print(f"vortex {i + 1}")
    for name, tv, iv, fv, se, k in rows:
        err = f"{100 * (fv / tv - 1):+.2f} %" if name[0] in "aΓ" else f"{k * (fv - tv):+.3f}"
        print(f"  {name:10s}{k * tv:10.3f}{k * iv:10.3f}{k * fv:10.3f}{k * se:10.3f}{err:>10s}")
print("correlation of (x, y, log a, log Γ), vortex 1:\n", np.round(fit.correlation[:4, :4], 2))

fig, axes = plt.subplots(1, 3, figsize=(11, 3.8))
ext = [-SIZE / 2, SIZE / 2, -SIZE / 2, SIZE / 2]
hi = np.percentile(photo, 99.5)
for ax, img, title in zip(axes, (photo, fit.rendered, photo - fit.rendered), ("photo (2 % noise)", "fitted", "residual")):
    kw = {"vmin": -0.08, "vmax": 0.08, "cmap": "RdBu_r"} if title == "residual" else {"vmin": 0, "vmax": hi, "cmap": "gray"}
    im = ax.imshow(img, origin="lower", extent=ext, **kw)
    ax.set_title(title)
    ax.set_xlabel("x (m)")
fig.colorbar(im, ax=axes[2], fraction=0.046)
for c in fit.center:
    axes[1].plot(*c, "+", color="tab:orange")
fig.tight_layout()
default = pathlib.Path(__file__).resolve().parents[1] / "docs" / "vortex_fit.png"
out = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else default
fig.savefig(out, dpi=80)
print(f"wrote {out}")
