"""Ray optics at the air-water interface: vector Snell, mirror reflection, Fresnel, Beer-Lambert.

Directions are unit vectors of travel; normals are unit vectors pointing into the medium the
light comes from (up, +z, for sunlight entering water). Every function is safe under grad:
grazing incidence, a normal exactly along the light and total internal reflection all give
finite values and gradients.
"""

from __future__ import annotations

import jax.numpy as jnp


# Vectors are handled by components: XLA:CPU sends reductions over (and broadcasts along) a
# size-3 last axis to slow library calls, in the forward and in its transpose.
def _xyz(a):
    return a[..., 0], a[..., 1], a[..., 2]


def _dot(a, b):
    return sum(p * q for p, q in zip(a, b))


def reflect(d, n):
    """Mirror reflection of travel direction ``d`` about unit normal ``n`` (``(..., 3)``)."""
    d, n = _xyz(d), _xyz(n)
    c = 2.0 * _dot(d, n)
    return jnp.stack([p - c * q for p, q in zip(d, n)], axis=-1)


def refract(d, n, eta):
    """Vector Snell refraction.

    **Arguments:** ``d`` unit travel direction, ``n`` unit normal on the incident side
    (``d . n <= 0``), ``eta = n_incident / n_transmitted`` (``1/1.333`` air to water).

    **Returns:** ``(t, tir)``: the unit transmitted direction, and a boolean that is True where
    total internal reflection occurs (there ``t`` is the reflected direction).
    """
    t, tir = refract_xyz(_xyz(d), _xyz(n), eta)
    return jnp.stack(t, axis=-1), tir


def refract_xyz(d, n, eta):
    """:func:`refract` on vectors given as lists of their three components (arrays)."""
    cos_i = -_dot(d, n)
    k = 1.0 - eta**2 * (1.0 - cos_i**2)
    tir = k <= 0.0
    root = jnp.sqrt(jnp.where(tir, 1.0, k))
    a = eta * cos_i - root
    return [jnp.where(tir, p + 2.0 * cos_i * q, eta * p + a * q) for p, q in zip(d, n)], tir


def fresnel_transmittance(d, n, t, eta, tir):
    """Unpolarised Fresnel power transmittance ``1 - (Rs + Rp)/2`` (0 under TIR).

    ``d`` incident and ``t`` transmitted unit directions, ``n`` the unit normal on the
    incident side, ``eta = n_i / n_t``.
    """
    return fresnel_xyz(_xyz(d), _xyz(n), _xyz(t), eta, tir)


def fresnel_xyz(d, n, t, eta, tir):
    """:func:`fresnel_transmittance` on vectors given as lists of their components."""
    ci = jnp.abs(_dot(d, n))
    ct = jnp.abs(_dot(t, n))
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
    return jnp.stack(normals_xyz(hx, hy), axis=-1)


def normals_xyz(hx, hy):
    """:func:`surface_normals` as the list of its three components."""
    r = 1.0 / jnp.sqrt(1.0 + hx * hx + hy * hy)
    return [-hx * r, -hy * r, r]
