"""The linear baseline: weak refraction gives a Poisson equation, solved by FFT.

For an overhead sun and small slopes a ray leaving the surface at ``p`` lands on the floor at
``p + D grad h`` with ``D = depth * (1 - 1/n)``; the Jacobian of that map is ``1 + D lap h``,
so the relative contrast is ``I / I0 - 1 ≈ -D lap h`` (docs/design.md, "Inverse problems"). On a
periodic grid this is diagonal in Fourier space: the mode ``k`` of the pixel-averaged image is
``D |k|² B(k) ĥ(k)`` with ``B`` the transfer function of the pixel box (the caustic map is a
mean per pixel; pixel ``j`` spans ``[x_j, x_j + dx]``, so ``B`` carries the half-pixel shift
from the height samples at ``x_j`` to the pixel centres). With the smoothness prior of :func:`smoothness_symbol` the Tikhonov solution
is also diagonal, and so is the discrepancy principle that picks its weight.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxcaustics.internal import check_image, check_length, check_positive_number, spectral_sample


def _k(n: int, size: float):
    k = 2 * np.pi * np.fft.fftfreq(n, d=size / n)
    return k[None, :], k[:, None]


def forward_symbol(n: int, size: float, depth: float, ior: float):
    """``a(k)`` (complex) with ``(I/I0 - 1)^(k) = a(k) ĥ(k)`` for the pixel-averaged linear model."""
    kx, ky = _k(n, size)
    dx = size / n
    box = np.sinc(kx * dx / (2 * np.pi)) * np.sinc(ky * dx / (2 * np.pi))  # np.sinc(t) = sin(pi t)/(pi t)
    shift = np.exp(0.5j * (kx + ky) * dx)
    return depth * (1 - 1 / ior) * (kx**2 + ky**2) * box * shift


def smoothness_symbol(n: int, size: float, depth: float, ior: float):
    """``|p(k)|²`` of the prior ``D dx² L(L h)`` (:func:`inverse.smoothness`) on an ``n`` grid."""
    kx, ky = _k(n, size)
    dx = size / n
    s = (4 / dx**2) * (np.sin(kx * dx / 2) ** 2 + np.sin(ky * dx / 2) ** 2)  # symbol of -L
    d = depth * (1 - 1 / ior)
    return (d * dx**2) ** 2 * s**4


def _contrast(image):
    img = np.asarray(image, np.float64)
    return img / img.mean() - 1.0


def _tikhonov(contrast_hat, a, p2, weight):
    den = np.abs(a) ** 2 + weight * p2
    ok = den > 0
    return np.where(ok, np.conj(a) * contrast_hat / np.where(ok, den, 1.0), 0.0)


def discrepancy_weight(image, noise: float, *, size: float, depth: float, ior: float = 1.333, bounds=(1e-8, 1e4)) -> float:
    """Prior weight ``lambda`` by Morozov's discrepancy principle on the linearised problem.

    ``noise`` is the standard deviation of the image noise relative to the image mean. The
    returned weight makes the RMS misfit of the linear Tikhonov solution equal ``noise``
    (bisection in ``log lambda``; clipped to ``bounds`` when the data are all noise or no
    weight is needed).
    """
    c = _contrast(image)
    n = c.shape[0]
    ch = np.fft.fft2(c) / n  # Parseval: sum |ch|²/n² ... rms over pixels = norm(ch) / n
    a = forward_symbol(n, size, depth, ior)
    p2 = smoothness_symbol(n, size, depth, ior)

    def misfit(lam):
        r = ch - a * _tikhonov(ch, a, p2, lam)
        return float(np.linalg.norm(r) / n)

    lo, hi = np.log(bounds[0]), np.log(bounds[1])
    if misfit(np.exp(hi)) <= noise:
        return float(bounds[1])
    if misfit(np.exp(lo)) >= noise:
        return float(bounds[0])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if misfit(np.exp(mid)) < noise else (lo, mid)
    return float(np.exp(0.5 * (lo + hi)))


def solve_linear(image, *, size: float, depth: float, ior: float = 1.333, weight: float = 0.0, periodic: bool = True):
    """Heights (m) of the linear model for ``image`` on its own grid (mean 0); see
    :func:`inverse.linear_heights`. ``periodic=False`` solves with mirror (Neumann) boundaries."""
    c = _contrast(image)
    n = c.shape[0]
    if not periodic:
        c = np.block([[c, c[:, ::-1]], [c[::-1, :], c[::-1, ::-1]]])
        h = solve_linear_contrast(c, 2 * size, depth, ior, weight)
        return h[:n, :n] - h[:n, :n].mean()
    return solve_linear_contrast(c, size, depth, ior, weight)


def solve_linear_contrast(contrast, size, depth, ior, weight):
    n = contrast.shape[0]
    a = forward_symbol(n, size, depth, ior)
    p2 = smoothness_symbol(n, size, depth, ior)
    h = np.fft.ifft2(_tikhonov(np.fft.fft2(contrast), a, p2, weight)).real
    return h - h.mean()


def resample_periodic(heights, n: int):
    """Band-limited (Fourier) resampling of a periodic field to ``n x n`` (docs/design.md grid convention): exact
    trigonometric interpolation when ``n`` is a multiple of the grid, low-pass truncation
    (Nyquist dropped) when the grid is a multiple of ``n``."""
    h = np.asarray(heights, np.float64)
    m = h.shape[0]
    if n == m:
        return h.copy()
    if n % m == 0:
        return np.asarray(spectral_sample(jnp.asarray(h), 1.0, n // m)[0])
    if m % n:
        raise ValueError(f"grid {n} and image resolution {m} must divide one another")
    k = np.round(np.fft.fftfreq(n) * n).astype(int)
    f = np.fft.fft2(h)[np.ix_(k % m, k % m)]
    keep = np.abs(k) < n / 2
    f = f * (keep[:, None] & keep[None, :])
    return np.fft.ifft2(f).real * (n * n) / (m * m)


def linear_heights(image, *, size, depth, ior=1.333, noise=None, weight=None, periodic=True):
    """The classic linear baseline: heights (m) from ``I/I0 - 1 ≈ -D lap h``, ``D = depth (1 - 1/n)``.

    **Arguments:**

    - `image`: ``(M, M)`` observed irradiance, any units (gain fixed by the image mean:
      energy conservation; offset assumed 0).
    - `size`: side of the imaged square (m); `depth`: floor depth (m); `ior`: refractive index.
    - `noise`: relative image noise, if known: the prior weight then follows the discrepancy
      principle (:func:`discrepancy_weight`); `weight`: explicit prior weight (default 0,
      or the discrepancy weight with `noise`).
    - `periodic`: FFT solve on the torus (default) or mirrored (Neumann) boundaries.

    **Returns:** ``(M, M)`` heights, mean 0, docs/design.md orientation. Valid where the floor lies far
    above the first focus (contrast << 1); beyond that it underestimates crests and troughs.
    """
    img = check_image(image)
    size, depth, ior = (check_positive_number(k, v) for k, v in (("size", size), ("depth", depth), ("ior", ior)))
    check_length("size", size)
    check_length("depth", depth)
    if weight is None:
        weight = 0.0 if noise is None else discrepancy_weight(img, check_positive_number("noise", noise), size=size, depth=depth, ior=ior)
    elif weight != 0:
        weight = check_positive_number("weight", weight)
    return solve_linear(img, size=size, depth=depth, ior=ior, weight=float(weight), periodic=periodic)
