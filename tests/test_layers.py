"""Two interfaces: flat layers below the wavy surface (jc.Layer; specular -> specular -> diffuse).

Against independent NumPy code written here (vector Snell at every interface, the textbook
Fresnel formulas, Beer-Lambert along each segment, each caustic triangle clipped against every
pixel): the floor map of a wavy glass slab over an air gap, per pixel, and its energy; flat
interfaces give the closed form E0 cos θ ∏ T_i exp(-Σ a_i t_i / cos θ_i), the lit patch moved by
Σ t_i tan θ_i with exact partial pixels; total internal reflection at the glass's flat bottom
face; gradients in the heights, a layer's height and index against float64 finite differences;
jit and vmap; refusals. Two programs: the slab's value, map and gradient (periodic, one layer:
slab, energy, TIR, finite differences) and a vmapped bounded two-layer forward (the closed form).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc

S = 0.2  # slab side (m)
N = 16  # surface samples per side
M = 16  # map pixels per side
GLASS, AIR = 1.5, 1.0
T_GLASS = 0.02  # the slab's flat bottom face at z = -T_GLASS
DEPTH = 0.06  # floor at z = -DEPTH (an air gap of 4 cm under the slab)
A_GLASS = 3.0  # glass absorption (1/m)
A_AIR = 0.5  # the gap's (1/m): a layer of its own absorption


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _sine_heights(waves, n=N, size=S):
    """Heights, x- and y-slopes of sum A sin(kx x + ky y + phase) on the design grid."""
    t = -size / 2 + np.arange(n) * size / n
    x, y = np.meshgrid(t, t, indexing="xy")
    h, hx, hy = (np.zeros((n, n)) for _ in range(3))
    for a, kx, ky, ph in waves:
        h += a * np.sin(kx * x + ky * y + ph)
        hx += a * kx * np.cos(kx * x + ky * y + ph)
        hy += a * ky * np.cos(kx * x + ky * y + ph)
    return x, y, h, hx, hy


K = 2 * np.pi / S
GENTLE = [(1.2e-3, 2 * K, K, 0.3), (0.8e-3, -K, 3 * K, 1.1)]  # slopes up to ~0.13: no focus on the floor
STEEP = [(6e-3, 2 * K, 0.0, 0.0), (1e-3, K, K, 0.5)]  # slopes up to ~0.41: TIR at the bottom face
SUN = _unit((0.35, 0.1, -1.0))
SUN_LOW = _unit((np.tan(np.radians(60.0)), 0.0, -1.0))  # 60 deg from the zenith, towards +x


# --- independent reference -------------------------------------------------------------------


def _refract(d, nrm, n1, n2):
    """Vector Snell for arrays of unit directions d (..., 3), unit normals nrm on the incident
    side; returns (t, cos_i, cos_t, tir)."""
    cos_i = -np.sum(d * nrm, axis=-1)
    sin2_t = (n1 / n2) ** 2 * (1 - cos_i**2)
    tir = sin2_t >= 1
    cos_t = np.sqrt(np.clip(1 - sin2_t, 0, None))
    t = (n1 / n2) * d + ((n1 / n2) * cos_i - cos_t)[..., None] * nrm
    return t, cos_i, cos_t, tir


def _fresnel(n1, n2, ci, ct):
    rs = ((n1 * ci - n2 * ct) / (n1 * ci + n2 * ct)) ** 2
    rp = ((n2 * ci - n1 * ct) / (n2 * ci + n1 * ct)) ** 2
    return 1 - 0.5 * (rs + rp)


def trace(x, y, h, hx, hy, sun, media, fresnel=True):
    """Each node's ray through the surface and the flat interfaces onto the floor.

    ``media``: ``[(ior, absorption, z_bottom), ...]`` from the water down (the last one ends
    on the floor). Returns the floor points (..., 2), the transmittance (0 under TIR) and the
    TIR mask."""
    nrm = np.stack([-hx, -hy, np.ones_like(h)], axis=-1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    d = np.broadcast_to(sun, nrm.shape)
    n_prev, pos = 1.0, np.stack([x, y, h], axis=-1)
    trans, tir_any = np.ones(h.shape), np.zeros(h.shape, bool)
    up = np.array([0.0, 0.0, 1.0])
    for k, (n, a, z_bottom) in enumerate(media):
        normal = nrm if k == 0 else np.broadcast_to(up, nrm.shape)
        d, ci, ct, tir = _refract(d, normal, n_prev, n)
        assert np.all(ci > 0)  # no node lit from behind (self-shadowing is not modelled)
        if fresnel:
            trans = trans * np.where(tir, 0.0, _fresnel(n_prev, n, ci, ct))
        tir_any |= tir
        dz = np.where(tir_any, -1.0, d[..., 2])  # a totally reflected ray goes no further (its beams are dropped)
        s = np.where(tir_any, 0.0, (z_bottom - pos[..., 2]) / dz)
        pos = pos + s[..., None] * d
        trans = trans * np.exp(-a * s)
        n_prev = n
    return pos[..., :2], np.where(tir_any, 0.0, trans), tir_any


def _triangles(n, periodic):
    """Vertex index triples (flat, row-major) of T1 = 00, 01, 11 and T2 = 00, 11, 10 of every cell."""
    cells = [(i, j) for i in range(n if periodic else n - 1) for j in range(n if periodic else n - 1)]
    idx = lambda i, j: (i % n) * n + (j % n)  # noqa: E731
    t1 = [(idx(i, j), idx(i, j + 1), idx(i + 1, j + 1)) for i, j in cells]
    t2 = [(idx(i, j), idx(i + 1, j + 1), idx(i + 1, j)) for i, j in cells]
    return np.array(t1 + t2), cells


def beams(x, y, h, sun, floor_xy, trans, periodic=True, e0=1.0):
    """Per specular triangle: power (W) E0 (area vector . -sun) x mean vertex transmittance, and
    the caustic triangle's vertices on the floor (m, unwrapped across the periodic seam)."""
    n = h.shape[0]
    tri, cells = _triangles(n, periodic)
    sp = S / n
    # unwrapped surface and floor points of every triangle's vertices
    off = np.zeros(tri.shape + (2,))
    for k, (i, j) in enumerate(cells):
        for part, corners in ((0, ((0, 0), (0, 1), (1, 1))), (1, ((0, 0), (1, 1), (1, 0)))):
            row = k + part * len(cells)
            for v, (di, dj) in enumerate(corners):
                off[row, v] = [S * ((j + dj) // n), S * ((i + di) // n)]
    p = np.stack([x.ravel(), y.ravel(), h.ravel()], axis=-1)[tri]
    p[..., :2] += off
    area_vec = 0.5 * np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    power = e0 * (area_vec @ -np.asarray(sun)) * trans.ravel()[tri].mean(axis=1)
    q = floor_xy.reshape(-1, 2)[tri] + off
    return power, q, tri


def _cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _clip_box(poly, x0, x1, y0, y1):
    for axis, lo, hi in ((0, x0, x1), (1, y0, y1)):
        for bound, keep in ((lo, lambda v, b=lo, a=axis: v[a] - b), (hi, lambda v, b=hi, a=axis: b - v[a])):
            out = []
            for i in range(len(poly)):
                p, q = poly[i], poly[(i + 1) % len(poly)]
                fp, fq = keep(p), keep(q)
                if fp >= 0:
                    out.append(p)
                if (fp >= 0) != (fq >= 0):
                    out.append(p + (q - p) * fp / (fp - fq))
            poly = out
            if not poly:
                return 0.0
    a = np.array(poly)
    return 0.5 * abs(np.sum(a[:, 0] * np.roll(a[:, 1], -1) - a[:, 1] * np.roll(a[:, 0], -1)))


def raster(power, q, periodic=True, m=M):
    """Mean irradiance per pixel (W/m²) of each beam spread uniformly over its caustic triangle."""
    px = S / m
    img = np.zeros((m, m))
    for e, tri in zip(power, q):
        if e == 0:
            continue
        v = (tri + S / 2) / px  # pixel units
        a = 0.5 * abs(_cross2(v[1] - v[0], v[2] - v[0]))
        inten = e / (a * px * px)
        for r in range(int(np.floor(v[:, 1].min())), int(np.ceil(v[:, 1].max()))):
            for c in range(int(np.floor(v[:, 0].min())), int(np.ceil(v[:, 0].max()))):
                if not periodic and not (0 <= r < m and 0 <= c < m):
                    continue
                cover = _clip_box(list(v), c, c + 1, r, r + 1)
                if cover:
                    img[r % m, c % m] += inten * cover
    return img


# --- the slab: one program (value, map and gradient) for every slab test ----------------------

W = np.random.default_rng(7).standard_normal((M, M))  # weights of the scalar loss


def _slab_loss(params, sun):
    """Σ W map of the wavy glass slab (glass of absorption A_GLASS under the heights, an air
    layer from z_top down to the floor, Fresnel on) and its RenderResult."""
    h, z_top, ior = params
    res = jc.render(jc.HeightField(h, S), jc.Sun(sun), jc.Water(GLASS, fresnel=True, absorption=A_GLASS),
                    jc.Floor(DEPTH, M), layers=(jc.Layer(z_top, ior, absorption=A_AIR),))
    return jnp.sum(res.irradiance * W), res


SLAB = jax.jit(jax.value_and_grad(_slab_loss, has_aux=True))


def _params(waves, z_top=-T_GLASS, ior=AIR):
    return jnp.asarray(_sine_heights(waves)[2]), jnp.asarray(z_top), jnp.asarray(ior)


def reference(waves, sun=SUN, z_top=-T_GLASS, ior=AIR):
    x, y, h, hx, hy = _sine_heights(waves)
    q, trans, tir = trace(x, y, h, hx, hy, sun, [(GLASS, A_GLASS, z_top), (ior, A_AIR, -DEPTH)])
    power, qt, tri = beams(x, y, h, sun, q, trans)
    return power, qt, tri, tir


@pytest.fixture(scope="module")
def gentle():
    (_, res), grad = SLAB(_params(GENTLE), jnp.asarray(SUN))
    return res, grad, reference(GENTLE)


@pytest.fixture(scope="module")
def steep():
    (_, res), grad = SLAB(_params(STEEP), jnp.asarray(SUN_LOW))
    return res, grad, reference(STEEP, SUN_LOW)


def test_slab_map_matches_rays_refracted_twice_in_numpy(gentle):
    res, _, (power, q, _, tir) = gentle
    assert not tir.any()
    # no caustic triangle near a focus (the renderer would splat it): every one is a real triangle
    area = 0.5 * np.abs(_cross2(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]))
    assert area.min() > 0.2 * (S / N) ** 2 / 2
    ref = raster(power, q)
    img = np.asarray(res.irradiance)
    assert np.abs(img - ref).max() < 1e-11 * ref.max(), np.abs(img - ref).max()
    assert img.std() > 0.05 * img.mean()  # a real caustic pattern, not a flat field


def test_slab_energy_is_the_flux_through_both_interfaces(gentle):
    res, _, (power, *_) = gentle
    px = (S / M) ** 2
    flux = power.sum()  # E0 (N.L) AreaSpec x the mean transmittance through surface, glass, air
    assert abs(float(res.incident) - flux) < 1e-12 * flux
    assert abs(float(jnp.sum(res.irradiance)) * px + float(res.escaped) - flux) < 1e-9 * flux
    assert abs(float(res.escaped)) < 1e-12 * flux  # periodic: all of it on the floor
    # and that is the light the layers let through: Fresnel twice and both absorptions
    assert 0.5 * S * S * abs(SUN[2]) < flux < 0.95 * S * S * abs(SUN[2])


def test_total_internal_reflection_at_the_slabs_bottom_face(steep):
    res, grad, (power, q, tri, tir) = steep
    assert 0.05 < tir.mean() < 0.6  # part of the surface sends its light back up from the bottom face
    # beams with a totally reflected vertex are dropped; their other vertices' light is escaped
    dropped = tir.ravel()[tri].any(axis=1)
    assert dropped.any() and (power[dropped] > 0).any()
    ref = raster(np.where(dropped, 0.0, power), q)
    img = np.asarray(res.irradiance)
    assert np.abs(img - ref).max() < 1e-10 * ref.max(), np.abs(img - ref).max()
    assert abs(float(res.incident) - power.sum()) < 1e-12 * power.sum()
    assert abs(float(res.escaped) - power[dropped].sum()) < 1e-9 * power.sum()
    assert all(np.all(np.isfinite(np.asarray(g))) for g in grad)


def _fd(params, sun, k, v, eps):
    """Central difference of the loss along v in params[k], with the same program."""
    def at(t):
        p = list(params)
        p[k] = p[k] + t * v
        return float(SLAB(tuple(p), sun)[0][0])
    return (at(eps) - at(-eps)) / (2 * eps)


@pytest.mark.parametrize("scene", ["gentle", "steep"])
def test_gradients_in_heights_layer_height_and_index_match_finite_differences(scene, request):
    _, grad, _ = request.getfixturevalue(scene)
    waves, sun = (GENTLE, SUN) if scene == "gentle" else (STEEP, SUN_LOW)
    params, sun = _params(waves), jnp.asarray(sun)
    v = jnp.asarray(np.random.default_rng(3).standard_normal((N, N)))
    for k, direction, eps in ((0, v, 1e-7), (1, jnp.asarray(1.0), 1e-7), (2, jnp.asarray(1.0), 1e-7)):
        ad = float(jnp.vdot(grad[k], direction))
        fd = _fd(params, sun, k, direction, eps)
        assert abs(ad - fd) <= 1e-5 * abs(fd) + 1e-8, (k, ad, fd)
        assert abs(fd) > 1e-3  # the loss does depend on it


def test_heights_that_reach_the_layer_are_refused_when_the_program_runs():
    h, z, n = _params(GENTLE)
    with pytest.raises(Exception, match="top layer's interface reaches the surface"):
        jax.block_until_ready(SLAB((h, jnp.asarray(float(jnp.min(h)) + 1e-4), n), jnp.asarray(SUN)))


# --- flat interfaces: water over a glass plate over air, a bounded patch ----------------------

FLAT_MEDIA = [  # (ior, absorption, z of its bottom) from the water down: two configurations (vmap)
    [(1.333, 0.4, -0.1), (1.5, 2.0, -0.12), (1.0, 0.1, -0.3)],
    [(1.333, 0.4, -0.05), (1.5, 2.0, -0.15), (1.0, 0.1, -0.3)],
]
THETA = np.radians(35.0)


def _flat(z1, z2):
    size, n, m = 1.0, 16, 16
    sun = (np.sin(THETA), 0.0, -np.cos(THETA))
    layers = (jc.Layer(z1, 1.5, absorption=2.0), jc.Layer(z2, 1.0, absorption=0.1))
    return jc.render(jc.HeightField(jnp.zeros((n, n)), size, periodic=False), jc.Sun(sun),
                     jc.Water(1.333, fresnel=True, absorption=0.4), jc.Floor(0.3, m), layers=layers)


@pytest.fixture(scope="module")
def flat():
    z = jnp.asarray([[c[0][2], c[1][2]] for c in FLAT_MEDIA])
    return jax.jit(jax.vmap(_flat))(z[:, 0], z[:, 1])


@pytest.mark.parametrize("config", [0, 1])
def test_flat_layers_closed_form_and_the_lit_patchs_shift(flat, config):
    """A sun 35 deg from the zenith towards +x over flat water, glass and air (vmapped over two
    thicknesses under jit): E0 cos θ ∏ T_i exp(-Σ a_i t_i / cos θ_i) on the patch moved by Σ t_i tan θ_i."""
    size, n, m = 1.0, 16, 16
    media = FLAT_MEDIA[config]
    sines = [np.sin(THETA) / n_i for n_i, _, _ in media]
    cosines = [np.sqrt(1 - s * s) for s in sines]
    e, shift = np.cos(THETA), 0.0
    n_prev, c_prev, top = 1.0, np.cos(THETA), 0.0
    for (n_i, a, z), c, s in zip(media, cosines, sines):
        e *= _fresnel(n_prev, n_i, c_prev, c) * np.exp(-a * (top - z) / c)
        shift += (top - z) * s / c  # t_i tan θ_i
        n_prev, c_prev, top = n_i, c, z
    img = np.asarray(flat.irradiance[config])
    # the patch [-size/2, size/2 - size/n]^2 (a bounded field's samples) moved by `shift` along x
    edges = -size / 2 + np.arange(m + 1) * size / m
    cover = lambda lo, hi: np.clip((np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo)) * m / size, 0, 1)  # noqa: E731
    want = e * np.outer(cover(-size / 2, size / 2 - size / n), cover(-size / 2 + shift, size / 2 - size / n + shift))
    assert np.abs(img - want).max() < 1e-12
    assert img.max() == pytest.approx(e, rel=1e-12)
    assert size / n < shift < size / 2  # the patch's right edge leaves the floor: lit width size - shift
    assert size - img[m // 2].sum() / e * size / m == pytest.approx(shift, abs=1e-12)
    patch = (size - size / n) ** 2
    assert float(flat.incident[config]) == pytest.approx(e * patch, rel=1e-12)
    assert float(flat.escaped[config]) == pytest.approx(e * (size - size / n) * (shift - size / n), rel=1e-9)


# --- refusals ----------------------------------------------------------------------------------


def test_bad_layers_are_refused_by_name():
    with pytest.raises(ValueError, match="z_top must lie below the mean water level"):
        jc.Layer(0.01, 1.5)
    with pytest.raises(ValueError, match="z_top must be a scalar"):
        jc.Layer([-0.1, -0.2], 1.5)
    with pytest.raises(ValueError, match="z_top must be a finite"):
        jc.Layer(float("nan"), 1.5)
    for bad in (0.0, -1.5, float("inf")):
        with pytest.raises(ValueError, match="ior must be positive"):
            jc.Layer(-0.1, bad)
    with pytest.raises(ValueError, match="absorption must be non-negative"):
        jc.Layer(-0.1, 1.5, absorption=-1.0)
    h = np.zeros((N, N))
    kw = dict(size=S, depth=DEPTH, resolution=M)
    with pytest.raises(ValueError, match=r"layers must be ordered from the top down.*layers\[1\]"):
        jc.caustic_map(h, layers=(jc.Layer(-0.03, 1.5), jc.Layer(-0.02, 1.0)), **kw)
    with pytest.raises(ValueError, match=r"layers\[1\].z_top = -0.06 m must lie above the floor"):
        jc.caustic_map(h, layers=(jc.Layer(-0.03, 1.5), jc.Layer(-DEPTH, 1.0)), **kw)
    with pytest.raises(ValueError, match=r"layers\[0\] must be a jaxcaustics.Layer"):
        jc.caustic_map(h, layers=(jc.Water(1.5),), **kw)
    with pytest.raises(ValueError, match="layers must be a tuple"):
        jc.caustic_map(h, layers=-0.03, **kw)
    # the memory budget counts each layer (jaxcaustics._budget.layer_bytes) before anything is compiled
    from jaxcaustics import _budget

    plain = _budget.render_bytes(N, M, 8)
    with pytest.raises(ValueError, match="memory budget"):
        jc.caustic_map(h, layers=(jc.Layer(-0.03, 1.5),), memory_budget=plain + _budget.layer_bytes(N, 1, 8) // 2, **kw)
    surface = jc.HeightField(jnp.zeros((N, N)), 2.0, periodic=False)
    scene = jc.Scene(surface, receivers=jc.pool(2.0, 1.0, 16), layers=(jc.Layer(-0.5, 1.5),))
    with pytest.raises(ValueError, match="layers: flat interfaces are modelled on the floor's map only"):
        jc.caustic_maps(scene)
