"""Receivers: where the refracted rays meet a diffuse surface, in that surface's pixels.

Today's receiver is the flat floor at ``z = -depth`` under the surface's square
(:class:`jaxcaustics.Floor`, docs/design.md map orientation). A node's floor point is kept as
its own pixel position (an integer base plus a fraction, :func:`floor_nodes`) plus the ray's
displacement, so float32 keeps its precision on large maps.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from . import _checks, _raster

MAX_TRAVEL = 64.0  # (square sides) horizontal travel in the water beyond which light is dropped


class FloorHits(NamedTuple):
    """Where each node's ray meets the floor (arrays of the mesh's node shape).

    - `s`: the path length in the water (m; 0 where the ray does not reach the floor);
    - `disp_x`, `disp_y`: the floor point minus the node's own position, in pixels;
    - `down`: the ray goes down;
    - `reach`: it meets the floor within ``MAX_TRAVEL`` square sides horizontally (rays within
      a fraction of a degree of horizontal do not: the renderer drops their triangles and
      reports their flux as escaped);
    - `s_plane`: the path length to the floor's plane whether or not the floor is reached (m;
      0 for rays that do not go down).
    """

    s: jnp.ndarray
    disp_x: jnp.ndarray
    disp_y: jnp.ndarray
    down: jnp.ndarray
    reach: jnp.ndarray
    s_plane: jnp.ndarray


def floor_hits(mesh, ray, depth, resolution: int) -> FloorHits:
    """The rays ``ray`` (components of the unit directions) from the nodes of ``mesh`` onto the
    floor at ``z = -depth`` (m), imaged on ``resolution`` pixels per side of the square."""
    tz = ray[2]
    down = tz < -1e-12
    s = jnp.where(down, (-depth - mesh.h) / jnp.where(down, tz, -1.0), 0.0)
    hx, hy = s * ray[0], s * ray[1]
    reach = down & (hx * hx + hy * hy <= (MAX_TRAVEL * mesh.size) ** 2)
    s_reach = jnp.where(reach, s, 0.0)
    scale = resolution / mesh.size
    return FloorHits(s_reach, s_reach * ray[0] * scale, s_reach * ray[1] * scale, down, reach, s)


def pixel_base(index, resolution: int, divisions: int, dtype):
    """Node ``index`` at ``index * resolution / divisions`` pixels, split into int + fraction."""
    num = index * resolution
    ib = num // divisions
    return ib, ((num - ib * divisions) / divisions).astype(dtype)


class NodePixels(NamedTuple):
    """The caustic mesh's nodes on a map, in pixels (node row ``iy``, column ``ix``).

    - `bx`, `by`: ``(n, n)`` integer base of each node's own (undisplaced) position;
    - `fx`, `fy`: ``(n, n)`` the node's floor point minus its base (a small float);
    - `dbx`, `dby`: ``(n,)`` the step of the integer base from column (row) k to k + 1.
    """

    bx: jnp.ndarray
    by: jnp.ndarray
    fx: jnp.ndarray
    fy: jnp.ndarray
    dbx: jnp.ndarray
    dby: jnp.ndarray


def floor_nodes(mesh, hits: FloorHits, resolution: int) -> NodePixels:
    """The floor points of the nodes of ``mesh`` as :class:`NodePixels` of a
    ``resolution``-pixel map."""
    n = mesh.n
    dtype = mesh.h.dtype
    rows, cols = mesh.node_index(1)
    ibase, fbase = pixel_base(cols, resolution, mesh.divisions, dtype)
    ibase_y, fbase_y = (ibase, fbase) if mesh.origin is None else pixel_base(rows, resolution, mesh.divisions, dtype)
    bx = jnp.broadcast_to(ibase[None, :n], (n, n))
    by = jnp.broadcast_to(ibase_y[:n, None], (n, n))
    fx = fbase[None, :n] + hits.disp_x
    fy = fbase_y[:n, None] + hits.disp_y
    dbx = (ibase[1:] - ibase[:-1]).astype(dtype)
    dby = dbx if mesh.origin is None else (ibase_y[1:] - ibase_y[:-1]).astype(dtype)
    return NodePixels(bx, by, fx, fy, dbx, dby)


# --- planar receivers and the pool ----------------------------------------------------------


class Rect(eqx.Module):
    """A planar rectangular receiver: ``map[i, j]`` is the mean irradiance (W/m², per unit area
    of the receiver) over ``origin + [j, j+1]/cols · u + [i, i+1]/rows · v``.

    **Arguments:** `name` (the key of its map in :func:`jaxcaustics.caustic_maps`), `origin`,
    `u`, `v` (m, 3-vectors: a corner and the two sides), `resolution` ``(rows, cols)``.
    """

    name: str = eqx.field(static=True)
    origin: tuple = eqx.field(static=True)  # static: a scene's receivers are fixed (and checked in traces)
    u: tuple = eqx.field(static=True)
    v: tuple = eqx.field(static=True)
    resolution: tuple = eqx.field(static=True)

    def __init__(self, name, origin, u, v, resolution):
        if not isinstance(name, str) or not name:
            raise ValueError(f"name must be a non-empty string, got {name!r}")
        for arg, val in (("origin", origin), ("u", u), ("v", v)):
            _checks.vector(arg, val, 3)
            if _checks.concrete(val) is None:
                raise ValueError(f"{arg} must be a concrete vector (a receiver is fixed), got a traced value")
        if not (isinstance(resolution, tuple | list) and len(resolution) == 2):
            raise ValueError(f"resolution must be (rows, cols), got {resolution!r}")
        self.name = name
        self.origin, self.u, self.v = (tuple(float(x) for x in np.asarray(a, float)) for a in (origin, u, v))
        self.resolution = (_checks.integer("resolution", resolution[0], 1), _checks.integer("resolution", resolution[1], 1))


WALLS = ("wall_x0", "wall_x1", "wall_y0", "wall_y1")


def pool(size, depth, resolution: int) -> tuple:
    """The five receivers of a square pool under the surface's square ``[-size/2, size/2]²``:
    ``"floor"`` (``z = -depth``, exactly the :class:`Floor` map of ``resolution²`` pixels),
    ``"wall_x0"``/``"wall_x1"`` at ``x = ∓size/2`` and ``"wall_y0"``/``"wall_y1"`` at
    ``y = ∓size/2``, each with ``u`` along the wall (+y or +x), ``v`` from the floor up to
    ``z = 0``, and ``(ceil(resolution · depth / size), resolution)`` pixels."""
    _checks.length("size", size)
    _checks.length("depth", depth)
    m = _checks.integer("resolution", resolution, 2)
    s, h = float(size), float(depth)
    rows = int(np.ceil(m * h / s - 1e-9))
    lo = -s / 2
    up = (0.0, 0.0, h)
    return (
        Rect("floor", (lo, lo, -h), (s, 0.0, 0.0), (0.0, s, 0.0), (m, m)),
        Rect("wall_x0", (lo, lo, -h), (0.0, s, 0.0), up, (rows, m)),
        Rect("wall_x1", (-lo, lo, -h), (0.0, s, 0.0), up, (rows, m)),
        Rect("wall_y0", (lo, lo, -h), (s, 0.0, 0.0), up, (rows, m)),
        Rect("wall_y1", (lo, -lo, -h), (s, 0.0, 0.0), up, (rows, m)),
    )


# --- beams onto the pool's walls --------------------------------------------------------------
#
# A beam's rays are parametrised by the barycentric coordinates beta of its triangle: the ray
# through beta starts at o(beta) (the surface point) and meets the floor's plane at q(beta),
# both linear in beta. Rays go down and start inside the pool's opening, so the ray through
# beta meets the floor itself when q(beta) lies in the floor's square, and otherwise the wall
# whose line its horizontal path crosses first. Those regions of the floor's plane are convex:
# the square, and for each wall the half-plane beyond its floor edge cut by one line through
# each of its two corners (the line along the beam's mean horizontal direction, clamped into
# the corner's quadrant, so that the regions always tile the plane). Each beam is split by these
# lines exactly (in beta, so the pieces' powers add up to the beam's: no light is lost or made
# at the corners) and every piece's vertices are followed along their own rays onto the wall.
# On a flat surface under the sun (parallel rays) this is exact; otherwise a piece is spread
# uniformly over the polygon of its vertices' wall points (Watt's linear beam).

def _lerp(a, b, t):
    return [x + t * (y - x) for x, y in zip(a, b)]


def _clip(tri, fs):
    """One triangle (a list of 3 vertices, each a list of arrays: barycentric coordinates)
    clipped to ``f >= 0``, ``fs`` the values of ``f`` (affine) at its vertices: two triangles
    (one or both may be degenerate: all vertices equal), in the input's orientation."""
    ins = [x >= 0 for x in fs]
    count = sum(i.astype(jnp.int32) for i in ins)
    # rotate so that vertex 0 is the odd one out (the only one in, or the only one out)
    odd1 = jnp.where(ins[0] != ins[1], jnp.where(ins[0] != ins[2], 0, 1), 2)

    def pick(seq, j):  # seq[(odd1 + j) % 3], per element
        k = [(j) % 3, (j + 1) % 3, (j + 2) % 3]
        return [jnp.where(odd1 == 0, seq[k[0]][c], jnp.where(odd1 == 1, seq[k[1]][c], seq[k[2]][c]))
                for c in range(len(seq[0]))]

    v0, v1, v2 = (pick(tri, j) for j in range(3))
    f0, f1, f2 = pick([[f] for f in fs], 0)[0], pick([[f] for f in fs], 1)[0], pick([[f] for f in fs], 2)[0]

    def cut(a, b, fa, fb):  # the point of a -> b where f = 0 (fa, fb of opposite signs)
        den = fa - fb
        ok = den != 0
        return _lerp(a, b, jnp.where(ok, fa / jnp.where(ok, den, 1.0), 0.0))

    x01, x02 = cut(v0, v1, f0, f1), cut(v0, v2, f0, f2)

    def sel(cases, default):  # per element: the triangle of the case that holds
        out = default
        for cond, t in cases:
            out = [[jnp.where(cond, a, b) for a, b in zip(pa, pb)] for pa, pb in zip(t, out)]
        return out

    deg = [tri[0], tri[0], tri[0]]
    a = sel([(count == 3, tri), (count == 1, [v0, x01, x02]), (count == 2, [v1, v2, x02])], deg)
    b = sel([(count == 2, [v1, x02, x01])], deg)
    return a, b


def _area(p, q, r, i, j):
    return 0.5 * ((q[i] - p[i]) * (r[j] - p[j]) - (q[j] - p[j]) * (r[i] - p[i]))


def wall_pieces(o, q, size, depth, walls, rows: int, cols: int, gap: int):
    """The beams' pieces that land on each of ``walls`` of a pool of side ``size`` and
    ``depth`` (m), all walls in one batch.

    **Arguments:** ``o`` (3 arrays ``(T, 3)``: x, y, z of each beam triangle's vertices at the
    surface) and ``q`` (2 arrays ``(T, 3)``: x, y of the same rays on the floor's plane
    ``z = -depth``); ``walls`` names from :data:`WALLS` (static); each wall map's ``rows, cols``.

    **Returns:** ``(tris, frac, path, beta)`` for the ``W * T`` (wall, beam) pairs, wall-major:
    ``tris`` ``(W T, 8, 3, 2)``, the pieces as up to 8 triangles each (degenerate ones have
    zero area) in pixels of a strip of the wall maps side by side (wall ``w`` in columns
    ``w (cols + gap) + [0, cols]``; y = row up from the floor); ``frac`` ``(W T, 8)``, each
    sub-triangle's signed share of its beam's barycentric area (they add up to the share of the
    beam's power on that wall); ``path`` ``(W T, 8, 3)``, each vertex's path length in the
    water to the wall (m); ``beta`` ``(W T, 8, 3, 2)``, the sub-triangles' vertices as the
    beam's barycentric coordinates ``(beta1, beta2)``.
    """
    t = o[0].shape[0]
    dt = o[0].dtype
    # per (wall, beam): the wall's normal axis a (0: x), its side and its column offset
    axis = np.repeat([0.0 if w in ("wall_x0", "wall_x1") else 1.0 for w in walls], t)
    sgn = np.repeat([-1.0 if w.endswith("0") else 1.0 for w in walls], t)
    offset = np.repeat([k * (cols + gap) for k in range(len(walls))], t)
    axis, sgn, offset = (jnp.asarray(v, dt) for v in (axis, sgn, offset))
    along_x = (axis == 1.0)[:, None]
    tile = lambda v: jnp.tile(v, (len(walls), 1))  # noqa: E731
    ox, oy, oz, qx, qy = (tile(v) for v in (*o, *q))
    # wall-local horizontal coordinates: a along the wall's normal, b along the wall
    oa, ob = jnp.where(along_x, oy, ox), jnp.where(along_x, ox, oy)
    qa, qb = jnp.where(along_x, qy, qx), jnp.where(along_x, qx, qy)
    plane = sgn * size / 2
    n = ox.shape[0]
    one, zero = jnp.ones(n, dt), jnp.zeros(n, dt)
    tri = [[zero, zero], [one, zero], [zero, one]]  # barycentric coordinates (beta1, beta2)
    # the beam's mean horizontal direction, clamped into each corner's quadrant
    ma = sum(qa[:, k] - oa[:, k] for k in range(3)) / 3.0
    mb = sum(qb[:, k] - ob[:, k] for k in range(3)) / 3.0
    norm = jnp.sqrt(ma * ma + mb * mb)
    eps = 1e-6 * jnp.where(norm > 0, norm, 1.0)
    planes = [[sgn * (qa[:, k] - plane) for k in range(3)]]  # beyond the wall's floor edge
    for side in (-1.0, 1.0):
        da = sgn * jnp.maximum(sgn * ma, eps)
        db = side * jnp.maximum(side * mb, eps)
        s_wall = jnp.sign(sgn * db)  # cross((sgn, 0), d): the wall's side of the corner line
        planes.append([s_wall * ((qa[:, k] - plane) * db - (qb[:, k] - side * size / 2) * da) for k in range(3)])

    def at(vals, v):  # an affine function of beta from its values at the vertices
        return vals[0] + v[0] * (vals[1] - vals[0]) + v[1] * (vals[2] - vals[0])

    pieces = [tri]
    for fv in planes:
        pieces = [p for piece in pieces for p in _clip(piece, [at(fv, v) for v in piece])]
        # computed once per round: XLA:CPU would otherwise fuse the whole chain of selects into
        # every consumer and recompute it there (measured: 100 s for a 32^2 pool at -O0, 0.6 s at -O2)
        flat = _raster.materialise(*[c for p in pieces for v in p for c in v])
        pieces = [[list(flat[6 * i + 2 * j:6 * i + 2 * j + 2]) for j in range(3)] for i in range(len(pieces))]
    frac = jnp.stack([2.0 * _area(*p, 0, 1) for p in pieces], axis=-1)
    tris, paths = [], []
    cols3 = lambda a: [a[:, 0], a[:, 1], a[:, 2]]  # noqa: E731
    qa3, qb3, oa3, ob3, oz3 = (cols3(a) for a in (qa, qb, oa, ob, oz))
    for p in pieces:
        verts, path = [], []
        for v in p:
            vqa, vqb, voa, vob, voz = (at(c, v) for c in (qa3, qb3, oa3, ob3, oz3))
            den = vqa - voa
            ok = den != 0
            sigma = jnp.where(ok, (plane - voa) / jnp.where(ok, den, 1.0), 1.0)  # 1 on the floor edge
            # the corner lines are exact for parallel rays; elsewhere a sliver of a piece may
            # reach past the wall's end: kept on the wall (its power is this wall's share)
            along = jnp.clip(vob + sigma * (vqb - vob), -size / 2, size / 2)
            z = voz + sigma * (-depth - voz)
            verts.append(jnp.stack([(along + size / 2) * (cols / size) + offset, (z + depth) * (rows / depth)], axis=-1))
            full = (vqa - voa) ** 2 + (vqb - vob) ** 2 + (depth + voz) ** 2  # to the floor's plane
            path.append(sigma * jnp.sqrt(jnp.where(full > 0, full, 1.0)) * (full > 0))
        tris.append(jnp.stack(verts, axis=-2))
        paths.append(jnp.stack(path, axis=-1))
    beta = jnp.stack([jnp.stack([jnp.stack(v, axis=-1) for v in p], axis=-2) for p in pieces], axis=1)
    return jnp.stack(tris, axis=1).astype(dt), frac, jnp.stack(paths, axis=1), beta
