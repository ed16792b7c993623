"""jit, vmap and recompilation behaviour."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxcaustics as jc
from tests.helpers import sine_field

WAVES = [(0.008, 2 * np.pi * 2, 2 * np.pi * 1, 0.3)]


def test_jit_equals_eager():
    h = jnp.asarray(sine_field(24, 1.0, WAVES))
    f = lambda x, d: jc.caustic_map(x, size=1.0, depth=d, resolution=16)  # noqa: E731
    np.testing.assert_allclose(jax.jit(f)(h, 1.5), f(h, 1.5), rtol=1e-12, atol=1e-13)


def test_vmap_over_heights_and_depths():
    hs = jnp.stack([jnp.asarray(sine_field(24, 1.0, [(a, 2 * np.pi * 2, 2 * np.pi, 0.3)])) for a in (0.004, 0.008)])
    ds = jnp.array([0.8, 1.6])
    f = lambda x, d: jc.caustic_map(x, size=1.0, depth=d, resolution=16)  # noqa: E731
    batched = jax.vmap(f)(hs, ds)
    for i in range(2):
        np.testing.assert_allclose(batched[i], f(hs[i], ds[i]), rtol=1e-12, atol=1e-13)


def test_no_retrace_for_new_values():
    @eqx.debug.assert_max_traces(max_traces=1)
    def f(x, d):
        return jc.caustic_map(x, size=1.0, depth=d, resolution=16)

    g = jax.jit(f)
    for a, d in [(0.004, 1.0), (0.006, 2.0), (0.001, 0.5)]:
        g(jnp.asarray(sine_field(24, 1.0, [(a, 2 * np.pi, 0.0, 0.0)])), jnp.asarray(d))


def test_float32_fast_path_close_to_float64():
    h = sine_field(64, 1.0, [(0.002, 2 * np.pi * 3, 2 * np.pi * 2, 0.1), (0.001, -2 * np.pi * 5, 2 * np.pi, 1.0)])
    m64 = jc.caustic_map(jnp.asarray(h), size=1.0, depth=1.0, resolution=48)
    m32 = jc.caustic_map(jnp.asarray(h, jnp.float32), size=1.0, depth=1.0, resolution=48)
    assert m32.dtype == jnp.float32
    assert float(jnp.max(jnp.abs(m32 - m64))) < 1e-3 * float(jnp.max(m64))
