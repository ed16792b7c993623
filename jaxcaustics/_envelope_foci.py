"""Foci of a ray field: the quadratic [p_u, p_v, p_s] = 0 and its two roots per ray.

A ray field is ``p(u, v, s) = P(u, v) + s * r(u, v)``. Its foci are where the three tangent
vectors are coplanar, ``det[P_u + s r_u, P_v + s r_v, r] = 0``, a quadratic in ``s``:
``a s^2 + b s + c = 0`` with ``a = det[r_u, r_v, r]``, ``b = det[P_u, r_v, r] + det[r_u, P_v, r]``,
``c = det[P_u, P_v, r]``. Everything here is pure JAX (jit/vmap/grad-safe).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _checks
from ._optics import fresnel_transmittance, reflect, refract, surface_normals
from ._scene import Sun, Water
from ._surfaces import _diff4


def _det(x, y, z):
    """``det[x, y, z] = (x × y) · z`` over the last axis."""
    return jnp.sum(jnp.cross(x, y) * z, axis=-1)


def focal_coefficients(p_u, p_v, r_u, r_v, r):
    """Coefficients ``(a, b, c)`` of ``a s^2 + b s + c = 0`` (all arguments ``(..., 3)``).

    ``a = det[r_u, r_v, r]``, ``b = det[p_u, r_v, r] + det[r_u, p_v, r]``,
    ``c = det[p_u, p_v, r]``. Scaling ``u`` or ``v`` scales all three alike: the roots are
    parametrisation-independent.
    """
    return _det(r_u, r_v, r), _det(p_u, r_v, r) + _det(r_u, p_v, r), _det(p_u, p_v, r)


def _power_key(s):
    """Focal power ``1/s`` for ordering (``s = inf`` -> 0, ``s = 0`` -> +inf); no gradient needed."""
    fin = jnp.isfinite(s) & (s != 0)
    return jnp.where(fin, 1.0 / jnp.where(fin, s, 1.0), jnp.where(s == 0, jnp.inf, 0.0))


def focal_roots(a, b, c):
    """The two roots ``(s1, s2)`` of ``a s^2 + b s + c = 0``, in the package's convention.

    **Convention** (distances in units of ``|r|``; metres for unit directions):

    - The roots are computed stably: ``q = -(b + sign(b) sqrt(b^2 - 4ac)) / 2``, the roots
      ``c / q`` and ``q / a`` (no cancellation).
    - Order: by focal power ``1/s``, largest first. So ``s1`` is the nearest real focus ahead
      on the ray (``s > 0``) whenever there is one; ``s < 0`` is a virtual focus behind the
      surface (diverging rays). When both are ahead, ``0 < s1 <= s2``.
    - A root at infinity (``a == 0``: e.g. the cylindrical sheet of a 1-D wave; ``q == 0``
      as well: a flat surface, both) is returned as ``+inf`` with a zero gradient (double
      where). A tiny nonzero ``a`` (rounding) gives a large finite distance, the exact root.
    - Complex roots (``b^2 < 4ac``: impossible for the normal congruences that refraction or
      reflection of a plane or point source produce; possible for an arbitrary ray field)
      are replaced by the real double root of the nearest real quadratic: both roots are
      ``1 / Re(power) = -2c / b``. Check ``b**2 - 4*a*c`` to detect them.

    Never NaN; gradients are finite wherever the roots are (and zero where a root is inf).
    """
    disc = b * b - 4.0 * a * c
    real = disc > 0
    root = jnp.where(real, jnp.sqrt(jnp.where(real, disc, 1.0)), 0.0)
    q = -0.5 * (b + jnp.where(b >= 0, 1.0, -1.0) * root)
    q_ok = q != 0
    a_ok = a != 0
    s_a = jnp.where(q_ok, c / jnp.where(q_ok, q, 1.0), jnp.inf)
    s_b = jnp.where(a_ok, q / jnp.where(a_ok, a, 1.0), jnp.inf)
    s_b = jnp.where(disc >= 0, s_b, s_a)  # complex pair: the real part of the power, twice
    first = _power_key(s_a) >= _power_key(s_b)
    return jnp.where(first, s_a, s_b), jnp.where(first, s_b, s_a)


class RayField(eqx.Module):
    """A two-parameter family of rays ``p = P(u, v) + s r(u, v)`` with its first derivatives.

    All vector fields have shape ``(..., 3)`` (a parameter grid: row = v, column = u, like
    the height-field grid convention of docs/design.md); ``flux`` is the power carried per unit ``du dv`` (W for
    ``E0`` in W/m²), ``trans`` a transmittance per ray (Fresnel), ``absorption`` the water's
    Beer-Lambert coefficient (1/m) or None. ``spacing = (du, dv)`` of the grid (static; None
    off a grid) and ``period`` (the side of a periodic height field in metres, or None) are
    used by the plane sections.
    """

    p: jnp.ndarray
    r: jnp.ndarray
    p_u: jnp.ndarray
    p_v: jnp.ndarray
    r_u: jnp.ndarray
    r_v: jnp.ndarray
    flux: jnp.ndarray
    trans: jnp.ndarray
    absorption: jnp.ndarray | None = None
    spacing: tuple | None = eqx.field(static=True, default=None)
    period: float | None = eqx.field(static=True, default=None)

    def coefficients(self):
        """``(a, b, c)`` of the focal quadratic at every ray (see :func:`focal_coefficients`)."""
        return focal_coefficients(self.p_u, self.p_v, self.r_u, self.r_v, self.r)

    def foci(self):
        """Focal distances ``(s1, s2)`` along every ray (see :func:`focal_roots`)."""
        return focal_roots(*self.coefficients())

    def sheets(self):
        """Caustic sheet points ``P + s_i r`` (``(..., 3)`` each); ``+inf`` where ``s_i`` is."""
        out = []
        for s in self.foci():
            fin = jnp.isfinite(s)[..., None]
            out.append(jnp.where(fin, self.p + jnp.where(fin, s[..., None], 0.0) * self.r, jnp.inf))
        return tuple(out)


def _ones_like_rows(x):
    return jnp.ones(x.shape[:-1], x.dtype)


def ray_field_from_grid(points, directions, *, spacing, flux=None) -> RayField:
    """A :class:`RayField` from points and directions sampled on a regular ``(nv, nu)`` grid.

    **Arguments:** ``points``, ``directions``: ``(nv, nu, 3)`` (row = v, column = u);
    ``spacing = (du, dv)``; ``flux``: power per unit ``du dv`` (default 1).

    Derivatives: 4th-order central differences (2nd order at the two outer rows/columns);
    for analytic fields prefer :func:`ray_field_from_function`, for height fields
    :func:`surface_ray_field`.
    """
    p, r = jnp.asarray(points), jnp.asarray(directions)
    if p.ndim != 3 or p.shape[-1] != 3 or r.shape != p.shape or min(p.shape[:2]) < 5:
        raise ValueError(f"points and directions must both be (nv, nu, 3) with nv, nu >= 5, got {p.shape}, {r.shape}")
    du, dv = (float(x) for x in spacing)
    if not (du > 0 and dv > 0):
        raise ValueError(f"spacing must be two positive numbers (du, dv), got {spacing!r}")
    flux = _ones_like_rows(p) if flux is None else jnp.broadcast_to(flux, p.shape[:-1])
    return RayField(
        p, r, _diff4(p, 1, du), _diff4(p, 0, dv), _diff4(r, 1, du), _diff4(r, 0, dv), flux, _ones_like_rows(p),
        spacing=(du, dv),
    )


def ray_field_from_function(fn, u, v, *, grid: bool = True) -> RayField:
    """A :class:`RayField` with exact derivatives (``jax.jacfwd``) of an analytic ray field.

    **Arguments:** ``fn(u, v) -> (P, r)`` or ``(P, r, flux)`` for scalar ``u, v`` (``P`` and
    ``r`` 3-vectors; ``flux`` the power per unit ``du dv``, default 1); ``u``, ``v``: 1-D grid
    axes, the field then lives on the ``(len(v), len(u))`` grid (row = v, column = u); or,
    with ``grid=False``, two arrays of one shape: the field at those parameter points.
    """
    u, v = jnp.asarray(u), jnp.asarray(v)
    if grid and (u.ndim != 1 or v.ndim != 1):
        raise ValueError(f"u and v must be 1-D grid axes, got shapes {u.shape}, {v.shape}")
    if not grid and u.shape != v.shape:
        raise ValueError(f"u and v must have the same shape when grid=False, got {u.shape}, {v.shape}")

    def rays(a, b):
        out = fn(a, b)
        return (out[0], out[1]), out

    def one(uu, vv):
        ((p_u, p_v), (r_u, r_v)), out = jax.jacfwd(rays, argnums=(0, 1), has_aux=True)(uu, vv)
        flux = out[2] if len(out) > 2 else jnp.ones((), out[0].dtype)
        return out[0], out[1], p_u, p_v, r_u, r_v, flux

    # one compiled program per call (inlined under an outer jit) instead of op-by-op dispatch
    if not grid:
        out = jax.jit(jax.vmap(one))(u.ravel(), v.ravel())
        p, r, p_u, p_v, r_u, r_v, flux = (o.reshape(u.shape + o.shape[1:]) for o in out)
        return RayField(p, r, p_u, p_v, r_u, r_v, flux, _ones_like_rows(p))
    vv, uu = jnp.meshgrid(v, u, indexing="ij")
    p, r, p_u, p_v, r_u, r_v, flux = jax.jit(jax.vmap(jax.vmap(one)))(uu, vv)
    spacing = None  # only for uniform concrete axes (the plane sections need it)
    uc, vc = _concrete_axis(u), _concrete_axis(v)
    if uc is not None and vc is not None and len(uc) > 1 and len(vc) > 1:
        du, dv = np.diff(uc), np.diff(vc)
        if np.allclose(du, du[0], rtol=1e-9, atol=0) and np.allclose(dv, dv[0], rtol=1e-9, atol=0):
            spacing = (float(du[0]), float(dv[0]))
    return RayField(p, r, p_u, p_v, r_u, r_v, flux, _ones_like_rows(p), spacing=spacing)


def _concrete_axis(a):
    try:
        return np.asarray(a)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return None


def _transmit(p, hx, hy, light, eta, mirror: bool):
    """Transmitted (or reflected) unit directions at points ``p`` with slopes ``hx, hy``."""
    n = surface_normals(hx, hy)
    d, e_perp = light.rays(p)
    if mirror:
        return reflect(d, n), d, n, e_perp, jnp.zeros(hx.shape, bool)
    t, tir = refract(d, n, eta)
    return t, d, n, e_perp, tir


def height_function_rays(height_fn, *, ior=1.333, sun=(0.0, 0.0, -1.0), mirror=False):
    """``fn(u, v) -> (P, r, flux)`` for an analytic surface ``z = height_fn(x, y)`` (metres).

    ``u = x``, ``v = y``; ``r`` is the refracted (``mirror=False``, air into water of index
    ``ior``) or reflected unit direction of the sun's rays (``sun``: direction of travel,
    E0 = 1); ``flux = E0 |N·L|`` per unit ``dx dy`` with ``N = (-h_x, -h_y, 1)`` the area
    normal. Slopes by ``jax.grad``: pass the result to :func:`ray_field_from_function`.
    """
    light = Sun(sun)
    eta = 1.0 / jnp.asarray(ior, float)

    def fn(u, v):
        h, (hx, hy) = jax.value_and_grad(height_fn, argnums=(0, 1))(u, v)
        p = jnp.stack([u, v, h])
        t, d, _, e_perp, _ = _transmit(p, hx, hy, light, eta, mirror)
        area = jnp.stack([-hx, -hy, jnp.ones_like(hx)])
        return p, t, e_perp * jnp.abs(jnp.sum(area * d))

    return fn


def _spectral_diff(a, spacing: float, axis: int):
    """Exact derivative of the trigonometric interpolant of a periodic field along ``axis``."""
    n = a.shape[axis]
    k = 2 * jnp.pi * jnp.fft.fftfreq(n, d=spacing).astype(a.dtype)
    shape = [1, 1]
    shape[axis] = n
    return jnp.fft.ifft(jnp.fft.fft(a, axis=axis) * (1j * k).reshape(shape), axis=axis).real


def surface_ray_field(surface, light=None, water=None, *, oversample: int = 1, mirror: bool = False) -> RayField:
    """The :class:`RayField` of light transmitted (or reflected) by a water surface.

    **Arguments:**

    - `surface`: :class:`~jaxcaustics.HeightField`, :class:`~jaxcaustics.SineWaves`,
      :class:`~jaxcaustics.GaussianBump` (anything with ``mesh(oversample)``); ``u = x``,
      ``v = y`` on its node grid (row = y, column = x).
    - `light`: :class:`~jaxcaustics.Sun` (default overhead) or :class:`~jaxcaustics.PointLight`.
    - `water`: :class:`~jaxcaustics.Water` (index, Fresnel, absorption).
    - `mirror`: reflect instead of refract.

    Slopes come from the surface's mesh (spectral for periodic fields, 4th-order differences
    for bounded ones); second derivatives from the same rule applied to the slopes
    (``h_xy`` is the mean of the two mixed ones). ``r_u, r_v`` follow by the chain rule
    (``jax.jvp`` of jaxcaustics' own ``refract``/``reflect``). ``flux = E0 |N·L|`` per unit
    area of the plane (times the Fresnel transmittance in ``trans`` when on).
    """
    light = Sun() if light is None else light
    water = Water() if water is None else water
    return _surface_ray_field_jit(surface, light, water, oversample=oversample, mirror=bool(mirror))


def _surface_ray_field(surface, light, water, *, oversample: int, mirror: bool) -> RayField:
    mesh = surface.mesh(oversample)
    dtype = mesh.h.dtype
    light = jax.tree_util.tree_map(lambda a: a.astype(dtype), light)
    eta = 1.0 / water.ior.astype(dtype)
    dx = mesh.spacing
    diff = (lambda a, ax: _spectral_diff(a, dx, ax)) if mesh.periodic else (lambda a, ax: _diff4(a, ax, dx))
    hxx, hyy = diff(mesh.hx, 1), diff(mesh.hy, 0)
    hxy = 0.5 * (diff(mesh.hx, 0) + diff(mesh.hy, 1))
    x, y = mesh.coords()
    one, zero = jnp.ones_like(x), jnp.zeros_like(x)
    p = jnp.stack([x, y, mesh.h], axis=-1)
    p_u = jnp.stack([one, zero, mesh.hx], axis=-1)
    p_v = jnp.stack([zero, one, mesh.hy], axis=-1)

    (r, d, n, e_perp, tir), lin = jax.linearize(lambda *a: _transmit(*a, light, eta, mirror), p, mesh.hx, mesh.hy)
    r_u, r_v = lin(p_u, hxx, hxy)[0], lin(p_v, hxy, hyy)[0]
    flux = e_perp * jnp.abs(jnp.sum(jnp.cross(p_u, p_v) * d, axis=-1))
    trans = jnp.where(tir, 0.0, 1.0).astype(dtype)
    if water.fresnel and not mirror:
        trans = trans * fresnel_transmittance(d, n, r, eta, tir)
    absorption = None if water.absorption is None else water.absorption.astype(dtype)
    return RayField(
        p, r, p_u, p_v, r_u, r_v, flux, trans, absorption, spacing=(dx, dx), period=mesh.size if mesh.periodic else None
    )


_surface_ray_field_jit = eqx.filter_jit(_surface_ray_field)


def focal_distances(heights, *, size, ior=1.333, sun=(0.0, 0.0, -1.0), periodic=True):
    """Focal distances ``(s1, s2)`` (metres, along each refracted ray) of a height field.

    **Arguments:** ``heights``: ``(N, N)`` on the docs/design.md grid (``heights[i, j]`` at
    ``x = -size/2 + j*size/N``, ``y = -size/2 + i*size/N``); ``size`` (m); ``ior``; ``sun``:
    direction of travel; ``periodic``: spectral (True) or 4th-order-difference (False)
    derivatives.

    **Returns:** two ``(N, N)`` arrays, ordered and with the degenerate cases as in
    :func:`focal_roots`: ``s1`` is the nearest real focus below the surface where there is
    one, a flat patch gives ``+inf`` for both, a 1-D wave ``+inf`` for ``s2``. The focus of
    the ray from node ``(i, j)`` is at ``P + s r``, depth ``-(h + s r_z)`` below the mean level.
    """
    from ._surfaces import HeightField

    h = jnp.asarray(_checks.array("heights", heights))  # a real dtype (complex, object, float16 refused), finite
    if h.dtype.kind != "f":
        h = h.astype(float)
    field = surface_ray_field(HeightField(h, size, periodic=bool(periodic)), Sun(sun), Water(ior))
    return field.foci()
