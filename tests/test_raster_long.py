"""The long-edge path (chunked while loops): exact coverage for edges of any length, under
jit/grad/vmap, chunk sizes that cannot change results, and its first- and second-level
reverse modes against float64 finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcaustics import _raster, _raster_long


def _clip(poly, axis, value, keep_below):
    """Sutherland-Hodgman: keep the part of ``poly`` with coordinate ``axis`` <= value (or >=)."""
    out = []
    for i in range(len(poly)):
        p, q = poly[i], poly[(i + 1) % len(poly)]
        pin = p[axis] <= value if keep_below else p[axis] >= value
        qin = q[axis] <= value if keep_below else q[axis] >= value
        if pin:
            out.append(p)
        if pin != qin:
            t = (value - p[axis]) / (q[axis] - p[axis])
            out.append(p + t * (q - p))
    return out


def _area(poly):
    if len(poly) < 3:
        return 0.0
    p = np.asarray(poly)
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def exact_coverage(tri, m, periodic):
    """Signed area of the triangle in every pixel, by exact polygon clipping (NumPy)."""
    tri = np.asarray(tri, np.float64)
    sign = np.sign(_area(list(tri)))
    out = np.zeros((m, m))
    lo = np.floor(tri.min(axis=0)).astype(int)
    hi = np.ceil(tri.max(axis=0)).astype(int)
    for j in range(lo[1], hi[1]):
        for i in range(lo[0], hi[0]):
            if not periodic and not (0 <= i < m and 0 <= j < m):
                continue
            poly = list(tri)
            for axis, value, below in ((0, i, False), (0, i + 1, True), (1, j, False), (1, j + 1, True)):
                poly = _clip(poly, axis, value, below)
                if not poly:
                    break
            out[j % m, i % m] += abs(_area(poly)) * sign
    return out


TRIANGLES = [
    ([[1.2, 1.1], [9.7, 3.4], [4.4, 11.8]], False),  # larger than the window, inside
    ([[-30.5, 2.2], [45.1, 5.7], [3.3, 60.9]], False),  # far past every side of the map
    ([[2.5, -400.2], [3.7, 500.6], [5.1, 1.3]], False),  # nearly vertical, far above and below
    ([[6.6, 5.4], [-3.1, 9.9], [8.2, 2.2]], False),  # clockwise
    ([[6.5, 6.2], [29.3, 7.1], [7.1, 26.4]], True),  # wraps twice in x and y
    ([[1.5, 1.2], [2.3, 41.9], [3.1, 2.6]], True),  # thin, long in y
]


@pytest.mark.parametrize("tri,periodic", TRIANGLES)
def test_long_triangles_exact(tri, periodic):
    m = 10
    got = np.asarray(_raster.rasterise_triangles(jnp.asarray(tri)[None], jnp.ones(1), m, periodic))
    want = exact_coverage(tri, m, periodic)
    np.testing.assert_allclose(got, want, atol=2e-9 * max(1.0, abs(_area(list(np.asarray(tri))))))


def test_chunk_sizes_do_not_change_results(monkeypatch):
    m = 12
    tris = jnp.asarray([t for t, p in TRIANGLES if not p] * 3) + jnp.arange(12.0)[:, None, None] * 0.37
    inten = jnp.linspace(0.5, 2.0, tris.shape[0])
    ref = np.asarray(_raster.rasterise_triangles(tris, inten, m, False))
    monkeypatch.setattr(_raster_long, "EDGE_CHUNK", 5)
    monkeypatch.setattr(_raster_long, "PIECE_CHUNK", 7)  # hundreds of loop trips
    small = np.asarray(_raster.rasterise_triangles(tris, inten, m, False))
    np.testing.assert_allclose(small, ref, atol=1e-11)


def _long_map(flat, bx, by, is_long, m, periodic):
    x0, y0, x1, y1, w = flat
    dep, cs = _raster_long.long_edges(bx, by, x0, y0, x1, y1, w, is_long, m, periodic)
    return _raster.resolve(dep, cs, m, periodic)


def _random_edges(seed, count, m):
    rng = np.random.default_rng(seed)
    bx = rng.integers(-3, m + 3, count).astype(np.int32)
    by = rng.integers(-3, m + 3, count).astype(np.int32)
    x0, y0 = rng.uniform(0, 1, (2, count))
    x1, y1 = rng.uniform(-25, 25, (2, count))
    w = rng.normal(size=count)
    is_long = np.arange(count) % 5 != 0  # some edges are not flagged
    return (jnp.asarray(bx), jnp.asarray(by), jnp.asarray(is_long)), tuple(jnp.asarray(a) for a in (x0, y0, x1, y1, w))


@pytest.mark.parametrize("periodic", [False, True])
def test_long_edges_vjp_and_double_vjp_match_finite_differences(periodic):
    m = 9
    (bx, by, is_long), flat = _random_edges(1, 23, m)
    rng = np.random.default_rng(2)
    f = jax.jit(lambda *fl: _long_map(fl, bx, by, is_long, m, periodic))
    out, vjp = jax.vjp(f, *flat)
    u = jnp.asarray(rng.normal(size=out.shape))
    v = tuple(jnp.asarray(rng.normal(size=a.shape)) for a in flat)
    eps = 1e-7
    fd = (f(*(a + eps * b for a, b in zip(flat, v))) - f(*(a - eps * b for a, b in zip(flat, v)))) / (2 * eps)
    ad = sum(jnp.vdot(g, b) for g, b in zip(vjp(u), v))
    assert abs(float(ad) - float(jnp.vdot(u, fd))) < 1e-6 * float(jnp.linalg.norm(u) * jnp.linalg.norm(fd))
    # J v as the VJP of the VJP (what inverse's forward mode does), against the same differences
    _, vjp2 = jax.vjp(vjp, jnp.zeros_like(out))
    (jv,) = jax.jit(vjp2)(v)
    np.testing.assert_allclose(np.asarray(jv), np.asarray(fd), atol=1e-6 * float(jnp.max(jnp.abs(fd))))


def test_long_edges_under_vmap():
    m = 8
    (bx, by, is_long), flat = _random_edges(3, 17, m)
    scales = jnp.asarray([0.2, 1.0, 1.7])
    f = lambda s: _long_map((flat[0], flat[1], flat[2] * s, flat[3] * s, flat[4]), bx, by, is_long, m, False)  # noqa: E731
    batched = jax.vmap(f)(scales)
    for k, s in enumerate(scales):
        np.testing.assert_allclose(np.asarray(batched[k]), np.asarray(f(s)), atol=1e-12)
    g = jax.vmap(jax.grad(lambda s: jnp.sum(f(s) ** 2)))(scales)
    assert np.all(np.isfinite(np.asarray(g)))


def test_second_derivative_through_long_edges_raises():
    m = 6
    (bx, by, is_long), flat = _random_edges(4, 7, m)
    loss = lambda x1: jnp.sum(_long_map((flat[0], flat[1], x1, flat[3], flat[4]), bx, by, is_long, m, False) ** 2)  # noqa: E731
    with pytest.raises(NotImplementedError, match="second derivatives"):
        jax.jacrev(jax.grad(loss))(flat[2])  # reverse over reverse
    with pytest.raises(TypeError, match="forward-mode"):
        jax.hessian(loss)(flat[2])  # forward over reverse: JAX refuses custom_vjp under jvp


def _waves(n, slope):
    t = -0.5 + np.arange(n) / n
    x, y = np.meshgrid(t, t)
    h = np.zeros((n, n))
    for (kx, ky), ph in zip([(2, 1), (-1, 3), (3, -2)], [0.3, 2.1, 4.4]):
        h += np.sin(2 * np.pi * (kx * x + ky * y) + ph) / (2 * np.pi * np.hypot(kx, ky))
    return h * slope / np.max(np.hypot(*np.gradient(h, 1 / n)))


def _sun(deg):
    th = np.deg2rad(deg)
    return (np.sin(th), 0.0, -np.cos(th))


def test_grazing_sun_steeper_slopes_refused_under_jit_grad():
    """The issue's case (48^2, slopes up to 0.4, 89 deg sun) lights facets from behind: the
    model has no self-shadowing, so it refuses clearly, also under jit(grad), instead of a map
    that goes negative."""
    import jaxcaustics as jc

    h = jnp.asarray(_waves(48, 0.4))
    loss = lambda h: jnp.sum(jc.caustic_map(h, size=1.0, depth=1.0, resolution=32, sun=_sun(89.0)) ** 2)  # noqa: E731
    with pytest.raises(ValueError, match="sun: .*self-shadowing"):  # on values
        loss(h)
    # traced, under jit(grad): tests/test_traced_checks.py (in a child process)


def test_grazing_sun_jit_grad_matches_finite_differences():
    """An 80 deg sun over slopes up to 0.15 (< tan 10 deg: every facet lit) with a floor at 3 m:
    grazing, strongly focused light, long edges everywhere, differentiated under jit(grad)
    through the one-call API. Kinks (vertices crossing pixel edges) make coarse differences
    wander; they converge to the gradient as eps shrinks."""
    import jaxcaustics as jc

    h = _waves(48, 0.15)

    def loss(h):
        return jnp.sum(jc.caustic_map(h, size=1.0, depth=3.0, resolution=32, sun=_sun(80.0)) ** 2)

    g = jax.jit(jax.grad(loss))(jnp.asarray(h))
    assert np.all(np.isfinite(np.asarray(g)))
    lj = jax.jit(loss)
    for seed in (10, 11):
        v = jnp.asarray(np.random.default_rng(seed).normal(size=h.shape))
        ad = float(jnp.vdot(g, v))
        # measured: relative differences 2.4e-5 / 4.2e-6 at eps 1e-8, 2.6e-7 / 5.4e-8 at 1e-9
        fd = [float((lj(h + e * v) - lj(h - e * v)) / (2 * e)) for e in (1e-8, 1e-9)]
        assert abs(fd[1] - ad) < 2e-6 * abs(ad) and abs(fd[0] - ad) < 1e-4 * abs(ad), (ad, fd)
    # long edges: neighbouring nodes land several fast-path windows (2 px here) apart
    from jaxcaustics._optics import trace_rays
    from jaxcaustics._receivers import floor_hits

    mesh = jc.HeightField(jnp.asarray(h), 1.0).mesh(1)
    hits = floor_hits(mesh, trace_rays(mesh, jc.Sun(_sun(80.0)), jc.Water()).ray, jnp.asarray(3.0), 32)
    dx, dy = hits.disp_x, hits.disp_y
    step = 32 / 48
    span = np.hypot(np.diff(np.asarray(dx), axis=1) + step, np.diff(np.asarray(dy), axis=1))
    assert span.max() > 3 * 2 and np.mean(span > 2) > 0.05
