"""Independent reference by Mitsuba 3's particle tracer (optional extra ``mitsuba``).

The same scene as the beam tracer: a refracting water mesh under an overhead sun and a white
Lambertian floor at ``z = -depth``. Mitsuba cannot sample sun -> specular surface -> floor
from the camera, so its light tracer (``ptracer``) shoots photons from a directional-area
emitter just above the water, refracts them (Fresnel reflection or transmission chosen at
random) and connects each floor hit to a pinhole camera under the water looking straight
down: the floor is parallel to the film, so every pixel covers the same floor area, and
``E = pi * pixel`` (radiance E/pi for albedo 1). A box filter gives each photon to one pixel.

Mitsuba always applies the unpolarised Fresnel factor, so :func:`mitsuba_map` divides by the
normal-incidence transmittance ``T0 = 1 - ((n-1)/(n+1))^2``. Under an overhead sun T varies
with the slope s only by ~``-s^2 * 2.5e-4`` relative (5.6e-6 at s = 0.15), far below the
photon noise. Periodic surfaces are continued past the square by a margin wide enough that
all light reaching the floor square is traced. The water mesh has ``nodes`` vertices per
period; Mitsuba shades with the normalised barycentric blend of the analytic vertex normals.

Dr.Jit's LLVM variants need libLLVM >= 17 on the system; ``scalar_rgb`` works everywhere.
"""

from __future__ import annotations

import glob
import math
import os
import re
import shutil
import tempfile
import time

import numpy as np


def _llvm_ok() -> bool:
    """Dr.Jit's LLVM backend emits ``llvm.maximum``, which LLVM < 17 cannot lower (it aborts
    the process): use it only when ``DRJIT_LIBLLVM_PATH`` is set or a libLLVM >= 17 exists,
    and then point Dr.Jit at it."""
    if os.environ.get("DRJIT_LIBLLVM_PATH"):
        return True
    found = []
    for p in glob.glob("/usr/lib/*/libLLVM*.so*") + glob.glob("/usr/lib/llvm-*/lib/libLLVM*.so*"):
        m = re.search(r"libLLVM(?:-|\.so\.)(\d+)", os.path.basename(p))
        if m and int(m.group(1)) >= 17:
            found.append((int(m.group(1)), p))
    if found:
        os.environ["DRJIT_LIBLLVM_PATH"] = max(found)[1]
    return bool(found)


def available() -> str | None:
    """The best usable Mitsuba variant here (``llvm_ad_rgb`` with libLLVM >= 17, else
    ``scalar_rgb``, about 5x slower), or None when Mitsuba is not installed."""
    try:
        import mitsuba as mi
    except ImportError:
        return None
    if _llvm_ok() and "llvm_ad_rgb" in mi.variants():
        return "llvm_ad_rgb"
    return "scalar_rgb" if "scalar_rgb" in mi.variants() else None


def _write_grid_ply(path, xs, h, hx, hy):
    """A binary PLY mesh on the node grid ``xs x xs`` (row = y), two triangles per cell split
    along the (0,0)-(1,1) diagonal, with the given heights and analytic vertex normals."""
    k = len(xs)
    x, y = np.meshgrid(xs, xs, indexing="xy")
    pos = np.stack([x, y, h], -1).reshape(-1, 3)
    nrm = np.stack([-hx, -hy, np.ones_like(h)], -1).reshape(-1, 3)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    i = np.arange(k - 1)
    v00 = (i[:, None] * k + i[None, :]).ravel()
    v01, v10, v11 = v00 + 1, v00 + k, v00 + k + 1
    faces = np.concatenate([np.stack([v00, v01, v11], 1), np.stack([v00, v11, v10], 1)])
    vert = np.concatenate([pos, nrm], 1).astype("<f4")
    face = np.zeros(len(faces), dtype=[("n", "u1"), ("v", "<i4", 3)])
    face["n"], face["v"] = 3, faces
    head = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(vert)}\n"
        + "".join(f"property float {c}\n" for c in ("x", "y", "z", "nx", "ny", "nz"))
        + f"element face {len(face)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(head.encode("ascii"))
        f.write(vert.tobytes())
        f.write(face.tobytes())


def _rect(mi, x0, x1, y0, y1, z):
    return mi.ScalarTransform4f().translate([(x0 + x1) / 2, (y0 + y1) / 2, z]).scale([(x1 - x0) / 2, (y1 - y0) / 2, 1.0])


def mitsuba_map(surface, *, depth: float, resolution: int, spp: int, ior: float = 1.333, nodes: int = 512, seed: int = 0, variant: str | None = None):
    """Mitsuba 3 ``ptracer`` caustic map of an analytic periodic surface under an overhead sun.

    **Arguments:**

    - `surface`: a periodic analytic surface with ``evaluate(x, y) -> (h, hx, hy)`` and
      ``size`` (e.g. :class:`SineWaves`), metres.
    - `depth`: floor at ``z = -depth`` (m); `resolution`: map pixels per side.
    - `spp`: photons per pixel (``spp * resolution**2`` photons in all).
    - `nodes`: mesh nodes per period and side; `variant`: Mitsuba variant (default: best).

    **Returns:** ``(E, info)``: ``(resolution, resolution)`` mean irradiance per pixel (W/m²
    for E0 = 1, Fresnel divided out, docs/design.md orientation) and a dict with ``photons``,
    ``photons_per_pixel_at_E1`` (the Poisson noise is ``sqrt(E / that)``), ``seconds``
    (render only), ``build_seconds``, ``variant``.
    """
    variant = variant or available()
    if variant is None:
        raise ValueError("mitsuba is not installed: pip install '.[mitsuba]'")
    import mitsuba as mi

    t0 = time.perf_counter()
    mi.set_variant(variant)
    mi.set_log_level(mi.LogLevel.Error)  # no progress bar
    size, d = float(surface.size), float(depth)
    dx = size / nodes
    # Slope bound -> horizontal reach of refracted light; continue the surface that far.
    t = -size / 2 + np.arange(nodes) * dx
    _, gx, gy = (np.asarray(a, np.float64) for a in surface.evaluate(*np.meshgrid(t, t)))
    smax = float(np.max(np.hypot(gx, gy)))
    tilt = math.atan(smax) - math.asin(math.sin(math.atan(smax)) / ior)
    pad = math.ceil((d + 0.1 * size) * math.tan(tilt) / dx) + 4
    xs = -size / 2 + np.arange(-pad, nodes + pad + 1) * dx
    x, y = np.meshgrid(xs, xs, indexing="xy")
    h, hx, hy = (np.asarray(a, np.float64) for a in surface.evaluate(x, y))
    lo, hi = float(xs[0]), float(xs[-1])
    z_top = float(h.max()) + 0.01 * size
    z_cam = float(h.min()) - 0.05 * (float(h.min()) + d)
    white = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 1.0}}
    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}}
    inset = (lo + 2 * dx, hi - 2 * dx)
    tmp = tempfile.mkdtemp(prefix="jaxcaustics_mi_")
    ply = os.path.join(tmp, "water.ply")
    _write_grid_ply(ply, xs, h, hx, hy)
    spec = {
        "type": "scene",
        # Emitter just above the mesh, inset by 2 cells so every photon hits the water;
        # turned over (180 degrees about x) so it emits down.
        "sun": {
            "type": "rectangle",
            "to_world": _rect(mi, *inset, *inset, z_top) @ mi.ScalarTransform4f().scale([1.0, -1.0, -1.0]),
            "bsdf": black,
            "emitter": {"type": "directionalarea", "radiance": {"type": "rgb", "value": 1.0}},
        },
        "water": {"type": "ply", "filename": ply, "face_normals": False, "bsdf": {"type": "dielectric", "int_ior": float(ior), "ext_ior": 1.0}},
        "floor": {"type": "rectangle", "bsdf": white, "to_world": _rect(mi, 2 * lo, 2 * hi, 2 * lo, 2 * hi, -d)},
        # Pinhole under the water looking down, its field of view exactly the floor square.
        "sensor": {
            "type": "perspective",
            "fov": 2 * math.degrees(math.atan(0.5 * size / (z_cam + d))),
            "fov_axis": "x",
            "near_clip": 1e-3 * (z_cam + d),
            "far_clip": 10.0 * (z_cam + d),
            "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, z_cam], target=[0, 0, -d], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": resolution, "height": resolution, "rfilter": {"type": "box"}, "pixel_format": "rgb", "sample_border": False},
            "sampler": {"type": "independent", "sample_count": int(spp), "seed": int(seed)},
        },
        "integrator": {"type": "ptracer", "max_depth": 3, "hide_emitters": True, "samples_per_pass": max(1, min(int(spp), 2**24 // resolution**2))},
    }
    try:
        scene = mi.load_dict(spec)  # the PLY is read here
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    t1 = time.perf_counter()
    img = np.asarray(mi.render(scene, spp=int(spp), seed=int(seed)), np.float64)
    t2 = time.perf_counter()
    t0_fresnel = 1.0 - ((ior - 1.0) / (ior + 1.0)) ** 2
    e = math.pi * img.mean(-1)[::-1] / t0_fresnel  # Mitsuba's row 0 is +y
    ppp = spp * size**2 / (inset[1] - inset[0]) ** 2  # photons per pixel where E = 1
    info = {"photons": int(spp) * resolution**2, "photons_per_pixel_at_E1": ppp, "seconds": t2 - t1, "build_seconds": t1 - t0, "variant": variant, "nodes": nodes}
    return e, info
