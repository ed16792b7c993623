"""Wavelengths: the dispersion of water, CIE 1931 colour, spectral caustic maps and their colour.

- :func:`water_index`: refractive index of pure liquid water (IAPWS 1997), relative to air.
- :func:`cie1931_cmf`: CIE 1931 2° colour matching functions (the analytic fit of Wyman, Sloan
  & Shirley 2013); :func:`xyz_to_linear_srgb` (IEC 61966-2-1, D65 white).
- :func:`caustic_map_spectral`: one caustic map per wavelength (the refractive index, and the
  absorption if asked, follow the wavelength); :func:`caustic_rgb`: their colour, linear sRGB.

Wavelengths are in vacuum nanometres, temperatures in °C, absorption in 1/m.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _budget, _checks
from ._api import _pieces, raise_refused, render_core

WAVELENGTHS_VACUUM = (200.0, 1100.0)  # nm: the IAPWS 1997 formulation's range
WAVELENGTHS_AIR = (230.0, 1100.0)  # nm: also within Ciddor's standard-air formula (230-1690 nm)
TEMPERATURES = (0.0, 40.0)  # °C: Tanaka et al.'s density of water at 101.325 kPa
VISIBLE = (360.0, 830.0)  # nm: the CIE 1931 tables' range, over which colour is integrated
DEFAULT_WAVELENGTHS = tuple(np.linspace(400.0, 700.0, 16).tolist())  # nm, 20 nm apart

# IAPWS R9-97 (Harvey, Gallagher & Levelt Sengers, J. Phys. Chem. Ref. Data 27, 761 (1998)):
# a0..a7 and the reduced UV and IR resonance wavelengths (reduced by 0.589 µm).
_IAPWS = (0.244257733, 9.74634476e-3, -3.73234996e-3, 2.68678472e-4, 1.58920570e-3, 2.45934259e-3,
          0.900704920, -1.66626219e-2)
_IAPWS_UV, _IAPWS_IR = 0.2292020, 5.432937
# Tanaka, Girard, Davis, Peuto & Bignell, Metrologia 38, 301 (2001): a1..a5 (°C, °C, °C², °C, kg/m³)
_TANAKA = (-3.983035, 301.797, 522528.9, 69.34881, 999.974950)


def _floats(x, *others):
    """``x`` as a JAX array of the floating type of ``x`` and ``others`` (default float for ints)."""
    dt = jnp.result_type(x, *others)
    return jnp.asarray(x, dt if jnp.issubdtype(dt, jnp.floating) else float)


def water_density(temperature_c):
    """Density of air-free pure water (SMOW) at 101.325 kPa, kg/m³, 0-40 °C: Tanaka et al.,
    Metrologia 38, 301 (2001) (998.2067 kg/m³ at 20 °C)."""
    a1, a2, a3, a4, a5 = _TANAKA
    t = _floats(temperature_c)
    return a5 * (1.0 - (t + a1) ** 2 * (t + a2) / (a3 * (t + a4)))


def _iapws_index(density, temperature_k, wavelength_um):
    """IAPWS R9-97 refractive index (relative to vacuum) at a density (kg/m³), a temperature
    (K) and a vacuum wavelength (µm); no checks: the denominators vanish only outside 0.2-1.1 µm."""
    a0, a1, a2, a3, a4, a5, a6, a7 = _IAPWS
    d, t, l2 = density / 1000.0, temperature_k / 273.15, (wavelength_um / 0.589) ** 2
    a = d * (a0 + a1 * d + a2 * t + a3 * l2 * t + a4 / l2 + a5 / (l2 - _IAPWS_UV**2) + a6 / (l2 - _IAPWS_IR**2)
             + a7 * d * d)
    return jnp.sqrt((1.0 + 2.0 * a) / (1.0 - a))  # Lorentz-Lorenz: a = (n² - 1)/(n² + 2)


def air_index(wavelength_nm, temperature_c=15.0):
    """Refractive index of dry standard air (101.325 kPa, 450 ppm CO2) at a vacuum wavelength
    (nm): Ciddor, Appl. Opt. 35, 1566 (1996), eq. (1), at 15 °C, its refractivity scaled by
    288.15 K / T (the density of an ideal gas at constant pressure). 230-1690 nm."""
    lam = _floats(wavelength_nm, temperature_c)
    s2 = (1000.0 / lam) ** 2  # µm⁻²
    refractivity = 0.05792105 / (238.0185 - s2) + 0.00167917 / (57.362 - s2)
    return 1.0 + refractivity * (288.15 / (273.15 + temperature_c))


def water_index(wavelength_nm, temperature_c=20.0, *, vacuum: bool = False):
    """Refractive index of pure liquid water at 101.325 kPa, relative to air (what
    :class:`Water`'s ``ior`` is), or to vacuum with ``vacuum=True``.

    The IAPWS 1997 formulation (IAPWS Release R9-97; Harvey, Gallagher & Levelt Sengers,
    J. Phys. Chem. Ref. Data 27, 761 (1998)), a Lorentz-Lorenz fit in density, temperature and
    wavelength, valid 0.2-1.1 µm and -12-500 °C, uncertain by about 1e-5 in n near room
    temperature in the visible (the tests find it within 4e-6 of handbook values at 0-25 °C
    and the F, D and C lines). The density is Tanaka et al.'s (Metrologia 38,
    301 (2001); :func:`water_density`), which limits the temperature to 0-40 °C. Relative to air:
    divided by :func:`air_index` (Ciddor 1996, dry air at 101.325 kPa and the water's
    temperature), as handbooks tabulate it (n = 1.33299 at 589.26 nm and 20 °C; 1.33335 in
    vacuum).

    **Arguments:**

    - `wavelength_nm`: vacuum wavelength(s) in nm, any shape: 230-1100 nm (200-1100 with
      `vacuum`); concrete values outside raise ``ValueError`` (traced ones give NaN there).
    - `temperature_c`: °C, 0-40 (default 20).

    **Returns:** n, of ``wavelength_nm``'s shape and floating type. Works under
    ``jit``/``grad``/``vmap``.
    """
    lo, hi = WAVELENGTHS_VACUUM if vacuum else WAVELENGTHS_AIR
    source = "IAPWS 1997" if vacuum else "IAPWS 1997 and Ciddor's air"
    _checks.within("wavelength_nm", wavelength_nm, lo, hi, "nm", source)
    _checks.within("temperature_c", temperature_c, *TEMPERATURES, "°C", "Tanaka et al.'s density")
    lam = _floats(wavelength_nm, temperature_c)
    t = jnp.asarray(temperature_c, lam.dtype)
    ok = (lam >= lo) & (lam <= hi) & (t >= TEMPERATURES[0]) & (t <= TEMPERATURES[1])
    lam_ok = jnp.where(ok, lam, 589.0)  # traced values out of range: NaN, with finite gradients
    t_ok = jnp.where(ok, t, 20.0)
    n = _iapws_index(water_density(t_ok), t_ok + 273.15, lam_ok / 1000.0)
    if not vacuum:
        n = n / air_index(lam_ok, t_ok)
    return jnp.where(ok, n, jnp.nan)


# Wyman, Sloan & Shirley, "Simple analytic approximations to the CIE XYZ color matching
# functions", JCGT 2(2), 1-11 (2013), the multi-lobe fit of the 1931 2° observer: per
# function, lobes (amplitude, centre nm, width below, width above) of a piecewise Gaussian.
_CMF_LOBES = (
    ((1.056, 599.8, 37.9, 31.0), (0.362, 442.0, 16.0, 26.7), (-0.065, 501.1, 20.4, 26.2)),
    ((0.821, 568.8, 46.9, 40.5), (0.286, 530.9, 16.3, 31.1)),
    ((1.217, 437.0, 11.8, 36.0), (0.681, 459.0, 26.0, 13.8)),
)
# IEC 61966-2-1 (sRGB): CIE XYZ -> linear RGB, D65 white (X, Y, Z = 0.9505, 1, 1.089 -> 1, 1, 1)
XYZ_TO_SRGB = np.array([[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415], [0.0557, -0.2040, 1.0570]])


def cie1931_cmf(wavelength_nm):
    """CIE 1931 2° colour matching functions x̄, ȳ, z̄ at vacuum wavelengths (nm), ``(..., 3)``.

    The analytic multi-lobe fit of Wyman, Sloan & Shirley (JCGT 2(2), 2013). Against the CIE
    table (360-830 nm, 1 nm) it is off by at most 0.015 (x̄), 0.008 (ȳ) and 0.024 (z̄), and its
    integrals by 0.1 % (ȳ: 106.92 against 106.86), so the equal-energy white comes out at
    chromaticity (0.3331, 0.3335) instead of 1/3.
    """
    return _cmf(_floats(wavelength_nm), jnp)


def _cmf(lam, xp):
    """:func:`cie1931_cmf` in ``xp`` (``jnp``, or ``np`` for weights computed on the host even
    inside a trace)."""

    def lobe(amp, mu, below, above):
        z = (lam - mu) / xp.where(lam < mu, below, above)
        return amp * xp.exp(-0.5 * z * z)

    return xp.stack([sum(lobe(*p) for p in lobes) for lobes in _CMF_LOBES], axis=-1)


def xyz_to_linear_srgb(xyz):
    """CIE XYZ ``(..., 3)`` -> linear (not gamma-encoded) sRGB ``(..., 3)``, IEC 61966-2-1."""
    xyz = jnp.asarray(xyz)
    return xyz @ jnp.asarray(XYZ_TO_SRGB.T, xyz.dtype)


# CIE standard illuminant D65, relative spectral power, 360-830 nm every 10 nm (CIE 15)
_D65 = np.array([
    46.6383, 52.0891, 49.9755, 54.6482, 82.7549, 91.486, 93.4318, 86.6823, 104.865, 117.008, 117.812, 114.861,
    115.923, 108.811, 109.354, 107.802, 104.79, 107.689, 104.405, 104.046, 100.0, 96.3342, 95.788, 88.6856,
    90.0062, 89.5991, 87.6987, 83.2886, 83.6992, 80.0268, 80.2146, 82.2778, 78.2842, 69.7213, 71.6091, 74.349,
    61.604, 69.8856, 75.087, 63.5927, 46.4182, 66.8054, 63.3828, 64.304, 59.4519, 51.959, 57.4406, 60.3125])
# Absorption of pure water (1/m), 380-725 nm every 5 nm: Pope & Fry, Appl. Opt. 36, 8710
# (1997), Table 3 (their integrating-cavity values at 22 °C; beyond 700 nm the distributed
# table's values, calibrated with data at 700 nm and below)
_POPE_FRY = np.array([
    0.01137, 0.00941, 0.00851, 0.00813, 0.00663, 0.00530, 0.00473, 0.00444, 0.00454, 0.00478, 0.00495, 0.00530,
    0.00635, 0.00751, 0.00922, 0.00962, 0.00979, 0.01011, 0.01060, 0.01140, 0.01270, 0.01360, 0.01500, 0.01730,
    0.02040, 0.02560, 0.03250, 0.03960, 0.04090, 0.04170, 0.04340, 0.04520, 0.04740, 0.05110, 0.05650, 0.05960,
    0.06190, 0.06420, 0.06950, 0.07720, 0.08960, 0.11000, 0.13510, 0.16720, 0.22240, 0.25770, 0.26440, 0.26780,
    0.27550, 0.28340, 0.29160, 0.30120, 0.31080, 0.32500, 0.34000, 0.37100, 0.41000, 0.42900, 0.43900, 0.44800,
    0.46500, 0.48600, 0.51600, 0.55900, 0.62400, 0.70400, 0.82700, 1.00700, 1.23100, 1.48900])
POPE_FRY_RANGE = (380.0, 725.0)
SPECTRA = ("equal-energy", "D65")


def pure_water_absorption(wavelength_nm) -> np.ndarray:
    """Absorption coefficient of pure water (1/m) at concrete wavelengths (nm) in 380-725 nm:
    Pope & Fry (1997) every 5 nm, linearly interpolated (0.00922 at 450 nm, 0.0565 at 550,
    0.340 at 650)."""
    lam = np.asarray(wavelength_nm, float)
    _checks.within("wavelengths_nm", lam, *POPE_FRY_RANGE, "nm", "absorption='pure-water': Pope & Fry's table")
    return np.interp(lam, np.arange(POPE_FRY_RANGE[0], POPE_FRY_RANGE[1] + 1, 5.0), _POPE_FRY)


def srgb_weights(wavelengths_nm, spectrum="equal-energy") -> np.ndarray:
    """``(L, 3)`` weights that turn ``L`` spectral maps into linear sRGB: ``rgb = Σ_l W[l] map_l``.

    Sample l stands for the wavelengths nearer to it than to any other sample (the first and
    last also for everything below and above them, down to 360 and up to 830 nm), and
    ``W[l, c] = ∫_band S r̄_c dλ / ∫_360^830 S r̄_c dλ`` with ``r̄ = XYZ_TO_SRGB (x̄, ȳ, z̄)``
    (:func:`cie1931_cmf`) and S the light's spectrum, by the trapezoid rule every 0.5 nm. Each
    column sums to 1: a map that is the same at every wavelength comes out grey, R = G = B =
    its value (the colour relative to the light's own, as a camera white-balanced to it shows).

    - `wavelengths_nm`: concrete ``(L,)`` vacuum wavelengths (nm), any order.
    - `spectrum`: ``"equal-energy"`` (CIE illuminant E), ``"D65"`` (CIE daylight, the table
      every 10 nm, linearly interpolated) or ``(L,)`` relative powers at the samples.
    """
    wl = np.asarray(_checks.wavelengths("wavelengths_nm", wavelengths_nm, *VISIBLE, "the CIE 1931 tables",
                                        need_concrete=True), float)
    fine = np.arange(VISIBLE[0], VISIBLE[1] + 0.25, 0.5)
    dx = np.full(fine.size, 0.5)
    dx[[0, -1]] = 0.25  # trapezoid
    nearest = np.argmin(np.abs(fine[:, None] - wl[None, :]), axis=1)
    if isinstance(spectrum, str):
        _checks.choice("spectrum", spectrum, SPECTRA)
        s = np.ones_like(fine) if spectrum == "equal-energy" else np.interp(fine, np.arange(360.0, 831.0, 10.0), _D65)
    else:
        power = _checks.concrete(spectrum)
        if power is None or power.shape != wl.shape:
            raise ValueError(f"spectrum must be one of {SPECTRA} or a concrete array of shape {wl.shape} "
                             f"(one relative power per wavelength), got shape {np.shape(spectrum)}")
        _checks.positive("spectrum", power, allow_zero=True, scalar=False)
        if not np.any(power > 0):
            raise ValueError("spectrum must not be all zero")
        s = power.astype(float)[nearest]
    rgb = _cmf(fine, np) @ XYZ_TO_SRGB.T  # (F, 3)
    w = np.zeros((wl.size, 3))
    np.add.at(w, nearest, (s * dx)[:, None] * rgb)
    return w / w.sum(axis=0)


def _absorption_per_wavelength(absorption, wl, dtype):
    """``(L,)`` absorption coefficients (1/m) from ``None`` (zeros), ``"pure-water"``, a scalar,
    an ``(L,)`` array or a callable of the wavelengths."""
    if absorption is None:
        return jnp.zeros(wl.shape, dtype)
    if isinstance(absorption, str):
        _checks.choice("absorption", absorption, ("pure-water",))
        lam = _checks.concrete(wl)
        if lam is None:
            raise ValueError("absorption='pure-water' needs concrete wavelengths_nm (the table is read on the host)")
        return jnp.asarray(pure_water_absorption(lam), dtype)
    a = absorption(wl) if callable(absorption) else absorption
    if np.shape(a) not in ((), wl.shape):
        raise ValueError(f"absorption must be a scalar or one value per wavelength, shape {wl.shape}, "
                         f"got shape {np.shape(a)}")
    _checks.positive("absorption", a, allow_zero=True, scalar=False)
    return jnp.broadcast_to(jnp.asarray(a, dtype), wl.shape)


def _spectral_core(surface, light, water, floor, iors, absorb, *, oversample, memory_budget, checks):
    """Maps ``(L, M, M)`` of ``water`` with each ``(ior, absorption)`` pair, and the model
    checks' ``refused`` flags (0 with ``checks``). ``lax.map``: see :func:`caustic_map_spectral`."""

    def one(pair):
        w = eqx.tree_at(lambda w: (w.ior, w.absorption), water, pair)
        r = render_core(surface, light, w, floor, oversample=oversample, memory_budget=memory_budget, checks=checks)
        return r.irradiance, (jnp.zeros((), jnp.int32) if checks else r.refused)

    maps, refused = jax.lax.map(one, (iors, absorb))
    return maps, jnp.max(refused & 1) | jnp.max(refused & 2)


_spectral_jit = eqx.filter_jit(_spectral_core)


# bytes per mesh node and map pixel, per byte of the float type, that each further wavelength
# adds: the gradient keeps every wavelength's residuals (lax.map's forward reuses one render's
# buffers). Fitted to XLA's buffers (arguments + outputs + temporaries) of the forward and of
# the gradient of a scalar loss, float32, mesh/map 64/64, 128/128, 128/64, 1-16 wavelengths:
# 0.97, 3.81 and 3.73 MiB per wavelength (~60 per node, ~2 per pixel).
SPECTRAL_PER_NODE = 64.0
SPECTRAL_PER_PIXEL = 4.0


def spectral_bytes(count: int, nodes: int, pixels: int, itemsize: int) -> int:
    """Peak bytes of ``count`` wavelengths' maps on an ``nodes^2`` mesh and a ``pixels^2`` map
    (forward and gradient): one render's (:func:`jaxcaustics._budget.render_bytes`) and each
    further wavelength's residuals. An upper bound within 1.4x of XLA's figure on the fits'
    sizes (1.1x at 16 wavelengths)."""
    per = itemsize * (SPECTRAL_PER_NODE * nodes * nodes + SPECTRAL_PER_PIXEL * pixels * pixels)
    return int(_budget.render_bytes(nodes, pixels, itemsize) + (count - 1) * per)


def caustic_map_spectral(heights, *, wavelengths_nm, size, depth, resolution, temperature_c=20.0,
                         sun=(0.0, 0.0, -1.0), fresnel=False, periodic=True, oversample=1, absorption=None,
                         memory_budget=None):
    """One caustic map per wavelength: :func:`caustic_map` with ``ior = water_index(λ)``.

    **Arguments:** those of :func:`caustic_map` (heights and lengths in metres, ``sun`` the
    direction of travel), with the wavelengths in place of ``ior``:

    - `wavelengths_nm`: ``(L,)`` vacuum wavelengths (nm), 230-1100 (may be traced).
    - `temperature_c`: the water's temperature (°C, 0-40) for :func:`water_index`.
    - `absorption`: Beer-Lambert coefficient (1/m): ``None``, a scalar, ``(L,)`` values, a
      callable of the ``(L,)`` wavelengths, or ``"pure-water"`` (:func:`pure_water_absorption`,
      Pope & Fry 1997, 380-725 nm).
    - `memory_budget`: as for :func:`caustic_map`; the estimate grows with L
      (:func:`spectral_bytes`).

    **Returns:** ``(L, resolution, resolution)`` mean irradiance per pixel (W/m² for the sun's
    E0 = 1 W/m² at every wavelength); map l equals ``caustic_map(..., ior=water_index(λ_l))``.

    The wavelengths are rendered one after the other (``lax.map``): vmap turns the renderer's
    skipped paths (``lax.cond``) into selects that run both branches, and its chunk loops into
    loops as long as the slowest wavelength's. Measured (2026-12-16, 2-core AMD EPYC, float32,
    the default waves on a 128² mesh and map, 16 wavelengths, depth 1 m): ``lax.map`` 82 ms
    forward and 299 ms gradient, vmap 304 and 1126 ms. Works under ``jit``/``grad``/``vmap``.
    """
    wl = _checks.wavelengths("wavelengths_nm", wavelengths_nm, *WAVELENGTHS_AIR, "IAPWS 1997 and Ciddor's air")
    # the template's ior and absorption are replaced per wavelength; an absorption of 0 when
    # none is asked (exp(0) = 1 exactly): one program with and without
    surface, light, water, floor = _pieces(heights, size, depth, resolution, 1.333, sun, fresnel, periodic,
                                           oversample, 0.0)
    dt = surface.heights.dtype
    iors = water_index(wl, temperature_c)
    absorb = _absorption_per_wavelength(absorption, wl, dt)
    nodes = surface.resolution * oversample
    _budget.check(f"rendering {wl.shape[0]} wavelengths of a {nodes}^2 mesh onto a {floor.resolution}^2 map",
                  spectral_bytes(wl.shape[0], nodes, floor.resolution, max(dt.itemsize, 4)),
                  "the number of wavelengths_nm, resolution, the heights' samples or oversample", memory_budget)
    args = (surface, light, water, floor, iors, absorb)
    kw = dict(oversample=oversample, memory_budget=memory_budget)
    if all(isinstance(a, jax.Array) and not isinstance(a, jax.core.Tracer) for a in jax.tree_util.tree_leaves(args)):
        # on values: the checks as flags, raised here (as caustic_map does)
        maps, refused = _spectral_jit(*args, **kw, checks=False)
        raise_refused(refused)
        return maps
    return _spectral_jit(*args, **kw, checks=True)[0]


def caustic_rgb(heights, *, size, depth, resolution, wavelengths_nm=DEFAULT_WAVELENGTHS, spectrum="equal-energy",
                temperature_c=20.0, sun=(0.0, 0.0, -1.0), fresnel=False, periodic=True, oversample=1,
                absorption=None, memory_budget=None):
    """The colour of the caustics: :func:`caustic_map_spectral` weighted by the CIE 1931
    observer into linear sRGB (:func:`srgb_weights`).

    **Arguments:** those of :func:`caustic_map_spectral`, and

    - `wavelengths_nm`: concrete ``(L,)`` vacuum wavelengths (nm) within 360-830; default 16
      samples 400-700 nm, 20 nm apart (the end samples stand for the light beyond them).
    - `spectrum`: the sunlight's spectrum, ``"equal-energy"`` (default), ``"D65"`` or ``(L,)``
      relative powers (:func:`srgb_weights`).
    - `absorption`: ``"pure-water"`` tints the light by Pope & Fry's absorption (red is
      absorbed over metres, blue over tens of metres); default none.

    **Returns:** ``(resolution, resolution, 3)`` linear sRGB (no gamma, not clipped: saturated
    colours outside the sRGB gamut have negative channels), normalised to the light itself:
    a flat surface without absorption gives ``(v, v, v)`` with v the scalar map's value,
    ``cos θ`` for the sun at incidence θ (times the Fresnel transmittance when on, which
    varies slightly with wavelength). Works under ``jit`` and ``grad`` (in ``heights``).
    """
    wl = np.asarray(_checks.wavelengths("wavelengths_nm", wavelengths_nm, *VISIBLE, "the CIE 1931 tables",
                                        need_concrete=True))
    weights = srgb_weights(wl, spectrum)
    maps = caustic_map_spectral(heights, wavelengths_nm=wl, size=size, depth=depth, resolution=resolution,
                                temperature_c=temperature_c, sun=sun, fresnel=fresnel, periodic=periodic,
                                oversample=oversample, absorption=absorption, memory_budget=memory_budget)
    return jnp.tensordot(maps, jnp.asarray(weights, maps.dtype), axes=((0,), (0,)))
