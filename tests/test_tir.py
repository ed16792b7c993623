"""Total internal reflection: light going from a denser medium into a lighter one (``ior < 1``).

With ``Water(ior=n)``, ``n < 1``, light above the surface is in the denser medium; a ray whose
incidence angle exceeds the critical angle asin(n) is totally reflected and carries nothing
into the water (``refract`` flags it and returns the mirror direction; the renderer gives that
node zero transmittance and places it on the floor along the grazing ray). Everything here is checked against closed forms or independent
NumPy computations, and the gradients against float64 central differences.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from tests.analytic import fresnel_T, snell
from tests.helpers import rel_l2

IOR = 0.75  # critical angle asin(0.75) = 48.59 deg; critical slope tan = 0.75/sqrt(1 - 0.75^2) = 1.134
CRIT = np.arcsin(IOR)
CRIT_SLOPE = IOR / np.sqrt(1 - IOR**2)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# --- the optics -----------------------------------------------------------------------------


def test_refract_flags_tir_and_reflects():
    eta = 1 / IOR
    th = np.radians([0.0, 20.0, 48.0, 48.5, 48.7, 60.0, 89.0])
    d = np.stack([np.sin(th), 0 * th, -np.cos(th)], -1)
    n = np.broadcast_to([0.0, 0.0, 1.0], d.shape)
    t, tir = jc.refract(jnp.asarray(d), jnp.asarray(n), eta)
    t, tir = np.asarray(t), np.asarray(tir)
    assert tir.tolist() == (th > CRIT).tolist()
    # under TIR: the mirror direction; otherwise Snell (sin t = sin i / n), unit, going down
    np.testing.assert_allclose(t[tir], np.asarray(jc.reflect(jnp.asarray(d), jnp.asarray(n)))[tir], atol=1e-15)
    np.testing.assert_allclose(t[~tir], snell(d[~tir], n[~tir], eta), atol=1e-14)
    np.testing.assert_allclose(np.hypot(t[~tir, 0], t[~tir, 1]), eta * np.sin(th[~tir]), atol=1e-14)
    T = np.asarray(jc.fresnel_transmittance(jnp.asarray(d), jnp.asarray(n), jnp.asarray(t), eta, jnp.asarray(tir)))
    assert np.all(T[tir] == 0.0)
    np.testing.assert_allclose(T[~tir], fresnel_T(np.cos(th[~tir]), eta), atol=1e-14)


def test_optics_gradients_finite_at_the_critical_angle():
    # the incidence angle passes through the critical angle: values and gradients stay finite
    def f(th):
        d = jnp.stack([jnp.sin(th), 0 * th, -jnp.cos(th)])
        n = jnp.array([0.0, 0.0, 1.0])
        t, tir = jc.refract(d, n, 1 / IOR)
        return jnp.sum(t) + jc.fresnel_transmittance(d, n, t, 1 / IOR, tir)

    for th in CRIT + np.array([-1e-9, 0.0, 1e-9, 1e-3]):
        v, g = jax.value_and_grad(f)(jnp.asarray(th))
        assert np.isfinite(float(v)) and np.isfinite(float(g)), (th, v, g)


# --- flat water -----------------------------------------------------------------------------


@pytest.mark.parametrize("deg", [30.0, 48.0, 48.7, 60.0])
@pytest.mark.parametrize("fresnel", [False, True])
def test_flat_water_beyond_the_critical_angle_is_dark(deg, fresnel):
    th = np.radians(deg)
    sun = (np.sin(th), 0.0, -np.cos(th))
    r = jc.render(jc.HeightField(jnp.zeros((16, 16)), 2.0), jc.Sun(sun), jc.Water(IOR, fresnel=fresnel), jc.Floor(0.5, 12))
    if th > CRIT:
        want = 0.0
    else:
        want = np.cos(th) * (fresnel_T(np.cos(th), 1 / IOR) if fresnel else 1.0)
    np.testing.assert_allclose(np.asarray(r.irradiance), want, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(float(r.incident), want * 4.0, rtol=1e-12, atol=1e-15)  # 2 m square
    assert abs(float(r.escaped)) < 1e-12


# --- a 1-D sine with TIR bands --------------------------------------------------------------
# h = A sin(k x) under an overhead sun: the incidence angle at slope h' is atan|h'|, so the
# light is totally reflected where |A k cos(k x)| > tan(critical angle). Over a period that is
# the fraction (2/pi) arccos(tan_c / (A k)) of the surface (for A k > tan_c).


def _sine(n, ak, periods=1):
    k = 2 * np.pi * periods
    x = -0.5 + np.arange(n) / n
    return ak / k, k, x, np.broadcast_to((ak / k) * np.sin(k * x)[None, :], (n, n)).copy()


def _node_transmittance(x, a, k, fresnel):
    """T at each node of the sine (exact slopes), from the NumPy Snell/Fresnel of tests.analytic."""
    hx = a * k * np.cos(k * x)
    cos_i = 1 / np.sqrt(1 + hx**2)
    ok = 1 - (1 / IOR) ** 2 * (1 - cos_i**2) > 0
    t = np.zeros_like(hx)
    t[ok] = fresnel_T(cos_i[ok], 1 / IOR) if fresnel else 1.0
    return t, ok


@pytest.mark.parametrize("n", [64, 96, 128])
def test_sine_transmitted_flux_is_the_non_tir_fraction(n):
    ak, depth = 1.5, 0.15  # amplitude 0.12 m: the floor is below every point of the surface
    a, k, x, h = _sine(n, ak, periods=2)
    r = jc.render(jc.HeightField(jnp.asarray(h), 1.0), jc.Sun(), jc.Water(IOR), jc.Floor(depth, 32))
    t, ok = _node_transmittance(x, a, k, False)
    # Per row of cells, the two triangles' vertex-averaged T sum to the trapezoid rule, so the
    # periodic total is the mean of the node values exactly: the TIR nodes carry nothing.
    np.testing.assert_allclose(float(r.incident), t.mean(), rtol=1e-12)
    # ... and that approaches the closed form: 4 TIR bands, each miscounted by < 1 node
    frac = 1 - 2 / np.pi * np.arccos(CRIT_SLOPE / ak)
    assert abs(float(r.incident) - frac) < 4 / n
    # all of it is on the (periodic) floor: nothing escapes
    E = np.asarray(r.irradiance)
    assert abs(float(r.escaped)) < 1e-12
    np.testing.assert_allclose(E.mean(), float(r.incident), rtol=1e-12)
    assert E.min() >= -1e-12 and np.ptp(E, axis=0).max() < 1e-12  # constant along y


def _ray_map(a, k, depth, m, fresnel, samples=2**21):
    """Exact 1-D ray map of the sine (overhead sun, ior < 1) as pixel means, TIR rays removed:
    midpoint samples of the surface, each sent along its exact Snell ray, weighted by T."""
    x = -0.5 + (np.arange(samples) + 0.5) / samples
    t, ok = _node_transmittance(x, a, k, fresnel)
    hx = a * k * np.cos(k * x[ok])
    nrm = _unit(np.stack([-hx, 0 * hx, 1 + 0 * hx], -1))
    ray = snell(np.broadcast_to([0.0, 0.0, -1.0], nrm.shape), nrm, 1 / IOR)
    s = (-depth - a * np.sin(k * x[ok])) / ray[:, 2]
    u = np.mod(x[ok] + s * ray[:, 0] + 0.5, 1.0) * m
    return np.bincount(np.floor(u).astype(int) % m, weights=t[ok], minlength=m) / samples * m


@functools.lru_cache(maxsize=None)
def _fresnel_scene(n=512, m=32, ak=1.52, depth=0.5):  # amplitude 0.24 m
    a, k, x, h = _sine(n, ak)
    E = np.asarray(jc.caustic_map(h, size=1.0, depth=depth, resolution=m, ior=IOR, fresnel=True))
    want = _ray_map(a, k, depth, m, True)
    t, ok = _node_transmittance(x, a, k, True)
    straddle = ok != np.roll(ok, -1)  # cells with one TIR and one transmitting node
    flux_straddling = float(np.sum(straddle * (t + np.roll(t, -1)) / 2) / n)
    return E, want, flux_straddling


def test_sine_with_tir_matches_the_exact_ray_map():
    # Fresnel on: the transmittance falls to 0 at the critical angle, as it physically does, so
    # the map is continuous across the TIR bands. One wave (amplitude 0.24 m), floor at 0.5 m.
    # Error budget: the cells that straddle a TIR band edge (one node totally reflected, one not)
    # carry the flux F_s; wherever the renderer puts it, the L1 error is at most 2 F_s (moved
    # away from where it belongs) plus the error of the other cells, which is the mesh error of
    # a sine without TIR: measured L1 3.1e-5 and 6.9e-5 for A k = 1.0 and 1.1 (below the
    # critical slope 1.134), same N, depth and map; we allow 1e-4.
    # Measured at N = 512: L1 = 0.43 F_s (a TIR node continued along the grazing ray); 1.36 F_s
    # when it was traced along its mirror direction (test_tir_boundary_flux_lands_where_its_light_goes).
    E, want, fs = _fresnel_scene()
    row = E.mean(axis=0)
    assert np.ptp(E, axis=0).max() < 1e-12
    l1 = np.abs(row - want).mean()
    assert l1 < 2 * fs + 1e-4, (l1, fs)
    assert rel_l2(row, want) < 0.01  # measured 0.12 % (0.34 % along the mirror direction)


def test_tir_boundary_flux_lands_where_its_light_goes():
    # If the straddling cells' light lands next to where it physically goes, the error is less
    # than that light's own flux F_s; an L1 error above F_s means part of it lands where none
    # of it belongs. A totally reflected node is placed along the grazing ray (the refracted
    # ray's limit at the critical angle, _optics.grazing): measured 0.43 F_s at N = 512. Traced
    # along its mirror direction, as the renderer once did, it was 1.36 F_s.
    E, want, fs = _fresnel_scene()
    l1 = np.abs(E.mean(axis=0) - want).mean()
    assert l1 < fs, (l1, fs)


# --- gradients ------------------------------------------------------------------------------

N, M = 32, 16
DEPTH = 0.2


def _tir_field(ak=1.5):  # lowest point -0.13 m (DEPTH = 0.2)
    t = -0.5 + np.arange(N) / N
    x, y = np.meshgrid(t, t)
    k = 2 * np.pi * 2
    a = ak / k
    # phases keep every caustic vertex off the pixel lines (there the map has kinks and a
    # central difference straddles them)
    return jnp.asarray(a * np.sin(k * x + 0.37) + 0.1 * a * np.sin(2 * np.pi * y + 0.3))


SUN = _unit([0.1, -0.05, -1.0])


@functools.lru_cache(maxsize=None)
@functools.cache  # one compilation per Fresnel setting, shared by the tests below
def _compiled(fresnel):
    """The loss and its gradient in (heights, ior, depth, sun), jitted together (one compilation;
    the finite differences use its value)."""
    w = jax.random.normal(jax.random.PRNGKey(7), (M, M))

    def loss(h, ior, depth, sun):
        return jnp.sum(w * jc.caustic_map(h, size=1.0, depth=depth, resolution=M, ior=ior, sun=sun, fresnel=fresnel))

    vg = jax.jit(jax.value_and_grad(loss, argnums=(0, 1, 2, 3)))
    return lambda *a: vg(*a)[0], vg


@pytest.mark.parametrize("fresnel", [False, True])
def test_tir_gradients_match_finite_differences(getkey, fresnel):
    # 44 % of the nodes are totally reflected; the nearest to the critical angle has
    # 1 - eta^2 sin^2 = 2.4e-3 (no node crosses it within the difference step). Near it the map
    # bends sharply, so the central difference in the heights needs a small step: measured
    # |AD - FD| / |FD| = 4e-5 at eps 1e-7, 4e-7 at 1e-8, 4e-8 at 1e-9; in ior, depth and the sun
    # <= 2e-7 at 1e-7.
    f, vg = _compiled(fresnel)
    x = (_tir_field(), jnp.asarray(IOR), jnp.asarray(DEPTH), jnp.asarray(SUN))
    _, g = vg(*x)
    assert all(np.all(np.isfinite(np.asarray(a))) for a in g)
    for i, eps in enumerate((1e-8, 1e-7, 1e-7, 1e-7)):  # one random direction per argument
        v = [jnp.zeros_like(a) for a in x]  # (a mixed one can cancel)
        v[i] = jax.random.normal(getkey(), jnp.shape(x[i]), jnp.float64)
        ad = float(jnp.vdot(g[i], v[i]))
        fd = (float(f(*[a + eps * b for a, b in zip(x, v)])) - float(f(*[a - eps * b for a, b in zip(x, v)]))) / (2 * eps)
        assert abs(ad - fd) <= 1e-5 * abs(fd), (i, ad, fd)


@pytest.mark.parametrize("fresnel", [False, True])
def test_tir_gradients_finite_at_the_critical_slope(fresnel):
    # Overhead sun, A k = tan(critical angle): the nodes at the steepest points of the sine sit
    # exactly on the critical angle (to rounding), on it or one rounding step either side.
    _, vg = _compiled(fresnel)
    a, k, x, h = _sine(N, CRIT_SLOPE, periods=2)
    cases = [(jnp.asarray(h), jnp.asarray([0.0, 0.0, -1.0]))]
    # flat water with the sun at the critical angle and one ulp-scale step either side of it
    for dth in (-1e-9, 0.0, 1e-9):
        th = CRIT + dth
        cases.append((jnp.zeros((N, N)), jnp.asarray([np.sin(th), 0.0, -np.cos(th)])))
    for hh, sun in cases:
        val, g = vg(hh, jnp.asarray(IOR), jnp.asarray(DEPTH), sun)
        assert np.isfinite(float(val))
        assert all(np.all(np.isfinite(np.asarray(a))) for a in g), sun
