"""What the image determines: the fits' posterior spread, resolved band and minimum-norm term.

Observations are rendered by the fit's own forward model (a 64^2 map of the 64^2 heights), so the
height error of a fit is what the image noise and the prior make of it, which is what
``height_std``, ``mode_std`` and ``mode_error`` predict (the forward model's own discretisation
error is not in them). Every fit here shares one configuration (a 2 m square, the floor 1.2 m
down, one level, float32): one compiled solver step for the module.
"""

import itertools

import jax.numpy as jnp
import numpy as np
import pytest

import inverse as inv
from inverse import _uncertainty as unc
from inverse._linear import _k, forward_symbol, min_norm_symbol, ring_power, smoothness_symbol, solve_linear_contrast
from inverse._regimes import ripple_field
from jaxcaustics.cli import main

N, SIZE, DEPTH, IOR = 64, 2.0, 1.2, 1.333
OBLIQUE = (0.40, 0.22, -0.89)  # 27 degrees from vertical
FIT = {"size": SIZE, "depth": DEPTH, "levels": 1}
DK = 2 * np.pi / SIZE
OCTAVES = DK * np.array([0.5, 1.5, 2.5, 4.5, 8.5, 16.5, 32.5])  # rad/m: rings 1, 2, 3-4, 5-8, 9-16, 17-32


def _field(seed, contrast, kmin=2.5, kmax=60.0):
    """A ripple field with a continuous spectrum (height amplitude ~ k^-2 per mode, ``kmin <= |k| <=
    kmax`` rad/m, random phases), scaled to an RMS linear contrast ``D |lap h|`` of `contrast`."""
    return ripple_field(N, SIZE, DEPTH, IOR, seed=seed, contrast=contrast, kmin=kmin, kmax=kmax)


def _render(h, sun=(0.0, 0.0, -1.0)):
    return np.asarray(inv.Scene(SIZE, DEPTH, N, IOR, sun).render(jnp.asarray(h)).irradiance, np.float64)


def _noisy(img, noise, seed):
    return img + noise * img.mean() * np.random.default_rng(seed).standard_normal(img.shape)


def _modes(h):
    return np.fft.fft2(h) / N  # orthonormal coefficients, as mode_std


def _rms(x):
    return float(np.sqrt(np.mean(np.abs(x) ** 2)))


@pytest.fixture(scope="module")
def weak():
    h = _field(0, 0.022)
    return h, _render(h), _render(h, OBLIQUE)


@pytest.fixture(scope="module")
def noisy_fits(weak):
    img = weak[1]
    cache = {}

    def fit(noise):
        if noise not in cache:
            cache[noise] = inv.fit_heights(_noisy(img, noise, 1), noise=noise, **FIT)
        return cache[noise]

    return fit


# --- the formulas -----------------------------------------------------------------------------


def test_data_precision_is_the_fits_forward_symbol():
    # grid = image: d_k = |a(k)|² of the pixel-averaged linear model under the fit's own sun
    for sun in ((0.0, 0.0, -1.0), OBLIQUE):
        d = unc.data_precision(N, N, size=SIZE, depth=DEPTH, ior=IOR, sun=sun)
        np.testing.assert_allclose(d, np.abs(forward_symbol(N, SIZE, DEPTH, IOR, sun)) ** 2, rtol=1e-12)
    over, obl = (unc.data_precision(N, N, size=SIZE, depth=DEPTH, ior=IOR, sun=s) for s in ((0, 0, -1.0), OBLIQUE))
    assert np.max(np.abs(obl / np.where(over > 0, over, 1) - 1)[over > 0]) > 0.1  # the sun matters
    # a 4x finer image sees each height mode on 16 pixels (and a narrower pixel box)
    d4 = unc.data_precision(N, 4 * N, size=SIZE, depth=DEPTH, ior=IOR, sun=OBLIQUE)
    assert np.all(d4[1:4, 1:4] > 15 * obl[1:4, 1:4])


def test_mode_std_is_the_error_of_the_linear_fit_on_prior_draws():
    # Heights drawn from the fit's own prior (variance noise² / (lambda p² + mu) per orthonormal
    # mode), their linear image plus white noise, inverted by the linear fit with the same
    # weights: the error's variance per mode is the posterior's, noise² / (d + lambda p² + mu)
    # (exactly, in expectation). Checks the normalisation of every term against the fit's solve.
    n, noise, lam, mu, draws = 32, 0.01, 0.05, 0.3, 400
    rng = np.random.default_rng(3)
    a = forward_symbol(n, SIZE, DEPTH, IOR, OBLIQUE)
    d = unc.data_precision(n, n, size=SIZE, depth=DEPTH, ior=IOR, sun=OBLIQUE)
    p = unc.prior_precision(n, size=SIZE, depth=DEPTH, ior=IOR, weight=lam, min_norm=mu)
    std = unc.mode_std(d, p, noise)
    err2 = np.zeros((n, n))
    for _ in range(draws):
        white = np.fft.fft2(rng.standard_normal((n, n))) / n  # orthonormal white modes, unit variance
        white[0, 0] = 0.0
        h = np.fft.ifft2(white * noise / np.sqrt(p) * n).real
        contrast = np.fft.ifft2(a * np.fft.fft2(h)).real + noise * rng.standard_normal((n, n))
        den = np.abs(a) ** 2 + lam * smoothness_symbol(n, SIZE, DEPTH, IOR) + mu
        fit = np.fft.ifft2(np.conj(a) * np.fft.fft2(contrast) / den).real
        assert np.allclose(fit - fit.mean(), solve_linear_contrast(contrast, SIZE, DEPTH, IOR, lam, OBLIQUE, mu))
        err2 += np.abs(_modes(fit - h) * N / n) ** 2 / draws
    ratio = unc.band_rms(np.sqrt(err2), SIZE, OCTAVES[:5]) / unc.band_rms(std, SIZE, OCTAVES[:5])
    assert np.all(np.abs(ratio - 1) < 0.15), ratio
    assert np.sqrt(np.mean(err2)) == pytest.approx(np.sqrt(np.mean(std**2)), rel=0.05)


def test_resolved_band_is_where_the_data_outweigh_the_prior():
    kx, ky = _k(N, SIZE)
    k = np.hypot(kx, ky)
    ring = np.rint(k / DK).astype(int)
    data = k**4
    prior = 1e3 + 1e-4 * k**8  # flat (a minimum-norm term) at low k, curvature at high k
    lo, hi = unc.resolved_band(data, prior, SIZE)
    inside = (k >= lo) & (k < hi)
    for j in range(1, ring.max() + 1):  # a ring is in the band exactly when its data outweigh its prior
        sel = ring == j
        assert (data[sel].sum() > prior[sel].sum()) == bool(inside[sel].all()) == bool(inside[sel].any()), j
    assert lo > DK and hi < 40 * DK
    assert unc.resolved_band(data, 1e12 + prior, SIZE) is None
    # the undetermined fraction: the power of the modes outside the band over all (mean excluded)
    spec = np.where(ring == 1, 1.0, 0.0) + np.where(ring == 9, 0.5, 0.0) + np.where(ring == 0, 7.0, 0.0)
    h = np.fft.ifft2(spec).real
    outside = np.sum((spec**2)[(ring > 0) & ~inside])
    assert unc.undetermined_fraction(h, (lo, hi), SIZE) == pytest.approx(outside / np.sum((spec**2)[ring > 0]), rel=1e-9)
    assert unc.undetermined_fraction(h, None, SIZE) == 1.0


def test_min_norm_weights_hold_what_the_image_cannot_show_at_zero():
    rng = np.random.default_rng(4)
    noise, lam = 0.01, 1e-3
    ring = np.rint(np.hypot(*_k(N, SIZE)) / DK).astype(int)
    d = np.abs(forward_symbol(N, SIZE, DEPTH, IOR)) ** 2
    p2 = lam * smoothness_symbol(N, SIZE, DEPTH, IOR)
    # pure noise: whatever power a ring seems to show is a fluctuation (within 3 standard errors);
    # the fit keeps under 1/10 of the data on average (measured 0.046; 0.53 at most, in the ring
    # of the largest fluctuation)
    flat = 1 + noise * rng.standard_normal((N, N))
    power, err = ring_power(flat, noise, size=SIZE, depth=DEPTH, ior=IOR)
    assert np.all(power <= 3 * err)
    mu = min_norm_symbol(power, N, N, noise, lam, size=SIZE, depth=DEPTH, ior=IOR)
    keep = d[ring > 0] / (d + p2 + mu)[ring > 0]
    assert keep.max() < 2 / 3 and keep.mean() < 0.1, (keep.max(), keep.mean())
    # a visible sine: its ring's power, and the weights that bring each mode's prior up to the
    # Wiener level noise² / H (the curvature prior counted, not doubled)
    t = np.arange(N) / N
    sine = 1 + 0.05 * np.cos(2 * np.pi * 5 * t)[None, :] + noise * rng.standard_normal((N, N))
    power, err = ring_power(sine, noise, size=SIZE, depth=DEPTH, ior=IOR)
    expect = 2 * (0.05 * N / 2) ** 2 / d[ring == 5].sum()  # two modes of the ring hold the sine's contrast
    assert power[5] == pytest.approx(expect, rel=0.1) and err[5] < 0.5 * power[5]
    mu = min_norm_symbol(power, N, N, noise, lam, size=SIZE, depth=DEPTH, ior=IOR)
    np.testing.assert_allclose((mu + p2)[ring == 5], np.maximum(noise**2 / power[5], p2[ring == 5]), rtol=1e-12)
    assert mu[0, 0] == 0 and np.all(mu >= 0)
    # on a 2x coarser grid of heights each mode is seen by 4 pixels: the same prior per pixel
    mu2 = min_norm_symbol(power, N // 2, N, noise, 0.0, size=SIZE, depth=DEPTH, ior=IOR)
    assert mu2[0, 5] == pytest.approx(4 * noise**2 / power[5], rel=1e-12)


# --- calibrated on noisy images ---------------------------------------------------------------


def _check_calibrated(r, truth, label, sun=(0.0, 0.0, -1.0)):
    err = r.heights - truth
    ratio = _rms(err) / float(r.height_std[0, 0])
    assert 0.5 < ratio < 2, (label, "RMS over pixels", ratio)
    assert np.allclose(r.height_std, np.sqrt(np.mean(r.mode_std**2)))
    lo, hi = r.resolved_band
    inside = [(a, b) for a, b in itertools.pairwise(OCTAVES) if a >= lo - 1e-9 and b <= hi + 1e-9]
    assert len(inside) >= 4, (label, r.resolved_band)
    edges = np.array([inside[0][0]] + [b for _, b in inside])
    got = unc.band_rms(_modes(err), SIZE, edges)
    ratio = got / unc.band_rms(r.mode_error, SIZE, edges)
    assert np.all((ratio > 0.5) & (ratio < 2)), (label, "per band, mode_error", ratio)
    # the posterior alone where the prior is the minimum-norm term's Wiener level, not the
    # curvature prior's (which shrinks the modes by less than 20 % there)
    d = unc.data_precision(N, N, size=SIZE, depth=DEPTH, ior=IOR, sun=sun)
    p = unc.prior_precision(N, size=SIZE, depth=DEPTH, ior=IOR, weight=r.weight, min_norm=r.min_norm)
    curv = unc.prior_precision(N, size=SIZE, depth=DEPTH, ior=IOR, weight=r.weight, min_norm=0.0)
    shrink = unc.band_rms(np.where(d + p > 0, curv / np.where(d + p > 0, d + p, 1.0), 0.0), SIZE, edges)
    ratio = (got / unc.band_rms(r.mode_std, SIZE, edges))[shrink < 0.2]
    assert ratio.size >= 3 and np.all((ratio > 0.5) & (ratio < 2)), (label, "per band, mode_std", ratio)
    return ratio


@pytest.mark.parametrize("noise", [0.01, 0.03])
def test_height_std_is_calibrated_on_noisy_weak_images(weak, noisy_fits, noise):
    # Image: RMS contrast 0.020. Measured (noise 1 %, 3 %): heights 22.5 %, 48.6 % off (24.5 %,
    # 74.7 % with min_norm=0); actual / predicted RMS over pixels 0.94, 0.80; per octave inside
    # the resolved band (1.6-52 and 1.6-30 rad/m) 0.91-1.02 and 0.66-1.03 against mode_error,
    # 0.93-1.49 and 0.73-1.11 against mode_std (1.49: the octave where the curvature prior
    # shrinks the modes by 34 %, its bias not in mode_std)
    r = noisy_fits(noise)
    assert r.converged, r.message
    assert r.noise == noise and r.mode_std.shape == r.mode_error.shape == r.height_std.shape == (N, N)
    assert r.mode_std[0, 0] == 0 and r.undetermined_fraction < 0.01 and r.warning == ""
    _check_calibrated(r, weak[0], f"overhead {noise}")


def test_height_std_is_calibrated_under_an_oblique_sun(weak):
    # Measured: heights 46.9 % off; actual / predicted RMS 1.32; per octave in 1.6-39 rad/m
    # 0.93-1.29 (mode_error), 0.95-1.39 (mode_std)
    h, _, img = weak
    r = inv.fit_heights(_noisy(img, 0.02, 2), noise=0.02, sun=OBLIQUE, **FIT)
    assert r.converged, r.message
    _check_calibrated(r, h, "oblique 0.02", OBLIQUE)


def test_more_noise_narrows_the_resolved_band_and_widens_the_spread(noisy_fits):
    lo1, hi1 = noisy_fits(0.01).resolved_band
    lo3, hi3 = noisy_fits(0.03).resolved_band
    assert hi3 < hi1 and lo3 >= lo1
    assert noisy_fits(0.03).height_std[0, 0] > 2 * noisy_fits(0.01).height_std[0, 0]


# --- long waves the image does not determine ---------------------------------------------------


def test_invisible_long_waves_stay_at_zero_and_are_reported(tmp_path, monkeypatch, capsys):
    # waves of 0.1 mm at 3.1-4.4 rad/m under 1 % noise: per orthonormal Fourier mode their
    # contrast (|a| A N / 2 ~ 0.009) is below the noise's (0.01). Measured: error / error of
    # zeros 0.89; without the minimum-norm term 1.30, and 1.6-4.7 rad/m reported resolved.
    x = -SIZE / 2 + np.arange(N) * SIZE / N
    xx, yy = np.meshgrid(x, x)
    h = 1e-4 * (np.cos(np.pi * xx + 0.3) + 0.7 * np.sin(np.pi * yy + 1.1) + 0.5 * np.cos(np.pi * (xx + yy) + 2.0))
    h -= h.mean()
    img = _noisy(_render(h), 0.01, 2)
    zeros = _rms(h)
    r = inv.fit_heights(img, noise=0.01, **FIT)
    assert r.resolved_band is None or r.resolved_band[0] > np.pi * np.sqrt(2), r.resolved_band
    assert r.undetermined_fraction > 0.5 and "not" in r.warning, (r.undetermined_fraction, r.warning)
    assert _rms(r.heights - h) <= zeros, (_rms(r.heights - h), zeros)
    old = inv.fit_heights(img, noise=0.01, min_norm=0.0, **FIT)
    assert _rms(old.heights - h) > 1.1 * zeros  # the noise, amplified as 1/k², is what the term keeps out
    assert np.all(old.min_norm == 0)
    # the command line's summary and the report's title say so (the fit itself replaced by this one)
    line = r.uncertainty_summary()
    assert line.startswith("uncertainty: height std ") and "no resolved band" in line and "WARNING" in line
    monkeypatch.setattr(inv, "fit_heights", lambda *a, **k: r)
    np.save(tmp_path / "obs.npy", img)
    rep = tmp_path / "report.png"
    argv = ["fit", str(tmp_path / "obs.npy"), "--size", str(SIZE), "--depth", str(DEPTH), "--noise", "0.01",
            "-o", str(tmp_path / "h.npy"), "--report", str(rep)]
    main(argv)
    assert line in capsys.readouterr().out.splitlines()
    assert rep.stat().st_size > 10_000


def test_min_norm_does_not_hurt_a_clean_moderate_fit():
    # RMS contrast 0.26, peaks 2.9x the mean; noise given as a 0.3 % floor. Measured: heights
    # 0.877 % off with the term, 0.874 % without (9 steps each).
    h = _field(2, 0.3)
    img = _render(h)
    new = inv.fit_heights(img, noise=0.003, **FIT)
    old = inv.fit_heights(img, noise=0.003, min_norm=0.0, **FIT)
    e_new, e_old = inv.relative_rmse(new.heights, h), inv.relative_rmse(old.heights, h)
    assert new.converged and old.converged
    assert e_new <= 1.02 * e_old + 1e-4, (e_new, e_old)


def test_min_norm_is_checked():
    with pytest.raises(ValueError, match="min_norm"):
        inv.fit_heights(np.ones((16, 16)), size=SIZE, depth=DEPTH, min_norm=-1.0)
    with pytest.raises(ValueError, match="min_norm"):
        inv.fit_heights(np.ones((16, 16)), size=SIZE, depth=DEPTH, min_norm=np.nan)
