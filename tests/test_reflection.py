"""Reflection from parametric specular patches (jaxcaustics/_mirror.py): the coffee cup's nephroid,
a flat mirror's exact map, energy, gradients, transforms and refusals (float64, small sizes)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics import envelope as env

R = 0.04  # m, the cup's radius
ELEV = np.radians(20.0)  # the sun's elevation above the liquid
H = 0.8 * R * np.tan(ELEV)  # the wall above the liquid: its top's rays land 0.8 R from the wall
SUN = (0.0, np.cos(ELEV), -np.sin(ELEV))  # travelling +y: the lit wall is at y > 0, the cusp at (0, R/2)
SIDE = 2.2 * R  # the receiver: the liquid's plane z = 0, a square a little larger than the cup
M = 132
PIX = SIDE / M  # R / 60
# The square is centred on the axis to within a third of a pixel: on the exact centre the cup's
# symmetry puts wall nodes exactly on pixel edges, where the rasteriser's reverse mode (long
# edges) is off (measured on one triangle: 1.9e-6 against 1.0e-7 by differences).
OX, OY = -SIDE / 2 + 0.31 * PIX, -SIDE / 2 + 0.27 * PIX
RES = (256, 32)


def liquid(m=M):
    """The liquid's surface z = 0: a square of side 2.2 R about the axis (beyond the disc only
    the O(h²) slivers of beams cut where their rays would meet the wall again)."""
    return jc.Rect("liquid", (OX, OY, 0.0), (SIDE, 0.0, 0.0), (0.0, SIDE, 0.0), (m, m))


def nephroid(t, r=R):
    """The nephroid of parallel light travelling +y inside a circle of radius r (cusp (0, r/2))."""
    return np.stack([r * (3 * np.sin(t) - np.sin(3 * t)) / 4, r * (3 * np.cos(t) - np.cos(3 * t)) / 4], -1)


NEPHROID = nephroid(np.linspace(-np.pi / 2, np.pi / 2, 200001))


def distance_to(points, curve):
    return np.array([np.min(np.hypot(*(curve - p).T)) for p in points])


def centres():
    return np.meshgrid(OX + (np.arange(M) + 0.5) * PIX, OY + (np.arange(M) + 0.5) * PIX, indexing="xy")  # x, y


@pytest.fixture(scope="module")
def cup():
    """The cup under a low sun (self-shadowing on: the near wall shadows the far wall's lower
    part, away from the nephroid), its map compiled once and reused by the tests below."""
    wall = jc.CylinderWall(R, 0.0, H, resolution=RES)
    res = jc.reflection_render(wall, jc.Sun(SUN), liquid())
    return wall, res, np.asarray(res.irradiance)


def _wall_rays(phi, z):
    d = jnp.asarray(SUN)
    p = jnp.stack([R * jnp.cos(phi), R * jnp.sin(phi), z])
    return p, jc.reflect(d, -jnp.stack([jnp.cos(phi), jnp.sin(phi), jnp.zeros_like(phi)]))


@pytest.fixture(scope="module")
def section():
    """The envelope module's caustic section of the lit wall's reflected rays on z = 0."""
    field = env.ray_field_from_function(_wall_rays, jnp.linspace(0.15, np.pi - 0.15, 241), jnp.linspace(0.0, H, 41))
    return env.caustic_section(field, 0.0)


# --- the nephroid ---------------------------------------------------------------------------------


def test_envelope_section_is_the_nephroid(section):
    """The critical curve of the wall's reflected ray field on the liquid (``envelope``) is the
    closed-form nephroid, with its one cusp R/2 from the axis."""
    pts = np.concatenate([c.points for c in section.curves])
    err = distance_to(pts, NEPHROID)
    assert len(pts) > 100 and err.max() < 1e-4 * R, err.max() / R
    assert section.cusps.shape == (1, 2)
    np.testing.assert_allclose(section.cusps[0], [0.0, R / 2], atol=1e-4 * R)


def _ridge_pixels(img, ts, half=3.0):
    """For each nephroid parameter t: the centre of the brightest pixel crossed by the normal to
    the curve within ``half`` pixels of it."""
    out = []
    for t in ts:
        c = nephroid(t)
        tan = np.array([3 * np.cos(t) - 3 * np.cos(3 * t), -3 * np.sin(t) + 3 * np.sin(3 * t)])
        nrm = np.array([-tan[1], tan[0]]) / np.hypot(*tan)
        q = c + (np.linspace(-half, half, 241) * PIX)[:, None] * nrm
        j = np.floor((q[:, 0] - OX) / PIX).astype(int)
        i = np.floor((q[:, 1] - OY) / PIX).astype(int)
        b = np.argmax(img[i, j])
        out.append([OX + (j[b] + 0.5) * PIX, OY + (i[b] + 0.5) * PIX])
    return np.array(out)


def test_bright_ridge_lies_on_the_nephroid(cup, section):
    """Across the caustic, the brightest pixel's centre lies within 1 px of the closed-form
    nephroid and of the envelope module's critical curve (the fold branches 12°-60° from the cusp)."""
    _, _, img = cup
    ts = np.radians(np.concatenate([np.linspace(12, 60, 25), -np.linspace(12, 60, 25)]))
    ridge = _ridge_pixels(img, ts)
    dist = distance_to(ridge, NEPHROID) / PIX
    assert dist.max() <= 1.0, dist.max()
    dist_env = distance_to(ridge, np.concatenate([c.points for c in section.curves])) / PIX
    assert dist_env.max() <= 1.0, dist_env.max()


def _ray_histogram(n_phi=3000, n_z=300, seed=0):
    """Jittered-stratified rays from the lit wall (φ in (0, π)), lit past the near wall's rim,
    reflected once and landed on z = 0 inside the disc, binned on the map: W/m² per pixel."""
    rng = np.random.default_rng(seed)
    d = np.asarray(SUN)
    dphi, dz = np.pi / n_phi, H / n_z
    phi = (np.arange(n_phi)[:, None] + rng.random((n_phi, n_z))) * dphi
    z = (np.arange(n_z)[None, :] + rng.random((n_phi, n_z))) * dz
    cos_a = np.sin(phi)  # incidence angle's cosine (sun along +y, normal -(cos φ, sin φ, 0))
    lit = z + 2 * R * cos_a * np.tan(ELEV) >= H  # the sun's ray comes in over the rim
    land = z / np.tan(ELEV)  # horizontal path to the liquid
    first = land <= 2 * R * cos_a  # before the chord ends at the wall
    rx, ry = -2 * cos_a * np.cos(phi) * d[1], d[1] - 2 * cos_a * np.sin(phi) * d[1]  # r = d - 2 (n·d) n
    qx, qy = R * np.cos(phi) + land * rx / d[1], R * np.sin(phi) + land * ry / d[1]
    w = cos_a * d[1] * R * dphi * dz * lit * first
    hist, _, _ = np.histogram2d(qy.ravel(), qx.ravel(), bins=M, range=[[OY, OY + SIDE], [OX, OX + SIDE]],
                                  weights=w.ravel())
    return hist / PIX**2


def test_map_against_traced_rays_and_cusp_on_axis(cup):
    """The map against 0.9 million stratified rays traced in the test (the exact geometry: the
    rim's shadow and the chord's end, not the beams' cut lines): the same power (1e-3), the same
    picture (L1 within 2 %), the same brightest pixel on the axis, and that pixel within 3 px of
    the cusp R/2 (inside it, where the two fold branches still cross the axis's pixels)."""
    _, _res, img = cup
    hist = _ray_histogram()
    assert abs(img.sum() / hist.sum() - 1) < 1e-3, img.sum() / hist.sum() - 1
    l1 = np.abs(img - hist).sum() / hist.sum()
    assert l1 < 0.02, l1
    j0 = int(np.floor(-OX / PIX))  # the column of the axis x = 0
    i_map, i_rays = int(np.argmax(img[:, j0])), int(np.argmax(hist[:, j0]))
    assert abs(i_map - i_rays) <= 1, (i_map, i_rays)
    y_max = OY + (i_map + 0.5) * PIX
    assert 0 < y_max - R / 2 <= 3 * PIX, (y_max - R / 2) / PIX
    # nothing beyond the disc but the cut beams' slivers, nothing on the dark side
    x, y = centres()
    outside = np.hypot(x, y) > R + PIX
    assert img[outside].sum() < 1e-7 * img.sum() and np.all(np.abs(img[y < -PIX]) < 1e-9 * img.max())
    assert np.all(img >= -1e-9 * img.max())


# --- energy ---------------------------------------------------------------------------------------


def _unit(g):
    """Margins at each triangle's vertices (T, 3) over the norm of their barycentric gradient."""
    nn = np.hypot(g[:, 1] - g[:, 0], g[:, 2] - g[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(nn[:, None] > 0, g / nn[:, None], np.where(g >= 0, 1e6, -1e6))


def _share(f):
    """The share of a triangle where the affine function with vertex values f is >= 0."""
    out = np.empty(len(f))
    for k, v in enumerate(f):
        pos = v >= 0
        if pos.all() or not pos.any():
            out[k] = float(pos.all())
            continue
        a = int(np.flatnonzero(pos)[0]) if pos.sum() == 1 else int(np.flatnonzero(~pos)[0])
        fa, fb, fc = v[a], v[(a + 1) % 3], v[(a + 2) % 3]
        corner = fa * fa / ((fa - fb) * (fa - fc))
        out[k] = corner if pos.sum() == 1 else 1 - corner
    return out


def cup_power(n_phi, n_z, d, z1, radius=R):
    """The model's rule for the cup (whole circle, self-shadowing on) written out in NumPy: per
    beam triangle E0 |A·d| (E0 = 1) times the share of it where the lit side, the sun's ray over
    the rim and the reflected ray reaching the liquid before the wall all hold (each margin linear
    over the triangle, scaled to its distance in the triangle's coordinates, the least taken)."""
    d = np.asarray(d, float) / np.linalg.norm(d)
    phi, z = np.meshgrid(np.linspace(-np.pi, np.pi, n_phi), np.linspace(0.0, z1, n_z))
    p = np.stack([radius * np.cos(phi), radius * np.sin(phi), z], -1)
    n = np.stack([-np.cos(phi), -np.sin(phi), 0 * phi], -1)
    nd = n @ d
    dh, dz = np.hypot(d[0], d[1]), -d[2]
    t_chord = 2 * radius * np.maximum(-nd / dh, 0) / dh  # ray length to the chord's end
    up = z + t_chord * dz  # the sun's ray traced back reaches the far wall at this height
    shadow = np.maximum(up - z1, -up) / dz
    down = z - t_chord * dz  # the reflected ray (r_z = d_z) meets the circle at this height
    out = np.maximum(-down / dz, (down - z1) / dz)  # = t_chord - s near the edge
    margins = [-nd, shadow, out]

    def tri(a):
        c = [a[:-1, :-1], a[:-1, 1:], a[1:, 1:], a[1:, :-1]]
        return np.concatenate([np.stack([c[k].ravel() for k in t], -1) for t in ((0, 1, 2), (0, 2, 3))])

    cut = np.min([_unit(tri(g)) for g in margins], axis=0)
    px, py, pz = (tri(p[..., k]) for k in range(3))
    e1 = np.stack([px[:, 1] - px[:, 0], py[:, 1] - py[:, 0], pz[:, 1] - pz[:, 0]], -1)
    e2 = np.stack([px[:, 2] - px[:, 0], py[:, 2] - py[:, 0], pz[:, 2] - pz[:, 0]], -1)
    return np.abs(0.5 * np.cross(e1, e2) @ d), _share(cut)


def test_energy_is_the_reflected_flux_reaching_the_liquid(cup):
    """Flux on the map = E0 Σ |N·L| AreaSpec over the beams' parts that are lit (past the rim's
    shadow) and reach the liquid on their first reflection, computed here independently, to 1e-9
    (the exact geometry's share, by traced rays, is checked to 1e-3 above)."""
    _wall, res, img = cup
    power, share = cup_power(*RES, SUN, H)
    want = float(np.sum(power * share))
    assert 0 < want < 0.9 * power.sum() and np.count_nonzero((share > 0) & (share < 1)) > 50
    np.testing.assert_allclose(img.sum() * PIX**2, want, rtol=1e-9)
    np.testing.assert_allclose(float(res.received), want, rtol=1e-9)
    np.testing.assert_allclose(float(res.reaching), want, rtol=1e-9)
    assert float(res.reflected) > 1.01 * want  # some reflected light would meet the wall again: dropped


# --- a flat mirror --------------------------------------------------------------------------------


def _overlap(lo, hi, edges):
    """Length of [lo, hi] ∩ [edges[k], edges[k+1]] for every k."""
    return np.clip(np.minimum(hi, edges[1:]) - np.maximum(lo, edges[:-1]), 0.0, None)


def _fresnel_reflectance(cos_i, n):
    sin_t = np.sqrt(1 - cos_i**2) / n
    cos_t = np.sqrt(1 - sin_t**2)
    rs = ((cos_i - n * cos_t) / (cos_i + n * cos_t)) ** 2
    rp = ((n * cos_i - cos_t) / (n * cos_i + cos_t)) ** 2
    return 0.5 * (rs + rp)


MIRROR_RES = (3, 4)
FLOOR = jc.Rect("floor", (0.0, -0.2, 0.0), (0.4, 0.0, 0.0), (0.0, 0.42, 0.0), (12, 20))  # 2 cm x 3.5 cm pixels


def test_flat_mirror_exact_map():
    """A vertical mirror facing -x under a sun travelling +x: the reflected light on z = 0 is
    the rectangle x in [a - z1 cot e, a - z0 cot e], y in [y0, y1] at E0 sin e times the Fresnel
    reflectance of glass (n = 1.5), partial pixels exact, on a non-square receiver (12 x 20)."""
    e, e0, a, y0, y1, z0, z1 = np.radians(35.0), 1.7, 0.37, -0.113, 0.161, 0.043, 0.211
    mirror = jc.PlaneMirror((a, y0, z0), (0.0, 0.0, z1 - z0), (0.0, y1 - y0, 0.0), resolution=MIRROR_RES)
    got = np.asarray(jc.reflection_map(mirror, jc.Sun((np.cos(e), 0.0, -np.sin(e)), e0), FLOOR, fresnel_ior=1.5))
    cot = 1 / np.tan(e)
    fx = _overlap(a - z1 * cot, a - z0 * cot, np.linspace(0.0, 0.4, 21)) / 0.02
    fy = _overlap(y0, y1, np.linspace(-0.2, 0.22, 13)) / 0.035
    want = e0 * np.sin(e) * _fresnel_reflectance(np.cos(e), 1.5) * fy[:, None] * fx[None, :]
    assert got.shape == (12, 20) and 0 < np.count_nonzero(want) < want.size
    assert np.any((want > 0) & (want < 0.99 * want.max()))  # partial pixels
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_tilted_mirror_uniform_and_conserving():
    """A tilted mirror under an oblique sun: a parallelogram on the floor, every pixel wholly
    inside it at E0 |r_z| R_F (the reflected sun's irradiance, Fresnel n = 1.5), and the total
    power E0 |n·d| area R_F."""
    d = np.array([0.6, 0.2, -0.75])
    d /= np.linalg.norm(d)
    o, u, v = np.array([0.39, -0.11, 0.05]), np.array([-0.04, 0.02, 0.2]), np.array([0.01, 0.2, 0.03])
    nrm = np.cross(u, v) / np.linalg.norm(np.cross(u, v))
    assert nrm @ d < 0  # the reflecting side faces the sun
    img = np.asarray(jc.reflection_map(jc.PlaneMirror(o, u, v, resolution=MIRROR_RES), jc.Sun(d), FLOOR,
                                       fresnel_ior=1.5))
    r = d - 2 * (d @ nrm) * nrm
    rf = _fresnel_reflectance(abs(nrm @ d), 1.5)
    q = np.array([c[:2] - c[2] / r[2] * r[:2] for c in (o, o + u, o + u + v, o + v)])  # landing parallelogram
    assert np.all((q[:, 0] > 0) & (q[:, 0] < 0.4) & (q[:, 1] > -0.2) & (q[:, 1] < 0.22))  # on the receiver

    def inside(x, y):
        e = [q[(k + 1) % 4] - q[k] for k in range(4)]
        s = np.array([e[k][0] * (y - q[k][1]) - e[k][1] * (x - q[k][0]) for k in range(4)])
        return np.all(s > 0, 0) | np.all(s < 0, 0)

    xx, yy = np.meshgrid(np.linspace(0.0, 0.4, 21), np.linspace(-0.2, 0.22, 13))
    c = inside(xx, yy)
    full = c[:-1, :-1] & c[:-1, 1:] & c[1:, :-1] & c[1:, 1:]
    assert full.sum() >= 8
    np.testing.assert_allclose(img[full], abs(r[2]) * rf, rtol=1e-12)
    np.testing.assert_allclose(img.sum() * 0.02 * 0.035, abs(nrm @ d) * np.linalg.norm(np.cross(u, v)) * rf, rtol=1e-12)


# --- gradients and transforms ---------------------------------------------------------------------


WEIGHTS = np.random.default_rng(1).random((M, M))


def _weighted(radius, sun):
    """A weighted sum of the cup's map (the fixture's compiled program)."""
    wall = jc.CylinderWall(radius, 0.0, H, resolution=RES)
    return jnp.sum(jnp.asarray(WEIGHTS) * jc.reflection_map(wall, jc.Sun(sun), liquid()))


def test_gradients_radius_and_sun_vs_finite_differences(cup):
    """d/dR and d/d(sun direction) of a weighted sum of the cup's map against float64 central
    differences (the beams' cut lines move with both: no mask flips). The map is piecewise smooth
    in the sun's direction (its derivative jumps a little where a cut line crosses a beam's
    vertex): differences with steps 1e-7 to 1e-5 differ by up to 3e-4, so the sun's tolerance is
    1e-4 (measured at 1e-6: 2e-6 and 8e-6); the radius only scales the cup (measured 1e-8)."""
    g_r, g_s = jax.jit(jax.grad(_weighted, argnums=(0, 1)))(jnp.asarray(R), jnp.asarray(SUN))
    assert np.isfinite(float(g_r)) and np.all(np.isfinite(np.asarray(g_s)))
    h, s0 = 1e-6, jnp.asarray(SUN)
    fd_r = (float(_weighted(R * (1 + h), s0)) - float(_weighted(R * (1 - h), s0))) / (2 * h * R)
    np.testing.assert_allclose(float(g_r), fd_r, rtol=1e-5)
    assert abs(fd_r) > 0
    for v in (jnp.asarray([1.0, 0.3, -0.2]), jnp.asarray([-0.4, 0.1, 0.5])):
        fd_s = (float(_weighted(R, s0 + h * v)) - float(_weighted(R, s0 - h * v))) / (2 * h)
        np.testing.assert_allclose(float(jnp.vdot(g_s, v)), fd_s, rtol=1e-4)


def test_vmap_over_suns_equals_one_render_each(cup):
    """``vmap`` over two suns built from traced directions equals one render per sun."""
    wall, rect = jc.CylinderWall(R, 0.0, H, resolution=RES), liquid()
    suns = jnp.asarray([SUN, [0.25, np.cos(ELEV), -1.1 * np.sin(ELEV)]])
    batched = jax.vmap(lambda s: jc.reflection_map(wall, jc.Sun(s), rect))(suns)
    for k in range(2):
        one = jc.reflection_map(wall, jc.Sun(suns[k]), rect)
        np.testing.assert_allclose(np.asarray(batched[k]), np.asarray(one), rtol=1e-12, atol=1e-9 * float(one.max()))
    assert not np.allclose(np.asarray(batched[0]), np.asarray(batched[1]))


# --- refusals -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: jc.CylinderWall(-0.04, 0.0, 0.01), "radius"),
        (lambda: jc.CylinderWall(0.04, 0.02, 0.01), "z1 must exceed z0"),
        (lambda: jc.CylinderWall(0.04, 0.0, 0.01, arc=(1.0, 1.0)), "arc"),
        (lambda: jc.CylinderWall(0.04, 0.0, 0.01, arc=(0.0, 7.0)), "arc"),
        (lambda: jc.CylinderWall(0.04, 0.0, 0.01, resolution=(1, 4)), "resolution"),
        (lambda: jc.CylinderWall(0.04, 0.0, 0.01, resolution=64), "resolution"),
        (lambda: jc.CylinderWall(0.04, 0.0, [0.01, 0.02]), "z1 must be a scalar"),
        (lambda: jc.CylinderWall(0.04, 0.0, 0.01, center=(0.0, 0.0, 1.0)), "center"),
        (lambda: jc.PlaneMirror((0, 0, 0), (1, 0, 0), (2, 0, 0)), "u and v"),
        (lambda: jc.PlaneMirror((0, 0, 0), (1, 0, 0), (0, 1)), "v must be a 3-vector"),
    ],
)
def test_bad_patches_are_refused(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_arguments_are_refused():
    wall = jc.CylinderWall(R, 0.0, H, resolution=(8, 4))
    sun, rect = jc.Sun(SUN), liquid(16)
    cases = [
        ({"patch": jc.GaussianBump(0.1, 0.1, jnp.zeros(2), 1.0, 8)}, "patch must be a jaxcaustics specular patch"),
        ({"sun": jc.PointLight((0.0, 0.0, 1.0))}, "sun must be a jaxcaustics.Sun"),
        ({"receiver": jc.Floor(1.0, 16)}, "receiver must be a jaxcaustics.Rect"),
        ({"reflectance": 1.5}, "reflectance"),
        ({"reflectance": np.ones(2) * 0.5}, "reflectance must be a scalar"),
        ({"fresnel_ior": -1.0}, "fresnel_ior"),
        ({"shadows": "yes"}, "shadows"),
        ({"span": 0}, "span"),
        ({"memory_budget": 1000}, "resolution"),
    ]
    for kw, match in cases:
        args = {"patch": wall, "sun": sun, "receiver": rect}
        args.update(kw)
        with pytest.raises(ValueError, match=match):
            jc.reflection_map(args.pop("patch"), args.pop("sun"), args.pop("receiver"), **args)
