"""Checks that must hold under jit, grad and vmap too: an invalid traced light raises when it
runs (on the value the map and its gradient depend on), instead of a silent wrong map."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc

# equinox's runtime error, raised through XLA's callback machinery as JaxRuntimeError on CPU
RUNTIME = (eqx.EquinoxRuntimeError, jax.errors.JaxRuntimeError)
H = jnp.asarray(0.002 * np.sin(2 * np.pi * np.arange(16) / 16)[None, :] * np.ones((16, 1)))


def _map(h, sun):
    return jc.caustic_map(h, size=1.0, depth=0.5, resolution=16, sun=sun)


@pytest.mark.parametrize("sun", [(0.0, 0.0, 1.0), (0.3, 0.0, 0.0)])
def test_upward_sun_constant_inside_jit_raises_at_trace(sun):
    with pytest.raises(ValueError, match="sun must point downward"):
        jax.jit(lambda h: _map(h, sun))(H)


def test_upward_traced_sun_raises_under_jit_grad_vmap():
    up = jnp.asarray([0.0, 0.1, 1.0])
    with pytest.raises(RUNTIME, match="sun must point downward"):
        jax.jit(_map)(H, up).block_until_ready()
    with pytest.raises(RUNTIME, match="sun must point downward"):
        jax.jit(jax.grad(lambda h, s: jnp.sum(_map(h, s) ** 2)))(H, up).block_until_ready()
    with pytest.raises(RUNTIME, match="sun must point downward"):
        jax.vmap(_map, in_axes=(None, 0))(H, jnp.stack([jnp.asarray([0.0, 0.0, -1.0]), up])).block_until_ready()
    # a valid traced sun renders the same as a constant one
    down = jnp.asarray([0.2, 0.0, -1.0])
    np.testing.assert_allclose(np.asarray(jax.jit(_map)(H, down)), np.asarray(_map(H, (0.2, 0.0, -1.0))), atol=1e-12)


def test_point_light_below_water_traced_raises():
    def f(pos):
        return jc.render(jc.HeightField(H, 1.0), jc.PointLight(pos), jc.Water(), jc.Floor(0.5, 16)).irradiance

    with pytest.raises(RUNTIME, match="above the water"):
        jax.jit(f)(jnp.asarray([0.0, 0.0, -0.5])).block_until_ready()
