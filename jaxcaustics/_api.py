"""The one-call entry point :func:`caustic_map`."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._render import RenderResult, default_capacity, render_core
from ._scene import Floor, Sun, Water, concrete
from ._surfaces import HeightField, _check_oversample

_render_jit = eqx.filter_jit(render_core)

DEFAULT_OVERSAMPLE = 1


def _grow(needed, cap):
    nxt = lambda k, c: c if k <= c else int(2 ** np.ceil(np.log2(k)))  # noqa: E731
    return tuple(nxt(int(k), int(c)) for k, c in zip(needed, cap))


def _is_concrete(tree) -> bool:
    return all(concrete(a) is not None for a in jax.tree_util.tree_leaves(tree))


def render(surface, light=None, water=None, floor=None, *, oversample: int = 1, capacity=None) -> RenderResult:
    """Render the caustic map of ``surface`` on ``floor`` (see :func:`render_core` for the
    arguments and the returned :class:`RenderResult`).

    With ``capacity=None``: outside a trace the raster buffers grow until nothing overflows
    (``result.needed`` then tells the sizes to pass inside ``jit``); inside a trace the
    default sizes are used and an overflow raises at run time. With an explicit
    ``capacity`` the result is returned as is: check ``result.overflow``.
    """
    light = Sun() if light is None else light
    water = Water() if water is None else water
    if floor is None:
        raise ValueError("floor is required: Floor(depth=..., resolution=...)")
    if capacity is not None:
        return render_core(surface, light, water, floor, oversample=oversample, capacity=capacity)
    if _is_concrete((surface, light, water, floor)):
        cap = default_capacity(surface.resolution * oversample)
        res = _render_jit(surface, light, water, floor, oversample=oversample, capacity=cap)
        while bool(res.overflow):
            cap = _grow(np.asarray(res.needed), cap)
            res = _render_jit(surface, light, water, floor, oversample=oversample, capacity=cap)
        return eqx.tree_at(lambda r: r.needed, res, jnp.asarray(cap))
    res = render_core(surface, light, water, floor, oversample=oversample)
    msg = "render: a raster buffer overflowed inside jit; call render() outside jit once and pass capacity=tuple(result.needed)"
    return eqx.tree_at(lambda r: r.irradiance, res, eqx.error_if(res.irradiance, res.overflow, msg))


def caustic_map(
    heights,
    *,
    size,
    depth,
    resolution,
    ior=1.333,
    sun=(0.0, 0.0, -1.0),
    fresnel=False,
    periodic=True,
    oversample=DEFAULT_OVERSAMPLE,
    absorption=None,
):
    """Caustic map of a height field under the sun (E0 = 1 W/m² normal to the sun).

    **Arguments:**

    - `heights`: ``(N, N)`` heights in metres on the DESIGN grid (``heights[i, j]`` at
      ``x = -size/2 + j*size/N``, ``y = -size/2 + i*size/N``).
    - `size`: side of the square (m); `depth`: floor at ``z = -depth`` (m).
    - `resolution`: the map is ``resolution x resolution`` pixels over the same square
      (row = y, column = x).
    - `ior`: refractive index of the water; `sun`: direction of travel (z < 0);
      `fresnel`: unpolarised Fresnel transmittance; `absorption`: Beer-Lambert, 1/m.
    - `periodic`: the field tiles the plane (the map wraps) or is a bounded patch.
    - `oversample`: specular-mesh refinement (spectral interpolation when periodic).

    **Returns:** ``(resolution, resolution)`` mean irradiance per pixel (W/m²). A flat
    surface gives ``cos(theta)`` (times the Fresnel transmittance when on).

    Works under ``jit``/``grad``/``vmap``. Outside a trace, buffers for long edges and
    degenerate triangles grow automatically; inside one, an overflow raises at run time.
    """
    h = jnp.asarray(heights)
    if h.dtype.kind not in "f":
        h = h.astype(float)
    if h.ndim != 2 or h.shape[0] != h.shape[1]:
        raise ValueError(f"heights must be a square (N, N) array, got shape {tuple(h.shape)}")
    hc = concrete(h)
    if hc is not None and not np.all(np.isfinite(hc)):
        raise ValueError("heights must be finite (found NaN or inf)")
    _check_oversample(oversample)
    sc = concrete(size)
    if sc is None or sc.ndim != 0 or not np.isfinite(sc) or sc <= 0:
        raise ValueError(f"size must be a positive finite Python number, got {size!r}")
    surface = HeightField(h, float(sc), periodic=bool(periodic))
    floor = Floor(depth, resolution)
    water = Water(ior, fresnel=fresnel, absorption=absorption)
    light = Sun(sun)
    return render(surface, light, water, floor, oversample=oversample).irradiance
