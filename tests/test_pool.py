"""A pool: the floor and four walls as receivers (jc.pool, jc.Scene, jc.caustic_maps).

Flat water under an oblique sun against the analytic maps (dark strip of width
depth·tan θt along the near wall, the far wall at E0 cos θ tan θt, partial pixels exact);
energy: the maps' powers add up to the power entering the water (1e-9, float64); gradients
with respect to the heights against float64 finite differences; refusals.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc

S, H, N, R = 2.0, 1.2, 32, 32
IOR = 1.333
ROWS = int(np.ceil(R * H / S))


def _sun(theta_deg, phi_deg=0.0):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return (np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), -np.cos(t))


def _waves(amplitude):
    """``amplitude sin(kx (x + S/2)) sin(ky (y + S/2))``: zero all round the rim (no light
    reaches a wall above z = 0), as two plane waves."""
    kx, ky = 2 * np.pi / S, 3 * np.pi / S
    a = jnp.asarray(amplitude, float) / 2
    phase = np.pi / 2 + kx * S / 2
    return jc.SineWaves(jnp.stack([a, -a]), jnp.asarray([kx, kx]), jnp.asarray([-ky, ky]),
                        jnp.asarray([phase - ky * S / 2, phase + ky * S / 2]), S, resolution=N, periodic=False)


@pytest.fixture(scope="module")
def maps_of():
    run = jax.jit(lambda surf, sun: jc.caustic_maps(jc.Scene(surf, jc.Sun(sun), jc.Water(IOR), jc.pool(S, H, R))))
    return lambda amplitude, sun: {k: np.asarray(v) for k, v in run(_waves(amplitude), jnp.asarray(sun)).items()}


def _power(maps):
    return sum(v.sum() * (S / v.shape[1]) * ((S if k == "floor" else H) / v.shape[0]) for k, v in maps.items())


def _tan_t(theta_deg):
    st = np.sin(np.radians(theta_deg)) / IOR
    return st / np.sqrt(1 - st * st)


def test_pool_receivers_follow_the_contract():
    recv = jc.pool(size=S, depth=H, resolution=R)
    assert [r.name for r in recv] == ["floor", "wall_x0", "wall_x1", "wall_y0", "wall_y1"]
    floor, x0, x1, y0, y1 = recv
    assert floor.origin == (-1.0, -1.0, -H) and floor.u == (S, 0, 0) and floor.v == (0, S, 0) and floor.resolution == (R, R)
    assert x0.origin[0] == -S / 2 and x1.origin[0] == S / 2 and y0.origin[1] == -S / 2 and y1.origin[1] == S / 2
    assert all(w.v == (0, 0, H) and w.resolution == (ROWS, R) for w in recv[1:])
    assert x0.u == (0, S, 0) and y0.u == (S, 0, 0)


def test_flat_water_oblique_sun_matches_the_analytic_maps(maps_of):
    theta = 40.0
    maps = maps_of(0.0, _sun(theta))
    e = np.cos(np.radians(theta))
    strip = H * _tan_t(theta) / S * R  # dark strip along wall_x0, in floor pixels
    cover = np.clip(np.arange(R) + 1 - strip, 0, 1)
    assert np.allclose(maps["floor"], e * cover[None, :], atol=1e-12)
    assert np.allclose(maps["wall_x1"], e * _tan_t(theta), atol=1e-12)  # the far wall, lit all over
    for w in ("wall_x0", "wall_y0", "wall_y1"):
        assert np.abs(maps[w]).max() < 1e-12
    assert abs(_power(maps) - e * S * S) < 1e-9 * e * S * S


def test_sun_towards_a_corner_lights_two_walls_with_their_analytic_irradiance(maps_of):
    theta, phi = 45.0, 30.0
    maps = maps_of(0.0, _sun(theta, phi))
    e = np.cos(np.radians(theta))
    assert abs(_power(maps) - e * S * S) < 1e-9 * e * S * S  # split exactly at the vertical corner
    # the refracted beam t: a wall point is lit if its ray, traced back up, started in the opening
    tt = _tan_t(theta)
    tx, ty = tt * np.cos(np.radians(phi)), tt * np.sin(np.radians(phi))  # horizontal travel per unit depth
    sub = (np.arange(16) + 0.5) / 16
    for name, level, travel_along, travel_across in (("wall_x1", e * tx, ty, tx), ("wall_y1", e * ty, tx, ty)):
        along = -S / 2 + (np.arange(R)[:, None] + sub[None, :]).ravel() * S / R
        z = -H + (np.arange(ROWS)[:, None] + sub[None, :]).ravel() * H / ROWS
        start = along[None, :] - (-z[:, None]) * travel_along  # the surface point's coordinate along the wall
        lit = (start >= -S / 2).astype(float)
        want = level * lit.reshape(ROWS, 16, R, 16).mean(axis=(1, 3))
        assert np.abs(maps[name] - want).max() < 0.07 * level, name  # 16^2 sub-samples per pixel
        assert abs(maps[name].sum() - want.sum()) < 2e-3 * want.sum(), name
    assert np.abs(maps["wall_x0"]).max() < 1e-12 and np.abs(maps["wall_y0"]).max() < 1e-12


def test_waves_conserve_energy_across_floor_and_walls(maps_of):
    theta = 35.0
    amplitude = 0.03
    maps = maps_of(amplitude, _sun(theta, 20.0))
    mesh = _waves(amplitude).mesh(1)
    assert np.abs(np.asarray(mesh.h)[[0, -1], :]).max() < 1e-15 and np.abs(np.asarray(mesh.h)[:, [0, -1]]).max() < 1e-15
    # the power entering the water (the same mesh's beams, from the floor-only render)
    res = jc.render(_waves(amplitude), jc.Sun(_sun(theta, 20.0)), jc.Water(IOR), jc.Floor(H, R))
    assert abs(_power(maps) - float(res.incident)) < 1e-9 * float(res.incident)
    lit = sum(maps[w].sum() for w in ("wall_x1", "wall_y1"))
    assert lit > 0 and np.allclose(maps["floor"], np.asarray(res.irradiance), atol=1e-12)


def test_gradients_with_respect_to_heights_match_finite_differences(getkey):
    n, r = 12, 12
    rng = np.random.default_rng(3)
    h0 = jnp.asarray(0.01 * rng.normal(size=(n, n)))
    recv = jc.pool(S, H, r)
    w = {v.name: jnp.asarray(rng.normal(size=v.resolution)) for v in recv[1:]}

    def loss(h):  # the walls (the floor is render_core's map, whose gradients tests/test_gradients.py checks)
        maps = jc.caustic_maps(jc.Scene(jc.HeightField(h, S, periodic=False), jc.Sun(_sun(40.0, 25.0)), jc.Water(IOR),
                                        recv))
        return sum(jnp.sum(w[k] * maps[k]) for k in w)

    g = jax.jit(jax.grad(loss))(h0)  # one program (jax.grad of a jitted function compiles two)
    assert np.all(np.isfinite(np.asarray(g))) and float(jnp.max(jnp.abs(g))) > 0
    f = jax.jit(loss)
    for k in jax.random.split(getkey(), 2):
        v = jax.random.normal(k, h0.shape, dtype=jnp.float64)
        ad = float(jnp.vdot(g, v))
        fd = float((f(h0 + 1e-6 * v) - f(h0 - 1e-6 * v)) / 2e-6)
        assert abs(ad - fd) <= 1e-5 * abs(fd) + 1e-9, (ad, fd)


def test_pool_refuses_what_it_does_not_model():
    flat = _waves(0.0)
    with pytest.raises(ValueError, match="^receivers: only the floor and walls"):
        jc.caustic_maps(jc.Scene(flat, receivers=(jc.Rect("board", (0, 0, -1), (1, 0, 0), (0, 1, 0), (8, 8)),)))
    with pytest.raises(ValueError, match="^receivers: .*'wall_x1' is not"):
        bad = jc.pool(S, H, R)[:2] + (jc.Rect("wall_x1", (0.5, -1, -H), (0, S, 0), (0, 0, H), (ROWS, R)),)
        jc.caustic_maps(jc.Scene(flat, receivers=bad))
    with pytest.raises(ValueError, match="^surface: a pool's water surface"):
        jc.caustic_maps(jc.Scene(jc.HeightField(jnp.zeros((8, 8)), S), receivers=jc.pool(S, H, 8)))
    with pytest.raises(ValueError, match="^scene must be"):
        jc.caustic_maps("pool")
    with pytest.raises(ValueError, match="resolution"):
        jc.pool(S, H, 0)
    with pytest.raises(ValueError, match="would need about .* more than the memory budget"):
        jc.caustic_maps(jc.Scene(flat, receivers=jc.pool(S, H, R)), memory_budget="1M")
