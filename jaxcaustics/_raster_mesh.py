"""The caustic mesh on a map: the beams' triangles, projected onto a receiver, rasterised
exactly (the font-rasteriser edge form of :mod:`jaxcaustics._raster`).

Each beam's power is spread uniformly over its caustic triangle (Watt's intensity
``flux * T / AreaCaus``). The mesh's edges are deposited in three families (H: node -> +x
neighbour, V: node -> +y neighbour, D: the cell diagonal), each with the difference of the
intensities of the two triangles that share it; short edges by the fast windowed path
(:func:`jaxcaustics._raster_vjp.accumulate_fast`), long ones in chunked loops
(:mod:`jaxcaustics._raster_long`), and triangles too small for the edge sum as bilinear point
deposits at their centroids.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from . import _raster, _raster_long, _shadows
from ._beams import bounded_cells, cell_corners
from ._raster_vjp import accumulate_fast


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


def beam_intensities(fx, fy, dbx, dby, e1, e2, resolution: int, divisions: int):
    """Each cell's corners (:func:`corner_offsets`), its two beams' intensities ``e / AreaCaus``
    (energy per px²; T1 = 00 -> 01 -> 11, T2 = 00 -> 11 -> 10; 0 where degenerate) and the
    masks of the beams that are not degenerate (caustic area above the threshold)."""
    c00, c01, c11, c10 = corner_offsets(fx, fy, dbx, dby)

    def area(p, q, r):
        return 0.5 * ((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    a1 = area(c00, c01, c11)  # T1: 00 -> 01 -> 11
    a2 = area(c00, c11, c10)  # T2: 00 -> 11 -> 10

    nominal = 0.5 * (resolution / divisions) ** 2
    thr = _degenerate_threshold(fx.dtype, nominal)
    ok1 = jnp.abs(a1) > thr
    ok2 = jnp.abs(a2) > thr
    i1 = jnp.where(ok1, e1 / jnp.where(ok1, a1, 1.0), 0.0)
    i2 = jnp.where(ok2, e2 / jnp.where(ok2, a2, 1.0), 0.0)
    return (c00, c01, c11, c10), (i1, i2), (ok1, ok2)


def rasterise_beams(nodes, e1, e2, *, divisions: int, resolution: int, periodic: bool, wrap: bool,
                    fast_only: bool = False, shadow=None):
    """The map of the caustic mesh: ``sum over triangles of power * area(triangle ∩ pixel) /
    area(triangle)``, exact per pixel.

    **Arguments:**

    - `nodes`: the mesh's nodes on the map (:class:`jaxcaustics._receivers.NodePixels`,
      pixels), ``(n, n)`` of them.
    - `e1`, `e2`: ``(n, n)`` energies of the cells' triangles T1 and T2 (the beams' power in
      units of the map's value x px²; zero for cells that do not exist on a bounded mesh).
    - `divisions`: the surface mesh's divisions per side (its nominal edge is
      ``resolution / divisions`` pixels); `resolution`: the map's pixels per side.
    - `periodic`: the mesh wraps (its cells include those across the seam); `wrap`: the map
      wraps (light leaving one side enters the other). A tile of a periodic mesh is a bounded
      patch on a wrapping map.
    - `fast_only`: leave the long-edge and degenerate-triangle paths out.
    - `shadow`: ``None``, or a :class:`jaxcaustics._shadows.SurfaceShadow`: the beams' parts
      inside an occluder's shadow are cut out exactly (bounded meshes only; `e1`, `e2` are
      then the unshadowed beams' energies).

    **Returns:** ``(map, incomplete)``: the ``(M, M)`` map (the value per pixel: energy per
    px²), and with ``fast_only`` a boolean that is True where the scene needed the paths left
    out (else None).
    """
    m = resolution
    bx, by, fx, fy, dbx, dby = nodes
    n = fx.shape[0]
    (c00, c01, c11, c10), (i1, i2), (ok1, ok2) = beam_intensities(fx, fy, dbx, dby, e1, e2, m, divisions)

    # Edge weights c = I_canonical - I_reverse (see _raster): H: T1(cell) - T2(cell below);
    # V: T1(cell left) - T2(cell); D: T2(cell) - T1(cell).
    cH = i1 - _raster.roll(i2, 1, 0)
    cV = _raster.roll(i1, 1, 1) - i2
    cD = i2 - i1
    if not periodic:
        # edges that leave the patch (wrap-around neighbours) carry nothing
        valid, cell_ok = bounded_cells(n)
        cH = jnp.where(valid[None, :], cH, 0.0)
        cV = jnp.where(valid[:, None], cV, 0.0)
        cD = jnp.where(cell_ok, cD, 0.0)

    # Fast-path windows (sx, sy) per edge family: H edges (node -> +x neighbour) span up to
    # `window` px along x, V edges along y, D edges along both; across, an edge is allowed the
    # same strain as along (|d disp / d node| <= (window - step) / step). Longer edges are cut.
    step = m / divisions  # nominal mesh edge in pixels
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
    extra = None
    if shadow is not None:
        ends, extra = _shadow_cuts(shadow, (ebx, eby, x0, y0), ends, (c00, c01, c11, c10), i1, i2)
        e1, e2 = e1 * shadow.lit1, e2 * shadow.lit2  # the degenerate triangles' deposits: their lit parts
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
    elif extra is None:
        dep_l, csum_l = _raster_long.long_edges(ebx, eby, x0, y0, x1, y1, wgt, is_long, m, wrap)
    else:  # with the shadow's boundaries and the second lit pieces of cut edges: one loop for all
        starts = [jnp.concatenate([jnp.tile(a, 3), e]) for a, e in zip((ebx, eby, x0, y0), extra[:4])]
        rest = [jnp.concatenate([a, e]) for a, e in zip((x1, y1, wgt), extra[4:])]
        flags = jnp.concatenate([is_long, extra[-1] != 0])
        dep_l, csum_l = _raster_long.long_edges(*starts, *rest, flags, m, wrap)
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

    if fast_only:
        needs = jnp.any(is_long) | jnp.any(deg1) | jnp.any(deg2)
        return img, needs if extra is None else needs | jnp.any(extra[-1] != 0)
    return img + _splat_degenerate((fx, fy, dbx, dby), bx, by, e1, e2, deg1, deg2, m, wrap), None


def _shadow_cuts(shadow, starts, ends, corners, i1, i2):
    """The mesh's edges cut to their lit pieces, and the shadow's boundary inside each beam.

    ``starts = (bx, by, x0, y0)`` and ``ends`` (per family H, V, D: ``(x1, y1, weight)``) are
    the flat edge lists of :func:`rasterise_beams`; ``corners`` the cells' corners on the map
    (:func:`corner_offsets`), ``i1, i2`` the triangles' intensities. Returns the families'
    edges with their first lit piece (same start: the windowed path), the extra edges (the
    second lit pieces and the boundary, ``(bx, by, x0, y0, x1, y1, weight)``, for the chunked
    path).
    """
    qx, qy, poly = shadow.qx, shadow.qy, shadow.poly
    q00, q01, q11, q10 = ((a, b) for a, b in zip(cell_corners(qx), cell_corners(qy)))
    bx, by, x0, y0 = starts
    n = qx.shape[0]
    _, cell_ok = bounded_cells(n)
    cut_ends, ex = [], []
    for (x1, y1, w), q in zip(ends, (q01, q10, q11)):  # H: 00 -> 01, V: 00 -> 10, D: 00 -> 11
        seen = (q00[0].ravel(), q00[1].ravel(), q[0].ravel(), q[1].ravel())
        first, second = _shadows.lit_edges(x0, y0, x1, y1, seen, w, poly)
        cut_ends.append(first)
        ex.append((bx, by, *second))
    c00 = corners[0]
    flat = lambda tri: [(a.ravel(), b.ravel()) for a, b in tri]  # noqa: E731
    for tri, (ka, kb), inten in (((q00, q01, q11), (1, 2), i1), ((q00, q11, q10), (2, 3), i2)):
        mapped = (c00, corners[ka], corners[kb])
        inten = jnp.where(cell_ok, inten, 0.0).ravel()
        ex += [(bx, by, *e) for e in _shadows.boundary_edges(flat(tri), flat(mapped), inten, poly)]
    extra = tuple(jnp.concatenate(a) for a in zip(*ex))
    return cut_ends, extra
