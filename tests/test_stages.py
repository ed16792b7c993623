"""The pipeline's stages one by one (jaxcaustics/_maps.py: surface -> optics -> receivers ->
beams -> raster), each against closed forms or independent NumPy computations, and the
abstract bases that define what each stage accepts."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics._bases import AbstractLight, AbstractReceiver, AbstractSurface
from jaxcaustics import _beams, _optics, _raster_mesh
from jaxcaustics._maps import render_core
from jaxcaustics._receivers import MAX_TRAVEL, NodePixels

from .analytic import fresnel_T, snell

SIZE, DEPTH, N, M = 1.0, 0.4, 16, 16
# each stage compiled as one program (op by op, the module took 45 s instead of a few)
trace_rays = eqx.filter_jit(_optics.trace_rays)
transmittance = eqx.filter_jit(_optics.transmittance)
beam_energies = eqx.filter_jit(_beams.beam_energies)
rasterise_beams = eqx.filter_jit(_raster_mesh.rasterise_beams)


def _sun(theta_deg, phi_deg=0.0):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), -np.cos(t)])


def _flat(periodic=True):
    return jc.HeightField(jnp.zeros((N, N)), SIZE, periodic=periodic).mesh(1)


def test_optics_refracts_every_node_by_snell_and_grazes_under_tir():
    mesh = jc.HeightField(jnp.asarray(0.01 * np.random.default_rng(0).normal(size=(N, N))), SIZE).mesh(1)
    d = _sun(35.0, 20.0)
    rays = trace_rays(mesh, jc.Sun(d), jc.Water(1.333))
    nz = 1 / np.sqrt(1 + np.asarray(mesh.hx) ** 2 + np.asarray(mesh.hy) ** 2)
    normal = np.stack([-np.asarray(mesh.hx) * nz, -np.asarray(mesh.hy) * nz, nz], -1)
    want = snell(np.broadcast_to(d, normal.shape), normal, 1 / 1.333)
    assert np.allclose(np.stack(rays.ray, -1), want, atol=1e-12) and not np.any(rays.tir)
    # water to air (ior < 1) at 60 deg: beyond the critical angle everywhere; the ray is the
    # unit tangential part of d (the refracted ray's limit)
    flat = _flat()
    rays = trace_rays(flat, jc.Sun(_sun(60.0)), jc.Water(0.75))
    assert np.all(rays.tir)
    ray = np.stack(rays.ray, -1)
    assert np.allclose(ray, [1.0, 0.0, 0.0], atol=1e-12)


def test_receiver_hits_of_a_flat_surface_are_the_refracted_ray_at_depth():
    d = _sun(40.0, 30.0)
    flat = _flat()
    rays = trace_rays(flat, jc.Sun(d), jc.Water(1.333))
    floor = jc.Floor(DEPTH, M)
    hits = eqx.filter_jit(floor.hits)(flat, rays.ray)
    t = snell(d, np.array([0.0, 0.0, 1.0]), 1 / 1.333)
    s = DEPTH / -t[2]
    assert np.allclose(hits.s, s, rtol=1e-12) and np.all(hits.reach)
    assert np.allclose(hits.disp_x, s * t[0] * M / SIZE, rtol=1e-12)
    assert np.allclose(hits.disp_y, s * t[1] * M / SIZE, rtol=1e-12)
    # node j of a periodic mesh sits at j * M / N pixels: base + fraction
    nodes = floor.nodes(flat, hits)
    assert isinstance(nodes, NodePixels)
    assert np.allclose(np.asarray(nodes.bx) + nodes.fx, np.arange(N)[None, :] * M / N + hits.disp_x, atol=1e-12)
    # a ray that travels more than MAX_TRAVEL sides horizontally does not reach the floor
    far = [jnp.full((N, N), v) for v in (0.999999, 0.0, -np.sqrt(1 - 0.999999**2))]
    far_hits = floor.hits(flat, far)
    assert DEPTH * 0.999999 / np.sqrt(1 - 0.999999**2) > MAX_TRAVEL * SIZE
    assert not np.any(far_hits.reach) and np.all(far_hits.s == 0)


def test_transmittance_is_fresnel_times_beer_lambert():
    d = _sun(50.0)
    flat = _flat()
    water = jc.Water(1.333, fresnel=True, absorption=0.7)
    rays = trace_rays(flat, jc.Sun(d), water)
    hits = jc.Floor(DEPTH, M).hits(flat, rays.ray)
    trans = transmittance(rays, hits.down, hits.s, water)
    want = fresnel_T(np.cos(np.radians(50.0)), 1 / 1.333) * np.exp(-0.7 * np.asarray(hits.s))
    assert np.allclose(trans, want, rtol=1e-12)
    assert np.all(transmittance(rays, jnp.zeros((N, N), bool), hits.s, water) == 0)  # not going down


def test_beams_carry_e0_cos_theta_times_their_area():
    theta = 30.0
    flat = _flat()
    rays = trace_rays(flat, jc.Sun(_sun(theta), irradiance=2.0), jc.Water())
    e1, e2, back = beam_energies(flat, rays.d, rays.e_perp, jnp.ones((N, N)))
    cell = (SIZE / N) ** 2
    assert np.allclose(e1, 2.0 * np.cos(np.radians(theta)) * cell / 2, rtol=1e-12)
    assert np.allclose(e2, e1, rtol=1e-12) and not back
    # a tilted plane h = a x (bounded), facing the sun: the beams carry E0 (N.L) A, i.e.
    # E0 (cos theta + a sin theta) x the horizontal area
    a = 0.2
    x = -SIZE / 2 + np.arange(N) * SIZE / N
    mesh = jc.HeightField(jnp.asarray(np.broadcast_to(a * x, (N, N))), SIZE, periodic=False).mesh(1)
    rays = trace_rays(mesh, jc.Sun(_sun(theta)), jc.Water())
    e1, e2, back = beam_energies(mesh, rays.d, rays.e_perp, jnp.ones((N, N)))
    want = (np.cos(np.radians(theta)) + a * np.sin(np.radians(theta))) * cell / 2
    assert np.allclose(np.asarray(e1)[:-1, :-1], want, rtol=1e-9) and not back
    # facing away, steeper than the sun's elevation: lit from behind
    steep = jc.HeightField(jnp.asarray(np.broadcast_to(-2.0 * x, (N, N))), SIZE, periodic=False).mesh(1)
    rays = trace_rays(steep, jc.Sun(_sun(theta)), jc.Water())
    assert beam_energies(steep, rays.d, rays.e_perp, jnp.ones((N, N)))[2]


def test_raster_of_a_shrunken_mesh_is_uniform_with_exact_partial_pixels():
    # A bounded mesh of n nodes spanning the map, pulled towards the centre by the factor q:
    # the caustic is the square of side q * M px, uniform at E / (q M)^2, and its edge pixels
    # are covered by the exact fraction.
    n, m, q = 9, 12, 0.55
    j = np.arange(n)
    pos = (m / 2) + q * (j * m / (n - 1) - m / 2)  # node pixel coordinates along each axis
    base = np.floor(j * m / (n - 1)).astype(np.int32)
    bx = jnp.asarray(np.broadcast_to(base[None, :], (n, n)))
    fx = jnp.asarray(np.broadcast_to((pos - base)[None, :], (n, n)))
    db = jnp.asarray(np.diff(np.floor(np.arange(n + 1) * m / (n - 1))))  # (n,): to node k + 1
    nodes = NodePixels(bx, bx.T, fx, fx.T, db, db)
    valid = (j < n - 1)[:, None] & (j < n - 1)[None, :]
    e = jnp.where(jnp.asarray(valid), 1.0, 0.0)  # total 2 (n-1)^2 px^2 units
    # the fast path alone (the long-edge and degenerate paths are tested in their own modules)
    img, incomplete = rasterise_beams(nodes, e, e, divisions=n - 1, resolution=m, periodic=False, wrap=False,
                                      fast_only=True)
    assert not incomplete
    side = q * m
    lo, hi = m / 2 - side / 2, m / 2 + side / 2
    cover = np.clip(np.minimum(np.arange(m) + 1, hi) - np.maximum(np.arange(m), lo), 0, 1)
    want = 2 * (n - 1) ** 2 / side**2 * np.outer(cover, cover)
    assert np.allclose(img, want, atol=1e-12)


def test_the_stages_refuse_what_is_not_one_of_their_kind():
    for cls in (AbstractSurface, AbstractLight, AbstractReceiver):
        with pytest.raises(TypeError):
            cls()
    h = jc.HeightField(jnp.zeros((8, 8)), 1.0)
    assert isinstance(h, AbstractSurface) and isinstance(jc.SineWaves(jnp.ones(1), jnp.ones(1) * 2 * np.pi,
                                                                       jnp.zeros(1), jnp.zeros(1), 1.0), AbstractSurface)
    assert isinstance(jc.Sun(), AbstractLight) and isinstance(jc.PointLight((0, 0, 1.0)), AbstractLight)
    assert isinstance(jc.Floor(1.0, 8), AbstractReceiver)
    floor, sun, water = jc.Floor(1.0, 8), jc.Sun(), jc.Water()
    for args, name in (((np.zeros((8, 8)), sun, water, floor), "surface"), ((h, (0, 0, -1), water, floor), "light"),
                       ((h, sun, 1.333, floor), "water"), ((h, sun, water, 1.0), "floor")):
        with pytest.raises(ValueError, match=f"^{name} must be a jaxcaustics"):
            render_core(*args)
