"""The forward map used by every fit: heights -> caustic map, through jaxcaustics' own renderer.

The rasteriser's derivative is a hand-written ``jax.custom_vjp`` (reverse mode only), while
optimistix's Gauss-Newton solvers and lineax's matrix-free solvers want a linearisation
(``J v``) and its transpose (``J^T u``). :func:`forward_map` supplies the forward mode by the
"double VJP": ``u -> J^T u`` is linear, so its own VJP evaluated at ``v`` is ``J v``; JAX
differentiates the hand-written backward pass like any other code. The result is a
``jax.custom_jvp`` function, so ``jax.jvp``, ``jax.linearize`` and ``jax.linear_transpose``
(hence ``optimistix`` with the default ``jac="fwd"`` and ``lineax`` LSMR / NormalCG) all work,
and ``jax.grad`` still runs the fast hand-written VJP underneath.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

import jaxcaustics as jc


class Scene(eqx.Module):
    """Everything the forward map needs besides the heights.

    - `size`: side of the imaged square (m); `resolution`: map pixels per side; `periodic`:
      the field tiles the plane; `oversample`: specular-mesh refinement. All static.
    - `depth`: floor at ``z = -depth`` (m); `ior`: refractive index; `sun`: direction of
      travel. Arrays, so fits of different depths share one compiled solver step.
    """

    depth: jnp.ndarray
    ior: jnp.ndarray
    sun: jnp.ndarray
    size: float = eqx.field(static=True)
    resolution: int = eqx.field(static=True)
    periodic: bool = eqx.field(static=True, default=True)
    oversample: int = eqx.field(static=True, default=1)

    def __init__(self, size, depth, resolution, ior=1.333, sun=(0.0, 0.0, -1.0), periodic=True, oversample=1):
        self.depth = jnp.asarray(depth, float)
        self.ior = jnp.asarray(ior, float)
        self.sun = jnp.asarray(sun, float)
        self.size = float(size)
        self.resolution = int(resolution)
        self.periodic = bool(periodic)
        self.oversample = int(oversample)

    def pieces(self):
        return jc.Sun(self.sun), jc.Water(self.ior), jc.Floor(self.depth, self.resolution)

    def render(self, heights):
        """Full :class:`jaxcaustics.RenderResult` of ``heights``."""
        light, water, floor = self.pieces()
        surf = jc.HeightField(heights, self.size, periodic=self.periodic)
        return jc.render(surf, light, water, floor, oversample=self.oversample)


def _plain(h, scene):
    return scene.render(h).irradiance


@jax.custom_jvp
def forward_map(heights, scene: Scene):
    """Caustic map (W/m², E0 = 1) of the height field ``heights`` (m, DESIGN grid) in ``scene``.

    The same path as :func:`jaxcaustics.caustic_map` (HeightField + render); differentiable in
    forward and reverse mode, in the heights and in the scene's depth, ior and sun (see the
    module docstring).
    """
    return _plain(heights, scene)


@forward_map.defjvp
def _forward_map_jvp(primals, tangents):
    out, vjp = jax.vjp(_plain, *primals)
    _, vjp_of_vjp = jax.vjp(vjp, jnp.zeros_like(out))
    (tangent,) = vjp_of_vjp(tangents)
    return out, tangent
