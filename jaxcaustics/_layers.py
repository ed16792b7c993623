"""Layers: flat interfaces below the wavy surface (specular -> specular -> diffuse).

A stage between optics and receivers (:func:`jaxcaustics._maps.render_core`). Each node's ray,
refracted at the wavy surface into the medium below it (:class:`jaxcaustics.Water`, whatever
its index: glass for a slab with a wavy top face), is followed down through a stack of flat
horizontal interfaces (:class:`Layer`) to the floor:

- at every interface the ray is refracted by Snell's law. The interfaces are horizontal, so
  the tangential part of ``n t`` (the medium's index times the unit direction) is the same in
  every medium: in the medium of index ``n_i`` the ray's horizontal direction is ``p / n_i``
  and ``|t_z| = cos θ_i = sqrt(1 - |p|² / n_i²)``, with ``p = n_0 t_0,xy`` from the surface;
- where ``|p| >= n_i`` the ray is totally reflected at that interface: it carries nothing to
  the floor (transmittance 0) and does not reach it. The totally reflected light goes back up
  and is not followed (it is not in the result's ``incident``); a beam with some vertices
  totally reflected and others not is dropped whole, like any beam with a vertex that does not
  reach the floor, and the flux its other vertices carry is reported in ``escaped``
  (those rays leave the interface near the critical angle, nearly horizontally);
- the transmittance is multiplied by each interface's unpolarised Fresnel transmittance when
  the water's ``fresnel`` is on (one switch for every interface) and by Beer-Lambert
  ``exp(-a_i s_i)`` along the ray's own path ``s_i = t_i / cos θ_i`` in each layer of
  thickness ``t_i`` (the water's ``absorption`` along the path from the surface to the first
  interface);
- the ray lands on the floor ``Σ_i t_i tan θ_i`` (along ``p``) from where it entered the
  first interface: the floor map is then rasterised by the same stages as without layers
  (beams, raster), each beam spread uniformly over its caustic triangle.

Units: metres, z up, the mean water level at z = 0 (docs/design.md). With no layers the
renderer does not call this module (its program is the one it was).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from . import _checks
from ._checks import concrete
from ._optics import beer_lambert, fresnel_xyz
from ._receivers import MAX_TRAVEL, FloorHits

LAYER_LOW = ("layers: the top layer's interface reaches the surface (min(heights) <= layers[0].z_top): lower "
             "the layer (a more negative z_top) or the heights")


def _height(name: str, value):
    """A real finite scalar height (m) below the mean water level, as an array (traced: as it is)."""
    v = concrete(value)
    if v is None:
        if jnp.ndim(value) != 0:
            raise ValueError(f"{name} must be a scalar height (m), got shape {jnp.shape(value)}")
        return jnp.asarray(value)
    if v.ndim != 0:
        raise ValueError(f"{name} must be a scalar height (m), got shape {v.shape}")
    if v.dtype.kind not in "fiu" or not np.isfinite(v):
        raise ValueError(f"{name} must be a finite real height (m), got {v.tolist()!r}")
    if not -_checks.LENGTHS[1] <= float(v) <= -_checks.LENGTHS[0]:
        raise ValueError(f"{name} must lie below the mean water level z = 0, between {-_checks.LENGTHS[1]:g} and "
                         f"{-_checks.LENGTHS[0]:g} m, got {v.item()!r}")
    return jnp.asarray(value, float)


class Layer(eqx.Module):
    """A flat horizontal interface below the water surface, and the medium under it.

    **Arguments:**

    - `z_top`: height of the interface (m; z up, the mean water level at z = 0, so
      ``z_top < 0``). It must lie below every trough of the surface (checked when rendered)
      and above the floor; the layers of a scene are given from the top down (``z_top``
      decreasing). The medium under it reaches down to the next layer's ``z_top``, or to the
      floor for the last one.
    - `ior`: refractive index of that medium relative to air (1.5 for glass, 1.0 for air,
      1.333 for water). The medium between the wavy surface and the first layer is the scene's
      :class:`Water` (of any index: ``Water(ior=1.5)`` for a glass slab with a wavy top face).
    - `absorption`: Beer-Lambert attenuation coefficient of that medium (1/m) along each ray's
      own path in it (default None: none).

    Fresnel transmittance at the interface follows the scene's ``Water(fresnel=...)``. Values
    are checked when concrete; traced values (under ``jit``/``grad``/``vmap``) pass unchecked.
    """

    z_top: jnp.ndarray
    ior: jnp.ndarray
    absorption: jnp.ndarray | None

    def __init__(self, z_top, ior, absorption=None):
        self.z_top = _height("z_top", z_top)
        _checks.positive("ior", ior)
        if absorption is not None:
            _checks.positive("absorption", absorption, allow_zero=True)
            absorption = jnp.asarray(absorption, float)
        self.ior = jnp.asarray(ior, float)
        self.absorption = absorption


def check_layers(layers, depth) -> tuple:
    """``layers`` as a tuple of :class:`Layer`, from the top down and above the floor at
    ``z = -depth`` (m); a ``ValueError`` naming the argument otherwise. Concrete values only
    (traced ones pass)."""
    if isinstance(layers, Layer):
        layers = (layers,)
    if not isinstance(layers, tuple | list):
        raise ValueError(f"layers must be a tuple of jaxcaustics.Layer, got {type(layers).__name__}")
    layers = tuple(layers)
    for i, layer in enumerate(layers):
        _checks.instance(f"layers[{i}]", layer, Layer, "a jaxcaustics.Layer")
    tops = [concrete(layer.z_top) for layer in layers]
    for i in range(1, len(layers)):
        if tops[i - 1] is not None and tops[i] is not None and not float(tops[i]) < float(tops[i - 1]):
            raise ValueError(f"layers must be ordered from the top down (z_top decreasing): layers[{i}].z_top = "
                             f"{float(tops[i]):g} m is not below layers[{i - 1}].z_top = {float(tops[i - 1]):g} m")
    dc = None if depth is None else concrete(depth)
    if layers and dc is not None and tops[-1] is not None and not float(tops[-1]) > -float(dc):
        raise ValueError(f"layers[{len(layers) - 1}].z_top = {float(tops[-1]):g} m must lie above the floor "
                         f"(z = -depth = {-float(dc):g} m)")
    return layers


def through_layers(mesh, rays, water, layers, depth, resolution: int):
    """Each node's ray (``rays``, :func:`jaxcaustics._optics.trace_rays`) from the surface
    ``mesh`` through the flat ``layers`` to the floor at ``z = -depth`` (m), imaged on
    ``resolution`` pixels per side.

    **Returns:** ``(hits, trans)``: a :class:`jaxcaustics._receivers.FloorHits` whose ``s`` is
    the path in the water (from the surface to the first interface, m; the water's own
    absorption acts along it), ``disp_x``/``disp_y`` the floor point minus the node in pixels,
    ``reach`` False also for rays totally reflected at an interface, and ``s_plane`` the whole
    path down to the floor's plane (m; 0 for rays that do not go down or are totally
    reflected); and ``trans``, per node, the fraction of the light entering the water that
    leaves the last interface (0 under total reflection at an interface; each interface's
    Fresnel transmittance when ``water.fresnel``; each layer's Beer-Lambert absorption).
    """
    dt = mesh.h.dtype
    t = rays.ray
    down = t[2] < -1e-12
    tops = [layer.z_top.astype(dt) for layer in layers] + [-depth.astype(dt)]
    s = jnp.where(down, (tops[0] - mesh.h) / jnp.where(down, t[2], -1.0), 0.0)  # in the water
    travel = [s * t[0], s * t[1]]
    path = s
    n_prev = water.ior.astype(dt)
    px, py = n_prev * t[0], n_prev * t[1]  # tangential n t: the same in every medium below
    pp = px * px + py * py
    cz_prev = -t[2]
    tir = jnp.zeros(mesh.h.shape, bool)
    fresnel, absorbed, in_layer = [], [], []
    for i, layer in enumerate(layers):
        n = layer.ior.astype(dt)
        k = 1.0 - pp / (n * n)  # cos^2 of the angle in this layer
        tir_i = k <= 0.0
        cz = jnp.sqrt(jnp.where(tir_i, 1.0, k))
        s_i = jnp.where(down, (tops[i] - tops[i + 1]) / cz, 0.0)
        travel = [travel[0] + s_i * (px / n), travel[1] + s_i * (py / n)]
        path = path + s_i
        if water.fresnel:  # the interface's normal is +z; only the cosines enter
            fresnel.append(fresnel_xyz([0.0, 0.0, cz_prev], [0.0, 0.0, 1.0], [0.0, 0.0, cz], n_prev / n, tir_i))
        in_layer.append((s_i, layer.absorption))
        tir = tir | tir_i
        n_prev, cz_prev = n, cz
    reach = down & ~tir & (travel[0] * travel[0] + travel[1] * travel[1] <= (MAX_TRAVEL * mesh.size) ** 2)
    # as on the floor without layers: a ray that does not reach it has no path (its beam is dropped)
    trans = jnp.where(tir, 0.0, 1.0)
    for f in fresnel:
        trans = trans * f
    for s_i, a in in_layer:
        if a is not None:
            absorbed.append(beer_lambert(jnp.where(reach, s_i, 0.0), a.astype(dt)))
    for b in absorbed:
        trans = trans * b
    scale = resolution / mesh.size
    hits = FloorHits(jnp.where(reach, s, 0.0), jnp.where(reach, travel[0], 0.0) * scale,
                     jnp.where(reach, travel[1], 0.0) * scale, down, reach, jnp.where(tir, 0.0, path))
    return hits, trans
