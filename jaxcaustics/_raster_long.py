"""Long edges: any number of edges of any length, in fixed-size chunks (no buffer can overflow).

Edges longer than the fast path's window are cut into exact pieces no longer than one pixel in
x and y and deposited like short edges (:func:`jaxcaustics._raster.accumulate`, window 1). The
number of pieces is data-dependent, so they are made and deposited in chunks inside two
``lax.while_loop`` s: an outer loop over chunks of ``EDGE_CHUNK`` long edges (compacted), an inner
loop over chunks of ``PIECE_CHUNK`` of their pieces. Memory is fixed by the chunk sizes; the
trip counts follow the data. The chunk sizes cannot change results (only the order of
floating-point additions).

Bounded maps: the part of an edge left or right of the map deposits nothing, the part below it
nothing, and the part above it (``y > M``) deposits exactly what the same edge clamped to
``y = M`` deposits (a full column width on every row below). So each edge is clipped to
``0 <= x <= M`` and split at ``y = M`` into a middle part and a clamped top part: at most
``M + 1`` pieces per part, whatever the edge's length. The split points' parameters carry no
gradient: the map does not depend on where an edge is split (moving a split point along the
edge adds or removes pieces that deposit nothing, or deposit the same as their clamped copy).

Reverse mode: a hand-written VJP (:func:`long_edges`) whose backward pass runs the same loops
with the rasteriser's hand-written piece VJP (:func:`jaxcaustics._raster_vjp._backward`), and
whose own reverse mode in the cotangent (``J v``, used by the "double VJP" forward mode of
``inverse``) runs them once more. Derivatives of the backward pass in the edge coordinates
(second derivatives of the map) are not implemented and raise at trace time.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

from . import _raster, _raster_vjp

EDGE_CHUNK = 1024  # long edges per outer iteration
PIECE_CHUNK = 4096  # pieces per inner iteration
MAX_PIECES_PER_PART = 1 << 22  # guards the int32 counts (periodic edges are bounded upstream)


def _half(a0, a1, b, upper: bool):
    """Parameter range ``[t_in, t_out]`` of ``t in [0, 1]`` where ``a0 + t (a1 - a0) >= b``
    (``upper``) or ``< b``; the two ranges partition ``[0, 1]`` exactly (a flat ``a`` goes
    wholly to one side)."""
    d = a1 - a0
    nz = d != 0
    tc = jnp.clip((b - a0) / jnp.where(nz, d, 1.0), 0.0, 1.0)
    inc = d > 0
    zero, one = jnp.zeros_like(tc), jnp.ones_like(tc)
    flat_in = (a0 >= b) if upper else (a0 < b)
    if upper:
        t_in = jnp.where(nz, jnp.where(inc, tc, zero), zero)
        t_out = jnp.where(nz, jnp.where(inc, one, tc), jnp.where(flat_in, one, zero))
    else:
        t_in = jnp.where(nz, jnp.where(inc, zero, tc), zero)
        t_out = jnp.where(nz, jnp.where(inc, tc, one), jnp.where(flat_in, one, zero))
    return t_in, t_out


def parts(x0, y0, x1, y1, bx, by, resolution: int, periodic: bool):
    """The parts of edges (local offsets ``x0..y1`` from integer bases ``bx, by``) that deposit.

    Returns a list over parts of ``(t_in, t_out, top)``: parameter ranges along the edge
    (non-empty when ``t_out > t_in``) and whether the part is clamped to the map's top ``y = M``.
    Periodic: one part, the whole edge. No gradient flows through the ranges (see module doc).
    """
    x0, y0, x1, y1 = (jax.lax.stop_gradient(a) for a in (x0, y0, x1, y1))
    if periodic:
        return [(jnp.zeros_like(x0), jnp.ones_like(x0), jnp.zeros(x0.shape, bool))]
    m = resolution
    dt = x0.dtype
    left, right = (-bx).astype(dt), (m - bx).astype(dt)
    bottom, top = (-by).astype(dt), (m - by).astype(dt)
    xa, _ = _half(x0, x1, left, True)
    _, xb = _half(x0, x1, right, False)  # [xa, xb]: inside 0 <= x <= M (boundaries deposit 0)
    ya, yb = _half(y0, y1, bottom, True)
    ma, mb = _half(y0, y1, top, False)
    ta, tb = _half(y0, y1, top, True)
    mid = (jnp.maximum(jnp.maximum(xa, ya), ma), jnp.minimum(jnp.minimum(xb, yb), mb))
    high = (jnp.maximum(xa, ta), jnp.minimum(xb, tb))
    return [(*mid, jnp.zeros(x0.shape, bool)), (*high, jnp.ones(x0.shape, bool))]


def _counts(x0, y0, x1, y1, t_in, t_out, top):
    """Pieces of a part: ``floor(span) + 1`` (each piece strictly shorter than a pixel), 0 if empty."""
    dx = jnp.abs(x1 - x0)
    dy = jnp.where(top, 0.0, jnp.abs(y1 - y0))
    span = (t_out - t_in) * jnp.maximum(dx, dy)
    span = jnp.where(jnp.isfinite(span), span, 0.0)
    n = jnp.floor(jnp.minimum(span, MAX_PIECES_PER_PART - 1)).astype(jnp.int32) + 1
    return jnp.where(t_out > t_in, n, 0)


def _piece_coords(x0, y0, x1, y1, w, t_in, t_out, top, k, n, ytop, ok):
    """Endpoints (local offsets) and weight of piece ``k`` of ``n`` of a part (elementwise)."""
    dt = x0.dtype
    nn = jnp.maximum(n, 1).astype(dt)
    t0 = t_in + (t_out - t_in) * (k.astype(dt) / nn)
    t1 = t_in + (t_out - t_in) * ((k + 1).astype(dt) / nn)
    dx, dy = x1 - x0, y1 - y0
    px0 = x0 + t0 * dx
    px1 = x0 + t1 * dx
    py0 = jnp.where(top, ytop, y0 + t0 * dy)
    py1 = jnp.where(top, ytop, y0 + t1 * dy)
    return px0, py0, px1, py1, jnp.where(ok, w, 0.0)


def _loop(edges, is_long, resolution: int, periodic: bool, carry0, body):
    """Run ``body(carry, pieces) -> carry`` over all pieces of the long edges, in chunks.

    ``edges = (bx, by, x0, y0, x1, y1, w)`` (flat arrays). ``pieces`` is a dict with the owning
    edge index ``e`` (into the flat arrays), the integer bases, and the arguments of
    :func:`_piece_coords` except the five gathered edge floats.
    """
    bx, by, x0, y0, x1, y1, w = edges
    m = resolution
    ne = x1.shape[0]
    nb = x0.shape[0]  # the start points (bx, by, x0, y0) repeat every nb edges
    ce = min(EDGE_CHUNK, ne)
    (order,) = jnp.nonzero(is_long, size=ne, fill_value=0)
    count = jnp.sum(is_long.astype(jnp.int32))
    n_chunks = (count + ce - 1) // ce

    def outer(state):
        c, carry = state
        pos = c * ce + jnp.arange(ce)
        e = order[jnp.minimum(pos, ne - 1)]
        b = e % nb if nb != ne else e
        live = pos < count
        ex0, ey0, ex1, ey1 = x0[b], y0[b], x1[e], y1[e]
        ebx, eby = bx[b], by[b]
        prt = parts(ex0, ey0, ex1, ey1, ebx, eby, m, periodic)
        t_in = jnp.concatenate([p[0] for p in prt])
        t_out = jnp.concatenate([p[1] for p in prt])
        top = jnp.concatenate([p[2] for p in prt])
        k_parts = len(prt)
        n = jnp.concatenate([jnp.where(live, _counts(ex0, ey0, ex1, ey1, *p), 0) for p in prt])
        end = jnp.cumsum(n)
        total = end[-1]
        n_inner = (total + PIECE_CHUNK - 1) // PIECE_CHUNK
        ep = jnp.concatenate([e] * k_parts)
        ebp, eyp = jnp.concatenate([ebx] * k_parts), jnp.concatenate([eby] * k_parts)

        def inner(st):
            p, carry = st
            start = p * PIECE_CHUNK
            slot = start + jnp.arange(PIECE_CHUNK)
            # owner part of each slot: the number of part ends <= slot (a running count of the
            # ends inside this chunk; no binary search loop)
            rel = end - start
            rel = jnp.where(rel >= 0, rel, PIECE_CHUNK)  # (negative indices would wrap)
            hits = jnp.zeros(PIECE_CHUNK, jnp.int32).at[rel].add(1, mode="drop")
            before = jnp.sum((end <= start).astype(jnp.int32)) - hits[0]
            v = jnp.minimum(before + jnp.cumsum(hits), n.shape[0] - 1)
            pieces = dict(
                e=ep[v], bx=ebp[v], by=eyp[v], t_in=t_in[v], t_out=t_out[v], top=top[v],
                k=slot - (end[v] - n[v]), n=n[v], ytop=(m - eyp[v]).astype(x0.dtype), ok=slot < total,
            )
            return p + 1, body(carry, pieces)

        _, carry = jax.lax.while_loop(lambda st: st[0] < n_inner, inner, (jnp.int32(0), carry))
        return c + 1, carry

    _, carry = jax.lax.while_loop(lambda st: st[0] < n_chunks, outer, (jnp.int32(0), carry0))
    return carry


def _aux(pc):
    return (pc["t_in"], pc["t_out"], pc["top"], pc["k"], pc["n"], pc["ytop"], pc["ok"])


def _gather(arrays, e):
    """``(x0, y0, x1, y1, w)`` of edges ``e`` (the start points repeat, see :func:`_loop`)."""
    nb, ne = arrays[0].shape[0], arrays[2].shape[0]
    b = e % nb if nb != ne else e
    return tuple(a.at[i].get(mode="promise_in_bounds") for a, i in zip(arrays, (b, b, e, e, e)))


def _scatter_add(acc, g, e):
    """Add the edges' cotangents ``g`` into ``acc`` (start points: at ``e`` mod their length)."""
    nb, ne = acc[0].shape[0], acc[2].shape[0]
    b = e % nb if nb != ne else e
    return tuple(a.at[i].add(v, mode="promise_in_bounds") for a, v, i in zip(acc, g, (b, b, e, e, e)))


def _buffers(resolution: int, periodic: bool, dtype):
    rows = resolution if periodic else resolution + 1
    return jnp.zeros((rows, resolution), dtype), jnp.zeros(resolution, dtype)


def _skip_if_none(is_long, f, zeros):
    """``f()`` if any edge is flagged, else ``zeros`` (a ``lax.cond`` inside the custom VJP: its
    residuals are then the inputs that exist anyway, not arrays the untaken branch zero-fills)."""
    return jax.lax.cond(jnp.any(is_long), f, lambda: zeros)


def _forward(bx, by, x0, y0, x1, y1, w, is_long, resolution, periodic):
    m = resolution
    rows = m if periodic else m + 1
    zeros = (jnp.zeros((rows, m), x1.dtype), jnp.zeros(m, x1.dtype))
    return _skip_if_none(is_long, lambda: _forward_loops(bx, by, x0, y0, x1, y1, w, is_long, m, periodic), zeros)


def _forward_loops(bx, by, x0, y0, x1, y1, w, is_long, resolution, periodic):
    m = resolution
    rows = m if periodic else m + 1
    floats = (x0, y0, x1, y1, w)

    def body(carry, pc):
        p = _piece_coords(*_gather(floats, pc["e"]), *_aux(pc))
        return _raster.deposit(*carry, pc["bx"], pc["by"], *p, m, periodic, 1, stacked=True)

    carry0 = (jnp.zeros(rows * m + 1, x1.dtype), jnp.zeros(m, x1.dtype))  # flat, with the dump slot
    dbuf, csum = _loop((bx, by, *floats), is_long, m, periodic, carry0, body)
    return dbuf[: rows * m].reshape(rows, m), csum.astype(x1.dtype)


def _transpose_plain(bx, by, x0, y0, x1, y1, w, is_long, gdep, gcol, resolution, periodic):
    """``J^T (gdep, gcol)``: cotangents of ``(x0, y0, x1, y1, w)``."""
    zeros = tuple(jnp.zeros_like(a) for a in (x0, y0, x1, y1, w))
    return _skip_if_none(is_long, lambda: _transpose_loops(bx, by, x0, y0, x1, y1, w, is_long, gdep, gcol, resolution, periodic), zeros)


def _transpose_loops(bx, by, x0, y0, x1, y1, w, is_long, gdep, gcol, resolution, periodic):
    m = resolution
    floats = (x0, y0, x1, y1, w)

    def body(carry, pc):
        e = pc["e"]
        vals = _gather(floats, e)
        p, pull = jax.vjp(lambda *f: _piece_coords(*f, *_aux(pc)), *vals)
        gp = _raster_vjp._backward(pc["bx"], pc["by"], *p, gdep, gcol, m, periodic, 1)
        return _scatter_add(carry, pull(tuple(gp)), e)

    zeros = tuple(jnp.zeros_like(a) for a in floats)
    return _loop((bx, by, *floats), is_long, m, periodic, zeros, body)


def _jv_plain(bx, by, x0, y0, x1, y1, w, is_long, tangents, resolution, periodic):
    """``J v`` for tangents ``v`` of ``(x0, y0, x1, y1, w)``: the (dep, colsum) tangents."""
    zeros = _buffers(resolution, periodic, x1.dtype)
    return _skip_if_none(is_long, lambda: _jv_loops(bx, by, x0, y0, x1, y1, w, is_long, tangents, resolution, periodic), zeros)


def _jv_loops(bx, by, x0, y0, x1, y1, w, is_long, tangents, resolution, periodic):
    m = resolution
    floats = (x0, y0, x1, y1, w)
    dep0, col0 = _buffers(m, periodic, x0.dtype)

    def body(carry, pc):
        e = pc["e"]
        aux = _aux(pc)
        p, tp = jax.jvp(lambda *f: _piece_coords(*f, *aux), _gather(floats, e), _gather(tangents, e))
        # the piece deposit's J is the transpose of its (linear) hand-written VJP
        _, back = jax.vjp(lambda gd, gc: _raster_vjp._backward(pc["bx"], pc["by"], *p, gd, gc, m, periodic, 1), dep0, col0)
        jd, jc = back(tuple(tp))
        return carry[0] + jd, carry[1] + jc

    return _loop((bx, by, *floats), is_long, m, periodic, (dep0, col0), body)


@partial(jax.custom_vjp, nondiff_argnums=(8, 9))
def long_edges(bx, by, x0, y0, x1, y1, w, is_long, resolution, periodic):
    """Row-difference buffer ``(R, M)`` and column integrals ``(M,)`` of the flagged edges
    (same form as :func:`jaxcaustics._raster.accumulate`; edges may be any length; nothing
    runs when none is flagged). ``bx, by, x0, y0`` may be shorter than ``x1, y1, w, is_long``:
    edge ``e`` starts at entry ``e mod len(x0)`` (edge families sharing their start nodes)."""
    return _forward(bx, by, x0, y0, x1, y1, w, is_long, resolution, periodic)


def _long_fwd(bx, by, x0, y0, x1, y1, w, is_long, resolution, periodic):
    out = _forward(bx, by, x0, y0, x1, y1, w, is_long, resolution, periodic)
    return out, (bx, by, x0, y0, x1, y1, w, is_long)


def _long_bwd(resolution, periodic, res, cts):
    gdep, gcol = cts
    g = _transpose(*res, gdep, gcol, resolution, periodic)
    return (None, None) + tuple(g) + (None,)


long_edges.defvjp(_long_fwd, _long_bwd)


@partial(jax.custom_vjp, nondiff_argnums=(10, 11))
def _transpose(bx, by, x0, y0, x1, y1, w, is_long, gdep, gcol, resolution, periodic):
    return _transpose_plain(bx, by, x0, y0, x1, y1, w, is_long, gdep, gcol, resolution, periodic)


def _transpose_fwd(bx, by, x0, y0, x1, y1, w, is_long, gdep, gcol, resolution, periodic):
    if any(a.perturbed for a in (x0, y0, x1, y1, w)):
        raise NotImplementedError(
            "jaxcaustics: second derivatives of a caustic map through its long-edge path are not "
            "implemented (the backward pass of the long edges is differentiable in its cotangent only)"
        )
    vals = [a.value for a in (bx, by, x0, y0, x1, y1, w, is_long, gdep, gcol)]
    return _transpose_plain(*vals, resolution, periodic), tuple(vals[:8]) + (vals[8], vals[9])


def _transpose_bwd(resolution, periodic, res, cts):
    *edges, gdep, gcol = res
    floats = edges[2:7]
    tangents = tuple(jnp.zeros_like(f) if isinstance(t, SymbolicZero) else t for f, t in zip(floats, cts))
    jd, jc = _jv_plain(*edges, tangents, resolution, periodic)
    return (None,) * 8 + (jd.astype(gdep.dtype), jc.astype(gcol.dtype))


_transpose.defvjp(_transpose_fwd, _transpose_bwd, symbolic_zeros=True)
