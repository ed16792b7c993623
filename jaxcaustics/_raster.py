"""Exact area rasteriser for piecewise-constant triangle meshes (font-rasteriser form).

A mesh whose triangle ``t`` carries the constant intensity ``I_t`` has the pixel integral

    map(p) = sum_t I_t * area(t ∩ p) = sum_e w_e * U_e(p),

where ``U_e(p)`` is the area of pixel ``p`` lying under the (undirected) edge segment ``e`` and
``w_e = -sgn(dx_e) * (I_canonical - I_reverse)`` collects the two triangles that share the
edge (signed areas make flipped triangles work unchanged). Instead of ``U_e`` we deposit its
difference along the row index, ``D_e(j) = U_e(j) - U_e(j + 1)``, which is non-zero only on the
rows the edge spans plus one, and recover the map by one cumulative sum from the top row down.

All coordinates here are in pixel units: pixel ``(row j, column i)`` is the unit square
``[i, i + 1] x [j, j + 1]``. An edge is passed as an integer base point plus small float
offsets, so float32 keeps its precision on large maps.

Edges no longer than ``sx`` pixels in x and ``sy`` in y (the fast path) touch a window of
``sx + 1`` columns x ``sy + 2`` rows; a window's ``span`` is ``(sx, sy)`` (or one int for both).
Longer edges are cut into exact pieces no longer than one pixel in x and y, in fixed-size chunks
(:mod:`jaxcaustics._raster_long`).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp


def _tau(dtype) -> float:
    # Below this span (in pixels) the mean of clamp over a segment is replaced by clamp of its
    # midpoint: the error is at most span / 8, and the division is never evaluated near 0.
    return 1e-12 if jnp.dtype(dtype) == jnp.float64 else 1e-6


def mean_clamp01(a, b):
    """Mean of ``clamp(t, 0, 1)`` for ``t`` uniform on ``[a, b]`` (``a <= b``).

    Computed as fractions of the segment below, inside and above ``[0, 1]``, so there is no
    cancellation for short segments; the double-where keeps the gradient finite at ``a == b``.
    """
    lo = jnp.clip(a, 0.0, 1.0)
    hi = jnp.clip(b, 0.0, 1.0)
    span = b - a
    ok = span > _tau(span.dtype)
    safe = jnp.where(ok, span, 1.0)
    inside = (hi - lo) / safe
    above = (jnp.maximum(b, 1.0) - jnp.maximum(a, 1.0)) / safe
    exact = inside * 0.5 * (lo + hi) + above
    return jnp.where(ok, exact, jnp.clip(0.5 * (a + b), 0.0, 1.0))


def column_areas(sw, lo, hi, rows: int):
    """``[sw * mean_clamp01(lo - r, hi - r) for r in range(rows)]`` (``lo <= hi``), with one
    reciprocal for all rows (equal up to rounding)."""
    span = hi - lo
    ok = span > _tau(span.dtype)
    scale = sw / jnp.where(ok, span, 1.0)
    out = []
    for r in range(rows):
        a = lo - r
        b = hi - r
        cl = jnp.clip(a, 0.0, 1.0)
        ch = jnp.clip(b, 0.0, 1.0)
        exact = ((ch - cl) * 0.5 * (cl + ch) + (jnp.maximum(b, 1.0) - jnp.maximum(a, 1.0))) * scale
        out.append(jnp.where(ok, exact, sw * jnp.clip(0.5 * (a + b), 0.0, 1.0)))
    return out


@jax.custom_vjp
def materialise(*arrays):
    """The 1-D ``arrays`` unchanged (values and gradients), each computed once.

    XLA:CPU fuses cheap elementwise producers into every consumer, recomputing them inside
    each fusion; the operand of a gather is never fused into it, so an identity gather makes
    the arrays a boundary (``optimization_barrier`` is removed before fusion on CPU).
    """
    i = jnp.arange(arrays[0].shape[0])
    return tuple(a[i] for a in arrays)


def _materialise_bwd(_, cts):
    # The cotangents are materialised too (integer inputs get float0 zeros, passed through),
    # by a plain gather: this backward pass must itself be differentiable and transposable
    # (inverse/_forward.py gets J v as the VJP of the VJP), which a custom_vjp is not.
    out = list(cts)
    for k, g in enumerate(cts):
        if g.dtype != jax.dtypes.float0:
            out[k] = g[jnp.arange(g.shape[0])]
    return tuple(out)


materialise.defvjp(lambda *a: (materialise(*a), None), _materialise_bwd)


def materialise_nd(g):
    """``g`` (any shape) computed once: an identity scatter (XLA:CPU does not fuse scatters)."""
    return jnp.zeros(g.size, g.dtype).at[jnp.arange(g.size)].add(g.reshape(-1)).reshape(g.shape)


@partial(jax.custom_vjp, nondiff_argnums=(1, 2))
def _roll(a, shift: int, axis: int):
    return jnp.roll(a, shift, axis)


def _roll_bwd(shift, axis, _, g):
    # A plain roll's transpose (a pad of slices) fused into its consumer makes XLA:CPU evaluate
    # the whole cotangent expression once per shifted read: nested rolls of the mesh corners
    # made one fusion of the 256^2 gradient take 4 ms. The cotangent is materialised first.
    return (jnp.roll(materialise_nd(g), -shift, axis),)


_roll.defvjp(lambda a, shift, axis: (_roll(a, shift, axis), None), _roll_bwd)


def roll(a, shift: int, axis: int):
    """``jnp.roll(a, shift, axis)`` (same values and gradients) whose transpose rolls a
    materialised cotangent. Plain ``jnp.roll`` for non-float arrays."""
    if not jnp.issubdtype(a.dtype, jnp.inexact):
        return jnp.roll(a, shift, axis)
    return _roll(a, shift, axis)


def _chunks(seq, k):
    return [seq[i:i + k] for i in range(0, len(seq), k)]


def spans(span) -> tuple[int, int]:
    """``(sx, sy)`` of a window ``span``: an int (both) or a pair (static)."""
    return (span, span) if isinstance(span, int) else (int(span[0]), int(span[1]))


def edge_window(x0, y0, x1, y1, span=1):
    """Row-difference deposits of edges no longer than ``span = (sx, sy)`` pixels in x and y.

    **Arguments:** endpoint offsets in pixels (1-D arrays); ``span`` (static, an int or a
    pair) bounds ``|x1 - x0| <= sx`` and ``|y1 - y0| <= sy``.

    **Returns:** ``(ax, ay, dep, cint)``: the integer window anchors (float-valued) relative
    to the offsets' origin; ``dep``, a list over columns ``c = 0..sx`` of lists over rows
    ``r = -1..sy`` of arrays ``sgn(dx) * D(ay + r)`` for column ``ax + c``; ``cint``, a list
    over columns of ``(sgn(dx) * width, sgn(dx) * ∫ (y - ay) dx)`` (the per-column integrals
    that fix the constant of periodic maps). Structure of arrays: XLA's CPU backend fuses
    this far better than stacked windows.
    """
    ax = jnp.floor(jnp.minimum(x0, x1))
    ay = jnp.floor(jnp.minimum(y0, y1))
    x0 = x0 - ax
    x1 = x1 - ax
    y0 = y0 - ay
    y1 = y1 - ay
    okx = x1 != x0
    slope = (y1 - y0) / jnp.where(okx, x1 - x0, 1.0)
    x0, x1, y0, y1, slope = materialise(x0, x1, y0, y1, slope)
    okx = x1 != x0
    xmin = jnp.minimum(x0, x1)
    xmax = jnp.maximum(x0, x1)
    sx, sy = spans(span)
    # Materialise per-column terms, then the areas, before the per-cell differences: each
    # window cell feeds its own scatter, and XLA:CPU would otherwise recompute the shared
    # terms inside every cell's fusion (measured 2-3x slower).
    cols = []
    for c in range(sx + 1):
        xl = jnp.clip(xmin, c, c + 1.0)
        xh = jnp.clip(xmax, c, c + 1.0)
        yl = jnp.where(okx, y0 + (xl - x0) * slope, y0)
        yh = jnp.where(okx, y0 + (xh - x0) * slope, y1)
        # signed width, written so it stays differentiable through dx = 0 (vertical edges)
        cols.append((jnp.clip(x1, c, c + 1.0) - jnp.clip(x0, c, c + 1.0), yl, yh))
    cols = [tuple(t) for t in _chunks(materialise(*[a for col in cols for a in col]), 3)]
    areas = []
    for sw, yl, yh in cols:
        areas.append(column_areas(sw, jnp.minimum(yl, yh), jnp.maximum(yl, yh), sy + 1))
    areas = [list(t) for t in _chunks(materialise(*[a for col in areas for a in col]), sy + 1)]
    dep, cint = [], []
    for (sw, yl, yh), a in zip(cols, areas):
        a = [sw] + a + [0.0]
        dep.append([a[k] - a[k + 1] for k in range(sy + 2)])
        cint.append((sw, sw * 0.5 * (yl + yh)))
    return ax, ay, dep, cint


def cell_indices(col0, row0, resolution: int, periodic: bool, span):
    """Flat buffer indices of an edge window ``span = (sx, sy)`` anchored at pixel ``(col0, row0)``.

    Returns ``(idx, cols)``: ``idx[c][k]`` for column ``col0 + c`` and row ``row0 + k - 1``
    (``c = 0..sx``, ``k = 0..sy+1``), wrapped when periodic; bounded: rows above the map
    go to the overflow row ``M``, cells left/right/below it to the dump index ``(M + 1) * M``
    (one past the buffer: callers pad by one). ``cols[c]`` is the (wrapped) column index.
    Every index lies in ``[0, R * M]`` (``R`` rows), so gathers and scatters need no bounds
    checks.
    """
    m = resolution
    sx, sy = spans(span)
    idx, cols = [], []
    if periodic:
        # one remainder per edge (materialised), then a conditional subtract per cell: XLA
        # fuses the index arithmetic into every gather and scatter
        r = jnp.remainder(row0 - 1, m)
        c0 = jnp.remainder(col0, m)
        r, c0 = materialise(r, c0)

        def wrap(i, off):  # (i + off) mod m for 0 <= i < m, 0 <= off
            j = i + off
            return j if off == 0 else (jnp.where(j >= m, j - m, j) if off < m else jnp.remainder(j, m))

        rows = [wrap(r, k) * m for k in range(sy + 2)]
        for c in range(sx + 1):
            col = wrap(c0, c)
            idx.append([row + col for row in rows])
            cols.append(col)
        return idx, cols
    for c in range(sx + 1):
        col = col0 + c
        inside = (col >= 0) & (col < m)
        column = []
        for k in range(sy + 2):
            row = row0 + (k - 1)
            flat = jnp.where(inside & (row >= 0), jnp.minimum(row, m) * m + col, (m + 1) * m)
            column.append(flat)
        idx.append(column)
        cols.append(col)
    return idx, cols


def accumulate(bx, by, x0, y0, x1, y1, weight, resolution: int, periodic: bool, span=1):
    """Deposit edges no longer than ``span = (sx, sy)`` pixels (see :func:`edge_window`) into
    the row-difference buffer.

    Returns ``(dep, colsum)``: ``dep`` of shape ``(R, M)`` (``R = M`` periodic, ``M + 1``
    bounded: the last row collects every deposit above the map) and ``colsum`` of shape
    ``(M,)`` with the column integrals ``sum_e w_e ∫ y dx`` (periodic only; zeros otherwise).
    """
    m = resolution
    rows = m if periodic else m + 1
    dbuf, csum = deposit(jnp.zeros(rows * m + 1, x0.dtype), jnp.zeros(m, x0.dtype), bx, by, x0, y0, x1, y1, weight,
                         m, periodic, span)
    return dbuf[: rows * m].reshape(rows, m), csum


def deposit(dbuf, csum, bx, by, x0, y0, x1, y1, weight, resolution: int, periodic: bool, span=1, stacked: bool = False):
    """:func:`accumulate` into given buffers: ``dbuf`` flat ``(R * M + 1,)`` (the last slot is
    the dump slot of cells off a bounded map), ``csum`` ``(M,)``. Returns both, added to.

    ``stacked``: one scatter for all window cells instead of one per cell (slower to run, on the
    main path measured 2-5x, but a smaller program: the long-edge loops use it).
    """
    m = resolution
    ax, ay, dep, cint = edge_window(x0, y0, x1, y1, span)
    col0 = bx + ax.astype(jnp.int32)
    row0 = by + ay.astype(jnp.int32)
    col0, row0 = jax.lax.optimization_barrier((col0, row0))
    idx, cidx = cell_indices(col0, row0, m, periodic, span)
    vals = [v * weight for column in dep for v in column]
    idx = [i for column in idx for i in column]
    cvals = []
    if periodic:
        cvals = [(sy + sw * row0.astype(sw.dtype)) * weight for sw, sy in cint]
    if stacked:
        idx, vals = [jnp.concatenate(idx)], [jnp.concatenate(vals)]
        if periodic:
            cidx, cvals = [jnp.concatenate(cidx)], [jnp.concatenate(cvals)]
    # One scatter per window cell into the same buffer (in place); concatenating the cells
    # first made XLA:CPU fuse and recompute the window per output (measured 2-5x slower).
    # The buffer has one dump slot at the end (cells off a bounded map), so every index is
    # in bounds.
    for i, v in zip(idx, vals):
        dbuf = dbuf.at[i].add(v, mode="promise_in_bounds")
    for i, v in zip(cidx, cvals):
        csum = csum.at[i].add(v, mode="promise_in_bounds")
    return dbuf, csum


def resolve(dep, colsum, resolution: int, periodic: bool):
    """Turn the row-difference buffer into the area-weighted map (pixel units)."""
    m = resolution
    cyc = jnp.flip(jnp.cumsum(jnp.flip(dep, axis=0), axis=0), axis=0)
    if periodic:
        const = (colsum - jnp.sum(cyc, axis=0)) / m
        return cyc + const[None, :]
    return cyc[:m]


def splat_points(px, py, value, resolution: int, periodic: bool):
    """Bilinear deposit of point energies at pixel coordinates ``(px, py)`` (continuous).

    Periodic maps wrap. On a bounded map a point inside the map keeps all its energy (a
    neighbour off the map is replaced by the nearest pixel on it); a point off the map deposits
    nothing (its energy has escaped).
    """
    m = resolution
    fx = px - 0.5
    fy = py - 0.5
    ix = jnp.floor(fx)
    iy = jnp.floor(fy)
    tx = fx - ix
    ty = fy - iy
    ix = ix.astype(jnp.int32)
    iy = iy.astype(jnp.int32)
    cols = jnp.stack([ix, ix + 1, ix, ix + 1], -1)
    rows = jnp.stack([iy, iy, iy + 1, iy + 1], -1)
    wts = jnp.stack([(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty], -1)
    vals = wts * value[..., None]
    if periodic:
        flat = (rows % m) * m + cols % m
        return jnp.zeros(m * m, vals.dtype).at[flat.ravel()].add(vals.ravel()).reshape(m, m)
    inside = (px >= 0) & (px < m) & (py >= 0) & (py < m)
    flat = jnp.clip(rows, 0, m - 1) * m + jnp.clip(cols, 0, m - 1)
    flat = jnp.where(inside[..., None], flat, m * m)
    out = jnp.zeros(m * m, vals.dtype).at[flat.ravel()].add(vals.ravel(), mode="drop")
    return out.reshape(m, m)


def seam_widths(x0, x1, weight, resolution: int, span: int):
    """``sum_e weight_e * (signed width of edge e in column k)`` for every folded column k.

    For the few edges on the periodic seam (one row of the mesh). ``x0, x1`` are global
    (unwrapped) pixel x coordinates of edges of any length. The signed width of
    ``[x0, x1]`` in column ``k`` is ``clamp(x1 - k, 0, 1) - clamp(x0 - k, 0, 1)``. When every
    edge spans at most ``span`` pixels in x (static) it touches ``span + 1`` columns from
    ``floor(min(x0, x1))``, scattered mod ``M``; otherwise every folded column is summed
    densely (edges of any length, also longer than the map), ``O(edges x M)``. (A suffix sum over scattered weights would be
    ``O(edges + M)`` too, but its transpose takes differences of prefix sums of the cotangent
    over hundreds of columns: measured, the float32 gradient's error grew from 2.8e-4 to
    8.5e-4.)
    """
    m = resolution

    def signed_widths(k):  # (edges, columns) for columns k
        return jnp.clip(x1[:, None] - k, 0.0, 1.0) - jnp.clip(x0[:, None] - k, 0.0, 1.0)

    def local():
        c0 = jnp.floor(jnp.minimum(x0, x1))
        k = c0[:, None] + jnp.arange(span + 1, dtype=x0.dtype)[None, :]
        col = jnp.remainder(k.astype(jnp.int32), m)
        return jnp.zeros(m, x0.dtype).at[col].add(signed_widths(k) * weight[:, None])

    def dense():
        # any length: the folded column k holds F(x1 - k) - F(x0 - k) of the edge, with
        # F(t) = floor(t / M) + clamp(t mod M, 0, 1) (whole turns round the torus + the rest)
        k = jnp.arange(m, dtype=x0.dtype)[None, :]

        def turns(t):
            q = jnp.floor(t / m)
            return q + jnp.clip(t - q * m, 0.0, 1.0)

        return jnp.sum((turns(x1[:, None] - k) - turns(x0[:, None] - k)) * weight[:, None], axis=0)

    return jax.lax.cond(jnp.all(jnp.abs(x1 - x0) <= span), local, dense)


def rasterise_triangles(vertices, intensity, resolution: int, periodic: bool, span: int = 1):
    """Exact pixel integrals of independent constant-intensity triangles.

    **Arguments:** ``vertices`` ``(T, 3, 2)`` in pixel units (x = column, y = row), any
    orientation and size; ``intensity`` ``(T,)``; ``span`` (static): edges up to this many
    pixels in x and y take the windowed fast path, longer ones the chunked loops.
    **Returns:** ``(M, M)`` with ``sum_t intensity_t * area(t ∩ pixel)`` (px² units), negative
    for clockwise triangles.
    """
    v = jnp.asarray(vertices)
    p0 = v
    p1 = jnp.roll(v, -1, axis=1)
    base = jnp.floor(v[:, 0, :])
    b = jnp.broadcast_to(base[:, None, :], p0.shape)
    x0, y0 = (p0 - b)[..., 0].ravel(), (p0 - b)[..., 1].ravel()
    x1, y1 = (p1 - b)[..., 0].ravel(), (p1 - b)[..., 1].ravel()
    bx = b[..., 0].ravel().astype(jnp.int32)
    by = b[..., 1].ravel().astype(jnp.int32)
    w = -jnp.repeat(jnp.asarray(intensity, v.dtype), 3)
    return resolve(*deposit_edges(bx, by, x0, y0, x1, y1, w, resolution, periodic, span), resolution, periodic)


def deposit_edges(bx, by, x0, y0, x1, y1, w, resolution: int, periodic: bool, span: int = 1, extra=None):
    """:func:`accumulate` of weighted edges of any length (integer bases ``bx, by``, offsets in
    pixels): those within ``span`` on the windowed path, longer ones (and the ``extra`` edges,
    ``(bx, by, x0, y0, x1, y1, w)`` of which only the few with ``w != 0`` matter) on the
    chunked loops. Returns ``(dep, colsum)`` for :func:`resolve`."""
    from ._raster_long import long_edges

    extent = jnp.maximum(jnp.abs(x1 - x0), jnp.abs(y1 - y0))
    is_long = (w != 0) & (extent > span)
    dep, cs = accumulate(bx, by, x0, y0, x1, y1, jnp.where(is_long, 0.0, w), resolution, periodic, span)
    if extra is not None:
        bx, by, x0, y0, x1, y1, w = (jnp.concatenate([a, e]) for a, e in zip((bx, by, x0, y0, x1, y1, w), extra))
        is_long = jnp.concatenate([is_long, extra[-1] != 0])
    dep2, cs2 = long_edges(bx, by, x0, y0, x1, y1, w, is_long, resolution, periodic)
    return dep + dep2, cs + cs2
