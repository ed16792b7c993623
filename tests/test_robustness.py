"""Hard numerical cases, bad input, and a property-based sweep."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxcaustics as jc
from tests.analytic import snell
from tests.helpers import sine_field

N, M = 24, 16


def finite_value_and_grad(h, **kw):
    args = dict(size=1.0, depth=1.0, resolution=M)
    args.update(kw)
    w = jnp.linspace(-1.0, 1.0, M * M).reshape(M, M)
    f = lambda x: jnp.sum(w * jc.caustic_map(x, **args))  # noqa: E731
    val, g = jax.value_and_grad(f)(jnp.asarray(h))
    assert np.isfinite(float(val))
    assert np.all(np.isfinite(np.asarray(g)))
    return jc.caustic_map(jnp.asarray(h), **args)


def crest_focus_depth(amp, k, ior):
    """Exact depth where the rays next to a crest of A cos(kx) cross the axis (limit x -> 0)."""
    x = 1e-6
    hx = -amp * k * np.sin(k * x)
    n = np.array([-hx, 0.0, 1.0]) / np.hypot(hx, 1.0)
    t = snell(np.array([0.0, 0.0, -1.0]), n, 1 / ior)
    return x * t[2] / t[0] - amp * np.cos(k * x)


def test_focus_exactly_on_floor():
    amp, k = 0.004, 2 * np.pi * 2
    depth = crest_focus_depth(amp, k, 1.333)
    h = sine_field(N, 1.0, [(amp, k, 0.0, np.pi / 2 + k * 0.5)])  # a crest on a mesh column
    m = finite_value_and_grad(h, depth=depth)
    assert abs(float(jnp.mean(m)) - 1.0) < 1e-10


def test_grazing_sun_89_degrees():
    s = (np.sin(np.radians(89.0)), 0.0, -np.cos(np.radians(89.0)))
    h = sine_field(N, 1.0, [(0.0003, 2 * np.pi * 2, 2 * np.pi, 0.3)])  # slope below the sun's elevation
    m = finite_value_and_grad(h, sun=s, fresnel=True)
    assert float(jnp.min(m)) >= 0.0


def test_flat_surface_vertical_sun():
    m = finite_value_and_grad(np.zeros((N, N)), fresnel=True)
    np.testing.assert_allclose(m, m[0, 0], rtol=1e-13)


def test_degenerate_triangles():
    # Heights that collapse whole rows of caustic triangles onto lines (a focus on the floor
    # along y, and repeated identical samples): energy stays exact, values finite.
    amp, k = 0.004, 2 * np.pi * 2
    depth = crest_focus_depth(amp, k, 1.333)
    h = sine_field(N, 1.0, [(amp, k, 0.0, np.pi / 2 + k * 0.5)])
    m = finite_value_and_grad(h, depth=depth, periodic=False)
    assert np.all(np.asarray(m) >= -1e-9)


def test_steep_slopes_up_to_one():
    h = sine_field(N, 1.0, [(1.0 / (2 * np.pi * 2), 2 * np.pi * 2, 0.0, 0.0)])  # max slope 1
    m = finite_value_and_grad(h, depth=0.3)
    assert abs(float(jnp.mean(m)) - 1.0) < 1e-10


# --- scenes at the edge of the model: each must give a correct map or a clear error ------------


def _steep_x_wave(slope, n=N):
    return sine_field(n, 1.0, [(slope / (2 * np.pi * 2), 2 * np.pi * 2, 0.0, 0.3)])


@pytest.mark.parametrize("deg", [80.0, 89.0])
def test_slopes_below_the_sun_elevation_are_lit_everywhere(deg):
    # Every facet faces the sun (slope < tan(elevation)): E >= 0 and the periodic total is
    # E0 cos(theta) (without Fresnel all the light that crosses a plane above the crests enters).
    th = np.radians(deg)
    sun = (np.sin(th), 0.0, -np.cos(th))
    m = finite_value_and_grad(_steep_x_wave(0.5 * np.tan(np.pi / 2 - th)), sun=sun)
    assert float(jnp.min(m)) >= 0.0
    assert abs(float(jnp.mean(m)) - np.cos(th)) < 1e-10 * np.cos(th)


@pytest.mark.parametrize("deg", [80.0, 89.0])
def test_slopes_steeper_than_the_sun_elevation(deg):
    th = np.radians(deg)
    sun = (np.sin(th), 0.0, -np.cos(th))
    h = _steep_x_wave(0.4)  # 0.4 > tan(10 deg) = 0.176 > tan(1 deg) = 0.017
    # Physically the facets turned away from the sun and those in a crest's shadow get no light;
    # the model has no self-shadowing (its map went negative here), so it refuses, naming the sun.
    with pytest.raises(ValueError, match="sun: .*self-shadowing"):
        jc.caustic_map(h, size=1.0, depth=0.1, resolution=M, sun=sun)


def test_surface_below_the_floor_is_refused():
    h = sine_field(32, 1.0, [(0.05, 2 * np.pi, 0.0, 0.0), (0.02, 0.0, 2 * np.pi, 0.4)])  # min -0.07
    with pytest.raises(ValueError, match="depth|heights"):
        jc.caustic_map(h, size=1.0, depth=0.04, resolution=16)
    dip = jc.GaussianBump(jnp.array(-0.2), jnp.array(0.1), jnp.array([0.0, 0.0]), 1.0, 32)
    with pytest.raises(ValueError, match="depth|heights|amplitude"):
        jc.render(dip, floor=jc.Floor(0.1, 16))


def test_surface_just_above_the_floor_is_fine():
    # the same field with the floor just below its lowest point: finite, energy exact, E >= 0
    h = sine_field(32, 1.0, [(0.05, 2 * np.pi, 0.0, 0.0), (0.02, 0.0, 2 * np.pi, 0.4)])
    m = finite_value_and_grad(h, depth=-float(h.min()) + 1e-6)
    assert float(jnp.min(m)) >= 0.0 and abs(float(jnp.mean(m)) - 1.0) < 1e-10


@pytest.mark.parametrize("dtype,rtol", [(np.float64, 1e-12), (np.float32, 3e-5)])
@pytest.mark.parametrize("scale", [1e-3, 1e-6])
def test_depth_to_zero_is_the_same_scene_scaled(scale, dtype, rtol):
    # Lengths scale out of a caustic map: size, depth and heights times s give the same map
    # (W/m^2 per pixel). So a floor 1 um deep under a 1 um square must be as exact as 1 m under
    # 1 m, and d map / d depth scales by 1/s. Against the float64 map at s = 1: float64 measured
    # 4e-15 and 1.7e-14 (max relative); float32 8.0e-6 at s = 1 (its rounding on this map),
    # 7.9e-6 and 1.8e-6 at s = 1e-3 and 1e-6 from that: scaling adds nothing; we allow 3e-5.
    h = sine_field(N, 1.0, [(0.006, 2 * np.pi * 2, 2 * np.pi, 0.3), (0.004, -2 * np.pi, 2 * np.pi * 3, 1.0)])
    kw = dict(resolution=M, sun=(0.3, -0.2, -1.0), fresnel=True)
    base = np.asarray(jc.caustic_map(h, size=1.0, depth=1.0, **kw))
    small = np.asarray(jc.caustic_map((scale * h).astype(dtype), size=scale, depth=scale, **kw), np.float64)
    assert np.ptp(base) > 1.0  # a real caustic pattern (1.54), not flat water
    np.testing.assert_allclose(small, base, rtol=rtol)
    if dtype == np.float64 and scale == 1e-6:  # the gradient at the smallest scale only (compiles)
        w = jnp.linspace(-1.0, 1.0, M * M).reshape(M, M)

        def f(d, s):
            return jnp.sum(w * jc.caustic_map(jnp.asarray(s * h), size=s, depth=d, **kw))

        d = 1.5  # (a central difference about depth = s would step below the 1 um minimum)
        grad = jax.jit(jax.grad(f), static_argnums=1)  # one program per size (forward and backward together)
        g1 = float(grad(jnp.asarray(d), 1.0))
        gs = float(grad(jnp.asarray(d * scale), scale))
        fd = (f(d * scale * (1 + 1e-6), scale) - f(d * scale * (1 - 1e-6), scale)) / (2e-6 * d * scale)
        np.testing.assert_allclose(gs * scale, g1, rtol=1e-8)
        np.testing.assert_allclose(gs, float(fd), rtol=1e-6)


def _long_edge_waves(axis):
    # slope 0.5 on 16 nodes per side and a floor 40 m down: neighbouring rays diverge by up to
    # two square sides (edges ~2 M px long, far more than the map), travelling at most 5 sides
    h = sine_field(16, 1.0, [(0.5 / (2 * np.pi), 2 * np.pi, 0.0, 0.0)])
    return h if axis == "x" else h.T.copy()


def test_periodic_energy_with_edges_longer_than_the_map_along_y():
    r = jc.render(jc.HeightField(jnp.asarray(_long_edge_waves("y")), 1.0), floor=jc.Floor(40.0, 8))
    assert abs(float(r.escaped)) < 1e-12 and abs(float(jnp.mean(r.irradiance)) - 1.0) < 1e-12


def test_periodic_energy_with_edges_longer_than_the_map_along_x():
    rx = jc.render(jc.HeightField(jnp.asarray(_long_edge_waves("x")), 1.0), floor=jc.Floor(40.0, 8))
    ry = jc.render(jc.HeightField(jnp.asarray(_long_edge_waves("y")), 1.0), floor=jc.Floor(40.0, 8))
    assert abs(float(rx.escaped)) < 1e-12 and abs(float(jnp.mean(rx.irradiance)) - 1.0) < 1e-12
    # the scene is the y one transposed (the cells' diagonal maps to itself), so is its map
    np.testing.assert_allclose(np.asarray(rx.irradiance), np.asarray(ry.irradiance).T, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(size=0.0), "size"),
        (dict(size=-1.0), "size"),
        (dict(depth=0.0), "depth"),
        (dict(depth=float("nan")), "depth"),
        (dict(resolution=0), "resolution"),
        (dict(resolution=2.5), "resolution"),
        (dict(ior=0.0), "ior"),
        (dict(ior=-1.3), "ior"),
        (dict(sun=(0.0, 0.0, 1.0)), "sun"),
        (dict(sun=(1.0, 0.0, 0.0)), "sun"),
        (dict(sun=(0.0, -1.0)), "sun"),
        (dict(oversample=0), "oversample"),
        (dict(absorption=-0.1), "absorption"),
    ],
)
def test_bad_arguments_raise(kwargs, match):
    args = dict(size=1.0, depth=1.0, resolution=8)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        jc.caustic_map(np.zeros((8, 8)), **args)


@pytest.mark.parametrize("h", [np.zeros((8, 6)), np.zeros(8), np.full((8, 8), np.nan), np.full((8, 8), np.inf)])
def test_bad_heights_raise(h):
    with pytest.raises(ValueError, match="heights"):
        jc.caustic_map(h, size=1.0, depth=1.0, resolution=8)


@settings(max_examples=8, deadline=None)
@given(
    modes=st.lists(
        st.tuples(st.floats(0.0, 0.01), st.integers(-3, 3), st.integers(-3, 3), st.floats(0.0, 6.3)),
        min_size=1,
        max_size=3,
    ),
    tilt=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)),
    depth=st.floats(0.1, 5.0),
)
def test_random_smooth_surfaces(modes, tilt, depth):
    waves = [(a, 2 * np.pi * i, 2 * np.pi * j, p) for a, i, j, p in modes]
    h = sine_field(N, 1.0, waves)
    sun = (tilt[0], tilt[1], -1.0)
    m = finite_value_and_grad(h, depth=depth, sun=sun)
    cos = 1.0 / np.sqrt(1 + tilt[0] ** 2 + tilt[1] ** 2)
    assert abs(float(jnp.mean(m)) - cos) / cos < 1e-10
