"""The hand-derived reverse mode of ``_raster_vjp.accumulate_fast`` against autodiff of
``_raster.accumulate`` and against central finite differences."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jaxcaustics import _raster, _raster_vjp  # noqa: E402

M = 7  # map resolution


def random_edges(seed, span, periodic, n=240):
    """Random edges no longer than ``span`` px, with vertical, horizontal and zero-length ones.

    Returns ``(bx, by, x0, y0, x1, y1, w, vertical)``, floats in float64.
    """
    rng = np.random.default_rng(seed)
    if periodic:
        bx = rng.integers(-2 * M, 3 * M, n)
        by = rng.integers(-2 * M, 3 * M, n)
    else:  # some edges off the map, some straddling its borders
        bx = rng.integers(-3, M + 2, n)
        by = rng.integers(-3, M + 3, n)
    x0 = rng.uniform(-1.5, 1.5, n)
    y0 = rng.uniform(-1.5, 1.5, n)
    x1 = x0 + rng.uniform(-span, span, n)
    y1 = y0 + rng.uniform(-span, span, n)
    kind = np.arange(n) % 6
    x1 = np.where((kind == 1) | (kind == 3), x0, x1)  # vertical; 3: zero-length
    y1 = np.where((kind == 2) | (kind == 3), y0, y1)  # horizontal
    w = rng.normal(size=n)
    vertical = x1 == x0
    cast = lambda a, t: jnp.asarray(a, t)  # noqa: E731
    return (cast(bx, jnp.int32), cast(by, jnp.int32), cast(x0, jnp.float64),
            cast(y0, jnp.float64), cast(x1, jnp.float64), cast(y1, jnp.float64),
            cast(w, jnp.float64), vertical)


def functional(seed, periodic):
    rng = np.random.default_rng(1000 + seed)
    rows = M if periodic else M + 1
    gd = jnp.asarray(rng.normal(size=(rows, M)))
    gc = jnp.asarray(rng.normal(size=M)) if periodic else jnp.zeros(M)
    return gd, gc


CASES = [(seed, span, periodic) for seed, (span, periodic) in
         enumerate([(1, True), (1, False), (2, True), (2, False)])]


@pytest.mark.parametrize("seed,span,periodic", CASES)
def test_values_identical(seed, span, periodic):
    *edges, _ = random_edges(seed, span, periodic)
    for wrap in (lambda f: f, jax.jit):
        ref = wrap(lambda *a: _raster.accumulate(*a, M, periodic, span))(*edges)
        new = wrap(lambda *a: _raster_vjp.accumulate_fast(*a, M, periodic, span))(*edges)
        for r, v in zip(ref, new):
            assert r.shape == v.shape and r.dtype == v.dtype
            np.testing.assert_array_equal(np.asarray(r), np.asarray(v))


def _grads(acc, edges, gd, gc, periodic, span):
    bx, by = edges[:2]

    def loss(x0, y0, x1, y1, w):
        dep, csum = acc(bx, by, x0, y0, x1, y1, w, M, periodic, span)
        return jnp.sum(dep * gd) + jnp.sum(csum * gc)

    return [np.asarray(g) for g in jax.jit(jax.grad(loss, argnums=(0, 1, 2, 3, 4)))(*edges[2:])]


@pytest.mark.parametrize("seed,span,periodic", CASES)
def test_grad_matches_autodiff(seed, span, periodic):
    *edges, vertical = random_edges(seed, span, periodic)
    gd, gc = functional(seed, periodic)
    ref = _grads(_raster.accumulate, edges, gd, gc, periodic, span)
    new = _grads(_raster_vjp.accumulate_fast, edges, gd, gc, periodic, span)
    for k, (r, v) in enumerate(zip(ref, new)):
        assert np.all(np.isfinite(v))
        # Exactly vertical edges included: _raster writes the signed width as
        # clip(x1) - clip(x0), differentiable through dx = 0, so autodiff agrees there too.
        scale = np.max(np.abs(r))
        assert scale > 0
        np.testing.assert_allclose(v, r, rtol=1e-10, atol=1e-10 * scale)


def _per_edge_loss(edges, gd, gc, periodic, span):
    """Loss of each edge on its own (the loss is a sum over edges): a function of the edge
    coordinates returning one value per edge."""
    bx, by = edges[:2]

    def one(bx, by, x0, y0, x1, y1, w):
        dep, csum = _raster.accumulate(bx[None], by[None], x0[None], y0[None], x1[None],
                                       y1[None], w[None], M, periodic, span)
        return jnp.sum(dep * gd) + jnp.sum(csum * gc)

    return jax.jit(lambda *c: jax.vmap(one)(bx, by, *c))


@pytest.mark.parametrize("seed,span,periodic", CASES)
def test_grad_matches_finite_differences(seed, span, periodic):
    *edges, vertical = random_edges(seed, span, periodic)
    gd, gc = functional(seed, periodic)
    new = _grads(_raster_vjp.accumulate_fast, edges, gd, gc, periodic, span)
    f = _per_edge_loss(edges, gd, gc, periodic, span)
    coords = list(edges[2:])
    h = 1e-6
    for k in range(5):
        plus = coords.copy()
        minus = coords.copy()
        plus[k] = coords[k] + h
        minus[k] = coords[k] - h
        fd = (np.asarray(f(*plus)) - np.asarray(f(*minus))) / (2 * h)
        scale = np.max(np.abs(fd))
        # a perturbation may cross a kink (pixel boundary) of an edge; allow very few
        bad = ~np.isclose(new[k], fd, rtol=1e-5, atol=1e-6 * scale)
        assert np.sum(bad) <= 1, (k, np.nonzero(bad), new[k][bad], fd[bad])
        if k in (0, 2):  # the vertical edges' x gradients are non-trivial and right
            assert np.max(np.abs(new[k][vertical])) > 0
            np.testing.assert_allclose(new[k][vertical], fd[vertical], rtol=1e-5,
                                       atol=1e-6 * scale)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
@pytest.mark.parametrize("periodic", [True, False])
def test_degenerate_edges_finite(dtype, periodic):
    """Vertical, zero-length, tiny and near-threshold edges: finite values and gradients."""
    tiny = [0.0, 1e-310, 1e-40, 1e-39, 1e-35, 1e-31, 1e-30, 1e-29, 1e-13, 1e-12, 3e-12, 1e-9, 1e-7, 1e-6, 3e-6, 1e-5]
    rows = []
    for t in tiny:
        for ddx, ddy in [(t, 0.0), (0.0, t), (t, t), (-t, t), (1.0, t), (t, 1.0), (-1.0, -t)]:
            rows.append((0.3, 0.6, 0.3 + ddx, 0.6 + ddy))
            rows.append((0.0, 0.0, ddx, ddy))  # on the pixel corner
            rows.append((0.999999, 1.0 - 1e-7, 0.999999 + ddx, 1.0 - 1e-7 + ddy))
    a = np.array(rows)
    n = len(a)
    x0, y0, x1, y1 = (jnp.asarray(a[:, i], dtype) for i in range(4))
    bx = jnp.full(n, 3, jnp.int32)
    by = jnp.full(n, 2, jnp.int32)
    w = jnp.asarray(np.random.default_rng(0).normal(size=n), dtype)
    gd, gc = functional(0, periodic)
    gd, gc = gd.astype(dtype), gc.astype(dtype)
    for span in (1, 2):
        dep, csum = _raster_vjp.accumulate_fast(bx, by, x0, y0, x1, y1, w, M, periodic, span)
        assert np.all(np.isfinite(dep)) and np.all(np.isfinite(csum))
        grads = _grads(_raster_vjp.accumulate_fast, (bx, by, x0, y0, x1, y1, w), gd, gc,
                       periodic, span)
        for g in grads:
            assert g.dtype == dtype
            assert np.all(np.isfinite(g))
            # |d loss / d coordinate| is bounded by a few |w| * max|cotangent| per cell
            assert np.max(np.abs(g)) < 1e3


def test_no_gradient_for_integer_bases():
    *edges, _ = random_edges(0, 1, True, n=10)
    bx, by, x0, y0, x1, y1, w = edges

    def loss(x0):
        dep, csum = _raster_vjp.accumulate_fast(bx, by, x0, y0, x1, y1, w, M, True, 1)
        return jnp.sum(dep ** 2) + jnp.sum(csum)

    g = jax.grad(loss)(x0)
    assert g.shape == x0.shape and np.all(np.isfinite(g))
    # vjp w.r.t. all inputs works (integers get float0 zeros)
    out, vjp = jax.vjp(lambda *a: _raster_vjp.accumulate_fast(*a, M, True, 1), *edges)
    cts = vjp(out)
    assert cts[0].dtype == jax.dtypes.float0 and cts[1].dtype == jax.dtypes.float0


@pytest.mark.parametrize("span,periodic", [((2, 1), True), ((1, 2), False), ((2, 2), True), ((3, 2), False)])
def test_window_slices_equal_per_cell_gathers(span, periodic):
    # The hand-written VJP reads each window's cotangents as one slice of a padded copy of the
    # map (wrapped copies periodic; zeros for the dump cells and copies of the overflow row
    # bounded): the same numbers as one gather per cell, for windows on, across and wholly off
    # the map (anchors up to 3M away), and the same reverse mode (the fits' J v).
    bx, by, x0, y0, x1, y1, w, _ = random_edges(7, 1, periodic, n=400)
    x1, y1 = x0 + span[0] * (x1 - x0), y0 + span[1] * (y1 - y0)  # up to the window in each axis
    bx, by = bx * 3 - M, by * 3 - M  # far off the map on every side too
    rows = M if periodic else M + 1
    rng = np.random.default_rng(3)
    gdep = jnp.asarray(rng.normal(size=(rows, M)))
    gcol = jnp.asarray(rng.normal(size=M))

    def back(gd, gc, patches):
        return _raster_vjp._backward(bx, by, x0, y0, x1, y1, w, gd, gc, M, periodic, span, patches=patches)

    a, b = back(gdep, gcol, True), back(gdep, gcol, False)
    for p, q in zip(a, b):
        np.testing.assert_array_equal(np.asarray(p), np.asarray(q))
    u = tuple(jnp.asarray(rng.normal(size=x0.shape)) for _ in range(5))
    ja = jax.vjp(lambda gd, gc: back(gd, gc, True), gdep, gcol)[1](u)
    jb = jax.vjp(lambda gd, gc: back(gd, gc, False), gdep, gcol)[1](u)
    for p, q in zip(ja, jb):
        np.testing.assert_allclose(np.asarray(p), np.asarray(q), rtol=1e-12, atol=1e-12)
