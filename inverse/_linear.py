"""The linear baseline: weak refraction gives a Poisson-like equation, solved by FFT.

For an overhead sun and small slopes a ray leaving the surface at ``p`` lands on the floor at
``p + D grad h`` with ``D = depth * (1 - 1/n)``; the Jacobian of that map is ``1 + D lap h``,
so the relative contrast is ``I / I0 - 1 ≈ -D lap h`` (docs/design.md, "Inverse problems").

An oblique sun (unit direction of travel ``d``, ``d_z < 0``; ``c = -d_z = cos θi``) refracts at
the flat surface into ``t0 = (η d_x, η d_y, -r)``, ``η = 1/n``, ``r = sqrt(1 - η²(1 - c²)) =
cos θt``. Write ``τ = t0_xy / r`` (``tan θt`` along the sun's azimuth). To first order in ``h``:

- the normal ``(-h_x, -h_y, 1)`` turns the refracted ray by ``δt_xy = (r - η c) grad h``,
  ``δt_z = η (1 - η c / r) (d_xy . grad h)`` (Snell linearised at the flat normal);
- the ray starts at height ``h``, so it lands at ``p + (depth + h) t_xy / |t_z|``, i.e.
  ``p + s + h τ + A grad h`` with the shift ``s = depth τ`` and
  ``A = depth α (I + τ τᵀ)``, ``α = 1 - η c / r`` (``1 - 1/n`` overhead);
- the Jacobian of that map is ``1 + τ . grad h + div(A grad h)``;
- the beam's flux per unit horizontal area is ``E0 (c + d_xy . grad h)`` (N·L with the tilted
  normal), relative ``1 + (d_xy / c) . grad h``.

So the floor contrast at ``x`` is ``f(x - s)`` with ``f = b . grad h - div(A grad h)``,
``b = d_xy / c - τ`` (``tan θi - tan θt`` along the azimuth). On a periodic grid this is
diagonal in Fourier space: the symbol (contrast mode over height mode) is

    a(k) = e^{-i k.s} (kᵀ A k + i k.b),

``D |k|²`` overhead. (Checked against exact ray tracing of a 1e-5 m sine to ~1e-7; the N·L
and start-height terms are 5-26 % of it: tests/test_linear_oblique.py.) The pixel-averaged
image multiplies it by the transfer function ``B`` of the pixel box (the caustic map is a mean
per pixel; pixel ``j`` spans ``[x_j, x_j + dx]``, so ``B`` carries the half-pixel shift from
the height samples at ``x_j`` to the pixel centres). With the smoothness prior of :func:`smoothness_symbol` the Tikhonov solution is
also diagonal, and so is the discrepancy principle that picks its weight, and so are the
minimum-norm weights of :func:`min_norm_symbol` (from the power per ring of wave numbers that the
image shows above its noise, :func:`ring_power`). Fresnel transmittance (off in the fits) is not
in the model.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

import jaxcaustics as jc
from jaxcaustics.internal import check_image, check_length, check_positive_number, spectral_sample


def _k(n: int, size: float):
    k = 2 * np.pi * np.fft.fftfreq(n, d=size / n)
    return k[None, :], k[:, None]


OVERHEAD = (0.0, 0.0, -1.0)


def sun_direction(sun) -> np.ndarray:
    """Unit direction of travel (float64) of ``sun``, checked as :class:`jaxcaustics.Sun`
    checks it (``ValueError`` naming ``sun``: not a finite 3-vector, or not downward)."""
    jc.Sun(sun)  # the library's one check of a light's direction
    d = np.asarray(sun, np.float64)
    return d / np.linalg.norm(d)


def weak_symbol(kx, ky, depth: float, ior: float, sun=OVERHEAD):
    """``a(k) = e^{-i k.s} (kᵀ A k + i k.b)``: the floor contrast's mode over the height
    field's mode for weak refraction under ``sun`` (direction of travel), point-sampled (no
    pixel box); ``kx, ky`` in rad/m, ``depth`` in m. Derivation in the module docstring;
    ``depth (1 - 1/ior) |k|²`` overhead (exactly today's value)."""
    d = sun_direction(sun)
    eta = 1.0 / ior
    c = -d[2]  # cos of the incidence angle
    r = np.sqrt(1.0 - eta**2 * (1.0 - c**2))  # cos of the refraction angle, |t0_z|
    tx, ty = eta * d[0] / r, eta * d[1] / r  # t0_xy / |t0_z|: the shift per metre of depth
    alpha = 1.0 - eta * c / r
    bx, by = d[0] / c - tx, d[1] / c - ty  # flux (N.L) minus start-height terms
    tk = tx * kx + ty * ky
    quad = depth * alpha * (kx**2 + ky**2 + tk**2)  # kᵀ A k, A = depth alpha (I + τ τᵀ)
    return (quad + 1j * (bx * kx + by * ky)) * np.exp(-1j * depth * tk)


def forward_symbol(n: int, size: float, depth: float, ior: float, sun=OVERHEAD):
    """``a(k)`` (complex) with ``(I/I0 - 1)^(k) = a(k) ĥ(k)`` for the pixel-averaged linear
    model on an ``n`` grid of side ``size`` (m): :func:`weak_symbol` times the pixel box's
    transfer function and the half-pixel shift to the pixel centres."""
    kx, ky = _k(n, size)
    dx = size / n
    box = np.sinc(kx * dx / (2 * np.pi)) * np.sinc(ky * dx / (2 * np.pi))  # np.sinc(t) = sin(pi t)/(pi t)
    shift = np.exp(0.5j * (kx + ky) * dx)
    return weak_symbol(kx, ky, depth, ior, sun) * box * shift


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


def _tikhonov(contrast_hat, a, p2, weight, min_norm=0.0):
    den = np.abs(a) ** 2 + weight * p2 + min_norm
    ok = den > 0
    return np.where(ok, np.conj(a) * contrast_hat / np.where(ok, den, 1.0), 0.0)


def discrepancy_weight(image, noise: float, *, size: float, depth: float, ior: float = 1.333, sun=OVERHEAD,
                       bounds=(1e-8, 1e4)) -> float:
    """Prior weight ``lambda`` by Morozov's discrepancy principle on the linearised problem.

    ``noise`` is the standard deviation of the image noise relative to the image mean; ``sun``
    the direction of travel of the light. The returned weight makes the RMS misfit of the
    linear Tikhonov solution equal ``noise`` (bisection in ``log lambda``; clipped to
    ``bounds`` when the data are all noise or no weight is needed).
    """
    c = _contrast(image)
    n = c.shape[0]
    ch = np.fft.fft2(c) / n  # Parseval: sum |ch|²/n² ... rms over pixels = norm(ch) / n
    a = forward_symbol(n, size, depth, ior, sun)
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


def solve_linear(image, *, size: float, depth: float, ior: float = 1.333, sun=OVERHEAD, weight: float = 0.0,
                 periodic: bool = True, min_norm: float = 0.0):
    """Heights (m) of the linear model for ``image`` on its own grid (mean 0); see
    :func:`inverse.linear_heights`. ``periodic=False`` solves with mirror (Neumann) boundaries.
    ``min_norm``: weights (1/m², a scalar or ``(n, n)`` per orthonormal mode of this grid) of a
    term ``sum_k min_norm_k |h_k|²`` beside the prior (:func:`min_norm_symbol`)."""
    c = _contrast(image)
    n = c.shape[0]
    if not periodic:
        if np.ndim(min_norm):
            raise ValueError("min_norm must be a scalar with periodic=False (per-mode weights are periodic)")
        c = np.block([[c, c[:, ::-1]], [c[::-1, :], c[::-1, ::-1]]])
        h = solve_linear_contrast(c, 2 * size, depth, ior, weight, sun, min_norm)
        return h[:n, :n] - h[:n, :n].mean()
    return solve_linear_contrast(c, size, depth, ior, weight, sun, min_norm)


def solve_linear_contrast(contrast, size, depth, ior, weight, sun=OVERHEAD, min_norm=0.0):
    n = contrast.shape[0]
    a = forward_symbol(n, size, depth, ior, sun)
    p2 = smoothness_symbol(n, size, depth, ior)
    h = np.fft.ifft2(_tikhonov(np.fft.fft2(contrast), a, p2, weight, min_norm)).real
    return h - h.mean()


def rings(n: int, size: float) -> np.ndarray:
    """``(n, n)`` ring index ``round(|k| / dk)`` of each mode (``np.fft.fft2`` order), ``dk = 2 pi /
    size``: the same physical wave numbers on any grid of the same square."""
    kx, ky = _k(n, size)
    return np.rint(np.hypot(kx, ky) * size / (2 * np.pi)).astype(int)


def ring_power(image, noise: float, *, size: float, depth: float, ior: float = 1.333, sun=OVERHEAD):
    """Height power (m²) per orthonormal Fourier mode of the image's grid that the image shows
    above its noise, per ring (index ``j``: :func:`rings`), and its standard error.

    In the linear model each orthonormal contrast mode is ``c_k = a_k h_k + n_k``, white noise of
    variance ``noise²`` (relative to the image mean), so ``E |c_k|² = |a_k|² H + noise²`` for the
    ring's height power ``H``: estimated as ``max(0, sum (|c_k|² - noise²)) / sum |a_k|²`` over
    the ring (0 for ring 0, the mean). ``|c_k|²`` scatters by its mean (a complex Gaussian's
    square), each value twice (``c_{-k} = conj(c_k)``), so the standard error is ``sqrt(2 sum
    (|a_k|² H + noise²)²) / sum |a_k|²``. Returns ``(power, power_std)``, 1-D over the rings.
    """
    c = _contrast(image)
    n = c.shape[0]
    c2 = np.abs(np.fft.fft2(c) / n) ** 2
    q = np.abs(forward_symbol(n, size, depth, ior, sun)) ** 2
    j = rings(n, size).ravel()
    excess = np.bincount(j, (c2 - noise**2).ravel())
    visible = np.bincount(j, q.ravel())
    ok = visible > 0
    power = np.where(ok, np.maximum(excess, 0.0) / np.where(ok, visible, 1.0), 0.0)
    power[0] = 0.0
    scatter = np.bincount(j, ((q.ravel() * power[j] + noise**2) ** 2))
    std = np.where(ok, np.sqrt(2 * scatter) / np.where(ok, visible, 1.0), 0.0)
    std[0] = 0.0
    return power, std


MIN_NORM_CAP = 100.0  # a ring with no power above the noise: weight 100 x the largest data precision (held at 0)


def _wiener_level(power, n: int, resolution: int, noise: float, *, size, depth, ior, sun):
    """``(wiener, cap)``: per mode of an ``n`` grid the Wiener level ``noise² / H_j`` of its
    ring's height power (``MIN_NORM_CAP`` times the largest data precision where the ring has no
    power above the noise, and at most that), and the cap itself (1/m²)."""
    j = rings(n, size)
    h = (n / resolution) ** 2 * np.asarray(power, np.float64)
    h = np.concatenate([h, np.zeros(max(0, j.max() + 1 - h.size))])[j]  # rings beyond the image's: no power
    kx, ky = _k(n, size)
    dx = size / resolution
    box = np.sinc(kx * dx / (2 * np.pi)) * np.sinc(ky * dx / (2 * np.pi))
    cap = MIN_NORM_CAP * (resolution / n) ** 2 * float(np.max(np.abs(weak_symbol(kx, ky, depth, ior, sun) * box) ** 2))
    ok = h > 0
    return np.minimum(np.where(ok, noise**2 / np.where(ok, h, 1.0), cap), cap), cap


def min_norm_symbol(power, n: int, resolution: int, noise: float, weight: float, *, size: float, depth: float,
                    ior: float = 1.333, sun=OVERHEAD) -> np.ndarray:
    """Weights ``mu_k`` (1/m², ``(n, n)``, ``np.fft.fft2`` order) of the minimum-norm term ``sum_k
    mu_k |h_k|²`` (orthonormal modes of an ``n`` grid of heights, fitted to an image of
    ``resolution`` pixels) beside the smoothness prior ``weight p_k²``.

    With the ring's height power ``H_j`` from :func:`ring_power` (per mode of the image grid:
    ``(n / resolution)² H_j`` per mode of this one), ``mu_k = max(0, noise² / H_j - weight p_k²)``:
    the two terms together hold each mode at least at the Wiener level ``noise² / H_j``. A mode
    the image cannot lift above its noise (``|a_k|² H_j < noise²``) stays near 0 (the prior's
    value), its error close to that of leaving it out (0.96-1.04 of it, on average over noise
    draws, for long waves the image cannot see; 1.7-2.5 without the term, the noise amplified as
    ``1 / |a_k|``, ``1 / k²`` for long waves, going into them). Where the smoothness
    prior is already stronger, ``mu_k = 0``. A ring with no power above the noise gets
    ``MIN_NORM_CAP`` times the largest data precision ``(resolution / n)² |a_k|²``
    (:func:`pinned_modes`: the fit holds those at exactly 0 instead).
    """
    wiener, _ = _wiener_level(power, n, resolution, noise, size=size, depth=depth, ior=ior, sun=sun)
    mu = np.clip(wiener - weight * smoothness_symbol(n, size, depth, ior), 0.0, None)
    mu[0, 0] = 0.0  # the mean is fixed at 0
    return mu


def pinned_modes(power, n: int, resolution: int, noise: float, *, size: float, depth: float, ior: float = 1.333,
                 sun=OVERHEAD) -> np.ndarray:
    """``(n, n)`` bool, ``np.fft.fft2`` order: the modes whose ring shows no power above the noise
    (:func:`min_norm_symbol` gives them its cap). A fit holds them at 0 rather than weighing
    them: a weight ``MIN_NORM_CAP`` times the largest data precision makes the damped normal
    equations ~1e6-1e8 times worse conditioned than the data alone, and a few LSMR iterations then
    cannot move the modes the data do determine (a weak image with 5 % noise fitted from a start
    without its wave numbers 5-8: no step in 4 tries, heights 71 % off)."""
    wiener, cap = _wiener_level(power, n, resolution, noise, size=size, depth=depth, ior=ior, sun=sun)
    pinned = wiener >= cap
    pinned[0, 0] = False  # the mean: fixed by the parameterisation, not by the prior
    return pinned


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


def linear_heights(image, *, size, depth, ior=1.333, sun=OVERHEAD, noise=None, weight=None, periodic=True):
    """The classic linear baseline: heights (m) from ``I/I0 - 1 ≈ -D lap h``, ``D = depth (1 - 1/n)``
    (overhead sun), or its oblique-sun form ``a(k) = e^{-i k.s} (kᵀ A k + i k.b)`` (module
    docstring: the pattern shifted by ``s = depth tan θt`` along the sun's azimuth, stretched
    along it, plus the slope's first-order flux and start-height terms).

    **Arguments:**

    - `image`: ``(M, M)`` observed irradiance, any units (gain fixed by the image mean:
      energy conservation; offset assumed 0).
    - `size`: side of the imaged square (m); `depth`: floor depth (m); `ior`: refractive index;
      `sun`: the light's direction of travel (z < 0; default overhead, ``(0, 0, -1)``).
    - `noise`: relative image noise, if known: the prior weight then follows the discrepancy
      principle (:func:`discrepancy_weight`); `weight`: explicit prior weight (default 0,
      or the discrepancy weight with `noise`).
    - `periodic`: FFT solve on the torus (default) or mirrored (Neumann) boundaries. (Under an
      oblique sun a bounded patch's image has an unlit strip ``s`` wide on the side the sun
      comes from, and the light of the opposite strip leaves it: the mirrored solve models
      neither, so there it is a rough start only.)

    **Returns:** ``(M, M)`` heights, mean 0, docs/design.md orientation. Valid where the floor lies far
    above the first focus (contrast << 1); beyond that it underestimates crests and troughs.
    """
    img = check_image(image)
    size, depth, ior = (check_positive_number(k, v) for k, v in (("size", size), ("depth", depth), ("ior", ior)))
    check_length("size", size)
    check_length("depth", depth)
    sun = sun_direction(sun)
    if weight is None:
        weight = 0.0 if noise is None else discrepancy_weight(
            img, check_positive_number("noise", noise), size=size, depth=depth, ior=ior, sun=sun)
    elif weight != 0:
        weight = check_positive_number("weight", weight)
    return solve_linear(img, size=size, depth=depth, ior=ior, sun=sun, weight=float(weight), periodic=periodic)
