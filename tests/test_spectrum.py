"""Wavelengths: water's refractive index against tables, the CIE 1931 fit and sRGB, spectral
caustic maps (flat water, Snell per wavelength, vmap over the index) and their colour.

Few programs are compiled (the suite compiles at -O0): every spectral map here is 32 x 32 with
the same three wavelengths, one ``caustic_map_spectral`` program; one vmapped ``caustic_map``;
one jitted value-and-gradient of ``caustic_rgb``.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics import _spectrum

N, M = 64, 32  # heights N x N, maps M x M, over a 1 m square
SIZE = 1.0
WL = np.array([400.0, 550.0, 700.0])  # nm: violet-blue, green, red
KW = dict(size=SIZE, resolution=M, wavelengths_nm=WL)

# Relative to air at 101.325 kPa, (nm, °C, n): the sodium D line (589.26 nm) from the CRC
# Handbook's table of water's index against temperature, and the Fraunhofer F (486.13 nm)
# and C (656.28 nm) lines at 20 °C as optical handbooks give them (n_F - n_C = 0.00597).
TABLE = [(589.26, 0.0, 1.33395), (589.26, 10.0, 1.33369), (589.26, 20.0, 1.33299), (589.26, 25.0, 1.33250),
         (486.13, 20.0, 1.33712), (656.28, 20.0, 1.33115)]


def test_water_index_matches_tables_within_the_formulations_uncertainty():
    for lam, t, n in TABLE:
        assert abs(float(jc.water_index(lam, t)) - n) <= 2e-5, (lam, t, n)
    # the IAPWS release's check value (density kg/m³, T K, λ µm -> n in vacuum)
    assert abs(float(_spectrum._iapws_index(997.047435, 298.15, 0.2265)) - 1.39277824) < 1e-8
    # vacuum vs air: n_air(589 nm, 20 °C) - 1 = 2.72e-4 (Ciddor)
    assert abs(float(jc.water_index(589.26, vacuum=True) / jc.water_index(589.26)) - 1.000272) < 2e-6
    assert abs(float(_spectrum.water_density(20.0)) - 998.2067) < 1e-3  # Tanaka et al. 2001
    assert abs(float(_spectrum.water_density(3.983035)) - 999.97495) < 1e-5  # its maximum


def test_water_index_under_transforms_and_dtypes():
    lam = jnp.array([400.0, 550.0, 700.0])
    n = jc.water_index(lam)
    assert jnp.all(jnp.diff(n) < 0)  # normal dispersion: blue refracts more

    @jax.jit  # one program for all the transforms
    def transformed(lam, x):
        f = lambda x: jc.water_index(x, 15.0)  # noqa: E731
        return (jc.water_index(lam), jax.vmap(jc.water_index)(lam), jax.grad(f)(x),
                jc.water_index(lam.astype(jnp.float32)), jc.water_index(x - 400.0),
                jax.grad(lambda x: jnp.nan_to_num(jc.water_index(x)))(x - 400.0))

    n_jit, n_vmap, g, n32, nan, g_nan = transformed(lam, 500.0)
    np.testing.assert_allclose(n_jit, n, rtol=1e-15)
    np.testing.assert_allclose(n_vmap, n, rtol=1e-15)
    fd = (jc.water_index(500.001, 15.0) - jc.water_index(499.999, 15.0)) / 0.002
    assert abs(float(g - fd)) < 1e-9 * abs(float(fd)) and -6e-5 < float(g) < -4e-5  # about -5e-5 per nm
    assert n32.dtype == jnp.float32 and abs(float(n32[1]) - float(n[1])) < 1e-6
    assert jnp.isnan(nan) and jnp.isfinite(g_nan)  # traced out of range (100 nm): NaN, not a wrong number


@pytest.mark.parametrize("bad,match", [(-500.0, "wavelength_nm"), (150.0, "wavelength_nm"), (1500.0, "wavelength_nm"),
                                       (np.nan, "wavelength_nm"), (np.array([500.0, 2e4]), "wavelength_nm"),
                                       (500 + 1j, "wavelength_nm")])
def test_water_index_refuses_out_of_range(bad, match):
    with pytest.raises(ValueError, match=match):
        jc.water_index(bad)


def test_water_index_refuses_temperatures_outside_the_density_formula():
    with pytest.raises(ValueError, match="temperature_c"):
        jc.water_index(500.0, 60.0)
    assert float(jc.water_index(210.0, vacuum=True)) > 1.4  # 200-1100 nm in vacuum
    with pytest.raises(ValueError, match="wavelength_nm"):
        jc.water_index(210.0)  # 230-1100 relative to air


def test_cmf_peaks_integrals_and_white_points():
    lam = np.arange(360.0, 831.0)
    cmf = np.asarray(jc.cie1931_cmf(lam))
    # CIE 1931 table: x̄ 1.0622 at 599 nm (a 1.06 plateau 595-603), ȳ 1.0 at 555, z̄ 1.7829 at 446
    for k, (at, peak, tol) in enumerate([(599, 1.0622, 0.01), (555, 1.0, 0.003), (446, 1.7829, 0.003)]):
        assert abs(lam[cmf[:, k].argmax()] - at) <= 2 and abs(cmf[:, k].max() - peak) <= tol
    np.testing.assert_allclose(cmf.sum(axis=0), [106.865, 106.857, 106.892], rtol=1e-3)  # ∫ dλ, 1 nm steps
    xy = cmf.sum(0)[:2] / cmf.sum()
    np.testing.assert_allclose(xy, [1 / 3, 1 / 3], atol=3e-4)  # illuminant E
    d65 = np.interp(lam, np.arange(360.0, 831.0, 10.0), _spectrum._D65)
    xyz = (cmf * d65[:, None]).sum(0)
    np.testing.assert_allclose(xyz[:2] / xyz.sum(), [0.31271, 0.32902], atol=1e-4)  # CIE D65 chromaticity
    np.testing.assert_allclose(jc.xyz_to_linear_srgb(xyz / xyz[1]), [1, 1, 1], atol=2e-3)  # sRGB white is D65


def test_srgb_weights_sum_to_one_and_cover_the_spectrum():
    for spectrum in ("equal-energy", "D65", np.array([1.0, 2.0, 0.5])):
        w = jc.srgb_weights(WL, spectrum)
        assert w.shape == (3, 3)
        np.testing.assert_allclose(w.sum(axis=0), 1.0, rtol=1e-12)
    w = jc.srgb_weights(WL)
    assert w[0].argmax() == 2 and w[2].argmax() == 0  # 400 nm mostly blue, 700 nm red
    np.testing.assert_allclose(jc.srgb_weights([550.0]), [[1.0, 1.0, 1.0]])
    with pytest.raises(ValueError, match="spectrum"):
        jc.srgb_weights(WL, "daylight")
    with pytest.raises(ValueError, match="spectrum"):
        jc.srgb_weights(WL, np.ones(4))


def _sine(amp, waves=2):
    x = -SIZE / 2 + np.arange(N) * SIZE / N
    return np.broadcast_to(amp * np.cos(2 * np.pi * waves / SIZE * x)[None, :], (N, N)).copy()


AK = 0.02  # the sine's maximum slope
K = 2 * np.pi * 2 / SIZE
AMP = AK / K


def _depth():
    """60 % of the paraxial focal depth 1 / ((1 - 1/n) A k²) at 550 nm."""
    n = float(jc.water_index(550.0))
    return 0.6 / ((1 - 1 / n) * AMP * K * K)


def _snell_map(n, depth, m=M):
    """Pixel means (one row) below h = A cos kx under the overhead sun, by Snell in NumPy: the
    surface -> floor map inverted on a fine grid (it is monotone above the focus)."""
    x = np.linspace(-SIZE, SIZE, 400001)
    h, hx = AMP * np.cos(K * x), -AMP * K * np.sin(K * x)
    nx, nz = -hx / np.hypot(hx, 1), 1 / np.hypot(hx, 1)  # unit normal; the light travels (0, 0, -1)
    eta, cos_i = 1 / n, nz
    a = eta * cos_i - np.sqrt(1 - eta**2 * (1 - cos_i**2))
    tx, tz = a * nx, -eta + a * nz
    land = x + (depth + h) * tx / -tz
    edges = -SIZE / 2 + np.arange(m + 1) * SIZE / m
    return np.diff(np.interp(edges, land, x)) * m / SIZE


@pytest.fixture(scope="module")
def sine_maps():
    depth = _depth()
    return depth, np.asarray(jc.caustic_map_spectral(_sine(AMP), depth=depth, **KW))


def test_dispersion_of_a_weak_sine_follows_snell_per_wavelength(sine_maps):
    """Blue (larger n) focuses at a shallower depth: above both foci its crest line is brighter."""
    depth, maps = sine_maps
    pred = [_snell_map(float(jc.water_index(lam)), depth) for lam in WL]
    spread = np.max(np.abs(pred[0] - pred[2]))
    assert spread > 0.05  # blue and red differ by 5 % of the mean ...
    for got, want in zip(maps, pred):  # ... as Snell says (the mesh's error here is 0.15 of that)
        np.testing.assert_allclose(got, np.broadcast_to(want, (M, M)), atol=0.2 * spread)
    np.testing.assert_allclose(maps[0] - maps[2], np.broadcast_to(pred[0] - pred[2], (M, M)), atol=0.1 * spread)
    crest = np.argmax(pred[1])
    blue, green, red = (maps[k][:, crest] for k in range(3))
    assert blue.min() > green.max() and green.min() > red.max()
    assert np.allclose(maps.mean(axis=(1, 2)), 1.0, rtol=1e-12)  # periodic: energy conserved at every λ


def test_spectral_map_is_caustic_map_vmapped_over_the_index(sine_maps):
    depth, maps = sine_maps
    iors = jc.water_index(jnp.asarray(WL))
    one = jax.vmap(lambda n: jc.caustic_map(_sine(AMP), size=SIZE, depth=depth, resolution=M, ior=n))(iors)
    np.testing.assert_allclose(one, maps, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("theta", [0.0, 30.0])
def test_flat_water_every_wavelength_the_same_and_white(theta):
    t = np.radians(theta)
    sun = (np.sin(t), 0.0, -np.cos(t))
    maps = jc.caustic_map_spectral(np.zeros((N, N)), depth=1.0, sun=sun, **KW)
    np.testing.assert_allclose(maps, np.cos(t), rtol=1e-12)
    rgb = jc.caustic_rgb(np.zeros((N, N)), depth=1.0, sun=sun, **KW)
    assert rgb.shape == (M, M, 3)
    np.testing.assert_allclose(rgb, np.cos(t), rtol=1e-12)


def test_pure_water_absorption_tints_the_light_blue():
    t, depth = np.radians(30.0), 2.0
    sun = (np.sin(t), 0.0, -np.cos(t))
    maps = np.asarray(jc.caustic_map_spectral(np.zeros((N, N)), depth=depth, sun=sun, absorption="pure-water", **KW))
    a = jc.pure_water_absorption(WL)
    np.testing.assert_allclose(a, [0.00663, 0.0565, 0.624])  # Pope & Fry 1997 at 400, 550, 700 nm
    cos_t = np.sqrt(1 - (np.sin(t) / np.asarray(jc.water_index(WL))) ** 2)  # refracted, per wavelength
    np.testing.assert_allclose(maps[:, 0, 0], np.cos(t) * np.exp(-a * depth / cos_t), rtol=1e-12)
    rgb = np.asarray(jc.caustic_rgb(np.zeros((N, N)), depth=depth, sun=sun, absorption="pure-water", **KW))
    np.testing.assert_allclose(rgb, np.broadcast_to(maps[:, 0, 0] @ jc.srgb_weights(WL), rgb.shape), rtol=1e-12)
    assert rgb[0, 0, 2] > rgb[0, 0, 1] > rgb[0, 0, 0]  # red absorbed most
    # a callable and an array give the same maps
    same = jc.caustic_map_spectral(np.zeros((N, N)), depth=depth, sun=sun, absorption=jc.pure_water_absorption, **KW)
    np.testing.assert_allclose(same, maps, rtol=0)


def test_rgb_gradient_matches_finite_differences_under_jit(getkey):
    depth = _depth()
    h = _sine(AMP) + 1e-5 * np.asarray(jax.random.normal(getkey(), (N, N)))
    w = jax.random.normal(getkey(), (M, M, 3))

    def loss(h):
        rgb = jc.caustic_rgb(h, depth=depth, **KW)
        return jnp.sum(w * rgb) + jnp.sum((rgb[..., 2] - rgb[..., 0]) ** 2)

    vg = jax.jit(jax.value_and_grad(loss))
    value, g = vg(jnp.asarray(h))
    assert abs(float(value) - float(loss(h))) <= 1e-12 * abs(float(value))  # jit = eager
    v = jax.random.normal(getkey(), (N, N))
    eps = 1e-9  # the map is piecewise smooth (kinks as vertices cross pixel edges): a small step
    fd = (vg(h + eps * v)[0] - vg(h - eps * v)[0]) / (2 * eps)
    ad = jnp.vdot(g, v)
    assert abs(float(ad - fd)) <= 1e-5 * abs(float(fd)), (float(ad), float(fd))


def test_traced_wavelengths_and_vmap_trace():
    """(Tracing only: these programs are not compiled here.)"""
    out = jax.eval_shape(lambda wl: jc.caustic_map_spectral(np.zeros((N, N)), depth=1.0, size=SIZE, resolution=M,
                                                             wavelengths_nm=wl), jnp.asarray(WL))
    assert out.shape == (3, M, M)
    out = jax.eval_shape(jax.vmap(lambda h: jc.caustic_rgb(h, depth=1.0, **KW)), jnp.zeros((2, N, N)))
    assert out.shape == (2, M, M, 3)
    with pytest.raises(ValueError, match="wavelengths_nm must be concrete"):
        jax.eval_shape(lambda wl: jc.caustic_rgb(np.zeros((N, N)), depth=1.0, size=SIZE, resolution=M,
                                                 wavelengths_nm=wl), jnp.asarray(WL))


@pytest.mark.parametrize("bad,match", [
    (dict(wavelengths_nm=[]), "wavelengths_nm must be a non-empty 1-D"),
    (dict(wavelengths_nm=500.0), "wavelengths_nm must be a non-empty 1-D"),
    (dict(wavelengths_nm=[[500.0, 600.0]]), "wavelengths_nm must be a non-empty 1-D"),
    (dict(wavelengths_nm=[-500.0, 600.0]), "wavelengths_nm must be between"),
    (dict(wavelengths_nm=[500.0, 1500.0]), "wavelengths_nm must be between"),
    (dict(wavelengths_nm=[500.0, np.nan]), "wavelengths_nm must be between"),
    (dict(wavelengths_nm=["red"]), "wavelengths_nm"),
    (dict(wavelengths_nm=[500.0, 750.0], absorption="pure-water"), "wavelengths_nm must be between 380 and 725"),
    (dict(absorption="sea"), "absorption must be one of"),
    (dict(absorption=[0.1, 0.2]), "absorption must be a scalar or one value per wavelength"),
    (dict(absorption=-0.1), "absorption must be non-negative"),
    (dict(temperature_c=80.0), "temperature_c"),
    (dict(memory_budget="1M"), "wavelengths_nm"),
])
def test_bad_input_names_the_argument(bad, match):
    kw = dict(KW, depth=1.0, **bad)
    with pytest.raises(ValueError, match=match):
        jc.caustic_map_spectral(np.zeros((N, N)), **kw)


def test_rgb_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="wavelengths_nm must be between 360 and 830"):
        jc.caustic_rgb(np.zeros((N, N)), depth=1.0, size=SIZE, resolution=M, wavelengths_nm=[300.0, 500.0])
    with pytest.raises(ValueError, match="spectrum"):
        jc.caustic_rgb(np.zeros((N, N)), depth=1.0, spectrum="sunset", **KW)
