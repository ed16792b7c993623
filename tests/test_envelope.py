"""Caustic envelope math: foci, sheets, sections, folds and cusps (jaxcaustics.envelope)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tests.analytic import snell
from tests.helpers import check_grad, fd_directional

import jaxcaustics as jc
from jaxcaustics import envelope as env
from jaxcaustics._scenes import random_waves

N_IOR = 1.333


def _sample(waves, n):
    """Heights of a SineWaves on the DESIGN n x n grid, in NumPy (no op-by-op dispatch)."""
    t = -waves.size / 2 + np.arange(n) * waves.size / n
    x, y = np.meshgrid(t, t)
    a, kx, ky, ph = (np.asarray(v)[:, None, None] for v in (waves.amplitude, waves.kx, waves.ky, waves.phase))
    return jnp.asarray(np.sum(a * np.sin(kx * x + ky * y + ph), 0))
R = 2.0  # mirror radius (m)
# one compiled focal_distances per grid shape (the Python-number options are static)
_foci = jax.jit(env.focal_distances, static_argnames=("size", "ior", "sun", "periodic"))


# --- the focal quadratic ---------------------------------------------------------------------


def test_focal_roots_stable_and_ordered():
    # a (s - s1)(s - s2) with widely separated roots: the naive formula loses the small one.
    s_true = np.array([[1.0, 1e8], [-3.0, 2.0], [0.5, -1e-3], [-2.0, -7.0], [4.0, 4.0]])
    a = np.array([1.0, -2.0, 3e-4, 0.7, 1.5])
    b = -a * s_true.sum(1)
    c = a * s_true.prod(1)
    s1, s2 = env.focal_roots(jnp.asarray(a), jnp.asarray(b), jnp.asarray(c))
    power = 1 / s_true
    want = np.where(power[:, :1] >= power[:, 1:], s_true, s_true[:, ::-1])  # larger power first
    np.testing.assert_allclose(np.stack([s1, s2], 1), want, rtol=1e-12)
    assert float(s1[0]) == pytest.approx(1.0, rel=1e-14)  # no cancellation


def test_focal_roots_degenerate_cases():
    a = jnp.array([0.0, 0.0, 1.0, 1.0, 0.0])
    b = jnp.array([2.0, 0.0, 1.0, -3.0, -1.0])
    c = jnp.array([-4.0, 1.0, 1.0, 0.0, 1.0])
    s1, s2 = env.focal_roots(a, b, c)
    # a = 0: one sheet at +inf; a = b = 0: flat, both at +inf; complex (b^2 < 4ac): both at
    # 1/Re(power) = -2c/b; c = 0 (grazing ray): a focus on the surface itself (s = 0) first.
    np.testing.assert_array_equal(np.asarray(s1), [2.0, np.inf, -2.0, 0.0, 1.0])
    np.testing.assert_array_equal(np.asarray(s2), [np.inf, np.inf, -2.0, 3.0, np.inf])
    # gradients: finite; the finite root is smooth through a = 0 (FD check); inf roots have 0.
    f1 = jax.jit(lambda x: env.focal_roots(x[0], x[1], x[2])[0])
    g = check_grad(f1, jnp.array([0.0, 2.0, -4.0]), jax.random.PRNGKey(1), eps=1e-7)
    assert np.isfinite(np.asarray(g)).all()
    g2 = jax.jit(jax.vmap(jax.grad(lambda x: env.focal_roots(x[0], x[1], x[2])[1])))
    np.testing.assert_array_equal(np.asarray(g2(jnp.array([[0.0, 2.0, -4.0], [0.0, 0.0, 1.0]]))), 0.0)


def _power_loss(h):
    """Weighted sum of the squared focal powers (1/s1)^2 + (1/s2)^2 (1/m^2): smooth in h (each
    power alone has a cone at umbilics, where the two roots meet)."""
    total = 0.0
    for s in env.focal_distances(h, size=1.0):
        fin = jnp.isfinite(s)
        total = total + jnp.where(fin, 1 / jnp.where(fin, s, 1.0), 0.0) ** 2
    return jnp.sum(total * jnp.cos(jnp.arange(h.size).reshape(h.shape)))


_power_loss_jit = jax.jit(_power_loss)
_power_grad = jax.jit(jax.grad(_power_loss))


def test_flat_surface_foci_at_infinity_with_finite_gradients():
    h = jnp.zeros((16, 16))
    s1, s2 = _foci(h, size=1.0)
    assert np.all(np.isinf(np.asarray(s1))) and np.all(np.isinf(np.asarray(s2)))
    # the powers 1/s are smooth through flat (s itself, ~ 1/curvature, is not: its gradient
    # at an infinite root is 0 by convention, see test_focal_roots_degenerate_cases)
    np.testing.assert_array_equal(np.asarray(_power_grad(h)), 0.0)


# --- the spherical mirror (Watt Fig. 4): trumpet = nephroid of revolution + axis sheet -----------


def _bowl(theta, phi):
    """Parallel light travelling down (-z) reflected inside the lower hemisphere of radius R."""
    p = R * jnp.stack([jnp.sin(theta) * jnp.cos(phi), jnp.sin(theta) * jnp.sin(phi), -jnp.cos(theta)])
    return p, jc.reflect(jnp.array([0.0, 0.0, -1.0]), -p / R)


@pytest.fixture(scope="module")
def bowl_field():
    return env.ray_field_from_function(_bowl, jnp.linspace(1e-4, 1.5, 41), jnp.linspace(0.0, 2 * np.pi, 9))


def test_nephroid_sheet_points(bowl_field):
    q1, q2 = (np.asarray(q) for q in bowl_field.sheets())
    rho, xi = np.hypot(q1[..., 0], q1[..., 1]), -q1[..., 2]  # (distance from axis, height below centre)
    # the nephroid x = R(3 cos t - cos 3t)/4, y = R(3 sin t - sin 3t)/4, cusp axis along x: its
    # implicit form (x² + y² - R²/4)³ = (27/64) R⁴ y² checks the points without the parameter.
    lhs = (xi**2 + rho**2 - R**2 / 4) ** 3
    assert np.max(np.abs(lhs - 27 / 64 * R**4 * rho**2)) < 1e-12 * R**6
    theta = np.asarray(jnp.linspace(1e-4, 1.5, 41))[None, :]
    assert np.max(np.abs(rho - R * (3 * np.sin(theta) - np.sin(3 * theta)) / 4)) < 1e-6 * R
    assert np.max(np.abs(xi - R * (3 * np.cos(theta) - np.cos(3 * theta)) / 4)) < 1e-6 * R
    # the second sheet degenerates onto the axis; both meet at the cusp, the paraxial focus R/2
    assert np.max(np.hypot(q2[..., 0], q2[..., 1])) < 1e-9 * R
    np.testing.assert_allclose(q1[:, 0], [[0.0, 0.0, -R / 2]] * q1.shape[0], atol=1e-6 * R)
    np.testing.assert_allclose(q2[:, 0], [[0.0, 0.0, -R / 2]] * q1.shape[0], atol=1e-6 * R)


def test_nephroid_section_cusp_at_half_radius():
    # The meridional section: rays in the plane, map (theta, s) -> point M(theta) + s r(theta).
    # Its critical curve is s = s1(theta); the critical values are the nephroid, with its one
    # cusp at the paraxial focus R/2 on the axis (theta = 0) and folds elsewhere.
    th, s = np.linspace(-1.2, 1.2, 121), np.linspace(0.05 * R, 0.9 * R, 86)

    def plane_point(t, ss):
        m = R * jnp.stack([jnp.sin(t), -jnp.cos(t)])
        d, n = jnp.array([0.0, -1.0]), -m / R
        r = d - 2 * jnp.dot(d, n) * n
        return m + ss * r

    ss, tt = np.meshgrid(s, th, indexing="ij")
    pts = jax.jit(jax.vmap(plane_point))(tt.ravel(), ss.ravel()).reshape(ss.shape + (2,))
    jac = jax.jit(jax.vmap(jax.jacfwd(plane_point, argnums=(0, 1))))(tt.ravel(), ss.ravel())
    jac = np.stack([jac[0] * (th[1] - th[0]), jac[1] * (s[1] - s[0])], -1).reshape(ss.shape + (2, 2))
    sec = env.critical_curves(np.asarray(pts), jac)
    assert sec.cusps.shape == (1, 2)
    np.testing.assert_allclose(sec.cusps[0], [0.0, -R / 2], atol=2e-3 * R)
    pts = np.concatenate([c.points for c in sec.curves])
    t = np.linspace(-np.pi / 2, np.pi / 2, 200001)
    nephroid = R * np.stack([3 * np.sin(t) - np.sin(3 * t), -(3 * np.cos(t) - np.cos(3 * t))], -1) / 4
    dist = np.array([np.min(np.hypot(*(q - nephroid).T)) for q in pts])  # sample spacing 2e-5 R
    # marching squares is second order: grid 0.02 rad x 0.01 R, measured 4.4e-5 R
    assert len(pts) > 100 and dist.max() < 1e-4 * R, dist.max()


# --- water: a sine wave ----------------------------------------------------------------------


def _cos_heights(amp, k, n=64, size=1.0):
    x = -size / 2 + np.arange(n) * size / n
    return np.broadcast_to(amp * np.cos(k * x)[None, :], (n, n)).copy(), x


def test_cosine_first_focus_paraxial_limit():
    k = 2 * np.pi * 4
    errs = []
    for ak in (0.1, 0.03, 0.01):
        h, _ = _cos_heights(ak / k, k)
        s1, s2 = _foci(h, size=1.0, ior=N_IOR)
        depth = float(s1[0, 32]) - ak / k  # the crest (x = 0) focus, below the mean level z = 0
        paraxial = 1 / ((1 - 1 / N_IOR) * (ak / k) * k**2)
        errs.append(abs(depth / paraxial - 1))
        # the cylindrical sheet is at infinity (power 0: s2 under a crest, s1 under a trough,
        # whose focus is virtual, of negative power; at the inflections and, since the mesh's two
        # slopes come from one complex transform (jaxcaustics/_surfaces.py), everywhere up to
        # rounding: |h_y| ~ 1e-18, a power ~1e-31; the exact a = 0 and flat cases are tested above)
        assert np.all(np.maximum(np.abs(np.asarray(s1)), np.abs(np.asarray(s2))) > 1e12)
        assert abs(float(s2[0, 32])) > 1e25
        assert errs[-1] <= 1.01 * (1 - 1 / N_IOR) * ak**2  # the crest height A over s ~ (Ak)^2
    assert errs[0] > errs[1] > errs[2]


def test_cosine_focus_matches_ray_crossing():
    # Exact Snell, steep wave (A k = 0.3): the focus of the ray from x0 is the limit of the
    # crossing of its neighbours' rays x0 ± dx (NumPy Snell, error O(dx^2)).
    k, amp = 2 * np.pi * 2, 0.3 / (2 * np.pi * 2)
    h, x = _cos_heights(amp, k)
    s1 = np.asarray(_foci(h, size=1.0, ior=N_IOR)[0][0])

    def ray(xx):
        hx = -amp * k * np.sin(k * xx)
        nrm = np.stack([-hx, 0 * xx, 1 + 0 * xx], -1) / np.sqrt(1 + hx**2)[..., None]
        t = snell(np.broadcast_to([0.0, 0.0, -1.0], nrm.shape), nrm, 1 / N_IOR)
        return np.stack([xx, amp * np.cos(k * xx)], -1), t[..., [0, 2]]

    dx = 1e-5
    for j in [32, 33, 35, 36, 38]:  # crest and its converging flank (s1 > 0 there)
        (p0, t0), (pa, ta), (pb, tb) = ray(x[j]), ray(x[j] - dx), ray(x[j] + dx)
        # pa + sa ta = pb + sb tb
        sa, _ = np.linalg.solve(np.stack([ta, -tb], 1), pb - pa)
        cross = pa + sa * ta
        s_direct = np.dot(cross - p0, t0)
        assert abs(s1[j] / s_direct - 1) < 1e-6, (j, s1[j], s_direct)


# --- principal curvatures at normal incidence ----------------------------------------------------


def _expected_normal_incidence(hess, grad, mirror):
    """s_i = n / ((n - 1) kappa_i) (refraction) or -1 / (2 kappa_i) (mirror), kappa_i the principal
    curvatures (positive for a crest: converging), from the Monge shape operator I^-1 II."""
    g = np.asarray(grad, float)
    first = np.eye(2) + np.outer(g, g)
    second = -np.asarray(hess, float) / np.sqrt(1 + g @ g)
    kappa = np.linalg.eigvals(np.linalg.solve(first, second)).real
    s = -1 / (2 * kappa) if mirror else N_IOR / ((N_IOR - 1) * kappa)
    power = 1 / s
    return s[np.argsort(-power)]


@pytest.mark.parametrize("mirror", [False, True])
def test_normal_incidence_principal_curvatures(mirror):
    # A tilted surface lit along its normal at the origin; an off-diagonal Hessian and cubic terms.
    gx, gy = 0.3, -0.2
    hess = np.array([[-1.5, 0.4], [0.4, -0.6]])

    def height(x, y):
        return gx * x + gy * y + 0.5 * (hess[0, 0] * x * x + 2 * hess[0, 1] * x * y + hess[1, 1] * y * y) + x**3 - x * y * y

    sun = (gx, gy, -1.0)  # travels along -normal
    fn = env.height_function_rays(height, ior=N_IOR, sun=sun, mirror=mirror)
    field = env.ray_field_from_function(fn, jnp.zeros(1), jnp.zeros(1))
    s1, s2 = field.foci()
    np.testing.assert_allclose([float(s1[0, 0]), float(s2[0, 0])], _expected_normal_incidence(hess, (gx, gy), mirror), rtol=1e-12)


def test_periodic_height_field_principal_curvatures():
    # h = A cos(kx x) cos(ky y): a stationary crest at the origin, kappa = (A kx^2, A ky^2).
    n, amp, kx, ky = 64, 2e-3, 2 * np.pi * 3, 2 * np.pi * 2
    t = -0.5 + np.arange(n) / n
    h = amp * np.cos(kx * t)[None, :] * np.cos(ky * t)[:, None]
    s1, s2 = _foci(h, size=1.0, ior=N_IOR)
    want = N_IOR / ((N_IOR - 1) * amp * np.array([kx**2, ky**2]))
    np.testing.assert_allclose([float(s1[n // 2, n // 2]), float(s2[n // 2, n // 2])], want, rtol=1e-10)


def test_bounded_height_field_principal_curvatures():
    bump = jc.GaussianBump(jnp.asarray(0.01), jnp.asarray(0.15), jnp.zeros(2), size=1.0, resolution=81)
    # bounded: 4th-order differences, node 40 at the centre
    s1, s2 = jax.jit(lambda b: env.surface_ray_field(b).foci())(bump)
    want = N_IOR / ((N_IOR - 1) * 0.01 / 0.15**2)
    np.testing.assert_allclose([float(s1[40, 40]), float(s2[40, 40])], [want, want], rtol=2e-4)


def test_grid_ray_field_matches_analytic():
    th, ph = jnp.linspace(0.3, 1.2, 61), jnp.linspace(0.0, 0.6, 31)
    exact = env.ray_field_from_function(_bowl, th, ph)
    spacing = (float(th[1] - th[0]), float(ph[1] - ph[0]))
    foci = jax.jit(lambda p, r: env.ray_field_from_grid(p, r, spacing=spacing).foci())
    for a, b in zip(foci(exact.p, exact.r), jax.jit(env.RayField.foci)(exact)):
        np.testing.assert_allclose(np.asarray(a)[2:-2, 2:-2], np.asarray(b)[2:-2, 2:-2], rtol=1e-7)


def test_focal_distances_gradient_and_transforms(getkey):
    h0 = _sample(random_waves(1, count=4, max_slope=0.1, kmax=3), 16)
    g = _power_grad(h0)
    for _ in range(2):
        v = jax.random.normal(getkey(), h0.shape)
        fd = fd_directional(_power_loss_jit, h0, v, eps=1e-7)
        assert abs(float(jnp.vdot(g, v)) - float(fd)) < 1e-6 * abs(float(fd)), (float(jnp.vdot(g, v)), float(fd))
    batch = jax.vmap(lambda h: _foci(h, size=1.0)[0])(jnp.stack([h0, 2 * h0]))
    np.testing.assert_allclose(np.asarray(batch[1]), np.asarray(_foci(2 * h0, size=1.0)[0]), rtol=1e-12)


# --- the surface -> floor map ----------------------------------------------------------------


def test_plane_jacobian_is_the_map_determinant():
    sw = random_waves(2, count=4, max_slope=0.2, kmax=3)
    fn = env.height_function_rays(lambda x, y: sw.evaluate(x, y)[0], sun=(0.2, -0.3, -1.0))
    u = jnp.linspace(-0.4, 0.4, 9)
    depth = 1.3

    def floor_point(uu, vv):
        p, r, _ = fn(uu, vv)
        return (p + (-depth - p[2]) / r[2] * r)[:2]

    @jax.jit
    def compute():
        field = env.ray_field_from_function(fn, u, u)
        vv, uu = jnp.meshgrid(u, u, indexing="ij")
        det = lambda a, b: jnp.linalg.det(jnp.stack(jax.jacfwd(floor_point, (0, 1))(a, b), -1))
        return env.plane_jacobian(field, depth), env.plane_map(field, depth), jax.vmap(jax.vmap(det))(uu, vv), jax.vmap(jax.vmap(floor_point))(uu, vv)

    jac, (x, j2, valid), direct, x_direct = compute()
    np.testing.assert_allclose(np.asarray(jac), np.asarray(direct), rtol=1e-10)
    np.testing.assert_allclose(np.asarray(jnp.linalg.det(j2)), np.asarray(jac), rtol=1e-10)
    np.testing.assert_allclose(np.asarray(x), np.asarray(x_direct), atol=1e-14)
    assert bool(valid.all())


# one compiled renderer for every depth and sun below: caustic_map(h, ...) is exactly
# render(HeightField(h), Sun(sun), Water(ior), Floor(depth, M)).irradiance, with depth and sun
# traced arrays.
_MAP, _OS = 64, 2


@eqx.filter_jit
def _caustic_map(h, sun, depth):
    return jc.render(jc.HeightField(h, 1.0), jc.Sun(sun), jc.Water(N_IOR), jc.Floor(depth, _MAP), oversample=_OS).irradiance


@pytest.fixture(scope="module")
def waves():
    return random_waves(3, count=6, max_slope=0.15, kmax=5, resolution=64)  # first caustic at 1.18 m


def test_point_irradiance_matches_caustic_map(waves):
    # Weak regime (depth 0.3 m, a quarter of the first caustic's depth): one preimage per floor
    # point, E(X) = E0 |N.L| / |J|. Pixel means by 2x2 Gauss points at Newton-inverted preimages.
    sun, depth = jnp.array([0.3, -0.2, -1.0]), 0.3
    img = _caustic_map(_sample(waves, 64), sun, jnp.asarray(depth))
    fn = env.height_function_rays(lambda x, y: waves.evaluate(x, y)[0], sun=tuple(np.asarray(sun)))

    def floor_point(uv):
        p, r, _ = fn(uv[0], uv[1])
        return (p + (-depth - p[2]) / r[2] * r)[:2]

    def invert(target):
        step = lambda _, uv: uv - jnp.linalg.solve(jax.jacfwd(floor_point)(uv), floor_point(uv) - target)
        return jax.lax.fori_loop(0, 8, step, target - depth * sun[:2] / -sun[2])

    c = -0.5 + (np.arange(_MAP) + 0.5) / _MAP
    g = np.array([-1.0, 1.0]) / (2 * np.sqrt(3) * _MAP)
    gx = np.broadcast_to(c[None, :, None, None] + g[None, None, None, :], (_MAP, _MAP, 2, 2))
    gy = np.broadcast_to(c[:, None, None, None] + g[None, None, :, None], (_MAP, _MAP, 2, 2))
    targets = jnp.stack([gx.ravel(), gy.ravel()], -1)

    @jax.jit
    def preimage_irradiance(targets):
        uv = jax.vmap(invert)(targets)
        field = env.ray_field_from_function(fn, uv[:, 0], uv[:, 1], grid=False)
        return env.plane_irradiance(field, depth), jax.vmap(floor_point)(uv) - targets

    e, miss = preimage_irradiance(targets)
    assert float(jnp.max(jnp.abs(miss))) < 1e-12
    e = np.asarray(e).reshape(_MAP, _MAP, 4).mean(-1)
    err = np.abs(e - np.asarray(img)) / float(jnp.mean(img))
    # The map's mesh (128², piecewise-linear beams) converges as O(h^2): measured max/mean error
    # 2.8e-2 / 4.0e-3 (64² mesh), 7.7e-3 / 1.1e-3 (128²), 1.6e-3 / 2.8e-4 (256²).
    assert err.max() < 1.2e-2 and err.mean() < 1.6e-3, (err.max(), err.mean())


@pytest.fixture(scope="module")
def strong(waves):
    depth = 3.0
    h = _sample(waves, 64)
    img = _caustic_map(h, jnp.array([0.0, 0.0, -1.0]), jnp.asarray(depth))
    field = env.surface_ray_field(jc.HeightField(h, 1.0), oversample=2)
    return np.asarray(img), env.caustic_section(field, depth)


def _periodic_dist(a, b):
    d = np.abs(a[:, None, :] - b[None, :, :])
    return np.sqrt(np.sum(np.minimum(d, 1.0 - d) ** 2, -1))


def test_caustic_map_maxima_lie_on_sections(strong):
    from scipy.ndimage import maximum_filter

    img, sec = strong
    peaks = (img == maximum_filter(img, size=5, mode="wrap")) & (img > 4 * img.mean())
    iy, ix = np.nonzero(peaks)
    assert len(iy) > 20
    centres = np.stack([-0.5 + (ix + 0.5) / _MAP, -0.5 + (iy + 0.5) / _MAP], -1)
    curve = np.concatenate([c.points for c in sec.curves])
    dist_px = _periodic_dist(centres, curve).min(1) * _MAP
    assert dist_px.max() < 1.0, np.sort(dist_px)[-5:]  # measured: max 0.65 px, median 0.17 px (32 peaks)
    # the curves are dense at this depth: random floor points are within ~1.6 px too (median),
    # the peaks are much closer
    rng = np.random.default_rng(0)
    random_px = _periodic_dist(rng.uniform(-0.5, 0.5, (200, 2)), curve).min(1) * _MAP
    assert np.median(dist_px) < 0.25 * np.median(random_px), (np.median(dist_px), np.median(random_px))


def test_random_field_cusps_are_cusps(strong):
    # At a cusp the floor curve turns back on itself: the chords to the points a few samples
    # before and after point the same way. At a fold point they point opposite ways.
    _, sec = strong
    assert len(sec.cusps) > 10
    cos_at = []
    for c in sec.curves:
        pts, tan = c.points, c.tangency
        for i in range(4, len(pts) - 4):
            before, after = pts[i - 4] - pts[i], pts[i + 4] - pts[i]
            cs = np.dot(before, after) / (np.linalg.norm(before) * np.linalg.norm(after) + 1e-300)
            if np.abs(tan[i]) < min(np.abs(tan[i - 1]), np.abs(tan[i + 1])) and tan[i - 1] * tan[i + 1] < 0:
                cos_at.append(("cusp", cs))
            elif np.min(np.abs(tan[i - 4 : i + 5])) > 0.5:
                cos_at.append(("fold", cs))
    cusp = np.array([v for k, v in cos_at if k == "cusp"])
    fold = np.array([v for k, v in cos_at if k == "fold"])
    assert len(cusp) > 5 and len(fold) > 100
    assert np.median(cusp) > 0.5 and np.median(fold) < -0.9
    assert {c.sheet for c in sec.curves} == {1, 2}


# --- bad input ---------------------------------------------------------------------------------


def test_bad_input():
    with pytest.raises(ValueError, match="heights"):
        env.focal_distances(np.zeros((4, 5)), size=1.0)
    with pytest.raises(ValueError, match="size"):
        env.focal_distances(np.zeros((8, 8)), size=-1.0)
    with pytest.raises(ValueError, match="sun"):
        env.focal_distances(np.zeros((8, 8)), size=1.0, sun=(0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="ior"):
        env.focal_distances(np.zeros((8, 8)), size=1.0, ior=0.0)
    with pytest.raises(ValueError, match="points and directions"):
        env.ray_field_from_grid(np.zeros((8, 8, 3)), np.zeros((8, 7, 3)), spacing=(1.0, 1.0))
    with pytest.raises(ValueError, match="spacing"):
        env.ray_field_from_grid(np.zeros((8, 8, 3)), np.zeros((8, 8, 3)), spacing=(1.0, 0.0))
    with pytest.raises(ValueError, match="1-D grid axes"):
        env.ray_field_from_function(_bowl, jnp.zeros((2, 2)), jnp.zeros(2))
    off_grid = env.ray_field_from_function(_bowl, jnp.ones(3), jnp.ones(3), grid=False)
    with pytest.raises(ValueError, match="regular grid"):
        env.caustic_section(off_grid, 1.0)
