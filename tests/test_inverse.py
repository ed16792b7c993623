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
    camera = inv.Camera(None if blur is None else jnp.asarray(blur), None if mask is None else jnp.asarray(mask), jnp.asarray(offset))
    return inv.Problem(jnp.asarray(img / img.mean()), scene, param, camera, inv.Prior(jnp.asarray(1e-3)))


def test_forward_map_linearisation_matches_finite_differences(cases, getkey):
    # J v (the VJP of the VJP) against central differences; J^T u adjoint to it and equal to
    # jax.vjp of forward_map (the renderer's hand-written VJP)
    from inverse._forward import linearize_map

    _, depth, _, h = cases["moderate"]
    scene = inv.Scene(1.0, depth, N)
    f = jax.jit(lambda x: inv.forward_map(x, scene))

    def both(x, v, u):
        _, jv, vjp = linearize_map(x, scene)
        return jv(v), vjp(u), jax.vjp(lambda x: inv.forward_map(x, scene), x)[1](u)[0]

    x = jnp.asarray(h)
    v = 1e-3 * jnp.max(jnp.abs(x)) * jax.random.normal(getkey(), x.shape)
    u = jax.random.normal(getkey(), (N, N))
    jv, jtu, jtu_grad = jax.jit(both)(x, v, u)
    fd = fd_directional(f, x, v, eps=1e-4)
    assert float(jnp.linalg.norm(jv - fd) / jnp.linalg.norm(fd)) < 1e-6
    assert float(jnp.vdot(u, jv)) == pytest.approx(float(jnp.vdot(jtu, v)), rel=1e-10)
    np.testing.assert_allclose(np.asarray(jtu), np.asarray(jtu_grad), rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(jtu))))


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


# --- the solver (inverse._solve) -----------------------------------------------------------


@pytest.mark.parametrize("m, n, steps, damp", [(30, 20, 8, 0.0), (30, 20, 8, 0.3), (40, 10, 30, 0.0), (12, 12, 24, 0.05)])
def test_lsmr_matches_lineax_and_tracks_a_x(m, n, steps, damp):
    # the same iterates as lineax.LSMR(0, 0, steps) on a damped least-squares problem, A x
    # from its recurrences equal to A @ x, and runs of 2n steps give lstsq's answer (at n steps
    # float64 rounding leaves both solvers ~1e-6 off it, measured)
    import lineax as lx

    from inverse._solve import lsmr

    rng = np.random.default_rng(m + n)
    a = jnp.asarray(rng.standard_normal((m, n)) * np.linspace(1, 3, n))
    b = jnp.asarray(rng.standard_normal(m))
    r = np.sqrt(damp)
    op = lx.FunctionLinearOperator(lambda x: (a @ x, r * x), jax.ShapeDtypeStruct((n,), a.dtype))
    ref = lx.linear_solve(op, (b, jnp.zeros(n)), lx.LSMR(rtol=0.0, atol=0.0, max_steps=steps, conlim=np.inf), throw=False).value
    x, ax, itn = jax.jit(lambda b: lsmr(lambda v: (a @ v, r * v), lambda u: a.T @ u[0] + r * u[1], (b, jnp.zeros(n)), jnp.zeros(n), steps))(b)
    assert int(itn) == steps
    assert float(jnp.max(jnp.abs(x - ref))) < 1e-9 * float(jnp.max(jnp.abs(ref)))
    assert float(jnp.max(jnp.abs(ax[0] - a @ x))) < 1e-12 * float(jnp.max(jnp.abs(a @ x)))
    if steps >= 2 * n:
        full = np.linalg.lstsq(np.vstack([np.asarray(a), r * np.eye(n)]), np.concatenate([np.asarray(b), np.zeros(n)]), rcond=None)[0]
        assert np.max(np.abs(np.asarray(x) - full)) < 1e-8 * np.max(np.abs(full))


def _rosenbrock(y, args):  # a chain of Rosenbrock valleys as (data, prior) residuals, with an aux
    (scale,) = args
    return (scale * (y[1:] - y[:-1] ** 2), 1 - y[:-1]), jnp.sum(y)


@pytest.mark.parametrize("damped", [True, False])
def test_solver_steps_are_optimistix_steps(damped):
    # inverse._solve.step against optimistix's LevenbergMarquardt / GaussNewton with the same
    # truncated LSMR: the same accepted points (LM rejects 5 steps here) and the same
    # termination step; measured agreement ~1e-11 in float64 after 80+ steps (per 2^i, below)
    import equinox as eqx
    import lineax as lx
    import optimistix as optx

    from inverse import _solve

    args = (jnp.asarray(10.0),)
    y0 = jnp.array([-1.2, 1.0, -1.2, 1.0, 0.5, -0.5, 2.0, 1.0])
    linear = lx.LSMR(rtol=0.0, atol=0.0, max_steps=6, conlim=np.inf)
    kind = optx.LevenbergMarquardt if damped else optx.GaussNewton
    solver = kind(1e-6, 1e-6, norm=optx.rms_norm, linear_solver=linear)
    f_struct, aux_struct = jax.eval_shape(_rosenbrock, y0, args)
    theirs = solver.init(_rosenbrock, y0, args, {}, f_struct, aux_struct, frozenset())
    step = eqx.filter_jit(lambda y, st: solver.step(_rosenbrock, y, args, {}, st, frozenset())[:2])
    ours = _solve.init(_rosenbrock, y0, args)
    y, rejected = y0, 0
    for k in range(150):
        y_new, theirs = step(y, theirs)
        ours, done, loss = _solve.step(_rosenbrock, ours, args, damped, 6, 1e-6, 1e-6)
        rejected += k > 0 and bool(jnp.all(y_new == y))
        y = y_new
        # Rounding differences (the two run their arithmetic in different orders) grow along
        # the chain: near the valley floor y_i ~ 1 and d y_{i+1} ~ 2 y_i d y_i, so coordinate i
        # carries ~2^i times the first one's (measured: 8.4e-12 ... 1.09e-9 at step 57 on an
        # AMD EPYC, 2^i exactly). Compared with that amplification taken out:
        assert float(jnp.max(jnp.abs(ours.y - y) / 2.0 ** jnp.arange(y.size))) < 1e-10, k
        assert bool(done) == bool(theirs.terminate), k
        assert float(loss) == pytest.approx(0.5 * sum(float(jnp.sum(r**2)) for r in _rosenbrock(ours.y, args)[0]), rel=1e-12)
        if bool(done):
            break
    assert bool(done) and k > 50
    assert rejected == (5 if damped else 0)
    assert float(ours.aux) == pytest.approx(float(jnp.sum(ours.y)), rel=1e-12)  # the aux of the accepted point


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
    # only weakly (measured: 0.36 of the mean for a true 0.4, misfit 0.54 %, 63 steps over the
    # default 3 levels, 29 on the last: more than FIT's 25; with 2 levels 0.29, 45 steps), but
    # the answer is the truth rescaled along that line, which this checks.
    # In float64: in float32 this fit's path is decided by rounding (near the folds the float32
    # J v and J^T u are 3-6 % off float64 at the second level's start, measured); with the
    # chunked long-edge rasteriser it stalled there at 4.5 % misfit, with the earlier one it
    # converged (offset 0.17-0.24, rescaled heights 3.5-4.4 %).
    _, depth, img, h = cases["strong"]
    m = img.mean()
    r = inv.fit_heights(img + 0.4 * m, depth=depth, offset=True, dtype=jnp.float64, **(FIT | {"max_steps": 40}))
    g = (1.4 * m - r.offset) / m
    print("offset", r.offset / m, "heights", inv.relative_rmse(r.heights, h), "rescaled", inv.relative_rmse(g * r.heights, h), r.message)
    assert r.converged, r.message
    assert 0.0 < r.offset < 0.5 * m
    assert inv.relative_rmse(g * r.heights, h) < 0.05  # measured 2.9 % (no-offset fit: 2.3 %)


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
    assert r.gamma == 1.0  # the default response is linear: gamma is not fitted
    assert r.heights.shape == (N, N) and abs(r.heights.mean()) < 1e-6 * np.abs(r.heights).max()
    assert r.rendered.shape == img.shape and inv.image_metrics(img, r.rendered)["ssim"] > 0.99
    assert r.history and {"level", "step", "loss", "misfit"} <= set(r.history[0])
    assert r.history[-1]["loss"] <= r.history[0]["loss"]


def test_bfgs_reaches_the_lm_heights_in_more_steps(cases, fits):
    # README (Inverse > Solver): method="bfgs" (L-BFGS on the scalar loss, rendered without
    # host callbacks like LM) needs several times LM's outer steps for the same heights.
    _, depth, img, h = cases["moderate"]
    lm = fits["moderate"]
    b = inv.fit_heights(img, depth=depth, method="bfgs", **(FIT | {"max_steps": 60}))
    e_lm, e_b = inv.relative_rmse(lm.heights, h), inv.relative_rmse(b.heights, h)
    print("bfgs", e_b, b.steps, "lm", e_lm, lm.steps)
    assert b.converged, b.message
    assert abs(e_b - e_lm) < 0.005 and b.steps >= 2 * lm.steps


def test_each_level_starts_from_the_previous_levels_heights(cases, monkeypatch):
    # the unknowns' modes outside a level's band are invisible there; they must not carry the
    # initial guess into the next level (that made the moderate 128^2 fit 1.5 % instead of 0.8 %)
    import inverse._driver as driver

    calls, real = [], driver.run_level

    def spy(method, problem, y0, **kw):
        out = real(method, problem, y0, **kw)
        calls.append((np.asarray(problem.heights(y0)), np.asarray(problem.heights(out[0]))))
        return out

    monkeypatch.setattr(driver, "run_level", spy)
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


def test_fit_refuses_a_fit_beyond_the_memory_budget(cases, monkeypatch):
    # the estimate (3x one render's, an upper bound of the compiled step's buffers: measured
    # 2.05-2.36x) is checked before anything is allocated; argument or environment variable
    from inverse._fit import fit_bytes

    _, depth, img, _ = cases["weak"]
    need = fit_bytes(N, N, 1, 4)
    assert fit_bytes(N, N, 2, 4) > need and fit_bytes(2 * N, 2 * N, 1, 4) > need and fit_bytes(N, N, 1, 8) > need
    with pytest.raises(ValueError, match="image resolution.*memory_budget="):
        inv.fit_heights(img, size=1.0, depth=depth, memory_budget=need // 2)
    monkeypatch.setenv("JAXCAUSTICS_MEMORY_BUDGET", str(need // 2))
    with pytest.raises(ValueError, match="JAXCAUSTICS_MEMORY_BUDGET"):
        inv.fit_heights(img, size=1.0, depth=depth)


def test_the_fit_step_holds_no_host_callback(cases):
    # JAX does not keep a program with a host callback (eqx.error_if) in its persistent cache:
    # the fit's step renders with checks=False (refusals as flags) and its Sun is built outside
    from inverse import _solve
    from inverse._objective import solver_residuals

    _, depth, img, _ = cases["moderate"]
    problem = _problem(img, depth)
    state = _solve.init(solver_residuals, np.zeros((N, N)), problem)
    text = _solve.step.lower(solver_residuals, state, problem, True, 2, 1e-3, 1e-6).as_text()
    assert "callback" not in text


def test_fit_refuses_starting_heights_the_model_cannot_render(cases):
    # a floor 0.1 mm down: the linear guess's troughs reach it (the renderer's refusal, raised
    # on the host from the step's flags); trial points the model refuses are rejected instead
    _, _, img, _ = cases["moderate"]
    with pytest.raises(ValueError, match="starting heights cannot be rendered: heights reach the floor"):
        inv.fit_heights(img, size=1.0, depth=1e-4, max_steps=2)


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


def test_compile_cache_helper_respects_the_users_choices(tmp_path, monkeypatch):
    import jax

    # the suite's own run-wide cache (tests/conftest.py) is configured: unset it for this test
    real_update, configured = jax.config.update, jax.config.jax_compilation_cache_dir
    real_update("jax_compilation_cache_dir", None)
    try:
        _check_cache_helper(tmp_path, monkeypatch)
    finally:
        real_update("jax_compilation_cache_dir", configured)


def _check_cache_helper(tmp_path, monkeypatch):
    import jax

    from jaxcaustics._cache import enable_compile_cache

    seen = []
    monkeypatch.setattr(jax.config, "update", lambda name, value: seen.append((name, value)))
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setenv("JAXCAUSTICS_NO_CACHE", "1")
    assert enable_compile_cache() is None and seen == []  # opted out (as this test suite is)
    monkeypatch.delenv("JAXCAUSTICS_NO_CACHE")
    where = tmp_path / "jaxcaustics" / "xla"
    assert enable_compile_cache() == str(where) and where.is_dir()
    assert seen == [("jax_compilation_cache_dir", str(where))]  # JAX's 1 s threshold already caches a solver step
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "own"))
    assert enable_compile_cache() == str(tmp_path / "own") and len(seen) == 1  # JAX reads its own variable
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR")
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "file"))  # cannot hold a folder: no cache, no error
    assert enable_compile_cache() is None and len(seen) == 1


def test_fast_program_steps_switch_to_the_full_program_where_needed():
    # The LM/GN steps start on the render program without the long-edge and degenerate paths
    # (half the step's compile time) and redo a step whose evaluation needed them with the full
    # program, restarted at the accepted point: the path is the full program's throughout.
    # Here the target is a sine of slope 0.63 over a 2 m deep floor, and the start the same
    # sine at 0.055/0.1 of its amplitude (long edges appear from 0.08/0.1 on; at 0.06 the first
    # evaluation's flag depends on the compiler's rounding, LLVM -O0 against -O2): the switch
    # happens mid-solve.
    import dataclasses

    from inverse import _solve
    from inverse._driver import lm_step
    from inverse._objective import solver_residuals

    n, depth = 16, 2.0
    x = np.arange(n) / n
    wave = np.sin(2 * np.pi * x)[None, :] * np.ones((n, 1))
    target = jc.caustic_map(jnp.asarray(0.1 * wave), size=1.0, depth=depth, resolution=n)
    base = _problem(np.asarray(target), depth)
    runs = {}
    for fast in (True, False):
        problem = dataclasses.replace(base, scene=inv.Scene(1.0, depth, n, fast_only=fast))
        state = _solve.init(solver_residuals, problem.param.to_params(jnp.asarray(0.055 * wave)), problem)
        ys, switched = [], None
        for k in range(6):
            problem, state, _, _ = lm_step(problem, state, True, 8, 1e-9, 1e-12)
            ys.append((np.asarray(state.y), np.asarray(state.y_eval)))
            if fast and switched is None and not problem.scene.fast_only:
                switched = k
        runs[fast] = ys
        if fast:
            assert switched is not None and switched > 0, "the solve never needed the full program"
            assert not bool(state.eval_aux[4])
    for (y_f, e_f), (y_s, e_s) in zip(runs[True], runs[False]):
        np.testing.assert_allclose(y_f, y_s, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(e_f, e_s, rtol=1e-9, atol=1e-12)
