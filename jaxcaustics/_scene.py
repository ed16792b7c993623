"""Scene pieces as ``eqx.Module`` pytrees: lights, the water medium, the receiver.

Units: metres, W. A light's ``direction`` is its direction of travel (the sun overhead is
``(0, 0, -1)``). Arguments are checked when they are concrete Python/NumPy values; traced
values (inside ``jit``/``grad``) are taken as they are.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from . import _checks, _receivers
from ._bases import AbstractLight, AbstractReceiver, AbstractSurface
from ._checks import concrete as concrete


def check_positive(name: str, value, allow_zero: bool = False):
    """A positive (or non-negative) finite scalar; see :func:`jaxcaustics._checks.positive`."""
    _checks.positive(name, value, allow_zero=allow_zero)


def _as_vector(name: str, value):
    _checks.vector(name, value, 3)
    v = concrete(value)
    return jnp.asarray(value, dtype=float if v is None or v.dtype.kind in "iub" else None)


class Sun(AbstractLight):
    """A directional light.

    **Arguments:**

    - `direction`: direction of travel (normalised here); its z component must be negative
      (the light must travel down onto the water).
    - `irradiance`: ``E0``, in W/m² on a plane normal to the direction (default 1).
    """

    direction: jnp.ndarray
    irradiance: jnp.ndarray

    def __init__(self, direction=(0.0, 0.0, -1.0), irradiance=1.0):
        d = _as_vector("sun", direction)
        dc = concrete(direction)  # the argument itself: under jit, d is traced even for a constant
        msg = "sun must point downward (direction of travel with z < 0)"
        if dc is not None:
            norm = float(np.linalg.norm(dc))
            if norm == 0 or dc[2] / norm >= -1e-12:
                raise ValueError(f"{msg}, got {dc.tolist()!r}")
        else:
            # traced: checked when it runs, on the value every result (and gradient) depends on
            d = eqx.error_if(d, ~(d[2] < -1e-12 * jnp.sqrt(jnp.sum(d * d))), msg)
        check_positive("irradiance", irradiance)
        self.direction = d / jnp.sqrt(jnp.sum(d * d))
        self.irradiance = jnp.asarray(irradiance, d.dtype)

    def rays(self, points):
        """Unit travel directions at ``points`` (``(..., 3)``) and irradiance normal to them."""
        d = jnp.broadcast_to(self.direction, points.shape)
        return d, jnp.broadcast_to(self.irradiance, points.shape[:-1])

    def rays_xyz(self, x, y, z):
        """:meth:`rays` at the points ``(x, y, z)`` (arrays of one shape), the directions as a
        list of their components (scalars here: the same everywhere)."""
        return [self.direction[k] for k in range(3)], jnp.broadcast_to(self.irradiance, x.shape)


class PointLight(AbstractLight):
    """An isotropic point light at ``position`` (metres, above the water) of radiant
    ``intensity`` (W/sr): the irradiance normal to the ray at distance r is intensity / r²."""

    position: jnp.ndarray
    intensity: jnp.ndarray

    def __init__(self, position, intensity=1.0):
        p = _as_vector("position", position)
        pc = concrete(position)
        if pc is not None and pc[2] <= 0:
            raise ValueError(f"position must be above the water (z > 0), got {pc.tolist()!r}")
        if pc is None:  # traced: checked when it runs (see Sun)
            p = eqx.error_if(p, ~(p[2] > 0), "position must be above the water (z > 0)")
        check_positive("intensity", intensity)
        self.position = p
        self.intensity = jnp.asarray(intensity, p.dtype)

    def rays(self, points):
        d, e = self.rays_xyz(points[..., 0], points[..., 1], points[..., 2])
        return jnp.stack(d, axis=-1), e

    def rays_xyz(self, x, y, z):
        """:meth:`rays` at the points ``(x, y, z)``, the directions as a list of components."""
        v = [a - self.position[k] for k, a in enumerate((x, y, z))]
        r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        inv = 1.0 / jnp.sqrt(r2)
        return [a * inv for a in v], self.intensity / r2


class Water(eqx.Module):
    """The medium below the surface.

    **Arguments:**

    - `ior`: refractive index of water relative to air (default 1.333).
    - `fresnel`: apply the unpolarised Fresnel transmittance (default False).
    - `absorption`: Beer-Lambert attenuation coefficient in 1/m along the in-water path
      (default None: no absorption).
    """

    ior: jnp.ndarray
    absorption: jnp.ndarray | None
    fresnel: bool = eqx.field(static=True)

    def __init__(self, ior=1.333, fresnel: bool = False, absorption=None):
        check_positive("ior", ior)
        if absorption is not None:
            check_positive("absorption", absorption, allow_zero=True)  # a scalar: the renderer has one channel
            absorption = jnp.asarray(absorption, float)
        self.ior = jnp.asarray(ior, float)
        self.fresnel = bool(fresnel)
        self.absorption = absorption


class Floor(AbstractReceiver):
    """A flat receiver at ``z = -depth`` covering the square ``[-size/2, size/2]^2`` of the
    surface, imaged on ``resolution x resolution`` pixels (row = y, column = x, pixel (0, 0)
    at the corner ``(-size/2, -size/2)``)."""

    depth: jnp.ndarray
    resolution: int = eqx.field(static=True)

    def __init__(self, depth, resolution: int):
        _checks.length("depth", depth)
        self.depth = jnp.asarray(depth, float)
        self.resolution = _checks.integer("resolution", resolution, 2)

    def hits(self, mesh, ray) -> _receivers.FloorHits:
        """Where the rays ``ray`` (components of each node's unit direction) from the nodes of
        ``mesh`` meet this floor (:func:`jaxcaustics._receivers.floor_hits`)."""
        return _receivers.floor_hits(mesh, ray, self.depth.astype(mesh.h.dtype), self.resolution)

    def nodes(self, mesh, hits) -> _receivers.NodePixels:
        """The nodes' floor points in this map's pixels (:func:`jaxcaustics._receivers.floor_nodes`)."""
        return _receivers.floor_nodes(mesh, hits, self.resolution)


class Scene(eqx.Module):
    """A scene of the first pass: a water surface under a light, over several receivers.

    **Arguments:** `surface` (a bounded surface over the pool's opening: ``periodic=False``),
    `light` (default :class:`Sun`), `water` (default :class:`Water`), `receivers` (a tuple of
    :class:`Rect`: today the floor and walls of :func:`pool` around the surface's square),
    `occluders` (a tuple of at most one :class:`Box` above the water, under a :class:`Sun`:
    its shadow, Watt's case (i)), `layers` (a tuple of :class:`Layer`, flat interfaces below
    the surface from the top down, each with its own index and absorption: the floor's map
    only, :mod:`jaxcaustics._layers`).
    """

    surface: AbstractSurface
    light: AbstractLight
    water: Water
    receivers: tuple
    occluders: tuple
    layers: tuple

    def __init__(self, surface, light=None, water=None, receivers=(), occluders=(), layers=()):
        self.surface = surface
        self.light = Sun() if light is None else light
        self.water = Water() if water is None else water
        self.receivers = tuple(receivers)
        self.occluders = tuple(occluders)
        self.layers = (layers,) if isinstance(layers, eqx.Module) else tuple(layers)
