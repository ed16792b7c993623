"""Ray optics at the air-water interface: vector Snell, mirror reflection, Fresnel, Beer-Lambert.

Directions are unit vectors of travel; normals are unit vectors pointing into the medium the
light comes from (up, +z, for sunlight entering water). Every function is safe under grad:
grazing incidence, a normal exactly along the light and total internal reflection all give
finite values and gradients.
"""

from __future__ import annotations

import jax.numpy as jnp


def _dot(a, b):
    # written out: XLA:CPU turns a reduction over the size-3 axis into a slow library call
    return (a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2])[..., None]


def reflect(d, n):
    """Mirror reflection of travel direction ``d`` about unit normal ``n`` (``(..., 3)``)."""
    return d - 2.0 * _dot(d, n) * n


def refract(d, n, eta):
    """Vector Snell refraction.

    **Arguments:** ``d`` unit travel direction, ``n`` unit normal on the incident side
    (``d . n <= 0``), ``eta = n_incident / n_transmitted`` (``1/1.333`` air to water).

    **Returns:** ``(t, tir)``: the unit transmitted direction, and a boolean that is True where
    total internal reflection occurs (there ``t`` is the reflected direction).
    """
    cos_i = -_dot(d, n)
    k = 1.0 - eta**2 * (1.0 - cos_i**2)
    tir = k <= 0.0
    root = jnp.sqrt(jnp.where(tir, 1.0, k))
    t = eta * d + (eta * cos_i - root) * n
    t = jnp.where(tir, reflect(d, n), t)
    return t, tir[..., 0]


def fresnel_transmittance(d, n, t, eta, tir):
    """Unpolarised Fresnel power transmittance ``1 - (Rs + Rp)/2`` (0 under TIR).

    ``d`` incident and ``t`` transmitted unit directions, ``n`` the unit normal on the
    incident side, ``eta = n_i / n_t``.
    """
    ci = jnp.abs(_dot(d, n))[..., 0]
    ct = jnp.abs(_dot(t, n))[..., 0]
    # Rs = ((n_i ci - n_t ct)/(n_i ci + n_t ct))^2 with n_i/n_t = eta; denominators > 0
    # unless both cosines vanish (grazing), handled by the double-where.
    ds = eta * ci + ct
    dp = eta * ct + ci
    ok = (ds > 0) & (dp > 0)
    rs = jnp.where(ok, (eta * ci - ct) / jnp.where(ok, ds, 1.0), 1.0) ** 2
    rp = jnp.where(ok, (eta * ct - ci) / jnp.where(ok, dp, 1.0), 1.0) ** 2
    return jnp.where(tir, 0.0, 1.0 - 0.5 * (rs + rp))


def beer_lambert(path_length, absorption):
    """Transmitted fraction ``exp(-absorption * path_length)`` (1/m times m)."""
    return jnp.exp(-absorption * path_length)


def surface_normals(hx, hy):
    """Unit upward normals ``(-hx, -hy, 1)/|.|`` of a height field with slopes ``hx, hy``."""
    n = jnp.stack([-hx, -hy, jnp.ones_like(hx)], axis=-1)
    return n / jnp.sqrt(1.0 + hx * hx + hy * hy)[..., None]
