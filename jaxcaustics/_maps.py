"""Caustic maps: the pipeline's stages in a row (Watt 1990's first pass, backward beam tracing).

    surface -> beams -> optics -> receivers -> raster -> maps

- surface (:mod:`jaxcaustics._surfaces`): the water surface sampled on a node grid;
- optics (:mod:`jaxcaustics._optics`): the light refracted at every node (Snell, Fresnel,
  absorption);
- receivers (:mod:`jaxcaustics._receivers`): where each node's ray meets the floor, in its
  pixels;
- beams (:mod:`jaxcaustics._beams`): the power of the beam through each specular triangle,
  ``E0 (N.L) AreaSpec`` times the transmittance;
- raster (:mod:`jaxcaustics._raster_mesh` on :mod:`jaxcaustics._raster`): each beam spread
  uniformly over its caustic triangle (intensity ``flux T / AreaCaus``), integrated exactly
  per pixel;
- maps (this module): :func:`render_core` calls them in order, with the model's checks.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from . import _budget, _checks
from ._bases import AbstractLight, AbstractReceiver, AbstractSurface
from ._beams import beam_energies, cell_corners
from ._optics import trace_rays, transmittance
from ._raster_mesh import rasterise_beams
from ._scene import Sun, Water


class RenderResult(eqx.Module):
    """Output of :func:`render`.

    - `irradiance`: ``(M, M)`` mean irradiance per floor pixel (W/m² for E0 in W/m²).
    - `incident`: flux (W) transmitted into the water by the whole surface.
    - `escaped`: flux (W) that is not on the map: light that left the floor square of a
      bounded scene, or travelled more than ``MAX_TRAVEL`` square sides horizontally (0 up to
      rounding for periodic scenes of ordinary slopes).
    """

    irradiance: jnp.ndarray
    incident: jnp.ndarray
    escaped: jnp.ndarray
    refused: jnp.ndarray | None = None  # with checks=False: bit 1 facets lit from behind, bit 2 heights reach the floor
    incomplete: jnp.ndarray | None = None  # with fast_only=True: the scene needed the paths left out


BELOW_FLOOR = "heights reach the floor (min(heights) <= -depth): raise depth or lower the heights"
BACKLIT = ("sun: the light reaches facets from behind (slopes along the sun's azimuth steeper than its "
           "elevation): self-shadowing is not modelled; raise the sun or lower the slopes")


def render_core(surface, light=None, water=None, floor=None, *, oversample: int = 1, memory_budget=None,
                checks: bool = True, fast_only: bool = False) -> RenderResult:
    """Render the caustic map of ``surface`` on ``floor``.

    **Arguments:**

    - `surface`: an :class:`~jaxcaustics._bases.AbstractSurface` (:class:`HeightField`,
      :class:`SineWaves`, :class:`GaussianBump`, :class:`Vortices`).
    - `light`: an :class:`~jaxcaustics._bases.AbstractLight`: :class:`Sun` (default overhead,
      E0 = 1) or :class:`PointLight`.
    - `water`: :class:`Water` (default ior 1.333, no Fresnel, no absorption).
    - `floor`: the receiver, a :class:`Floor` (required: depth and map resolution).
    - `oversample`: refinement factor of the specular mesh over the surface's own samples.
    - `memory_budget`: bytes (or ``"8G"``) this call may use, forward and gradient; default
      ``$JAXCAUSTICS_MEMORY_BUDGET`` or half the available memory (:mod:`jaxcaustics._budget`).
      A larger estimate raises ``ValueError`` before anything is allocated.
    - `checks`: refuse (``eqx.error_if``, raised when the program runs) facets lit from behind
      and heights that reach the floor. Such checks are host callbacks, and JAX does not keep
      programs with host callbacks in its persistent cache; with ``checks=False`` the result's
      ``refused`` flags say the same instead (bit 1, bit 2) and the caller raises (what
      :func:`render` does on values, and the command line and the fits do).
    - `fast_only`: leave the long-edge and degenerate-triangle paths out of the program (they
      are about half of its compile time) and set ``RenderResult.incomplete`` where the scene
      needed them (the map is then missing their light; without them it is exact). For a
      command that renders once: try this program, and compile the full one only if needed.

    **Returns:** a :class:`RenderResult`.

    Periodic surfaces wrap on the floor (light leaving one side enters the other). Bounded
    surfaces emit light only from their own patch, and light landing off the floor square is
    reported in ``escaped``.
    """
    light = Sun() if light is None else light
    water = Water() if water is None else water
    if floor is None:
        raise ValueError("floor is required: Floor(depth=..., resolution=...)")
    _checks.instance("surface", surface, AbstractSurface, "a jaxcaustics surface (HeightField, SineWaves, GaussianBump, ...)")
    _checks.instance("light", light, AbstractLight, "a jaxcaustics light (Sun, PointLight)")
    _checks.instance("water", water, Water, "a jaxcaustics.Water")
    _checks.instance("floor", floor, AbstractReceiver, "a jaxcaustics receiver (Floor)")
    m = floor.resolution
    count = getattr(surface, "resolution", 0) * oversample
    dt = jnp.dtype(getattr(surface, "heights", jnp.zeros((), float)).dtype)
    _budget.check(f"rendering a {count}^2 mesh onto a {m}^2 map", _budget.render_bytes(count, m, max(dt.itemsize, 4)),
                  "resolution (the map's pixels per side), the surface's samples or oversample", memory_budget)
    mesh = surface.mesh(oversample)
    # A surface that reaches the floor would be traced backwards onto it (s < 0): refused (below).
    depth = floor.depth.astype(mesh.h.dtype)
    below = jnp.min(mesh.h) <= -depth
    n = mesh.n
    # `periodic`: the mesh wraps (its cells include those across the seam); `wrap`: the floor
    # wraps. A tile of a periodic mesh is a bounded patch on a periodic floor.
    periodic = mesh.periodic
    wrap = periodic or mesh.tile

    rays = trace_rays(mesh, light, water)  # optics
    hits = floor.hits(mesh, rays.ray)  # receivers
    trans = transmittance(rays, hits.down, hits.s, water)
    nodes = floor.nodes(mesh, hits)
    e1, e2, back = beam_energies(mesh, rays.d, rays.e_perp, trans)  # beams
    if checks:
        # One check on a scalar zero added to the triangle energies, which every result and every
        # gradient depend on (the rasteriser's VJP scales with them), so it holds under
        # jit/grad/vmap. (On the arrays themselves, two checks cost 2.4 ms of a 10 ms 256^2
        # forward and 5 ms of the gradient: each is a cond that XLA cannot fuse through.)
        # A facet the light reaches from behind (N.L < 0) means self-shadowing, which this
        # model does not render (its map would go negative).
        zero = eqx.branched_error_if(jnp.zeros((), e1.dtype), below | back, jnp.where(below, 0, 1),
                                     (BELOW_FLOOR, BACKLIT))
        e1, e2 = e1 + zero, e2 + zero
    if not periodic:
        valid = (jnp.arange(n) < n - 1)
        cell_ok = valid[:, None] & valid[None, :]
        e1 = jnp.where(cell_ok, e1, 0.0)
        e2 = jnp.where(cell_ok, e2, 0.0)
    pix_area = (mesh.size / m) ** 2
    incident = (jnp.sum(e1) + jnp.sum(e2))
    # triangles with a vertex that does not reach the floor are dropped (their flux escapes)
    r00, r01, r11, r10 = cell_corners(hits.reach)
    e1 = jnp.where(r00 & r01 & r11, e1, 0.0) / pix_area  # energy in units of (W/m^2) x px^2
    e2 = jnp.where(r00 & r11 & r10, e2, 0.0) / pix_area

    img, incomplete = rasterise_beams(nodes, e1, e2, divisions=mesh.divisions, resolution=m, periodic=periodic,
                                      wrap=wrap, fast_only=fast_only)  # raster
    escaped = incident - jnp.sum(img) * pix_area
    refused = None if checks else back.astype(jnp.int32) + 2 * below.astype(jnp.int32)
    return RenderResult(img, incident, escaped, refused, incomplete)
