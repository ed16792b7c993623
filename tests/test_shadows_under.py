"""Shadows of occluders under the water (Watt's case (ii)), several occluders, and a pencil that
crosses the surface (jc.Box(level="below"), jc.Cylinder, jaxcaustics/_shadows_under.py).

Geometry against independent NumPy code (support functions against sampled bodies, the
cylinder's polygon against its stated error); flat water under an oblique sun: the floor map
equals the lit square minus the body's projection along the refracted rays in every pixel
(box: 1e-12, cylinder: within its polygon's stated error), the pencil casts its dry part's
shadow along the sun and its wet part's along the refracted rays (exact on flat water); the
light a body removes equals the flux through its shadow (flat: 1e-12; over waves against rays
traced here with the exact normals); the case-(ii) edge over waves lies where traced rays put
it (0.05 px); gradients in the heights and the bodies' positions against float64 finite
differences; refusals. One compiled forward program for all the maps (a box under the water
and a cylinder anywhere: a body out of the way is moved outside the pool's square), one
gradient program.
"""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics import _shadows_under
from tests.test_shadows import _area, _clip, _edge_errors, _hull, _unit, _waves

S, H, IOR = 1.0, 0.5, 1.333
N = M = 32  # surface nodes and floor pixels per side
SUN = _unit((0.6, 0.3, -1.0))
BOX = (np.array((-0.21, -0.13, -0.31)), np.array((0.07, 0.11, -0.17)))
AWAY_BOX = (np.array((4.0, 4.0, -0.3)), np.array((4.1, 4.1, -0.2)))  # under the water, outside the pool
AWAY_CYL = (np.array((4.0, -4.0, -0.3)), np.array((4.0, -4.0, -0.2)), 0.01)
# the estimate covers the worst case (every beam's buffer full); these small programs take tens of
# MiB, and the machine's free memory (half of it is the default budget) varies with other jobs
BUDGET = "2G"


def _refracted(s):
    eta, c = 1 / IOR, -s[2]
    t = eta * s + (eta * c - np.sqrt(1 - eta * eta * (1 - c * c))) * np.array([0, 0, 1.0])
    return t / np.linalg.norm(t)


def _project(points, d, z):
    """``points`` (k, 3) moved along ``d`` onto the plane ``z``: (k, 2)."""
    return points[:, :2] + ((z - points[:, 2]) / d[2])[:, None] * d[:2]


def _cylinder_points(p, q, r, zcut=None, keep="above", k=256):
    """Points of the capped cylinder ``p -> q`` (radius ``r``): its end circles, or each of its
    generators cut to ``z >= zcut`` (``keep="above"``) or ``z <= zcut``."""
    a = (q - p) / np.linalg.norm(q - p)
    u = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    th = np.linspace(0, 2 * np.pi, k, endpoint=False)
    rim = r * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)
    c0, c1 = p + rim, q + rim
    if zcut is None:
        return np.concatenate([c0, c1])
    cut = c0 + ((zcut - c0[:, 2]) / (c1[:, 2] - c0[:, 2]))[:, None] * (c1 - c0)
    side = (lambda z: z >= zcut) if keep == "above" else (lambda z: z <= zcut)
    return np.concatenate([np.where(side(c[:, 2])[:, None], c, cut) for c in (c0, c1)])


def _lit_map(polys, e=abs(SUN[2])):
    """``e`` x the area of each floor pixel inside the surface's square moved by the flat
    refraction, minus the union of the convex ``polys`` (inclusion-exclusion)."""
    t = _refracted(SUN)
    square = np.array([[-S / 2, -S / 2], [S / 2, -S / 2], [S / 2, S / 2], [-S / 2, S / 2]]) + H * t[:2] / -t[2]
    px = S / M
    out = np.zeros((M, M))
    for i, j in itertools.product(range(M), range(M)):
        x0, y0 = -S / 2 + j * px, -S / 2 + i * px
        cell = _clip(np.array([[x0, y0], [x0 + px, y0], [x0 + px, y0 + px], [x0, y0 + px]]), square)
        near = [poly for poly in polys if len(cell) and np.all(poly.min(0) < cell.max(0)) and np.all(poly.max(0) > cell.min(0))]
        dark = 0.0
        for r in range(1, len(near) + 1):
            for comb in itertools.combinations(near, r):
                c = cell
                for poly in comb:
                    c = _clip(c, poly)
                dark += (-1) ** (r + 1) * _area(c)
        out[i, j] = e * (_area(cell) - dark) / px**2
    return out


def _box_corners(lo, hi):
    return np.array(list(itertools.product(*zip(lo, hi))))


@pytest.fixture(scope="module")
def floor_map():
    """The floor map of a scene with a box under the water and a cylinder (level "crossing":
    above, below or through the surface), one program, float64."""

    def run(surf, sun, lo, hi, start, end, radius):
        occ = (jc.Box(lo, hi, level="below"), jc.Cylinder(start, end, radius, level="crossing"))
        scene = jc.Scene(surf, jc.Sun(sun), jc.Water(IOR), jc.pool(S, H, M)[:1], occluders=occ)
        return jc.caustic_maps(scene, memory_budget=BUDGET)["floor"]

    fn = jax.jit(run)

    def call(surf, box=AWAY_BOX, cyl=AWAY_CYL, sun=SUN):
        args = [jnp.asarray(a, float) for a in (sun, *box, *cyl)]
        return np.asarray(fn(surf, *args))

    return call


def test_support_functions_match_sampled_bodies():
    rng = np.random.default_rng(1)
    nu = rng.normal(size=(3, 50))
    lo, hi = BOX
    box = jc.Box(lo, hi)
    assert box.level == "below"
    h, empty, _ = box.support(*jnp.asarray(nu))
    np.testing.assert_allclose(np.asarray(h), np.max(_box_corners(lo, hi) @ nu, axis=0), rtol=1e-13)
    assert not bool(empty)
    p, q, r = np.array((0.1, -0.2, -0.35)), np.array((0.3, 0.1, 0.25)), 0.03
    cyl = jc.Cylinder(p, q, r)
    assert cyl.level == "crossing"
    for cut_lo, cut_hi, pts in ((None, None, _cylinder_points(p, q, r, k=4096)),
                                (0.004, None, _cylinder_points(p, q, r, 0.004, "above", k=4096)),
                                (None, -0.004, _cylinder_points(p, q, r, -0.004, "below", k=4096))):
        h, empty, bad = cyl.support(*jnp.asarray(nu), cut_lo=cut_lo, cut_hi=cut_hi)
        want = np.max(pts @ nu, axis=0)
        assert np.all(np.asarray(h) >= want - 1e-13) and np.max(np.asarray(h) - want) < 1e-6
        assert not bool(empty) and not bool(bad)
    # a cut through an end disk is not modelled; a cut above the whole body leaves nothing
    assert bool(cyl.support(*jnp.asarray(nu), cut_lo=0.25)[2])
    assert bool(cyl.support(*jnp.asarray(nu), cut_lo=0.5)[1])


def test_cylinder_polygon_circumscribes_its_outline_within_the_stated_error():
    s = SUN
    p, q, r = np.array((0.1, -0.2, 0.35)), np.array((0.3, 0.1, 0.6)), 0.03
    cyl = jc.Cylinder(p, q, r, sides=32)
    poly = np.asarray(cyl.shadow_polygon(list(jnp.asarray(s))))
    exact = _hull(_project(_cylinder_points(p, q, r, k=2048), s, 0.0))
    assert _area(poly) > 0  # counter-clockwise
    err = cyl.outline_error(s)
    # it contains the exact outline and its area exceeds it by at most perimeter x error
    np.testing.assert_allclose(_area(_clip(exact, poly)), _area(exact), rtol=1e-9)
    perim = np.sum(np.linalg.norm(exact - np.roll(exact, 1, axis=0), axis=1))
    excess = _area(poly) - _area(exact)
    assert 0 < excess <= perim * err, (excess, perim * err)
    # each vertex lies within the error of the outline (its distance to the hull's edges)
    a, e = exact[None, :, :], np.roll(exact, -1, axis=0)[None, :, :] - exact[None, :, :]
    w = np.clip(np.sum((poly[:, None, :] - a) * e, -1) / np.sum(e * e, -1), 0, 1)
    d = np.min(np.linalg.norm(poly[:, None, :] - a - w[..., None] * e, axis=-1), axis=1)
    assert np.max(d) <= err * 1.0001 + 1e-12 and np.max(d) > 0.5 * err, (np.max(d), err)
    assert err / (S / M) < 0.01  # under a hundredth of a pixel here


def test_flat_water_floor_map_is_the_lit_square_minus_the_refracted_box(floor_map):
    lo, hi = BOX
    img = floor_map(_waves(0.0), box=BOX)
    want = _lit_map([_hull(_project(_box_corners(lo, hi), _refracted(SUN), -H))])
    assert want.min() == 0 and 0 < want[want > 0].min() < abs(SUN[2]) - 1e-3  # dark and partial pixels
    np.testing.assert_allclose(img, want, rtol=0, atol=1e-12)


def test_flat_water_cylinder_shadow_matches_geometry_within_its_polygon_error(floor_map):
    p, q, r = np.array((0.1, -0.2, -0.35)), np.array((0.25, 0.1, -0.12)), 0.03
    img = floor_map(_waves(0.0), cyl=(p, q, r))
    t = _refracted(SUN)
    want = _lit_map([_hull(_project(_cylinder_points(p, q, r), t, -H))])
    err = jc.Cylinder(p, q, r).outline_error(t) / (S / M)  # px
    # a pixel's lit share moves by at most the outline's shift times the outline's length in it
    diff = np.abs(img - want) / abs(SUN[2])
    assert np.max(diff) <= 1.5 * err, (np.max(diff), err)
    assert np.max(diff) < 0.01
    assert np.sum(want < abs(SUN[2]) - 1e-9) > 30  # a shadow of many pixels


def test_pencil_crossing_the_surface_casts_two_shadows(floor_map):
    """Flat water: the pencil's dry part (z >= 0) shadows along the sun, its wet part along the
    refracted rays; with the box under the water: one body above, two below."""
    p, q, r = np.array((-0.3, 0.25, -0.3)), np.array((-0.05, 0.3, 0.25)), 0.02
    img = floor_map(_waves(0.0), box=BOX, cyl=(p, q, r))
    t = _refracted(SUN)
    shift = H * t[:2] / -t[2]
    dry = _hull(_project(_cylinder_points(p, q, r, 0.0, "above"), SUN, 0.0)) + shift  # on the surface, then refracted
    wet = _hull(_project(_cylinder_points(p, q, r, 0.0, "below"), t, -H))
    box = _hull(_project(_box_corners(*BOX), t, -H))
    want = _lit_map([box, dry, wet])
    err = max(jc.Cylinder(p, q, r).outline_error(d) for d in (SUN, t)) / (S / M)
    assert np.max(np.abs(img - want)) / abs(SUN[2]) <= 2 * err
    # two shadows of the pencil, apart: each one's centre is dark, and they meet only near the waterline
    for poly in (dry, wet):
        c = np.mean(poly, axis=0)
        i, j = (int((c[k] + S / 2) // (S / M)) for k in (1, 0))
        assert img[i, j] < 0.5 * abs(SUN[2]), poly
    assert np.linalg.norm(np.mean(dry, axis=0) - np.mean(wet, axis=0)) > 0.2
    alone = _lit_map([box])
    blocked = (alone - img).sum() * (S / M) ** 2
    assert blocked > 0.8 * abs(SUN[2]) * (_area(dry) + _area(wet)) - 1e-3


def test_blocked_light_is_the_flux_through_the_shadow(floor_map):
    """Lit + shadowed = unshadowed. Flat water: the box removes E0 |s_z| times its shadow's area
    on the floor (1e-12). Over waves: the flux of the rays that meet the box, summed here over
    a fine grid of the surface with the exact heights, normals and refracted rays."""
    lo, hi = BOX
    px2 = (S / M) ** 2
    t = _refracted(SUN)
    flat = floor_map(_waves(0.0), box=BOX)
    plain = floor_map(_waves(0.0))
    shadow = _hull(_project(_box_corners(lo, hi), t, -H))
    assert abs((plain - flat).sum() * px2 - abs(SUN[2]) * _area(shadow)) < 1e-12
    surf = _waves(0.003)
    shadowed, plain = floor_map(surf, box=BOX), floor_map(surf)
    assert np.all(shadowed <= plain + 1e-12) and np.all(shadowed >= -1e-12)
    removed = (plain - shadowed).sum() * px2
    a, kx, ky, ph = (np.asarray(v) for v in (surf.amplitude, surf.kx, surf.ky, surf.phase))
    k = 800
    g = -S / 2 + (np.arange(k) + 0.5) * S / k
    x, y = np.meshgrid(g, g)
    arg = kx * x[..., None] + ky * y[..., None] + ph
    h = np.sum(a * np.sin(arg), -1)
    hx, hy = np.sum(a * kx * np.cos(arg), -1), np.sum(a * ky * np.cos(arg), -1)
    nrm = np.stack([-hx, -hy, np.ones_like(hx)], -1)
    flux = nrm @ -SUN * (S / k) ** 2  # E0 (N.L) dA per sample
    nu = nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)
    c = -(nu @ SUN)[..., None]
    eta = 1 / IOR
    tr = eta * SUN + (eta * c - np.sqrt(1 - eta * eta * (1 - c * c))) * nu
    o = np.stack([x, y, h], -1)
    with np.errstate(divide="ignore", invalid="ignore"):  # the slab test on each ray's line
        t0, t1 = (lo - o) / tr, (hi - o) / tr
    near, far = np.max(np.minimum(t0, t1), -1), np.min(np.maximum(t0, t1), -1)
    want = np.sum(flux[near < far])
    assert abs(removed - want) < 2e-3 * want, (removed, want)


def test_curved_edge_over_waves_follows_traced_rays(floor_map):
    """The box's top edge x = hi_x, z = hi_z seen along the refracted rays: in each floor row
    the ray through that edge landing in the row is traced here (the waves' exact normals,
    Newton on the two unknowns of its surface point), and the map's partial pixels put the
    edge within 0.05 px of it."""
    surf = _waves(0.005)
    s = _unit((0.5, 0.0, -1.0))
    lo, hi = np.array((-0.35, -0.3, -0.3)), np.array((-0.1, 0.3, -0.15))
    shadowed = floor_map(surf, box=(lo, hi), sun=s)
    plain = floor_map(surf, sun=s)
    a, kx, ky, ph = (np.asarray(v) for v in (surf.amplitude, surf.kx, surf.ky, surf.phase))

    def ray(x, y):
        arg = kx * x + ky * y + ph
        h = np.sum(a * np.sin(arg))
        nrm = _unit((-np.sum(a * kx * np.cos(arg)), -np.sum(a * ky * np.cos(arg)), 1.0))
        eta, c = 1 / IOR, -float(np.dot(s, nrm))
        return h, eta * s + (eta * c - np.sqrt(1 - eta**2 * (1 - c * c))) * nrm

    def residual(v, y_floor):
        h, t = ray(*v)
        return np.array([v[0] + (hi[2] - h) * t[0] / t[2] - hi[0], v[1] + (-H - h) * t[1] / t[2] - y_floor])

    def floor_x(y_floor):
        t0 = _refracted(s)
        v = np.array([hi[0] - hi[2] * t0[0] / t0[2], y_floor])
        for _ in range(30):
            f = residual(v, y_floor)
            jac = np.stack([(residual(v + e, y_floor) - f) / 1e-7 for e in np.eye(2) * 1e-7], axis=1)
            v = v - np.linalg.solve(jac, f)
        h, t = ray(*v)
        assert np.max(np.abs(residual(v, y_floor))) < 1e-12
        return v[0] + (-H - h) * t[0] / t[2]

    px = S / M
    errs, span = _edge_errors(shadowed, plain, floor_x, M)
    assert max(errs) < 0.05, max(errs)
    assert np.ptp(span) > 0.1 * px  # the edge is curved


def test_gradients_in_the_heights_and_the_positions_match_finite_differences(getkey):
    n, r = 10, 10
    rng = np.random.default_rng(7)
    h0 = jnp.asarray(0.003 * rng.normal(size=(n, n)))
    w = jnp.asarray(rng.normal(size=(r, r)))
    s = _unit((0.5, 0.3, -1.0))

    def loss(h, lo, hi, start, end):
        occ = (jc.Box(lo, hi, level="below"), jc.Cylinder(start, end, 0.03, sides=8, level="crossing"))
        scene = jc.Scene(jc.HeightField(h, S, periodic=False), jc.Sun(s), jc.Water(IOR), jc.pool(S, H, r)[:1],
                         occluders=occ)
        return jnp.sum(w * jc.caustic_maps(scene, memory_budget=BUDGET)["floor"])

    x = (h0, jnp.asarray((-0.25, -0.2, -0.3)), jnp.asarray((0.05, 0.1, -0.12)),
         jnp.asarray((0.15, -0.1, -0.3)), jnp.asarray((0.3, 0.15, 0.2)))  # a box below, a pencil through
    vg = jax.jit(jax.value_and_grad(loss, argnums=tuple(range(5))))
    f = lambda *a: vg(*a)[0]  # noqa: E731
    g = vg(*x)[1]
    assert all(np.all(np.isfinite(np.asarray(a))) for a in g)
    assert all(float(jnp.max(jnp.abs(a))) > 0 for a in g)
    for group in ((0,), (1, 2), (3, 4)):  # the heights, the box, the pencil
        v = [jnp.zeros_like(a) for a in x]
        for i in group:
            v[i] = jax.random.normal(getkey(), x[i].shape, dtype=jnp.float64)
        ad = sum(float(jnp.vdot(g[i], v[i])) for i in group)
        fd = float((f(*[a + 1e-6 * b for a, b in zip(x, v)]) - f(*[a - 1e-6 * b for a, b in zip(x, v)])) / 2e-6)
        assert abs(ad - fd) <= 1e-5 * abs(fd) + 1e-9, (group, ad, fd)


def test_what_is_not_modelled_is_refused(floor_map):
    with pytest.raises(ValueError, match="^radius must"):
        jc.Cylinder((0, 0, -0.3), (0, 0, -0.1), 0.0)
    with pytest.raises(ValueError, match="^sides must be a multiple of 4"):
        jc.Cylinder((0, 0, -0.3), (0, 0, -0.1), 0.02, sides=30)
    with pytest.raises(ValueError, match="^end must differ from start"):
        jc.Cylinder((0, 0, -0.3), (0, 0, -0.3), 0.02)
    with pytest.raises(ValueError, match="^level must be one of"):
        jc.Cylinder((0, 0, -0.3), (0, 0, -0.1), 0.02, level="under")
    with pytest.raises(ValueError, match="^level: the box spans z = -0.31 to -0.17 m, not 'above'"):
        jc.Box(*BOX, level="above")
    surf, sun = _waves(0.004), jc.Sun(SUN)
    under = jc.Box(*BOX)
    with pytest.raises(ValueError, match="^occluders: at most one occluder, a box above the water, is modelled on the walls"):
        jc.caustic_maps(jc.Scene(surf, sun, jc.Water(), jc.pool(S, H, 8), occluders=(under,)))
    floor = jc.pool(S, H, 8)[:1]
    with pytest.raises(ValueError, match="^light: shadows of occluders are modelled under a Sun"):
        jc.caustic_maps(jc.Scene(surf, jc.PointLight((0.0, 0.0, 3.0)), jc.Water(), floor, occluders=(under,)))
    with pytest.raises(ValueError, match="^occluders\\[1\\] must be"):
        jc.caustic_maps(jc.Scene(surf, sun, jc.Water(), floor, occluders=(under, "pencil")))
    periodic = jc.SineWaves(jnp.asarray([0.004]), jnp.asarray([2 * np.pi]), jnp.asarray([0.0]), jnp.asarray([0.0]), S,
                            resolution=8)
    with pytest.raises(ValueError, match="^surface: shadows of occluders are modelled on a bounded surface"):
        jc.caustic_maps(jc.Scene(periodic, sun, jc.Water(), floor, occluders=(under,)))
    # refused when the program runs (the shared program, its checks inside): a box "below" whose
    # top reaches the troughs (a ray would start inside it), and a pencil whose tilted end disk
    # lies in the waves' band
    with pytest.raises(Exception, match="occluders: an occluder under the water reaches up to the water surface"):
        floor_map(surf, box=(BOX[0], np.array((0.07, 0.11, -0.001))))
    tilted = (np.array((0.0, 0.0, -0.3)), np.array((0.3, 0.0, 0.0)), 0.02)  # its top disk spans z = +-0.014
    with pytest.raises(Exception, match="occluders: a cylinder crossing the water surface has an end disk"):
        floor_map(surf, cyl=tilted)
