"""inverse: heights from caustic images — baseline, objective, gradients, recovery, failures, input.

Observations are rendered from analytic SineWaves on a mesh 8x finer than the fitted grid, so
no fit is judged on its own discretisation. Every fit here shares one 32^2 configuration (one
compiled solver step for the whole module).
"""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import inverse as inv
import jaxcaustics as jc
from inverse._linear import discrepancy_weight, forward_symbol, smoothness_symbol, solve_linear
from inverse._objective import misfit as data_misfit
from inverse._regimes import REGIMES, case, first_focus_depth
from tests.helpers import fd_directional

N = 32
MESH = 256


@pytest.fixture(scope="module")
def cases():
    return {r: case(r, 0, n=N, mesh=MESH, kmax=3) for r in REGIMES}  # wave numbers <= 3: resolved by 32^2


# A 32^2 grid rendered to a 32^2 map cannot match the 256^2-mesh observations better than
# ~0.1-0.3 % RMS (its own discretisation), so the tests stop there instead of at the default 0.02 %.
FIT = {"size": 1.0, "mtol": 3e-3, "max_steps": 25}


@pytest.fixture(scope="module")
def fits(cases):
    return {r: inv.fit_heights(img, depth=depth, **FIT) for r, (_, depth, img, _) in cases.items()}


# --- linear baseline --------------------------------------------------------------------------


def test_linear_heights_inverts_the_linear_model_exactly():
    # a field, its linear-model image (pixel-averaged, exact in Fourier), back to the field
    rng = np.random.default_rng(0)
    n, size, depth, ior = 64, 2.0, 0.7, 1.333
    spec = np.fft.fft2(rng.standard_normal((n, n))) * (np.hypot(*np.meshgrid(np.fft.fftfreq(n), np.fft.fftfreq(n))) < 0.1)
    h = np.fft.ifft2(spec).real * 1e-4
    contrast = np.fft.ifft2(forward_symbol(n, size, depth, ior) * np.fft.fft2(h)).real
    hl = inv.linear_heights(3.0 * (1 + contrast), size=size, depth=depth, ior=ior)
    assert inv.relative_rmse(hl, h) < 1e-10


def test_linear_heights_on_weak_sine_agrees_with_render():
    # one sine, floor at 5 % of its focal depth: I/I0 - 1 = -D lap h up to O(contrast^2)
    size, a, k = 1.0, 2e-4, 2 * np.pi * 3
    waves = jc.SineWaves(jnp.array([a]), jnp.array([k]), jnp.array([0.0]), jnp.array([0.3]), size=size, resolution=256)
    depth = 0.05 * first_focus_depth(waves)
    img = np.asarray(jc.render(waves, jc.Sun(), jc.Water(), jc.Floor(depth, 64)).irradiance)
    hl = inv.linear_heights(img, size=size, depth=depth)
    assert inv.relative_rmse(hl, np.asarray(waves.sample(64))) < 0.06  # contrast 0.05: second-order error


def test_discrepancy_weight_meets_the_noise_level():
    n, size, depth, ior = 64, 1.0, 0.5, 1.333
    t = np.arange(n) / n
    h = 3e-4 * np.sin(2 * np.pi * 2 * t)[None, :] * np.cos(2 * np.pi * 3 * t)[:, None]
    clean = 1 + np.fft.ifft2(forward_symbol(n, size, depth, ior) * np.fft.fft2(h)).real
    noisy = clean + 0.03 * np.random.default_rng(1).standard_normal((n, n))
    lam = discrepancy_weight(noisy, 0.03, size=size, depth=depth, ior=ior)
    hl = solve_linear(noisy, size=size, depth=depth, ior=ior, weight=lam)
    fit = 1 + np.fft.ifft2(forward_symbol(n, size, depth, ior) * np.fft.fft2(hl)).real
    c = noisy / noisy.mean()
    assert np.sqrt(np.mean((fit - c) ** 2)) == pytest.approx(0.03, rel=1e-3)
    assert 1e-8 < lam < 1e4
    # the prior symbol is that of smoothness() on a Fourier mode
    mode = np.cos(2 * np.pi * (2 * t[None, :] + 5 * t[:, None]))
    r = np.asarray(inv.smoothness(jnp.asarray(mode), size, depth, ior))
    p2 = smoothness_symbol(n, size, depth, ior)[5, 2]
    assert np.sum(r**2) == pytest.approx(p2 * np.sum(mode**2), rel=1e-10)


# --- parameterisations ------------------------------------------------------------------------


def test_parameterisations_round_trip_and_fix_the_mean():
    n = 32
    t = np.arange(n) / n
    x, y = np.meshgrid(t, t)
    h = 0.3 * np.cos(2 * np.pi * (3 * x + 2 * y) + 0.4) + 0.2 * np.sin(2 * np.pi * -2 * y + 1.0) + 0.1 * np.cos(2 * np.pi * x)
    for p in (inv.Grid(n, 2.0), inv.PoissonGrid(n, 2.0), inv.Upsampled(16, n, 2.0), inv.Fourier(n, 5, 2.0)):
        back = np.asarray(p.heights(p.to_params(jnp.asarray(h))))
        assert np.max(np.abs(back - h)) < 1e-12, type(p).__name__
        assert abs(float(jnp.mean(p.heights(p.to_params(jnp.asarray(h + 5.0)))))) < 1e-12
    with pytest.raises(ValueError, match="kmax"):
        inv.Fourier(n, 16, 1.0)
    with pytest.raises(ValueError, match="multiple"):
        inv.Upsampled(12, n, 1.0)


# --- forward map and objective: derivatives ----------------------------------------------------


def _problem(img, depth, offset=False, mask=None, blur=None):
    n = img.shape[0]
    scene = inv.Scene(1.0, depth, n)
    param = inv.PoissonGrid(n, jnp.asarray((1.0 / n) ** 2 / (depth * (1 - 1 / 1.333))))
    return inv.Problem(
        jnp.asarray(img / img.mean()),
        None if mask is None else jnp.asarray(mask),
        None if blur is None else jnp.asarray(blur),
        jnp.asarray(1e-3),
        None,
        scene,
        param,
        jnp.asarray(offset),
    )


def test_forward_map_jvp_and_vjp_match_finite_differences(cases, getkey):
    # forward mode (the double-VJP rule) against central differences; reverse mode against it
    _, depth, _, h = cases["moderate"]
    scene = inv.Scene(1.0, depth, N)
    f = jax.jit(lambda x: inv.forward_map(x, scene))
    both = jax.jit(lambda x, v, u: (jax.jvp(f, (x,), (v,))[1], jax.vjp(f, x)[1](u)[0]))
    x = jnp.asarray(h)
    v = 1e-3 * jnp.max(jnp.abs(x)) * jax.random.normal(getkey(), x.shape)
    u = jax.random.normal(getkey(), (N, N))
    jv, jtu = both(x, v, u)
    fd = fd_directional(f, x, v, eps=1e-4)
    assert float(jnp.linalg.norm(jv - fd) / jnp.linalg.norm(fd)) < 1e-6
    assert float(jnp.vdot(u, jv)) == pytest.approx(float(jnp.vdot(jtu, v)), rel=1e-10)


@pytest.mark.parametrize("offset", [False, True])
def test_objective_gradient_matches_finite_differences(cases, getkey, offset):
    _, depth, img, h = cases["strong"]
    mask = np.ones_like(img)
    mask[:5, :7] = 0.0
    problem = _problem(img, depth, offset=offset, mask=mask, blur=inv.blur_matrix(N, 0.7))
    y = problem.param.to_params(jnp.asarray(0.8 * h))
    f = jax.jit(lambda y: inv.loss(y, problem))
    g = jax.jit(jax.grad(f))(y)
    for _ in range(2):
        v = jax.random.normal(getkey(), y.shape)
        assert float(jnp.vdot(g, v)) == pytest.approx(float(fd_directional(f, y, v, eps=1e-5)), rel=1e-6)


# --- gain and offset --------------------------------------------------------------------------


def test_projected_residual_is_invariant_to_gain_and_offset(cases):
    _, depth, img, h = cases["moderate"]
    problem = _problem(img, depth, offset=True)
    y = problem.param.to_params(jnp.asarray(0.9 * h))
    r = problem.render(y)
    for offset in (False, True):
        base = inv.projected_residual(r, jnp.asarray(img), offset=offset)
        scaled = inv.projected_residual(r, jnp.asarray(4.5 * img), offset=offset)
        assert np.allclose(np.asarray(scaled), 4.5 * np.asarray(base), rtol=0, atol=1e-12)
    shifted = inv.projected_residual(r, jnp.asarray(img + 0.7), offset=True)
    assert np.allclose(np.asarray(shifted), np.asarray(inv.projected_residual(r, jnp.asarray(img), offset=True)), atol=1e-12)
    g, c = inv.gain_offset(r, 2.0 * r + 0.25, offset=jnp.asarray(True))
    assert (float(g), float(c)) == pytest.approx((2.0, 0.25), abs=1e-12)


def test_weak_regime_offset_trades_with_amplitude(cases):
    # I ≈ g (1 - D lap h) + c: with the offset free, half the amplitude (g -> 2g, c -> -g) fits
    # a weak image (floor at 5 % of the first focus) almost as well as the truth; with the
    # offset fixed (energy conservation) it does not; near focus (strong regime) the nonlinear
    # content separates them even with the offset free.
    waves, _, _, h = cases["weak"]
    depth = 0.05 * first_focus_depth(waves)
    weak = np.asarray(jc.render(waves, jc.Sun(), jc.Water(), jc.Floor(depth, N)).irradiance)

    def misfit(img, depth, heights, offset):  # RMS of the data residual alone (no prior)
        problem = _problem(img, depth, offset=offset)
        return float(data_misfit(problem.param.to_params(jnp.asarray(heights)), problem))

    # measured RMS data misfits (32^2, mesh 256): offset free 3.3e-4 -> 6.1e-4 (both far below any
    # camera noise), offset fixed 6.2e-4 -> 1.2e-2, strong regime offset free 0.066 -> 0.52
    assert misfit(weak, depth, 0.5 * h, True) < 1e-3  # the trade-off: half the amplitude fits too
    assert misfit(weak, depth, 0.5 * h, False) > 10 * misfit(weak, depth, h, False)  # gain fixed by energy
    _, sdepth, strong, sh = cases["strong"]
    assert misfit(strong, sdepth, 0.5 * sh, True) > 5 * misfit(strong, sdepth, sh, True)


def test_fit_is_invariant_to_image_gain(cases, fits):
    _, depth, img, _ = cases["moderate"]
    r = inv.fit_heights(7.25 * img, depth=depth, **FIT)
    assert inv.relative_rmse(r.heights, fits["moderate"].heights) < 1e-3
    assert r.gain == pytest.approx(7.25 * fits["moderate"].gain, rel=1e-3)


def test_fit_with_offset_lands_on_the_offset_amplitude_trade_off(cases):
    # I ~ g (1 - D lap h) + c: an offset c' < c is compensated by the gain g = mean - c' and
    # heights h / g. Even with folds on the floor (strong regime) a 32^2 fit pins the offset
    # only weakly (measured: 0.24 of the mean for a true 0.4, heights 13 % off), but the answer
    # is the truth rescaled along that line, which this checks.
    _, depth, img, h = cases["strong"]
    m = img.mean()
    r = inv.fit_heights(img + 0.4 * m, depth=depth, offset=True, **FIT)
    g = (1.4 * m - r.offset) / m
    print("offset", r.offset / m, "heights", inv.relative_rmse(r.heights, h), "rescaled", inv.relative_rmse(g * r.heights, h), r.message)
    assert r.converged, r.message
    assert 0.0 < r.offset < 0.5 * m
    assert inv.relative_rmse(g * r.heights, h) < 0.05  # measured 3.5 % (no-offset fit: 2.3 %)


# --- recovery per regime ------------------------------------------------------------------------


# measured (32^2, kmax 3): linear 3.9 / 10.2 / 18.6 %, fit 2.6 / 2.4 / 2.3 % (the 32^2 model's
# own discretisation against the 256^2-mesh observations; at 128^2 the bench gets 0.9 / 0.8 %)
@pytest.mark.parametrize("regime, linear_max, fit_max, gain", [("weak", 0.05, 0.035, 0.8), ("moderate", 0.13, 0.035, 0.3), ("strong", 0.25, 0.035, 0.2)])
def test_recovery_per_regime(cases, fits, regime, linear_max, fit_max, gain):
    _, depth, img, h = cases[regime]
    r = fits[regime]
    lin = inv.relative_rmse(inv.linear_heights(img, size=1.0, depth=depth), h)
    err = inv.relative_rmse(r.heights, h)
    print(regime, "linear", lin, "fit", err, r.misfit, r.steps, r.message)
    assert err < fit_max and err < gain * lin
    assert lin < linear_max
    assert r.converged, r.message
    assert r.heights.shape == (N, N) and abs(r.heights.mean()) < 1e-6 * np.abs(r.heights).max()
    assert r.rendered.shape == img.shape and inv.image_metrics(img, r.rendered)["ssim"] > 0.99
    assert r.history and {"level", "step", "loss", "misfit"} <= set(r.history[0])
    assert r.history[-1]["loss"] <= r.history[0]["loss"]


def test_each_level_starts_from_the_previous_levels_heights(cases, monkeypatch):
    # the unknowns' modes outside a level's band are invisible there; they must not carry the
    # initial guess into the next level (that made the moderate 128^2 fit 1.5 % instead of 0.8 %)
    import inverse._fit as fit

    calls, real = [], fit._run_level

    def spy(method, problem, y0, **kw):
        out = real(method, problem, y0, **kw)
        calls.append((np.asarray(problem.heights(y0)), np.asarray(problem.heights(out[0]))))
        return out

    monkeypatch.setattr(fit, "_run_level", spy)
    _, depth, img, _ = cases["moderate"]
    r = inv.fit_heights(img, depth=depth, **(FIT | {"max_steps": 3}))
    assert len(calls) >= 2
    scale = np.abs(r.heights).max()
    for (_, end), (start, _) in itertools.pairwise(calls):
        np.testing.assert_allclose(start, end, rtol=0, atol=1e-5 * scale)
    np.testing.assert_allclose(r.heights, calls[-1][1], rtol=0, atol=1e-5 * scale)


def test_impossible_target_fails_gracefully(cases):
    # Black-and-white squares: the floor map of a smooth surface has degree one, so every
    # floor point receives some light and no square can be dark. (A grey board, 1 to 1.8, is
    # reachable by focusing: the fit gets it within 1.7 %.)
    _, depth, _, _ = cases["moderate"]
    i = np.arange(N)
    board = 2.0 * (((i[:, None] // 2) + (i[None, :] // 2)) % 2)  # measured misfit 39 %
    r = inv.fit_heights(board, depth=depth, **FIT)
    print("board", r.misfit, r.message)
    assert not r.converged
    assert "not converged" in r.message
    assert np.all(np.isfinite(r.heights)) and np.all(np.isfinite(r.rendered))


# --- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "image, kwargs, match",
    [
        (np.ones((32, 16)), {}, "square"),
        (np.ones((8, 8)), {}, "at least 16"),
        (np.full((32, 32), np.nan), {}, "NaN"),
        (np.zeros((32, 32)), {}, "all zero"),
        (np.ones((32, 32)), {"size": 0.0}, "size"),
        (np.ones((32, 32)), {"depth": -1.0}, "depth"),
        (np.ones((32, 32)), {"grid": 12}, "divide"),
        (np.ones((32, 32)), {"method": "adam"}, "method"),
        (np.ones((32, 32)), {"oversample": 0}, "oversample"),
    ],
)
def test_fit_heights_rejects_bad_input(image, kwargs, match):
    args = {"size": 1.0, "depth": 0.5} | kwargs
    with pytest.raises(ValueError, match=match):
        inv.fit_heights(image, **args)
    if not {"size", "depth", "grid", "method", "oversample"} & set(kwargs):
        with pytest.raises(ValueError, match=match):
            inv.linear_heights(image, size=1.0, depth=0.5)


def test_load_observation_rejects_unreadable_files(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(ValueError, match="not a readable"):
        inv.load_observation(bad)
    with pytest.raises(ValueError, match="does not exist"):
        inv.load_observation(tmp_path / "missing.png")
    np.save(tmp_path / "zero.npy", np.zeros((32, 32)))
    with pytest.raises(ValueError, match="all zero"):
        inv.load_observation(tmp_path / "zero.npy")
