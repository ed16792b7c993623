"""The one-call entry point :func:`caustic_map`."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _checks, _layers
from ._maps import BACKLIT, BELOW_FLOOR, OCCLUDER_LOW, RenderResult, caustic_maps_core, render_core
from ._scene import Floor, Scene, Sun, Water
from ._surfaces import HeightField

DEFAULT_OVERSAMPLE = 1

# one compiled program per scene structure and size (called eagerly, render_core would run op by op)
_render_jit = eqx.filter_jit(render_core)


def render(surface, light=None, water=None, floor=None, *, oversample: int = 1, memory_budget=None,
           layers=()) -> RenderResult:
    """Render the caustic map of ``surface`` on ``floor`` (see :func:`render_core` for the
    arguments and the returned :class:`RenderResult`; `layers`: flat interfaces below the
    surface, a tuple of :class:`Layer` from the top down).

    Works on any scene under ``jit``, ``grad`` and ``vmap``: edges of any length and
    degenerate triangles are processed in fixed-size chunks (no buffer can overflow).
    """
    light = Sun() if light is None else light
    water = Water() if water is None else water
    if floor is None:
        raise ValueError("floor is required: Floor(depth=..., resolution=...)")
    args = (surface, light, water, floor)
    layers = _layers.check_layers(layers, getattr(floor, "depth", None))  # here, where the depth is concrete
    extra = {"layers": layers} if layers else {}  # without layers, the call it was
    if not all(isinstance(a, jax.Array) and not isinstance(a, jax.core.Tracer)
               for a in jax.tree_util.tree_leaves((args, extra))):
        # inside a trace: a failed check raises when the program runs (EquinoxRuntimeError)
        return _render_jit(*args, oversample=oversample, memory_budget=memory_budget, **extra)
    # on values: the same checks as flags (a program without host callbacks, so JAX's
    # persistent cache keeps it), raised here as the library's ValueError
    res = _render_jit(*args, oversample=oversample, memory_budget=memory_budget, checks=False, **extra)
    raise_refused(res.refused, layers=bool(layers))
    return eqx.tree_at(lambda r: r.refused, res, None, is_leaf=lambda x: x is None)


def raise_refused(refused, layers: bool = False) -> None:
    """Raise the ``ValueError`` that the ``refused`` flags of a ``checks=False`` render stand for
    (``layers``: the render had layers, so bit 2 is the top layer's, not the floor's)."""
    flags = int(refused)
    if flags & 2:
        raise ValueError(_layers.LAYER_LOW if layers else BELOW_FLOOR)
    if flags & 1:
        raise ValueError(BACKLIT)
    if flags & 4:
        raise ValueError(OCCLUDER_LOW)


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
    memory_budget=None,
    layers=(),
):
    """Caustic map of a height field under the sun (E0 = 1 W/m² normal to the sun).

    **Arguments:**

    - `heights`: ``(N, N)`` heights in metres on the grid of docs/design.md (``heights[i, j]`` at
      ``x = -size/2 + j*size/N``, ``y = -size/2 + i*size/N``).
    - `size`: side of the square (m); `depth`: floor at ``z = -depth`` (m).
    - `resolution`: the map is ``resolution x resolution`` pixels over the same square
      (row = y, column = x).
    - `ior`: refractive index of the water; `sun`: direction of travel (z < 0);
      `fresnel`: unpolarised Fresnel transmittance; `absorption`: Beer-Lambert, 1/m.
    - `periodic`: the field tiles the plane (the map wraps) or is a bounded patch.
    - `oversample`: specular-mesh refinement (spectral interpolation when periodic).
    - `memory_budget`: bytes (or ``"8G"``) the call may use (forward and gradient); default
      ``$JAXCAUSTICS_MEMORY_BUDGET`` or half the available memory. Too large: ``ValueError``.
    - `layers`: flat interfaces between the surface and the floor, from the top down (a tuple
      of :class:`Layer`: height ``z_top`` in m, index, absorption of the medium under each);
      `ior` and `absorption` are then the medium's right under the surface (1.5: a glass slab).

    **Returns:** ``(resolution, resolution)`` mean irradiance per pixel (W/m²). A flat
    surface gives ``cos(theta)`` (times the Fresnel transmittance when on; with layers, times
    every interface's and each layer's absorption).

    Works under ``jit``/``grad``/``vmap`` on any scene (no buffer can overflow).
    """
    pieces = _pieces(heights, size, depth, resolution, ior, sun, fresnel, periodic, oversample, absorption)
    return render(*pieces, oversample=oversample, memory_budget=memory_budget, layers=layers).irradiance


def _pieces(heights, size, depth, resolution, ior, sun, fresnel, periodic, oversample, absorption):
    """The scene of :func:`caustic_map`'s arguments, checked."""
    h = _checks.array("heights", heights, square=True)  # (HeightField checks its size)
    h = jnp.asarray(h)
    if h.dtype.kind not in "f":
        h = h.astype(float)
    _checks.integer("oversample", oversample, 1)
    sc = _checks.concrete(size)
    if sc is None or sc.ndim != 0 or not np.isfinite(sc) or sc <= 0:
        raise ValueError(f"size must be a positive finite Python number, got {size!r}")
    surface = HeightField(h, float(sc), periodic=bool(periodic))
    return surface, Sun(sun), Water(ior, fresnel=fresnel, absorption=absorption), Floor(depth, resolution)


def caustic_map_result(heights, *, size, depth, resolution, ior=1.333, sun=(0.0, 0.0, -1.0), fresnel=False,
                       periodic=True, oversample=DEFAULT_OVERSAMPLE, absorption=None, memory_budget=None, checks=True,
                       fast_only=False):
    """:func:`caustic_map`'s full :class:`RenderResult` (for the command line: ``checks=False``
    returns the model checks as ``refused`` flags, ``fast_only=True`` a program without the
    long-edge and degenerate paths; see :func:`render_core`)."""
    pieces = _pieces(heights, size, depth, resolution, ior, sun, fresnel, periodic, oversample, absorption)
    return _render_jit(*pieces, oversample=oversample, memory_budget=memory_budget, checks=checks, fast_only=fast_only)


_maps_jit = eqx.filter_jit(caustic_maps_core)


def caustic_maps(scene, *, oversample: int = 1, memory_budget=None) -> dict:
    """The caustic maps of a :class:`Scene` on each of its receivers.

    **Arguments:** `scene` (:class:`Scene`: its receivers the floor and walls of
    :func:`pool`); `oversample` (specular-mesh refinement); `memory_budget` (bytes or ``"8G"``;
    see :func:`caustic_map`).

    **Returns:** ``{name: (rows, cols) mean irradiance (W/m²) on that receiver}``; ``map[i, j]``
    covers ``origin + [j, j+1]/cols u + [i, i+1]/rows v`` (:class:`Rect`). Every beam is cut
    exactly where it crosses from the floor onto a wall: with nothing escaping (no light above
    the rim), the maps' powers add up to the power entering the water.

    Works under ``jit``/``grad``/``vmap`` (compiled once per scene structure and size).
    """
    _checks.instance("scene", scene, Scene, "a jaxcaustics.Scene")
    return _maps_jit(scene, oversample=oversample, memory_budget=memory_budget)
