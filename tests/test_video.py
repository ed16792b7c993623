"""Video inversion (``inverse.fit_video``): the wave model, its projection, the water depth from
the waves' speeds, and the fit against frame-by-frame ``fit_heights`` on noisy frames."""

import jax.numpy as jnp
import numpy as np
import pytest

import inverse
import jaxcaustics as jc
from inverse import _video


def test_wave_model_is_the_sine_series():
    # A sin(k.x + phase - w t) = Re(A e^{i(phase - pi/2)} e^{i(k.x - w t)}), sampled on the grid
    n, size = 16, 0.8
    two_pi = 2 * np.pi / size
    kx, ky, keep = _video.mode_grid(n, size)
    waves = [(0.003, 3, -2, 0.4), (0.001, -1, 5, 2.0), (0.002, 0, 1, -1.0)]
    s = jc.SineSeries(*(jnp.asarray(v, float) for v in zip(*[(a, two_pi * i, two_pi * j, p) for a, i, j, p in waves])),
                      size=size, resolution=n, water_depth=0.2)
    amps = np.zeros((n, n), complex)
    for a, i, j, p in waves:
        amps[j % n, i % n] += a * np.exp(1j * (p - np.pi / 2))
    omega = np.asarray(jc.dispersion(np.hypot(kx, ky), 0.2))
    times = np.array([0.0, 0.13, 0.7])
    got = _video.frame_heights(amps, omega, times)
    ref = np.stack([np.asarray(s.at(t).sample(n)) for t in times])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)
    # the projection recovers the amplitudes exactly from frames that separate the two directions
    rng = np.random.default_rng(0)
    a = (rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))) * keep
    times = np.arange(6) / 24.0
    back, rms = _video.project_on_modes(_video.frame_heights(a, omega, times), times, omega, keep, ridge=0.0)
    np.testing.assert_allclose(back, a, rtol=0, atol=1e-9)
    assert rms < 1e-12


def test_water_depth_from_the_speed_of_the_waves():
    _, times, heights, _ = _video.video_case(32, 12, seed=1, depth=0.25, oversample=1)
    h, scan = inverse.fit_water_depth(heights, times, size=1.0)
    assert abs(h / 0.25 - 1) < 1e-3, h
    assert min(r for _, r in scan) < 1e-3 * max(r for _, r in scan)
    # waves in deep water: deep water explains them (as well as any depth)
    deep = jc.SineSeries(jnp.array([0.002]), jnp.array([4 * np.pi]), jnp.array([2 * np.pi]), jnp.array([0.3]), size=1.0,
                         resolution=32)
    hd = np.stack([np.asarray(deep.at(t).sample(32)) for t in times])
    assert inverse.fit_water_depth(hd, times, size=1.0)[0] >= 2.0


@pytest.fixture(scope="module")
def noisy_case():
    noise = 0.02
    obs, times, truth, _ = _video.video_case(32, 12, seed=2, depth=0.3, contrast=0.2, noise=noise)
    return obs, times, truth, noise


def _err(h, truth):
    return float(np.linalg.norm(h - truth) / np.linalg.norm(truth))


def test_video_fit_beats_frame_by_frame_on_noisy_frames(noisy_case):
    obs, times, truth, noise = noisy_case
    r = inverse.fit_video(obs, times, size=1.0, depth=0.3, noise=noise)
    assert r.converged, r.message
    assert r.heights.shape == truth.shape and r.rendered.shape == obs.shape and r.amplitudes.shape == (32, 32)
    frames = np.stack([inverse.fit_heights(o, size=1.0, depth=0.3, noise=noise).heights for o in obs])
    e_video, e_frames = _err(r.heights, truth), _err(frames, truth)
    assert e_video < 0.5 * e_frames, (e_video, e_frames)
    assert np.isfinite(r.misfit) and r.misfit <= 2 * noise
    # the fitted heights are the wave model's at the frames' times, with the floor's depth as the
    # water depth of the dispersion relation by default
    np.testing.assert_allclose(r.heights, _video.frame_heights(r.amplitudes, r.omega, times), atol=1e-12)
    kx, ky, _ = _video.mode_grid(32, 1.0)
    np.testing.assert_allclose(r.omega, np.asarray(jc.dispersion(np.hypot(kx, ky), 0.3)), rtol=1e-12)
    assert r.water_depth == 0.3


def test_video_fit_finds_the_water_depth(noisy_case):
    obs, times, truth, noise = noisy_case
    r = inverse.fit_video(obs, times, size=1.0, depth=0.3, noise=noise, water_depth="fit", levels=1, max_steps=3)
    assert abs(r.water_depth / 0.3 - 1) < 0.05, r.water_depth
    assert r.depth_scan and all(h > 0 for h, _ in r.depth_scan)


@pytest.mark.parametrize("kwargs,match", [
    (dict(frames=np.ones((8, 8))), "frames must be"),
    (dict(times=np.arange(3.0)), "times must be"),
    (dict(times=np.zeros(2)), "times must be"),
    (dict(water_depth="deep"), "water_depth"),
    (dict(water_depth=-1.0), "water_depth"),
    (dict(size=0.0), "size"),
    (dict(grid=12), "grid"),
    (dict(memory_budget="1K"), "memory_budget"),
])
def test_fit_video_bad_input(kwargs, match):
    args = dict(frames=np.ones((2, 16, 16)) + np.arange(16) * 0.01, times=np.array([0.0, 0.1]), size=1.0, depth=0.3)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        inverse.fit_video(args.pop("frames"), args.pop("times"), **args)
