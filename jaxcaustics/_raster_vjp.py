"""``accumulate`` with a hand-derived reverse mode.

The forward pass is :func:`jaxcaustics._raster.accumulate` itself (bit-identical values). The
backward pass gathers the output cotangents at the cells the forward scattered to and applies
the chain rule per edge, without autodiff's long chain of ``where``/``clip`` transposes (which
XLA:CPU fuses poorly).

Maths. In edge-local coordinates (the anchors ``floor(min(.))`` are piecewise constant) column
``c`` of an edge carries the signed width ``sw = clip_c(x1) - clip_c(x0)`` (``clip_c`` clamps
to ``[c, c + 1]``), the heights ``yl, yh`` of the edge at the column's ends, and the areas
``A_r = sw * M(lo - r, hi - r)`` with ``lo, hi = min, max(yl, yh)`` and ``M(a, b)`` the mean of
``clamp(t, 0, 1)`` over ``[a, b]``. The cotangents of a column's cells enter only through
``sum_r G_r M(lo - r, hi - r)`` (``G_r`` the difference of the gathered cotangents), which is
the mean over ``[lo, hi]`` of a piecewise linear function; :func:`_column_sums` gives it and
its derivatives in ``lo`` and ``hi`` as sums of products of bounded terms (no cancellation),
and ``clamp'(mid) / 2`` under the span threshold of :func:`_raster.mean_clamp01`.
Derivatives of ``yl = y0 + t (y1 - y0)``, ``t = (xl - x0) / (x1 - x0)`` always appear
multiplied by ``sw``, and ``sw / (x1 - x0)`` lies in ``[0, 1]``, so nothing blows up for
near-vertical edges.

Differences from autodiff of ``_raster.accumulate`` (both only on measure-zero sets):

* Exactly vertical edges (``x1 == x0``): autodiff differentiates ``sgn(dx) * width`` with
  ``sgn`` held constant and returns a zero gradient for the edge's x coordinates; the true
  derivative of the (continuous, smooth across ``dx = 0``) signed width is ``+-1``, which is
  what this module returns (it matches finite differences; for an undeformed mesh all V edges
  are exactly vertical).
* At kinks (a coordinate exactly on a pixel boundary, ``clamp`` exactly at 0 or 1) this module
  takes the one-sided derivative consistent with the ``floor`` anchors (indicators of the
  half-open ``[c, c + 1)``), where autodiff of ``clip`` splits ties in half.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from . import _raster


def _anchors(bx, by, x0, y0, x1, y1):
    """Window anchors ``(ax, ay)`` (local) and ``(col0, row0)`` (pixels), as ``_raster.accumulate``."""
    ax = jnp.floor(jnp.minimum(x0, x1))
    ay = jnp.floor(jnp.minimum(y0, y1))
    return ax, ay, bx + ax.astype(jnp.int32), by + ay.astype(jnp.int32)


def _cells(bx, by, x0, y0, x1, y1, resolution: int, periodic: bool, span):
    """Anchors and flat scatter indices, exactly as ``_raster.accumulate`` computes them."""
    ax, ay, col0, row0 = _anchors(bx, by, x0, y0, x1, y1)
    idx, cidx = _raster.cell_indices(col0, row0, resolution, periodic, span)
    return ax, ay, row0, idx, cidx


def _column_sums(gcell, lo, hi, tau):
    """``sum_r G_r M_r``, ``sum_r G_r dM_r/dlo`` and ``sum_r G_r dM_r/dhi`` for one column,
    where ``G_r = gcell[r + 1] - gcell[r]`` and ``M_r = mean_clamp01(lo - r, hi - r)``.

    With ``Phi(t) = sum_r G_r clamp(t - r, 0, 1)`` (piecewise linear, slope ``G_r`` on row
    ``r``) the first sum is the mean of ``Phi`` over ``[lo, hi]``; with ``s = hi - lo`` and
    ``[a_r, b_r]`` the part of ``[lo, hi]`` in row ``r``, ``alpha_r = (a_r - lo) / s`` and
    ``beta_r = (b_r - lo) / s`` (both in ``[0, 1]``),

        d/dhi = sum_r G_r (beta_r^2 - alpha_r^2) / 2,
        d/dlo = sum_r G_r (beta_r - alpha_r) - d/dhi,
        mean  = Phi(lo) + s * d/dlo,

    products of bounded terms, with no cancellation. Under the span threshold (where the
    forward takes ``clamp`` of the midpoint) both derivatives are ``G_k / 2`` for the row
    ``k`` of the midpoint (0 if it lies in no row, by rounding).
    """
    s = hi - lo
    ok = s > tau
    inv = 1.0 / jnp.where(ok, s, 1.0)
    k = jnp.floor(0.5 * (lo + hi))
    phi_lo = s1 = s2 = g_k = 0.0
    for r in range(len(gcell) - 1):
        g = gcell[r + 1] - gcell[r]
        a = jnp.clip(lo, r, r + 1.0)
        b = jnp.clip(hi, r, r + 1.0)
        alpha = (a - lo) * inv
        beta = (b - lo) * inv
        e = g * (beta - alpha)
        s1 = s1 + e
        s2 = s2 + e * (alpha + beta)
        phi_lo = phi_lo + g * (a - r)
        g_k = jnp.where(k == r, g, g_k)  # 0 if the midpoint is in no row (rounding)
    d_hi = jnp.where(ok, 0.5 * s2, 0.5 * g_k)
    d_lo = jnp.where(ok, s1 - 0.5 * s2, 0.5 * g_k)
    return phi_lo + s * d_lo, d_lo, d_hi


def _window_patches(gdep, gcol, col0, row0, resolution: int, periodic: bool, span):
    """The cotangents at every cell of each edge's window, as one 2-D slice gather per array
    (instead of one gather per cell: 37 gathers of a 256^2 gradient become 2 per family).

    ``gdep`` and ``gcol`` are padded so that every window is one in-bounds slice that reads
    what :func:`_raster.cell_indices` addresses: periodic, wrapped copies of the first rows
    and columns; bounded, zeros for the dump cells (left, right, below the map) and copies of
    the overflow row ``M`` for the rows above it (``min(row, M)``), with the window's start
    clamped into the padding (a window wholly off the map reads only padding).
    Returns ``(g, gc)`` like the per-cell gathers: ``g[c][k]`` for column ``c``, window row
    ``k``; ``gc[c]`` the column cotangents (periodic; None otherwise).
    """
    m = resolution
    sx, sy = _raster.spans(span)
    nr, nc = sy + 2, sx + 1
    if periodic:
        rows = jnp.arange(m + nr - 1) % m
        cols = jnp.arange(m + nc - 1) % m
        src = gdep[rows][:, cols]
        start = jnp.stack([jnp.remainder(row0 - 1, m), jnp.remainder(col0, m)], axis=-1)
        gsrc = gcol[cols]
    else:
        rows = jnp.clip(jnp.arange(-nr, m + nr), -1, m)  # -1: a zero row
        src = jnp.concatenate([jnp.zeros((1, m), gdep.dtype), gdep], axis=0)[rows + 1]
        src = jnp.pad(src, ((0, 0), (nc, nc)))
        start = jnp.stack([jnp.clip(row0 - 1, -nr, m) + nr, jnp.clip(col0, -nc, m) + nc], axis=-1)
    # materialised: XLA would otherwise fuse the padding's index arithmetic into every read
    src = _raster.materialise_nd(src)
    dn = jax.lax.GatherDimensionNumbers(offset_dims=(1, 2), collapsed_slice_dims=(), start_index_map=(0, 1))
    patch = jax.lax.gather(src, start, dn, slice_sizes=(nr, nc), mode="promise_in_bounds")
    g = [[patch[:, k, c] for k in range(nr)] for c in range(nc)]
    gc = None
    if periodic:
        dn1 = jax.lax.GatherDimensionNumbers(offset_dims=(1,), collapsed_slice_dims=(), start_index_map=(0,))
        pc = jax.lax.gather(gsrc, start[:, 1:], dn1, slice_sizes=(nc,), mode="promise_in_bounds")
        gc = [pc[:, c] for c in range(nc)]
    return g, gc


@partial(jax.custom_vjp, nondiff_argnums=(4, 5, 6))
def _window_cotangents(gdep, gcol, col0, row0, resolution: int, periodic: bool, span):
    """:func:`_window_patches`, whose own reverse mode (the fits' ``J v``, the VJP of this
    VJP) deposits the cells one scatter each as the forward does: the transpose of the slice
    gather (a scatter of patches into the padded map, then the padding's transpose) made a
    128^2 fit's warm steps 2.6x slower and its step's compile 3.4 s longer."""
    return _window_patches(gdep, gcol, col0, row0, resolution, periodic, span)


def _window_cotangents_fwd(gdep, gcol, col0, row0, resolution, periodic, span):
    return _window_patches(gdep, gcol, col0, row0, resolution, periodic, span), (col0, row0)


def _window_cotangents_bwd(resolution, periodic, span, res, cts):
    col0, row0 = res
    g, gc = cts
    m = resolution
    dshape = (m if periodic else m + 1, m)
    idx, cidx = _raster.cell_indices(col0, row0, resolution, periodic, span)
    dtype = g[0][0].dtype
    flat = jnp.zeros(dshape[0] * dshape[1] + 1, dtype)  # + the dump slot
    for column, gcol_ in zip(idx, g):
        for i, v in zip(column, gcol_):
            flat = flat.at[i].add(v, mode="promise_in_bounds")
    csum = jnp.zeros(m, dtype)
    if periodic:
        for i, v in zip(cidx, gc):
            csum = csum.at[i].add(v, mode="promise_in_bounds")
    return flat[:-1].reshape(dshape), csum, None, None


_window_cotangents.defvjp(_window_cotangents_fwd, _window_cotangents_bwd)


def _backward(bx, by, x0, y0, x1, y1, weight, gdep, gcol, resolution, periodic, span, patches: bool = False):
    """Cotangents of ``(x0, y0, x1, y1, weight)`` (see the module docstring). ``patches``: gather
    the window cotangents as slices (:func:`_window_patches`: faster for one pass over many
    edges; the long-edge loops, which call this per chunk, keep the per-cell gathers, which
    need no padded copy of the map)."""
    m = resolution
    dtype = x0.dtype
    if patches:
        ax, ay, col0, row0 = _anchors(bx, by, x0, y0, x1, y1)
        g, gc = _window_cotangents(gdep, gcol, col0, row0, m, periodic, span)
    else:
        ax, ay, row0, idx, cidx = _cells(bx, by, x0, y0, x1, y1, m, periodic, span)
        # Gather the cotangent where the forward scattered (the dump slot reads 0).
        gflat = jnp.concatenate([gdep.reshape(-1), jnp.zeros(1, gdep.dtype)])
        g = [[gflat.at[i].get(mode="promise_in_bounds") for i in column] for column in idx]
        gc = [gcol.at[i].get(mode="promise_in_bounds") for i in cidx] if periodic else None

    X0 = x0 - ax
    X1 = x1 - ax
    Y0 = y0 - ay
    Y1 = y1 - ay
    dx = X1 - X0
    # Below |dx| = 1e-30 (and for vertical edges) the edge lies in one column (pixel units,
    # local coordinates < span + 1), where the slope terms cancel exactly: treat it as
    # vertical there, so the reciprocal stays finite (multiplies: XLA:CPU divides are slow).
    okr = jnp.abs(dx) > 1e-30
    rdx = 1.0 / jnp.where(okr, dx, 1.0)
    # computed once (XLA:CPU would otherwise recompute them in every fusion below)
    X0, X1, Y0, Y1, rdx = _raster.materialise(X0, X1, Y0, Y1, rdx)
    dx = X1 - X0
    sgn = jnp.sign(dx)
    okr = jnp.abs(dx) > 1e-30
    dy = Y1 - Y0
    x0_is_min = X0 <= X1
    t_lo = jnp.where(x0_is_min, 0.0, 1.0)
    y_lo = jnp.where(x0_is_min, Y0, Y1)
    y_hi = jnp.where(x0_is_min, Y1, Y0)
    xmin = jnp.minimum(X0, X1)
    xmax = jnp.maximum(X0, X1)
    row0f = row0.astype(dtype)

    gx0 = jnp.zeros_like(x0)
    gx1 = jnp.zeros_like(x0)
    gy0 = jnp.zeros_like(x0)
    gy1 = jnp.zeros_like(x0)
    gw = jnp.zeros_like(x0)
    gxmin = jnp.zeros_like(x0)
    gxmax = jnp.zeros_like(x0)
    sx, _ = _raster.spans(span)
    for c in range(sx + 1):
        xl = jnp.clip(xmin, c, c + 1.0)
        xh = jnp.clip(xmax, c, c + 1.0)
        width = xh - xl
        sw = sgn * width
        tl = jnp.where(okr, (xl - X0) * rdx, t_lo)
        th = jnp.where(okr, (xh - X0) * rdx, 1.0 - t_lo)
        yl = jnp.where(okr, Y0 + tl * dy, y_lo)
        yh = jnp.where(okr, Y0 + th * dy, y_hi)
        yl_lo = yl <= yh
        lo = jnp.minimum(yl, yh)
        hi = jnp.maximum(yl, yh)
        gcell = g[c]
        # q: d loss / d sw (per unit weight); plo, phi: d loss / d lo, hi (per unit sw * weight)
        mean, plo, phi = _column_sums(gcell, lo, hi, _raster._tau(dtype))
        q = gcell[0] + mean
        q, plo, phi = _raster.materialise(q, plo, phi)
        pyl = jnp.where(yl_lo, plo, phi)
        pyh = jnp.where(yl_lo, phi, plo)
        if periodic:
            q = q + gc[c] * (0.5 * (yl + yh) + row0f)
            pyl = pyl + 0.5 * gc[c]
            pyh = pyh + 0.5 * gc[c]
        gw = gw + sw * q
        # sw = clip_c(x1) - clip_c(x0): indicators of the half-open column [c, c + 1).
        in0 = (X0 >= c) & (X0 < c + 1.0)
        in1 = (X1 >= c) & (X1 < c + 1.0)
        wq = weight * q
        gx0 = gx0 - jnp.where(in0, wq, 0.0)
        gx1 = gx1 + jnp.where(in1, wq, 0.0)
        # yl, yh paths: d yl = t * dy1 + (1 - t) * dy0 + (dy / dx) * (dxl - (1 - t) dx0 - t dx1);
        # their cotangents carry sw, and sw * dy / dx = width * dy / |dx|.
        fy = weight * sw
        gy0 = gy0 + fy * (pyl * (1.0 - tl) + pyh * (1.0 - th))
        gy1 = gy1 + fy * (pyl * tl + pyh * th)
        kap = weight * jnp.where(okr, width * jnp.abs(rdx), 0.0) * dy
        gx0 = gx0 - kap * (pyl * (1.0 - tl) + pyh * (1.0 - th))
        gx1 = gx1 - kap * (pyl * tl + pyh * th)
        gxmin = gxmin + jnp.where((xmin >= c) & (xmin < c + 1.0), kap * pyl, 0.0)
        gxmax = gxmax + jnp.where((xmax >= c) & (xmax < c + 1.0), kap * pyh, 0.0)
    gx0 = gx0 + jnp.where(x0_is_min, gxmin, gxmax)
    gx1 = gx1 + jnp.where(x0_is_min, gxmax, gxmin)
    return (gx0.astype(x0.dtype), gy0.astype(y0.dtype), gx1.astype(x1.dtype),
            gy1.astype(y1.dtype), gw.astype(weight.dtype))


@partial(jax.custom_vjp, nondiff_argnums=(7, 8, 9))
def _accumulate(bx, by, x0, y0, x1, y1, weight, resolution, periodic, span):
    return _raster.accumulate(bx, by, x0, y0, x1, y1, weight, resolution, periodic, span)


def _accumulate_fwd(bx, by, x0, y0, x1, y1, weight, resolution, periodic, span):
    out = _raster.accumulate(bx, by, x0, y0, x1, y1, weight, resolution, periodic, span)
    return out, (bx, by, x0, y0, x1, y1, weight)


def _accumulate_bwd(resolution, periodic, span, res, cts):
    # The barrier keeps XLA from merging the recomputed window terms with the forward's
    # (common subexpressions), which would re-fuse the forward's scatters.
    res, cts = jax.lax.optimization_barrier((res, cts))
    bx, by, x0, y0, x1, y1, weight = res
    gdep, gcol = cts
    grads = _backward(bx, by, x0, y0, x1, y1, weight, gdep, gcol, resolution, periodic, span, patches=True)
    # materialised: XLA:CPU would otherwise recompute the whole backward inside every consumer
    return (None, None) + tuple(_raster.materialise(*grads))


_accumulate.defvjp(_accumulate_fwd, _accumulate_bwd)


def accumulate_fast(bx, by, x0, y0, x1, y1, weight, resolution: int, periodic: bool, span=1):
    """:func:`jaxcaustics._raster.accumulate` (same signature, outputs and values) with a
    hand-derived, cheap reverse mode. ``bx, by`` (integers) get no gradient."""
    return _accumulate(bx, by, x0, y0, x1, y1, weight, resolution, periodic, span)
