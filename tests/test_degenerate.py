"""The degenerate-triangle splat, forced in float64 (every triangle below the threshold):
energy and placement. Degenerate triangles are deposited as a bilinear point splat of their
exact energy at their centroid."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics import _raster_mesh


def _bump_scene(sun, periodic, m=32):
    # a focusing bump well inside the square (its tails are below 1e-8 of it at the border)
    surf = jc.GaussianBump(jnp.asarray(0.004), jnp.asarray(0.08), jnp.asarray([0.05, -0.03]), 1.0,
                           resolution=48, periodic=periodic)
    return surf, jc.Sun(sun), jc.Water(1.333), jc.Floor(0.5, m)


def _numpy_splat(px, py, val, m):
    """Independent bilinear splat (pixel centres at k + 1/2; neighbours off a bounded map go
    to the nearest pixel on it; points off the map are dropped)."""
    out = np.zeros((m, m))
    for x, y, v in zip(px, py, val):
        if not (0 <= x < m and 0 <= y < m):
            continue
        fx, fy = x - 0.5, y - 0.5
        ix, iy = int(np.floor(fx)), int(np.floor(fy))
        tx, ty = fx - ix, fy - iy
        for dx, dy, w in ((0, 0, (1 - tx) * (1 - ty)), (1, 0, tx * (1 - ty)), (0, 1, (1 - tx) * ty), (1, 1, tx * ty)):
            out[min(max(iy + dy, 0), m - 1), min(max(ix + dx, 0), m - 1)] += w * v
    return out


def test_forced_splat_places_each_triangle_at_its_centroid(monkeypatch):
    # Flat water under an oblique sun, bounded: every caustic triangle is its specular triangle
    # moved by depth * tan(refracted angle) (Snell, in NumPy here), carrying E0 cos(i) x area.
    n, m, depth, ior = 12, 10, 0.3, 1.333
    d = np.array([0.3, 0.1, -1.0])
    d /= np.linalg.norm(d)
    eta = 1 / ior
    t = np.array([eta * d[0], eta * d[1], -np.sqrt(1 - eta**2 * (1 - d[2] ** 2))])
    shift = depth * t[:2] / -t[2]
    surf = jc.GaussianBump(jnp.asarray(0.0), jnp.asarray(0.1), jnp.asarray([0.0, 0.0]), 1.0, resolution=n)
    monkeypatch.setattr(_raster_mesh, "_degenerate_threshold", lambda dtype, nominal: 1e30)  # every triangle
    got = np.asarray(jc.render(surf, jc.Sun(tuple(d)), jc.Water(ior), jc.Floor(depth, m)).irradiance)
    g = -0.5 + np.arange(n) / (n - 1)
    x, y = np.meshgrid(g, g)
    tri = [((x[:-1, :-1] + x[:-1, 1:] + x[1:, 1:]) / 3, (y[:-1, :-1] + y[:-1, 1:] + y[1:, 1:]) / 3),
           ((x[:-1, :-1] + x[1:, 1:] + x[1:, :-1]) / 3, (y[:-1, :-1] + y[1:, 1:] + y[1:, :-1]) / 3)]
    cx = np.concatenate([a.ravel() for a, _ in tri]) + shift[0]
    cy = np.concatenate([b.ravel() for _, b in tri]) + shift[1]
    energy = -d[2] * 0.5 / (n - 1) ** 2 / (1.0 / m) ** 2  # W/m^2 x px^2 per triangle
    want = _numpy_splat((cx + 0.5) * m, (cy + 0.5) * m, np.full(cx.size, energy), m)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_forced_splat_bounded_keeps_energy(monkeypatch):
    # points inside a bounded map keep all their energy, also within half a pixel of its edge
    scene = _bump_scene((0.0, 0.0, -1.0), periodic=False)
    exact = jc.render(*scene)
    monkeypatch.setattr(_raster_mesh, "_degenerate_threshold", lambda dtype, nominal: 1e30)
    forced = jc.render(*scene)
    assert float(np.sum(forced.irradiance)) == pytest.approx(float(np.sum(exact.irradiance)), rel=1e-12)
    assert float(forced.escaped) == pytest.approx(float(exact.escaped), abs=1e-12)


def test_forced_splat_flat_periodic_is_uniform(monkeypatch):
    # flat water, mesh = map: two centroids per pixel, at (1/3, 2/3) and (2/3, 1/3) of the cell;
    # the periodic bilinear splat spreads them back to exactly cos(theta) everywhere
    monkeypatch.setattr(_raster_mesh, "_degenerate_threshold", lambda dtype, nominal: 1e30)
    sun = np.array([0.3, 0.2, -1.0])
    cos = -sun[2] / np.linalg.norm(sun)
    img = np.asarray(jc.caustic_map(np.zeros((16, 16)), size=1.0, depth=0.4, resolution=16, sun=tuple(sun)))
    np.testing.assert_allclose(img, cos, rtol=1e-12)
