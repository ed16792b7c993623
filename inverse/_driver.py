"""The driver of the image fits: coarse-to-fine levels, the solver's steps, stopping, reporting.

A fit describes its problem once (:class:`inverse._objective.Problem` for ``fit_heights``,
:class:`inverse._video.VideoProblem` for ``fit_video``, :class:`inverse.vortex.VortexProblem` for
``fit_vortex``) and hands :func:`run_levels`

- a plan of levels (:func:`level_plan`: band limit and blur per level; ``fit_vortex`` has one
  level per surface mesh),
- ``level(band, sigma, scene)``: the problem of one level (its band, its blur, the render
  program to start on),
- a starting estimate ``x`` on the host, which the problem turns into the solver's unknowns
  (``problem.to_params(x)``) and back at the end of a level (``problem.carry(y, last)``), so
  each level starts from exactly what the previous one returned.

:func:`run_levels` steps the solver on each level (:func:`run_level`: Levenberg-Marquardt or
Gauss-Newton from :mod:`inverse._solve`, or optimistix's L-BFGS), stops it (the solver's own
test, a stall, a misfit target, the step limit), logs one line per step and records the
history; :func:`verdict` judges the outcome. The problem's residual function
``fn(y, problem) -> ((data, prior), (heights, raw, rms, refused, incomplete))`` is all the
driver knows of the model (``heights`` and ``raw`` may be any pytrees that the problem's
:meth:`carry` and the fit read: ``fit_vortex``'s are its parameters and ``(map, Jacobian)``;
``prior`` may be a zero-size array: no prior).
"""

from __future__ import annotations

import dataclasses
import functools
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from jaxcaustics.internal import raise_refused

from . import _solve
from ._objective import solver_loss, solver_residuals


def level_plan(grid: int, res: int, levels):
    """Coarse-to-fine plan ``[(band, blur_sigma_px, kmax), ...]``: level ``l`` of ``L`` keeps the
    unknowns' Fourier modes with ``|k| <= K_l`` (``K_l = grid / 2^(L - l)``, all modes on the
    last level) and blurs render and observation with ``sigma = sqrt(2) res / (2 pi K_l)``
    pixels (transfer ``1/e`` at ``K_l``). Default ``L``: 3 from a 64 grid up, else fewer."""
    if levels is None:
        levels = 3 if grid >= 64 else (2 if grid >= 32 else 1)
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 1:
        raise ValueError(f"levels must be a positive integer, got {levels!r}")
    k = np.abs(np.round(np.fft.fftfreq(grid) * grid))
    kk = np.hypot(k[None, :], k[:, None])
    plan = []
    for li in range(levels):
        if li == levels - 1:
            plan.append((np.ones((grid, grid)), 0.0, grid // 2))
        else:
            kmax = grid / 2 ** (levels - li)
            plan.append(((kk <= kmax).astype(float), float(np.sqrt(2) * res / (2 * np.pi * kmax)), int(kmax)))
    return plan


def in_precision(fn):
    """Run ``fn`` with JAX's x64 flag matching its ``dtype`` argument: optimistix's internal
    scalars follow the flag, so the solve runs in the fit's own precision."""

    @functools.wraps(fn)
    def wrapped(*args, dtype=jnp.float32, **kw):
        if jnp.dtype(dtype) not in (jnp.float32, jnp.float64):
            raise ValueError(f"dtype must be float32 or float64, got {dtype}")
        with jax.enable_x64(jnp.dtype(dtype) == jnp.float64):
            return fn(*args, dtype=dtype, **kw)

    return wrapped


@eqx.filter_jit
def _init(solver, fn, y, problem):
    f_struct, aux_struct = jax.eval_shape(fn, y, problem)
    return solver.init(fn, y, problem, {}, f_struct, aux_struct, frozenset())


@eqx.filter_jit
def _step(solver, fn, y, state, problem):
    """One optimistix step (L-BFGS), its termination test and the loss at the new ``y``."""
    y, state, _ = solver.step(fn, y, problem, {}, state, frozenset())
    done, result = solver.terminate(fn, y, problem, {}, state, frozenset())
    return y, state, done, result, state.f_info.f


def lm_step(problem, state, damped, inner, rtol, atol, fn=solver_residuals):
    """One :func:`inverse._solve.step`, exact whatever the scene's ``fast_only``: where the
    fast program's evaluation needed the paths it leaves out (long edges, degenerate
    triangles), the step is redone with the full program, restarted at the accepted point
    (:func:`inverse._solve.restart`: the same trial point is evaluated next, so the fit's
    path is the full program's). Returns ``(problem, state, done, loss)``: the problem stays
    on the full program once it needed it."""
    state_new, done, value = _solve.step(fn, state, problem, damped, inner, rtol, atol)
    if problem.scene.fast_only and bool(state_new.eval_aux[4]):
        problem = dataclasses.replace(problem, scene=problem.scene.full())
        first = bool(state.first)  # nothing accepted yet: the restart's step is the first point's
        state = _solve.restart(fn, state, problem)
        if not first:
            state, _, _ = _solve.step(fn, state, problem, damped, inner, rtol, atol)
        state_new, done, value = _solve.step(fn, state, problem, damped, inner, rtol, atol)
    return problem, state_new, done, value


def needs_full_program(fast, h) -> bool:
    """Whether the starting heights already need the render paths the ``fast_only`` scene
    `fast` leaves out (then the fit starts on the full program: the fast one's compile would be
    wasted). One forward render, compiled for one call (LLVM -O0: ~1 s at 128^2)."""
    fn = jax.jit(lambda x: fast.render(x, checks=False).incomplete)
    x = jnp.asarray(h)
    return bool(fn.lower(x).compile(compiler_options={"xla_backend_optimization_level": 0})(x))


def _finite(y) -> bool:
    return all(np.all(np.isfinite(np.asarray(a))) for a in jax.tree_util.tree_leaves(y))


def run_level(method, problem, y0, *, rtol, atol, ftol, target, inner, max_steps, record, fn=solver_residuals):
    """Step the solver on one level; returns ``(y, result, steps, last, problem)`` with the
    optimistix result code (``nonlinear_max_steps_reached`` if `max_steps` ran out), ``last =
    (heights, unblurred map)`` at ``y`` (None where the solver does not provide them) and the
    problem as it ended (on the full program if the fast one did not suffice, see
    :func:`lm_step`). Stops on the solver's own test, on a stall (`ftol`; None: no stall test),
    or once the data misfit reaches `target` (the discrepancy principle as a stopping rule:
    fitting below the noise fits the noise). ``record(step, loss, rms)`` is called after every step.

    ``"lm"`` and ``"gauss-newton"`` run :mod:`inverse._solve` (optimistix's steps with each
    Jacobian product traced once) on the residual function `fn` (``fn(y, problem) -> ((data,
    prior), (heights, raw, rms, refused, incomplete))``); ``"bfgs"`` runs ``optimistix.LBFGS``
    on the height fit's :func:`inverse._objective.solver_loss`."""
    steps, losses = 0, []
    if method == "bfgs":
        solver = optx.LBFGS(rtol, atol, norm=optx.rms_norm)
        state = _init(solver, solver_loss, y0, problem)
        y = y0
    else:
        state = _solve.init(fn, y0, problem)
    last = None
    for steps in range(1, max_steps + 1):
        if method == "bfgs":
            y_new, state_new, done, result, value = _step(solver, solver_loss, y, state, problem)
            value, rms = float(value), float("nan")
        else:
            problem, state_new, done, value = lm_step(problem, state, method == "lm", inner, rtol, atol, fn)
            result = optx.RESULTS.successful
            y_new = state_new.y
            value, rms = float(value), float(state_new.aux[2])
        record(steps, value, rms)
        if not (np.isfinite(value) and _finite(y_new)):
            if method != "bfgs" and steps == 1 and int(state_new.aux[3]):  # the start itself is refused
                try:
                    raise_refused(state_new.aux[3])
                except ValueError as e:
                    raise ValueError(f"the fit's starting heights cannot be rendered: {e}") from None
            if method == "bfgs":
                return y, optx.RESULTS.nonfinite, steps, None, problem  # keep the last finite iterate
            return state.y, optx.RESULTS.nonfinite, steps, last, problem
        state = state_new
        if method == "bfgs":
            y = y_new
        else:
            y, last = state.y, (state.aux[0], state.aux[1])
        if bool(done) or (target is not None and rms <= target):
            return y, result, steps, last, problem
        losses.append(value)
        # stall: the accepted loss fell by less than ftol (relative) over the last 3 steps
        if ftol is not None and len(losses) > 3 and losses[-4] - losses[-1] <= ftol * losses[-1]:
            return y, result, steps, last, problem
    return y, optx.RESULTS.nonlinear_max_steps_reached, steps, last, problem


@dataclasses.dataclass
class Levels:
    """Outcome of :func:`run_levels`: `x` the estimate the last level returned (host, the
    problem's :meth:`carry`), `y` its unknowns, `result` the last level's optimistix code,
    `steps` over all levels and `level_steps` of the last one, `last` the solver's ``(heights,
    unblurred map)`` at `y` (or None), `problem` the last level's (on the program it ended on)
    and `history` (one dict per step, see :class:`inverse.FitResult`)."""

    x: object
    y: object
    result: object
    steps: int
    level_steps: int
    last: tuple | None
    problem: object
    history: list


def run_levels(plan, level, x, scene, *, method="lm", fn=solver_residuals, rtol, atol, ftol, mtol=None, inner, max_steps,
               log=None, t0=None, label=None) -> Levels:
    """Fit level after level of `plan` (:func:`level_plan`), starting from the host estimate `x`.

    ``level(band, sigma, scene)`` builds a level's problem on the render program `scene` (the
    one the previous level ended on: the full program once a level needed it). Each level
    starts from ``problem.to_params(x)`` of the estimate the previous one returned
    (``problem.carry(y, last)``); the last stops early once its misfit reaches `mtol`. Logs one
    line per step to `log` (times from `t0`, ``time.perf_counter()`` seconds), which starts with
    ``label(level_index, kmax, sigma)`` (default ``level l/L |k| <= kmax blur sigma px``). Stops
    after a level that ended on a non-finite step."""
    t0 = time.perf_counter() if t0 is None else t0
    say = log or (lambda s: None)
    history, total = [], 0
    result, steps, last, problem, y = optx.RESULTS.successful, 0, None, None, None
    for li, (band, sigma, kmax) in enumerate(plan):
        problem = level(band, sigma, scene)
        y = problem.to_params(x)

        def record(step, value, rms, li=li, kmax=kmax, sigma=sigma):
            history.append({"level": li, "kmax": kmax, "blur": sigma, "step": step, "loss": value, "misfit": rms,
                            "time": time.perf_counter() - t0})
            head = f"level {li + 1}/{len(plan)} |k| <= {kmax} blur {sigma:.2f} px" if label is None else label(li, kmax, sigma)
            say(f"{head} step {step:3d} loss {value:.4e} misfit {rms:.4f}")

        y, result, steps, last, problem = run_level(method, problem, y, rtol=rtol, atol=atol, ftol=ftol,
                                                    target=mtol if li == len(plan) - 1 else None, inner=inner,
                                                    max_steps=max_steps, record=record, fn=fn)
        total += steps
        scene = problem.scene  # the full program from here on if this level needed it
        # the next level starts from exactly this level's estimate: the unknowns' modes outside
        # this level's band were invisible here and still hold the initial guess's values
        x = problem.carry(y, last)
        if result == optx.RESULTS.nonfinite:
            break
    return Levels(x, y, result, total, steps, last, problem, history)


def verdict(result, misfit: float, limit: float | None, steps: int, why: str):
    """``(converged, message)``: converged when the solver ended successfully and the relative
    `misfit` is within `limit` (None: no limit, the solver's success alone); `why` ends the
    message of a solver that stopped above it."""
    if result == optx.RESULTS.successful and limit is None:
        return True, f"converged: relative misfit {misfit:.4f} after {steps} steps"
    if result == optx.RESULTS.successful and misfit <= limit:
        return True, f"converged: relative misfit {misfit:.4f} <= {limit:.4f} after {steps} steps"
    if result == optx.RESULTS.successful:
        return False, f"not converged: the solver stopped but the relative misfit {misfit:.4f} exceeds {limit:.4f}{why}"
    return False, f"not converged: {optx.RESULTS[result]} (relative misfit {misfit:.4f})"
