"""The rasteriser against brute-force supersampled coverage."""

import jax.numpy as jnp
import numpy as np
import pytest


def cross2(u, v):
    return u[0] * v[1] - u[1] * v[0]

from jaxcaustics import _raster


def brute_coverage(tri, m, sub=256, periodic=False):
    """Fraction of each pixel inside the triangle, by point sampling (sub x sub per pixel)."""
    a, b, c = np.asarray(tri, float)
    lo = np.floor(np.min(tri, axis=0)).astype(int)
    hi = np.ceil(np.max(tri, axis=0)).astype(int)
    out = np.zeros((m, m))
    t = (np.arange(sub) + 0.5) / sub
    for px in range(lo[0], hi[0]):
        for py in range(lo[1], hi[1]):
            X, Y = np.meshgrid(px + t, py + t)

            def side(p, q):
                return (q[0] - p[0]) * (Y - p[1]) - (q[1] - p[1]) * (X - p[0])

            s1, s2, s3 = side(a, b), side(b, c), side(c, a)
            inside = ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))
            if periodic:
                out[py % m, px % m] += inside.mean()
            elif 0 <= px < m and 0 <= py < m:
                out[py, px] += inside.mean()
    return out


@pytest.mark.parametrize(
    "tri",
    [
        [[2.3, 1.7], [3.1, 2.2], [2.6, 2.9]],  # small, inside the fast window
        [[1.2, 1.1], [9.7, 3.4], [4.4, 11.8]],  # much larger than the window (long edges)
        [[5.5, 5.5], [3.2, 9.1], [8.9, 7.3]],  # clockwise (flipped): negative coverage
        [[3.0, 3.0], [5.0, 3.0], [5.0, 6.0]],  # vertices and edges on pixel boundaries
    ],
)
def test_triangle_matches_brute_force(tri):
    m = 14
    tri = np.asarray(tri)
    signed = 0.5 * cross2(tri[1] - tri[0], tri[2] - tri[0])
    got = np.asarray(_raster.rasterise_triangles(jnp.asarray(tri)[None], jnp.ones(1), m, periodic=False))
    want = brute_coverage(tri, m) * np.sign(signed)
    # point sampling at 256^2 per pixel: error <~ perimeter-in-pixel / 256
    assert np.max(np.abs(got - want)) < 4e-3
    assert abs(got.sum() - signed) < 1e-12


def test_triangle_wraps_periodically():
    m = 8
    tri = np.array([[6.5, 6.2], [9.3, 7.0], [7.1, 10.4]])  # crosses both seams
    got = np.asarray(_raster.rasterise_triangles(jnp.asarray(tri)[None], jnp.ones(1), m, periodic=True))
    want = brute_coverage(tri, m, periodic=True)
    assert np.max(np.abs(got - want)) < 4e-3
    assert abs(got.sum() - 0.5 * abs(cross2(tri[1] - tri[0], tri[2] - tri[0]))) < 1e-12


def test_bounded_keeps_only_inside():
    m = 6
    tri = np.array([[-2.0, 1.0], [4.0, -1.5], [3.0, 8.5]])
    got = np.asarray(_raster.rasterise_triangles(jnp.asarray(tri)[None], jnp.ones(1), m, periodic=False))
    want = brute_coverage(tri, m)
    assert np.max(np.abs(got - want)) < 4e-3


def test_mean_clamp_exact_and_finite():
    a = jnp.array([-1.0, -0.5, 0.2, 0.9, 0.3, 1.5, 0.4])
    b = jnp.array([-0.5, 0.5, 0.6, 1.3, 0.3, 2.0, 0.4 + 1e-14])
    got = np.asarray(_raster.mean_clamp01(a, b))

    def exact(lo, hi):
        if hi == lo:
            return min(max(lo, 0), 1)
        t = np.linspace(lo, hi, 200001)
        return np.trapezoid(np.clip(t, 0, 1), t) / (hi - lo)

    want = [exact(float(x), float(y)) for x, y in zip(a, b)]
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_column_areas_match_mean_clamp():
    # one reciprocal per column: equal to sw * mean_clamp01 row by row up to rounding
    rng = np.random.default_rng(3)
    lo = rng.uniform(0.0, 1.0, 64)
    hi = lo + np.concatenate([rng.uniform(0.0, 2.0, 60), [0.0, 1e-14, 1e-7, 2.0]])
    sw = rng.uniform(-1.0, 1.0, 64)
    got = _raster.column_areas(jnp.asarray(sw), jnp.asarray(lo), jnp.asarray(hi), 3)
    for r, g in enumerate(got):
        want = sw * np.asarray(_raster.mean_clamp01(jnp.asarray(lo - r), jnp.asarray(hi - r)))
        np.testing.assert_allclose(np.asarray(g), want, rtol=1e-12, atol=1e-15)


def test_seam_widths_match_direct_overlaps():
    """Folded signed column widths against per-edge interval overlaps (numpy, one loop)."""
    m = 8
    rng = np.random.default_rng(4)
    x0 = rng.uniform(-3 * m, 3 * m, 50)
    x0[:3] = [2.0, 7.999999, -8.0]  # on column boundaries and the fold
    # edges up to half the map long (seam edges are a few pixels)
    x1 = x0 + np.concatenate([rng.uniform(-4.0, 4.0, 45), [0.0, 1e-9, -1e-9, 3.0, -3.0]])
    w = rng.normal(size=50)

    def direct(x0, x1, w):
        out = np.zeros(m)
        for a, b, c in zip(x0, x1, w):
            lo, hi = min(a, b), max(a, b)
            sign = 1.0 if b >= a else -1.0
            for k in range(int(np.floor(lo)), int(np.floor(hi)) + 1):
                out[k % m] += c * sign * max(0.0, min(hi, k + 1.0) - max(lo, float(k)))
        return out
    for span in (1, 4):  # the dense path (some edges longer than span) and the local one
        short = np.abs(x1 - x0) <= span
        for sel in (slice(None), short):
            got = _raster.seam_widths(jnp.asarray(x0[sel]), jnp.asarray(x1[sel]), jnp.asarray(w[sel]), m, span)
            want = direct(x0[sel], x1[sel], w[sel])
            np.testing.assert_allclose(np.asarray(got), want, rtol=1e-12, atol=1e-12)
