"""Pieces of the image misfit shared by every fit: unknown gain and offset in closed form.

The camera is modelled as ``observed ≈ gain * rendered + offset`` per pixel. For a given
render the least-squares ``gain, offset`` are a 2x2 linear solve, so they are eliminated
(variable projection, Golub & Pereyra 1973): the residual below is the misfit that remains
after the best gain and offset, and its derivatives are those of the projected problem.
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


class Problem(eqx.Module):
    """One fit level: the data (``args`` of the optimistix objective) and its static set-up.

    - `observed`: ``(M, M)`` image divided by its mean; `mask`: ``(M, M)`` weights or None.
    - `blur`: ``(M, M)`` PSF matrix of :func:`blur_matrix` or None.
    - `weight`: prior weight ``lambda`` (scalar array).
    - `band`: ``(N, N)`` Fourier mask applied to the unknowns before the parameterisation
      (coarse-to-fine continuation with one compiled step), or None.
    - `scene`: the forward :class:`Scene`; `param`: the parameterisation.
    - `offset`: fit an image offset as well as the gain (boolean array).
    - `norm_weight`: weights ``mu_k`` (1/m², a scalar or ``(N, N)`` in ``np.fft.fft2`` order,
      symmetric in ``k``) of the minimum-norm term ``sum_k mu_k |h_k|²`` on the heights'
      orthonormal Fourier modes (a scalar: ``mu |h|²`` summed over the samples) beside the
      smoothness prior, or None (no such term: the prior residual is ``(N, N)``; with it
      ``(2, N, N)``: smoothness, then ``ifft2(sqrt(mu) fft2(h))``).
    """

    observed: jnp.ndarray
    mask: jnp.ndarray | None
    blur: jnp.ndarray | None
    weight: jnp.ndarray
    band: jnp.ndarray | None
    scene: Scene
    param: eqx.Module
    offset: jnp.ndarray = eqx.field(converter=jnp.asarray, default=False)
    norm_weight: jnp.ndarray | None = None

    def heights(self, y):
        """Heights (m) of the unknowns ``y`` (band-limited by `band` when given)."""
        if self.band is not None:
            y = jnp.fft.ifft2(jnp.fft.fft2(y) * self.band).real.astype(y.dtype)
        return self.param.heights(y)

    def render(self, y):
        r = forward_map(self.heights(y), self.scene)
        return r if self.blur is None else self.blur @ r @ self.blur.T


def residuals(y, problem: Problem):
    """optimistix objective ``fn(y, args)``: ``(data, prior)`` residuals of the unknowns ``y``.

    ``data = gain * render + offset - observed`` per pixel at the closed-form gain (and
    offset), the observation being in units of its mean (so ``data`` is a relative misfit);
    ``prior = sqrt(lambda) * smoothness(heights)``, stacked with the minimum-norm residual
    ``ifft2(sqrt(mu) fft2(heights))`` when the problem has a `norm_weight` ``mu``. The loss is
    ``(|data|² + |prior|²) / 2``: with the heights grid as fine as the image, ``lambda`` weighs
    the prior per sample against the misfit per pixel. Reverse-mode differentiable
    (:func:`inverse.forward_map`).
    """
    h = problem.heights(y)
    return _terms(problem, h, forward_map(h, problem.scene))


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
    data, prior = _terms(problem, h, res.irradiance)
    data = jnp.where(res.refused != 0, jnp.nan, data)
    incomplete = jnp.zeros((), bool) if res.incomplete is None else res.incomplete
    return (data, prior), (h, res.irradiance, res.refused, incomplete)


def _terms(problem: Problem, h, raw):
    s = problem.scene
    rendered = raw if problem.blur is None else problem.blur @ raw @ problem.blur.T
    data = projected_residual(rendered, problem.observed, problem.mask, offset=problem.offset)
    prior = jnp.sqrt(problem.weight) * smoothness(h, s.size, s.depth, s.ior, s.periodic)
    if problem.norm_weight is not None:  # the minimum-norm term beside it (real: the weights are even in k)
        norm = jnp.fft.ifft2(jnp.sqrt(problem.norm_weight) * jnp.fft.fft2(h)).real.astype(h.dtype)
        prior = jnp.stack([prior, norm])
    return data, prior


def misfit(y, problem: Problem):
    """RMS of the data residual over the valid pixels (relative to the image mean)."""
    data, _ = residuals(y, problem)
    count = data.size if problem.mask is None else jnp.sum(problem.mask)
    return jnp.sqrt(jnp.sum(data * data) / count)


def loss(y, problem: Problem):
    """Scalar objective ``(|data|² + |prior|²) / 2`` of :func:`residuals` (for BFGS)."""
    return half_sum_of_squares(*residuals(y, problem))


def half_sum_of_squares(data, prior):
    """``(|data|² + |prior|²) / 2``: the scalar objective of the residual terms."""
    return 0.5 * (jnp.sum(data * data) + jnp.sum(prior * prior))
