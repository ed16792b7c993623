"""The memory budget: estimates against XLA's own buffer sizes, refusals before allocation."""

import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics import _budget


def _xla_bytes(f, *args):
    ma = jax.jit(f).lower(*args).compile().memory_analysis()
    return ma.temp_size_in_bytes + ma.argument_size_in_bytes + ma.output_size_in_bytes


# a finer mesh than the map (float32, bounded) and a finer map than the mesh (float64,
# periodic): each case compiles a forward and a gradient (~25 s), so two cases
@pytest.mark.parametrize("n,m,dtype,periodic", [(96, 48, jnp.float32, False), (48, 96, jnp.float64, True)])
def test_estimate_bounds_xla_buffers(n, m, dtype, periodic):
    h = jnp.zeros((n, n), dtype)

    def fwd(h):
        return jc.render(jc.HeightField(h, 1.0, periodic=periodic), jc.Sun(), jc.Water(), jc.Floor(1.0, m)).irradiance

    need = max(_xla_bytes(fwd, h), _xla_bytes(jax.grad(lambda h: jnp.sum(fwd(h) ** 2)), h))
    est = _budget.render_bytes(n, m, jnp.dtype(dtype).itemsize)
    assert need <= est <= 2.5 * need, (need, est)


def test_refuses_before_allocating_also_under_jit():
    h = np.zeros((8, 8))
    with pytest.raises(ValueError, match="resolution"):
        jc.caustic_map(h, size=1.0, depth=1.0, resolution=100_000)
    with pytest.raises(ValueError, match="memory budget"):
        jax.jit(lambda h: jc.caustic_map(h, size=1.0, depth=1.0, resolution=512, memory_budget="1M"))(h)
    with pytest.raises(ValueError, match="memory budget"):
        jax.grad(lambda h: jnp.sum(jc.caustic_map(h, size=1.0, depth=1.0, resolution=512, memory_budget=2**20)))(h)
    # inside the budget it renders
    assert jc.caustic_map(h, size=1.0, depth=1.0, resolution=16, memory_budget="1G").shape == (16, 16)


def test_environment_variable_sets_the_budget(monkeypatch):
    monkeypatch.setenv(_budget.ENV, "2M")
    with pytest.raises(ValueError, match=_budget.ENV):
        jc.caustic_map(np.zeros((8, 8)), size=1.0, depth=1.0, resolution=256)
    monkeypatch.setenv(_budget.ENV, "lots")
    with pytest.raises(ValueError, match=_budget.ENV):
        jc.caustic_map(np.zeros((8, 8)), size=1.0, depth=1.0, resolution=16)


@pytest.mark.parametrize("text,want", [("8G", 8 << 30), ("512M", 512 << 20), ("1.5GiB", 3 << 29), (1e9, 10**9), ("2e6", 2 * 10**6)])
def test_parse_bytes(text, want):
    assert _budget.parse_bytes(text) == want


@pytest.mark.parametrize("bad", ["", "-1G", "0", "abc", True, float("nan"), -5])
def test_parse_bytes_rejects(bad):
    with pytest.raises(ValueError, match="memory_budget"):
        _budget.parse_bytes(bad)


def test_cli_refuses_absurd_resolution_within_seconds(tmp_path):
    np.save(tmp_path / "h.npy", np.zeros((16, 16)))
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "jaxcaustics.cli", "render", str(tmp_path / "h.npy"), "--size", "1",
                          "--depth", "1", "--resolution", "100000", "-o", str(tmp_path / "E.npy")],
                         capture_output=True, text=True, timeout=120)
    took = time.perf_counter() - t
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("jaxcaustics: error:") and "resolution" in lines[0]
    assert not (tmp_path / "E.npy").exists()
    assert took < 60  # seconds, including the interpreter and JAX start-up
