"""Water in motion: the dispersion relation against its closed forms, Max's sum of sines against
travelling waves, exact loops, and the batched, device-sharded frame renderer against one
render per frame."""

import math
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics._waves import DENSITY, GRAVITY, SURFACE_TENSION


def test_dispersion_closed_forms():
    k = np.geomspace(1e-3, 1e4, 400)
    # deep water, gravity only: omega^2 = g k exactly
    np.testing.assert_allclose(np.asarray(jc.dispersion(k, surface_tension=False)) ** 2, GRAVITY * k, rtol=1e-12)
    # finite depth against the formula written out here
    H = 0.7
    ref = np.sqrt((GRAVITY * k + SURFACE_TENSION / DENSITY * k**3) * np.tanh(k * H))
    np.testing.assert_allclose(np.asarray(jc.dispersion(k, water_depth=H)), ref, rtol=1e-12)
    # shallow water: omega -> k sqrt(g H), relative error (k H)^2 / 6 to first order
    ks = np.array([1e-3, 1e-2])
    w = np.asarray(jc.dispersion(ks, water_depth=0.5, surface_tension=False))
    np.testing.assert_allclose(w / (ks * np.sqrt(GRAVITY * 0.5)), 1 - (ks * 0.5) ** 2 / 6, rtol=1e-8)
    # gravity-capillary: the phase speed's minimum (4 g sigma / rho)^(1/4) at k = sqrt(rho g / sigma)
    kk = np.linspace(300, 440, 20001)
    c = np.asarray(jc.dispersion(kk)) / kk
    assert c.min() == pytest.approx((4 * GRAVITY * SURFACE_TENSION / DENSITY) ** 0.25, rel=1e-9)
    assert kk[np.argmin(c)] == pytest.approx(np.sqrt(DENSITY * GRAVITY / SURFACE_TENSION), rel=1e-4)


def test_dispersion_group_velocity_and_gradient_at_zero():
    # deep gravity waves: group velocity d omega / dk = half the phase speed
    for k in (0.5, 6.0, 40.0):
        cg = jax.grad(lambda q: jc.dispersion(q, surface_tension=False))(jnp.asarray(k))
        assert float(cg) == pytest.approx(0.5 * math.sqrt(GRAVITY / k), rel=1e-12)
    # capillary waves (g -> 0 limit at large k): group velocity 3/2 the phase speed
    k = 1e5
    cg = float(jax.grad(lambda q: jc.dispersion(q))(jnp.asarray(k)))
    assert cg / (float(jc.dispersion(k)) / k) == pytest.approx(1.5, rel=1e-3)
    # finite gradient at k = 0 (no NaN), finite-depth gravity waves: sqrt(g H)
    assert float(jax.grad(lambda q: jc.dispersion(q))(jnp.asarray(0.0))) == 0.0
    g0 = float(jax.grad(lambda q: jc.dispersion(q, water_depth=2.0, surface_tension=False))(jnp.asarray(1e-6)))
    assert g0 == pytest.approx(math.sqrt(GRAVITY * 2.0), rel=1e-6)


@pytest.mark.parametrize("kwargs,match", [
    (dict(k=-1.0), "k must be finite"),
    (dict(k=np.nan), "k must be finite"),
    (dict(k=1.0, water_depth=0.0), "water_depth"),
    (dict(k=1.0, water_depth=-2.0), "water_depth"),
    (dict(k=1.0, water_depth="deep"), "water_depth"),
])
def test_dispersion_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jc.dispersion(**kwargs)


def _series(**kw):
    two_pi = 2 * np.pi
    return jc.SineSeries(jnp.array([0.004, 0.002]), jnp.array([3 * two_pi, -2 * two_pi]), jnp.array([two_pi, 5 * two_pi]),
                         jnp.array([0.3, 1.1]), size=1.0, resolution=32, **kw)


def test_sine_series_waves_travel_at_their_phase_speed():
    w = _series()
    t = 0.37
    omega = np.asarray(w.omega)
    k = np.hypot(np.asarray(w.kx), np.asarray(w.ky))
    np.testing.assert_allclose(omega, np.asarray(jc.dispersion(k)), rtol=1e-12)
    x, y = np.meshgrid(np.linspace(-0.5, 0.5, 9), np.linspace(-0.5, 0.5, 9))
    got = np.asarray(w.at(t).evaluate(jnp.asarray(x), jnp.asarray(y))[0])
    # each wave is its t = 0 profile moved by c t along its own direction
    ref = 0.0
    for a, kx, ky, ph, om, kk in zip(np.asarray(w.amplitude), np.asarray(w.kx), np.asarray(w.ky), np.asarray(w.phase), omega, k):
        c = om / kk
        xs, ys = x - c * t * kx / kk, y - c * t * ky / kk
        ref = ref + a * np.sin(kx * xs + ky * ys + ph)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)


@pytest.mark.parametrize("size,water_depth,mx,regime", [
    (1.0, np.inf, 4, "deep"),        # gravity waves, k = 25 rad/m: c^2 = g/k (capillary term 0.7 %)
    (4.0, 0.01, 1, "shallow"),       # k H = 0.016: c^2 = g H
    (0.002, np.inf, 1, "capillary"),  # k = 3142 rad/m: c^2 = sigma k / rho (gravity term 1.4 %)
])
def test_phase_speed_measured_from_the_heights(size, water_depth, mx, regime):
    # one wave along x; its speed measured from where the sampled heights' crest moves (phase of
    # the FFT mode) between two times, against the closed forms of each regime
    g, sigma, rho = 9.81, 0.0728, 998.0
    k = 2 * np.pi * mx / size
    w = jc.SineSeries(jnp.array([1e-4 * size]), jnp.array([k]), jnp.array([0.0]), jnp.array([0.2]), size=size,
                      resolution=16, water_depth=water_depth)
    exact = {"deep": np.sqrt(g / k + sigma * k / rho),
             "shallow": np.sqrt((g / k + sigma * k / rho) * np.tanh(k * water_depth)),
             "capillary": np.sqrt(g / k + sigma * k / rho)}[regime]
    limit = {"deep": np.sqrt(g / k), "shallow": np.sqrt(g * water_depth), "capillary": np.sqrt(sigma * k / rho)}[regime]
    period = 2 * np.pi / (k * exact)
    dt = 0.1 * period  # a shift of a tenth of a wavelength: no 2 pi ambiguity
    f0, f1 = (np.fft.fft(np.asarray(w.at(t).sample(16)).mean(axis=0))[mx] for t in (0.0, dt))
    shift = -np.angle(f1 / f0) / k  # metres travelled along +x
    speed = shift / dt
    np.testing.assert_allclose(speed, exact, rtol=1e-9)
    tol = {"deep": 0.01, "shallow": 1e-4, "capillary": 0.01}[regime]
    assert abs(speed / limit - 1) < tol and speed > 0


def test_sine_series_loops_exactly_with_a_period():
    w = _series(period=2.0)
    step = 2 * np.pi / 2.0
    n = np.asarray(w.omega) / step
    np.testing.assert_allclose(n, np.round(n), atol=1e-12)
    assert np.all(n >= 1)
    h0, h1 = (np.asarray(w.at(t).sample(32)) for t in (0.3, 2.3))
    np.testing.assert_allclose(h1, h0, rtol=0, atol=1e-14)
    # without a period the same waves do not repeat after 2 s
    w = _series()
    assert np.max(np.abs(np.asarray(w.at(2.3).sample(32)) - np.asarray(w.at(0.3).sample(32)))) > 1e-4


@pytest.mark.parametrize("kwargs,match", [
    (dict(water_depth=0.0), "water_depth"),
    (dict(period=-1.0), "period"),
    (dict(period=float("inf")), "period"),
])
def test_sine_series_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        _series(**kwargs)
    with pytest.raises(ValueError, match="multiples of 2\\*pi/size"):
        jc.SineSeries(jnp.array([0.01]), jnp.array([1.0]), jnp.array([0.0]), jnp.array([0.0]), size=1.0)


def _frames_reference(w, times, depth, m):
    return np.stack([np.asarray(jc.render(w.at(t), jc.Sun(), jc.Water(), jc.Floor(depth, m)).irradiance) for t in times])


def test_caustic_frames_equal_one_render_per_frame():
    w = _series(period=2.0)
    times = np.array([0.0, 0.25, 0.9, 2.0, 1.3])  # five frames in calls of two: the last padded
    calls = []
    got = jc.caustic_frames(w, times, depth=0.4, resolution=32, batch=2, progress=lambda d, n: calls.append((d, n)))
    ref = _frames_reference(w, times, 0.4, 32)
    assert got.shape == (5, 32, 32)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got[3], got[0], rtol=0, atol=1e-12)  # t = period is t = 0
    assert calls == [(2, 5), (4, 5), (5, 5)]
    with pytest.raises(ValueError, match="times must be"):
        jc.caustic_frames(w, np.zeros((2, 2)), depth=0.4, resolution=32)
    with pytest.raises(ValueError, match="memory_budget"):
        jc.caustic_frames(w, times, depth=0.4, resolution=32, memory_budget="1K")


def test_caustic_frames_sharded_over_four_devices_equal_one_device():
    # four CPU devices (XLA's host-platform device count) in a fresh process: each renders its
    # share of the frames; the result equals a render per frame in the same process
    code = textwrap.dedent("""
        import jax, numpy as np
        jax.config.update("jax_enable_x64", True)
        import jax.numpy as jnp, jaxcaustics as jc
        assert len(jax.devices()) == 4, jax.devices()
        two_pi = 2 * np.pi
        w = jc.SineSeries(jnp.array([0.004, 0.002]), jnp.array([3 * two_pi, -2 * two_pi]),
                          jnp.array([two_pi, 5 * two_pi]), jnp.array([0.3, 1.1]), size=1.0, resolution=16)
        times = np.linspace(0.0, 1.0, 6)
        got = jc.caustic_frames(w, times, depth=0.4, resolution=16, batch=1)
        ref = np.stack([np.asarray(jc.render(w.at(t), jc.Sun(), jc.Water(), jc.Floor(0.4, 16)).irradiance) for t in times])
        print("MAXDIFF", float(np.max(np.abs(got - ref))), got.shape)
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAXCAUSTICS_NO_CACHE="1")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    line = [ln for ln in done.stdout.splitlines() if ln.startswith("MAXDIFF")][0]
    assert float(line.split()[1]) <= 1e-12 and "(6, 16, 16)" in line
