"""Shadows of occluders under the water (Watt's case (ii)), several occluders, and bodies that
cross the water surface (a pencil).

A ray is blocked by a convex body ``B`` when its line meets ``B``. Seen along the ray's direction
``t`` (``t_z < 0``), with ``m = t_xy / t_z`` (the ray's horizontal drift per metre of height), the
line through the point ``o`` meets ``B`` exactly when, for every unit vector ``n`` of the
horizontal plane,

    f_n = h_B(nu) - nu . o >= 0,    nu = (n_x, n_y, -n . m),

``h_B`` the body's support function (``nu`` is orthogonal to ``t``, so ``nu . o`` is the same all
along the line: this is the projection of ``B`` along ``t`` tested against the half planes of
normal ``n``). ``f_n`` is a horizontal distance (m). With a finite set of normals the test is
that of a convex polygon circumscribed about the projection: exact for a box when the normals
are the zonotope's (its hexagon's edge normals), and for a cylinder with ``K`` normals (the
images of a regular polygon's about its end disk) within ``r sigma_1 (sec(pi / K) - 1)`` of the
outline, ``sigma_1`` the largest stretch of the disk's projection (:meth:`Cylinder.normals`,
:meth:`Cylinder.outline_error`).

Each node of the surface mesh gets ``f_k`` for its own ray: the sun's direction for a body
above the water (case (i): ``f_k`` is then affine on every planar specular triangle, exactly
what :mod:`jaxcaustics._shadows` does), the refracted ray for a body under it (case (ii)).
Within a beam (Watt's linear beam) ``f_k`` is interpolated linearly in the triangle's
barycentric coordinates ``beta``, so the part of the beam a body blocks is the convex polygon
``{beta in T: f_k(beta) >= 0 for all k}``. Flat water makes every ray parallel, ``f_k`` affine
in ``beta``, and the shadow exact; over waves the shadow's edge is the beams' linear
interpolation of the rays that graze the body (second order in the mesh spacing, like the
caustic mesh itself). The polygon is consistent between neighbouring beams: where it crosses a
shared mesh edge depends only on the values at the edge's two nodes.

The lit part of a beam is its triangle minus the union of the bodies' polygons. It is drawn
by its boundary (the rasteriser integrates polygons exactly from their edges): each mesh edge
keeps the pieces of ``[0, 1]`` outside every body's interval (the first, from the edge's own
start node, on the windowed path, the others on the chunked loops), and each body's polygon
edges inside the triangle, minus the other bodies' intervals, are added with the beam's
intensity. Only the beams on a shadow's outline need the polygon edges: they are gathered
into a buffer of fixed capacity (``OUTLINE_BEAMS`` per node along a side, all bodies together;
outlines that need more are refused when the program runs).

A body that crosses the water surface is split (:func:`parts`): its part above the surface's
highest node shadows along the sun, its part below the lowest node along the refracted rays;
the band between (the waves' height range) casts no shadow. On flat water the band is empty
and the split exact. A cylinder's part is the convex hull of its end disk and its horizontal
section at the cut (exact, as long as no end disk reaches into the band: refused when the
program runs).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _checks, _raster, _raster_long
from ._bases import AbstractOccluder
from ._beams import bounded_cells, cell_corners
from ._checks import concrete
from ._raster_mesh import _splat_degenerate, beam_intensities
from ._raster_vjp import accumulate_fast
from ._shadows import Box

LEVELS = ("above", "below", "crossing")
OUTLINE_BEAMS = 16  # outline beams buffered per node along a side (all parts together)

ABOVE_LOW = ("occluders: an occluder above the water reaches down to the water surface (its bottom must lie above "
             "every height); a body that crosses the surface takes level='crossing'")
BELOW_HIGH = ("occluders: an occluder under the water reaches up to the water surface (its top must lie below every "
              "height) or down through the floor; a body that crosses the surface takes level='crossing'")
CAP_IN_BAND = ("occluders: a cylinder crossing the water surface has an end disk within the waves' height range "
               "(min(heights) to max(heights)), where its shadow is not modelled; lengthen it past the waves")
OUTLINE_FULL = (f"occluders: the shadows' outlines cross more beams than their buffer holds ({OUTLINE_BEAMS} per "
                "node along a side, all occluders together); raise jaxcaustics._shadows_under.OUTLINE_BEAMS")


def level_of(name, level, z_lo, z_hi, default):
    """The static level of a body of heights ``[z_lo, z_hi]`` (m) relative to the mean water
    level ``z = 0``: ``"above"`` (its bottom above 0), ``"below"`` (its top below 0) or
    ``"crossing"``; ``level`` as given (checked against concrete heights), else from concrete
    heights, else ``default``."""
    if level is not None:
        _checks.choice("level", level, LEVELS)
    lo, hi = (None if z is None else concrete(z) for z in (z_lo, z_hi))
    if lo is None or hi is None:
        return default if level is None else level
    lo, hi = float(lo), float(hi)
    found = "above" if lo > 0 else ("below" if hi < 0 else "crossing")
    if level is not None and level != "crossing" and level != found:
        raise ValueError(f"level: {name} spans z = {lo:g} to {hi:g} m, not {level!r} the water (z = 0); "
                         f"give level={found!r} or 'crossing'")
    return found if level is None else level


def _disk(nx, ny, nz, c, a, r):
    """Support function of the disk of centre ``c``, unit normal ``a`` and radius ``r``."""
    na = nx * a[0] + ny * a[1] + nz * a[2]
    q = nx * nx + ny * ny + nz * nz - na * na
    ok = q > 0
    return nx * c[0] + ny * c[1] + nz * c[2] + r * jnp.where(ok, jnp.sqrt(jnp.where(ok, q, 1.0)), 0.0)


def _section(nx, ny, nz, p, a, r, z):
    """Support function of the horizontal section at height ``z`` of the infinite cylinder of
    axis ``p + u a`` (``a`` unit, ``a_z > 0``) and radius ``r``: an ellipse of semi-axes ``r``
    and ``r / a_z``, centred where the axis crosses ``z``."""
    ok = a[2] > 0
    az = jnp.where(ok, a[2], 1.0)
    c = [p[k] + (z - p[2]) * a[k] / az for k in range(2)]
    na = nx * a[0] + ny * a[1]
    q = nx * nx + ny * ny + na * na / (az * az)
    qok = q > 0
    return nx * c[0] + ny * c[1] + nz * z + r * jnp.where(qok, jnp.sqrt(jnp.where(qok, q, 1.0)), 0.0)


class Cylinder(AbstractOccluder):
    """A finite capped cylinder (the submerged or dry part of a pencil): its axis from ``start``
    to ``end`` (m, x y z), flat end disks of ``radius`` (m) normal to the axis.

    **Arguments:**

    - `start`, `end`: the centres of its end disks (m).
    - `radius`: m, positive.
    - `sides`: the number of normals of the polygon its shadows are cut with (a multiple of 4, at
      least 8; static). The polygon is circumscribed about the exact outline and lies within
      :meth:`outline_error` of it (``R (sec(pi/sides) - 1)``); its straight sides are exact.
    - `level`: ``"above"`` the water (a shadow along the sun, case (i)), ``"below"`` it (along
      the refracted rays, case (ii)) or ``"crossing"`` the surface (split where the waves are,
      see :mod:`jaxcaustics._shadows_under`); default: from the concrete heights of the body
      (``"crossing"`` where they are traced).
    """

    start: jnp.ndarray
    end: jnp.ndarray
    radius: jnp.ndarray
    sides: int = eqx.field(static=True)
    level: str = eqx.field(static=True)

    def __init__(self, start, end, radius, *, sides: int = 32, level=None):
        _checks.vector("start", start, 3)
        _checks.vector("end", end, 3)
        _checks.positive("radius", radius)
        sides = _checks.integer("sides", sides, 8)
        if sides % 4:
            raise ValueError(f"sides must be a multiple of 4 (so that the straight sides are exact), got {sides}")
        cs, ce = concrete(start), concrete(end)
        if cs is not None and ce is not None and np.allclose(np.asarray(cs, float), np.asarray(ce, float), rtol=0,
                                                             atol=0):
            raise ValueError(f"end must differ from start (a cylinder has a length), got {np.asarray(cs).tolist()}")
        kinds = [a.dtype for a in (cs, ce, concrete(radius)) if a is not None and a.dtype.kind == "f"]
        dt = jax.dtypes.canonicalize_dtype(np.result_type(float, *kinds))  # float32 unless x64 is on
        self.start = jnp.asarray(start, dt)
        self.end = jnp.asarray(end, dt)
        self.radius = jnp.asarray(radius, dt)
        self.sides = sides
        cr = concrete(radius)
        zs = None
        if cs is not None and ce is not None and cr is not None:
            d = np.asarray(ce, float) - np.asarray(cs, float)
            e = float(cr) * np.hypot(d[0], d[1]) / np.linalg.norm(d)
            zs = (min(float(cs[2]), float(ce[2])) - e, max(float(cs[2]), float(ce[2])) + e)
        self.level = level_of("the cylinder", level, *(zs or (None, None)), "crossing")

    def _axis(self):
        """``(p, a, length, e)``: the lower end's centre, the unit axis upwards (``a_z >= 0``),
        the length, and ``e = r |a_xy|``, the half height of an end disk."""
        up = self.end[2] >= self.start[2]
        p = jnp.where(up, self.start, self.end)
        q = jnp.where(up, self.end, self.start)
        d = q - p
        length = jnp.sqrt(jnp.sum(d * d))
        a = d / length
        s2 = a[0] * a[0] + a[1] * a[1]
        ok = s2 > 0
        e = self.radius * jnp.where(ok, jnp.sqrt(jnp.where(ok, s2, 1.0)), 0.0)
        return p, q, a, e

    def z_range(self):
        """``(lowest, highest)`` heights of the body (m)."""
        p, q, _, e = self._axis()
        return p[2] - e, q[2] + e

    def bottom(self):
        """The lowest height of the cylinder (m)."""
        return self.z_range()[0]

    def support(self, nx, ny, nz, cut_lo=None, cut_hi=None):
        """The support function ``max_x nu . x`` of the body cut to ``cut_lo <= z <= cut_hi``
        (either None: not cut), at ``nu = (nx, ny, nz)`` (arrays of one shape). Returns
        ``(h, empty, bad)``: ``empty``, nothing is left; ``bad``, a cut passes through an end
        disk (not modelled)."""
        p, q, a, e = self._axis()
        r = self.radius
        lower = _disk(nx, ny, nz, p, a, r)
        upper = _disk(nx, ny, nz, q, a, r)
        empty = bad = jnp.zeros((), bool)
        if cut_lo is not None:
            keep = p[2] - e >= cut_lo
            cut = (p[2] + e <= cut_lo) & (q[2] - e >= cut_lo)
            gone = q[2] + e <= cut_lo
            lower = jnp.where(cut, _section(nx, ny, nz, p, a, r, cut_lo), lower)
            empty, bad = empty | gone, bad | ~(keep | cut | gone)
        if cut_hi is not None:
            keep = q[2] + e <= cut_hi
            cut = (q[2] - e >= cut_hi) & (p[2] + e <= cut_hi)
            gone = p[2] - e >= cut_hi
            upper = jnp.where(cut, _section(nx, ny, nz, p, a, r, cut_hi), upper)
            empty, bad = empty | gone, bad | ~(keep | cut | gone)
        return jnp.maximum(lower, upper), empty, bad

    def _frame(self):
        """An orthonormal basis ``(u, v)`` of the end disks' plane."""
        _, _, a, _ = self._axis()
        e = jnp.where(jnp.abs(a[0]) < 0.9, jnp.asarray([1.0, 0.0, 0.0], a.dtype), jnp.asarray([0.0, 1.0, 0.0], a.dtype))
        u = jnp.cross(a, e)
        u = u / jnp.sqrt(jnp.sum(u * u))
        return u, jnp.cross(a, u)

    def normals(self, mx, my, cut: bool = False):
        """The horizontal unit normals ``(nx, ny)`` (each ``(k, *mx.shape)``) of the polygon cut
        for rays of drift ``m = (mx, my)`` (``t_xy / t_z``), and ``active``.

        The end disks project along the rays onto ellipses ``J(disk)`` (``J`` the projection of
        the disk's plane onto the horizontal): the normals are ``J^-T`` of ``sides`` equally
        spaced normals of the circle, so the polygon is ``J`` of the circle's circumscribed
        regular polygon (within ``r sigma_1(J) (sec(pi / sides) - 1)`` of the outline), phased
        so that two of them are normal to the projected axis (the outline's straight sides:
        exact). A cut part (``cut``, static) adds ``sides`` more for its horizontal section
        ``Q(disk)`` (``Q`` the projection along the axis onto the horizontal), half a step
        apart."""
        _, _, a, _ = self._axis()
        u, v = self._frame()
        gx, gy = a[0] - a[2] * mx, a[1] - a[2] * my  # the axis projected along the rays
        jac = (u[0] - u[2] * mx, u[1] - u[2] * my, v[0] - v[2] * mx, v[1] - v[2] * my)  # columns J u, J v
        sets = [(jac, 0.0)]
        if cut:
            az = jnp.where(a[2] > 0, a[2], 1.0)
            q = (u[0] - u[2] / az * a[0], u[1] - u[2] / az * a[1], v[0] - v[2] / az * a[0], v[1] - v[2] / az * a[1])
            sets.append((tuple(jnp.broadcast_to(c, jnp.shape(mx)) for c in q), np.pi / self.sides))
        ang = 2 * np.pi * np.arange(self.sides) / self.sides
        shape = (self.sides,) + (1,) * jnp.ndim(mx)
        out = []
        for (jux, juy, jvx, jvy), phase in sets:
            # the circle's normal that J^-T takes to the straight sides' normal: J^T (-g_y, g_x)
            px, py = -gy * jux + gx * juy, -gy * jvx + gx * jvy
            p2 = px * px + py * py
            ok = p2 > 0
            pn = jnp.where(ok, jnp.sqrt(jnp.where(ok, p2, 1.0)), 1.0)
            cx, cy = jnp.where(ok, px / pn, 1.0), jnp.where(ok, py / pn, 0.0)
            ca, sa = (jnp.asarray(w.reshape(shape), cx.dtype) for w in (np.cos(ang + phase), np.sin(ang + phase)))
            nu1, nu2 = ca * cx[None] - sa * cy[None], sa * cx[None] + ca * cy[None]
            nx, ny = jvy[None] * nu1 - juy[None] * nu2, -jvx[None] * nu1 + jux[None] * nu2  # adj(J)^T nu
            n2 = nx * nx + ny * ny
            scale = jux * jux + juy * juy + jvx * jvx + jvy * jvy
            live = n2 > 1e-24 * scale[None] * scale[None]
            nn = jnp.where(live, jnp.sqrt(jnp.where(live, n2, 1.0)), 1.0)
            out.append((jnp.where(live, nx / nn, 1.0), jnp.where(live, ny / nn, 0.0), live))
        return tuple(jnp.concatenate(c) for c in zip(*out))

    def shadow_polygon(self, s):
        """The cylinder projected along the unit direction ``s`` (``s_z < 0``) onto ``z = 0``:
        the ``(sides, 2)`` vertices of the circumscribed polygon (counter-clockwise)."""
        s = [jnp.asarray(c, self.start.dtype) for c in s]
        mx, my = s[0] / s[2], s[1] / s[2]
        nx, ny, _ = self.normals(mx, my)
        order = jnp.argsort(jnp.arctan2(jax.lax.stop_gradient(ny), jax.lax.stop_gradient(nx)))
        nx, ny = nx[order], ny[order]
        h, _, _ = self.support(nx, ny, -(nx * mx + ny * my))
        nx1, ny1, h1 = (jnp.roll(v, -1) for v in (nx, ny, h))
        det = nx * ny1 - ny * nx1
        return jnp.stack([(h * ny1 - ny * h1) / det, (nx * h1 - h * nx1) / det], axis=-1)

    def outline_error(self, direction, cut: bool = False):
        """The largest distance (m) between the polygon a shadow along ``direction`` (a unit
        3-vector, ``z < 0``) is cut with and the exact outline, in the horizontal plane:
        ``r sigma_1 (sec(pi / sides) - 1)``, ``sigma_1`` the largest stretch of the end disks'
        projection ``J`` (and, for a part cut by the waves' band, ``cut``, of its horizontal
        section's ``Q``). Concrete values only."""
        d = np.asarray(direction, float)
        m = d[:2] / d[2]
        _, _, a, _ = (np.asarray(w, float) for w in self._axis())
        u, v = (np.asarray(w, float) for w in self._frame())
        maps = [np.array([u[:2] - u[2] * m, v[:2] - v[2] * m]).T]
        if cut and a[2] > 0:
            maps.append(np.array([u[:2] - u[2] / a[2] * a[:2], v[:2] - v[2] / a[2] * a[:2]]).T)
        sigma = max(np.linalg.svd(j, compute_uv=False)[0] for j in maps)
        return float(self.radius) * sigma * (1 / np.cos(np.pi / self.sides) - 1)


# --- the constraint values of every node ---------------------------------------------------


def _once(*arrays):
    """``arrays`` unchanged, each computed once (:func:`jaxcaustics._raster.materialise`): XLA:CPU
    would otherwise recompute the chains of clipping arithmetic inside every consumer's fusion."""
    out = [_raster.materialise(a.reshape(-1))[0].reshape(a.shape) for a in arrays]
    return out[0] if len(out) == 1 else tuple(out)


class Part(NamedTuple):
    """One convex body part's test at every node: ``f`` ``(n, n, k)`` (m; the ray of the node
    meets the part where all ``k`` values are >= 0), and ``bad`` (a scalar: not modelled)."""

    f: jnp.ndarray
    bad: jnp.ndarray


def _part_values(occ, o, t, cut_lo, cut_hi):
    """:class:`Part` of ``occ`` cut to ``cut_lo <= z <= cut_hi``, for the lines through the
    points ``o = (x, y, z)`` along the directions ``t`` (components, arrays or scalars)."""
    tz = t[2]
    down = tz < 0
    tz = jnp.where(down, tz, -1.0)
    mx, my = jnp.where(down, t[0] / tz, 0.0), jnp.where(down, t[1] / tz, 0.0)
    shape = o[0].shape
    mx, my = jnp.broadcast_to(mx, shape), jnp.broadcast_to(my, shape)
    nx, ny, active = occ.normals(mx, my, cut=cut_lo is not None or cut_hi is not None)
    nz = -(nx * mx[None] + ny * my[None])
    h, empty, bad = occ.support(nx, ny, nz, cut_lo, cut_hi)
    f = h - (nx * o[0][None] + ny * o[1][None] + nz * o[2][None])
    f = jnp.where(active, f, 1.0)  # an inactive normal never limits the polygon
    f = jnp.where(empty, -1.0, f)  # nothing left: nothing is blocked
    return Part(_once(jnp.moveaxis(f, 0, -1)), bad)


def parts(mesh, sun, ray, occluders, depth):
    """The bodies' parts at every node of ``mesh`` and what is not modelled.

    **Arguments:** ``sun`` (the light's unit direction of travel, components), ``ray`` (the
    refracted rays, components ``(n, n)``), ``occluders`` (a tuple), ``depth`` (the floor's,
    m). **Returns:** ``(parts, problems)``: a list of :class:`Part` and a list of ``(flag,
    message)``.
    """
    x, y = mesh.coords()
    o = (x, y, mesh.h)
    top, low = jnp.max(mesh.h), jnp.min(mesh.h)
    out = []
    above_low, below_high, cap = [], [], []
    for occ in occluders:
        z_lo, z_hi = occ.z_range()
        level = occ.level
        if level in ("above", "crossing"):
            p = _part_values(occ, o, sun, top if level == "crossing" else None, None)
            out.append(p)
            (cap if level == "crossing" else above_low).append(p.bad if level == "crossing" else z_lo <= top)
        if level in ("below", "crossing"):
            p = _part_values(occ, o, ray, None, low if level == "crossing" else None)
            out.append(p)
            if level == "crossing":
                cap.append(p.bad)
            else:
                below_high.append(z_hi >= low)
        if level in ("below", "crossing"):
            below_high.append(z_lo < -depth)
    any_ = lambda flags: jnp.any(jnp.stack(flags)) if flags else jnp.zeros((), bool)  # noqa: E731
    problems = [(any_(above_low), ABOVE_LOW), (any_(below_high), BELOW_HIGH), (any_(cap), CAP_IN_BAND)]
    return out, problems


# --- clipping in the beams' barycentric coordinates ----------------------------------------


def interval(fa, fb):
    """The blocked interval ``[lo, hi]`` of the segments ``t in [0, 1]`` along which the
    constraints go from ``fa`` to ``fb`` (``(..., k)``, blocked where all are >= 0): Liang-Barsky
    over the last axis. Empty intervals come back as ``lo = hi = 1``."""
    den = fa - fb
    t = fa / jnp.where(den != 0, den, 1.0)
    enter = (fa < 0) & (fb >= 0)
    leave = (fa >= 0) & (fb < 0)
    lo = jnp.maximum(jnp.max(jnp.where(enter, t, 0.0), axis=-1), 0.0)
    hi = jnp.minimum(jnp.min(jnp.where(leave, t, 1.0), axis=-1), 1.0)
    ok = ~jnp.any((fa < 0) & (fb < 0), axis=-1) & (lo < hi)
    return _once(jnp.where(ok, lo, 1.0), jnp.where(ok, hi, 1.0))


def complement(intervals):
    """The pieces of ``[0, 1]`` outside the union of ``intervals`` (a list of ``(lo, hi)``):
    ``2 len + 1`` candidate pieces ``(t0, t1, on)`` between the sorted end points, the first
    starting at 0."""
    zero = jnp.zeros_like(intervals[0][0])
    pts = jnp.sort(jnp.stack([zero, zero + 1.0] + [v for iv in intervals for v in iv], axis=-1), axis=-1)
    out = []
    for i in range(pts.shape[-1] - 1):
        a, b = pts[..., i], pts[..., i + 1]
        mid = 0.5 * (a + b)
        dark = jnp.zeros(a.shape, bool)
        for lo, hi in intervals:
            dark = dark | ((lo < mid) & (mid < hi))
        out.append((a, b, (b > a) & ~dark))
    return [(*_once(a, b), on) for a, b, on in out]


def boundary(fv):
    """The edges of the blocked polygon of one part inside triangles whose vertices have the
    constraint values ``fv`` ``(C, 3, k)``: for each constraint, the segment of its zero line
    inside the triangle and the other constraints' half planes, oriented counter-clockwise
    round the polygon in the barycentric coordinates ``beta = (beta1, beta2)``.

    **Returns:** ``(b0, b1, valid)``: ends ``(C, k, 2)`` and ``(C, k)``.
    """
    f0 = fv[:, 0, :]
    g1, g2 = fv[:, 1, :] - f0, fv[:, 2, :] - f0
    gg = g1 * g1 + g2 * g2
    ok = gg > 0
    inv = 1.0 / jnp.where(ok, gg, 1.0)
    p1, p2 = -f0 * g1 * inv, -f0 * g2 * inv  # the zero line's point nearest beta = 0
    dn = jnp.sqrt(jnp.where(ok, gg, 1.0))
    d1, d2 = g2 / dn, -g1 / dn  # the blocked side (+g) on the left
    # every other constraint l along the line of k: c0 + s c1  (C, k, l)
    c0 = f0[:, None, :] + g1[:, None, :] * p1[..., None] + g2[:, None, :] * p2[..., None]
    c1 = g1[:, None, :] * d1[..., None] + g2[:, None, :] * d2[..., None]
    k = fv.shape[-1]
    self_ = jnp.asarray(np.eye(k, dtype=bool))[None]
    # and the triangle's sides beta1 >= 0, beta2 >= 0, 1 - beta1 - beta2 >= 0
    t0 = jnp.stack([p1, p2, 1.0 - p1 - p2], axis=-1)
    t1 = jnp.stack([d1, d2, -d1 - d2], axis=-1)
    c0 = jnp.concatenate([jnp.where(self_, 1.0, c0), t0], axis=-1)
    c1 = jnp.concatenate([jnp.where(self_, 0.0, c1), t1], axis=-1)
    s = -c0 / jnp.where(c1 != 0, c1, 1.0)
    big = jnp.asarray(jnp.finfo(fv.dtype).max, fv.dtype)
    s_lo = jnp.max(jnp.where(c1 > 0, s, -big), axis=-1)
    s_hi = jnp.min(jnp.where(c1 < 0, s, big), axis=-1)
    valid = ok & ~jnp.any((c1 == 0) & (c0 < 0), axis=-1) & (s_lo < s_hi)
    s_lo, s_hi = jnp.where(valid, s_lo, 0.0), jnp.where(valid, s_hi, 0.0)
    b0 = jnp.stack([p1 + s_lo * d1, p2 + s_lo * d2], axis=-1)
    b1 = jnp.stack([p1 + s_hi * d1, p2 + s_hi * d2], axis=-1)
    return *_once(b0, b1), valid


def _at(fv, b):
    """Values ``(C, k, l)`` of the affine functions with vertex values ``fv`` ``(C, 3, l)`` at
    the barycentric points ``b`` ``(C, k, 2)``."""
    f0 = fv[:, None, 0, :]
    return f0 + b[..., 0:1] * (fv[:, None, 1, :] - f0) + b[..., 1:2] * (fv[:, None, 2, :] - f0)


def lit_outline(fvs):
    """The lit part of triangles (``fvs``: per part, the constraint values ``(C, 3, k)`` at
    their vertices) as the pieces of the parts' polygon edges outside the other parts, in
    barycentric coordinates: a list of ``(b0, b1, on)`` (``(C, k, 2)``, ``(C, k)``; the lit side
    on the right), and the triangles' lit shares (``(C,)``, from Green's theorem on the
    boundary of the lit part)."""
    pieces = []
    for j, fv in enumerate(fvs):
        b0, b1, valid = boundary(fv)
        others = [interval(_at(fo, b0), _at(fo, b1)) for i, fo in enumerate(fvs) if i != j]
        if not others:
            pieces.append((b0, b1, valid))
            continue
        for t0, t1, on in complement(others):
            pieces.append((b0 + t0[..., None] * (b1 - b0), b0 + t1[..., None] * (b1 - b0), valid & on))
    # 2 x lit area: the lit pieces of the edge v1 -> v2 (points (1 - t, t)) minus the pieces above
    share = sum(jnp.where(on, t1 - t0, 0.0) for t0, t1, on in complement([interval(fv[:, 1], fv[:, 2]) for fv in fvs]))
    for b0, b1, on in pieces:
        share = share - jnp.sum(jnp.where(on, b0[..., 0] * b1[..., 1] - b0[..., 1] * b1[..., 0], 0.0), axis=-1)
    return pieces, share


# --- the floor's mesh --------------------------------------------------------------------------


class UnderShadow(NamedTuple):
    """The bodies' shadows on a mesh (any number of bodies, above or under the water).

    - `corners`: per body part, its values at the cells' corners 00, 01, 11, 10 (each
      ``(n^2, k)``, :class:`Part`);
    - `full`: ``(2, n^2)`` a part blocks all of the cell's triangle T1 (row 0) or T2 (row 1);
    - `idx`, `live`: ``(C,)`` the buffered outline beams (``row * n^2 + cell``) and which are;
    - `pieces`: their lit outline in their barycentric coordinates (:func:`lit_outline`);
    - `lit1`, `lit2`: ``(n, n)`` the lit shares of the cells' triangles T1 and T2;
    - `problems`: a list of ``(flag, message)``: what is not modelled;
    - `above`: nothing in `problems` holds (the name of :class:`jaxcaustics._shadows.SurfaceShadow`'s flag).
    """

    corners: list
    full: jnp.ndarray
    idx: jnp.ndarray
    live: jnp.ndarray
    pieces: list
    lit1: jnp.ndarray
    lit2: jnp.ndarray
    problems: list
    above: jnp.ndarray


TRIANGLES = ((0, 1, 2), (0, 2, 3))  # T1 = 00, 01, 11; T2 = 00, 11, 10 (corner indices)


def surface_shadow(mesh, sun, ray, occluders, depth) -> UnderShadow:
    """:class:`UnderShadow` of ``occluders`` on ``mesh`` (see :func:`parts`), with the beams
    on the outlines gathered."""
    ps, problems = parts(mesh, sun, ray, occluders, depth)
    n = mesh.n
    corners = [[_once(c.reshape(n * n, -1)) for c in cell_corners(p.f)] for p in ps]
    full = jnp.zeros((2, n * n), bool)
    touched = jnp.zeros((2, n * n), bool)
    for c in corners:
        fv = jnp.stack([jnp.stack([c[v] for v in tv], axis=1) for tv in TRIANGLES])  # (2, n^2, 3, k)
        inside = jnp.all(fv >= 0, axis=(-2, -1))
        out = jnp.any(jnp.all(fv < 0, axis=-2), axis=-1)
        full, touched = full | inside, touched | (~inside & ~out)
    _, cell_ok = bounded_cells(n)
    outline = (touched & ~full & cell_ok.reshape(1, n * n)).reshape(-1)
    cap = capacity(n)
    (idx,) = jnp.nonzero(outline, size=cap, fill_value=0)
    count = jnp.sum(outline.astype(jnp.int32))
    live = jnp.arange(cap) < count
    problems = problems + [(count > cap, OUTLINE_FULL)]
    bad = jnp.any(jnp.stack([f for f, _ in problems]))
    tri, cell = idx // (n * n), idx % (n * n)
    vid = jnp.where(tri[:, None] == 0, jnp.asarray([0, 1, 2]), jnp.asarray([0, 2, 3]))  # (C, 3)
    pieces, share = lit_outline([jnp.stack(c)[vid, cell[:, None]] for c in corners])  # (C, 3, k) each
    lit = jnp.where(full, 0.0, 1.0).reshape(-1)
    lit = lit.at[jnp.where(live, idx, 2 * n * n)].set(share, mode="drop").reshape(2, n, n)
    return UnderShadow(corners, full, idx, live, pieces, lit[0], lit[1], problems, ~bad)


def capacity(n: int) -> int:
    """Outline beams buffered on an ``n x n`` mesh: ``OUTLINE_BEAMS n + 64`` (an outline as long
    as the square's perimeter crosses at most about ``11.3 n`` beams)."""
    return min(2 * n * n, OUTLINE_BEAMS * n + 64)


def shadow_bytes(occluders, count: int, itemsize: int) -> int:
    """Bytes (forward and gradient) the shadows of ``occluders`` add to a render on a
    ``count x count`` mesh: per node the parts' values and the mesh edges' pieces, per outline
    beam the polygon clipping (``k x (k + 3)`` per part of ``k`` normals)."""
    ks = []
    for occ in occluders:
        k = getattr(occ, "sides", None)
        crossing = getattr(occ, "level", "above") == "crossing"
        ks += [6 if k is None else (2 * k if crossing else k)] * (2 if crossing else 1)
    j = len(ks)
    per_node = 3 * (2 * j + 1) * 7 + 8 * sum(ks)
    # fitted: a pencil across the surface and a box under it on a 64^2 mesh, float32, forward and
    # gradient: XLA's temporaries 1109 MiB beyond the plain render's, this estimate 1264 MiB
    per_beam = sum(k * (k + 3) * 5 + k * (2 * j - 1) * 7 for k in ks)
    return 2 * 3 * itemsize * (per_node * count * count + per_beam * capacity(count))


def rasterise_beams(nodes, e1, e2, *, divisions: int, resolution: int, periodic: bool, wrap: bool,
                    fast_only: bool = False, shadow: UnderShadow):
    """:func:`jaxcaustics._raster_mesh.rasterise_beams` (same arguments and results) of a
    bounded mesh on a bounded map (``periodic`` and ``wrap`` must be False) with the lit parts
    of the beams only (``shadow``, an :class:`UnderShadow`; `e1`, `e2` the unshadowed beams'
    energies)."""
    if periodic or wrap:
        raise ValueError("surface: shadows of occluders are modelled on a bounded surface (periodic=False)")
    m = resolution
    bx, by, fx, fy, dbx, dby = nodes
    n = fx.shape[0]
    (c00, c01, c11, c10), (i1, i2), (ok1, ok2) = beam_intensities(fx, fy, dbx, dby, e1, e2, m, divisions)
    valid, cell_ok = bounded_cells(n)
    cH = jnp.where(valid[None, :], i1 - _raster.roll(i2, 1, 0), 0.0)
    cV = jnp.where(valid[:, None], _raster.roll(i1, 1, 1) - i2, 0.0)
    cD = jnp.where(cell_ok, i2 - i1, 0.0)
    step = m / divisions
    window = 1 if step <= 0.5 else (2 if step <= 1 else int(np.ceil(1.5 * step)))
    across = max(1, int(np.ceil(window - step)))
    families = ((c01, cH, (window, across), 1), (c10, cV, (across, window), 3), (c11, cD, (window, window), 2))
    ebx, eby, x0, y0, *ends = _raster.materialise(
        bx.ravel(), by.ravel(), fx.ravel(), fy.ravel(), *[a.ravel() for e, c, _, _ in families for a in (e[0], e[1], -c)])
    corners = shadow.corners

    # the mesh edges' lit pieces: the first (from the start node) windowed, the others chunked
    firsts, extra = [], []
    for (x1, y1, w), (_, _, span, end) in zip([ends[3 * k:3 * k + 3] for k in range(3)], families):
        dx, dy = x1 - x0, y1 - y0
        pieces = complement([interval(c[0], c[end]) for c in corners])
        t0, t1, on = pieces[0]
        firsts.append((x0 + t1 * dx, y0 + t1 * dy, jnp.where(on, w, 0.0), span))
        for t0, t1, on in pieces[1:]:
            extra.append((ebx, eby, x0 + t0 * dx, y0 + t0 * dy, x0 + t1 * dx, y0 + t1 * dy, jnp.where(on, w, 0.0)))

    # the beams on an outline: their parts' polygon edges
    idx, live = shadow.idx, shadow.live
    tri, cell = idx // (n * n), idx % (n * n)
    vid = jnp.where(tri[:, None] == 0, jnp.asarray([0, 1, 2]), jnp.asarray([0, 2, 3]))  # (C, 3)
    px = jnp.stack([a.ravel() for a in (c00[0], c01[0], c11[0], c10[0])])[vid, cell[:, None]]  # (C, 3)
    py = jnp.stack([a.ravel() for a in (c00[1], c01[1], c11[1], c10[1])])[vid, cell[:, None]]
    inten = jnp.where(live, jnp.where(tri == 0, i1.ravel()[cell], i2.ravel()[cell]), 0.0)
    cbx, cby = ebx[cell], eby[cell]
    for b0, b1, on in shadow.pieces:
        k = b0.shape[1]
        ends_ = [(px[:, :1] + b[..., 0] * (px[:, 1:2] - px[:, :1]) + b[..., 1] * (px[:, 2:3] - px[:, :1]),
                  py[:, :1] + b[..., 0] * (py[:, 1:2] - py[:, :1]) + b[..., 1] * (py[:, 2:3] - py[:, :1])) for b in (b0, b1)]
        w = jnp.where(on, inten[:, None], 0.0)
        rep = lambda a: jnp.repeat(a, k)  # noqa: E731
        extra.append((rep(cbx), rep(cby), ends_[0][0].ravel(), ends_[0][1].ravel(), ends_[1][0].ravel(),
                      ends_[1][1].ravel(), w.ravel()))

    dep, csum, longs = 0.0, 0.0, []
    for x1, y1, wgt, (sx, sy) in firsts:
        is_long = (wgt != 0) & ((jnp.abs(x1 - x0) > sx) | (jnp.abs(y1 - y0) > sy))
        d, cs = accumulate_fast(ebx, eby, x0, y0, x1, y1, jnp.where(is_long, 0.0, wgt), m, False, (sx, sy))
        dep, csum = dep + d, csum + cs
        longs.append((x1, y1, wgt, is_long))
    x1, y1, wgt, is_long = (jnp.concatenate(a) for a in zip(*longs))
    ex = tuple(_once(jnp.concatenate(a)) for a in zip(*extra))
    flags = jnp.concatenate([is_long, ex[-1] != 0])
    deg1, deg2 = ~ok1 & cell_ok, ~ok2 & cell_ok
    if fast_only:
        needs = jnp.any(flags) | jnp.any(deg1) | jnp.any(deg2)
        return _raster.resolve(dep, csum, m, False), needs
    starts = [jnp.concatenate([jnp.tile(a, 3), e]) for a, e in zip((ebx, eby, x0, y0), ex[:4])]
    rest = [jnp.concatenate([a, e]) for a, e in zip((x1, y1, wgt), ex[4:])]
    dep_l, csum_l = _raster_long.long_edges(*starts, *rest, flags, m, False)
    img = _raster.resolve(dep + dep_l, csum + csum_l, m, False)
    e1, e2 = e1 * shadow.lit1, e2 * shadow.lit2  # the degenerate triangles' deposits: their lit parts
    return img + _splat_degenerate((fx, fy, dbx, dby), bx, by, e1, e2, deg1, deg2, m, False), None


def problems_of(shadow, default: str):
    """``(index, messages)``: the first of the shadow's problems that holds (an int array) and
    all their messages; ``default`` for the one flag of a :class:`jaxcaustics._shadows.SurfaceShadow`."""
    if not isinstance(shadow, UnderShadow):
        return jnp.zeros((), jnp.int32), (default,)
    flags = jnp.stack([f for f, _ in shadow.problems])
    return jnp.argmax(flags).astype(jnp.int32), tuple(msg for _, msg in shadow.problems)


def general(occluders) -> bool:
    """Whether ``occluders`` need this module (anything but one box above the water)."""
    occluders = tuple(occluders)
    return not (len(occluders) == 1 and isinstance(occluders[0], Box) and occluders[0].level == "above")


def check_occluders(occluders):
    """ValueErrors naming `occluders` for what is not an occluder this module models."""
    for i, occ in enumerate(occluders):
        _checks.instance(f"occluders[{i}]", occ, AbstractOccluder, "a jaxcaustics occluder (Box, Cylinder)")
        for name in ("support", "normals", "z_range"):
            if not callable(getattr(occ, name, None)):
                raise ValueError(f"occluders[{i}]: a {type(occ).__name__} has no {name}(); only jc.Box and "
                                 "jc.Cylinder are modelled under the water or with other occluders")

