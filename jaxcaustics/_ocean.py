"""A Tessendorf (2001) FFT ocean: a random, periodic sea whose waves move by the dispersion relation.

Units: metres, seconds, radians. The surface is a sum over the wave vectors of the periodic grid,

    h(x, t) = Re sum_k a_k exp(i (k . x - omega_k t)),     k = 2 pi (m, n) / size,

``m, n = -N/2+1 .. N/2-1`` (``k = 0`` and the Nyquist row and column left out), so every mode
is a plane wave travelling along its own ``k`` (Tessendorf writes ``exp(+i omega t)`` with a
Hermitian pair per ``k``; here each ``k`` is one travelling wave). ``omega_k`` is
:func:`jaxcaustics.dispersion` of ``|k|``. The amplitudes are complex Gaussians (circular,
independent) with ``E|a_k|^2 = 2 F(k) dk^2``, ``dk = 2 pi / size``, so each mode carries the
height variance ``F(k) dk^2`` and the field's variance is ``sum_k F(k) dk^2``, the discrete
form of ``integral F dkx dky``.

``F(kx, ky)`` (m^4, variance per ``dkx dky``) is an omnidirectional spectrum ``F1(k)`` (m^3,
variance per ``dk``) spread over direction and damped at small scales:

    F(kx, ky) = F1(k) D(theta - theta_w) / k * exp(-k^2 l^2),
    D(theta) = (2 / pi) cos^2(theta) for |theta| < pi/2, else 0,

``theta`` the direction of ``k`` and ``theta_w`` the wind's (from +x towards +y): waves travel
downwind only (``integral D dtheta = 1``, so ``integral F dkx dky = integral F1 dk`` when
``l = 0``).

- ``"phillips"`` (Phillips 1958, Tessendorf's form): ``F1 = (alpha / 2) k^-3 exp(-1/(k L)^2)``,
  ``alpha = 0.0081``, ``L = U^2 / g``; then ``F = (alpha / pi) k^-4 exp(-1/(kL)^2) cos^2`` and
  the total variance of an unbounded, unfiltered sea is exactly ``alpha L^2 / 4``
  (substitute ``u = 1/(kL)^2``).
- ``"jonswap"`` (Hasselmann et al. 1973): the frequency spectrum
  ``S(w) = alpha g^2 w^-5 exp(-5/4 (wp/w)^4) gamma^r``, ``r = exp(-(w - wp)^2 / (2 s^2 wp^2))``,
  ``s = 0.07`` for ``w <= wp`` else 0.09, ``gamma = 3.3``, ``wp = 22 (g^2 / (U F))^(1/3)``,
  ``alpha = 0.076 (U^2 / (F g))^0.22`` with the fetch ``F``; ``F1(k) = S(w(k)) dw/dk``.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _checks
from ._surfaces import HeightField, _check_size
from ._waves import DENSITY, GRAVITY, SURFACE_TENSION, _check_water_depth, dispersion

SPECTRA = ("phillips", "jonswap")
PHILLIPS_ALPHA = 0.0081  # Phillips' constant (Tessendorf's A, in this normalisation)
JONSWAP_GAMMA = 3.3  # peak enhancement
JONSWAP_SIGMA = (0.07, 0.09)  # peak widths below / above the peak frequency


def _finite_number(name, value) -> float:
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if not (number and math.isfinite(value)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _modes(size: float, n: int):
    """Wave vectors ``(kx, ky)`` (rad/m, float64, ``(n, n)`` in FFT order: element
    ``[n_ mod n, m mod n]`` is ``2 pi (m, n_) / size``), and the mask of the modes in the sum."""
    idx = np.fft.fftfreq(n, 1.0 / n)  # 0, 1, .., n/2-1, -n/2, .., -1
    m, q = np.meshgrid(idx, idx, indexing="xy")  # column index -> x, row index -> y
    kx, ky = 2 * np.pi * m / size, 2 * np.pi * q / size
    mask = ((m != 0) | (q != 0)) & (np.abs(m) != n // 2) & (np.abs(q) != n // 2)
    return kx, ky, mask, m, q


class Ocean(eqx.Module):
    """A random periodic sea (Tessendorf's FFT ocean); ``at(t)`` is its surface at time ``t``.

    **Arguments** (see the module docstring for the model):

    - `size`: side of the square patch (m); the sea tiles the plane with this period.
    - `resolution`: ``N``, samples per side of the height field (an even integer >= 4); the
      modes are ``k = 2 pi (m, n) / size`` for ``m, n = -N/2+1 .. N/2-1`` without ``k = 0``.
    - `wind_speed`: ``U`` (m/s, > 0); `wind_direction`: the direction the wind blows towards
      (radians from +x towards +y); every wave travels within 90 degrees of it.
    - `spectrum`: ``"phillips"`` or ``"jonswap"``.
    - `period`: seconds (default 8) or None. With a period every ``omega_k`` is rounded to the
      nearest multiple of ``2 pi / period`` (at least one step for a moving wave), so
      ``at(t + period)`` equals ``at(t)`` (a seamless loop; the slowest waves, ``omega`` below
      ``pi / period``, then move faster than the dispersion relation says). None: exact
      dispersion, no loop.
    - `seed`: the amplitudes come from ``numpy.random.default_rng(seed)`` (deterministic; the
      same seed gives the same random phases for any wind or spectrum of the same ``N``).
    - `water_depth` (m, ``inf`` deep) and `surface_tension`: passed to
      :func:`jaxcaustics.dispersion`.
    - `cutoff`: ``l`` (m) of the small-wave damping ``exp(-k^2 l^2)`` of the spectrum; default
      ``size / resolution`` (one sample spacing: the variance factor is ``exp(-pi^2 / 4)`` at
      half the Nyquist wave number and ``exp(-pi^2)`` at the Nyquist one, so the shortest
      resolved waves are damped and the field has no grid-scale noise); 0: no damping.
    - `fetch`: JONSWAP's fetch (m, default 100 km).

    Fields: `amplitude_re`, `amplitude_im`: the real and imaginary parts of ``a_k``, ``(N, N)``
    in FFT order (element ``[n mod N, m mod N]`` for ``k = 2 pi (m, n) / size``; 0 for the
    modes left out); float64 when JAX's x64 mode is on at construction, else float32.

    ``at(t)`` is a periodic :class:`HeightField` (one inverse FFT; ``t`` may be traced, so
    ``jit``/``vmap`` over times work) that :func:`jaxcaustics.render`,
    :func:`jaxcaustics.caustic_map` and :func:`jaxcaustics.caustic_frames` accept.
    """

    amplitude_re: jnp.ndarray
    amplitude_im: jnp.ndarray
    size: float = eqx.field(static=True)
    resolution: int = eqx.field(static=True)
    wind_speed: float = eqx.field(static=True)
    wind_direction: float = eqx.field(static=True)
    spectrum: str = eqx.field(static=True)
    period: float | None = eqx.field(static=True)
    seed: int = eqx.field(static=True)
    water_depth: float = eqx.field(static=True)
    surface_tension: bool = eqx.field(static=True)
    cutoff: float = eqx.field(static=True)
    fetch: float = eqx.field(static=True)

    def __init__(self, size=10.0, resolution: int = 256, wind_speed=5.0, wind_direction=0.0, spectrum: str = "phillips",
                 period=8.0, seed: int = 0, *, water_depth=math.inf, surface_tension: bool = True, cutoff=None,
                 fetch=100e3):
        _check_size(size)
        n = _checks.integer("resolution", resolution, 4)
        if n % 2:
            raise ValueError(f"resolution must be an even integer >= 4, got {resolution!r}")
        self.size = float(size)
        self.resolution = n
        self.wind_speed = _checks.positive_number("wind_speed", wind_speed)
        self.wind_direction = _finite_number("wind_direction", wind_direction)
        _checks.choice("spectrum", spectrum, SPECTRA)
        self.spectrum = spectrum
        if period is not None:
            period = _checks.positive_number("period", period)
        self.period = period
        self.seed = _checks.integer("seed", seed, 0)
        self.water_depth = _check_water_depth(water_depth)
        if not isinstance(surface_tension, (bool, np.bool_)):
            raise ValueError(f"surface_tension must be True or False, got {surface_tension!r}")
        self.surface_tension = bool(surface_tension)
        if cutoff is None:
            cutoff = self.size / n
        elif isinstance(cutoff, bool) or not isinstance(cutoff, (int, float, np.integer, np.floating)) \
                or not (math.isfinite(cutoff) and cutoff >= 0):
            raise ValueError(f"cutoff must be a non-negative finite number of metres, got {cutoff!r}")
        self.cutoff = float(cutoff)
        self.fetch = _checks.positive_number("fetch", fetch)

        kx, ky, mask, _, _ = _modes(self.size, n)
        dk = 2 * np.pi / self.size
        var = np.where(mask, self.density(kx, ky), 0.0) * dk * dk  # E|a_k|^2 / 2: each mode's variance
        rng = np.random.default_rng(self.seed)
        z = rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))  # E|z|^2 = 2
        a = z * np.sqrt(var)
        dtype = jnp.result_type(float)  # float64 under x64, else float32
        self.amplitude_re = jnp.asarray(a.real, dtype)
        self.amplitude_im = jnp.asarray(a.imag, dtype)

    # --- the spectrum -------------------------------------------------------------------------

    def _omega_np(self, k):
        """``dispersion(k)`` and ``d omega / dk`` as float64 NumPy arrays (closed-form derivative
        of ``omega^2 = (g k + tau k^3) tanh(k H)``, ``tau = sigma / rho``)."""
        with jax.ensure_compile_time_eval():
            w = np.asarray(dispersion(np.asarray(k, float), self.water_depth, self.surface_tension), np.float64)
        tau = SURFACE_TENSION / DENSITY if self.surface_tension else 0.0
        g_term, dg = GRAVITY * k + tau * k**3, GRAVITY + 3 * tau * k**2
        if math.isinf(self.water_depth):
            dw2 = dg
        else:
            th = np.tanh(k * self.water_depth)
            dw2 = dg * th + g_term * self.water_depth * (1 - th * th)
        with np.errstate(divide="ignore", invalid="ignore"):
            return w, np.where(w > 0, dw2 / (2 * np.where(w > 0, w, 1.0)), np.inf)

    def omnidirectional(self, k):
        """``F1(k)`` (m^3: height variance per unit wave number) at wave numbers ``k`` (rad/m,
        > 0), NumPy float64, without the small-wave damping."""
        k = np.asarray(k, np.float64)
        u = self.wind_speed
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            if self.spectrum == "phillips":
                big_l = u * u / GRAVITY
                return np.where(k > 0, 0.5 * PHILLIPS_ALPHA * k**-3.0 * np.exp(-1.0 / (k * big_l) ** 2), 0.0)
            w, dw = self._omega_np(k)
            wp = self.peak_frequency
            alpha = 0.076 * (u * u / (self.fetch * GRAVITY)) ** 0.22
            s = np.where(w <= wp, JONSWAP_SIGMA[0], JONSWAP_SIGMA[1])
            r = np.exp(-((w - wp) ** 2) / (2 * s * s * wp * wp))
            sw = alpha * GRAVITY**2 * w**-5.0 * np.exp(-1.25 * (wp / w) ** 4) * JONSWAP_GAMMA**r
            return np.where(k > 0, np.nan_to_num(sw * dw, nan=0.0, posinf=0.0), 0.0)

    @property
    def peak_frequency(self) -> float:
        """JONSWAP's ``omega_p = 22 (g^2 / (U F))^(1/3)`` (rad/s) for this wind and fetch."""
        return 22.0 * (GRAVITY**2 / (self.wind_speed * self.fetch)) ** (1.0 / 3.0)

    def density(self, kx, ky):
        """``F(kx, ky)`` (m^4: height variance per ``dkx dky``) at wave vectors ``(kx, ky)``
        (rad/m), NumPy float64, with the directional spreading and the small-wave damping."""
        kx, ky = np.broadcast_arrays(np.asarray(kx, np.float64), np.asarray(ky, np.float64))
        k = np.hypot(kx, ky)
        with np.errstate(divide="ignore", invalid="ignore"):
            down = (kx * math.cos(self.wind_direction) + ky * math.sin(self.wind_direction)) / k  # cos(theta - theta_w)
            spread = np.where(k > 0, (2 / np.pi) * np.maximum(down, 0.0) ** 2, 0.0)
            f = np.where(k > 0, self.omnidirectional(k) * spread / np.where(k > 0, k, 1.0), 0.0)
        return f * np.exp(-((k * self.cutoff) ** 2))

    @property
    def std(self) -> float:
        """The expected standard deviation of the heights (m): ``sqrt(sum_k F(k) dk^2)`` over
        the modes of the sum (the discrete spectrum; for a large, fine patch with
        ``cutoff=0`` and the Phillips spectrum it tends to ``sqrt(alpha) L / 2``)."""
        kx, ky, mask, _, _ = _modes(self.size, self.resolution)
        dk = 2 * np.pi / self.size
        return float(np.sqrt(np.sum(np.where(mask, self.density(kx, ky), 0.0)) * dk * dk))

    # --- the modes and their motion -----------------------------------------------------------

    @property
    def kx(self):
        """``kx`` of each mode (rad/m), ``(N, N)`` in FFT order (``2 pi m / size`` in column ``m mod N``)."""
        return jnp.asarray(_modes(self.size, self.resolution)[0], self.amplitude_re.dtype)

    @property
    def ky(self):
        """``ky`` of each mode (rad/m), ``(N, N)`` in FFT order (``2 pi n / size`` in row ``n mod N``)."""
        return jnp.asarray(_modes(self.size, self.resolution)[1], self.amplitude_re.dtype)

    @property
    def k(self):
        """Wave number ``|k|`` of each mode (rad/m), ``(N, N)`` in FFT order."""
        kx, ky = _modes(self.size, self.resolution)[:2]
        return jnp.asarray(np.hypot(kx, ky), self.amplitude_re.dtype)

    @property
    def amplitude(self):
        """The complex amplitudes ``a_k``, ``(N, N)`` in FFT order."""
        return jax.lax.complex(self.amplitude_re, self.amplitude_im)

    def _steps(self):
        """With a period: ``omega / (2 pi / period)``, whole numbers (>= 1 where omega > 0)."""
        w = dispersion(self.k, self.water_depth, self.surface_tension)
        n = jnp.round(w * (float(self.period) / (2 * math.pi)))
        return jnp.where(w > 0, jnp.maximum(n, 1.0), 0.0)

    @property
    def omega(self):
        """Angular frequency of each mode (rad/s), ``(N, N)`` in FFT order; quantised to multiples
        of ``2 pi / period`` when `period` is given."""
        if self.period is None:
            return dispersion(self.k, self.water_depth, self.surface_tension)
        return self._steps() * (2 * math.pi / float(self.period))

    def at(self, t) -> HeightField:
        """The surface at time ``t`` (s): a periodic :class:`HeightField` of ``N x N`` heights on
        the package's grid (``heights[i, j]`` at ``x = -size/2 + j size/N``, ``y = -size/2 + i size/N``)."""
        dtype = self.amplitude_re.dtype
        t = jnp.asarray(t, dtype)
        if self.period is None:
            phase = self.omega * t
        else:  # omega t = 2 pi n t / period, reduced exactly: at(t + period) == at(t) to rounding
            phase = (2 * math.pi) * jnp.mod(self._steps() * (t / float(self.period)), 1.0)
        c, s = jnp.cos(phase), jnp.sin(phase)
        # a_k exp(-i omega t), times exp(i k . x0) for the grid origin x0 = (-size/2, -size/2):
        # exp(-i pi (m + n)) = (-1)^(m + n), so that sum_k c_k exp(2 pi i (m j + n i) / N) is h
        _, _, _, m, q = _modes(self.size, self.resolution)
        sign = jnp.asarray(np.where((m + q) % 2 == 0, 1.0, -1.0), dtype)
        re = sign * (self.amplitude_re * c + self.amplitude_im * s)
        im = sign * (self.amplitude_im * c - self.amplitude_re * s)
        n = self.resolution
        h = jnp.fft.ifft2(jax.lax.complex(re, im)).real * (n * n)
        return HeightField(h, self.size, periodic=True)
