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
import numpy as np

from . import _budget, _checks, _layers, _raster, _shadows, _shadows_under
from ._bases import AbstractLight, AbstractOccluder, AbstractReceiver, AbstractSurface
from ._beams import beam_energies, cell_corners
from ._optics import beer_lambert, trace_rays, transmittance
from ._raster_mesh import rasterise_beams
from ._receivers import Rect, pool, wall_pieces
from ._scene import Floor, Sun, Water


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


OCCLUDER_LOW = ("occluders: an occluder reaches down to the water surface (its bottom must lie above every "
                "height); only occluders above the water are modelled")


def _surface_shadow(mesh, light, occluders, ray=None, depth=None, layers=()):
    """The shadow of ``occluders`` on ``mesh`` (None without): one box above the water here,
    anything else (under the water, crossing it, several; the refracted ``ray`` and the floor's
    ``depth`` needed) by :mod:`jaxcaustics._shadows_under`."""
    occluders = tuple(occluders)
    if not occluders:
        return None
    if _shadows_under.general(occluders):
        _shadows_under.check_occluders(occluders)
        if not isinstance(light, Sun):
            raise ValueError(f"light: shadows of occluders are modelled under a Sun, got {type(light).__name__}")  # noqa: TRY004
        if mesh.periodic or mesh.tile:
            raise ValueError("surface: shadows of occluders are modelled on a bounded surface (periodic=False)")
        if layers:
            raise ValueError("occluders: occluders under the water (or several) are not modelled with layers")
        return _shadows_under.surface_shadow(mesh, light.direction, ray, occluders, depth)
    if len(occluders) > 1:
        raise ValueError(f"occluders: at most one occluder is modelled, got {len(occluders)}")
    _checks.instance("occluders[0]", occluders[0], AbstractOccluder, "a jaxcaustics occluder (Box)")
    if not isinstance(light, Sun):
        raise ValueError(f"light: shadows of occluders are modelled under a Sun, got {type(light).__name__}")  # noqa: TRY004
    if mesh.periodic or mesh.tile:
        raise ValueError("surface: shadows of occluders are modelled on a bounded surface (periodic=False)")
    return _shadows.surface_shadow(mesh, light.direction, occluders[0])


def render_core(surface, light=None, water=None, floor=None, *, oversample: int = 1, memory_budget=None,
                checks: bool = True, fast_only: bool = False, occluders=(), layers=()) -> RenderResult:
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
    - `occluders`: :class:`~jaxcaustics._bases.AbstractOccluder` s (:class:`Box`,
      :class:`Cylinder`) under a :class:`Sun`, on a bounded surface: their shadows are cut out
      of the beams exactly. One box above the water: :mod:`jaxcaustics._shadows` (case (i));
      bodies under the water (case (ii)), crossing it (a pencil: its part above the waves along
      the sun, its part below along the refracted rays) and several at once:
      :mod:`jaxcaustics._shadows_under`. What they do not model (a body that reaches into the
      waves where its level says it should not, a cylinder's end disk within the waves' band)
      is refused like the checks below (bit 4 of ``refused``).
    - `layers`: flat interfaces below the surface, from the top down (a tuple of
      :class:`~jaxcaustics._layers.Layer`): each node's ray is refracted through them on its way
      to the floor (:mod:`jaxcaustics._layers`). Then ``incident`` is the flux leaving the last
      interface, and "heights reach the floor" (bit 2) reads "heights reach the top layer".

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
    layers = _layers.check_layers(layers, getattr(floor, "depth", None))
    if layers and not isinstance(floor, Floor):
        raise ValueError(f"floor: layers are modelled above a Floor, got {type(floor).__name__}")
    m = floor.resolution
    count = getattr(surface, "resolution", 0) * oversample
    dt = jnp.dtype(getattr(surface, "heights", jnp.zeros((), float)).dtype)
    need = _budget.render_bytes(count, m, max(dt.itemsize, 4))
    if occluders and _shadows_under.general(occluders):
        need += _shadows_under.shadow_bytes(tuple(occluders), count, max(dt.itemsize, 4))
    elif occluders:  # the shadow's cut edges (15 per cell, 7 arrays each), forward and gradient, 3 copies
        need += 15 * 7 * 2 * 3 * max(dt.itemsize, 4) * count * count
    if layers:
        need += _budget.layer_bytes(count, len(layers), max(dt.itemsize, 4))
    _budget.check(f"rendering a {count}^2 mesh onto a {m}^2 map", need,
                  "resolution (the map's pixels per side), the surface's samples or oversample", memory_budget)
    mesh = surface.mesh(oversample)
    # A surface that reaches the floor would be traced backwards onto it (s < 0): refused (below).
    depth = floor.depth.astype(mesh.h.dtype)
    below = jnp.min(mesh.h) <= -depth
    if layers:  # the top interface lies above the floor (checked): the heights must stay above it
        below = jnp.min(mesh.h) <= layers[0].z_top.astype(mesh.h.dtype)
    below_msg = _layers.LAYER_LOW if layers else BELOW_FLOOR
    # `periodic`: the mesh wraps (its cells include those across the seam); `wrap`: the floor
    # wraps. A tile of a periodic mesh is a bounded patch on a periodic floor.
    periodic = mesh.periodic
    wrap = periodic or mesh.tile

    rays = trace_rays(mesh, light, water)  # optics
    shadow = _surface_shadow(mesh, light, occluders, rays.ray, depth, layers)
    if layers:  # flat interfaces: refracted on through each of them to the floor (_layers)
        hits, layer_trans = _layers.through_layers(mesh, rays, water, layers, depth, m)
    else:
        hits = floor.hits(mesh, rays.ray)  # receivers
    trans = transmittance(rays, hits.down, hits.s, water)
    if layers:
        trans = trans * layer_trans
    nodes = floor.nodes(mesh, hits)
    e1, e2, back = beam_energies(mesh, rays.d, rays.e_perp, trans)  # beams
    if checks:
        # One check on a scalar zero added to the triangle energies, which every result and every
        # gradient depend on (the rasteriser's VJP scales with them), so it holds under
        # jit/grad/vmap. (On the arrays themselves, two checks cost 2.4 ms of a 10 ms 256^2
        # forward and 5 ms of the gradient: each is a cond that XLA cannot fuse through.)
        # A facet the light reaches from behind (N.L < 0) means self-shadowing, which this
        # model does not render (its map would go negative).
        if shadow is None:
            zero = eqx.branched_error_if(jnp.zeros((), e1.dtype), below | back, jnp.where(below, 0, 1),
                                         (below_msg, BACKLIT))
        else:  # and an occluder that reaches down to the crests
            flags, msgs = _shadows_under.problems_of(shadow, OCCLUDER_LOW)
            zero = eqx.branched_error_if(jnp.zeros((), e1.dtype), below | back | ~shadow.above,
                                         jnp.where(below, 0, jnp.where(back, 1, 2 + flags)), (below_msg, BACKLIT, *msgs))
        e1, e2 = e1 + zero, e2 + zero
    pix_area = (mesh.size / m) ** 2
    if shadow is None:
        incident = jnp.sum(e1) + jnp.sum(e2)
    else:
        incident = jnp.sum(e1 * shadow.lit1) + jnp.sum(e2 * shadow.lit2)
    # triangles with a vertex that does not reach the floor are dropped (their flux escapes)
    r00, r01, r11, r10 = cell_corners(hits.reach)
    e1 = jnp.where(r00 & r01 & r11, e1, 0.0) / pix_area  # energy in units of (W/m^2) x px^2
    e2 = jnp.where(r00 & r11 & r10, e2, 0.0) / pix_area

    raster = _shadows_under.rasterise_beams if isinstance(shadow, _shadows_under.UnderShadow) else rasterise_beams
    img, incomplete = raster(nodes, e1, e2, divisions=mesh.divisions, resolution=m, periodic=periodic,
                             wrap=wrap, fast_only=fast_only, shadow=shadow)  # raster
    escaped = incident - jnp.sum(img) * pix_area
    refused = None
    if not checks:
        refused = back.astype(jnp.int32) + 2 * below.astype(jnp.int32)
        if shadow is not None:
            refused = refused + 4 * (~shadow.above).astype(jnp.int32)
    return RenderResult(img, incident, escaped, refused, incomplete)


# --- scenes with several receivers: the pool --------------------------------------------------


def _check_pool(surface, receivers):
    """``(size, depth, resolution)`` of the pool whose receivers ``receivers`` are (ValueError
    naming `receivers` otherwise)."""
    msg = ("receivers: only the floor and walls of jc.pool(size, depth, resolution) around the surface's square "
           "are modelled")
    rects = tuple(receivers)
    if not rects or not all(isinstance(r, Rect) for r in rects):
        raise ValueError(f"{msg}; got {receivers!r}")
    names = [r.name for r in rects]
    if len(set(names)) != len(names) or "floor" not in names:
        raise ValueError(f"{msg}, with a 'floor' and no name twice; got {names}")
    floor = rects[names.index("floor")]
    size = getattr(surface, "size", None)
    if size is None:
        raise ValueError(f"{msg}; the surface has no size")
    depth, res = -floor.origin[2], floor.resolution[1]
    want = {r.name: r for r in pool(size, depth, res)} if depth > 0 else {}
    for r in rects:
        w = want.get(r.name)
        same = w is not None and r.resolution == w.resolution and all(
            np.allclose(getattr(r, k), getattr(w, k), rtol=1e-9, atol=1e-12 * size) for k in ("origin", "u", "v"))
        if not same:
            raise ValueError(f"{msg}: {r.name!r} is not the {r.name} of jc.pool(size={size:g}, depth={depth:g}, "
                             f"resolution={res})")
    return float(size), depth, res


WALL_GAP = 4  # pixels between the wall maps in the strip they are rasterised on together


def _beam_vertices(node_values, tris):
    """Per beam triangle (T1 of every cell, then T2), each node array's values at its three
    vertices: a list of ``(2 n², 3)`` arrays."""
    corners = [cell_corners(a) for a in node_values]
    return [jnp.concatenate([jnp.stack([c[k].ravel() for k in t], axis=-1) for t in tris]) for c in corners]


def _wall_maps(mesh, rays, hits, e1, e2, size, depth, walls, absorption, shadow=None):
    """``{name: mean irradiance (W/m²)}`` on the pool's ``walls`` (Rects), from the beams'
    powers ``e1, e2`` (W, per cell's T1 and T2, without absorption), the node rays and their floor hits;
    ``absorption`` (1/m or None) along each piece's paths to its wall. The walls are
    rasterised side by side on one strip (one program for all of them; light above the rim
    leaves the strip's top and is dropped). ``shadow``: a
    :class:`jaxcaustics._shadows.SurfaceShadow` cut out of the pieces exactly."""
    rows, cols = walls[0].resolution
    dt = mesh.h.dtype
    x, y = mesh.coords()
    down, s = hits.down, hits.s_plane  # to the floor's plane (walls first stop some rays before the floor)
    node = [x, y, mesh.h, x + s * rays.ray[0], y + s * rays.ray[1]]
    tris = ((0, 1, 2), (0, 2, 3))  # T1 = 00, 01, 11; T2 = 00, 11, 10
    per = _beam_vertices(node, tris)
    dn = cell_corners(down)
    ok = jnp.concatenate([(dn[0] & dn[1] & dn[2]).ravel(), (dn[0] & dn[2] & dn[3]).ravel()])
    energy = jnp.where(ok, jnp.concatenate([e1.ravel(), e2.ravel()]), 0.0)  # a ray that does not go down: escaped
    energy = jnp.tile(energy, len(walls))
    names = [r.name for r in walls]
    pieces, frac, path, beta = wall_pieces(per[:3], per[3:], size, depth, names, rows, cols, WALL_GAP)
    wts = jnp.abs(frac)
    wsum = jnp.sum(wts, axis=-1)
    wnorm = wts / jnp.where(wsum > 0, wsum, 1.0)[..., None]
    if absorption is not None:  # Beer-Lambert along each piece's own paths to the wall
        energy = energy * jnp.sum(wnorm * jnp.mean(beer_lambert(path, absorption.astype(dt)), axis=-1), axis=-1)
    p, q, r = pieces[..., 0, :], pieces[..., 1, :], pieces[..., 2, :]
    area = 0.5 * ((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))
    if shadow is not None:
        # the pieces seen along the sun (the same barycentric map of the beam's seen vertices)
        # and the lit share of each: the pair's intensity spreads its lit power over its lit area
        sv = [jnp.tile(c, (len(walls), 1)) for c in _beam_vertices((shadow.qx, shadow.qy), tris)]
        seen = jnp.stack([sv[k][:, 0, None, None] + beta[..., 0] * (sv[k][:, 1] - sv[k][:, 0])[:, None, None]
                          + beta[..., 1] * (sv[k][:, 2] - sv[k][:, 0])[:, None, None] for k in range(2)], axis=-1)
        lit = 1.0 - _shadows.shadowed_fraction([(seen[..., k, 0], seen[..., k, 1]) for k in range(3)], shadow.poly)
        frac, area = frac * lit, area * lit
    e_piece = energy * jnp.sum(frac, axis=-1)
    a_piece = jnp.sum(area, axis=-1)
    thr = (1e-9 if jnp.dtype(dt) == jnp.float64 else 1e-3) * 0.5 * (cols / mesh.divisions) ** 2
    big = jnp.abs(a_piece) > thr
    inten = jnp.where(big, e_piece / jnp.where(big, a_piece, 1.0), 0.0)
    m = max(rows, len(walls) * (cols + WALL_GAP))
    # the pieces' edges are a few wall pixels long (the beams land obliquely): a window of 3 px
    # keeps nearly all of them off the chunked long-edge loops
    tri_pix = pieces.reshape(-1, 3, 2)
    tri_inten = jnp.repeat(inten, pieces.shape[1])
    if shadow is None:
        img = _raster.rasterise_triangles(tri_pix, tri_inten, m, False, span=3)
    else:
        img = _shadows.rasterise_lit_triangles(tri_pix, seen.reshape(-1, 3, 2), tri_inten, shadow.poly, m, span=3)
    # a piece whose wall image has no area (its rays focus on the wall): a point deposit
    cen = jnp.sum(wnorm[..., None] * jnp.mean(pieces, axis=-2), axis=-2)
    img = img + _raster.splat_points(cen[:, 0], cen[:, 1], jnp.where(big, 0.0, e_piece), m, False)
    pixel = (size / cols) * (depth / rows)
    return {name: img[:rows, k * (cols + WALL_GAP):k * (cols + WALL_GAP) + cols] / pixel for k, name in enumerate(names)}


def caustic_maps_core(scene, *, oversample: int = 1, memory_budget=None) -> dict:
    """:func:`caustic_maps` (traceable: the receivers are checked, the rest is jnp)."""
    surface = scene.surface
    size, depth, res = _check_pool(surface, scene.receivers)
    walls = [r for r in scene.receivers if r.name != "floor"]
    if walls and scene.occluders and _shadows_under.general(scene.occluders):
        _shadows_under.check_occluders(scene.occluders)
        raise ValueError("occluders: at most one occluder, a box above the water, is modelled on the walls' maps; "
                         "with occluders under the water, crossing it or several, give the Scene the pool's 'floor' "
                         "receiver alone")
    count = getattr(surface, "resolution", 0) * oversample
    dt = jnp.dtype(getattr(surface, "heights", jnp.zeros((), float)).dtype)
    per_wall = 8 * 3 * 2 * 24 * max(dt.itemsize, 4) * 2 * count * count  # pieces, their edges, forward + gradient
    if scene.occluders:  # each piece's 3 edges cut in two and the shadow's 6 edges: 4x the pieces' edges
        per_wall *= 4
    _budget.check(f"rendering a {count}^2 mesh onto a pool's floor and {len(walls)} walls",
                  _budget.render_bytes(count, res, max(dt.itemsize, 4)) + len(walls) * per_wall,
                  "resolution (the maps' pixels per side), the surface's samples or oversample", memory_budget)
    if scene.layers and walls:  # the walls' pieces follow straight rays from the surface to the floor's plane
        raise ValueError("layers: flat interfaces are modelled on the floor's map only; give the Scene the pool's "
                         "'floor' receiver alone")
    floor = render_core(surface, scene.light, scene.water, Floor(depth, res), oversample=oversample,
                        memory_budget=memory_budget, occluders=scene.occluders, layers=scene.layers)
    out = {"floor": floor.irradiance}
    if walls:
        # the same mesh, rays and beams as render_core's: in one jitted program (caustic_maps)
        # XLA computes them once
        mesh = surface.mesh(oversample)
        if mesh.periodic:
            raise ValueError("surface: a pool's water surface is its opening, a bounded patch (periodic=False)")
        rays = trace_rays(mesh, scene.light, scene.water)
        hits = Floor(depth, res).hits(mesh, rays.ray)
        clear = Water(scene.water.ior, scene.water.fresnel)  # absorption: per wall, along the paths to it
        trans = transmittance(rays, hits.down, hits.s, clear)
        e1, e2, _ = beam_energies(mesh, rays.d, rays.e_perp, trans)
        shadow = _surface_shadow(mesh, scene.light, scene.occluders)
        out.update(_wall_maps(mesh, rays, hits, e1, e2, size, depth, walls, scene.water.absorption, shadow))
    return out
