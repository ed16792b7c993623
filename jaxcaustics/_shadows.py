"""Shadows, case (i): an occluder between the sun and the water (Watt 1990, Fig. 9).

Exact polygon clipping of the beams (the paper's "alternative approach"), done in the plane
``z = 0`` seen along the sun: a surface point ``p`` is in the shadow of a box above the water
exactly when its projection along the sun's direction ``s``,

    pi(p) = (p_x, p_y) - (p_z / s_z) (s_x, s_y),

lies in the projection of the box, a convex hexagon (a zonotope: the sum of the projections of
the box's three edge vectors). A specular triangle is planar and ``pi`` is affine on it, so the
shadowed part of every beam is the triangle's projection clipped by one convex polygon, and
its lit part (the triangle minus that polygon) maps onto the receiver by the beam's own affine
map. The rasteriser deposits polygons by their edges, so the lit part is drawn as

- the beam's own edges, each cut to its lit pieces (an interval of the edge is in shadow);
- the hexagon's edges clipped to the triangle, with the triangle's intensity (the boundary
  between its lit and its shadowed part).

Both are exact: shadow edges are as sharp as the rasteriser (exact pixel integrals), with no
subdivision; fully hidden triangles deposit nothing (all their edge pieces have length 0).
The light a shadow removes, ``E0 |s_z| area(hexagon)`` for a shadow wholly on the surface,
is the same for any waves.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _checks, _raster
from ._bases import AbstractOccluder
from ._beams import cell_corners
from ._checks import concrete


class Box(AbstractOccluder):
    """An axis-aligned box occluder (a diving board), corners ``lo`` and ``hi`` (m, x y z).

    Between the sun and the water (``lo[2]`` above every height of the surface: checked when
    the scene is rendered) it shadows the beams before they enter the water (case (i)). Under
    the water (``hi[2]`` below every height) it shadows the refracted rays (case (ii)), and a box
    that crosses the surface is split where the waves are (:mod:`jaxcaustics._shadows_under`).
    `level` (``"above"``, ``"below"``, ``"crossing"``; static) says which; default: from the
    concrete heights ``lo[2]``, ``hi[2]`` against the mean water level ``z = 0`` (``"above"``
    where they are traced).
    """

    lo: jnp.ndarray
    hi: jnp.ndarray
    level: str = eqx.field(static=True)

    def __init__(self, lo, hi, *, level=None):
        from ._shadows_under import level_of

        _checks.vector("lo", lo, 3)
        _checks.vector("hi", hi, 3)
        cl, ch = concrete(lo), concrete(hi)
        if cl is not None and ch is not None and not np.all(np.asarray(cl, float) < np.asarray(ch, float)):
            raise ValueError(f"hi must exceed lo in x, y and z, got lo={np.asarray(cl).tolist()}, "
                             f"hi={np.asarray(ch).tolist()}")
        dt = jnp.result_type(float, *(a.dtype for a in (cl, ch) if a is not None and a.dtype.kind == "f"))
        self.lo = jnp.asarray(lo, dt)
        self.hi = jnp.asarray(hi, dt)
        self.level = level_of("the box", level, None if cl is None else np.asarray(cl, float)[2],
                              None if ch is None else np.asarray(ch, float)[2], "above")

    def bottom(self):
        """The lowest height of the box (m)."""
        return self.lo[2]

    def z_range(self):
        """``(lowest, highest)`` heights of the box (m)."""
        return self.lo[2], self.hi[2]

    def shadow_polygon(self, s):
        """The box projected along the unit direction ``s`` (3 components, ``s_z < 0``) onto
        ``z = 0``: 6 vertices ``(6, 2)`` of a convex hexagon, counter-clockwise (two of them
        coincide when ``s`` is parallel to a face: a rectangle)."""
        return zonotope(0.5 * (self.lo + self.hi), self.hi - self.lo, s)

    def support(self, nx, ny, nz, cut_lo=None, cut_hi=None):
        """The support function ``max_x nu . x`` of the box cut to ``cut_lo <= z <= cut_hi``
        (None: not cut) at ``nu = (nx, ny, nz)``; ``(h, empty, bad)`` (``bad``: always False)."""
        zl = self.lo[2] if cut_lo is None else jnp.maximum(self.lo[2], cut_lo)
        zh = self.hi[2] if cut_hi is None else jnp.minimum(self.hi[2], cut_hi)
        c = [0.5 * (self.lo[0] + self.hi[0]), 0.5 * (self.lo[1] + self.hi[1]), 0.5 * (zl + zh)]
        e = [self.hi[0] - self.lo[0], self.hi[1] - self.lo[1], zh - zl]
        h = sum(v * c[k] + 0.5 * jnp.abs(v) * e[k] for k, v in enumerate((nx, ny, nz)))
        return h, zl >= zh, jnp.zeros((), bool)

    def normals(self, mx, my, cut: bool = False):
        """The hexagon's edge normals ``(nx, ny)`` (each ``(6, *mx.shape)``) for rays of
        horizontal drift ``m = (mx, my)`` (``t_xy / t_z``): normal to x, to y and to the
        projected vertical edges ``m``, both ways, and ``active``: the last pair is not parallel
        to the others (its edges have a length). (``cut``: a box cut by a plane is a box.)"""
        r2 = mx * mx + my * my
        ok = r2 > 0
        r = jnp.where(ok, jnp.sqrt(jnp.where(ok, r2, 1.0)), 1.0)
        ux, uy = jnp.where(ok, -my / r, 1.0), jnp.where(ok, mx / r, 0.0)
        one, zero = jnp.ones_like(mx), jnp.zeros_like(mx)
        live = ok & (jnp.abs(ux) > 1e-9) & (jnp.abs(uy) > 1e-9)
        nx = jnp.stack([one, zero, ux, -one, zero, -ux])
        ny = jnp.stack([zero, one, uy, zero, -one, -uy])
        t = jnp.ones_like(live)
        return nx, ny, jnp.stack([t, t, live, t, t, live])


def project(x, y, z, s):
    """``pi(p)``: the points ``(x, y, z)`` moved along ``s`` onto the plane ``z = 0``."""
    k = z / s[2]
    return x - k * s[0], y - k * s[1]


def zonotope(center, edges, s):
    """The projection along ``s`` onto ``z = 0`` of the box of ``center`` and edge lengths
    ``edges`` (3,): its vertices ``(6, 2)``, counter-clockwise from the lowest.

    The projection of a box is the zonotope of its three projected edge vectors ``g_k``; with
    every ``g_k`` turned into the upper half plane and sorted by angle, its boundary is
    ``+g_1, +g_2, +g_3, -g_1, -g_2, -g_3`` from ``c - (g_1 + g_2 + g_3) / 2``.
    """
    s = [jnp.asarray(c, center.dtype) for c in s]
    cx, cy = project(center[0], center[1], center[2], s)
    zero = jnp.zeros((), center.dtype)
    g = jnp.stack([jnp.stack([edges[0], zero]), jnp.stack([zero, edges[1]]),
                   jnp.stack([-edges[2] * s[0] / s[2], -edges[2] * s[1] / s[2]])])
    lower = (g[:, 1] < 0) | ((g[:, 1] == 0) & (g[:, 0] < 0))
    g = jnp.where(lower[:, None], -g, g)
    gs = jax.lax.stop_gradient(g)
    order = jnp.argsort(jnp.arctan2(gs[:, 1], jnp.where((gs[:, 0] == 0) & (gs[:, 1] == 0), 1.0, gs[:, 0])))
    g = g[order]
    start = jnp.stack([cx, cy]) - 0.5 * jnp.sum(g, axis=0)
    steps = jnp.concatenate([g, -g[:2]])
    return jnp.concatenate([start[None], start[None] + jnp.cumsum(steps, axis=0)])


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _poly_axis(poly, like):
    """The vertices of ``poly`` (``(k, 2)``) as ``(px, py)`` on a new last axis, of the rank of
    ``like`` + 1."""
    shape = (1,) * like.ndim + (poly.shape[0],)
    return poly[:, 0].reshape(shape), poly[:, 1].reshape(shape)


def clip_interval(ax, ay, bx, by, px, py, sign=1.0):
    """The parameters ``[t0, t1]`` of the part of the segments ``a -> b`` (arrays ``(...)``)
    inside the convex polygons of vertices ``(px, py)`` (``(..., k)``, the vertices on the last
    axis; counter-clockwise, or clockwise where ``sign = -1``), and ``inside``: that part is
    non-empty (Liang-Barsky: the segment against every edge's half plane at once, as one
    reduction over the last axis: unrolled, the chain of selects made XLA's programs blow up).
    Edges of length 0 cut nothing."""
    ex, ey = jnp.roll(px, -1, axis=-1) - px, jnp.roll(py, -1, axis=-1) - py
    sign = jnp.asarray(sign)[..., None] if jnp.ndim(sign) else sign
    fa = -sign * _cross(ex, ey, ax[..., None] - px, ay[..., None] - py)  # <= 0 inside
    fb = -sign * _cross(ex, ey, bx[..., None] - px, by[..., None] - py)
    den = fa - fb
    t = fa / jnp.where(den != 0, den, 1.0)
    t0 = jnp.maximum(jnp.max(jnp.where((fa > 0) & (fb <= 0), t, 0.0), axis=-1), 0.0)
    t1 = jnp.minimum(jnp.min(jnp.where((fa <= 0) & (fb > 0), t, 1.0), axis=-1), 1.0)
    inside = ~jnp.any((fa > 0) & (fb > 0), axis=-1) & (t0 < t1)
    return t0, t1, inside


def edge_cuts(ax, ay, bx, by, poly):
    """The shadow's interval ``[t0, t1]`` on the edges ``a -> b`` (projected coordinates) of
    the convex polygon ``poly`` (``(k, 2)``, CCW), as the lit pieces' parameters:
    ``(t_end_a, t_start_b)``, the first lit piece ``[0, t_end_a]`` and the second
    ``[t_start_b, 1]`` (``t_end_a = t_start_b = 1`` when nothing of the edge is in shadow)."""
    t0, t1, inside = clip_interval(ax, ay, bx, by, *_poly_axis(poly, ax))
    return jnp.where(inside, t0, 1.0), jnp.where(inside, t1, 1.0)


def boundary_in_triangles(tri, poly):
    """The edges of the convex polygon ``poly`` (``(k, 2)``, CCW) clipped to the triangles
    ``tri`` (3 vertices ``(x, y)`` of arrays ``(...)``, projected coordinates, either
    orientation).

    **Returns:** ``(b0, b1, sgn, valid)``: each polygon edge's clipped piece as barycentric
    coordinates ``(beta1, beta2)`` of its two ends in the triangle (lists of ``k`` pairs of
    arrays), the triangle's orientation ``sgn`` (+1 counter-clockwise), and ``valid`` (the
    piece is non-empty; a list of ``k`` arrays).
    """
    (p0x, p0y), (p1x, p1y), (p2x, p2y) = tri
    ux, uy, vx, vy = p1x - p0x, p1y - p0y, p2x - p0x, p2y - p0y
    det = _cross(ux, uy, vx, vy)
    ok = det != 0
    inv = 1.0 / jnp.where(ok, det, 1.0)
    sgn = jnp.where(det < 0, -1.0, 1.0)
    k = poly.shape[0]
    # polygon edges on axis -1 (k), the triangle's vertices on a new last axis (3)
    ax, ay = _poly_axis(poly, p0x)
    bx, by = jnp.roll(ax, -1, axis=-1), jnp.roll(ay, -1, axis=-1)
    ax, ay, bx, by = (jnp.broadcast_to(a, p0x.shape + (k,)) for a in (ax, ay, bx, by))
    tx = jnp.stack([p0x, p1x, p2x], axis=-1)[..., None, :]
    ty = jnp.stack([p0y, p1y, p2y], axis=-1)[..., None, :]
    t0, t1, inside = clip_interval(ax, ay, bx, by, tx, ty, sgn[..., None])
    ends = []
    for t in (t0, t1):
        ex, ey = ax + t * (bx - ax) - p0x[..., None], ay + t * (by - ay) - p0y[..., None]
        ends.append((_cross(ex, ey, vx[..., None], vy[..., None]) * inv[..., None],
                     _cross(ux[..., None], uy[..., None], ex, ey) * inv[..., None]))
    valid = inside & ok[..., None] & ((ax != bx) | (ay != by))
    b0 = [(ends[0][0][..., j], ends[0][1][..., j]) for j in range(k)]
    b1 = [(ends[1][0][..., j], ends[1][1][..., j]) for j in range(k)]
    return b0, b1, sgn, [valid[..., j] for j in range(k)]


def shadowed_fraction(tri, poly):
    """The share of each triangle's area (``tri``: 3 vertices ``(x, y)`` of arrays,
    projected coordinates) inside the convex polygon ``poly`` (``(k, 2)``, CCW): Green's
    theorem on the boundary of their intersection (the triangle's edges' parts inside, and the
    polygon's edges' parts inside the triangle)."""
    (p0x, p0y) = tri[0]
    rel = [(x - p0x, y - p0y) for x, y in tri]
    px, py = _poly_axis(poly, p0x)
    px, py = px - p0x[..., None], py - p0y[..., None]  # relative to each triangle's vertex 0
    det = _cross(rel[1][0], rel[1][1], rel[2][0], rel[2][1])
    twice = jnp.zeros_like(det)
    for i in range(3):
        (ax, ay), (bx, by) = rel[i], rel[(i + 1) % 3]
        t0, t1, inside = clip_interval(ax, ay, bx, by, px, py)
        c = _cross(ax + t0 * (bx - ax), ay + t0 * (by - ay), ax + t1 * (bx - ax), ay + t1 * (by - ay))
        twice = twice + jnp.where(inside, c, 0.0)
    b0, b1, sgn, valid = boundary_in_triangles(tri, poly)
    for (s0, r0), (s1, r1), v in zip(b0, b1, valid):
        x0, y0 = s0 * rel[1][0] + r0 * rel[2][0], s0 * rel[1][1] + r0 * rel[2][1]
        x1, y1 = s1 * rel[1][0] + r1 * rel[2][0], s1 * rel[1][1] + r1 * rel[2][1]
        twice = twice + jnp.where(v, sgn * _cross(x0, y0, x1, y1), 0.0)
    ok = det != 0
    return jnp.where(ok, twice / jnp.where(ok, det, 1.0), 0.0)


def lit_edges(ax, ay, cx, cy, seen, w, poly):
    """The lit pieces of edges ``a -> c`` (map coordinates, arrays) whose ends are seen at
    ``seen = (sax, say, scx, scy)`` on ``z = 0``, weight ``w``: the first ``a -> a'`` (same
    start) as ``(x1, y1, w)`` and the second ``c' -> c`` as ``(x0, y0, x1, y1, w)`` (weight 0
    where a piece is empty)."""
    ta, tb = edge_cuts(*seen, poly)
    dx, dy = cx - ax, cy - ay
    first = (ax + ta * dx, ay + ta * dy, jnp.where(ta > 0, w, 0.0))
    return first, (ax + tb * dx, ay + tb * dy, cx, cy, jnp.where(tb < 1, w, 0.0))


def boundary_edges(seen, mapped, intensity, poly):
    """The shadow polygon's edges inside the triangles seen at ``seen`` (3 vertices ``(x, y)``
    on ``z = 0``), carried onto the map by the same barycentric coordinates of the triangles
    ``mapped`` (3 vertices ``(x, y)``), with the weight ``sgn * intensity`` that bounds the lit
    part: a list of ``k`` edges ``(x0, y0, x1, y1, w)`` (weight 0 where an edge misses)."""
    b0, b1, sgn, valid = boundary_in_triangles(seen, poly)
    (p0x, p0y), (p1x, p1y), (p2x, p2y) = mapped
    w = sgn * intensity
    out = []
    for (s0, r0), (s1, r1), ok in zip(b0, b1, valid):
        ends = [(p0x + s * (p1x - p0x) + r * (p2x - p0x), p0y + s * (p1y - p0y) + r * (p2y - p0y))
                for s, r in ((s0, r0), (s1, r1))]
        out.append((*ends[0], *ends[1], jnp.where(ok, w, 0.0)))
    return out


class SurfaceShadow(NamedTuple):
    """An occluder's shadow on a mesh (case (i)).

    - `qx`, `qy`: ``(n, n)`` the nodes seen along the sun on ``z = 0`` (m, :func:`project`);
    - `poly`: ``(k, 2)`` the shadow polygon in that plane (CCW);
    - `lit1`, `lit2`: ``(n, n)`` the lit share of each cell's triangles T1 and T2.
    - `above`: the occluder is above every node (False: it reaches into the waves, refused).
    """

    qx: jnp.ndarray
    qy: jnp.ndarray
    poly: jnp.ndarray
    lit1: jnp.ndarray
    lit2: jnp.ndarray
    above: jnp.ndarray


def surface_shadow(mesh, direction, occluder) -> SurfaceShadow:
    """The shadow of ``occluder`` under the sun travelling along ``direction`` (unit, 3) on the
    triangles of ``mesh`` (T1 = 00, 01, 11; T2 = 00, 11, 10)."""
    s = [direction[k].astype(mesh.h.dtype) for k in range(3)]
    x, y = mesh.coords()
    qx, qy = project(x, y, mesh.h, s)
    poly = occluder.shadow_polygon(s).astype(mesh.h.dtype)
    q00, q01, q11, q10 = ((a, b) for a, b in zip(cell_corners(qx), cell_corners(qy)))
    lit1 = 1.0 - shadowed_fraction((q00, q01, q11), poly)
    lit2 = 1.0 - shadowed_fraction((q00, q11, q10), poly)
    return SurfaceShadow(qx, qy, poly, lit1, lit2, occluder.bottom() > jnp.max(mesh.h))


def rasterise_lit_triangles(vertices, seen, intensity, poly, resolution: int, span: int = 1):
    """:func:`jaxcaustics._raster.rasterise_triangles` (bounded map) of the lit parts of
    independent triangles: ``vertices`` ``(T, 3, 2)`` on the map (pixels), ``seen`` ``(T, 3,
    2)`` the same triangles seen along the sun on ``z = 0`` (m), ``intensity`` ``(T,)``, and
    ``poly`` ``(k, 2)`` the shadow polygon there (CCW). Returns the ``(M, M)`` map."""
    base = jnp.floor(vertices[:, 0, :])
    v = vertices - base[:, None, :]
    bx, by = (base[:, k].astype(jnp.int32) for k in range(2))
    inten = jnp.asarray(intensity, v.dtype)
    short, extra = [], []
    for k in range(3):
        j = (k + 1) % 3
        first, second = lit_edges(v[:, k, 0], v[:, k, 1], v[:, j, 0], v[:, j, 1],
                                  (seen[:, k, 0], seen[:, k, 1], seen[:, j, 0], seen[:, j, 1]), -inten, poly)
        short.append((bx, by, v[:, k, 0], v[:, k, 1], *first))
        extra.append((bx, by, *second))
    corners = lambda a: [(a[:, k, 0], a[:, k, 1]) for k in range(3)]  # noqa: E731
    extra += [(bx, by, *e) for e in boundary_edges(corners(seen), corners(v), inten, poly)]
    cat = lambda parts: tuple(jnp.concatenate(a) for a in zip(*parts))  # noqa: E731
    dep, cs = _raster.deposit_edges(*cat(short), resolution, False, span, extra=cat(extra))
    return _raster.resolve(dep, cs, resolution, False)
