"""Forward caustic maps against independent references and analytic results."""

import functools

import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from tests.analytic import fresnel_T, sine_1d_pixel_means
from tests.helpers import load_reference, rel_l2, sine_field


# float32 (the fast path) against the same references. By the triangle inequality
# rel_l2(E32, ref) <= rel_l2(E64, ref) + ||E32 - E64|| / ||ref||, so a float32 map must pass
# the float64 tolerance (its mesh error) plus its own share, and that share is checked on its
# own against the float64 map. On the fold-free scenes waves1/waves2 the share is rounding:
# the unit roundoff u = 2^-24 grown along the column prefix sums that turn the edge deposits
# into the map, about u * M / 2 = 3.8e-6 at M = 128 (measured 2.3e-6 to 3.7e-6 on waves1 at
# oversample 1 and 2 and on waves2); we allow 3 u M / 2 = 1.1e-5.
def f32_rounding(m):
    return 3 * 2.0**-24 * m / 2


@functools.lru_cache(maxsize=None)
def _map(name, dtype, oversample=1):
    """Our map of reference scene ``name`` in ``dtype`` (float64 maps are reused by the float32 tests)."""
    h, ref, meta = load_reference(name)
    if name == "mitsuba_waves6":
        h, kw = h[:-1, :-1], dict(depth=1.0, resolution=256, fresnel=True)  # 257² nodes -> periodic 256²
    elif name == "waves2_oblique_fresnel":
        kw = dict(depth=meta["depth"], resolution=128, sun=tuple(meta["sun"]), fresnel=True)
    else:
        kw = dict(depth=1.0, resolution=128)
    got = np.asarray(jc.caustic_map(np.asarray(h, dtype), size=1.0, oversample=oversample, **kw))
    assert got.dtype == dtype
    return got.astype(np.float64), ref


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("oversample,tol", [(1, 4e-3), (2, 2e-3)])
def test_waves1_matches_reference(oversample, tol, dtype):
    # The reference's own error is ~0.1 % rel. L2; at oversample 1 we measured 0.33 %.
    got, ref = _map("waves1", dtype, oversample)
    if dtype == np.float32:
        assert rel_l2(got, _map("waves1", np.float64, oversample)[0]) < f32_rounding(128)
        tol += f32_rounding(128)
    assert rel_l2(got, ref) < tol


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_waves2_oblique_fresnel_matches_reference(dtype):
    got, ref = _map("waves2_oblique_fresnel", dtype)
    tol = 2e-3  # measured 0.11 %
    if dtype == np.float32:
        assert rel_l2(got, _map("waves2_oblique_fresnel", np.float64)[0]) < f32_rounding(128)
        tol += f32_rounding(128)
    assert rel_l2(got, ref) < tol


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_mitsuba_particle_tracer_agrees(dtype):
    # Mitsuba: ~1.4 % per-pixel noise at 256², ~1 % bias from its 257² flat mesh.
    got, ref = _map("mitsuba_waves6", dtype, 2)
    tol, tol2 = 0.025, 0.015
    if dtype == np.float32:
        # This scene has folds on the floor (E up to 20 E0). There the float32 share is not
        # rounding but the point splat of caustic triangles below 1e-3 of the nominal area
        # (float32's threshold; float64's is 1e-9): measured 6.8e-4, all of it in 0.05 % of the
        # pixels, on the fold lines; float64 with float32's threshold gives the same 6.8e-4.
        share = 1.5e-3
        assert rel_l2(got, _map("mitsuba_waves6", np.float64, 2)[0]) < share
        tol, tol2 = tol + share, tol2 + share
    assert rel_l2(got, ref) < tol
    bin2 = lambda a: a.reshape(128, 2, 128, 2).mean((1, 3))  # noqa: E731
    assert rel_l2(bin2(got), bin2(ref)) < tol2


@pytest.mark.parametrize("sun", [(0, 0, -1), (0.3, -0.2, -1), (0.8, 0.5, -0.3)])
@pytest.mark.parametrize("fresnel", [False, True])
def test_flat_water_gives_cos_theta(sun, fresnel):
    d = np.asarray(sun, float) / np.linalg.norm(sun)
    cos = -d[2]
    want = cos * (fresnel_T(cos, 1 / 1.333) if fresnel else 1.0)
    got = jc.caustic_map(np.zeros((16, 16)), size=2.0, depth=0.5, resolution=12, sun=sun, fresnel=fresnel)
    np.testing.assert_allclose(got, want, rtol=1e-12)


@pytest.mark.parametrize("sun", [(0, 0, -1), (0.4, 0.1, -1)])
def test_energy_conserved_periodic(sun, getkey):
    waves = [(0.004, 2 * np.pi * 3, 2 * np.pi * 1, 0.3), (0.003, -2 * np.pi * 2, 2 * np.pi * 5, 1.1)]
    h = sine_field(64, 1.0, waves)
    got = jc.caustic_map(h, size=1.0, depth=3.0, resolution=48, sun=sun)
    cos = 1 / np.linalg.norm(np.asarray(sun, float) / abs(sun[2]))
    total = float(jnp.sum(got)) * (1.0 / 48) ** 2
    assert abs(total - cos) / cos < 1e-10


def test_bounded_scene_reports_escaped_energy():
    surf = jc.GaussianBump(jnp.array(0.01), jnp.array(0.07), jnp.array([0.1, 0.0]), 1.0, 96)
    res = jc.render(surf, jc.Sun((0.5, 0.0, -1.0)), floor=jc.Floor(2.0, 64))
    kept = float(jnp.sum(res.irradiance)) / 64**2
    # flux in = E0 cos(theta) * area exactly (the bump's gradients integrate to ~0)
    cos = 1 / np.sqrt(1.25)
    assert abs(float(res.incident) - cos) < 1e-6
    assert float(res.escaped) > 0.05  # an oblique beam shifts a strip off the floor
    assert abs(kept + float(res.escaped) - float(res.incident)) < 1e-12


@pytest.mark.parametrize("depth", [1.5, 5.0])  # first focus at ~3.17 m: before and after it
def test_sinusoid_matches_exact_1d_ray_map(depth):
    amp, k, n, m = 0.002, 2 * np.pi * 4, 1.333, 64
    want = sine_1d_pixel_means(amp, k, depth, n, 1.0, m, samples=2**21)
    h = sine_field(128, 1.0, [(amp, k, 0.0, 0.0)])
    got = np.asarray(jc.caustic_map(h, size=1.0, depth=depth, resolution=m, oversample=2))
    assert np.ptp(got, axis=0).max() < 1e-9  # constant along y
    row = got.mean(axis=0)
    assert rel_l2(row, want) < 2e-3  # measured 0.05 % on both sides of the focus


def test_convergence_order_with_surface_resolution():
    # Weak refraction, no folds: piecewise-linear beams converge at second order.
    waves = [(0.003, 2 * np.pi * 2, 2 * np.pi * 1, 0.4), (0.002, -2 * np.pi * 1, 2 * np.pi * 3, 2.0)]
    surf = lambda n: jc.SineWaves(*map(jnp.asarray, zip(*waves)), size=1.0, resolution=n)  # noqa: E731
    floor = jc.Floor(1.0, 32)
    ref = jc.render(surf(256), floor=floor).irradiance
    errs = [rel_l2(jc.render(surf(n), floor=floor).irradiance, ref) for n in (16, 32, 64)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 1.8), (errs, orders)  # measured 2.4, 2.0


def _point_light_flat_floor(rho, height, depth, n):
    """Irradiance on the floor at horizontal distance ``rho`` below a point light of unit
    intensity at ``height`` over flat water (no Fresnel): E = sin(ti) / (rho * d rho / d ti),
    with rho(ti) = height tan(ti) + depth tan(tt) and sin(ti) = n sin(tt). Solved by Newton."""
    ti = np.arctan(rho / (height + depth))
    for _ in range(50):
        tt = np.arcsin(np.sin(ti) / n)
        drho = height / np.cos(ti) ** 2 + depth / np.cos(tt) ** 2 * np.cos(ti) / (n * np.cos(tt))
        ti = ti - (height * np.tan(ti) + depth * np.tan(tt) - rho) / drho
    tt = np.arcsin(np.sin(ti) / n)
    drho = height / np.cos(ti) ** 2 + depth / np.cos(tt) ** 2 * np.cos(ti) / (n * np.cos(tt))
    return np.where(rho > 0, np.sin(ti) / np.where(rho > 0, rho, 1.0) / drho, 1.0 / (height + depth / n) ** 2)


def test_point_light_over_flat_water_matches_analytic_falloff():
    # Refraction spreads the 1/r^2 cone: an independent closed form in the incidence angle.
    m, height, depth, n = 32, 0.6, 0.8, 1.333
    surf = jc.HeightField(jnp.zeros((256, 256)), 1.0, periodic=False)
    got = np.asarray(jc.render(surf, jc.PointLight((0.1, -0.05, height)), jc.Water(n), jc.Floor(depth, m)).irradiance)
    s = 8  # analytic pixel means by 8 x 8 midpoint sampling (error ~1e-5 relative here)
    t = -0.5 + (np.arange(m * s) + 0.5) / (m * s)
    x, y = np.meshgrid(t - 0.1, t + 0.05)
    want = _point_light_flat_floor(np.hypot(x, y), height, depth, n).reshape(m, s, m, s).mean((1, 3))
    # The flat mesh is exact; what is left is the piecewise-constant intensity per triangle and
    # the vertex-mean flux. Measured max |rel. error|: 3.9e-4 (128²), 1.5e-4 (256²), 1.1e-5 (1024²).
    assert np.max(np.abs(got / want - 1)) < 2e-4
    assert np.argmax(got) == np.argmax(want)
