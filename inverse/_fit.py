"""``fit_heights``: the height field that casts an observed caustic image.

Pipeline: check the image -> linear (FFT Poisson) initial guess -> the problem's description
(:class:`inverse._objective.Problem`: geometry, camera model, prior; one per coarse-to-fine
level) -> the driver (:func:`inverse._driver.run_levels`: levels, Levenberg-Marquardt steps
from :mod:`inverse._solve` or optimistix's L-BFGS, stopping, one log line per step) -> the
result, judged against the data with the solver's own last render, and what the image
determines (:mod:`inverse._uncertainty`).

Coarse-to-fine: level ``l`` keeps the unknowns' Fourier modes up to a band limit that doubles
per level (all modes on the last) and blurs render and observation alike to match
(:func:`inverse._driver.level_plan`); grid, image and compiled step are the same on every level
(band and blur are data). Each level starts from exactly the heights the previous one returned.
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax.numpy as jnp
import numpy as np

from jaxcaustics.internal import (
    check_choice, check_length, check_memory_budget, check_positive, enable_compile_cache, render_bytes,
)

from . import _uncertainty
from ._checks import check_image
from ._checks import check_scalar as _check_scalar
from ._driver import in_precision, level_plan, needs_full_program, run_levels, verdict
from ._forward import Scene
from ._linear import discrepancy_weight, min_norm_symbol, pinned_modes, resample_periodic, ring_power, solve_linear
from ._objective import Camera, Prior, Problem, blur_matrix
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
    - `gain`, `offset`: the closed-form image gain and offset (of the model ``(gain E)^(1/γ) +
      offset``, in image units); `misfit`: final data RMS relative to the image mean; `weight`:
      the prior weight used; `steps`: total steps.
    - `gamma`: the camera's exponent ``γ`` (``response="gamma"``: fitted, or the fixed one; 1
      for a linear response).
    - `min_norm`: ``(grid, grid)`` weights ``mu_k`` (1/m², ``np.fft.fft2`` order) of the
      minimum-norm term ``sum_k mu_k |h_k|²`` on the orthonormal modes (zeros: off).

    What the image determines (:mod:`inverse._uncertainty`: the Gauss-Newton posterior of the
    weak-refraction model, Fourier-diagonal, with the fit's own prior and weights):

    - `noise`: the image noise (relative to the image mean) it assumes: the `noise` given to
      the fit with the image's rounding noise (`quantum`) added, else the final `misfit` (all of
      the residual read as noise). With a power-law response the spread below is ``γ`` times
      that of ``heights / γ`` (what the encoded image shows), ``γ`` taken as exact.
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
    gamma: float = 1.0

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


@in_precision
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
    response="linear",
    gamma=None,
    quantum=None,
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
    - `response`: the camera's response to irradiance ``E``: ``"linear"`` (default: ``observed
      = gain E + offset``, ``γ = 1``) or ``"gamma"``: a power law ``observed = (gain E)^(1/γ) +
      offset`` with ``γ`` estimated with the heights (starting from ``γ = 1``), or fixed at
      `gamma` when that is given. Fitted in the image's own (encoded) values: give a photo as it is (8-bit
      PNG/JPEG, ``load_observation(..., gamma=1)``). sRGB is not a power law: its curve is
      ``V = 1.055 L^(1/2.4) - 0.055`` (a linear toe below ``L = 0.0031``), which is the model
      exactly with ``γ = 2.4`` and ``offset = -0.055`` of full scale when `offset` is fitted;
      with ``offset=False`` the best pure power law over a caustic image's range of ``L``
      (about 0.1 to 1 of full scale) has ``γ`` of about 2.2 (sRGB's nominal "gamma 2.2").
      To first order in the contrast a power law only divides it by ``γ``, which trades with
      the heights' amplitude: ``γ`` is determined by the second-order contrast, so an image with
      caustics pins it down and a weak one hardly does. With ``offset=True`` too, ``γ`` is not
      determined at all (as ``γ`` grows the power law tends to a logarithm, which gain and offset
      fit as well): fit the offset with a known `gamma`.
    - `gamma`: with ``response="gamma"``, a fixed exponent ``γ`` (0.2 to 5) instead of an
      estimated one; not allowed with ``response="linear"``. (``load_observation(gamma=...)``
      instead undoes a known exponent before the fit.)
    - `quantum`: the quantisation step of the image values (same units as `image`); its
      rounding noise, ``quantum / sqrt(12)``, is added in quadrature to `noise` (and is the noise
      level when `noise` is None). Default: 1 for a ``uint8`` `image`, else 0 (pass
      :attr:`Observation.quantum` for a loaded 8-bit file).
    - `weight`: prior weight ``lambda`` (default: discrepancy principle if `noise`, else 1e-6;
      with a power-law response the prior acts on ``heights / γ``, what the encoded image's
      contrast shows, so the weights are the encoded image's own: see :class:`inverse.Prior`).
    - `min_norm`: weight ``mu`` (1/m²) of a minimum-norm term ``mu |h|²`` (sum over the height
      samples) beside the smoothness prior; 0 turns it off. Default: with `noise`, per ring of
      wave numbers the Wiener level of the power the image shows above its noise
      (:func:`inverse._linear.min_norm_symbol`), so modes the image cannot lift above its noise
      stay near 0 (the prior's value) instead of carrying the noise amplified as ``1 / |a(k)|``
      (``1 / k²`` for long waves); without `noise`, 0.
    - `levels`: coarse-to-fine levels (band limit and blur halved per level). Default
      ``log2(grid / 4)`` (:func:`default_levels`: the first level fits up to 4 cycles per side
      through a blur of ``sqrt(2) res / (8 pi)`` pixels; 5 levels at 128²). Past the focus a
      coarse first level is what finds the folds: the strong sweep of ``jaxcaustics bench
      --inverse`` (folds on the floor) succeeded on 5 of 10 surfaces with 3 levels (16 cycles,
      1.8 px first) and on 10 of 10 with 5.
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
    free_gamma, gamma = _check_response(response, gamma)
    quantum = _check_quantum(quantum, image)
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
    scale = img.mean() if w is None else (img * w).sum() / w.sum()
    obs = img / scale
    noise = _with_rounding(noise, quantum / scale)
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

    # The weights and the start come from the linear model of the image as it is: with a power
    # law the unknowns are the heights over gamma, which the encoded image's contrast shows
    # (Problem.heights), and the prior acts on them; the start is gamma0 = 1 or the fixed gamma.
    gamma0 = GAMMA_START if free_gamma else gamma
    if weight is None:
        weight = DEFAULT_WEIGHT if noise is None else discrepancy_weight(obs, noise, size=size, depth=depth, ior=ior, sun=sun)
    # the minimum-norm weights per orthonormal mode of the height grid and of the image's (the linear start's)
    if min_norm is None and noise is not None:
        power = ring_power(obs, noise, size=size, depth=depth, ior=ior, sun=sun)[0]
        mu, mu_image = (min_norm_symbol(power, n, res, noise, weight, size=size, depth=depth, ior=ior, sun=sun) for n in (grid, res))
        # rings with no power above the noise are held at 0 exactly, not weighed (pinned_modes)
        pinned = pinned_modes(power, grid, res, noise, size=size, depth=depth, ior=ior, sun=sun) if periodic else None
    else:
        mu = np.full((grid, grid), 0.0 if min_norm is None else min_norm)
        mu_image = mu[0, 0] * (grid / res) ** 2
        pinned = None
    if init is None:  # the linear solution under the fit's own sun
        h = solve_linear(obs, size=size, depth=depth, ior=ior, sun=sun, weight=weight, periodic=periodic,
                         min_norm=mu_image if periodic else 0.0)
        h = resample_periodic(h, grid) if periodic else _resize(h, grid)
        h = h if gamma0 == 1.0 else gamma0 * h
    else:
        h = np.asarray(init, np.float64)
        if h.shape != (grid, grid) or not np.all(np.isfinite(h)):
            raise ValueError(f"init must be finite heights of shape ({grid}, {grid})")
        h = h - h.mean()
    if pinned is not None:
        h = np.fft.ifft2(np.fft.fft2(h) * ~pinned).real

    sun = tuple(float(v) for v in sun)
    # LM/GN start on the fast program (half the step's compile time) and switch where needed
    scene = Scene(size, depth, res, ior, sun, periodic, int(oversample), fast_only=True)
    if method == "bfgs" or needs_full_program(scene, h.astype(dtype)):
        scene = scene.full()
    unit = (size / grid) ** 2 / (depth * (1 - 1 / ior))  # m per unit contrast at the pixel scale
    param = (PoissonGrid if periodic else Grid)(grid, jnp.asarray(unit, dtype))
    psf_b = blur_matrix(res, psf, periodic)
    level = _describe(obs, w, psf_b, bool(offset), None if gamma == 1.0 and not free_gamma else gamma, free_gamma,
                      Prior(jnp.asarray(weight, dtype), jnp.asarray(mu if pinned is None else np.where(pinned, 0.0, mu), dtype)),
                      param, periodic, dtype, None if pinned is None else ~pinned)
    levels = default_levels(grid) if levels is None else levels
    fit = run_levels(level_plan(grid, res, levels if periodic else 1), level, (h, math.log(gamma0)), scene, method=method,
                     rtol=rtol, atol=atol, ftol=ftol, mtol=mtol, inner=inner, max_steps=max_steps, log=log, t0=t0)
    h, log_gamma = fit.x
    gamma = float(np.exp(log_gamma)) if free_gamma else gamma

    # the map of the final heights: the solver's own last render of them when it has one
    raw = fit.problem.scene.render(jnp.asarray(h, dtype)).irradiance if fit.last is None else fit.last[1]
    camera = Camera(psf_b, w, bool(offset), None if gamma == 1.0 and not free_gamma else gamma)  # on the host, float64
    rendered, g, off = camera.fitted(np.asarray(raw, np.float64), img)  # NumPy: nothing to compile
    resid = (rendered - img) * (1 if w is None else w)
    count = img.size if w is None else w.sum()
    misfit = float(np.sqrt(np.sum(resid**2) / count) / scale)
    converged, message = verdict(fit.result, misfit, 2 * noise if noise is not None else tol, fit.steps,
                                 "; no height field found explains the image (impossible target, wrong size/depth, or a local minimum)")
    sigma = noise if noise is not None else misfit
    spread = _spread(h, obs, w, gamma, sigma, misfit, float(weight), mu, res=res, size=size, depth=depth, ior=ior, sun=sun, psf=float(psf))
    return FitResult(h, rendered, fit.history, time.perf_counter() - t0, converged, message, fit.result, _gain(g, gamma), float(off),
                     misfit, float(weight), fit.steps, mu, float(sigma), **spread, gamma=gamma)


def _describe(obs, mask, psf_b, offset, gamma, free_gamma, prior, param, periodic, dtype, free=None):
    """``level(band, sigma, scene)`` for :func:`inverse._driver.run_levels`: the height fit's
    :class:`Problem` on one coarse-to-fine level (unknowns band-limited to `band`, observation
    and model blurred by ``sigma`` pixels), built on the host in float64 and cast to `dtype`.
    `gamma`: the camera's fixed exponent or None (linear); `free_gamma`: estimated. Every level
    has the same shapes (mask, blurs and weights always arrays): one compiled step for all.
    `free`: ``(N, N)`` bool of the modes that are unknowns on every level (None: all; the others,
    :func:`inverse._linear.pinned_modes`, stay at the start's 0)."""
    mask_j = jnp.asarray(np.ones_like(obs) if mask is None else mask, dtype)  # always an array: one compiled step
    offset_j = jnp.asarray(offset)
    res = obs.shape[0]

    def level(band, sigma, scene):
        lb = blur_matrix(res, sigma, periodic)  # continuation blur, on model and observation alike
        if gamma is None and not free_gamma:  # linear: the blurs commute, one matrix
            camera = Camera(jnp.asarray(lb @ psf_b, dtype), mask_j, offset_j)
        else:  # the lens blurs the irradiance, the level's blur the encoded image
            camera = Camera(jnp.asarray(psf_b, dtype), mask_j, offset_j, None if free_gamma else jnp.asarray(gamma, dtype),
                            jnp.asarray(lb, dtype), free_gamma)
        return Problem(jnp.asarray(lb @ obs @ lb.T, dtype), scene, param, camera, prior,
                       jnp.asarray(band if free is None else band * free, dtype))

    return level


COARSEST_BAND = 4  # cycles per side of the default first level


def default_levels(grid: int) -> int:
    """Coarse-to-fine levels of a ``grid``-wide fit by default: ``floor(log2(grid / COARSEST_BAND))``
    (at least 1), so the first level's band limit (:func:`inverse._driver.level_plan`) is
    ``COARSEST_BAND`` to ``2 COARSEST_BAND`` cycles per side whatever the grid."""
    return max(1, (grid // COARSEST_BAND).bit_length() - 1)


GAMMA_START = 1.0  # where an estimated exponent starts: the linear camera (from 2.2 a linear image's fit was lost past the focus)
GAMMA_RANGE = (0.2, 5.0)  # a fixed exponent's allowed range
RESPONSES = ("linear", "gamma")


def _check_response(response, gamma):
    """``(free, gamma)``: whether the exponent is estimated, and the fixed one (1 for linear)."""
    check_choice("response", response, RESPONSES)
    if gamma is None:
        return response == "gamma", 1.0
    if response == "linear":
        raise ValueError(f"gamma must not be given with response='linear' (gamma = 1), got gamma={gamma!r}; "
                         "pass response='gamma' to fit a power-law camera")
    gamma = _check_scalar("gamma", gamma)
    if not GAMMA_RANGE[0] <= gamma <= GAMMA_RANGE[1]:
        raise ValueError(f"gamma must be between {GAMMA_RANGE[0]} and {GAMMA_RANGE[1]}, got {gamma!r}")
    return False, gamma


def _check_quantum(quantum, image) -> float:
    """The image values' quantisation step (image units): given, or 1 for a uint8 image, else 0."""
    if quantum is None:
        return 1.0 if getattr(image, "dtype", None) == np.uint8 else 0.0
    check_positive("quantum", quantum, allow_zero=True)
    return float(quantum)


def _with_rounding(noise, step: float):
    """The noise level (relative to the image mean) with the rounding noise of a quantisation
    `step` (relative too; uniform: ``step / sqrt(12)``) added in quadrature; None if both are none."""
    rounding = step / math.sqrt(12)
    if rounding == 0:
        return noise
    return rounding if noise is None else math.hypot(noise, rounding)


def _gain(g: float, gamma: float) -> float:
    """The model's ``gain`` of ``(gain E)^(1/gamma)`` from the encoded image's gain ``g = gain^(1/gamma)``."""
    return float(g) if gamma == 1.0 else float(np.sign(g) * np.abs(g) ** gamma)


def _spread(h, obs, mask, gamma, sigma, misfit, weight, mu, *, res, size, depth, ior, sun, psf):
    """The uncertainty fields of :class:`FitResult` (:func:`inverse._uncertainty.spread`: the
    linear model of the image with the fit's noise `sigma` and weights). With a power law they
    are those of ``h / gamma``, which the encoded image shows, times ``gamma`` (``gamma`` taken
    as exact)."""
    # the estimate alone (already >= 0): with its standard error added, every ring without power
    # was predicted one standard error of bias, and the error of a surface with a few wave numbers
    # came out 0.35-0.43 of the prediction (bench --inverse calibration; the estimate: 0.70-1.90)
    power = ring_power(obs, sigma, size=size, depth=depth, ior=ior, sun=sun)[0]
    out = _uncertainty.spread(h / gamma if gamma != 1.0 else h, resolution=res, size=size, depth=depth, ior=ior, sun=sun,
                              noise=sigma, weight=weight, min_norm=mu, power=power, psf=psf, mask=mask, misfit=misfit)
    if gamma != 1.0:
        out.update({k: gamma * out[k] for k in ("height_std", "mode_std", "mode_error")})
    return out


def _resize(h, n: int):
    """Cubic resize of a bounded field to ``n x n`` (mean kept at 0)."""
    from skimage.transform import resize

    out = resize(np.asarray(h, np.float64), (n, n), order=3, mode="edge", anti_aliasing=n < h.shape[0])
    return out - out.mean()
