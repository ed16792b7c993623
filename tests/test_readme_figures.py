"""Figures the README quotes that no other test or benchmark computes, computed here.

Each test names the README passage it produces. (The benchmarks, ``jaxcaustics bench`` and
``bench --inverse``, produce the tables; see /work/notes/H2.md for the figures left to them.)
"""

import functools

import jax
import numpy as np
import pytest

import inverse as inv
import jaxcaustics as jc
from inverse._regimes import case


@functools.lru_cache(maxsize=None)
def _moderate():
    # the benchmark's moderate case: a 128² image rendered in float64 from the analytic waves on
    # a 1024² mesh (8x finer than the fit's grid), floor at 0.8 x the first focal depth
    with jax.enable_x64(True):
        return case("moderate", 0, n=128, mesh=1024)


@pytest.mark.parametrize("oversample,misfit", [(1, 0.0108), (2, 0.0027)])
def test_model_error_of_the_fits_forward_model(oversample, misfit):
    # README, Inverse > "Model accuracy (oversample)": against observations from an 8x finer
    # mesh the fit's forward model (float32, one specular cell per image pixel) is "off by ~1 %
    # RMS in the moderate case (...; the true heights rendered by it miss the image by 1.08 %)";
    # "oversample=2 ...: model error 0.27 %". Here: the true heights through that model, the
    # gain fitted in closed form, the fit's misfit (RMS of gain * render - observed over the
    # image mean) and the relative RMS (over the image's RMS). Measured 1.083 % / 0.994 % and
    # 0.267 % / 0.245 %.
    _, depth, clean, h = _moderate()
    got = np.asarray(
        jc.caustic_map(h.astype(np.float32), size=1.0, depth=depth, resolution=128, oversample=oversample), np.float64
    )
    o = clean / clean.mean()
    r = got / clean.mean()
    gain = float(np.sum(r * o) / np.sum(r * r))
    assert abs(gain - 1) < 5e-3  # energy: the model's mean is the observation's
    assert abs(np.sqrt(np.mean((gain * r - o) ** 2)) - misfit) < 5e-5  # the README's last digit
    rel = inv.image_metrics(clean, gain * got)["rel_rmse"]
    if oversample == 1:
        assert 0.0095 < rel < 0.0105  # "~1 % RMS"
    else:
        assert rel < 0.3 * 0.0105  # "~4x less model error" (--oversample help text)


def test_rankine_shadow_figures():
    # README, Vortices: "(128² px of 1.56 mm; a = 30 mm, Γ = 0.05 m²/s, depth 0.5 m = 3 D*) the
    # caustic (52.6 mm) and the core-light edge (59.9 mm) are within one pixel [tests/test_vortex.py];
    # exact Snell moves them by −0.07 and −0.37 mm and the dark level by +1.4 %. Above D* (depth
    # 84 mm) ... the dark level is 2.5 % above paraxial (the dip shortens the path by 9 %)".
    # (D*/2 is the depth of test_vortex.py's no-caustic render.)
    a, gam, depth = 0.03, 0.05, 0.5
    sh = jc.rankine_shadow(a, gam, depth)
    d_star = float(sh.critical_depth)
    assert round(depth / d_star) == 3
    edge, caustic, centre = (float(v) for v in jc.rankine_shadow_exact(a, gam, depth))
    assert round(1e3 * float(sh.caustic_radius), 1) == 52.6
    assert round(1e3 * float(sh.core_disk_radius), 1) == 59.9
    assert round(1e3 * (caustic - float(sh.caustic_radius)), 2) == -0.07
    assert round(1e3 * (edge - float(sh.core_disk_radius)), 2) == -0.37
    assert round(100 * (centre / float(sh.core_intensity) - 1), 1) == 1.4
    shallow = 0.5 * d_star
    assert round(1e3 * shallow) == 84
    sh2 = jc.rankine_shadow(a, gam, shallow)
    centre2 = float(jc.rankine_shadow_exact(a, gam, shallow)[2])
    assert round(100 * (centre2 / float(sh2.core_intensity) - 1), 1) == 2.5
    dip = -float(jc.Vortices(np.zeros((1, 2)), a, gam, 0.2, 16).evaluate(np.zeros(1), np.zeros(1))[0][0])
    assert round(100 * dip / shallow) == 9
