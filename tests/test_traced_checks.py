"""Checks that must hold under jit, grad and vmap too: an invalid traced light raises when it
runs (on the value the map and its gradient depend on), instead of a silent wrong map.

The runtime checks raise from a host callback; each case runs in a child process so that
its outcome (the error and its message) is observed on its own."""

import subprocess
import sys
import textwrap

import pytest

_PRELUDE = textwrap.dedent(
    """
    import sys
    import jax, jax.numpy as jnp, numpy as np
    jax.config.update("jax_enable_x64", True)
    import equinox as eqx
    import jaxcaustics as jc
    H = jnp.asarray(0.002 * np.sin(2 * np.pi * np.arange(16) / 16)[None, :] * np.ones((16, 1)))
    def _map(h, sun):
        return jc.caustic_map(h, size=1.0, depth=0.5, resolution=16, sun=sun)
    up = jnp.asarray([0.0, 0.1, 1.0])
    try:
        jax.block_until_ready(CASE)
    except (eqx.EquinoxRuntimeError, jax.errors.JaxRuntimeError) as e:
        print("RAISED", "sun must point downward" in str(e), "above the water" in str(e), "self-shadowing" in str(e))
        sys.exit(0)
    print("NO ERROR")
    """
)

CASES = {
    "jit": "jax.jit(_map)(H, up)",
    "jit(grad)": "jax.jit(jax.grad(lambda h, s: jnp.sum(_map(h, s) ** 2)))(H, up)",
    "vmap": "jax.vmap(_map, in_axes=(None, 0))(H, jnp.stack([jnp.asarray([0.0, 0.0, -1.0]), up]))",
}


def _run(case):
    out = subprocess.run([sys.executable, "-c", _PRELUDE.replace("CASE", case)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.split()


@pytest.mark.parametrize("name", list(CASES))
def test_upward_traced_sun_raises(name):
    assert _run(CASES[name])[:2] == ["RAISED", "True"]


def test_backlit_facets_refused_under_jit_grad():
    # the grazing scene: slopes up to 0.4 under an 89 deg sun (facets lit from behind)
    case = ("jax.jit(jax.grad(lambda h: jnp.sum(jc.caustic_map(h, size=1.0, depth=1.0, resolution=32, "
            "sun=(np.sin(np.deg2rad(89.0)), 0.0, -np.cos(np.deg2rad(89.0)))) ** 2)))"
            "(jnp.asarray(__import__('tests.test_raster_long', fromlist=['_waves'])._waves(48, 0.4)))")
    got = _run(case)
    assert got[0] == "RAISED" and got[3] == "True", got


def test_point_light_below_water_traced_raises():
    case = ("jax.jit(lambda pos: jc.render(jc.HeightField(H, 1.0), jc.PointLight(pos), jc.Water(), "
            "jc.Floor(0.5, 16)).irradiance)(jnp.asarray([0.0, 0.0, -0.5]))")
    got = _run(case)
    assert got[0] == "RAISED" and got[2] == "True"


@pytest.mark.parametrize("sun", [(0.0, 0.0, 1.0), (0.3, 0.0, 0.0)])
def test_upward_sun_constant_inside_jit_raises_at_trace(sun):
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxcaustics as jc

    h = jnp.asarray(np.zeros((16, 16)))
    with pytest.raises(ValueError, match="sun must point downward"):
        jax.jit(lambda h: jc.caustic_map(h, size=1.0, depth=0.5, resolution=16, sun=sun))(h)


def test_valid_traced_sun_matches_constant():
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxcaustics as jc

    h = jnp.asarray(0.002 * np.sin(2 * np.pi * np.arange(16) / 16)[None, :] * np.ones((16, 1)))
    f = lambda h, s: jc.caustic_map(h, size=1.0, depth=0.5, resolution=16, sun=s)  # noqa: E731
    np.testing.assert_allclose(np.asarray(jax.jit(f)(h, jnp.asarray([0.2, 0.0, -1.0]))),
                               np.asarray(f(h, (0.2, 0.0, -1.0))), atol=1e-12)
