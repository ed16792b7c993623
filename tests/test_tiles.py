"""``render_tiled``: a periodic mesh rendered in tiles whose partial maps add up to the whole map."""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics._scenes import random_waves


@pytest.fixture(scope="module")
def field():
    return jc.HeightField(jnp.asarray(random_waves(3, count=8, max_slope=0.2, kmax=5, resolution=32).sample(32)), 1.0)


def test_tiles_add_up_to_the_whole_map(field):
    # past the focus, oblique sun: folds, long edges, degenerate triangles, light wrapping round the floor
    light, water, floor = jc.Sun((0.3, 0.1, -1.0)), jc.Water(), jc.Floor(2.0, 48)
    ref = jc.render(field, light, water, floor)
    for k in (4,):  # (2 tiles per side: the gradient test; 1 and 4 on four devices: below)
        got = jc.render_tiled(field, light, water, floor, tiles=k)
        scale = float(jnp.max(ref.irradiance))
        assert float(jnp.max(jnp.abs(got.irradiance - ref.irradiance))) <= 1e-10 * scale
        np.testing.assert_allclose(float(got.incident), float(ref.incident), rtol=1e-13)
        # escaped = incident - sum(map) * pixel area: a difference of O(1) sums, rounding ~1e-12
        np.testing.assert_allclose(float(got.escaped), float(ref.escaped), atol=1e-10)


def test_tiled_gradient_equals_the_whole_render(field):
    light, water, floor = jc.Sun((0.2, 0.0, -1.0)), jc.Water(), jc.Floor(1.0, 32)
    w = jnp.asarray(np.random.default_rng(0).standard_normal((32, 32)))

    def loss(render, h, **kw):
        return jnp.sum(w * render(jc.HeightField(h, 1.0), light, water, floor, **kw).irradiance)

    g_ref = jax.jit(jax.grad(lambda h: loss(jc.render, h)))(field.heights)
    g = jax.jit(jax.grad(lambda h: loss(jc.render_tiled, h, tiles=2)))(field.heights)
    np.testing.assert_allclose(np.asarray(g), np.asarray(g_ref), rtol=0, atol=1e-9 * float(jnp.max(jnp.abs(g_ref))))


def test_render_tiled_bad_input(field):
    floor = jc.Floor(0.5, 16)
    with pytest.raises(ValueError, match="tiles"):
        jc.render_tiled(field, floor=floor, tiles=5)
    with pytest.raises(ValueError, match="periodic"):
        jc.render_tiled(jc.HeightField(field.heights, 1.0, periodic=False), floor=floor)
    with pytest.raises(ValueError, match="memory_budget"):
        jc.render_tiled(field, floor=floor, memory_budget="1K")
    with pytest.raises(ValueError, match="floor"):  # heights reach the floor (the program of the first test)
        jc.render_tiled(jc.HeightField(field.heights - 2.5, 1.0), jc.Sun((0.3, 0.1, -1.0)), jc.Water(), jc.Floor(2.0, 48),
                        tiles=4)


def test_tiles_spread_over_four_devices_equal_one_device():
    code = textwrap.dedent("""
        import jax, numpy as np
        jax.config.update("jax_enable_x64", True)
        import jax.numpy as jnp, jaxcaustics as jc
        from jaxcaustics._scenes import random_waves
        assert len(jax.devices()) == 4
        f = jc.HeightField(jnp.asarray(random_waves(3, count=8, max_slope=0.2, kmax=5, resolution=32).sample(32)), 1.0)
        args = (f, jc.Sun((0.3, 0.1, -1.0)), jc.Water(), jc.Floor(2.0, 48))
        ref = jc.render(*args).irradiance
        for k in (1, 4):  # 1 tile (and 3 empty ones) and 16 tiles (four per device)
            got = jc.render_tiled(*args, tiles=k).irradiance
            print("REL", k, float(jnp.max(jnp.abs(got - ref)) / jnp.max(ref)))
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAXCAUSTICS_NO_CACHE="1")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    rel = [float(ln.split()[-1]) for ln in done.stdout.splitlines() if ln.startswith("REL")]
    assert len(rel) == 2 and max(rel) <= 1e-10, done.stdout
