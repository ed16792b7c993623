"""The description of a height fit (:class:`Problem`) and its misfit.

A :class:`Problem` (the ``args`` of the solvers' residual function, one ``eqx.Module``) holds

- the geometry: the forward :class:`inverse.Scene` (square, depth, index, sun, resolution);
- the unknowns: the parameterisation `param` and the coarse-to-fine level's `band`;
- the camera model (:class:`Camera`): per pixel ``observed ≈ (gain · B E Bᵀ)^(1/γ) + offset``,
  ``E`` the caustic map, ``B`` the camera blur, with a mask of valid pixels;
- the prior (:class:`Prior`): the smoothness weight and the minimum-norm weights.

Each piece of the model is one field and one function (``Camera.image``, ``Prior.residual``);
:func:`residual_terms` puts them together. The driver (:mod:`inverse._driver`) steps the solver
on one such problem per level.

For a given render the least-squares gain and offset are a 2x2 linear solve, so they are
eliminated (variable projection, Golub & Pereyra 1973): the data residual is the misfit that
remains after the best gain and offset, and its derivatives are those of the projected problem.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxcaustics.internal import check_integer, check_positive_number

from ._forward import Scene, forward_map


def _safe_div(a, b, xp=jnp):
    ok = b > 0
    return xp.where(ok, a / xp.where(ok, b, 1.0), 0.0)


def gain_offset(rendered, observed, mask=None, *, offset=True):
    """Least-squares ``(gain, offset)`` with ``observed ≈ gain * rendered + offset``.

    **Arguments:**

    - `rendered`, `observed`: arrays of the same shape (any units).
    - `mask`: optional weights of the same shape (1 = valid pixel, 0 = ignored).
    - `offset`: if False the offset is fixed at 0 and only the gain is fitted. May be a
      boolean array (traced), so one compiled fit serves both cases.

    **Returns:** scalars ``(gain, offset)``. A constant render (no contrast) gives
    ``gain = mean(observed) / mean(rendered)`` with ``offset = 0`` when ``offset=False``,
    and ``gain = 0, offset = mean(observed)`` otherwise; never NaN. NumPy inputs (no JAX
    array among them) are computed with NumPy.
    """
    xp = jnp if any(isinstance(a, jax.Array) for a in (rendered, observed, mask, offset)) else np
    rendered = xp.asarray(rendered)
    w = xp.ones_like(rendered) if mask is None else xp.asarray(mask, rendered.dtype)
    zero = xp.zeros((), rendered.dtype)
    g0 = _safe_div(xp.sum(w * rendered * observed), xp.sum(w * rendered * rendered), xp)
    if offset is False:
        return g0, zero
    sw = xp.sum(w)
    mr = _safe_div(xp.sum(w * rendered), sw, xp)
    mo = _safe_div(xp.sum(w * observed), sw, xp)
    dr = rendered - mr
    g1 = _safe_div(xp.sum(w * dr * (observed - mo)), xp.sum(w * dr * dr), xp)
    if offset is True:
        return g1, mo - g1 * mr
    flag = xp.asarray(offset, bool)
    return xp.where(flag, g1, g0), xp.where(flag, mo - g1 * mr, zero)


def projected_residual(rendered, observed, mask=None, *, offset=True):
    """Residual ``gain * rendered + offset - observed`` (times ``mask``) at the best gain and
    offset of :func:`gain_offset`; same shape as the inputs."""
    g, c = gain_offset(rendered, observed, mask, offset=offset)
    r = g * rendered + c - observed
    return r if mask is None else r * jnp.asarray(mask, r.dtype)


def blur_matrix(n: int, sigma: float, periodic: bool = True) -> np.ndarray:
    """``(n, n)`` matrix of a normalised 1-D Gaussian blur of ``sigma`` pixels (a camera PSF):
    ``B @ img @ B.T`` blurs an image. Periodic wraps; otherwise each row is renormalised over
    the pixels inside the image. ``sigma = 0`` gives the identity."""
    n = check_integer("n", n, 1)
    if sigma != 0:
        sigma = check_positive_number("sigma", sigma)
    if sigma == 0:
        return np.eye(n)
    d = np.arange(n)[:, None] - np.arange(n)[None, :]
    if periodic:
        d = (d + n // 2) % n - n // 2
    b = np.exp(-0.5 * (d / sigma) ** 2)
    return b / b.sum(axis=1, keepdims=True)


def smoothness(heights, size: float, depth: float, ior: float, periodic: bool = True):
    """Prior residual ``D dx² L(L h)`` (dimensionless), ``D = depth (1 - 1/n)``, ``L`` the
    5-point Laplacian on the heights' own grid (spacing ``dx = size / N``). ``D L h`` is the
    linear model's relative contrast, so the prior penalises the contrast's curvature per
    pixel: mode ``k`` of the linear solution is damped by ``1 / (1 + lambda (k dx)^4)`` at
    small ``k dx``. (A first-order prior on the contrast's gradient, ``(k dx)^2``, let through
    the noise between the signal's wave numbers and the pixel scale: weak case, 1 % noise,
    heights 5.3 % against 2.6 % with this one.) Returns ``(N, N)``; bounded fields use
    mirrored (Neumann) edges for both Laplacians."""
    n = heights.shape[0]
    dx = size / n

    def lap(f):  # 5-point Laplacian times dx^2
        if periodic:
            return jnp.roll(f, 1, 0) + jnp.roll(f, -1, 0) + jnp.roll(f, 1, 1) + jnp.roll(f, -1, 1) - 4 * f
        fp = jnp.pad(f, 1, mode="edge")
        return fp[:-2, 1:-1] + fp[2:, 1:-1] + fp[1:-1, :-2] + fp[1:-1, 2:] - 4 * f

    return depth * (1 - 1 / ior) * lap(lap(heights)) / dx**2


def encode(e, gamma):
    """``e ** (1 / gamma)`` for an irradiance map ``e`` (any units, ``>= 0``) and a camera
    exponent ``gamma > 0``; 0 where ``e <= 0`` (shadows). NumPy or JAX (traced ``gamma``
    included). Double ``where``: the power of a zero pixel is never formed, so values and
    gradients (in ``e`` and ``gamma``) stay finite there (the gradient of a zero pixel is 0)."""
    xp = jnp if any(isinstance(a, jax.Array) for a in (e, gamma)) else np
    pos = e > 0
    safe = xp.where(pos, e, 1.0)
    return xp.where(pos, safe ** (1 / gamma), 0.0).astype(e.dtype)


class Camera(eqx.Module):
    """The camera model: per pixel ``observed ≈ G · S (B E Bᵀ)^(1/γ) Sᵀ + c``.

    ``E`` is the caustic map (W/m², E0 = 1), ``G`` and ``c`` the gain and offset in closed form
    (:func:`gain_offset`; ``G = gain^(1/γ)`` of the model ``(gain E)^(1/γ) + offset``).

    - `psf`: ``(M, M)`` blur ``B`` of the irradiance (:func:`blur_matrix`: the lens's PSF), or None.
    - `mask`: ``(M, M)`` pixel weights (1 valid, 0 ignored), or None.
    - `offset`: fit ``c`` too (else 0); a boolean array, so one compiled step serves both.
    - `gamma`: a fixed exponent ``γ`` (scalar array), or None: linear (``γ = 1``, no power taken).
    - `free_gamma`: ``γ`` is an unknown of the fit (static; the solver's unknowns are then
      ``(heights' unknowns, log γ)``, see :meth:`Problem.unknowns`) instead of `gamma`.
    - `smooth`: ``(M, M)`` blur ``S`` of the encoded image (a coarse-to-fine level's blur,
      which the observation gets too), or None. For a linear camera the two blurs commute, and
      the fit folds the level's into `psf`.
    """

    psf: jnp.ndarray | None = None
    mask: jnp.ndarray | None = None
    offset: jnp.ndarray | bool = False
    gamma: jnp.ndarray | None = None
    smooth: jnp.ndarray | None = None
    free_gamma: bool = eqx.field(static=True, default=False)

    def image(self, raw, gamma=None):
        """The model image before gain and offset, ``S (B raw Bᵀ)^(1/γ) Sᵀ``, ``γ`` = `gamma`
        (the fit's unknown) or the fixed one (None: linear). NumPy or JAX."""
        e = raw if self.psf is None else self.psf @ raw @ self.psf.T
        g = self.gamma if gamma is None else gamma
        if g is not None:
            e = encode(e, g)
        return e if self.smooth is None else self.smooth @ e @ self.smooth.T

    def residual(self, raw, observed, gamma=None):
        """:func:`projected_residual` of the model image of ``raw`` against ``observed``."""
        return projected_residual(self.image(raw, gamma), observed, self.mask, offset=self.offset)

    def fitted(self, raw, observed, gamma=None):
        """``(rendered, G, c)``: the model image of ``raw`` times the closed-form gain ``G``
        plus offset ``c`` (image units), for host-side results (NumPy arrays: NumPy)."""
        m = self.image(raw, gamma)
        g, c = gain_offset(m, observed, self.mask, offset=self.offset)
        return g * m + c, g, c


class Prior(eqx.Module):
    """The prior on the heights (dimensionless residuals, summed in squares with the data's).

    With a power-law camera it acts on ``h / γ``, the heights as the encoded image's contrast
    shows them (to first order a power law only divides the contrast by ``γ``; the unknowns of
    :meth:`Problem.heights`): its weights are then the encoded image's own, and it is neutral
    along the trade-off of ``γ`` with the heights' amplitude, which the image determines only
    at second order in the contrast (a prior on ``h`` itself pulled ``γ`` down with the
    amplitude: 1.93 against 2.14 on the 8-bit sRGB image of ``tests/test_response.py``, heights
    11.5 % against 2.2 % off).

    - `weight`: ``lambda`` of the smoothness residual ``sqrt(lambda) D dx² L(L h)`` (:func:`smoothness`).
    - `norm_weight`: weights ``mu_k`` (1/m², a scalar or ``(N, N)`` in ``np.fft.fft2`` order,
      symmetric in ``k``) of the minimum-norm term ``sum_k mu_k |h_k|²`` on the heights'
      orthonormal Fourier modes (a scalar: ``mu |h|²`` summed over the samples), or None (no such
      term: the residual is ``(N, N)``; with it ``(2, N, N)``: smoothness, then
      ``ifft2(sqrt(mu) fft2(h))``).
    """

    weight: jnp.ndarray
    norm_weight: jnp.ndarray | None = None

    def residual(self, h, scene: Scene, gamma=None):
        """The residual of heights `h` (m) in `scene`; `gamma`: the camera's exponent (None: linear)."""
        prior = jnp.sqrt(self.weight) * smoothness(h, scene.size, scene.depth, scene.ior, scene.periodic)
        if self.norm_weight is not None:  # the minimum-norm term beside it (real: the weights are even in k)
            norm = jnp.fft.ifft2(jnp.sqrt(self.norm_weight) * jnp.fft.fft2(h)).real.astype(h.dtype)
            prior = jnp.stack([prior, norm])
        return prior if gamma is None else prior / gamma


class Problem(eqx.Module):
    """A height fit (one coarse-to-fine level of it): the data, geometry, camera and prior.

    - `observed`: ``(M, M)`` image divided by its mean (blurred like the model on a level).
    - `scene`: the forward :class:`Scene` (geometry); `param`: the heights' parameterisation.
    - `camera`: the :class:`Camera` model; `prior`: the :class:`Prior`.
    - `band`: ``(N, N)`` Fourier mask applied to the heights' unknowns before the
      parameterisation (coarse-to-fine continuation with one compiled step), or None.

    The solver's unknowns ``y`` are the parameterisation's (an array), or ``(that, log γ)``
    when the camera's exponent is free (:meth:`unknowns`).
    """

    observed: jnp.ndarray
    scene: Scene
    param: eqx.Module
    camera: Camera
    prior: Prior
    band: jnp.ndarray | None = None

    def unknowns(self, y):
        """``(heights' unknowns, γ)`` of ``y``: ``γ`` the camera's exponent, free (from ``y``) or
        fixed; None for a linear camera."""
        if self.camera.free_gamma:
            return y[0], jnp.exp(y[1])
        return y, self.camera.gamma

    def heights(self, y):
        """Heights (m) of the unknowns ``y`` (band-limited by `band` when given). With a
        power-law camera the parameterisation gives ``h / γ`` (the heights as the encoded
        image's contrast shows them, to first order): changing ``γ`` at fixed unknowns then
        moves along the trade-off of ``γ`` with the amplitude, and the solver's ``γ`` step
        follows the second-order contrast that determines it (with ``h`` itself as unknowns
        LM crept along that valley: ``γ`` 1.99 of 2.2 after 50 steps)."""
        y, gamma = self.unknowns(y)
        if self.band is not None:
            y = jnp.fft.ifft2(jnp.fft.fft2(y) * self.band).real.astype(y.dtype)
        h = self.param.heights(y)
        return h if gamma is None else gamma * h

    def render(self, y):
        """The model image of ``y`` before gain and offset (:meth:`Camera.image`)."""
        return self.camera.image(forward_map(self.heights(y), self.scene), self.unknowns(y)[1])

    def to_params(self, x):
        """Host side: the unknowns of ``x = (heights, log_gamma)`` (m, ``(N, N)`` NumPy; the
        camera's ``log γ``, used when it is free) in the problem's dtype."""
        h, log_gamma = x
        dtype = self.observed.dtype
        if self.camera.free_gamma:
            log_gamma = np.asarray(log_gamma, dtype)
            return self.param.to_params((np.asarray(h) / np.exp(log_gamma)).astype(dtype)), log_gamma
        if self.camera.gamma is not None:
            h = np.asarray(h) / np.asarray(self.camera.gamma)
        return self.param.to_params(np.asarray(h).astype(dtype))

    def carry(self, y, last):
        """Host side: ``(heights, log_gamma)`` of the unknowns ``y`` at the end of a level (the
        next level starts from exactly these): the solver's own heights ``last[0]`` when it
        has them. ``log_gamma`` is None unless the camera's exponent is free."""
        h = np.asarray(self.heights(y) if last is None else last[0], np.float64)
        return h, (np.asarray(y[1]) if self.camera.free_gamma else None)


def residuals(y, problem: Problem):
    """optimistix objective ``fn(y, args)``: ``(data, prior)`` residuals of the unknowns ``y``.

    ``data = G · model + c - observed`` per pixel at the closed-form gain (and offset) of the
    :class:`Camera`, the observation being in units of its mean (so ``data`` is a relative
    misfit); ``prior`` the :class:`Prior`'s residual (``sqrt(lambda) * smoothness(heights)``,
    stacked with the minimum-norm residual when there is one). The loss is ``(|data|² +
    |prior|²) / 2``: with the heights grid as fine as the image, ``lambda`` weighs the prior per
    sample against the misfit per pixel. Reverse-mode differentiable (:func:`inverse.forward_map`).
    """
    h = problem.heights(y)
    return _terms(problem, h, forward_map(h, problem.scene), problem.unknowns(y)[1])


def residual_terms(y, problem: Problem):
    """``((data, prior), (heights, raw, refused, incomplete))``: the :func:`residuals` of ``y``,
    the heights, the unblurred map they came from, the renderer's ``refused`` flags and
    whether a ``fast_only`` scene's program left out light the map needed (what the fits'
    solver keeps at each point). Rendered without host-callback checks: where the model
    refuses the heights (:func:`jaxcaustics.render`'s checks) the data residual is NaN, so the
    solver rejects such a trial point (and the fit reports it if it is the first)."""
    s = problem.scene
    h = problem.heights(y)
    res = s.render(h, checks=False)
    data, prior = _terms(problem, h, res.irradiance, problem.unknowns(y)[1])
    data = jnp.where(res.refused != 0, jnp.nan, data)
    incomplete = jnp.zeros((), bool) if res.incomplete is None else res.incomplete
    return (data, prior), (h, res.irradiance, res.refused, incomplete)


def _terms(problem: Problem, h, raw, gamma):
    return problem.camera.residual(raw, problem.observed, gamma), problem.prior.residual(h, problem.scene, gamma)


def solver_residuals(y, problem: Problem):
    """The least-squares solvers' residual function: ``(data, prior)`` and, as aux, the
    heights, the unblurred map, the RMS data misfit (read from the state, no extra render) and
    the renderer's refused and incomplete flags."""
    (data, prior), (h, raw, refused, incomplete) = residual_terms(y, problem)
    mask = problem.camera.mask
    count = data.size if mask is None else jnp.sum(mask)
    return (data, prior), (h, raw, jnp.sqrt(jnp.sum(data * data) / count), refused, incomplete)


def solver_loss(y, problem: Problem):
    """L-BFGS objective: :func:`loss` from :func:`residual_terms` (no host callback; NaN where
    the model refuses the heights, so the fit keeps its last finite iterate)."""
    return half_sum_of_squares(*residual_terms(y, problem)[0]), None


def misfit(y, problem: Problem):
    """RMS of the data residual over the valid pixels (relative to the image mean)."""
    data, _ = residuals(y, problem)
    mask = problem.camera.mask
    count = data.size if mask is None else jnp.sum(mask)
    return jnp.sqrt(jnp.sum(data * data) / count)


def loss(y, problem: Problem):
    """Scalar objective ``(|data|² + |prior|²) / 2`` of :func:`residuals` (for BFGS)."""
    return half_sum_of_squares(*residuals(y, problem))


def half_sum_of_squares(data, prior):
    """``(|data|² + |prior|²) / 2``: the scalar objective of the residual terms."""
    return 0.5 * (jnp.sum(data * data) + jnp.sum(prior * prior))
