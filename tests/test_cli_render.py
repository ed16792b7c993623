"""`jaxcaustics render`'s one-shot programs (a fast-path-only program first, the full one only
where the scene needs it) against the library's caustic_map."""

import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics._api import caustic_map_result
from jaxcaustics.cli import main

N = 32


def _smooth():
    t = np.arange(N) / N
    x, y = np.meshgrid(t, t)
    return 2e-3 * np.sin(2 * np.pi * x + 0.3) * np.cos(2 * np.pi * 2 * y + 0.1)


def _focused():
    # white noise: slopes ~ 2, caustics everywhere, long edges and folds
    return 2e-3 * np.random.default_rng(3).standard_normal((N, N))


@pytest.mark.parametrize("field, needs_full", [(_smooth, False), (_focused, True)])
def test_fast_only_program_is_exact_or_says_incomplete(field, needs_full):
    h = field()
    kw = dict(size=1.0, depth=0.5, resolution=N, checks=False)
    full = caustic_map_result(h, **kw)
    fast = caustic_map_result(h, fast_only=True, **kw)
    assert bool(fast.incomplete) == needs_full and full.incomplete is None
    if not needs_full:
        np.testing.assert_array_equal(np.asarray(fast.irradiance), np.asarray(full.irradiance))
    else:
        assert not np.allclose(np.asarray(fast.irradiance), np.asarray(full.irradiance))


@pytest.mark.parametrize("field", [_smooth, _focused])
def test_cli_render_matches_caustic_map(tmp_path, capsys, field):
    h = field()
    np.save(tmp_path / "h.npy", h)
    assert main(["render", str(tmp_path / "h.npy"), "--size", "1", "--depth", "0.5", "--resolution", str(N),
                 "-o", str(tmp_path / "E.npy")]) == 0
    assert "rendered" in capsys.readouterr().out
    e = np.load(tmp_path / "E.npy")
    want = np.asarray(jc.caustic_map(h, size=1.0, depth=0.5, resolution=N))
    # LLVM -O0 against the default optimisation: float64 rounding only
    np.testing.assert_allclose(e, want, rtol=1e-9, atol=1e-12 * want.max())
