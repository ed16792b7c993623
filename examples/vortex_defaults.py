"""fit_vortex with its defaults on 128² images from an independent reference: errors and times.

Each image is a stratified photon histogram (tests/vortex_reference.py: exact Snell from the
analytic surface, no mesh; 256 photons per pixel) of one vortex, Rankine or Lamb–Oseen, in
three scenes (a caustic at 3 D*; another size, depth, core and circulation; a small core of
10 px). ``fit_vortex`` runs with its defaults (the mesh from :func:`inverse.vortex.fit_mesh`)
and, with ``--mesh N``, also with ``resolution=N`` (e.g. ``--mesh 128``, the former default).
Each fit is run twice in the process: "first" includes tracing and compiling its solver
(shared by the fits that have the same image size, mesh and model), "again" is warm.

    python examples/vortex_defaults.py [--size 128] [--mesh 128] [--float32]
"""

import argparse
import pathlib
import sys
import time

import jax
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))  # for tests.vortex_reference

SCENES = {  # size (m), depth (m), core radius a (m), circulation Γ (m²/s), centre (m)
    "S1": (0.2, 0.5, 0.03, 0.05, (0.013, -0.021)),
    "S2": (0.3, 0.4, 0.04, 0.063, (-0.0337, 0.0219)),
    "S3": (0.25, 0.3, 0.02, 0.03, (-0.0311, 0.0173)),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128, help="image pixels per side (default 128)")
    ap.add_argument("--mesh", type=int, action="append", default=[], help="also fit with resolution=N")
    ap.add_argument("--models", default="rankine,lamb_oseen")
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--float32", action="store_true", help="fit in float32 (default: x64 on)")
    args = ap.parse_args()
    if not args.float32:
        jax.config.update("jax_enable_x64", True)
    import inverse
    from tests.vortex_reference import photon_image

    m = args.size
    print(f"{m}² images, {'float32' if args.float32 else 'float64'}, {jax.devices()[0].device_kind}")
    print(f"{'model':11s}{'scene':6s}{'mesh':>6s}{'a err':>9s}{'Γ err':>9s}{'centre':>9s}{'steps':>6s}"
          f"{'first':>8s}{'again':>8s}  result")
    for model in args.models.split(","):
        for name in args.scenes.split(","):
            size, depth, a, gam, c = SCENES[name]
            img = photon_image(model, c, a, gam, size=size, depth=depth, resolution=m, per_px=16)
            for res in [None, *args.mesh]:
                times = []
                for _ in range(2):
                    t = time.perf_counter()
                    fit = inverse.fit_vortex(img, size=size, depth=depth, model=model, resolution=res)
                    times.append(time.perf_counter() - t)
                ea = 100 * (fit.core_radius[0] / a - 1)
                eg = 100 * (fit.circulation[0] / gam - 1)
                ec = np.max(np.abs(fit.center[0] - np.array(c))) / (size / m)
                mesh = f"{fit.resolution}" + ("" if res is None else "*")
                print(f"{model:11s}{name:6s}{mesh:>6s}{ea:+8.3f}%{eg:+8.3f}%{ec:7.3f}px{fit.steps:6d}"
                      f"{times[0]:7.1f}s{times[1]:7.1f}s  {fit.message[:40]}", flush=True)
    print("mesh*: resolution given; centre: max |error| of x, y in pixels")


if __name__ == "__main__":
    main()
