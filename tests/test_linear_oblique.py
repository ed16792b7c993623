"""The linear baseline under an oblique sun: its symbol against exact ray tracing and the
renderer, recovery, the overhead case unchanged, the fits' start, bad suns.

One compiled program in the whole module (the 64^2 render of the shared weak field, at two
amplitudes); everything else is NumPy.
"""

import numpy as np
import pytest

import inverse as inv
import inverse._fit
import inverse._video
import jaxcaustics as jc
from inverse._linear import discrepancy_weight, forward_symbol, smoothness_symbol, solve_linear, weak_symbol

N, SIZE, DEPTH, IOR = 64, 1.0, 0.3, 1.333
EL, AZ = np.radians(62.0), np.radians(25.0)  # the sun 62 deg high (28 deg from vertical), 25 deg round
SUN = (np.cos(EL) * np.cos(AZ), np.cos(EL) * np.sin(AZ), -np.sin(EL))  # direction of travel


# --- the symbol against exact weak refraction (independent NumPy ray tracing) ------------------


def _refract(d, n, eta):
    """Exact vector Snell: unit travel direction ``d`` through unit normals ``n`` (rows)."""
    c = -(n @ d)
    return eta * d[None, :] + (eta * c - np.sqrt(1 - eta**2 * (1 - c**2)))[:, None] * n


def _traced_mode(k, amp, *, flux=True, start_height=True, samples=256):
    """Floor contrast mode ``e^{i k.x}`` over the height mode of ``amp cos(k.p)``, by tracing one
    ray per surface point along one period. The field depends on ``xi = k̂.p`` only, so the floor
    pattern depends on ``zeta = k̂.X`` only and the Jacobian determinant of ``p -> X`` is
    ``dzeta/dxi`` (central differences); the floor irradiance is the flux per horizontal area,
    ``E0 (N.L)`` with the unnormalised normal ``(-h_x, -h_y, 1)``, over that determinant.
    `flux` / `start_height` False leave out the slope's change of N.L / start every ray at z = 0."""
    k = np.asarray(k, float)
    kn = np.linalg.norm(k)
    kh, length = k / kn, 2 * np.pi / kn
    d = np.asarray(SUN) / np.linalg.norm(SUN)
    xi = np.arange(samples) * length / samples

    def land(xi):
        h = amp * np.cos(kn * xi) * start_height
        g = -amp * kn * np.sin(kn * xi)[:, None] * kh[None, :]  # grad h
        nrm = np.concatenate([-g, np.ones((xi.size, 1))], 1)
        t = _refract(d, nrm / np.linalg.norm(nrm, axis=1, keepdims=True), 1 / IOR)
        x = xi[:, None] * kh[None, :] + ((-DEPTH - h) / t[:, 2])[:, None] * t[:, :2]
        return x @ kh, -d[2] + flux * (g @ d[:2])

    zeta, e = land(xi)
    step = length * 1e-5
    jac = (land(xi + step)[0] - land(xi - step)[0]) / (2 * step)
    contrast = e / jac / -d[2] - 1
    mode = np.mean(contrast * np.exp(-1j * kn * zeta) * jac)  # (1/L) integral over zeta, as over xi
    return mode / (amp / 2)


WAVES = {  # rad/m: along, across and oblique to the sun's azimuth, and on the grid's axes
    "along": 2 * np.pi * 4 * np.array([np.cos(AZ), np.sin(AZ)]),
    "across": 2 * np.pi * 4 * np.array([-np.sin(AZ), np.cos(AZ)]),
    "oblique": 2 * np.pi * 5 * np.array([np.cos(AZ + 1.0), np.sin(AZ + 1.0)]),
    "x": 2 * np.pi * np.array([3.0, 0.0]),
    "y": 2 * np.pi * np.array([0.0, -6.0]),
}


@pytest.mark.parametrize("name", list(WAVES))
def test_oblique_symbol_matches_exact_ray_tracing(name):
    k = WAVES[name]
    symbol = weak_symbol(k[0], k[1], DEPTH, IOR, SUN)
    traced = _traced_mode(k, 1e-5)  # amplitude 1e-5 m: contrast ~1e-3, second order ~1e-6
    assert abs(traced - symbol) < 1e-3 * abs(symbol)  # amplitude and phase
    if name != "across":  # both first-order slope terms (N.L, start height) lie along the azimuth
        for off in ({"flux": False}, {"start_height": False}):
            assert abs(_traced_mode(k, 1e-5, **off) - symbol) > 3e-2 * abs(symbol), off


def test_overhead_symbol_is_today_s_and_sun_is_normalised():
    kx, ky = np.meshgrid(np.arange(-3.0, 4.0), np.arange(-2.0, 3.0))
    assert np.array_equal(weak_symbol(kx, ky, DEPTH, IOR), DEPTH * (1 - 1 / IOR) * (kx**2 + ky**2))
    twice = tuple(2 * v for v in SUN)
    np.testing.assert_allclose(forward_symbol(16, SIZE, DEPTH, IOR, twice), forward_symbol(16, SIZE, DEPTH, IOR, SUN), rtol=1e-14)


# --- against the renderer, and recovery --------------------------------------------------------


@pytest.fixture(scope="module")
def weak():
    """A band-limited random periodic field of contrast 0.05 under the oblique sun, rendered at
    full and half amplitude (one compiled program)."""
    f = np.fft.fftfreq(N) * N
    kk = np.hypot(f[None, :], f[:, None])
    spec = np.fft.fft2(np.random.default_rng(0).standard_normal((N, N))) * ((kk > 0) & (kk <= 6))
    h = np.fft.ifft2(spec).real
    h *= 0.05 / np.std(_predicted(h))
    imgs = {s: np.asarray(jc.caustic_map(s * h, size=SIZE, depth=DEPTH, resolution=N, ior=IOR, sun=SUN, oversample=2))
            for s in (1.0, 0.5)}
    return h, imgs


def _predicted(h, sun=SUN):
    return np.fft.ifft2(forward_symbol(N, SIZE, DEPTH, IOR, sun) * np.fft.fft2(h)).real


def _relative_model_error(h, img, sun=SUN):
    c = img / img.mean() - 1
    return float(np.sqrt(np.mean((c - _predicted(h, sun)) ** 2)) / np.std(c))


def test_oblique_symbol_matches_the_renderer_to_second_order(weak):
    h, imgs = weak
    full, half = (_relative_model_error(s * h, imgs[s]) for s in (1.0, 0.5))
    assert full < 0.1  # 0.077 at contrast 0.05
    assert 1.8 < full / half < 2.2  # the residual is quadratic in the amplitude: no first-order term missing
    assert _relative_model_error(h, imgs[1.0], (0.0, 0.0, -1.0)) > 1  # the overhead model: 155 %


def test_linear_heights_recovers_heights_under_an_oblique_sun(weak):
    h, imgs = weak
    assert inv.relative_rmse(inv.linear_heights(imgs[1.0], size=SIZE, depth=DEPTH, ior=IOR, sun=SUN), h) < 0.03  # 2.2 %
    assert inv.relative_rmse(inv.linear_heights(imgs[1.0], size=SIZE, depth=DEPTH, ior=IOR), h) > 1  # 171 %


def test_discrepancy_weight_meets_the_noise_level_under_an_oblique_sun(weak):
    h, _ = weak
    clean = 1 + _predicted(0.3 * h)
    noisy = clean + 0.01 * np.random.default_rng(1).standard_normal((N, N))
    lam = discrepancy_weight(noisy, 0.01, size=SIZE, depth=DEPTH, ior=IOR, sun=SUN)
    hl = solve_linear(noisy, size=SIZE, depth=DEPTH, ior=IOR, sun=SUN, weight=lam)
    rms = np.sqrt(np.mean((1 + _predicted(hl) - noisy / noisy.mean()) ** 2))
    assert rms == pytest.approx(0.01, rel=1e-3)
    assert 1e-8 < lam < 1e4


# --- the overhead sun is unchanged -------------------------------------------------------------


def _old_linear_heights(image, size, depth, ior, weight, periodic):
    """The baseline before the sun argument (its formula as it was), for bit-for-bit comparison."""

    def symbol(n, size):
        k = 2 * np.pi * np.fft.fftfreq(n, d=size / n)
        kx, ky, dx = k[None, :], k[:, None], size / n
        box = np.sinc(kx * dx / (2 * np.pi)) * np.sinc(ky * dx / (2 * np.pi))
        return depth * (1 - 1 / ior) * (kx**2 + ky**2) * box * np.exp(0.5j * (kx + ky) * dx)

    def solve(c, size):
        a, p2 = symbol(c.shape[0], size), smoothness_symbol(c.shape[0], size, depth, ior)
        den = np.abs(a) ** 2 + weight * p2
        ok = den > 0
        h = np.fft.ifft2(np.where(ok, np.conj(a) * np.fft.fft2(c) / np.where(ok, den, 1.0), 0.0)).real
        return h - h.mean()

    c = image / image.mean() - 1
    if periodic:
        return solve(c, size)
    n = c.shape[0]
    h = solve(np.block([[c, c[:, ::-1]], [c[::-1, :], c[::-1, ::-1]]]), 2 * size)[:n, :n]
    return h - h.mean()


@pytest.mark.parametrize("weight, periodic", [(0.0, True), (1e-3, True), (1e-3, False)])
def test_overhead_sun_gives_today_s_heights_bit_for_bit(weight, periodic):
    img = 1 + 0.05 * np.random.default_rng(2).standard_normal((32, 32))
    old = _old_linear_heights(img, 0.7, 0.4, 1.34, weight, periodic)
    kw = {"size": 0.7, "depth": 0.4, "ior": 1.34, "weight": weight, "periodic": periodic}
    assert np.array_equal(inv.linear_heights(img, **kw), old)
    assert np.array_equal(inv.linear_heights(img, sun=(0, 0, -1), **kw), old)
    assert np.array_equal(inv.linear_heights(img, sun=(0.0, 0.0, -3.0), **kw), old)


# --- the fits start from the oblique baseline, bad suns ---------------------------------------


class _Stop(Exception):
    pass


@pytest.mark.parametrize("fit", ["fit_heights", "fit_video"])
def test_fits_start_from_the_baseline_under_their_own_sun(fit, monkeypatch):
    seen = {}

    def spy(image, **kw):
        seen.update(kw)
        raise _Stop

    module = inverse._fit if fit == "fit_heights" else inverse._video
    monkeypatch.setattr(module, "solve_linear", spy)
    img = np.ones((16, 16))
    with pytest.raises(_Stop):
        if fit == "fit_heights":
            inv.fit_heights(img, size=SIZE, depth=DEPTH, sun=SUN)
        else:
            inv.fit_video(np.stack([img, img]), [0.0, 0.1], size=SIZE, depth=DEPTH, sun=SUN)
    assert seen["sun"] == SUN


@pytest.mark.parametrize("sun", [(0.0, 0.0, 1.0), (0.3, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, -1.0), (0.0, 0.0, -1.0, 0.0), (0.0, np.nan, -1.0)])
def test_bad_sun_is_refused(sun):
    img = np.ones((16, 16))
    for call in (lambda: inv.linear_heights(img, size=SIZE, depth=DEPTH, sun=sun),
                 lambda: inv.discrepancy_weight(img, 0.01, size=SIZE, depth=DEPTH, sun=sun),
                 lambda: inv.fit_heights(img, size=SIZE, depth=DEPTH, sun=sun)):
        with pytest.raises(ValueError, match="sun"):
            call()
