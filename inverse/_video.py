"""``fit_video``: a moving surface from a caustic sequence, with the dispersion relation as prior.

The surface is a sum of travelling waves on the heights' grid (docs/design.md grid convention):

    h(x, t) = Re sum_k A_k exp(i (k.x - omega(|k|) t)),

one complex amplitude ``A_k`` per grid wave vector ``k = 2 pi (m, n) / size`` (``k = 0`` and the
Nyquist row and column left out), each mode a wave travelling along its own ``k`` with the
frequency of :func:`jaxcaustics.dispersion` (gravity-capillary, water depth ``H``). A frame is
``h(., t_f)``; ``A_k`` and ``A_-k`` are the two waves (opposite directions) behind the spatial
mode ``k`` of every frame, so a sequence of ``T`` frames holds ``2 N^2`` real unknowns instead
of ``T N^2`` and each is seen ``T`` times: the noise of the frames averages down and the modes
a single image cannot pin down (a frame's ``k`` mode is ``A_k e^{-i w t} + conj(A_-k) e^{i w t}``)
are separated by their motion.

The fit is :func:`inverse.fit_heights`'s driver (:mod:`inverse._driver`: the same solver, coarse-to-fine levels,
per-frame closed-form gain, prior, fast and full render programs) with all frames in one
residual: the frames are rendered one after the other inside the program (``lax.map``, so the
renderer's data-dependent branches stay branches) and the solver's ``J v`` and ``J^T u`` cover
them all. Initial guess: the linear (FFT Poisson) heights of each frame, projected on the wave
model by least squares mode by mode (two complex unknowns per ``k`` from ``T`` frames).

Water depth: the pool's depth sets the waves' speeds (``tanh(k H)``). By default ``H`` is the
floor depth; ``water_depth="fit"`` finds the ``H`` whose dispersion best explains the frames'
motion (the projection misfit of the linear heights, minimised over ``log H``), before the fit.
"""

from __future__ import annotations

import dataclasses
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

import jaxcaustics as jc
from jaxcaustics.internal import check_length, check_memory_budget, check_positive, enable_compile_cache, raise_refused

from ._checks import check_image
from ._checks import check_scalar as _check_scalar
from ._driver import in_precision, level_plan, needs_full_program, run_levels, verdict
from ._fit import DEFAULT_WEIGHT, fit_bytes
from ._forward import Scene
from ._linear import discrepancy_weight, resample_periodic, solve_linear
from ._objective import blur_matrix, gain_offset, projected_residual, smoothness


@dataclasses.dataclass
class VideoFitResult:
    """Outcome of :func:`fit_video`.

    - `heights`: ``(T, grid, grid)`` metres, each frame mean 0 (docs/design.md orientation).
    - `amplitudes`: ``(grid, grid)`` complex ``A_k`` (m) in ``numpy.fft.fftfreq`` order along
      each axis (row: ``ky``, column: ``kx``), ``h = Re sum A_k e^{i(k.x - omega t)}`` with
      ``x`` the absolute position (m); `omega`: ``(grid, grid)`` their angular frequencies (rad/s).
    - `water_depth`: the ``H`` (m) of the dispersion relation used (fitted when asked: then
      `depth_scan` holds ``(H, projection misfit)`` pairs).
    - `rendered`: ``(T, M, M)`` forward maps times each frame's fitted gain (image units).
    - `misfit`: RMS relative data misfit over all frames; `converged`, `message`, `history`,
      `steps`, `seconds`, `weight` as in :class:`inverse.FitResult`; `gains`: per frame.
    """

    heights: np.ndarray
    amplitudes: np.ndarray
    omega: np.ndarray
    water_depth: float
    rendered: np.ndarray
    misfit: float
    converged: bool
    message: str
    history: list
    steps: int
    seconds: float
    weight: float
    gains: np.ndarray
    depth_scan: list | None = None


def mode_grid(n: int, size: float):
    """``(kx, ky, keep)``: the ``(n, n)`` wave vectors (rad/m, fftfreq order) of the grid and the
    modes the wave model uses (not ``k = 0``, not the Nyquist row or column)."""
    m = np.round(np.fft.fftfreq(n) * n).astype(int)
    kx = np.broadcast_to(2 * np.pi * m[None, :] / size, (n, n))
    ky = np.broadcast_to(2 * np.pi * m[:, None] / size, (n, n))
    ok = np.abs(m) < n / 2
    keep = ok[None, :] & ok[:, None]
    keep[0, 0] = False
    return kx, ky, keep


def _grid_sign(n: int):
    """``exp(i k.x0)`` of the grid origin ``x0 = (-size/2, -size/2)``: ``(-1)^(m + n)``."""
    m = np.round(np.fft.fftfreq(n) * n).astype(int)
    return ((-1.0) ** (m[None, :] + m[:, None])).astype(float)


def frame_heights(amplitudes, omega, times):
    """``(T, n, n)`` heights of the wave model (see the module docstring) at ``times`` (s):
    ``amplitudes`` complex ``(n, n)`` (m, fftfreq order), ``omega`` (rad/s). NumPy or JAX."""
    xp = jnp if isinstance(amplitudes, jax.Array) or isinstance(times, jax.Array) else np
    n = amplitudes.shape[-1]
    c = (amplitudes * _grid_sign(n))[None] * xp.exp(-1j * omega[None] * xp.asarray(times)[:, None, None])
    return xp.fft.ifft2(c).real * (n * n)


def project_on_modes(heights, times, omega, keep, ridge: float = 1e-6):
    """Least-squares amplitudes ``A`` (complex ``(n, n)``) of the wave model closest to the
    frames ``heights`` (``(T, n, n)`` m) at ``times``: per wave vector, the two complex unknowns
    ``A_k``, ``conj(A_-k)`` of the frames' ``k`` mode ``A_k e^{-i w t} + conj(A_-k) e^{i w t}``
    (a 2x2 solve; `ridge` times ``T`` on the diagonal for pairs whose motion cannot separate
    them). Returns ``(A, rms)``: ``rms`` the RMS height misfit of the projection (m)."""
    h = np.asarray(heights, np.float64)
    t = np.asarray(times, np.float64)[:, None, None]
    n, nt = h.shape[-1], h.shape[0]
    f = 2 * np.fft.fft2(h) / (n * n) * _grid_sign(n)  # A_k e^{-iwt} + conj(A_-k) e^{iwt}, per frame
    e1, e2 = np.exp(-1j * omega[None] * t), np.exp(1j * omega[None] * t)
    g12 = np.sum(np.conj(e1) * e2, 0)
    r1, r2 = np.sum(np.conj(e1) * f, 0), np.sum(np.conj(e2) * f, 0)
    d = nt * (1 + ridge)
    det = d * d - np.abs(g12) ** 2
    ok = keep & (det > 1e-12 * d * d)
    a = np.where(ok, (d * r1 - g12 * r2) / np.where(ok, det, 1.0), 0.0)
    back = frame_heights(a, omega, times)
    return a, float(np.sqrt(np.mean((back - (h - h.mean(axis=(1, 2), keepdims=True))) ** 2)))


class VideoProblem(eqx.Module):
    """One level of :func:`fit_video` (``args`` of the residual function).

    - `observed`: ``(T, M, M)`` frames over their means (blurred like the render on a level);
    - `blur`: ``(M, M)`` PSF and continuation blur; `weight`: prior weight; `band`: ``(n, n)``
      mask of the modes this level fits; `scene`: the forward :class:`Scene`;
    - `times` (s), `omega` (rad/s, ``(n, n)``), `pre`: ``(n, n)`` metres per unit of the
      unknowns (``dx^2 / (D (k dx)^2)``: unknowns in linear-contrast units, as
      :class:`inverse.PoissonGrid`; zero on the modes left out).
    """

    observed: jnp.ndarray
    blur: jnp.ndarray
    weight: jnp.ndarray
    band: jnp.ndarray
    scene: Scene
    times: jnp.ndarray
    omega: jnp.ndarray
    pre: jnp.ndarray

    def amplitudes(self, y):
        return (y[0] + 1j * y[1]) * (self.pre * self.band)

    def heights(self, y):
        return frame_heights(self.amplitudes(y), self.omega, self.times).astype(y.dtype)

    def to_params(self, amplitudes):
        """Host side: the unknowns of complex `amplitudes` (m, ``(n, n)``)."""
        pre = np.asarray(self.pre)
        a = np.where(pre > 0, np.asarray(amplitudes) / np.where(pre > 0, pre, 1.0), 0.0)
        return jnp.asarray(np.stack([a.real, a.imag]), self.observed.dtype)

    def carry(self, y, last):
        """Host side: the amplitudes of ``y`` (band-limited: the next level starts from them)."""
        return np.asarray(self.amplitudes(y), np.complex128)


def _video_fn(y, problem: VideoProblem):
    """Residual function of the solver (the layout of :func:`inverse._objective.solver_residuals`): data of all
    frames (per-frame closed-form gain) and the per-frame smoothness prior; aux: heights,
    unblurred maps, RMS misfit, refused flags (any frame) and incomplete (any frame)."""
    s = problem.scene
    h = problem.heights(y)
    res = jax.lax.map(lambda x: s.render(x, checks=False), h)
    raw = res.irradiance
    rendered = jax.vmap(lambda r: problem.blur @ r @ problem.blur.T)(raw)
    data = jax.vmap(lambda r, o: projected_residual(r, o, offset=False))(rendered, problem.observed)
    refused = jnp.max(res.refused)
    data = jnp.where(refused != 0, jnp.nan, data)
    prior = jnp.sqrt(problem.weight) * jax.vmap(lambda x: smoothness(x, s.size, s.depth, s.ior, True))(h)
    incomplete = jnp.zeros((), bool) if res.incomplete is None else jnp.any(res.incomplete)
    return (data, prior), (h, raw, jnp.sqrt(jnp.mean(data * data)), refused, incomplete)


def fit_water_depth(heights, times, *, size, bounds=None, surface_tension=True):
    """The water depth ``H`` (m) whose dispersion relation best explains the motion of the
    frames ``heights`` (``(T, n, n)``, m, at ``times`` s): golden-section search of the
    projection misfit of :func:`project_on_modes` over ``log H`` in ``bounds`` (default from
    ``size / 1000`` to ``10 size``, where every grid wave is in deep water). Returns
    ``(H, [(H, misfit), ...])``; ``H`` is ``inf`` when deep water explains it as well as any
    depth: the frames do not determine it (only waves with ``k H`` below ~2 move at a speed that
    depends on ``H``, and in noisy frames their heights may be too uncertain to time them)."""
    kx, ky, keep = mode_grid(heights.shape[-1], size)
    k = np.hypot(kx, ky)
    lo, hi = bounds if bounds is not None else (size / 1000, 10 * size)
    scan = []

    def cost(log_h):
        with jax.enable_x64(True):
            w = np.asarray(jc.dispersion(k, math.exp(log_h), surface_tension), np.float64)
        r = project_on_modes(heights, times, w, keep)[1]
        scan.append((math.exp(log_h), r))
        return r

    # a coarse scan, then golden section around its best point
    grid = np.linspace(math.log(lo), math.log(hi), 13)
    costs = [cost(g) for g in grid]
    i = int(np.argmin(costs))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    phi = (math.sqrt(5) - 1) / 2
    c, d = b - phi * (b - a), a + phi * (b - a)
    fc, fd = cost(c), cost(d)
    for _ in range(24):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - phi * (b - a)
            fc = cost(c)
        else:
            a, c, fc = c, d, fd
            d = a + phi * (b - a)
            fd = cost(d)
    best = math.exp(0.5 * (a + b))
    with jax.enable_x64(True):
        w = np.asarray(jc.dispersion(k, math.inf, surface_tension), np.float64)
    deep = project_on_modes(heights, times, w, keep)[1]
    if deep <= min(fc, fd):
        best = math.inf
    return best, sorted(scan)


@in_precision
def fit_video(
    frames,
    times,
    *,
    size,
    depth,
    ior=1.333,
    sun=(0.0, 0.0, -1.0),
    water_depth=None,
    surface_tension=True,
    grid=None,
    noise=None,
    weight=None,
    psf=0.0,
    levels=None,
    max_steps=30,
    inner=10,
    rtol=1e-3,
    atol=1e-6,
    ftol=0.05,
    tol=0.02,
    dtype=jnp.float32,
    log=None,
    memory_budget=None,
) -> VideoFitResult:
    """Recover a moving (periodic) water surface from a sequence of caustic images.

    **Arguments:**

    - `frames`: ``(T, M, M)`` observed irradiance (any units, each frame its own unknown gain;
      row = y, column = x as in docs/design.md); `times`: ``(T,)`` their times (s), distinct.
    - `size`, `depth`, `ior`, `sun`, `grid`, `noise`, `psf`, `levels`, `max_steps`, `inner`,
      `rtol`, `atol`, `ftol`, `tol`, `dtype`, `log`, `memory_budget`: as for
      :func:`inverse.fit_heights` (the fit's memory is ``T`` single-image fits').
    - `water_depth`: ``H`` of the dispersion relation (m): default `depth` (the floor is the
      pool's bottom); ``math.inf`` for deep water; ``"fit"`` to find it from the frames' motion
      (:func:`fit_water_depth`). `surface_tension`: include the capillary term.
    - `weight`: prior weight; default (with `noise`) the discrepancy weight of one frame times
      ``2 / T`` (each wave's two amplitudes are seen in ``T`` frames, so the noise on them is
      ``T / 2`` times smaller in variance than on one frame's modes), else 1e-6.

    **Returns:** a :class:`VideoFitResult`. ``converged`` as for :func:`inverse.fit_heights`
    (misfit within ``2 noise``, or `tol`).
    """
    t0 = time.perf_counter()
    try:
        stack = np.asarray(frames)
    except Exception:
        raise ValueError("frames must be a (T, M, M) array of images") from None
    if stack.ndim != 3 or stack.shape[0] < 2:
        raise ValueError(f"frames must be a (T, M, M) array of at least 2 images, got shape {stack.shape}")
    imgs = np.stack([check_image(f) for f in stack])
    tt = np.asarray(times, np.float64) if np.ndim(times) == 1 else None
    if tt is None or tt.shape[0] != imgs.shape[0] or not np.all(np.isfinite(tt)) or len(np.unique(tt)) != tt.size:
        raise ValueError(f"times must be {imgs.shape[0]} distinct finite seconds, one per frame")
    size, depth, ior = (_check_scalar(k, v) for k, v in (("size", size), ("depth", depth), ("ior", ior)))
    check_length("size", size)
    check_length("depth", depth)
    check_positive("psf", psf, allow_zero=True)
    fit_depth = isinstance(water_depth, str)
    if fit_depth and water_depth != "fit":
        raise ValueError(f"water_depth must be a depth in metres, inf or 'fit', got {water_depth!r}")
    if water_depth is None:
        water_depth = depth
    elif not fit_depth:
        water_depth = float(water_depth)
        if not water_depth > 0:
            raise ValueError(f"water_depth must be a positive depth in metres, inf or 'fit', got {water_depth!r}")
    nt, res = imgs.shape[0], imgs.shape[1]
    grid = res if grid is None else grid
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)) or grid < 8 or (res % grid and grid % res):
        raise ValueError(f"grid must be an integer >= 8 that divides the image resolution ({res}) or is a multiple of it, got {grid!r}")
    if noise is not None:
        noise = _check_scalar("noise", noise)
    oversample = max(1, res // grid)
    check_memory_budget(f"fitting {nt} frames of a {grid}^2 grid to {res}^2 images",
                        nt * fit_bytes(grid, res, oversample, jnp.dtype(dtype).itemsize),
                        "the number of frames, the image resolution or grid", memory_budget)
    enable_compile_cache()
    say = log or (lambda s: None)
    obs = imgs / imgs.mean(axis=(1, 2), keepdims=True)

    # one frame's discrepancy weight (median over the frames): the linear start's weight, and
    # times 2 / T the fit's default
    lin_w = DEFAULT_WEIGHT if noise is None else float(np.median(
        [discrepancy_weight(o, noise, size=size, depth=depth, ior=ior, sun=sun) for o in obs]))
    if weight is None:
        weight = DEFAULT_WEIGHT if noise is None else lin_w * 2 / nt
    else:
        weight = _check_scalar("weight", weight)
    lin = np.stack([resample_periodic(solve_linear(o, size=size, depth=depth, ior=ior, sun=sun, weight=lin_w), grid)
                    for o in obs])
    scan = None
    if fit_depth:
        water_depth, scan = fit_water_depth(lin, tt, size=size, surface_tension=surface_tension)
        say(f"water depth from the waves' speeds: {water_depth:.4g} m")
    kx, ky, keep = mode_grid(grid, size)
    k = np.hypot(kx, ky)
    with jax.enable_x64(True):  # the frequencies in float64 whatever the fit's precision
        omega = np.asarray(jc.dispersion(k, water_depth, surface_tension), np.float64)
    amps, _ = project_on_modes(lin, tt, omega, keep)

    dx = size / grid
    d_eff = depth * (1 - 1 / ior)
    pre = np.where(keep, dx**2 / (d_eff * np.where(keep, (k * dx) ** 2, 1.0)), 0.0)
    scene = Scene(size, depth, res, ior, tuple(float(v) for v in sun), True, oversample, fast_only=True)
    if any(needs_full_program(scene, jnp.asarray(h, dtype)) for h in frame_heights(amps, omega, tt)):
        scene = scene.full()
    psf_b = blur_matrix(res, psf, True)

    def level(band, sigma, scene):
        lb = blur_matrix(res, sigma, True)
        return VideoProblem(jnp.asarray(lb @ obs @ lb.T, dtype), jnp.asarray(lb @ psf_b, dtype), jnp.asarray(weight, dtype),
                            jnp.asarray(band, dtype), scene, jnp.asarray(tt, dtype), jnp.asarray(omega, dtype),
                            jnp.asarray(pre, dtype))

    fit = run_levels(level_plan(grid, res, levels), level, amps, scene, fn=_video_fn, rtol=rtol, atol=atol, ftol=ftol,
                     inner=inner, max_steps=max_steps, log=say, t0=t0)
    if fit.result == optx.RESULTS.nonfinite and fit.level_steps == 1 and fit.last is None:
        raise_refused(1)
    amps, last, steps_total = fit.x, fit.last, fit.steps

    h = frame_heights(amps, omega, tt)
    raw = np.asarray(last[1], np.float64) if last is not None else np.stack(
        [np.asarray(fit.problem.scene.render(jnp.asarray(x, dtype)).irradiance, np.float64) for x in h])
    r = psf_b @ raw @ psf_b.T
    gains = np.array([float(gain_offset(ri, oi, offset=False)[0]) for ri, oi in zip(r, imgs)])
    rendered = gains[:, None, None] * r
    misfit = float(np.sqrt(np.mean(((rendered - imgs) / imgs.mean(axis=(1, 2), keepdims=True)) ** 2)))
    converged, message = verdict(fit.result, misfit, 2 * noise if noise is not None else tol, steps_total,
                                 " (wrong size/depth/water depth, a surface the wave model cannot hold, or a local minimum)")
    history = fit.history
    return VideoFitResult(h, amps, omega, float(water_depth), rendered, misfit, converged, message, history, steps_total,
                          time.perf_counter() - t0, float(weight), gains, scan)


def video_case(n: int = 128, frames: int = 16, *, seed: int = 0, size: float = 1.0, depth: float = 0.3, contrast: float = 0.2,
               fps: float = 24.0, waves: int = 40, noise: float = 0.0, oversample: int = 2):
    """A test sequence of a moving surface (benchmarks, tests, examples).

    ``waves`` random travelling waves (integer wave numbers up to ``n / 8`` per ``2 pi /
    size``, amplitudes ~ 1/k^2, random phases, scaled to an RMS linear contrast ``contrast``)
    moving by the dispersion relation in water of depth `depth` (a :class:`jaxcaustics.SineSeries`),
    rendered by :func:`jaxcaustics.caustic_frames` on a mesh `oversample` times finer than the
    ``n x n`` map (an independent discretisation of the analytic surface), at ``frames`` times
    ``f / fps``; white Gaussian noise of standard deviation ``noise`` times each frame's mean. Returns ``(observed,
    times, heights, series)``: ``(T, n, n)`` images, ``(T,)`` s, the true heights ``(T, n, n)``
    (m, mean 0) and the series."""
    rng = np.random.default_rng(seed)
    kmax = max(2, n // 8)
    ks: set = set()
    while len(ks) < waves:
        k = tuple(int(v) for v in rng.integers(-kmax, kmax + 1, 2))
        if k != (0, 0) and k[0] ** 2 + k[1] ** 2 <= kmax**2:
            ks.add(k)
    ix, iy = (np.array(c, float) for c in zip(*sorted(ks)))
    kx, ky = 2 * np.pi * ix / size, 2 * np.pi * iy / size
    kk = np.hypot(kx, ky)
    amp = rng.uniform(0.5, 1.0, waves) / kk**2
    phase = rng.uniform(0, 2 * np.pi, waves)
    amp *= contrast / np.sqrt(0.5 * np.sum((depth * (1 - 1 / 1.333) * kk**2 * amp) ** 2))
    series = jc.SineSeries(*(jnp.asarray(a, float) for a in (amp, kx, ky, phase)), size=size, resolution=oversample * n,
                           water_depth=depth)
    times = np.arange(frames) / fps
    clean = jc.caustic_frames(series, times, depth=depth, resolution=n)
    heights = np.stack([np.asarray(series.at(t).sample(n), np.float64) for t in times])
    heights -= heights.mean(axis=(1, 2), keepdims=True)
    observed = clean + noise * clean.mean(axis=(1, 2), keepdims=True) * rng.standard_normal(clean.shape) if noise else clean
    return observed, times, heights, series
