"""The FFT ocean (jc.Ocean): exact loops, waves moving at the phase speed of the dispersion
relation (written out here in NumPy), the grid convention of one mode, the variance of the
Phillips spectrum (alpha L^2 / 4), downwind spreading, the JONSWAP peak, and rendering."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc

G, SIGMA, RHO = 9.81, 0.0728, 998.0  # the constants of the dispersion relation, written out here
ALPHA = 0.0081


def _omega(k, depth=math.inf, tension=True):
    """omega^2 = (g k + sigma k^3 / rho) tanh(k H), independently of the package."""
    w2 = G * k + (SIGMA / RHO * k**3 if tension else 0.0)
    return np.sqrt(w2 * (1.0 if math.isinf(depth) else np.tanh(k * depth)))


def _heights(w, t):
    return np.asarray(w.at(t).heights)


def test_at_returns_a_periodic_height_field_in_float64():
    w = jc.Ocean(size=10.0, resolution=32)
    s = w.at(0.25)
    assert isinstance(s, jc.HeightField) and s.periodic and s.size == 10.0
    assert s.heights.shape == (32, 32) and s.heights.dtype == jnp.float64
    assert np.all(np.isfinite(_heights(w, 0.25)))
    # deterministic: the same seed gives the same sea, another seed another one
    np.testing.assert_array_equal(_heights(jc.Ocean(size=10.0, resolution=32), 0.25), _heights(w, 0.25))
    assert not np.allclose(_heights(jc.Ocean(size=10.0, resolution=32, seed=1), 0.25), _heights(w, 0.25))
    # t may be traced: jit and vmap over times equal eager calls
    hs = jax.jit(jax.vmap(lambda t: w.at(t).heights))(jnp.array([0.0, 0.25]))
    np.testing.assert_allclose(np.asarray(hs[1]), _heights(w, 0.25), rtol=0, atol=1e-15)


def test_loops_exactly_over_its_period():
    w = jc.Ocean(size=10.0, resolution=64, period=8.0)
    std = w.std
    np.testing.assert_allclose(_heights(w, 8.0), _heights(w, 0.0), rtol=0, atol=1e-14 * std)
    np.testing.assert_allclose(_heights(w, 0.37 + 8.0), _heights(w, 0.37), rtol=0, atol=1e-13 * std)
    step = 2 * np.pi / 8.0
    n = np.asarray(w.omega) / step
    k = np.asarray(w.k)
    np.testing.assert_allclose(n, np.round(n), atol=1e-9)
    assert np.all(n[k > 0] >= 1)
    # the nearest multiple of the exact frequency (except the slowest, raised to one step)
    exact = _omega(k[k > 0])
    np.testing.assert_allclose(n[k > 0], np.maximum(np.round(exact / step), 1), rtol=1e-12)
    # without a period the sea does not repeat after 8 s
    w = jc.Ocean(size=10.0, resolution=64, period=None)
    assert np.max(np.abs(_heights(w, 8.37) - _heights(w, 0.37))) > 0.1 * std


def _measured_omega(w, t0, t1, count=6):
    """omega of the `count` strongest downwind modes, from the phases of their Fourier
    coefficients (NumPy's fft2 of the heights) at t0 and t1: bin [n mod N, m mod N] holds
    k = 2 pi (m, n) / size (and the conjugate of the wave on -k: a real field)."""
    f0, f1 = np.fft.fft2(_heights(w, t0)), np.fft.fft2(_heights(w, t1))
    n = w.resolution
    idx = np.fft.fftfreq(n, 1.0 / n)
    m, q = np.meshgrid(idx, idx)
    down = m * np.cos(w.wind_direction) + q * np.sin(w.wind_direction) > 0
    strongest = np.argsort(np.where(down, np.abs(f0), 0).ravel())[::-1][:count]
    rows, cols = np.unravel_index(strongest, f0.shape)
    k = 2 * np.pi / w.size * np.hypot(m[rows, cols], q[rows, cols])
    # one travelling wave per downwind bin (the sea is one-sided): f(t) = f(0) exp(-i omega t),
    # omega > 0, so the wave moves along +k, downwind
    ratio = f1[rows, cols] / f0[rows, cols]
    np.testing.assert_allclose(np.abs(ratio), 1.0, rtol=1e-10)
    return -np.angle(ratio) / (t1 - t0), k


@pytest.mark.parametrize("depth", [math.inf, 0.3])
def test_modes_travel_at_the_phase_speed_of_the_dispersion_relation(depth):
    w = jc.Ocean(size=10.0, resolution=32, period=None, water_depth=depth, wind_direction=0.4)
    omega, k = _measured_omega(w, 0.2, 0.25)  # omega dt < pi: no phase wrapping
    np.testing.assert_allclose(omega, _omega(k, depth), rtol=1e-9)
    # with a period: the nearest multiple of 2 pi / period
    w = jc.Ocean(size=10.0, resolution=32, period=3.0, water_depth=depth, wind_direction=0.4)
    omega, k = _measured_omega(w, 0.2, 0.25)
    step = 2 * np.pi / 3.0
    np.testing.assert_allclose(omega, np.maximum(np.round(_omega(k, depth) / step), 1) * step, rtol=1e-9)


def test_one_mode_is_a_travelling_wave_on_the_documented_grid():
    w = jc.Ocean(size=7.0, resolution=16, period=None, water_depth=1.5)
    n, size = 16, 7.0
    m, q = 3, -2  # k = 2 pi (m, q) / size: column m mod N, row q mod N
    a = 0.01 * np.exp(0.7j)
    re, im = np.zeros((n, n)), np.zeros((n, n))
    re[q % n, m % n], im[q % n, m % n] = a.real, a.imag
    one = eqx.tree_at(lambda o: (o.amplitude_re, o.amplitude_im), w, (jnp.asarray(re), jnp.asarray(im)))
    kx, ky = 2 * np.pi * m / size, 2 * np.pi * q / size
    om = _omega(np.hypot(kx, ky), 1.5)
    t = -size / 2 + np.arange(n) * size / n
    x, y = np.meshgrid(t, t)  # heights[i, j] at x = t[j], y = t[i]
    for time in (0.0, 0.61):
        ref = np.real(a * np.exp(1j * (kx * x + ky * y - om * time)))
        np.testing.assert_allclose(_heights(one, time), ref, rtol=0, atol=1e-15)


def test_phillips_variance_is_alpha_l2_over_4():
    u = 3.0
    big_l = u * u / G
    full = ALPHA * big_l**2 / 4
    # the continuous spectrum, by quadrature in polar coordinates (cutoff 0): exactly alpha L^2 / 4
    w = jc.Ocean(size=40.0, resolution=16, wind_speed=u, cutoff=0.0)
    k = np.geomspace(1e-3, 1e4, 4001) / big_l
    th = np.linspace(-np.pi, np.pi, 721)
    kk, tt = np.meshgrid(k, th, indexing="ij")
    f = w.density(kk * np.cos(tt), kk * np.sin(tt))
    ring = np.trapezoid(f, th, axis=1) * k
    assert np.trapezoid(ring, k) == pytest.approx(full, rel=1e-4)
    # the discrete spectrum of a large, fine patch: all but the waves beyond the inscribed circle
    # of the grid (|k| > K, a missing fraction of at most 1 - exp(-1/(K L)^2), 0.3 % here) and
    # the lattice sum's error (1e-3 allowed)
    w = jc.Ocean(size=40.0, resolution=256, wind_speed=u, cutoff=0.0)
    big_k = 2 * np.pi * (256 / 2 - 1) / 40.0
    missing = 1 - w.std**2 / full
    assert -1e-3 <= missing <= 1 - np.exp(-1 / (big_k * big_l) ** 2) + 1e-3
    # sample variance over seeds against the expected one: the patch mean of h^2 is sum |a_k|^2 / 2
    # (Parseval), a sum of independent exponentials of means v_k (each mode's variance), so one
    # seed's relative standard error is sqrt(sum v^2) / sum v; allow 5 of them for the mean of 8 seeds
    kw = dict(size=40.0, resolution=64, wind_speed=u, cutoff=0.0)
    w = jc.Ocean(**kw)
    v = (np.asarray(w.amplitude_re) ** 2 + np.asarray(w.amplitude_im) ** 2)  # one draw, only for the weights
    kx, ky = np.asarray(w.kx), np.asarray(w.ky)
    dk = 2 * np.pi / 40.0
    vk = w.density(kx, ky) * dk * dk * (v > 0)
    rel = np.sqrt(np.sum(vk**2)) / np.sum(vk)
    samples = [np.mean(_heights(jc.Ocean(**kw, seed=s), 0.3) ** 2) for s in range(8)]
    assert np.mean(samples) == pytest.approx(w.std**2, rel=5 * rel / np.sqrt(8))
    assert np.sum(vk) == pytest.approx(w.std**2, rel=1e-12)


@pytest.mark.parametrize("direction", [0.0, 2.0])
def test_waves_travel_downwind(direction):
    w = jc.Ocean(size=10.0, resolution=64, wind_direction=direction)
    kx, ky = np.asarray(w.kx), np.asarray(w.ky)
    down = kx * np.cos(direction) + ky * np.sin(direction)
    energy = np.asarray(w.amplitude_re) ** 2 + np.asarray(w.amplitude_im) ** 2
    assert np.all(energy[down <= 1e-12 * np.hypot(kx, ky).max()] == 0)
    assert np.count_nonzero(energy) > 1000
    # cos^2 spreading: the energy-weighted mean of cos(theta - theta_w) is (2/pi) * 4/3 = 8 / (3 pi)
    cos = down / np.where(energy > 0, np.hypot(kx, ky), 1.0)
    assert np.sum(energy * cos) / np.sum(energy) == pytest.approx(8 / (3 * np.pi), abs=0.03)
    # and the crests move downwind: the heights' phases advance along the wind
    om = np.asarray(w.omega)
    assert np.all(om[energy > 0] > 0)


def test_jonswap_peaks_at_omega_p():
    u, fetch = 5.0, 100e3
    w = jc.Ocean(size=400.0, resolution=128, wind_speed=u, spectrum="jonswap", cutoff=0.0, fetch=fetch, period=None)
    wp = 22 * (G * G / (u * fetch)) ** (1 / 3)
    assert w.peak_frequency == pytest.approx(wp, rel=1e-12)
    alpha = 0.076 * (u * u / (fetch * G)) ** 0.22

    def s_of_omega(om):  # written out here
        s = np.where(om <= wp, 0.07, 0.09)
        r = np.exp(-((om - wp) ** 2) / (2 * s * s * wp * wp))
        return alpha * G**2 * om**-5 * np.exp(-1.25 * (wp / om) ** 4) * 3.3**r

    # F(k) = S(omega(k)) d omega/dk D(theta) / k: against a finite-difference d omega / dk
    k = np.geomspace(0.05, 5.0, 50)
    dwdk = (_omega(k * (1 + 1e-6)) - _omega(k * (1 - 1e-6))) / (2e-6 * k)
    want = s_of_omega(_omega(k)) * dwdk * (2 / np.pi) / k  # downwind: D(0) = 2 / pi
    np.testing.assert_allclose(w.density(k, 0.0 * k), want, rtol=1e-6)
    np.testing.assert_allclose(w.omnidirectional(k), s_of_omega(_omega(k)) * dwdk, rtol=1e-6)
    # the discrete sea: each mode's expected variance F dk^2, binned by its frequency, peaks in
    # the bin of omega_p (bins 0.1 omega_p wide)
    kx, ky = np.asarray(w.kx), np.asarray(w.ky)
    var = w.density(kx, ky) * (2 * np.pi / 400.0) ** 2
    om = np.asarray(w.omega)
    edges = wp * np.arange(0.3, 3.0, 0.1)
    per_bin = np.histogram(om.ravel(), edges, weights=var.ravel())[0]
    centre = 0.5 * (edges[1:] + edges[:-1])
    assert abs(centre[np.argmax(per_bin)] - wp) <= 0.1 * wp
    assert 0.1 < w.std < 1.0  # a 5 m/s sea over 100 km: about 0.2 m


def test_renders_and_caustic_frames_equal_one_render_per_frame():
    w = jc.Ocean(size=10.0, resolution=32, period=2.0)
    floor = jc.Floor(4.0, 32)
    e = np.asarray(jc.render(w.at(0.3), jc.Sun(), jc.Water(), floor).irradiance)
    assert e.shape == (32, 32) and np.all(np.isfinite(e))
    assert e.mean() == pytest.approx(1.0, rel=1e-9)  # periodic: energy conserved
    times = np.array([0.0, 0.5, 2.0])
    maps = jc.caustic_frames(w, times, depth=4.0, resolution=32, batch=2)
    ref = np.stack([np.asarray(jc.render(w.at(t), jc.Sun(), jc.Water(), floor).irradiance) for t in times])
    np.testing.assert_allclose(maps, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(maps[2], maps[0], rtol=0, atol=1e-12)  # t = period is t = 0


def test_float32_without_x64():
    with jax.enable_x64(False):
        w = jc.Ocean(size=10.0, resolution=16)
        assert w.amplitude_re.dtype == jnp.float32 and w.at(0.5).heights.dtype == jnp.float32


@pytest.mark.parametrize("kwargs,match", [
    (dict(size=-1.0), "size"),
    (dict(size=float("nan")), "size"),
    (dict(resolution=7), "resolution"),
    (dict(resolution=2), "resolution"),
    (dict(resolution=16.0), "resolution"),
    (dict(wind_speed=0.0), "wind_speed"),
    (dict(wind_speed=-3.0), "wind_speed"),
    (dict(wind_direction=float("inf")), "wind_direction"),
    (dict(spectrum="pierson"), "spectrum"),
    (dict(period=0.0), "period"),
    (dict(period=float("inf")), "period"),
    (dict(seed=-1), "seed"),
    (dict(seed=1.5), "seed"),
    (dict(water_depth=0.0), "water_depth"),
    (dict(cutoff=-0.1), "cutoff"),
    (dict(fetch=0.0), "fetch"),
    (dict(surface_tension="yes"), "surface_tension"),
])
def test_bad_input_names_the_argument(kwargs, match):
    kw = dict(size=10.0, resolution=16)
    kw.update(kwargs)
    with pytest.raises(ValueError, match=match):
        jc.Ocean(**kw)
