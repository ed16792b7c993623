"""Vortices (Berry & Hajnal 1983): surfaces, the Rankine shadow geometry, recovering vortices."""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

import inverse
import jaxcaustics as jc
from jaxcaustics._vortex import GRAVITY, lamb_oseen_profile
from tests.helpers import check_grad
from tests.vortex_reference import photon_image

G = GRAVITY


def _speed(model, r, a, gam):
    """Azimuthal speed v(r) (m/s); v(0) = 0."""
    r = np.asarray(r, float)
    rs = np.where(r > 0, r, 1.0)
    if model == "rankine":
        return np.where(r <= a, gam * r / (2 * np.pi * a * a), gam / (2 * np.pi * rs))
    return np.where(r > 0, gam / (2 * np.pi * rs) * -np.expm1(-((rs / a) ** 2)), 0.0)


def _eta_quadrature(model, r, a, gam):
    """η(r) = -∫_r^∞ v²/(g s) ds by adaptive quadrature (independent of the closed forms)."""
    f = lambda s: _speed(model, s, a, gam) ** 2 / (G * s) if s > 0 else 0.0
    pts = [r, max(r, a), 10 * a]
    val = sum(integrate.quad(f, lo, hi, epsabs=0, epsrel=1e-12, limit=200)[0] for lo, hi in itertools.pairwise(pts))
    return -(val + integrate.quad(f, 10 * a, np.inf, epsabs=0, epsrel=1e-12)[0])


@pytest.mark.parametrize("model", ["rankine", "lamb_oseen"])
def test_surface_matches_cyclostrophic_quadrature(model):
    a, gam = 0.03, 0.05
    v = jc.Vortices(jnp.zeros(2), a, gam, 0.4, 16, model)
    r = np.array([0.0, 1e-4, 0.002, 0.003, 0.0095, 0.0099, 0.01, 0.02, 0.0299, 0.03, 0.0301, 0.05, 0.1, 0.3])
    h, hx, hy = (np.asarray(t) for t in v.evaluate(jnp.asarray(r), jnp.zeros(r.shape)))
    ref = np.array([_eta_quadrature(model, ri, a, gam) for ri in r])
    np.testing.assert_allclose(h, ref, rtol=1e-10, atol=0)
    # slopes: g dη/dr = v²/r, radial here (y = 0)
    slope = np.where(r > 0, _speed(model, r, a, gam) ** 2 / (G * np.where(r > 0, r, 1.0)), 0.0)
    np.testing.assert_allclose(hx, slope, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(hy, 0.0)


def test_rankine_constants_and_c1_at_core():
    a, gam = 0.03, 0.05
    v = jc.Vortices(jnp.zeros(2), a, gam, 0.4)
    c = gam**2 / (4 * math.pi**2 * G)
    eps = 1e-9
    r = jnp.array([0.0, a * (1 - eps), a, a * (1 + eps)])
    h, hx, _ = v.evaluate(r, jnp.zeros(4))
    np.testing.assert_allclose(h[0], -c / a**2, rtol=1e-14)
    np.testing.assert_allclose(h[1:], -c / (2 * a**2), rtol=1e-8)  # value continuous: -Γ²/(8π² g a²)
    np.testing.assert_allclose(hx[1:], c / a**3, rtol=1e-8)  # slope continuous: Γ²/(4π² g a³)
    np.testing.assert_allclose(v.amplitude, -c / a**2, rtol=1e-14)
    lo = jc.Vortices(jnp.zeros(2), a, gam, 0.4, model="lamb_oseen")
    np.testing.assert_allclose(lo.evaluate(jnp.zeros(1), jnp.zeros(1))[0], lo.amplitude, rtol=1e-14)
    np.testing.assert_allclose(lo.amplitude, -c * math.log(2) / a**2, rtol=1e-14)


def test_lamb_oseen_profile_series_branches_are_continuous():
    # the series (x < 0.1 and x < 0.01) and the closed form agree across the switches
    x = jnp.array([0.01 - 1e-15, 0.01 + 1e-15, 0.1 - 1e-15, 0.1 + 1e-15])
    f = lamb_oseen_profile(x)
    np.testing.assert_allclose(f[0], f[1], rtol=1e-13)
    np.testing.assert_allclose(f[2], f[3], rtol=1e-13)
    dfdx = jax.vmap(jax.grad(lamb_oseen_profile))(x)
    np.testing.assert_allclose(dfdx, -((-np.expm1(-np.asarray(x))) / np.asarray(x)) ** 2, rtol=1e-10)


@pytest.mark.parametrize("model", ["rankine", "lamb_oseen"])
def test_slopes_are_the_gradient_and_params_have_fd_gradients(model, getkey):
    v = jc.Vortices(jnp.array([[0.01, -0.02], [-0.05, 0.04]]), jnp.array([0.03, 0.02]), jnp.array([0.05, -0.03]),
                    0.4, 16, model)
    pts = jnp.array([[0.01, -0.02], [0.013, -0.018], [0.04, -0.02], [-0.05, 0.04], [0.1, 0.1]])  # incl. a centre
    gx, gy = jax.jit(jax.vmap(jax.grad(lambda x, y: v.evaluate(x, y)[0], argnums=(0, 1))))(pts[:, 0], pts[:, 1])
    _, hx, hy = v.evaluate(pts[:, 0], pts[:, 1])
    np.testing.assert_allclose(np.stack([hx, hy]), np.stack([gx, gy]), rtol=1e-12, atol=1e-15)
    # heights and slopes on the mesh: finite, FD-exact gradients w.r.t. every parameter,
    # including mesh nodes exactly at a centre (the double-where at r = 0)
    c0 = jnp.array([[0.0, 0.0], [-0.05, 0.04]])

    def loss(p):
        q = p.reshape(2, 4)
        w = jc.Vortices(q[:, :2], jnp.exp(q[:, 2]), q[:, 3], 0.4, 17, model)
        m = w.mesh()
        return jnp.sum(m.h * 1e3) + jnp.sum(jnp.sin(40 * m.hx) + m.hy**2 * 1e2)

    p = jnp.concatenate([c0, jnp.log(jnp.array([0.03, 0.02]))[:, None], jnp.array([[0.05], [-0.03]])], 1).ravel()
    check_grad(jax.jit(loss), p, getkey(), eps=1e-7, rtol=1e-6)


def test_vortices_add_and_bad_input():
    two = jc.Vortices([[0.01, 0.0], [-0.05, 0.04]], [0.03, 0.02], [0.05, 0.03], 0.4, 16, "lamb_oseen")
    one = [jc.Vortices(two.center[i], two.core_radius[i], two.circulation[i], 0.4, 16, "lamb_oseen") for i in range(2)]
    a, b = two.mesh(), [o.mesh() for o in one]
    for f in ("h", "hx", "hy"):
        np.testing.assert_allclose(getattr(a, f), getattr(b[0], f) + getattr(b[1], f), rtol=1e-13, atol=1e-18)
    with pytest.raises(ValueError, match="core_radius"):
        jc.Vortices([0.0, 0.0], -0.01, 0.05, 0.4)
    with pytest.raises(ValueError, match="model"):
        jc.Vortices([0.0, 0.0], 0.01, 0.05, 0.4, model="burgers")
    with pytest.raises(ValueError, match="center"):
        jc.Vortices([0.0, 0.0, 1.0], 0.01, 0.05, 0.4)
    with pytest.raises(ValueError, match="size"):
        jc.Vortices([0.0, 0.0], 0.01, 0.05, -1.0)


def test_lamb_oseen_dissipation_solves_the_diffusion_equation():
    # v(r, t) = Γ/(2πr) (1 - exp(-r²/a(t)²)), a² = a0² + 4νt, solves
    # v_t = ν (v_rr + v_r / r - v / r²) (azimuthal Navier–Stokes, no pressure term).
    gam, a0, nu = 0.05, 0.02, 1e-6

    def vel(r, t):
        a = jc.dissipating_core_radius(a0, nu, t)
        return gam / (2 * jnp.pi * r) * -jnp.expm1(-(r / a) ** 2)

    for r, t in [(0.01, 0.0), (0.03, 50.0), (0.05, 400.0)]:
        r, t = jnp.float64(r), jnp.float64(t)
        vt = jax.grad(vel, 1)(r, t)
        vr = jax.grad(vel, 0)
        rhs = nu * (jax.grad(vr)(r, t) + vr(r, t) / r - vel(r, t) / r**2)
        np.testing.assert_allclose(vt, rhs, rtol=1e-9)
    np.testing.assert_allclose(jc.dissipating_core_radius(0.02, 1e-6, 100.0), math.sqrt(0.02**2 + 4e-4), rtol=1e-15)


# --- the Rankine shadow: analytic geometry against renders ----------------------------------

SIZE, DEPTH, A, GAM = 0.2, 0.5, 0.03, 0.05
M_SHADOW = 128


def _pixel_radius(m):
    """Distance of each pixel centre from the square's centre (0, 0), in pixels."""
    t = np.arange(m) + 0.5 - m / 2
    return np.hypot(*np.meshgrid(t, t))


def _radial_profile(img, size, step=0.25):
    """Azimuthal mean about (0, 0) in rings of ``step`` px: (ring centres in px, means)."""
    m = img.shape[0]
    rr = _pixel_radius(m)
    edges = np.arange(0, m / 2, step)
    idx = np.digitize(rr.ravel(), edges)
    s = np.bincount(idx, img.ravel(), len(edges) + 1)[1:len(edges)]
    n = np.bincount(idx, None, len(edges) + 1)[1:len(edges)]
    ok = n > 0
    return (edges[:-1] + step / 2)[ok], s[ok] / n[ok]


@pytest.fixture(scope="module")
def shadows():
    """Renders (512² mesh, 128² pixels, 1.56 mm) with and without a caustic: depth 2 D* and D*/2."""
    sh = jc.rankine_shadow(A, GAM, DEPTH)
    out = {}
    for name, depth in (("caustic", DEPTH), ("none", 0.5 * float(sh.critical_depth))):
        v = jc.Vortices(jnp.zeros(2), A, GAM, SIZE, 512)
        out[name] = (depth, np.asarray(jc.render(v, floor=jc.Floor(depth, M_SHADOW)).irradiance))
    return out


def test_rankine_shadow_radii_within_one_pixel(shadows):
    px = SIZE / M_SHADOW
    depth, img = shadows["caustic"]
    sh = jc.rankine_shadow(A, GAM, depth)
    assert bool(sh.has_caustic)
    r, prof = _radial_profile(img, SIZE)
    r_peak = r[np.argmax(prof)]
    assert abs(r_peak - sh.caustic_radius / px) < 1.0, (r_peak, sh.caustic_radius / px)
    # the core disk edge: the largest drop beyond the caustic (the core's and the inner fold
    # branch's light both end at R(a) = a + K/a^3), looked for 2 px past the caustic, where the
    # fold's 1/sqrt tail has flattened
    beyond = r > r_peak + 2
    drop = np.diff(prof)[beyond[1:]]
    r_edge = r[1:][beyond[1:]][np.argmin(drop)]
    assert abs(r_edge - sh.core_disk_radius / px) < 1.0, (r_edge, sh.core_disk_radius / px)
    # the dark disk's level, inside the caustic (uniform core light, paraxial)
    np.testing.assert_allclose(img[_pixel_radius(M_SHADOW) < 0.5 * sh.caustic_radius / px].mean(), sh.core_intensity,
                               rtol=0.02)
    # exact Snell moves both radii by less than a pixel here
    edge_x, caustic_x, centre_x = jc.rankine_shadow_exact(A, GAM, depth)
    np.testing.assert_allclose(img[_pixel_radius(M_SHADOW) < 0.5 * sh.caustic_radius / px].mean(), centre_x, rtol=0.005)
    assert abs(caustic_x - sh.caustic_radius) < 0.3 * px and abs(edge_x - sh.core_disk_radius) < 0.3 * px
    assert abs(r_peak - caustic_x / px) < 1.0 and abs(r_edge - edge_x / px) < 1.0


def test_rankine_shadow_no_caustic_above_critical_depth(shadows):
    px = SIZE / M_SHADOW
    depth, img = shadows["none"]
    sh = jc.rankine_shadow(A, GAM, depth)
    assert not bool(sh.has_caustic)
    u = float(sh.K) / A**4
    r, prof = _radial_profile(img, SIZE)
    # no fold: the brightest ring is the core edge, at the bounded level 1/((1+u)(1-3u))
    assert abs(r[np.argmax(prof)] - sh.core_disk_radius / px) < 1.0
    assert img.max() < 1.02 / ((1 + u) * (1 - 3 * u))
    # paraxially 1/(1+u)^2, 2.2 % low here: over the dip the path depth + η is 9 % shorter
    # (η(0) = -7 mm, depth 83 mm); exact Snell (with that path) matches the render to 0.5 %
    centre = img[_pixel_radius(M_SHADOW) < 0.5 * sh.core_disk_radius / px].mean()
    np.testing.assert_allclose(centre, sh.core_intensity, rtol=0.03)
    edge_x, caustic_x, centre_x = jc.rankine_shadow_exact(A, GAM, depth)
    assert caustic_x == edge_x  # no fold with exact Snell either
    np.testing.assert_allclose(centre, centre_x, rtol=0.005)
    assert abs(r[np.argmax(prof)] - edge_x / px) < 1.0


def test_rankine_shadow_formulas():
    sh = jc.rankine_shadow(A, GAM, DEPTH, ior=1.333)
    k = (1 - 1 / 1.333) * DEPTH * GAM**2 / (4 * math.pi**2 * G)
    np.testing.assert_allclose(sh.K, k, rtol=1e-14)
    # the fold: dR/dr = 0 for R = r + K/r^3 at r = (3K)^(1/4); D* puts it at r = a
    rf = (3 * k) ** 0.25
    np.testing.assert_allclose(sh.caustic_radius, rf + k / rf**3, rtol=1e-14)
    d_star = float(sh.critical_depth)
    np.testing.assert_allclose((3 * float(jc.rankine_shadow(A, GAM, d_star).K)) ** 0.25, A, rtol=1e-12)
    with pytest.raises(ValueError, match="depth"):
        jc.rankine_shadow(A, GAM, -1.0)


# --- recovery ----------------------------------------------------------------------------------

FIT_M, FIT_N = 32, 128  # 32² images (6.25 mm pixels); FIT_N: the mesh of the trade-off renders
TRUE_C = np.array([[0.013, -0.021]])

# Scenes of the default-fit tests: (size, depth, a, Γ, centre), centres off the pixel grid.
# S1 has a caustic (depth 3 D*); S2 another depth, core and circulation, and no caustic (depth
# 0.87 D*: the bright ring is the core light's edge). The same size and the same default mesh
# let both scenes share one compiled solver per model.
SCENES = {
    "S1": (SIZE, DEPTH, A, GAM, TRUE_C[0]),
    "S2": (SIZE, 0.15, 0.027, 0.04, np.array([-0.0237, 0.0191])),
}
# meshes the rule gives on 32² images
DEFAULT_MESH = {"rankine": 256, "lamb_oseen": 96}


@pytest.fixture(scope="module")
def references():
    """Independent photon-histogram images (tests/vortex_reference.py, 1024 photons per pixel)
    of each model and scene, 32² pixels."""
    out = {}
    for model in ("rankine", "lamb_oseen"):
        for name, (size, depth, a, gam, c) in SCENES.items():
            out[model, name] = photon_image(model, c, a, gam, size=size, depth=depth, resolution=FIT_M, per_px=32,
                                            gravity=G)
    return out


@pytest.fixture(scope="module")
def truth(references):
    return references["rankine", "S1"]


@pytest.fixture(scope="module")
def default_fits(references):
    out = {}
    for (model, name), img in references.items():
        size, depth = SCENES[name][:2]
        out[model, name] = inverse.fit_vortex(img, size=size, depth=depth, model=model)
    return out


@pytest.fixture(scope="module")
def fits(truth, default_fits):
    noisy = truth + 0.02 * np.random.default_rng(0).standard_normal(truth.shape)
    return {"clean": default_fits["rankine", "S1"], "noisy": inverse.fit_vortex(noisy, size=SIZE, depth=DEPTH),
            "noisy_image": noisy}


def _errors(fit, a=A, gam=GAM, c=TRUE_C[0]):
    return (abs(fit.core_radius[0] / a - 1), abs(fit.circulation[0] / gam - 1),
            float(np.max(np.abs(fit.center[0] - c))) / a)


def test_photon_reference_matches_a_fine_mesh_render(truth):
    """The reference and the rasteriser share no code; they agree to the reference's noise."""
    v = jc.Vortices(TRUE_C, A, GAM, SIZE, 512)
    fine = np.asarray(jax.jit(lambda v: jc.render(v, floor=jc.Floor(DEPTH, FIT_M)).irradiance)(v))
    d = truth - fine
    # stratified photons at 1024 per pixel: 0.46 % rms per pixel (max 2 %), mean 1e-5 (measured)
    assert np.sqrt(np.mean(d**2)) < 0.007 and abs(d.mean()) < 1e-4 and np.max(np.abs(d)) < 0.03
    other = photon_image("rankine", TRUE_C, A, GAM, size=SIZE, depth=DEPTH, resolution=FIT_M, per_px=32, seed=1)
    assert np.sqrt(np.mean((other - fine) ** 2)) < 0.007
    # and a vortex with 2 % more circulation is far off (7 % rms, 15x the noise)
    wrong = photon_image("rankine", TRUE_C, A, 1.02 * GAM, size=SIZE, depth=DEPTH, resolution=FIT_M, per_px=32)
    assert np.sqrt(np.mean((wrong - fine) ** 2)) > 5 * np.sqrt(np.mean(d**2))


@pytest.mark.parametrize("model", ["rankine", "lamb_oseen"])
@pytest.mark.parametrize("scene", sorted(SCENES))
def test_default_fit_within_one_percent(default_fits, model, scene):
    """fit_vortex with its defaults against the independent reference: the mesh rule (4 nodes
    per pixel and 32 per core radius for Rankine, 1 and 12 for Lamb–Oseen) leaves <= 1 % in a
    and Γ (measured 0.01-0.2 %; the old default, a 128² mesh, leaves -0.47 % in a on S1 and
    -1.7 % on a core of 2.6 px: examples/vortex_defaults.py)."""
    size, depth, a, gam, c = SCENES[scene]
    assert bool(jc.rankine_shadow(a, gam, depth).has_caustic) == (scene == "S1")
    fit = default_fits[model, scene]
    assert fit.converged, fit.message
    assert fit.resolution == DEFAULT_MESH[model]
    assert fit.resolution == inverse.vortex.fit_mesh(FIT_M, size=size, core_radius=fit.core_radius, model=model)
    err_a, err_g, err_c = _errors(fit, a, gam, c)
    assert err_a < 0.01 and err_g < 0.01, (err_a, err_g)
    assert err_c * a < 0.05 * size / FIT_M  # centre within 1/20 pixel
    assert fit.rendered.shape == (FIT_M, FIT_M)


def test_fit_mesh_rule():
    fm = inverse.vortex.fit_mesh
    # Rankine: 4 nodes per pixel, or 32 per core radius (spacing size / (n - 1)), on the ladder
    assert fm(128, size=0.2, core_radius=0.03, model="rankine") == 512
    assert fm(32, size=0.2, core_radius=0.03, model="rankine") == 256  # 32 * 0.2 / 0.03 + 1 = 215
    assert fm(32, size=0.3, core_radius=0.01, model="rankine") == 1024  # 961 -> capped ladder top
    assert fm(32, size=0.3, core_radius=0.001, model="rankine") == inverse.vortex.MAX_MESH
    assert fm(512, size=0.3, core_radius=0.1, model="rankine") == 1024
    # Lamb–Oseen: 1 per pixel, 12 per core radius
    assert fm(128, size=0.2, core_radius=0.03, model="lamb_oseen") == 128
    assert fm(32, size=0.25, core_radius=0.02, model="lamb_oseen") == 192  # 151
    assert fm(32, size=0.2, core_radius=[0.05, 0.03], model="lamb_oseen") == 96  # the smallest core: 81
    for n in (fm(m, size=0.3, core_radius=a, model=mo) for m in (8, 33, 100) for a in (0.02, 0.05)
              for mo in ("rankine", "lamb_oseen")):
        assert n in inverse.vortex.MESH_LADDER
    with pytest.raises(ValueError, match="model"):
        fm(32, size=0.2, core_radius=0.03, model="burgers")
    with pytest.raises(ValueError, match="core_radius"):
        fm(32, size=0.2, core_radius=np.nan)
    with pytest.raises(ValueError, match="image_side"):
        fm(0, size=0.2, core_radius=0.03)


def test_fit_two_percent_noise_within_five_percent(fits, truth):
    fit = fits["noisy"]
    assert fit.converged, fit.message
    assert max(_errors(fit)) < 0.05, _errors(fit)
    # the residual is the noise: rms ~ 0.02 x the background level
    assert 0.018 < fit.rms < 0.03
    # standard errors are positive and scale with the noise
    for clean, noisy in zip(fits["clean"].uncertainty, fit.uncertainty):
        assert np.all(noisy > 0) and np.all(noisy > clean)


def test_fit_jacobian_matches_finite_differences(fits):
    """The reverse-over-reverse Jacobian (what LM is linearised with, returned by the driver at
    the solution for the standard errors) against central differences of the projected
    residual (float64)."""
    fit = fits["noisy"]
    obs = jnp.asarray(fits["noisy_image"])
    p = inverse.vortex._pack(inverse.vortex.VortexParams(fit.center, fit.core_radius, fit.circulation), SIZE)
    spec = inverse.vortex._Spec(SIZE, FIT_M, fit.resolution, "rankine", 1, G)
    problem = inverse.vortex.VortexProblem(obs, jnp.asarray(DEPTH), jnp.asarray(1.333), spec, True)
    res = jax.jit(lambda p: inverse.vortex.residuals(p, problem))
    # eps = 1e-7 (20 nm for the centre): at 1e-6 the x difference straddles a kink here (a
    # floor vertex crossing a pixel edge) and is off by 1e-3; at 1e-7 all columns agree to 1e-7
    eps = 1e-7
    for k in range(4):
        e = jnp.zeros(4).at[k].set(eps)
        fd = (res(p + e) - res(p - e)) / (2 * eps)
        err = np.linalg.norm(fit.jacobian[:, k] - fd) / np.linalg.norm(fd)
        assert err < 1e-6, (k, err)


def test_fit_initial_guess_from_image(truth):
    start = inverse.vortex.initial_guess(truth, size=SIZE, depth=DEPTH)
    assert np.max(np.abs(start.center - TRUE_C)) < SIZE / FIT_M  # within a pixel
    # paraxial formulas on a ring radius read to the nearest half pixel (8 px here): K ∝ R⁴
    # is known to about ±25 %, Γ ∝ sqrt(K) to about ±12 %, plus the non-paraxial shift
    assert abs(start.core_radius[0] / A - 1) < 0.15 and abs(start.circulation[0] / GAM - 1) < 0.3
    # two vortices: both found, darkest first
    v = jc.Vortices([[-0.06, -0.05], [0.055, 0.04]], [0.025, 0.03], [0.045, 0.055], 0.3, 256)
    img = np.asarray(jc.render(v, floor=jc.Floor(DEPTH, 64)).irradiance)
    two = inverse.vortex.initial_guess(img, size=0.3, depth=DEPTH, count=2)
    order = np.argsort(two.center[:, 0])
    np.testing.assert_allclose(two.center[order], v.center, atol=0.3 / 64)
    with pytest.raises(ValueError, match="no dark vortex"):
        inverse.vortex.initial_guess(np.ones((32, 32)), size=SIZE, depth=DEPTH)


def test_trade_offs_depth_times_circulation_squared_and_sign():
    """The image determines depth·Γ² (exactly in the paraxial limit), not depth and Γ apart; the
    sign of Γ not at all."""

    def img(gam, depth):
        v = jc.Vortices(TRUE_C, A, gam, SIZE, FIT_N)
        return np.asarray(jc.render(v, floor=jc.Floor(depth, FIT_M)).irradiance)

    np.testing.assert_array_equal(img(GAM, DEPTH), img(-GAM, DEPTH))
    # (depth, Γ) -> (2 depth, Γ/√2) keeps K = (1 - 1/n) depth Γ² / (4π² g); compare with a
    # 2 % change of K. Weak slopes (max 0.027): the pair is 0.7 % of that apart (paraxial);
    # the fit scene (max slope 0.24): 26 %, i.e. the same image as a 0.5 % change of K.
    for gam, depth, bound in ((GAM / 3, 2.0, 0.02), (GAM, DEPTH, 0.4)):
        base = img(gam, depth)
        same_k = np.linalg.norm(img(gam / math.sqrt(2), 2 * depth) - base)
        other = np.linalg.norm(img(gam * 1.01, depth) - base)
        assert same_k < bound * other, (gam, depth, same_k / other)


def test_fit_vortex_bad_input():
    with pytest.raises(ValueError, match="image"):
        inverse.fit_vortex(np.ones((8, 9)), size=0.2, depth=0.5)
    with pytest.raises(ValueError, match="model"):
        inverse.fit_vortex(np.ones((16, 16)), size=0.2, depth=0.5, model="x")
    with pytest.raises(ValueError, match="depth"):
        inverse.fit_vortex(np.ones((16, 16)), size=0.2, depth=0.0)
    with pytest.raises(ValueError, match="count"):
        inverse.fit_vortex(np.ones((16, 16)), size=0.2, depth=0.5, count=0)
    with pytest.raises(ValueError, match="resolution"):
        inverse.fit_vortex(np.ones((16, 16)), size=0.2, depth=0.5, resolution=4)


def test_fit_vortex_program_has_no_host_callback_and_refuses_a_start_below_the_floor(truth):
    # the solver's step renders with checks=False (JAX's persistent cache keeps no program with
    # a host callback); a surface the model refuses gives NaN residuals (the solver rejects the
    # trial point), and a start it refuses is an error. The Rankine centre dips
    # GAM^2 / (4 pi^2 A^2 g) = 7.2 mm: a floor 5 mm down is reached.
    from inverse import _solve, vortex

    spec = vortex._Spec(SIZE, 16, 32, "rankine", 1, G)
    problem = vortex.VortexProblem(jnp.zeros((16, 16)), jnp.asarray(DEPTH), jnp.asarray(1.333), spec, True)
    p = problem.to_params(vortex.VortexParams(TRUE_C, np.array([A]), np.array([GAM])))
    state = _solve.init(vortex.solver_residuals, p, problem)
    # the compiled Levenberg-Marquardt step of the driver, as fit_vortex runs it
    text = _solve.step.lower(vortex.solver_residuals, state, problem, True, 6, 1e-5, 1e-7).as_text()
    assert "stablehlo.while" in text and "callback" not in text
    assert np.all(np.isnan(np.asarray(vortex._render_plain(spec, p, 0.005, 1.333))))
    assert np.all(np.isfinite(np.asarray(vortex._render_plain(spec, p, DEPTH, 1.333))))
    start = vortex.VortexParams(TRUE_C, np.array([A]), np.array([GAM]))
    with pytest.raises(ValueError, match="starting vortices cannot be rendered.*floor"):
        inverse.fit_vortex(truth, size=SIZE, depth=0.005, init=start, resolution=32, max_steps=2)


def test_fit_vortex_memory_budget(truth):
    # refused before anything is allocated, naming the mesh; the default mesh is named as such
    need = inverse.vortex.fit_bytes(FIT_M, 256, 1, 8)
    with pytest.raises(ValueError, match=r"memory budget.*reduce resolution \(the default here: fit_mesh\(...\) = 256"):
        inverse.fit_vortex(truth, size=SIZE, depth=DEPTH, memory_budget=need - 1)
    with pytest.raises(ValueError, match=r"reduce resolution \(nodes per side"):
        inverse.fit_vortex(truth, size=SIZE, depth=DEPTH, resolution=1024, memory_budget="64M")
    with pytest.raises(ValueError, match="memory_budget"):
        inverse.fit_vortex(truth, size=SIZE, depth=DEPTH, memory_budget="lots")
    # the estimate: 2.9 GiB for one vortex on a 1024² mesh in float64
    assert 2.8 * 2**30 < inverse.vortex.fit_bytes(128, 1024, 1, 8) < 3.0 * 2**30


def test_cli_fit_vortex(references, default_fits, tmp_path, capsys):
    from jaxcaustics.cli import main

    path = tmp_path / "image.npy"
    np.save(path, references["lamb_oseen", "S1"])
    png = tmp_path / "fit.png"
    argv = ["fit-vortex", str(path), "--size", str(SIZE), "--depth", str(DEPTH)]
    # the scene, model and mesh (the default, 96) of a default fit: its compiled step, 6 steps
    # (Rankine's 256^2 mesh: 11 steps of ~4 s each at the tests' -O0)
    assert main([*argv, "--model", "lamb_oseen", "--png", str(png)]) == 0
    captured = capsys.readouterr()
    out = captured.out
    assert out.startswith("converged") and png.is_file()
    fit = default_fits["lamb_oseen", "S1"]
    line = next(t for t in out.splitlines() if t.startswith("vortex 1"))
    assert f"core radius {fit.core_radius[0]:.5f}" in line
    # progress on stderr as `jaxcaustics fit` prints it: what is fitted, then one line per solver step
    err = captured.err.splitlines()
    assert err[0].startswith("fitting 1 lamb_oseen vortex to"), captured.err
    steps = [t for t in err if t.startswith("  mesh 96^2 step")]
    assert len(steps) == fit.steps and "misfit" in steps[-1], captured.err
    assert main(["fit-vortex", str(tmp_path / "missing.npy"), "--size", "0.2", "--depth", "0.5"]) == 2
    assert "jaxcaustics: error: image file" in capsys.readouterr().err
    np.save(path, np.ones((8, 9)))
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "image must be a square" in err and len(err.splitlines()) == 1  # bad input: one line, no progress


def test_vortex_transforms():
    shadow = jax.jit(jc.rankine_shadow)(A, GAM, DEPTH)
    eager = jc.rankine_shadow(A, GAM, DEPTH)
    for f in ("K", "core_disk_radius", "core_intensity", "caustic_radius", "critical_depth"):
        np.testing.assert_allclose(getattr(shadow, f), getattr(eager, f), rtol=1e-14)
    radii = jax.vmap(lambda a: jc.rankine_shadow(a, GAM, DEPTH).core_disk_radius)(jnp.array([0.02, 0.03]))
    np.testing.assert_allclose(radii[1], eager.core_disk_radius, rtol=1e-14)
    # d(caustic radius)/dΓ = R_c / (2Γ) since R_c ∝ K^(1/4) ∝ Γ^(1/2)
    g = jax.grad(lambda gam: jc.rankine_shadow(A, gam, DEPTH).caustic_radius)(GAM)
    np.testing.assert_allclose(g, eager.caustic_radius / (2 * GAM), rtol=1e-12)
    mesh = jax.jit(lambda c: jc.Vortices(c, A, GAM, SIZE, 16, "lamb_oseen").mesh().h)(jnp.zeros((1, 2)))
    eager_mesh = jc.Vortices(jnp.zeros((1, 2)), A, GAM, SIZE, 16, "lamb_oseen").mesh().h
    np.testing.assert_allclose(mesh, eager_mesh, rtol=1e-14)
