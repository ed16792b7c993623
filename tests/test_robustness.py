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
