"""The one-call entry point :func:`caustic_map`."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _checks
from ._render import RenderResult, render_core
from ._scene import Floor, Sun, Water
from ._surfaces import HeightField

DEFAULT_OVERSAMPLE = 1

# one compiled program per scene structure and size (called eagerly, render_core would run op by op)
_render_jit = eqx.filter_jit(render_core)


def _check_message(text: str) -> str:
    for line in text.splitlines():
        if "EquinoxRuntimeError: " in line:
            return line.split("EquinoxRuntimeError: ", 1)[1].strip()
    return text.strip().splitlines()[0]


def render(surface, light=None, water=None, floor=None, *, oversample: int = 1, memory_budget=None) -> RenderResult:
    """Render the caustic map of ``surface`` on ``floor`` (see :func:`render_core` for the
    arguments and the returned :class:`RenderResult`).

    Works on any scene under ``jit``, ``grad`` and ``vmap``: edges of any length and
    degenerate triangles are processed in fixed-size chunks (no buffer can overflow).
    """
    light = Sun() if light is None else light
    water = Water() if water is None else water
    if floor is None:
        raise ValueError("floor is required: Floor(depth=..., resolution=...)")
    args = (surface, light, water, floor)
    if not all(isinstance(a, jax.Array) and not isinstance(a, jax.core.Tracer) for a in jax.tree_util.tree_leaves(args)):
        # inside a trace: a failed check raises when the program runs (EquinoxRuntimeError)
        return _render_jit(*args, oversample=oversample, memory_budget=memory_budget)
    try:
        return jax.block_until_ready(_render_jit(*args, oversample=oversample, memory_budget=memory_budget))
    except eqx.EquinoxRuntimeError as e:  # called on values: the library's ValueError
        raise ValueError(_check_message(str(e))) from None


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

    **Returns:** ``(resolution, resolution)`` mean irradiance per pixel (W/m²). A flat
    surface gives ``cos(theta)`` (times the Fresnel transmittance when on).

    Works under ``jit``/``grad``/``vmap`` on any scene (no buffer can overflow).
    """
    h = _checks.array("heights", heights, square=True)  # (HeightField checks its size)
    h = jnp.asarray(h)
    if h.dtype.kind not in "f":
        h = h.astype(float)
    _checks.integer("oversample", oversample, 1)
    sc = _checks.concrete(size)
    if sc is None or sc.ndim != 0 or not np.isfinite(sc) or sc <= 0:
        raise ValueError(f"size must be a positive finite Python number, got {size!r}")
    surface = HeightField(h, float(sc), periodic=bool(periodic))
    floor = Floor(depth, resolution)
    water = Water(ior, fresnel=fresnel, absorption=absorption)
    light = Sun(sun)
    return render(surface, light, water, floor, oversample=oversample, memory_budget=memory_budget).irradiance
