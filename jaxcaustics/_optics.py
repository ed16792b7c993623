"""Ray optics at the air-water interface: vector Snell, mirror reflection, Fresnel, Beer-Lambert.

Directions are unit vectors of travel; normals are unit vectors pointing into the medium the
light comes from (up, +z, for sunlight entering water). Every function is safe under grad:
grazing incidence, a normal exactly along the light and total internal reflection all give
finite values and gradients.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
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


def grazing(d, n, tir):
    """Components ``[x, y, z]`` of the unit tangential part of ``d`` on the surface with normal
    ``n`` (both lists of three component arrays): the refracted ray's limit as the incidence
    angle reaches the critical one. A totally reflected node is placed on the receiver along it
    (it carries no light, T = 0, but it is the corner of the cells that straddle a TIR band
    edge, whose light leaves near that limit; the mirror direction would spread their flux
    towards a point none of it reaches). Safe where ``tir`` is False (no division by 0)."""
    dn = d[0] * n[0] + d[1] * n[1] + d[2] * n[2]
    g = [a - dn * b for a, b in zip(d, n)]
    gg = g[0] * g[0] + g[1] * g[1] + g[2] * g[2]  # sin^2(incidence) > ior^2 > 0 under TIR
    inv = 1.0 / jnp.sqrt(jnp.where(tir, gg, 1.0))
    return [a * inv for a in g]


class NodeRays(NamedTuple):
    """The light at every node of a mesh (lists hold the three components of a vector field).

    - `d`: the light's unit direction of travel; `e_perp`: its irradiance normal to ``d``
      (W/m²); `n`: the surface's unit normal; `eta`: ``1 / ior``;
    - `t`: the refracted direction (the mirror direction under total internal reflection);
      `tir`: total internal reflection;
    - `ray`: where each node's light goes in the water: ``t``, or the grazing limit
      (:func:`grazing`) under total internal reflection.
    """

    d: list
    e_perp: jnp.ndarray
    n: list
    eta: jnp.ndarray
    t: list
    tir: jnp.ndarray
    ray: list


def trace_rays(mesh, light, water) -> NodeRays:
    """Refract ``light`` into ``water`` at every node of ``mesh`` (a ``MeshSample``), in the
    mesh's dtype.

    Vectors are handled by components throughout: XLA:CPU sends reductions over a size-3 axis
    to a slow library call, and the transposes of stacking and slicing such arrays (pads) took
    4 ms of a 256^2 gradient.
    """
    dtype = mesh.h.dtype
    x, y = mesh.coords()
    n = normals_xyz(mesh.hx, mesh.hy)
    light = jax.tree_util.tree_map(lambda a: a.astype(dtype), light)  # compute in the surface's dtype
    d, e_perp = light.rays_xyz(x, y, mesh.h)
    eta = 1.0 / water.ior.astype(dtype)
    t, tir = refract_xyz(d, n, eta)
    ray = [jnp.where(tir, a, b) for a, b in zip(grazing(d, n, tir), t)]
    return NodeRays(d, e_perp, n, eta, t, tir, ray)


def transmittance(rays: NodeRays, down, path_length, water):
    """Per node, the fraction of the light that reaches the receiver: 0 for total internal
    reflection and rays that do not go down; times the Fresnel transmittance and Beer-Lambert
    absorption over ``path_length`` (m) where ``water`` has them on."""
    dtype = path_length.dtype
    trans = jnp.where(rays.tir | ~down, 0.0, 1.0)
    if water.fresnel:
        trans = trans * fresnel_xyz(rays.d, rays.n, rays.t, rays.eta, rays.tir)
    if water.absorption is not None:
        trans = trans * beer_lambert(path_length, water.absorption.astype(dtype))
    return trans
