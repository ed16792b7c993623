"""Gradients of caustic maps against central finite differences (float64)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from tests.helpers import check_grad, sine_field

N, M = 24, 16
WAVES = [(0.01, 2 * np.pi * 2, 2 * np.pi * 1, 0.3), (0.006, -2 * np.pi * 3, 2 * np.pi * 2, 1.0)]


@pytest.fixture(scope="module")
def setup():
    h = jnp.asarray(sine_field(N, 1.0, WAVES))
    w = jax.random.normal(jax.random.PRNGKey(3), (M, M))
    return h, w


def loss(h, w, **kw):
    args = dict(size=1.0, depth=1.2, resolution=M, sun=(0.2, -0.1, -1.0))
    args.update(kw)
    return jnp.sum(w * jc.caustic_map(h, **args))


@pytest.mark.parametrize("periodic,fresnel", [(True, False), (False, True)])
def test_grad_heights(setup, getkey, periodic, fresnel):
    h, w = setup
    check_grad(lambda x: loss(x, w, periodic=periodic, fresnel=fresnel), h, getkey(), eps=1e-7, rtol=1e-5)


def test_grad_depth_ior_and_sun(setup, getkey):
    """The scene's parameters in one gradient program (one compile): depth, the water's index
    (with Fresnel, which depends on it) and the sun's direction, each against its own central
    difference."""
    h, w = setup
    x0 = (jnp.asarray(1.2), jnp.asarray(1.333), jnp.asarray([0.2, -0.1, -1.0]))

    def f(x):
        return loss(h, w, depth=x[0], ior=x[1], sun=x[2], fresnel=True)

    g = jax.jit(jax.grad(f))(x0)
    fj = jax.jit(f)
    for k, key in enumerate(jax.random.split(getkey(), 3)):
        v = [jnp.zeros_like(a) for a in x0]
        v[k] = jax.random.normal(key, jnp.shape(x0[k]), dtype=jnp.float64)
        ad = float(jnp.vdot(g[k], v[k]))
        eps = 1e-6
        fd = float(fj(tuple(a + eps * b for a, b in zip(x0, v))) - fj(tuple(a - eps * b for a, b in zip(x0, v)))) / (2 * eps)
        assert np.isfinite(ad) and abs(ad - fd) <= 1e-6 * abs(fd) + 1e-9, (k, ad, fd)


def test_grad_oversampled_and_absorbing(setup, getkey):
    h, w = setup
    check_grad(lambda x: loss(x, w, oversample=2, absorption=0.3), h, getkey(), eps=1e-7, rtol=1e-5)


def test_grad_past_focus(getkey):
    # Strong waves, deep floor: many caustic triangles flip past their focus.
    h = jnp.asarray(sine_field(N, 1.0, [(0.02, 2 * np.pi * 2, 0.0, 0.2), (0.015, 0.0, 2 * np.pi * 3, 0.5)]))
    w = jax.random.normal(getkey(), (M, M))
    check_grad(lambda x: loss(x, w, depth=2.0), h, getkey(), eps=1e-7, rtol=1e-5)


def test_float32_gradient_close_to_float64():
    """The fast path's gradient of sum(E^2) on the default waves (64^2, folds on the floor)
    against the same computation in float64. Measured 1.1e-4 relative L2; a seam-width form
    whose transpose differenced long prefix sums of the cotangent measured 4.7e-4."""
    from jaxcaustics._scenes import default_waves

    n = 64
    h64 = jnp.asarray(default_waves(n, jnp.float64).sample(n))
    grads = []
    for dtype in (jnp.float32, jnp.float64):
        f = lambda x: jnp.sum(jc.caustic_map(x, size=1.0, depth=1.0, resolution=n) ** 2)  # noqa: E731
        grads.append(np.asarray(jax.jit(jax.grad(f))(h64.astype(dtype)), np.float64))
    g32, g64 = grads
    assert np.linalg.norm(g32 - g64) / np.linalg.norm(g64) < 2.5e-4
