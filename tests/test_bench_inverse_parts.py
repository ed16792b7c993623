"""Issue 15's rows of ``jaxcaustics bench --inverse`` (``inverse/_bench.py``): the uncertainty
calibration at a small size (its JSON section, the figure, and that the actual height error is
within a factor 2 of the predicted one), the sRGB helpers the sRGB row is built on, and the
parts' wiring into :func:`inverse._bench.run`.

One fit: the calibration's 64^2 ripple image in ``RIPPLES``' scene (2 m square, floor 1.2 m, the
fit's own forward model), the configuration of tests/test_uncertainty.py: the two share the
render and the solver step through the test run's compile cache, so whichever runs first compiles
them (this test: 34-45 s on the 2-core CPU shared with other jobs, most of it compiling the step)
and the other loads them (this test after test_uncertainty.py in one process: 8 s).
"""

import json

import numpy as np
import pytest

from inverse import _bench
from inverse._regimes import srgb_8bit, srgb_decode, srgb_decode_slope, srgb_encode

ROW_KEYS = ("scene", "seed", "noise", "actual", "predicted", "predicted_std", "ratio", "ratio_std", "within_factor_2",
            "band_ratio_min", "band_ratio_max", "height_err", "resolved_band", "undetermined_fraction", "warning",
            "seconds", "steps", "converged", "misfit", "message")


def test_calibration_row_predicts_the_actual_error_within_a_factor_2(tmp_path):
    lines = []
    sec = _bench.calibration(n=64, noises=(0.02,), seeds=(0,), waves=(), log=lines.append)
    assert json.loads(json.dumps(sec)) == sec  # all of it goes into inverse_bench.json as it is
    for key in ("what", "grid", "mesh", "noises", "ripples", "waves", "compile_seconds", "per_scene", "rows"):
        assert key in sec, key
    assert sec["grid"] == 64 and sec["noises"] == [0.02] and list(sec["compile_seconds"]) == ["ripples"]
    (row,) = sec["rows"]
    print("calibration row:", {k: row[k] for k in ("actual", "predicted", "predicted_std", "ratio", "band_ratio_min",
                                                "band_ratio_max", "height_err", "misfit", "resolved_band", "steps")})
    assert set(ROW_KEYS) <= set(row), set(ROW_KEYS) - set(row)
    assert (row["scene"], row["seed"], row["noise"]) == ("ripples", 0, 0.02)
    # physically: a 2 % noisy image of RMS contrast 0.03 leaves errors of a fraction of a mm, and
    # the prediction is within a factor 2 of the error overall and per octave inside the resolved
    # band. Measured: actual 0.131 mm, predicted 0.193 mm (ratio 0.68; height_std 0.178 mm), per
    # octave 0.61-1.31 in 1.6-42 rad/m; heights 34.7 % off, misfit 0.0225, 17 steps
    assert row["converged"], row["message"]
    assert 1e-5 < row["actual"] < 1e-3 and 1e-5 < row["predicted"] < 1e-3, row
    assert row["ratio"] == pytest.approx(row["actual"] / row["predicted"]) and 0.5 < row["ratio"] < 2, row
    assert row["within_factor_2"] is True and row["ratio_std"] == pytest.approx(row["actual"] / row["predicted_std"])
    assert 0.5 < row["band_ratio_min"] <= row["band_ratio_max"] < 2, row
    lo, hi = row["resolved_band"]
    assert 0 < lo < hi <= np.pi * 64 / 2 * np.sqrt(2)  # rad/m, below the grid's Nyquist corner on the 2 m square
    assert 0.05 < row["height_err"] < 1 and row["misfit"] < 2 * 0.02
    assert sec["per_scene"]["ripples"] == {"ratio_min": row["ratio"], "ratio_max": row["ratio"], "within_factor_2": 1.0, "fits": 1}
    assert any(ln.startswith("  ripples  seed 0 noise  2%: actual ") for ln in lines), lines
    path = tmp_path / "calibration.png"
    _bench._plot_calibration(sec, path)
    assert 10_000 < path.stat().st_size < 150_000


def test_srgb_helpers_of_the_srgb_row():
    v = np.linspace(0.0, 1.0, 2001)
    np.testing.assert_allclose(srgb_encode(srgb_decode(v)), v, atol=1e-12)
    mid = 0.5 * (v[1:] + v[:-1])
    slope = np.diff(srgb_decode(v)) / np.diff(v)
    away = np.abs(mid - 0.04045) > 1e-3  # the toe's kink
    np.testing.assert_allclose(srgb_decode_slope(mid)[away], slope[away], rtol=1e-5)
    e = 1 + 0.5 * np.sin(np.linspace(0, 6, 256)).reshape(16, 16)
    img = srgb_8bit(e, peak=0.9)
    assert img.dtype == np.uint8 and img.max() == round(255 * float(srgb_encode(0.9)))
    # the pure power law closest to sRGB over a caustic image's range is sRGB's nominal gamma 2.2
    linear = np.linspace(0.1, 0.9, 500)
    assert 2.1 < _bench._power_law_gamma(linear, srgb_encode(linear)) < 2.3
    x = np.linspace(0.2, 1.0, 100)
    assert _bench._power_law_gamma(x, x ** (1 / 1.7)) == pytest.approx(1.7, abs=1e-3)


def test_the_parts_are_in_the_inverse_bench_and_run_alone(monkeypatch, tmp_path):
    assert list(_bench.PARTS) == ["oblique", "srgb", "calibration"]
    with pytest.raises(ValueError, match="unknown benchmark parts"):
        _bench.run_parts(tmp_path, parts=("oblique", "gamma"))
    seen = []
    monkeypatch.setitem(_bench.PARTS, "oblique", lambda quick, log: seen.append(quick) or {"rows": [{"x": 1.0}]})
    out = _bench.run_parts(tmp_path, parts=("oblique",), quick=True, log=lambda s: None)
    assert seen == [True] and out["oblique"] == {"rows": [{"x": 1.0}]} and out["quick"] is True
    assert json.loads((tmp_path / "inverse_parts.json").read_text()) == out
    assert "machine" in out and "date" in out
