"""Reflection from parametric specular patches that are not height fields: the coffee cup's
nephroid (Watt 1990's beams, reflected instead of refracted).

A patch (:class:`~jaxcaustics._bases.AbstractSpecularPatch`: :class:`CylinderWall`,
:class:`PlaneMirror`) is sampled on a ``(u, v)`` node grid of points and exact unit normals.
Every grid cell is split into two specular triangles along its (0,0)-(1,1) diagonal, as the
water's mesh is (T1 = 00 -> 01 -> 11, T2 = 00 -> 11 -> 10; u + 1 is the column, v + 1 the row).
Each triangle is a beam:

- its power is ``E0 |A · d| · ρ``: ``A`` the flat triangle's area vector (so ``|A · d|`` is
  exactly the beam's cross-section, Watt's ``(N·L) AreaSpec``), ``d`` the sun's direction of
  travel, ``ρ`` the mean reflectance of its vertices (a constant, times the unpolarised Fresnel
  reflectance of a dielectric of index ``fresnel_ior`` when given);
- the sun's ray reflects at each vertex about the exact vertex normal (:func:`jaxcaustics.reflect`)
  and is followed to the receiver's plane (a :class:`jaxcaustics.Rect`); the three points are
  the caustic triangle, over which the power spreads uniformly (Watt's intensity
  ``power / AreaCaus``), integrated exactly over every pixel by the triangle rasteriser
  (:func:`jaxcaustics._raster.rasterise_triangles`; a caustic triangle without area is a point
  deposit of its power at its centroid, :func:`jaxcaustics._raster.splat_points`).

Only the lit part of a beam reflects: where the normal faces the light (``N · d < 0``), where
(with ``shadows``) the sun's ray reaches the patch without crossing it elsewhere (the near wall
of a cup shadows the lower part of the far wall), and where the reflected ray reaches the
receiver's plane without meeting the patch again. A ray that meets the patch again would be
reflected a second time: that is out of scope, its light is dropped (one reflection only). Each
condition is a margin per vertex (``-N · d`` and the patch's ``clearance``, a signed length),
and every beam is cut along the least of them, each linear over the triangle and scaled to a
distance in its barycentric coordinates (the pool's cut of beams at the walls): the kept piece
carries the beam's intensity, so its power is the beam's share and the edges of the lit part are
resolved to O(h²). A beam with a ray that never reaches the plane going towards it (``s >= 0``,
no farther than ``MAX_TRAVEL`` receiver sizes from its centre) is dropped whole.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from . import _budget, _checks, _raster
from ._bases import AbstractSpecularPatch
from ._optics import fresnel_xyz, reflect, refract_xyz
from ._receivers import Rect, _clip
from ._scene import Sun, concrete

MAX_TRAVEL = 64.0  # (receiver sizes, |u| + |v|) from the receiver's centre beyond which a ray is dropped


def _dtype(*values):
    """The float dtype of a patch: float64 if any concrete argument is, else the default float."""
    kinds = [c.dtype for c in (concrete(v) for v in values) if c is not None and c.dtype.kind == "f"]
    traced = [v.dtype for v in values if concrete(v) is None and hasattr(v, "dtype")]
    return jnp.result_type(float, *kinds, *traced)


def _resolution(value, names):
    if not (isinstance(value, tuple | list) and len(value) == 2):
        raise ValueError(f"resolution must be a pair {names}, got {value!r}")
    return tuple(_checks.integer("resolution", k, 2) for k in value)


def _scalar(name, value):
    v = concrete(value)
    if v is not None:
        if v.ndim != 0:
            raise ValueError(f"{name} must be a scalar, got shape {v.shape}")
        _checks._real_kind(name, v)
        if not np.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v.item()!r}")
    elif jnp.ndim(value) != 0:
        raise ValueError(f"{name} must be a scalar, got shape {jnp.shape(value)}")


class CylinderWall(AbstractSpecularPatch):
    """The inside wall of a vertical cylinder (a cup of radius ``radius``): the mirror surface
    ``P(φ, z) = (cx + R cos φ, cy + R sin φ, z)`` for ``φ`` in ``arc``, ``z0 <= z <= z1``, its
    normal pointing to the axis, ``(-cos φ, -sin φ, 0)``.

    **Arguments:** `radius` (m), `z0`, `z1` (m, the wall's bottom and top, ``z0 < z1``),
    `resolution` ``(n_phi, n_z)`` (nodes along φ, the columns, and along z, the rows; each
    ``>= 2``; static), `arc` ``(φ0, φ1)`` (radians, ``0 < φ1 - φ0 <= 2π``; default the whole
    circle), `center` ``(cx, cy)`` of the axis (m). Radius, heights, arc and centre may be traced
    (differentiable); the nodes include both ends of the arc.
    """

    radius: jnp.ndarray
    z0: jnp.ndarray
    z1: jnp.ndarray
    arc: jnp.ndarray
    center: jnp.ndarray
    resolution: tuple = eqx.field(static=True)

    def __init__(self, radius, z0, z1, resolution=(256, 32), arc=(-np.pi, np.pi), center=(0.0, 0.0)):
        _checks.length("radius", radius)
        _scalar("z0", z0)
        _scalar("z1", z1)
        c0, c1 = concrete(z0), concrete(z1)
        if c0 is not None and c1 is not None and not float(c0) < float(c1):
            raise ValueError(f"z1 must exceed z0 (the wall's top above its bottom), got z0={float(c0)!r}, z1={float(c1)!r}")
        _checks.vector("arc", arc, 2)
        ca = concrete(arc)
        if ca is not None and not 0.0 < float(ca[1]) - float(ca[0]) <= 2 * np.pi * (1 + 1e-12):
            raise ValueError(f"arc must be (phi0, phi1) radians with 0 < phi1 - phi0 <= 2 pi, got {ca.tolist()!r}")
        _checks.vector("center", center, 2)
        self.resolution = _resolution(resolution, "(n_phi, n_z)")
        dt = _dtype(radius, z0, z1, arc, center)
        self.radius, self.z0, self.z1 = (jnp.asarray(a, dt) for a in (radius, z0, z1))
        self.arc, self.center = jnp.asarray(arc, dt), jnp.asarray(center, dt)

    def sample(self):
        """``(points, normals)``, each ``(n_z, n_phi, 3)``: node ``(i, j)`` at
        ``φ_j = φ0 + j (φ1 - φ0)/(n_phi - 1)``, ``z_i = z0 + i (z1 - z0)/(n_z - 1)``."""
        n_phi, n_z = self.resolution
        dt = self.radius.dtype
        phi = self.arc[0] + (self.arc[1] - self.arc[0]) * jnp.linspace(0.0, 1.0, n_phi, dtype=dt)
        z = self.z0 + (self.z1 - self.z0) * jnp.linspace(0.0, 1.0, n_z, dtype=dt)
        c, s = jnp.cos(phi), jnp.sin(phi)
        shape = (n_z, n_phi)
        pts = jnp.stack([jnp.broadcast_to(self.center[0] + self.radius * c, shape),
                         jnp.broadcast_to(self.center[1] + self.radius * s, shape),
                         jnp.broadcast_to(z[:, None], shape)], axis=-1)
        nrm = jnp.stack([jnp.broadcast_to(-c, shape), jnp.broadcast_to(-s, shape), jnp.zeros(shape, dt)], axis=-1)
        return pts, nrm

    def clearance(self, points, directions, lengths):
        """A segment from a point ``p`` of the wall heading inwards leaves the circle at
        ``t* = -2 (p - c)·r_h / |r_h|²`` (the chord) and meets the wall there unless it ends
        first, or the chord's end lies above ``z1``, below ``z0`` or off the arc. The clearance is
        the largest of ``t* - length``, ``(z* - z1)/|r_z|``, ``(z0 - z*)/|r_z|`` and the distance
        off the arc over ``|r_h|``: each a length along the ray, so that two that vanish together
        (the wall's bottom on the receiver's plane) are the same linear function there. A segment
        heading outwards meets the wall at once (``t* = 0``: the limit of grazing rays, so the
        clearance is continuous there); a vertical one is clear (``R``)."""
        dx = points[..., 0] - self.center[0]
        dy = points[..., 1] - self.center[1]
        rx, ry, rz = directions[..., 0], directions[..., 1], directions[..., 2]
        rh2 = rx * rx + ry * ry
        b = dx * rx + dy * ry
        slanted = rh2 > 0
        t = jnp.where(slanted, jnp.maximum(-2.0 * b / jnp.where(slanted, rh2, 1.0), 0.0), 0.0)
        z = points[..., 2] + t * rz
        tilt = jnp.abs(rz) > 1e-12  # a horizontal ray's height never changes: 1e12 x its offset
        inv_z = jnp.where(tilt, 1.0 / jnp.where(tilt, jnp.abs(rz), 1.0), 1e12)
        inv_h = 1.0 / jnp.sqrt(jnp.where(slanted, rh2, 1.0))
        terms = [(z - self.z1) * inv_z, (self.z0 - z) * inv_z]
        if lengths is not None:
            terms.append(t - lengths)
        span = self.arc[1] - self.arc[0]
        rel = jnp.remainder(jnp.arctan2(dy + t * ry, dx + t * rx) - self.arc[0], 2 * np.pi)
        off_arc = self.radius * jnp.minimum(rel - span, 2 * np.pi - rel) * inv_h  # > 0 off the arc
        terms.append(jnp.where(span >= 2 * np.pi * (1 - 1e-12), -jnp.inf, off_arc))  # the whole circle: no end
        out = terms[0]
        for term in terms[1:]:
            out = jnp.maximum(out, term)
        return jnp.where(slanted, out, self.radius)


class PlaneMirror(AbstractSpecularPatch):
    """A flat mirror: the parallelogram ``origin + a u + b v``, ``a, b`` in ``[0, 1]``, reflecting
    on the side of ``u × v``.

    **Arguments:** `origin`, `u`, `v` (m, 3-vectors; ``u``, ``v`` not parallel), `resolution`
    ``(n_u, n_v)`` (nodes along ``u``, the columns, and ``v``, the rows; each ``>= 2``; static).
    """

    origin: jnp.ndarray
    u: jnp.ndarray
    v: jnp.ndarray
    resolution: tuple = eqx.field(static=True)

    def __init__(self, origin, u, v, resolution=(2, 2)):
        for name, val in (("origin", origin), ("u", u), ("v", v)):
            _checks.vector(name, val, 3)
        cu, cv = concrete(u), concrete(v)
        if cu is not None and cv is not None:
            cu, cv = np.asarray(cu, float), np.asarray(cv, float)
            if not np.linalg.norm(np.cross(cu, cv)) > 1e-12 * np.linalg.norm(cu) * np.linalg.norm(cv) or not (
                    np.linalg.norm(cu) > 0 and np.linalg.norm(cv) > 0):
                raise ValueError(f"u and v must span a parallelogram (non-zero, not parallel), got u={cu.tolist()}, "
                                 f"v={cv.tolist()}")
        self.resolution = _resolution(resolution, "(n_u, n_v)")
        dt = _dtype(origin, u, v)
        self.origin, self.u, self.v = (jnp.asarray(a, dt) for a in (origin, u, v))

    def sample(self):
        """``(points, normals)``, each ``(n_v, n_u, 3)``: node ``(i, j)`` at
        ``origin + j/(n_u - 1) u + i/(n_v - 1) v``; the normal ``(u × v)/|u × v|``."""
        n_u, n_v = self.resolution
        dt = self.origin.dtype
        a = jnp.linspace(0.0, 1.0, n_u, dtype=dt)[None, :, None]
        b = jnp.linspace(0.0, 1.0, n_v, dtype=dt)[:, None, None]
        pts = self.origin[None, None, :] + a * self.u[None, None, :] + b * self.v[None, None, :]
        n = jnp.cross(self.u, self.v)
        n = n / jnp.sqrt(jnp.sum(n * n))
        return pts, jnp.broadcast_to(n, pts.shape)

    def clearance(self, points, directions, lengths):
        """A plane never meets a segment that leaves it again: 1 m everywhere."""
        return jnp.ones(points.shape[:-1], points.dtype)


class ReflectionResult(NamedTuple):
    """Output of :func:`reflection_render` (and :func:`reflection_core`).

    - `irradiance`: ``(rows, cols)`` mean irradiance per pixel of the receiver (W/m² for E0 in
      W/m²), the :class:`Rect` convention.
    - `reflected`: power (W) reflected by the beams whose vertices are all lit (times the
      reflectance).
    - `reaching`: the part of ``reflected`` in beams whose three rays all reach the receiver's
      plane on their first reflection (the rest meets the patch again or never reaches it).
    - `received`: the power on the receiver's rectangle (``sum(irradiance) * pixel area``).
    """

    irradiance: jnp.ndarray
    reflected: jnp.ndarray
    reaching: jnp.ndarray
    received: jnp.ndarray


def _comp(a):
    return [a[..., k] for k in range(3)]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _receiver_frame(receiver: Rect):
    """NumPy floats of the receiver: origin, unit normal, the dual basis of ``(u, v)`` (so that
    ``(q - origin)·u* = a`` for ``q = origin + a u + b v``), its centre and size."""
    o, u, v = (np.asarray(a, float) for a in (receiver.origin, receiver.u, receiver.v))
    n = np.cross(u, v)
    area = float(np.linalg.norm(n))
    if not area > 0:
        raise ValueError(f"receiver: u and v must span a rectangle, got u={u.tolist()}, v={v.tolist()}")
    gram = np.array([[u @ u, u @ v], [u @ v, v @ v]])
    dual = np.linalg.solve(gram, np.stack([u, v]))  # rows u*, v*
    floats = lambda a: tuple(float(x) for x in a)
    return (floats(o), floats(n / area), floats(dual[0]), floats(dual[1]), floats(o + 0.5 * (u + v)),
            float(np.linalg.norm(u) + np.linalg.norm(v)), area)


def _unit_margin(g):
    """A margin's values ``(T, 3)`` at each triangle's vertices divided by the norm of its
    gradient in the triangle's barycentric coordinates (the same zero; a margin constant on a
    triangle becomes ``±1e6``: far from any zero)."""
    g1, g2 = g[:, 1] - g[:, 0], g[:, 2] - g[:, 0]
    nn = g1 * g1 + g2 * g2
    ok = nn > 0
    inv = jnp.where(ok, 1.0 / jnp.sqrt(jnp.where(ok, nn, 1.0)), 0.0)
    return jnp.where(ok[:, None], g * inv[:, None], jnp.where(g >= 0, 1e6, -1e6))


def _positive_share(f):
    """The share of each triangle where the affine function with vertex values ``f`` ``(T, 3)``
    is ``>= 0`` (closed form: ``fa² / ((fa - fb)(fa - fc))`` for the one vertex on its own side)."""
    pos = f >= 0
    count = jnp.sum(pos.astype(jnp.int32), axis=-1)
    odd = jnp.where(pos[:, 0] != pos[:, 1], jnp.where(pos[:, 0] != pos[:, 2], 0, 1), 2)  # the vertex on its own side
    fa = jnp.take_along_axis(f, odd[:, None], axis=-1)[:, 0]
    fb = jnp.take_along_axis(f, ((odd + 1) % 3)[:, None], axis=-1)[:, 0]
    fc = jnp.take_along_axis(f, ((odd + 2) % 3)[:, None], axis=-1)[:, 0]
    mixed = (count == 1) | (count == 2)
    den = jnp.where(mixed, (fa - fb) * (fa - fc), 1.0)
    corner = jnp.where(mixed, fa * fa / den, 0.0)
    return jnp.where(count == 3, 1.0, jnp.where(count == 1, corner, jnp.where(count == 2, 1.0 - corner, 0.0)))


def reflection_bytes(patch, receiver, itemsize: int) -> int:
    """Peak bytes (forward and gradient) of :func:`reflection_render` for ``patch`` onto
    ``receiver``: per beam triangle and per map pixel, per byte of the float type (fitted to
    XLA's buffer sizes of the float64 gradient, see the README's reflection section)."""
    n_u, n_v = patch.resolution
    rows, cols = receiver.resolution
    m = max(rows, cols)
    tris = 2 * (n_u - 1) * (n_v - 1)
    return int(itemsize * (PER_TRIANGLE * tris + _budget.PER_PIXEL * m * m) + _budget.FIXED)


# bytes per beam triangle per byte of the float type: XLA's buffers (arguments + outputs + temporaries)
# of the float64 gradient of a cup's map measured 495-558 per triangle (128 x 16 to 512 x 64 nodes,
# 64^2 and 256^2 maps), the forward 44-91
PER_TRIANGLE = 640.0


def reflection_core(patch, sun, receiver, *, reflectance=1.0, fresnel_ior=None, shadows: bool = True,
                    span: int = 2, memory_budget=None) -> ReflectionResult:
    """The light of ``sun`` reflected by ``patch`` onto ``receiver`` (one reflection; traceable:
    :func:`reflection_render` is this, compiled once per patch structure and size).

    **Arguments:**

    - `patch`: an :class:`~jaxcaustics._bases.AbstractSpecularPatch` (:class:`CylinderWall`,
      :class:`PlaneMirror`).
    - `sun`: a :class:`jaxcaustics.Sun` (direction of travel, ``E0``).
    - `receiver`: a :class:`jaxcaustics.Rect` (its map: ``map[i, j]`` the mean over
      ``origin + [j, j+1]/cols · u + [i, i+1]/rows · v``). Rays deposit where they cross its
      plane going towards it, from either side.
    - `reflectance`: the patch's reflectance, in ``[0, 1]`` (default 1: a perfect mirror).
    - `fresnel_ior`: None, or the refractive index of a dielectric (a glaze: 1.5): the
      reflectance is multiplied by the unpolarised Fresnel reflectance at each vertex.
    - `shadows`: the patch shadows itself (a vertex the sun reaches only through the patch is
      dark); default True.
    - `span` (static): caustic edges up to this many pixels take the rasteriser's windowed path,
      longer ones its chunked loops (the same result).
    - `memory_budget`: bytes or ``"8G"`` (:mod:`jaxcaustics._budget`); a larger estimate raises
      ``ValueError`` before anything is allocated.

    **Returns:** a :class:`ReflectionResult`. Works under ``jit``, ``grad`` and ``vmap``.
    """
    _checks.instance("patch", patch, AbstractSpecularPatch, "a jaxcaustics specular patch (CylinderWall, PlaneMirror)")
    _checks.instance("sun", sun, Sun, "a jaxcaustics.Sun")
    _checks.instance("receiver", receiver, Rect, "a jaxcaustics.Rect")
    _checks.within("reflectance", reflectance, 0.0, 1.0, "")
    if jnp.ndim(reflectance) != 0:
        raise ValueError(f"reflectance must be a scalar, got shape {jnp.shape(reflectance)}")
    if fresnel_ior is not None:
        _checks.positive("fresnel_ior", fresnel_ior)
    if not isinstance(shadows, bool | np.bool_):
        raise ValueError(f"shadows must be True or False, got {shadows!r}")  # noqa: TRY004 (the library's convention)
    span = _checks.integer("span", span, 1)
    o, nr, us, vs, centre, extent, area = _receiver_frame(receiver)
    rows, cols = receiver.resolution
    m = max(rows, cols)
    n_u, n_v = patch.resolution
    pts, nrm = patch.sample()
    dt = pts.dtype
    _budget.check(f"reflecting a {n_u} x {n_v} patch onto a {rows} x {cols} map",
                  reflection_bytes(patch, receiver, max(jnp.dtype(dt).itemsize, 4)),
                  "the patch's resolution or the receiver's resolution", memory_budget)

    d = [sun.direction[k].astype(dt) for k in range(3)]
    e0 = sun.irradiance.astype(dt)
    p, n = _comp(pts), _comp(nrm)
    # --- vertices: lit, reflected, followed to the receiver's plane ---------------------------
    # margins (positive: the vertex passes), cut through the beams at their zeros: the lit side
    # (-N·d), the sun's ray reaching the vertex past the patch, the reflected ray reaching the plane
    nd = _dot(n, d)
    margins = [-nd]
    if shadows:
        margins.append(patch.clearance(pts, jnp.broadcast_to(-jnp.stack(d), pts.shape), None))
    r = _comp(reflect(jnp.broadcast_to(jnp.stack(d), pts.shape), nrm))
    rn = _dot(r, nr)
    ok = rn != 0
    s = jnp.where(ok, _dot([o[k] - p[k] for k in range(3)], nr) / jnp.where(ok, rn, 1.0), -1.0)
    toward = ok & (s >= 0)
    s = jnp.where(toward, s, 0.0)
    q = [a + s * b for a, b in zip(p, r)]
    near = _dot([a - c for a, c in zip(q, centre)], [a - c for a, c in zip(q, centre)]) <= (MAX_TRAVEL * extent) ** 2
    reach = toward & near
    margins.append(patch.clearance(pts, jnp.stack(r, axis=-1), s))
    rel = [a - c for a, c in zip(q, o)]
    px = jnp.where(reach, cols * _dot(rel, us), 0.0)  # pixels: x = column, y = row
    py = jnp.where(reach, rows * _dot(rel, vs), 0.0)
    refl = jnp.broadcast_to(jnp.asarray(reflectance, dt), nd.shape)
    if fresnel_ior is not None:
        eta = 1.0 / jnp.asarray(fresnel_ior, dt)
        t, tir = refract_xyz(d, n, eta)
        refl = refl * (1.0 - fresnel_xyz(d, n, t, eta, tir))

    # --- beams: two triangles per cell ---------------------------------------------------------
    def corners(a):  # 00, 01, 11, 10 of every cell
        return a[:-1, :-1], a[:-1, 1:], a[1:, 1:], a[1:, :-1]

    tris = ((0, 1, 2), (0, 2, 3))

    def per_tri(a):  # (T, 3) values at the triangles' vertices
        c = corners(a)
        return jnp.concatenate([jnp.stack([c[k].ravel() for k in t], axis=-1) for t in tris])

    pv = [per_tri(a) for a in p]
    e1 = [pv[k][:, 1] - pv[k][:, 0] for k in range(3)]
    e2 = [pv[k][:, 2] - pv[k][:, 0] for k in range(3)]
    av = [0.5 * (e1[1] * e2[2] - e1[2] * e2[1]), 0.5 * (e1[2] * e2[0] - e1[0] * e2[2]),
          0.5 * (e1[0] * e2[1] - e1[1] * e2[0])]
    power = e0 * jnp.abs(_dot(av, d)) * jnp.mean(per_tri(refl), axis=-1)
    # Each beam is cut by the margins' zeros, linear in its barycentric coordinates beta (as the
    # pool's beams are cut at the walls). One cut: each margin's affine interpolant is divided by
    # the norm of its gradient in beta (an estimate of the signed distance to its zero, in beta
    # units, still affine) and the smallest is taken at the vertices. Where one margin's zero
    # crosses a beam that is the exact cut of its interpolant; only beams within about a cell of
    # two zeros at once (a corner of the lit region) are cut along one line, an O(h²) area.
    count = power.shape[0]
    cut, lit_cut = None, None
    for k, g in enumerate(margins):
        gv = _unit_margin(per_tri(g))
        cut = gv if cut is None else jnp.minimum(cut, gv)
        if k == len(margins) - 2:
            lit_cut = cut
    one, zero = jnp.ones(count, dt), jnp.zeros(count, dt)
    pieces = _clip([[zero, zero], [one, zero], [zero, one]], [cut[:, k] for k in range(3)])
    frac = sum((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) for a, b, c in pieces)

    def at(vals, b):  # an affine function of beta from its values (T, 3) at the vertices
        return vals[:, 0] + b[0] * (vals[:, 1] - vals[:, 0]) + b[1] * (vals[:, 2] - vals[:, 0])

    go = jnp.all(per_tri(reach), axis=-1)  # rays that never reach the plane: the whole beam is dropped
    reflected = jnp.sum(power * _positive_share(lit_cut))
    power = jnp.where(go, power, 0.0)
    x3, y3 = per_tri(px), per_tri(py)
    ac = 0.5 * ((x3[:, 1] - x3[:, 0]) * (y3[:, 2] - y3[:, 0]) - (x3[:, 2] - x3[:, 0]) * (y3[:, 1] - y3[:, 0]))
    thr = (1e-9 if jnp.dtype(dt) == jnp.float64 else 1e-3) * rows * cols / count  # px²: a focus (see _raster_mesh)
    big = go & (jnp.abs(ac) > thr)
    inten = jnp.where(big, power / jnp.where(big, ac, 1.0), 0.0)  # the beam's intensity: uniform on its pieces
    verts = jnp.stack([jnp.stack([jnp.stack([at(x3, v), at(y3, v)], axis=-1) for v in tri], axis=-2)
                       for tri in pieces], axis=1)  # (T, pieces, 3, 2)
    img = _raster.rasterise_triangles(verts.reshape(-1, 3, 2), jnp.repeat(inten, len(pieces)), m, False,
                                      span=span)[:rows, :cols]
    # a caustic triangle without area (a focus on the receiver): its kept power at its centroid,
    # on the rectangle (a neighbour off it replaced by the nearest pixel on it, as on a square map)
    cx, cy = jnp.mean(x3, axis=-1), jnp.mean(y3, axis=-1)
    on = (cx >= 0) & (cx < cols) & (cy >= 0) & (cy < rows)
    dot = jnp.where(go & ~big & on, power * frac, 0.0)
    img = img + _raster.splat_points(jnp.minimum(cx, cols - 0.5), jnp.minimum(cy, rows - 0.5), dot, m, False)[:rows, :cols]
    pixel = area / (rows * cols)
    return ReflectionResult(img / pixel, reflected, jnp.sum(power * frac), jnp.sum(img))


_core_jit = eqx.filter_jit(reflection_core)


def reflection_render(patch, sun, receiver, *, reflectance=1.0, fresnel_ior=None, shadows: bool = True,
                      span: int = 2, memory_budget=None) -> ReflectionResult:
    """The light of ``sun`` reflected once by ``patch`` onto ``receiver``: a
    :class:`ReflectionResult` (see :func:`reflection_core` for the arguments). One compiled
    program per patch structure and size: the numbers travel as arrays, so a new reflectance or
    sun does not recompile; jit/grad/vmap safe."""
    _checks.within("reflectance", reflectance, 0.0, 1.0, "")
    if fresnel_ior is not None:
        _checks.positive("fresnel_ior", fresnel_ior)
    refl = jnp.asarray(reflectance, float)
    ior = None if fresnel_ior is None else jnp.asarray(fresnel_ior, float)
    return _core_jit(patch, sun, receiver, reflectance=refl, fresnel_ior=ior, shadows=shadows, span=span,
                       memory_budget=memory_budget)


def reflection_map(patch, sun, receiver, *, reflectance=1.0, fresnel_ior=None, shadows: bool = True,
                   span: int = 2, memory_budget=None):
    """The ``(rows, cols)`` map of mean irradiance (W/m²) that ``sun`` reflected once by
    ``patch`` puts on ``receiver`` (a :class:`jaxcaustics.Rect`: ``map[i, j]`` is the mean over
    ``origin + [j, j+1]/cols · u + [i, i+1]/rows · v``). See :func:`reflection_render` for the
    arguments (:func:`reflection_core`); jit/grad/vmap safe.

    The coffee cup: ``reflection_map(jc.CylinderWall(R, 0.0, H), jc.Sun((cos e, 0, -sin e)),
    jc.Rect("liquid", (-R, -R, 0), (2R, 0, 0), (0, 2R, 0), (M, M)))``: under a sun ``e`` above
    the horizon the wall's reflection on the liquid at ``z = 0`` has its bright curve on the
    nephroid with its cusp ``R/2`` from the axis, towards the lit wall.
    """
    return reflection_render(patch, sun, receiver, reflectance=reflectance, fresnel_ior=fresnel_ior,
                             shadows=shadows, span=span, memory_budget=memory_budget).irradiance
