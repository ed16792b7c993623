"""``fit_heights``: the height field that casts an observed caustic image.

Pipeline: check the image -> linear (FFT Poisson) initial guess -> coarse-to-fine levels, each
a Levenberg-Marquardt solve (optimistix's algorithm with truncated LSMR inner solves,
matrix-free, written out in :mod:`inverse._solve` so that the compiled step holds the renderer,
its VJP and its J v once each) or optimistix's L-BFGS on :func:`inverse.residuals` -> the
result, judged against the data with the solver's own last render.

Coarse-to-fine: level ``l`` keeps the unknowns' Fourier modes up to a band limit that doubles
per level (all modes on the last) and blurs render and observation alike to match
(:func:`_levels`); grid, image and compiled step are the same on every level (band and blur
are data). Each level starts from exactly the heights the previous one returned.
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

from jaxcaustics.internal import check_length, check_memory_budget, check_positive, enable_compile_cache, raise_refused, render_bytes

from . import _solve, _uncertainty
from ._checks import check_image
from ._checks import check_scalar as _check_scalar
from ._forward import Scene
from ._linear import discrepancy_weight, min_norm_symbol, resample_periodic, ring_power, solve_linear
from ._objective import Problem, blur_matrix, gain_offset, half_sum_of_squares, residual_terms
from ._params import Grid, PoissonGrid

FIT_MEMORY_FACTOR = 3.0  # a fit's peak memory in units of one render's (forward and gradient), see fit_bytes
DEFAULT_WEIGHT = 1e-6  # prior weight without a noise level: damps k dx = 1 by 1e-6 (see smoothness)
METHODS = ("lm", "gauss-newton", "bfgs")


@dataclasses.dataclass
class FitResult:
    """Outcome of :func:`fit_heights`.

    - `heights`: ``(grid, grid)`` metres, mean 0, DESIGN orientation (row = y, column = x).
    - `rendered`: forward map of `heights` at the image's resolution, times the fitted gain
      plus offset (same units as the image).
    - `history`: one dict per solver step: ``level``, ``kmax`` (band limit), ``blur`` (px),
      ``step``, ``loss``, ``misfit`` (RMS of the data residual relative to the image mean, at
      the last accepted point) and ``time`` (s since the start).
    - `seconds`: wall time of the whole fit (including compilation).
    - `converged`: the last level's optimistix result is successful *and* the misfit is within
      the acceptance limit (``2 noise`` with a noise level, else `tol`).
    - `message`: why (not) converged; `result`: the last level's ``optimistix.RESULTS``.
    - `gain`, `offset`: the closed-form image gain and offset; `misfit`: final data RMS
      relative to the image mean; `weight`: the prior weight used; `steps`: total steps.
    - `min_norm`: ``(grid, grid)`` weights ``mu_k`` (1/m², ``np.fft.fft2`` order) of the
      minimum-norm term ``sum_k mu_k |h_k|²`` on the orthonormal modes (zeros: off).

    What the image determines (:mod:`inverse._uncertainty`: the Gauss-Newton posterior of the
    weak-refraction model, Fourier-diagonal, with the fit's own prior and weights):

    - `noise`: the image noise (relative to the image mean) it assumes: the `noise` given to
      the fit, else the final `misfit` (all of the residual read as noise).
    - `height_std`: ``(grid, grid)`` posterior standard deviation of each height (m); uniform
      (the diagonal covariance is stationary).
    - `mode_std`: ``(grid, grid)`` posterior standard deviation (m) of each orthonormal Fourier
      coefficient ``np.fft.fft2(heights, norm="ortho")`` (``np.fft.fft2`` order; 0 for the
      mean): ``mean(mode_std**2) == height_std**2``.
    - `mode_error`: ``(grid, grid)`` expected RMS error (m) of each fitted coefficient: the noise
      it lets through plus the prior's bias on the power the image shows in its ring of wave
      numbers (:func:`inverse._uncertainty.mode_error`). Equal to `mode_std` where the prior
      is at the Wiener level; larger where the smoothness prior over-smooths (then it is the
      calibrated one).
    - `resolved_band`: ``(k_lo, k_hi)`` rad/m, the wave numbers over which the data dominate
      the prior at this noise level (:func:`inverse._uncertainty.resolved_band`), or None.
    - `undetermined_fraction`: the fraction of the fitted heights' variance in modes outside
      the resolved band; `warning`: ``""``, or why the heights are not what the image shows
      (no resolved band; an undetermined fraction above 10 %; a residual above 1.15 times the
      noise: signal the prior held back, whose bias is in `mode_error`, not in `height_std`).
    """

    heights: np.ndarray
    rendered: np.ndarray
    history: list
    seconds: float
    converged: bool
    message: str
    result: object
    gain: float
    offset: float
    misfit: float
    weight: float
    steps: int
    min_norm: np.ndarray | float = 0.0
    noise: float = float("nan")
    height_std: np.ndarray | None = None
    mode_std: np.ndarray | None = None
    mode_error: np.ndarray | None = None
    resolved_band: tuple | None = None
    undetermined_fraction: float = float("nan")
    warning: str = ""

    def uncertainty_summary(self) -> str:
        """One line on what the image determines (height std, resolved band, warning)."""
        return _uncertainty.summary(self)


def fit_bytes(grid: int, resolution: int, oversample: int, itemsize: int) -> int:
    """Peak bytes of :func:`fit_heights` on a ``grid x grid`` height field, a ``resolution x
    resolution`` image and a mesh ``oversample`` times finer than the grid, in a float type of
    ``itemsize`` bytes: ``FIT_MEMORY_FACTOR`` times the budget's estimate of one render
    (forward and gradient). The solver step holds the render's residuals twice (at the last
    accepted point and at the trial point), the residuals of J v and the inner solve's
    vectors: XLA's buffers of the compiled step (arguments + outputs + temporaries,
    ``memory_analysis()``) came to 2.05, 2.16 and 2.36 times ``render_bytes`` at 128^2,
    128^2 with ``oversample=2`` and 256^2 (float32), so 3 is an upper bound with a margin."""
    return int(FIT_MEMORY_FACTOR * render_bytes(grid * oversample, resolution, max(int(itemsize), 4)))


def _levels(grid: int, res: int, levels):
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


def _lm_fn(y, problem):
    """Residual function of the least-squares solvers: ``(data, prior)`` and, as aux, the
    heights, the unblurred map, the RMS data misfit (read from the state, no extra render) and
    the renderer's refused and incomplete flags."""
    (data, prior), (h, raw, refused, incomplete) = residual_terms(y, problem)
    count = data.size if problem.mask is None else jnp.sum(problem.mask)
    return (data, prior), (h, raw, jnp.sqrt(jnp.sum(data * data) / count), refused, incomplete)


def _minimise_fn(y, problem):
    """L-BFGS objective: :func:`loss` from :func:`residual_terms` (no host callback; NaN where
    the model refuses the heights, so the fit keeps its last finite iterate)."""
    return half_sum_of_squares(*residual_terms(y, problem)[0]), None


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


def _lm_step(problem, state, damped, inner, rtol, atol, fn=_lm_fn):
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


def _needs_full_program(fast, h) -> bool:
    """Whether the starting heights already need the render paths the ``fast_only`` scene
    `fast` leaves out (then the fit starts on the full program: the fast one's compile would be
    wasted). One forward render, compiled for one call (LLVM -O0: ~1 s at 128^2)."""
    fn = jax.jit(lambda x: fast.render(x, checks=False).incomplete)
    x = jnp.asarray(h)
    return bool(fn.lower(x).compile(compiler_options={"xla_backend_optimization_level": 0})(x))


def _run_level(method, problem, y0, *, rtol, atol, ftol, target, inner, max_steps, record, fn=_lm_fn):
    """Step the solver on one level; returns ``(y, result, steps, last, problem)`` with the
    optimistix result code (``nonlinear_max_steps_reached`` if `max_steps` ran out), ``last =
    (heights, unblurred map)`` at ``y`` (None where the solver does not provide them) and the
    problem as it ended (on the full program if the fast one did not suffice, see
    :func:`_lm_step`). Stops on the solver's own test, on a stall (`ftol`), or once the data
    misfit reaches `target` (the discrepancy principle as a stopping rule: fitting below the
    noise fits the noise).

    ``"lm"`` and ``"gauss-newton"`` run :mod:`inverse._solve` (optimistix's steps with each
    Jacobian product traced once) on the residual function `fn` (``fn(y, problem) -> ((data,
    prior), (heights, raw, rms, refused, incomplete))``, the height fit's :func:`_lm_fn` or the
    video fit's); ``"bfgs"`` runs ``optimistix.LBFGS``."""
    steps, losses = 0, []
    if method == "bfgs":
        solver = optx.LBFGS(rtol, atol, norm=optx.rms_norm)
        state = _init(solver, _minimise_fn, y0, problem)
        y = y0
    else:
        state = _solve.init(fn, y0, problem)
    last = None
    for steps in range(1, max_steps + 1):
        if method == "bfgs":
            y_new, state_new, done, result, value = _step(solver, _minimise_fn, y, state, problem)
            value, rms = float(value), float("nan")
        else:
            problem, state_new, done, value = _lm_step(problem, state, method == "lm", inner, rtol, atol, fn)
            result = optx.RESULTS.successful
            y_new = state_new.y
            value, rms = float(value), float(state_new.aux[2])
        record(steps, value, rms)
        if not (np.isfinite(value) and np.all(np.isfinite(np.asarray(y_new)))):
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
        if len(losses) > 3 and losses[-4] - losses[-1] <= ftol * losses[-1]:
            return y, result, steps, last, problem
    return y, optx.RESULTS.nonlinear_max_steps_reached, steps, last, problem


def _in_precision(fn):
    """Run ``fn`` with JAX's x64 flag matching its ``dtype`` argument: optimistix's internal
    scalars follow the flag, so the solve runs in the fit's own precision."""

    @functools.wraps(fn)
    def wrapped(*args, dtype=jnp.float32, **kw):
        if jnp.dtype(dtype) not in (jnp.float32, jnp.float64):
            raise ValueError(f"dtype must be float32 or float64, got {dtype}")
        with jax.enable_x64(jnp.dtype(dtype) == jnp.float64):
            return fn(*args, dtype=dtype, **kw)

    return wrapped


@_in_precision
def fit_heights(
    image,
    *,
    size,
    depth,
    ior=1.333,
    sun=(0.0, 0.0, -1.0),
    grid=None,
    periodic=True,
    noise=None,
    method="lm",
    offset=False,
    mask=None,
    psf=0.0,
    weight=None,
    min_norm=None,
    levels=None,
    oversample=None,
    init=None,
    max_steps=50,
    inner=10,
    rtol=1e-3,
    atol=1e-6,
    ftol=0.05,
    mtol=None,
    tol=0.02,
    dtype=jnp.float32,
    log=None,
    memory_budget=None,
) -> FitResult:
    """Recover the height field whose caustic map (sun, water, flat floor) matches ``image``.

    **Arguments:**

    - `image`: ``(M, M)`` observed irradiance, any units (row = y, column = x as in DESIGN; see
      :func:`load_observation` for photos). Fitted up to an unknown gain (and offset).
    - `size`: side of the imaged floor square (m); `depth`: floor depth below the mean level
      (m); `ior`: water's refractive index; `sun`: direction of travel. Must be supplied.
    - `grid`: heights per side (default ``M``; ``M`` must be a multiple of it or vice versa).
    - `periodic`: the field tiles the plane (default) or is a bounded patch.
    - `noise`: image noise standard deviation relative to the image mean, if known: picks the
      prior weight by the discrepancy principle and sets the acceptance limit ``2 noise``.
    - `method`: ``"lm"`` (Levenberg-Marquardt), ``"gauss-newton"`` or ``"bfgs"`` (optimistix
      L-BFGS on the scalar loss; slower to converge: 3.1 % after 60 steps where LM reaches
      2.9 % in 19 on the 32^2 moderate test case).
    - `offset`: also fit an image offset (ambient light, black level). Well posed only with
      near-focus (nonlinear) content: for weak refraction offset and amplitude trade off.
    - `mask`: ``(M, M)`` weights (1 valid, 0 ignored); `psf`: Gaussian blur sigma (pixels).
    - `weight`: prior weight ``lambda`` (default: discrepancy principle if `noise`, else 1e-6).
    - `min_norm`: weight ``mu`` (1/m²) of a minimum-norm term ``mu |h|²`` (sum over the height
      samples) beside the smoothness prior; 0 turns it off. Default: with `noise`, per ring of
      wave numbers the Wiener level of the power the image shows above its noise
      (:func:`inverse._linear.min_norm_symbol`), so modes the image cannot lift above its noise
      stay near 0 (the prior's value) instead of carrying the noise amplified as ``1 / |a(k)|``
      (``1 / k²`` for long waves); without `noise`, 0.
    - `levels`: coarse-to-fine levels (band limit and blur halved per level; default 3).
    - `oversample`: specular-mesh refinement of the fit's forward model (default: the mesh as
      fine as the image). 2 cuts the model's own discretisation error about 4x (moderate
      case: heights 0.8 % -> 0.2 %) for about 3x the time per step.
    - `init`: initial heights (m) on the ``grid``; default the linear solution (:func:`linear_heights`
      under the same `sun`).
    - `max_steps`: outer steps per level; `inner`: LSMR iterations per step; `rtol`, `atol`:
      optimistix Cauchy tolerances on the scaled unknowns; `ftol`: a level also stops when
      its loss fell by less than this fraction over the last 3 steps, and (with `mtol`) the last
      level once its RMS misfit is <= `mtol` (e.g. a known model-error floor); `tol`: acceptance limit on the RMS
      relative misfit without `noise`; `dtype`: compute precision.
    - `log`: optional callable ``log(str)`` for progress (one line per step).
    - `memory_budget`: bytes (or ``"8G"``) the fit may use; default ``$JAXCAUSTICS_MEMORY_BUDGET``
      or half the available memory. A fit whose estimate (:func:`fit_bytes`) exceeds it
      raises ``ValueError`` before anything is allocated.

    Turns on the persistent compilation cache (``jaxcaustics/_cache.py``; off with
    ``JAXCAUSTICS_NO_CACHE=1``), so a later process fitting the same shapes loads the
    compiled solver step instead of compiling it.

    **Returns:** a :class:`FitResult`. Never NaN: a non-finite step ends the level with the
    last finite iterate and ``converged=False``.
    """
    t0 = time.perf_counter()
    img = check_image(image)
    size = _check_scalar("size", size)
    depth = _check_scalar("depth", depth)
    check_length("size", size)
    check_length("depth", depth)
    ior = _check_scalar("ior", ior)
    check_positive("psf", psf, allow_zero=True)  # Gaussian blur sigma, pixels
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    res = img.shape[0]
    grid = res if grid is None else grid
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)) or grid < 8:
        raise ValueError(f"grid must be an integer >= 8, got {grid!r}")
    if res % grid and grid % res:
        raise ValueError(f"grid ({grid}) and image resolution ({res}) must divide one another")
    if noise is not None:
        noise = _check_scalar("noise", noise)
    if min_norm is not None:
        check_positive("min_norm", min_norm, allow_zero=True)
        min_norm = float(min_norm)
    w = mask if mask is None else np.asarray(mask, np.float64)
    if w is not None and (w.shape != img.shape or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0):
        raise ValueError(f"mask must be a non-negative {img.shape} array with some valid pixels")
    obs = img / (img.mean() if w is None else (img * w).sum() / w.sum())
    if oversample is None:
        oversample = max(1, res // grid)
    if isinstance(oversample, bool) or not isinstance(oversample, (int, np.integer)) or oversample < 1:
        raise ValueError(f"oversample must be a positive integer, got {oversample!r}")
    check_memory_budget(
        f"fitting a {grid}^2 grid (a {grid * oversample}^2 mesh) to a {res}^2 image",
        fit_bytes(grid, res, oversample, jnp.dtype(dtype).itemsize),
        "the image resolution (resample it: load_observation(max_resolution=...), jaxcaustics fit --resolution), grid or oversample",
        memory_budget,
    )
    enable_compile_cache()  # the solver step compiles for 10-20 s; a later process of the same shapes loads it

    if weight is None:
        weight = DEFAULT_WEIGHT if noise is None else discrepancy_weight(obs, noise, size=size, depth=depth, ior=ior, sun=sun)
    # the minimum-norm weights per orthonormal mode of the height grid and of the image's (the linear start's)
    if min_norm is None and noise is not None:
        power = ring_power(obs, noise, size=size, depth=depth, ior=ior, sun=sun)[0]
        mu, mu_image = (min_norm_symbol(power, n, res, noise, weight, size=size, depth=depth, ior=ior, sun=sun) for n in (grid, res))
    else:
        mu = np.full((grid, grid), 0.0 if min_norm is None else min_norm)
        mu_image = mu[0, 0] * (grid / res) ** 2
    if init is None:  # the linear solution under the fit's own sun
        h = solve_linear(obs, size=size, depth=depth, ior=ior, sun=sun, weight=weight, periodic=periodic,
                         min_norm=mu_image if periodic else 0.0)
        h = resample_periodic(h, grid) if periodic else _resize(h, grid)
    else:
        h = np.asarray(init, np.float64)
        if h.shape != (grid, grid) or not np.all(np.isfinite(h)):
            raise ValueError(f"init must be finite heights of shape ({grid}, {grid})")
        h = h - h.mean()

    history, result, steps_total = [], optx.RESULTS.successful, 0
    say = log or (lambda s: None)
    sun = tuple(float(v) for v in sun)
    # LM/GN start on the fast program (half the step's compile time) and switch where needed
    scene = Scene(size, depth, res, ior, sun, periodic, int(oversample), fast_only=True)
    if method == "bfgs" or _needs_full_program(scene, h.astype(dtype)):
        scene = scene.full()
    unit = (size / grid) ** 2 / (depth * (1 - 1 / ior))  # m per unit contrast at the pixel scale
    param = (PoissonGrid if periodic else Grid)(grid, jnp.asarray(unit, dtype))
    psf_b = blur_matrix(res, psf, periodic)
    plan = _levels(grid, res, levels if periodic else 1)
    y = param.to_params(h.astype(dtype))
    for li, (band, sigma, kmax) in enumerate(plan):
        lb = blur_matrix(res, sigma, periodic)  # continuation blur, on render and observation alike
        problem = Problem(
            jnp.asarray(lb @ obs @ lb.T, dtype),
            jnp.asarray(np.ones_like(obs) if w is None else w, dtype),  # always an array: one compiled step
            jnp.asarray(lb @ psf_b, dtype),
            jnp.asarray(weight, dtype),
            jnp.asarray(band, dtype),
            scene,
            param,
            jnp.asarray(bool(offset)),
            jnp.asarray(mu, dtype),  # always an (N, N) array (0: off): one compiled step
        )
        def record(step, value, rms, li=li, kmax=kmax, sigma=sigma):
            history.append({"level": li, "kmax": kmax, "blur": sigma, "step": step, "loss": value, "misfit": rms, "time": time.perf_counter() - t0})
            say(f"level {li + 1}/{len(plan)} |k| <= {kmax} blur {sigma:.2f} px step {step:3d} loss {value:.4e} misfit {rms:.4f}")

        y, result, steps, last, problem = _run_level(method, problem, y, rtol=rtol, atol=atol, ftol=ftol, target=mtol if li == len(plan) - 1 else None, inner=inner, max_steps=max_steps, record=record)
        steps_total += steps
        scene = problem.scene  # the full program from here on if this level needed it
        # the next level starts from exactly this level's heights: the unknowns' modes outside
        # this level's band were invisible here and still hold the initial guess's values
        h = np.asarray(problem.heights(y) if last is None else last[0], np.float64)
        y = param.to_params(h.astype(dtype))
        if result == optx.RESULTS.nonfinite:
            break

    # the map of the final heights: the solver's own last render of them when it has one
    raw = scene.render(jnp.asarray(h, dtype)).irradiance if last is None else last[1]
    r = np.asarray(raw, np.float64)
    r = psf_b @ r @ psf_b.T
    gain, off = (float(v) for v in gain_offset(r, img, w, offset=bool(offset)))  # NumPy: nothing to compile
    rendered = gain * r + off
    resid = (rendered - img) * (1 if w is None else w)
    count = img.size if w is None else w.sum()
    misfit = float(np.sqrt(np.sum(resid**2) / count) / (img.mean() if w is None else (img * w).sum() / w.sum()))
    limit = 2 * noise if noise is not None else tol
    ok = result == optx.RESULTS.successful
    what = optx.RESULTS[result] or "optimistix: successful"
    if ok and misfit <= limit:
        converged, message = True, f"converged: relative misfit {misfit:.4f} <= {limit:.4f} after {steps_total} steps"
    elif ok:
        converged = False
        message = (
            f"not converged: the solver stopped but the relative misfit {misfit:.4f} exceeds {limit:.4f}; "
            "no height field found explains the image (impossible target, wrong size/depth, or a local minimum)"
        )
    else:
        converged, message = False, f"not converged: {what} (relative misfit {misfit:.4f})"
    sigma = noise if noise is not None else misfit
    power = sum(ring_power(obs, sigma, size=size, depth=depth, ior=ior, sun=sun))  # estimate + standard error
    spread = _uncertainty.spread(h, resolution=res, size=size, depth=depth, ior=ior, sun=sun, noise=sigma,
                                 weight=float(weight), min_norm=mu, power=power, psf=float(psf), mask=w, misfit=misfit)
    return FitResult(h, rendered, history, time.perf_counter() - t0, converged, message, result, gain, off, misfit, float(weight),
                     steps_total, mu, float(sigma), **spread)


def _resize(h, n: int):
    """Cubic resize of a bounded field to ``n x n`` (mean kept at 0)."""
    from skimage.transform import resize

    out = resize(np.asarray(h, np.float64), (n, n), order=3, mode="edge", anti_aliasing=n < h.shape[0])
    return out - out.mean()
