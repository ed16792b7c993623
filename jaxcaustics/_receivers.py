"""Receivers: where the refracted rays meet a diffuse surface, in that surface's pixels.

Today's receiver is the flat floor at ``z = -depth`` under the surface's square
(:class:`jaxcaustics.Floor`, docs/design.md map orientation). A node's floor point is kept as
its own pixel position (an integer base plus a fraction, :func:`floor_nodes`) plus the ray's
displacement, so float32 keeps its precision on large maps.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

MAX_TRAVEL = 64.0  # (square sides) horizontal travel in the water beyond which light is dropped


class FloorHits(NamedTuple):
    """Where each node's ray meets the floor (arrays of the mesh's node shape).

    - `s`: the path length in the water (m; 0 where the ray does not reach the floor);
    - `disp_x`, `disp_y`: the floor point minus the node's own position, in pixels;
    - `down`: the ray goes down;
    - `reach`: it meets the floor within ``MAX_TRAVEL`` square sides horizontally (rays within
      a fraction of a degree of horizontal do not: the renderer drops their triangles and
      reports their flux as escaped).
    """

    s: jnp.ndarray
    disp_x: jnp.ndarray
    disp_y: jnp.ndarray
    down: jnp.ndarray
    reach: jnp.ndarray


def floor_hits(mesh, ray, depth, resolution: int) -> FloorHits:
    """The rays ``ray`` (components of the unit directions) from the nodes of ``mesh`` onto the
    floor at ``z = -depth`` (m), imaged on ``resolution`` pixels per side of the square."""
    tz = ray[2]
    down = tz < -1e-12
    s = jnp.where(down, (-depth - mesh.h) / jnp.where(down, tz, -1.0), 0.0)
    hx, hy = s * ray[0], s * ray[1]
    reach = down & (hx * hx + hy * hy <= (MAX_TRAVEL * mesh.size) ** 2)
    s = jnp.where(reach, s, 0.0)
    scale = resolution / mesh.size
    return FloorHits(s, s * ray[0] * scale, s * ray[1] * scale, down, reach)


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
