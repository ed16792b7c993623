"""What the image determines: the posterior spread of fitted heights and the resolved band.

The fit minimises ``(|data|² + lambda |p h|² + sum_k mu_k |h_k|²) / 2`` (:mod:`inverse._objective`;
data relative to the image mean per pixel, the curvature prior per height sample, the
minimum-norm term on the orthonormal Fourier modes ``h_k = fft2(h, norm="ortho")[k]``, m). Read as a
Gaussian posterior for white image noise of standard deviation ``sigma`` (relative to the image
mean) per pixel, its covariance is ``sigma² (Jᵀ J + lambda Pᵀ P + diag(mu))⁻¹``, ``J`` the
Jacobian of the data residual at the solution (the Gauss-Newton curvature).

In the weak-refraction model (:mod:`inverse._linear`) ``J`` is diagonal in Fourier space, and so
are the prior terms, so the covariance is too:

    var(h_k) = sigma² / (d_k + lambda p_k² + mu_k),   d_k = (M/N)² |a(k) B(k) G(k)|² mean(w²),

``a`` the weak symbol under the fit's sun (:func:`inverse._linear.weak_symbol`), ``B`` the
transfer function of the ``M``-pixel image's box, ``G`` that of the camera blur (`psf`), ``w`` the
mask, ``(M/N)²`` the image's pixels per height sample (each sees the mode), ``p_k²`` the
smoothness symbol on the ``N`` grid (:func:`inverse._linear.smoothness_symbol`), ``lambda`` and
``mu_k`` exactly the fit's weights. It is stationary: every height sample has the same variance,
the mean of ``var(h_k)`` over the modes.

The posterior leaves out the prior's bias on the true heights: where the curvature prior is
stronger than the image's own spectrum warrants (Morozov's weight from the linear model, under a
``k^8`` prior, at the top of the resolved band), the actual error exceeds it (measured up to 2.8x
in octaves where the prior shrinks the modes by 40-90 %). :func:`mode_error` adds that bias for
the power the image shows in each ring of wave numbers (:func:`inverse._linear.ring_power`): it
is the calibrated one there (0.66-1.7x per band inside the resolved band in the tests and the
example, ``examples/uncertainty.py``).

Beyond the weak regime the same diagonal is used, not the curvature of the actual ``J``. On 64²
fits to noisy moderate and strong images (1 m square, random waves, floor at 0.8 and 1.6 first
focal depths, 1 % and 3 % noise, rendered by the fit's own model) the actual RMS error was 0.83 to
1.29 times ``height_std``; per octave within 1.5x in the moderate case, up to 5.5x under at 53-104
rad/m in the strong one (the fit's own nonlinear error there: the noise-free strong image is fitted
to 1.1 %). A randomized estimate with the actual ``J`` (8 probes, each a preconditioned LSMR solve
with the fit's J v and Jᵀ u; 32² strong case) came out 1.19x under with 40 LSMR iterations and
2.6x under with 10, against 1.08x for the diagonal, and needs a second compiled program. The
spread covers the image noise only: not the forward model's own discretisation error
(``oversample``), nor a fit stopped in a local minimum. Bounded fields (mirrored prior) and masks
are treated as periodic and unmasked apart from ``mean(w²)``.
"""

from __future__ import annotations

import itertools

import numpy as np

from ._linear import _k, rings, smoothness_symbol, weak_symbol

UNDETERMINED_WARNING = 0.1  # warn when this fraction of the fitted height variance lies outside the resolved band
OVERFIT = 1.15  # warn when the fit's residual exceeds the noise by this factor (signal held back by the prior)


def data_precision(grid: int, resolution: int, *, size: float, depth: float, ior: float, sun, psf: float = 0.0,
                   mask=None) -> np.ndarray:
    """``d_k`` (module docstring): the diagonal of ``Jᵀ J`` per unit noise variance in the
    ``grid``'s orthonormal Fourier basis, ``(grid, grid)`` in ``np.fft.fft2`` order, 1/m², for a
    ``resolution``-pixel image of side `size` (m), floor `depth` (m), `sun` the direction of
    travel, `psf` the Gaussian blur (image pixels), `mask` the ``(M, M)`` pixel weights."""
    kx, ky = _k(grid, size)
    dx = size / resolution
    box = np.sinc(kx * dx / (2 * np.pi)) * np.sinc(ky * dx / (2 * np.pi))
    blur = np.exp(-0.5 * (psf * dx) ** 2 * (kx**2 + ky**2))
    w2 = 1.0 if mask is None else float(np.mean(np.asarray(mask, np.float64) ** 2))
    return (resolution / grid) ** 2 * np.abs(weak_symbol(kx, ky, depth, ior, sun) * box * blur) ** 2 * w2


def prior_precision(grid: int, *, size: float, depth: float, ior: float, weight: float, min_norm) -> np.ndarray:
    """``lambda p_k² + mu_k`` per unit noise variance, ``(grid, grid)``, 1/m²: the fit's smoothness
    prior (weight ``lambda``) and minimum-norm term (weights ``mu_k``, 1/m², a scalar or
    ``(grid, grid)``) in the same basis."""
    return weight * smoothness_symbol(grid, size, depth, ior) + min_norm


def mode_std(data, prior, noise: float) -> np.ndarray:
    """``sqrt(noise² / (data + prior))`` (m) per mode: the posterior standard deviation; 0 for the
    mean (fixed at 0), ``inf`` for a mode that neither data nor prior constrain."""
    den = data + prior
    ok = den > 0
    var = np.where(ok, noise**2 / np.where(ok, den, 1.0), np.inf)
    var[0, 0] = 0.0
    return np.sqrt(var)


def mode_error(data, prior, noise: float, power) -> np.ndarray:
    """Expected RMS error (m) per mode of the fit's estimate ``d / (d + r)`` times the data mode
    (``d`` = `data`, ``r`` = `prior`) for a true mode of power `power` (m², per mode):
    ``sqrt(noise² d / (d + r)² + (r / (d + r))² power)``, the noise it lets through plus the
    prior's bias. With ``r`` at the Wiener level ``noise² / power`` it is :func:`mode_std`; where
    the prior is stronger (over-smoothing) it is larger. 0 for the mean, ``inf`` where ``d + r = 0``."""
    den = data + prior
    ok = den > 0
    safe = np.where(ok, den, 1.0)
    var = np.where(ok, noise**2 * data / safe**2 + (prior / safe) ** 2 * power, np.inf)
    var[0, 0] = 0.0
    return np.sqrt(var)


def resolved_band(data, prior, size: float):
    """The band of wave numbers (rad/m) over which the data dominate the prior, or None.

    Ring ``j`` holds the modes with ``round(|k| / dk) = j`` (``dk = 2 pi / size``); it is resolved
    where its summed data precision exceeds its summed prior precision (``sum d_k > sum (lambda
    p_k² + mu)``: the posterior mean there follows the image more than the prior). The band is
    the contiguous run of resolved rings around the ring of the largest ratio, returned as
    ``(k_lo, k_hi) = ((j_lo - 1/2) dk, (j_hi + 1/2) dk)``; a mode lies in it when ``k_lo <= |k| <
    k_hi``. None when no ring is resolved."""
    ring, dk = rings(data.shape[0], size), 2 * np.pi / size
    d = np.bincount(ring.ravel(), data.ravel())
    p = np.bincount(ring.ravel(), prior.ravel())
    ok = d > p
    ok[0] = False
    if not ok.any():
        return None
    pos = p > 0
    ratio = np.where(ok, np.where(pos, d / np.where(pos, p, 1.0), np.inf), -1.0)
    lo = hi = int(np.argmax(ratio))
    while lo > 1 and ok[lo - 1]:
        lo -= 1
    while hi + 1 < ok.size and ok[hi + 1]:
        hi += 1
    return (float((lo - 0.5) * dk), float((hi + 0.5) * dk))


def in_band(n: int, size: float, band) -> np.ndarray:
    """``(n, n)`` booleans: the modes with ``band[0] <= |k| < band[1]`` (none if `band` is None)."""
    if band is None:
        return np.zeros((n, n), bool)
    kx, ky = _k(n, size)
    k = np.hypot(kx, ky)
    return (k >= band[0]) & (k < band[1])


def undetermined_fraction(heights, band, size: float) -> float:
    """Fraction of the variance of `heights` (m, ``(N, N)``, periodic) in modes outside `band`
    (the mean excluded); 0 for a flat field."""
    h = np.asarray(heights, np.float64)
    power = np.abs(np.fft.fft2(h)) ** 2
    power[0, 0] = 0.0
    total = power.sum()
    outside = power[~in_band(h.shape[0], size, band)].sum()
    return float(outside / total) if total > 0 else 0.0


def band_rms(values, size: float, edges) -> np.ndarray:
    """RMS of per-mode `values` (``(N, N)``, ``np.fft.fft2`` order) over the modes whose ``|k|``
    (rad/m) lies in each band ``[edges[i], edges[i+1])``; NaN for an empty band."""
    v = np.abs(np.asarray(values))
    kx, ky = _k(v.shape[0], size)
    k = np.hypot(kx, ky)
    out = []
    for lo, hi in itertools.pairwise(edges):
        sel = (k >= lo) & (k < hi)
        out.append(np.sqrt(np.mean(v[sel] ** 2)) if sel.any() else np.nan)
    return np.array(out)


def spread(heights, *, resolution: int, size: float, depth: float, ior: float, sun, noise: float, weight: float,
           min_norm, power=None, psf: float = 0.0, mask=None, misfit: float | None = None) -> dict:
    """The uncertainty fields of :class:`inverse.FitResult` for fitted `heights` (``(N, N)``, m).

    `noise`: the image noise relative to the image mean; `weight`, `min_norm`, `psf`, `mask`: as
    the fit used them (module docstring); `power`: per ring (:func:`inverse._linear.rings`) the
    height power per orthonormal mode of the ``resolution`` grid the image shows (m²; the fit
    passes the estimate, :func:`inverse._linear.ring_power`), for `mode_error`
    (None: 0); `misfit`: the fit's final RMS misfit (a residual above ``OVERFIT`` times `noise`
    is signal the prior held back: warned).

    **Returns:** a dict of ``height_std`` (``(N, N)``, m), ``mode_std`` and ``mode_error``
    (``(N, N)``, m, ``np.fft.fft2`` order, of the orthonormal coefficients; ``mean(mode_std²) =
    height_std²``), ``resolved_band`` (rad/m or None), ``undetermined_fraction`` and ``warning``
    (``""`` or why the heights are not what the image shows).
    """
    n = np.shape(heights)[0]
    d = data_precision(n, resolution, size=size, depth=depth, ior=ior, sun=sun, psf=psf, mask=mask)
    p = prior_precision(n, size=size, depth=depth, ior=ior, weight=weight, min_norm=min_norm)
    ms = mode_std(d, p, noise)
    ring = rings(n, size)
    pw = np.zeros(ring.max() + 1)
    if power is not None:
        m = min(pw.size, np.size(power))
        pw[:m] = (n / resolution) ** 2 * np.asarray(power, np.float64)[:m]  # per mode of the height grid
    band = resolved_band(d, p, size)
    frac = undetermined_fraction(heights, band, size)
    warnings = []
    if band is None:
        warnings.append("no wave number is resolved: the image does not determine the heights above its noise")
    elif frac > UNDETERMINED_WARNING:
        warnings.append(f"{frac:.0%} of the fitted height variance lies outside the resolved band "
                        f"{band[0]:.3g}-{band[1]:.3g} rad/m: the image does not determine it")
    if misfit is not None and misfit > OVERFIT * noise:
        warnings.append(f"the residual ({misfit:.3g}) exceeds the noise ({noise:.3g}) by {misfit / noise - 1:.0%}: "
                        "the prior holds back signal (its bias is in mode_error, not in height_std)")
    return {
        "height_std": np.full((n, n), np.sqrt(np.mean(ms**2))),
        "mode_std": ms,
        "mode_error": mode_error(d, p, noise, pw[ring]),
        "resolved_band": band,
        "undetermined_fraction": frac,
        "warning": "; ".join(warnings),
    }


def summary(result, warning: bool = True) -> str:
    """One line on what the image determines in a :class:`inverse.FitResult` (with its warning,
    if any, unless ``warning=False``)."""
    if result.height_std is None:
        return "uncertainty: not computed"
    std = float(np.sqrt(np.mean(result.height_std**2)))
    err = float(np.sqrt(np.mean(result.mode_error**2)))
    band = result.resolved_band
    where = ("no resolved band" if band is None else
             f"resolved {band[0]:.3g}-{band[1]:.3g} rad/m (wavelengths {2 * np.pi / band[1]:.3g}-{2 * np.pi / band[0]:.3g} m)")
    line = (f"uncertainty: height std {1e3 * std:.3g} mm, expected error {1e3 * err:.3g} mm (noise {result.noise:.3g} of the "
            f"mean), {where}, {result.undetermined_fraction:.1%} of the fitted variance outside")
    return line + (f"; WARNING: {result.warning}" if warning and result.warning else "")
