"""Backward beam tracing (Watt 1990): surface mesh -> caustic triangles -> exact caustic map.

Every cell of the surface's node grid is split into two specular triangles along its
(0,0)-(1,1) diagonal. The light beam through a specular triangle carries the flux
``E0 * (N.L) * AreaSpec`` (``AreaSpec * N`` is the triangle's area vector, so this is the
beam's cross-section); it is refracted at the three vertices with the smooth vertex normals,
projected onto the floor, and spread uniformly over the caustic triangle: intensity
``flux * T / AreaCaus`` (Watt's formula I). The rasteriser integrates that exactly per pixel.
"""

from __future__ import annotations

from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _budget, _raster, _raster_long
from ._optics import beer_lambert, fresnel_xyz, normals_xyz, refract_xyz
from ._raster_vjp import accumulate_fast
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


def _pixel_base(index, resolution: int, divisions: int, dtype):
    """Node ``index`` at ``index * resolution / divisions`` pixels, split into int + fraction."""
    num = index * resolution
    ib = num // divisions
    return ib, ((num - ib * divisions) / divisions).astype(dtype)


BELOW_FLOOR = "heights reach the floor (min(heights) <= -depth): raise depth or lower the heights"
BACKLIT = ("sun: the light reaches facets from behind (slopes along the sun's azimuth steeper than its "
           "elevation): self-shadowing is not modelled; raise the sun or lower the slopes")
MAX_TRAVEL = 64.0  # (square sides) horizontal travel in the water beyond which light is dropped


def grazing(d, n, tir):
    """Components ``[x, y, z]`` of the unit tangential part of ``d`` on the surface with normal
    ``n`` (both lists of three component arrays): the refracted ray's limit as the incidence
    angle reaches the critical one. A totally reflected node is placed on the floor along it (it
    carries no light, T = 0, but it is the corner of the cells that straddle a TIR band edge,
    whose light leaves near that limit; the mirror direction would spread their flux towards a
    point none of it reaches). Safe where ``tir`` is False (no division by 0)."""
    dn = d[0] * n[0] + d[1] * n[1] + d[2] * n[2]
    g = [a - dn * b for a, b in zip(d, n)]
    gg = g[0] * g[0] + g[1] * g[1] + g[2] * g[2]  # sin^2(incidence) > ior^2 > 0 under TIR
    inv = 1.0 / jnp.sqrt(jnp.where(tir, gg, 1.0))
    return [a * inv for a in g]


def trace_vertices(mesh, light, water, depth, resolution: int):
    """Refract the light at every mesh node and project onto the floor.

    Returns ``(disp_x, disp_y, trans, dir, e_perp, reach)``: the floor point minus the node's
    own position, in pixels; the transmittance ``T`` per node (Fresnel x absorption, 1 if both
    off; 0 for total internal reflection); the per-node light directions (a list of the three
    components, each an array or a scalar) and irradiance normal to them (for the beam flux);
    and ``reach``: the ray goes down and meets the floor within ``MAX_TRAVEL`` square sides
    horizontally (rays within a fraction of a degree of horizontal do not: :func:`render_core`
    drops their triangles and reports their flux as ``escaped``).

    Vectors are handled by components throughout: XLA:CPU sends reductions over a size-3 axis
    to a slow library call, and the transposes of stacking and slicing such arrays (pads) took
    4 ms of a 256^2 gradient.
    """
    dtype = mesh.h.dtype
    x, y = mesh.coords()
    n = normals_xyz(mesh.hx, mesh.hy)
    light = jax.tree_util.tree_map(lambda a: a.astype(dtype), light)  # compute in the surface's dtype
    d, e_perp = light.rays_xyz(x, y, mesh.h)
    eta = 1.0 / water.ior.astype(dtype)
    t, tir = refract_xyz(d, n, eta)
    ray = [jnp.where(tir, a, b) for a, b in zip(grazing(d, n, tir), t)]  # where each node goes
    tz = ray[2]
    down = tz < -1e-12
    s = jnp.where(down, (-depth - mesh.h) / jnp.where(down, tz, -1.0), 0.0)
    hx, hy = s * ray[0], s * ray[1]
    reach = down & (hx * hx + hy * hy <= (MAX_TRAVEL * mesh.size) ** 2)
    s = jnp.where(reach, s, 0.0)
    scale = resolution / mesh.size
    disp_x = s * ray[0] * scale
    disp_y = s * ray[1] * scale
    trans = jnp.where(tir | ~down, 0.0, 1.0)
    if water.fresnel:
        trans = trans * fresnel_xyz(d, n, t, eta, tir)
    if water.absorption is not None:
        trans = trans * beer_lambert(s, water.absorption.astype(dtype))
    return disp_x, disp_y, trans, d, e_perp, reach


def _cell_corners(a):
    """``(a00, a01, a11, a10)``: values at the cell's corners (x+1 is axis 1, y+1 axis 0)."""
    a01 = _raster.roll(a, -1, 1)
    return a, a01, _raster.roll(a01, -1, 0), _raster.roll(a, -1, 0)


def _degenerate_threshold(dtype, nominal):
    # Below this signed area (px^2) a caustic triangle is deposited as a point (see docs):
    # the cancellation error of the edge sum grows like eps / |area|.
    return nominal * (1e-9 if jnp.dtype(dtype) == jnp.float64 else 1e-3)


def corner_offsets(fx, fy, dbx, dby):
    """``(c00, c01, c11, c10)``: each cell's corners as ``(x, y)`` pixel offsets from the
    integer base of its node 00 (unwrapped), from the nodes' offsets ``fx, fy`` ``(n, n)`` and
    the steps ``dbx``, ``dby`` ``(n,)`` of the integer base from column (row) k to k + 1."""
    sx = _raster.roll(fx, -1, axis=1) + dbx[None, :]
    sy = _raster.roll(fy, -1, axis=0) + dby[:, None]
    c01 = (sx, _raster.roll(fy, -1, axis=1))
    c10 = (_raster.roll(fx, -1, axis=0), sy)
    c11 = (_raster.roll(sx, -1, axis=0), _raster.roll(sy, -1, axis=1))
    return (fx, fy), c01, c11, c10


def _splat_plain(nodes, bx, by, e1, e2, deg1, deg2, m, periodic):
    c00, c01, c11, c10 = corner_offsets(*nodes)
    cx = jnp.concatenate([((c00[0] + c01[0] + c11[0]) / 3 + bx).ravel(), ((c00[0] + c11[0] + c10[0]) / 3 + bx).ravel()])
    cy = jnp.concatenate([((c00[1] + c01[1] + c11[1]) / 3 + by).ravel(), ((c00[1] + c11[1] + c10[1]) / 3 + by).ravel()])
    de = jnp.concatenate([jnp.where(deg1, e1, 0.0).ravel(), jnp.where(deg2, e2, 0.0).ravel()])
    return _raster.splat_points(cx, cy, de, m, periodic)


@partial(jax.custom_vjp, nondiff_argnums=(7, 8))
def _splat_degenerate(nodes, bx, by, e1, e2, deg1, deg2, m, periodic):
    """Bilinear point deposits of the degenerate triangles' energies at their centroids,
    skipped (``lax.cond``) when there are none: skipping saved 6 of 15.5 ms at 256^2, and with
    the cond inside the custom VJP its residuals are the inputs (which exist anyway), not
    full-size arrays that the untaken branch of a cond around it fills with zeros (8.6 MiB).
    ``nodes = (fx, fy, dbx, dby)`` (:func:`corner_offsets`), not the eight corner arrays: the
    untaken branch of the backward fills the inputs' cotangents with zeros, 4 arrays instead
    of 10."""
    args = (nodes, bx, by, e1, e2, deg1, deg2)
    zeros = jnp.zeros((m, m), e1.dtype)
    return jax.lax.cond(jnp.any(deg1) | jnp.any(deg2), lambda: _splat_plain(*args, m, periodic), lambda: zeros)


def _splat_fwd(nodes, bx, by, e1, e2, deg1, deg2, m, periodic):
    return _splat_degenerate(nodes, bx, by, e1, e2, deg1, deg2, m, periodic), (nodes, bx, by, e1, e2, deg1, deg2)


def _splat_bwd(m, periodic, res, g):
    nodes, bx, by, e1, e2, deg1, deg2 = res

    def pull():
        _, vjp = jax.vjp(lambda c, a, b: _splat_plain(c, bx, by, a, b, deg1, deg2, m, periodic), nodes, e1, e2)
        return vjp(g)

    zeros = (jax.tree.map(jnp.zeros_like, nodes), jnp.zeros_like(e1), jnp.zeros_like(e2))
    gc, g1, g2 = jax.lax.cond(jnp.any(deg1) | jnp.any(deg2), pull, lambda: zeros)
    return gc, None, None, g1, g2, None, None


_splat_degenerate.defvjp(_splat_fwd, _splat_bwd)


def render_core(surface, light=None, water=None, floor=None, *, oversample: int = 1, memory_budget=None,
                checks: bool = True, fast_only: bool = False) -> RenderResult:
    """Render the caustic map of ``surface`` on ``floor``.

    **Arguments:**

    - `surface`: a :class:`HeightField`, :class:`SineWaves`, :class:`GaussianBump` (or anything
      with ``mesh(oversample) -> MeshSample``).
    - `light`: :class:`Sun` (default overhead, E0 = 1) or :class:`PointLight`.
    - `water`: :class:`Water` (default ior 1.333, no Fresnel, no absorption).
    - `floor`: :class:`Floor` (required: depth and map resolution).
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
    m = floor.resolution
    nodes = getattr(surface, "resolution", 0) * oversample
    dt = jnp.dtype(getattr(surface, "heights", jnp.zeros((), float)).dtype)
    _budget.check(f"rendering a {nodes}^2 mesh onto a {m}^2 map", _budget.render_bytes(nodes, m, max(dt.itemsize, 4)),
                  "resolution (the map's pixels per side), the surface's samples or oversample", memory_budget)
    mesh = surface.mesh(oversample)
    # A surface that reaches the floor would be traced backwards onto it (s < 0): refused (below).
    depth = floor.depth.astype(mesh.h.dtype)
    below = jnp.min(mesh.h) <= -depth
    n = mesh.n
    dtype = mesh.h.dtype
    # `periodic`: the mesh wraps (its cells include those across the seam); `wrap`: the floor
    # wraps. A tile of a periodic mesh is a bounded patch on a periodic floor.
    periodic = mesh.periodic
    wrap = periodic or mesh.tile
    disp_x, disp_y, trans, d, e_perp, reach = trace_vertices(mesh, light, water, floor.depth.astype(dtype), m)

    rows, cols = mesh.node_index(1)
    ibase, fbase = _pixel_base(cols, m, mesh.divisions, dtype)
    ibase_y, fbase_y = (ibase, fbase) if mesh.origin is None else _pixel_base(rows, m, mesh.divisions, dtype)
    # Per node (row iy, col ix): integer base and fractional position in pixels.
    bx = jnp.broadcast_to(ibase[None, :n], (n, n))
    by = jnp.broadcast_to(ibase_y[:n, None], (n, n))
    # Offsets of the four cell corners relative to the base of corner 00 (unwrapped).
    fx = fbase[None, :n] + disp_x
    fy = fbase_y[:n, None] + disp_y
    dbx = (ibase[1:] - ibase[:-1]).astype(dtype)  # step of the integer base from node k to k+1
    dby = dbx if mesh.origin is None else (ibase_y[1:] - ibase_y[:-1]).astype(dtype)
    c00, c01, c11, c10 = corner_offsets(fx, fy, dbx, dby)

    def area(p, q, r):
        return 0.5 * ((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    a1 = area(c00, c01, c11)  # T1: 00 -> 01 -> 11
    a2 = area(c00, c11, c10)  # T2: 00 -> 11 -> 10

    # Beam flux through each specular triangle: E_perp * (area vector . -d), with the
    # triangle's own (flat) slopes; mean over the vertices of the light's per-node terms.
    sp = mesh.spacing
    h00, h01, h11, h10 = _cell_corners(mesh.h)
    g1 = ((h01 - h00) / sp, (h11 - h01) / sp)
    g2 = ((h11 - h10) / sp, (h10 - h00) / sp)
    # per-node light terms E_perp * d (components x, y, z), at the four cell corners
    wc = [_cell_corners(e_perp * d[k]) for k in range(3)]
    t00, t01, t11, t10 = _cell_corners(trans)

    def flux(g, corners):
        mean = [sum(wc[k][c] for c in corners) / 3.0 for k in range(3)]
        return (g[0] * mean[0] + g[1] * mean[1] - mean[2]) * (0.5 * sp * sp)

    f1 = flux(g1, (0, 1, 2))  # corners 00, 01, 11
    f2 = flux(g2, (0, 2, 3))  # corners 00, 11, 10
    # A facet the light reaches from behind (N.L < 0: a slope along the sun's azimuth steeper
    # than its elevation) means self-shadowing, which this model does not render (its map would
    # go negative): refuse, on the flux every result and gradient depend on.
    back = (f1 < 0) | (f2 < 0)
    if not periodic:
        back = back & (jnp.arange(n) < n - 1)[:, None] & (jnp.arange(n) < n - 1)[None, :]
    back = jnp.any(back)
    e1 = f1 * (t00 + t01 + t11) / 3.0
    e2 = f2 * (t00 + t11 + t10) / 3.0
    if checks:
        # One check on a scalar zero added to the triangle energies, which every result and every
        # gradient depend on (the rasteriser's VJP scales with them), so it holds under
        # jit/grad/vmap. (On the arrays themselves, two checks cost 2.4 ms of a 10 ms 256^2
        # forward and 5 ms of the gradient: each is a cond that XLA cannot fuse through.)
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
    r00, r01, r11, r10 = _cell_corners(reach)
    e1 = jnp.where(r00 & r01 & r11, e1, 0.0) / pix_area  # energy in units of (W/m^2) x px^2
    e2 = jnp.where(r00 & r11 & r10, e2, 0.0) / pix_area

    nominal = 0.5 * (m / mesh.divisions) ** 2
    thr = _degenerate_threshold(dtype, nominal)
    ok1 = jnp.abs(a1) > thr
    ok2 = jnp.abs(a2) > thr
    i1 = jnp.where(ok1, e1 / jnp.where(ok1, a1, 1.0), 0.0)
    i2 = jnp.where(ok2, e2 / jnp.where(ok2, a2, 1.0), 0.0)

    # Edge weights c = I_canonical - I_reverse (see _raster): H: T1(cell) - T2(cell below);
    # V: T1(cell left) - T2(cell); D: T2(cell) - T1(cell).
    cH = i1 - _raster.roll(i2, 1, 0)
    cV = _raster.roll(i1, 1, 1) - i2
    cD = i2 - i1
    if not periodic:
        # edges that leave the patch (wrap-around neighbours) carry nothing
        cH = jnp.where(valid[None, :], cH, 0.0)
        cV = jnp.where(valid[:, None], cV, 0.0)
        cD = jnp.where(cell_ok, cD, 0.0)

    # Fast-path windows (sx, sy) per edge family: H edges (node -> +x neighbour) span up to
    # `window` px along x, V edges along y, D edges along both; across, an edge is allowed the
    # same strain as along (|d disp / d node| <= (window - step) / step). Longer edges are cut.
    step = m / mesh.divisions  # nominal mesh edge in pixels
    window = 1 if step <= 0.5 else (2 if step <= 1 else int(np.ceil(1.5 * step)))
    across = max(1, int(np.ceil(window - step)))
    families = ((c01, cH, (window, across)), (c10, cV, (across, window)), (c11, cD, (window, window)))
    # Flat edge lists per family (base ints of node 00, endpoint offsets, weight -c).
    # Materialised once here: XLA:CPU would otherwise recompute the vertex tracing inside
    # every window term's fusion (measured 3x slower).
    ebx, eby, x0, y0, *ends = _raster.materialise(
        bx.ravel(), by.ravel(), fx.ravel(), fy.ravel(), *[a.ravel() for e, c, _ in families for a in (e[0], e[1], -c)]
    )
    ends = [ends[3 * k:3 * k + 3] for k in range(3)]
    dep, csum, longs = 0.0, 0.0, []
    for (x1, y1, wgt), (_, _, (sx, sy)) in zip(ends, families):
        is_long = (wgt != 0) & ((jnp.abs(x1 - x0) > sx) | (jnp.abs(y1 - y0) > sy))
        d, cs = accumulate_fast(ebx, eby, x0, y0, x1, y1, jnp.where(is_long, 0.0, wgt), m, wrap, (sx, sy))
        dep, csum = dep + d, csum + cs
        longs.append((x1, y1, wgt, is_long))
    x1, y1, wgt, is_long = (jnp.concatenate(a) for a in zip(*longs))

    # Long edges (any number, any length): chunked while loops, skipped when there are none
    # (skipping saved 4 of 19.5 ms at 256^2). The three families share their start nodes.
    if fast_only:
        dep_l, csum_l = 0.0, 0.0
    else:
        dep_l, csum_l = _raster_long.long_edges(ebx, eby, x0, y0, x1, y1, wgt, is_long, m, wrap)
    if periodic:
        # The fundamental domain's bottom boundary (row-0 H edges) also bounds the copy of the
        # top row of triangles shifted by M rows; fix the column integrals for it.
        seam_w = m * _raster.roll(i2, 1, axis=0)[0]
        csum = csum + _raster.seam_widths((bx + fx)[0], (bx + c01[0])[0], seam_w, m, window)
    img = _raster.resolve(dep + dep_l, csum + csum_l, m, wrap)

    # Degenerate triangles: their energy goes to a bilinear point deposit at the centroid.
    deg1, deg2 = ~ok1, ~ok2
    if not periodic:
        deg1, deg2 = deg1 & cell_ok, deg2 & cell_ok

    incomplete = None
    if fast_only:
        incomplete = jnp.any(is_long) | jnp.any(deg1) | jnp.any(deg2)
    else:
        img = img + _splat_degenerate((fx, fy, dbx, dby), bx, by, e1, e2, deg1, deg2, m, wrap)

    escaped = incident - jnp.sum(img) * pix_area
    refused = None if checks else back.astype(jnp.int32) + 2 * below.astype(jnp.int32)
    return RenderResult(img, incident, escaped, refused, incomplete)
