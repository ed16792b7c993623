"""Shadows of an occluder above the water (Watt's case (i), jc.Box in jc.Scene).

The geometry against independent NumPy code (the box's projected hull, polygon clipping);
flat water under an oblique sun: the floor map equals the analytic one (the lit square minus
the hexagon moved by the refracted rays) in every pixel, partial pixels exact; over waves the
light a shadow removes is E0 |s_z| area(hexagon) whatever the waves (1e-9), and the curved
shadow edge lies where rays traced here put it (0.05 px); gradients in the heights and the
box's corners against float64 finite differences; refusals.
"""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics import _shadows

S, H, IOR = 1.0, 0.5, 1.333


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _area(p):
    p = np.asarray(p)
    if len(p) < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - y * np.roll(x, -1)))


def _clip(subject, clip):
    """Sutherland-Hodgman: the convex polygon ``clip`` (CCW) cut out of ``subject`` (CCW)."""
    out = [np.asarray(p, float) for p in subject]
    for j in range(len(clip)):
        a, b = np.asarray(clip[j], float), np.asarray(clip[(j + 1) % len(clip)], float)
        e = b - a
        if not out:
            break
        if np.allclose(e, 0):
            continue
        inp, out = out, []
        side = lambda p, a=a, e=e: e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0])  # noqa: E731
        for i in range(len(inp)):
            p, q = inp[i], inp[(i + 1) % len(inp)]
            fp, fq = side(p), side(q)
            if fp >= 0:
                out.append(p)
            if (fp >= 0) != (fq >= 0):
                out.append(p + (q - p) * fp / (fp - fq))
    return np.array(out) if out else np.zeros((0, 2))


def _hull(points):
    """Convex hull (CCW), monotone chain."""
    pts = sorted(map(tuple, np.round(points, 15)))
    cross = lambda o, a, b: (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


LO, HI = (-0.3, -0.1, 0.2), (0.05, 0.15, 0.25)
N = M = 32  # surface nodes and map pixels per side


@pytest.mark.parametrize("sun", [(0.6, 0.3, -1.0), (0.0, 0.0, -1.0), (-0.2, 0.0, -1.0), (0.1, -0.5, -1.0)])
def test_shadow_polygon_is_the_hull_of_the_projected_corners(sun):
    s = _unit(sun)
    poly = np.asarray(jc.Box(LO, HI).shadow_polygon(list(jnp.asarray(s))))
    corners = np.array(list(itertools.product(*zip(LO, HI))))
    proj = corners[:, :2] - (corners[:, 2] / s[2])[:, None] * s[:2]
    hull = _hull(proj)
    np.testing.assert_allclose(_area(poly), _area(hull), rtol=1e-12)
    assert _area(poly) > 0  # counter-clockwise
    # every vertex of the hull is a vertex of the polygon
    d = np.linalg.norm(hull[:, None, :] - poly[None, :, :], axis=-1)
    assert np.max(np.min(d, axis=1)) < 1e-12


def test_shadowed_fraction_matches_polygon_clipping():
    rng = np.random.default_rng(0)
    poly = np.asarray(jc.Box(LO, HI).shadow_polygon(list(jnp.asarray(_unit((0.4, 0.3, -0.8))))))
    tris = rng.uniform(-0.6, 0.6, (400, 3, 2))
    tris[::2] = tris[::2, ::-1]  # both orientations
    got = _shadows.shadowed_fraction([(jnp.asarray(tris[:, k, 0]), jnp.asarray(tris[:, k, 1])) for k in range(3)],
                                     jnp.asarray(poly))
    want = []
    for t in tris:
        ccw = t if _area(t) > 0 else t[::-1]
        want.append(_area(_clip(ccw, poly)) / abs(_area(t)))
    np.testing.assert_allclose(np.asarray(got), want, rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def pool_maps():
    """Pool maps with and without the box (one program each), float64."""
    def run(surf, sun, lo, hi, m, with_box=True):
        occ = (jc.Box(lo, hi),) if with_box else ()
        return jc.caustic_maps(jc.Scene(surf, jc.Sun(sun), jc.Water(IOR), jc.pool(S, H, m), occluders=occ))

    lit = jax.jit(run, static_argnames=("m", "with_box"))
    return lambda surf, sun, lo=LO, hi=HI, m=M, with_box=True: {
        k: np.asarray(v) for k, v in lit(surf, jnp.asarray(sun), jnp.asarray(lo), jnp.asarray(hi), m=m,
                                         with_box=with_box).items()}


def _power(maps):
    return sum(v.sum() * (S / v.shape[1]) * ((S if k == "floor" else H) / v.shape[0]) for k, v in maps.items())


def _refracted(s):
    eta = 1 / IOR
    c = -s[2]
    t = eta * s + (eta * c - np.sqrt(1 - eta * eta * (1 - c * c))) * np.array([0, 0, 1.0])
    return t / np.linalg.norm(t)


def test_flat_water_floor_map_is_the_lit_square_minus_the_moved_hexagon(pool_maps):
    m = M
    s = _unit((0.6, 0.3, -1.0))
    maps = pool_maps(_waves(0.0), s)
    # flat water: every ray is refracted alike, the floor map is the surface's square and the
    # box's shadow moved by the same displacement, at E0 |s_z| (no Fresnel)
    t = _refracted(s)
    shift = H * t[:2] / -t[2]
    poly = np.asarray(jc.Box(LO, HI).shadow_polygon(list(jnp.asarray(s)))) + shift
    square = np.array([[-S / 2, -S / 2], [S / 2, -S / 2], [S / 2, S / 2], [-S / 2, S / 2]]) + shift
    px = S / m
    want = np.zeros((m, m))
    for i, j in itertools.product(range(m), range(m)):
        x0, y0 = -S / 2 + j * px, -S / 2 + i * px
        cell = np.array([[x0, y0], [x0 + px, y0], [x0 + px, y0 + px], [x0, y0 + px]])
        lit = _area(_clip(_clip(cell, square), square)) - _area(_clip(_clip(cell, square), poly))
        want[i, j] = abs(s[2]) * lit / px**2
    assert want.min() == 0 and 0 < want[want > 0].min() < abs(s[2])  # dark and partial pixels
    np.testing.assert_allclose(maps["floor"], want, rtol=0, atol=1e-12)
    # the walls see no shadow here (the hexagon lands on the floor): as without the box
    plain = pool_maps(_waves(0.0), s, with_box=False)
    for k in maps:
        if k != "floor":
            np.testing.assert_allclose(maps[k], plain[k], rtol=0, atol=1e-12)


def _waves(amplitude=0.004):
    """``amplitude sin(kx (x + S/2)) sin(ky (y + S/2))`` (zero all round the rim: all the light
    lands on the floor and walls), as two plane waves spanning the closed square."""
    kx, ky = 4 * np.pi / S, 3 * np.pi / S
    a = jnp.asarray(amplitude, float) / 2
    phase = np.pi / 2 + kx * S / 2
    return jc.SineWaves(jnp.stack([a, -a]), jnp.asarray([kx, kx]), jnp.asarray([-ky, ky]),
                        jnp.asarray([phase - ky * S / 2, phase + ky * S / 2]), S, resolution=N, periodic=False)


@pytest.mark.parametrize("lo,hi", [(LO, HI), ((0.2, -0.3, 0.1), (0.7, 0.0, 0.3))])
def test_blocked_light_is_the_shadow_area_over_waves(pool_maps, lo, hi):
    """Lit + shadowed = unshadowed: the flux a box removes is E0 |s_z| times the area of its
    shadow on z = 0 for any surface under it (second case: a shadow that reaches a wall and
    leaves the water's square)."""
    s = _unit((0.6, 0.3, -1.0))
    surf = _waves()
    shadowed, plain = pool_maps(surf, s, lo, hi), pool_maps(surf, s, with_box=False)
    poly = np.asarray(jc.Box(lo, hi).shadow_polygon(list(jnp.asarray(s))))
    square = np.array([[-S / 2, -S / 2], [S / 2, -S / 2], [S / 2, S / 2], [-S / 2, S / 2]])
    blocked = abs(s[2]) * _area(_clip(square, poly))  # the part over the water's square
    assert abs((_power(plain) - _power(shadowed)) - blocked) < 1e-9 * blocked
    for k in plain:
        assert np.all(shadowed[k] <= plain[k] + 1e-12) and np.all(shadowed[k] >= -1e-12), k
    # nothing escapes a pool: the maps hold the light entering the water, as the floor-only render says
    res = jc.render(surf, jc.Sun(s), jc.Water(IOR), jc.Floor(H, M))
    assert abs(_power(plain) - float(res.incident)) < 1e-9 * float(res.incident)
    if lo == LO:
        assert any(np.any(shadowed[k] < plain[k] - 1e-3) for k in plain if k != "floor") is False
    else:
        assert np.any(shadowed["wall_x1"] < plain["wall_x1"] - 1e-3)  # the shadow reaches the far wall


def _edge_errors(shadowed, plain, floor_x, m):
    """For the rows well inside a shadow's y range of an ``m``² floor map of side S: the
    distance (px) of the map's shadow edge (dark to its left, lit to its right) from each row's
    mean traced edge ``floor_x(y)`` (m), and those traced positions."""
    px = S / m
    errs, wants = [], []
    for i in range(m // 2 - 8, m // 2 + 8):
        want = np.mean([floor_x(-S / 2 + (i + f) * px) for f in np.linspace(0.05, 0.95, 10)])
        # pixels round the edge: the lit width in them is the row's mean distance from the
        # edge to the window's right end
        j0 = int(np.floor((want + S / 2) / px)) - 3
        ratio = shadowed[i, j0:j0 + 7] / plain[i, j0:j0 + 7]
        assert abs(ratio[0]) < 1e-12 and abs(ratio[-1] - 1) < 1e-12
        got = -S / 2 + (j0 + 7) * px - np.sum(ratio) * px
        errs.append(abs(got - want) / px)
        wants.append(want)
    return errs, wants


def test_curved_edge_over_waves_follows_traced_rays(pool_maps):
    """Fig. 9's curved shadow edge: where the box's straight edge, seen along the sun, meets the
    wavy surface, each boundary ray is refracted (here, with the waves' exact normals) onto the
    floor; in every floor row the map's partial pixel puts the edge within 0.05 px of it."""
    m = M
    surf = _waves(0.005)
    s = _unit((0.5, 0.0, -1.0))
    lo, hi = (-0.45, -0.3, 0.2), (-0.1, 0.3, 0.3)
    shadowed = pool_maps(surf, s, lo, hi)["floor"]
    plain = pool_maps(surf, s, lo, hi, with_box=False)["floor"]
    x_edge = float(np.max(np.asarray(jc.Box(lo, hi).shadow_polygon(list(jnp.asarray(s))))[:, 0]))
    a, kx, ky, ph = (np.asarray(v) for v in (surf.amplitude, surf.kx, surf.ky, surf.phase))
    height = lambda x, y: np.sum(a * np.sin(kx * x + ky * y + ph))
    slope = lambda x, y: (np.sum(a * kx * np.cos(kx * x + ky * y + ph)), np.sum(a * ky * np.cos(kx * x + ky * y + ph)))

    def floor_x(y):
        x = x_edge
        for _ in range(50):  # the surface point seen on the edge: x - h(x, y) s_x / s_z = x_edge
            x = x_edge + height(x, y) * s[0] / s[2]
        hx, hy = slope(x, y)
        nrm = _unit((-hx, -hy, 1.0))
        eta, c = 1 / IOR, -float(np.dot(s, nrm))
        t = eta * s + (eta * c - np.sqrt(1 - eta**2 * (1 - c * c))) * nrm
        return x + (-H - height(x, y)) * t[0] / t[2]

    px = S / m
    errs, _ = _edge_errors(shadowed, plain, floor_x, m)
    assert max(errs) < 0.05, max(errs)
    # the edge is curved: it moves by more than a tenth of a pixel along the rows
    span = [floor_x(-S / 2 + (i + 0.5) * px) for i in range(m // 2 - 8, m // 2 + 8)]
    assert np.ptp(span) > 0.1 * px


def test_gradients_in_the_heights_and_the_box_match_finite_differences(getkey):
    n, r = 12, 12
    rng = np.random.default_rng(5)
    h0 = jnp.asarray(0.005 * rng.normal(size=(n, n)))
    recv = tuple(v for v in jc.pool(S, H, r) if v.name in ("floor", "wall_x1"))  # where the shadow falls
    w = {v.name: jnp.asarray(rng.normal(size=v.resolution)) for v in recv}
    s = _unit((0.5, 0.3, -1.0))

    def loss(h, lo, hi):
        scene = jc.Scene(jc.HeightField(h, S, periodic=False), jc.Sun(s), jc.Water(IOR), recv,
                         occluders=(jc.Box(lo, hi),))
        maps = jc.caustic_maps(scene)
        return sum(jnp.sum(w[k] * maps[k]) for k in w)

    x = (h0, jnp.asarray((-0.2, -0.25, 0.1)), jnp.asarray((0.3, 0.05, 0.2)))  # a shadow on floor and wall
    vg = jax.jit(jax.value_and_grad(loss, argnums=(0, 1, 2)))  # one program for the gradient and the differences
    f = lambda *a: vg(*a)[0]
    g = vg(*x)[1]
    assert all(np.all(np.isfinite(np.asarray(a))) for a in g)
    assert all(float(jnp.max(jnp.abs(a))) > 0 for a in g)
    for i in range(3):
        v = [jnp.zeros_like(a) for a in x]
        v[i] = jax.random.normal(getkey(), x[i].shape, dtype=jnp.float64)
        ad = float(jnp.vdot(g[i], v[i]))
        fd = float((f(*[a + 1e-6 * b for a, b in zip(x, v)]) - f(*[a - 1e-6 * b for a, b in zip(x, v)])) / 2e-6)
        assert abs(ad - fd) <= 1e-5 * abs(fd) + 1e-9, (i, ad, fd)


def test_shadows_refuse_what_they_do_not_model():
    surf = _waves(0.004)
    sun, recv = jc.Sun(_unit((0.3, 0.0, -1.0))), jc.pool(S, H, 8)
    with pytest.raises(ValueError, match="^hi must exceed lo"):
        jc.Box((0.0, 0.0, 0.3), (0.1, 0.1, 0.3))
    with pytest.raises(ValueError, match="^lo must"):
        jc.Box((0.0, 0.0), (0.1, 0.1, 0.3))
    box = jc.Box((0.0, 0.0, 0.2), (0.1, 0.1, 0.3))
    with pytest.raises(ValueError, match="^occluders: at most one"):
        jc.caustic_maps(jc.Scene(surf, sun, jc.Water(), recv, occluders=(box, box)))
    with pytest.raises(ValueError, match="^occluders\\[0\\] must be"):
        jc.caustic_maps(jc.Scene(surf, sun, jc.Water(), recv, occluders=("board",)))
    with pytest.raises(ValueError, match="^light: shadows of occluders are modelled under a Sun"):
        jc.caustic_maps(jc.Scene(surf, jc.PointLight((0.0, 0.0, 3.0)), jc.Water(), recv, occluders=(box,)))
    # a box whose bottom is below the crests (0.004 m): refused when it runs (caustic_maps is
    # one jitted program: the check is inside it)
    low = jc.Box((0.0, 0.0, 0.001), (0.1, 0.1, 0.3))
    with pytest.raises(Exception, match="occluders: an occluder reaches down to the water surface"):
        jax.block_until_ready(jc.caustic_maps(jc.Scene(surf, sun, jc.Water(), recv, occluders=(low,))))
