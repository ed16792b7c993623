"""The forward map used by every fit: heights -> caustic map, through jaxcaustics' own renderer.

The rasteriser's derivative is a hand-written ``jax.custom_vjp``: :func:`forward_map` is
differentiable in reverse mode (``jax.grad``, ``jax.vjp``, optimistix's gradients, which
linearise and transpose), in the heights and in the scene's depth, ior and sun. Forward mode
(``jax.jvp``, ``jax.linearize`` evaluated forward, ``jacfwd``) does not apply to it; the
Gauss-Newton solvers want ``J v`` as well as ``J^T u``, and :func:`linearize_map` gives both
from one linearisation by the "double VJP": ``u -> J^T u`` is linear, so its own VJP
evaluated at ``v`` is ``J v`` (the renderer supplies the reverse mode of its backward pass,
including the long-edge loops, see ``jaxcaustics/_raster_long.py``).

(Until the rasteriser's long-edge loops, ``forward_map`` was a ``jax.custom_jvp`` whose rule
was that double VJP, so ``jax.jvp`` worked on it. Its reverse mode transposed the rule, i.e.
the backward pass's own reverse mode: slower than the hand-written VJP, and impossible once
the backward pass holds while loops. The fits use :mod:`inverse._solve`, which applies ``J``
and ``J^T`` itself.)
"""

from __future__ import annotations

import copy

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxcaustics as jc
from jaxcaustics.internal import render_core


class Scene(eqx.Module):
    """Everything the forward map needs besides the heights.

    - `size`: side of the imaged square (m); `resolution`: map pixels per side; `periodic`:
      the field tiles the plane; `oversample`: specular-mesh refinement. All static.
    - `depth`: floor at ``z = -depth`` (m); `ior`: refractive index; `light`: the
      :class:`jaxcaustics.Sun` of ``sun`` (direction of travel). Arrays, so fits of different
      depths (and suns) share one compiled solver step.

    The Sun is built (and its direction checked) here, outside any trace: built inside the
    solver's trace from a traced direction, it would check it with a host callback
    (``eqx.error_if``), and JAX does not write programs with host callbacks to the persistent
    compilation cache.
    """

    depth: jnp.ndarray
    ior: jnp.ndarray
    light: jc.Sun
    size: float = eqx.field(static=True)
    resolution: int = eqx.field(static=True)
    periodic: bool = eqx.field(static=True, default=True)
    oversample: int = eqx.field(static=True, default=1)
    fast_only: bool = eqx.field(static=True, default=False)

    def __init__(self, size, depth, resolution, ior=1.333, sun=(0.0, 0.0, -1.0), periodic=True, oversample=1,
                 fast_only=False):
        self.depth = jnp.asarray(depth, float)
        self.ior = jnp.asarray(ior, float)
        self.light = jc.Sun(np.asarray(sun, float))
        self.size = float(size)
        self.resolution = int(resolution)
        self.periodic = bool(periodic)
        self.oversample = int(oversample)
        self.fast_only = bool(fast_only)

    def full(self) -> Scene:
        """This scene with ``fast_only`` off."""
        new = copy.copy(self)
        object.__setattr__(new, "fast_only", False)
        return new

    @property
    def sun(self):
        """Unit direction of travel of the light."""
        return self.light.direction

    def pieces(self):
        return self.light, jc.Water(self.ior), jc.Floor(self.depth, self.resolution)

    def render(self, heights, checks: bool = True):
        """Full :class:`jaxcaustics.RenderResult` of ``heights``. ``checks=False``: the
        model's refusals (facets lit from behind, heights that reach the floor) come back as
        the result's ``refused`` flags instead of an error (no host callback in the program,
        so the fits' compiled step stays in JAX's persistent cache). With `fast_only` (and
        ``checks=False``) the program leaves out the long-edge and degenerate-triangle paths
        and the result's ``incomplete`` says where they were needed
        (:func:`jaxcaustics.internal.render_core`); the fits start with it (half the compile
        time of their solver step) and switch to the full program on the first such point."""
        light, water, floor = self.pieces()
        surf = jc.HeightField(heights, self.size, periodic=self.periodic)
        if checks:
            return jc.render(surf, light, water, floor, oversample=self.oversample)
        return render_core(surf, light, water, floor, oversample=self.oversample, checks=False, fast_only=self.fast_only)


def forward_map(heights, scene: Scene):
    """Caustic map (W/m², E0 = 1) of the height field ``heights`` (m, docs/design.md grid) in
    ``scene``: :func:`jaxcaustics.render` of a HeightField (the same path as
    :func:`jaxcaustics.caustic_map`). Reverse-mode differentiable through the renderer's
    hand-written VJP; for ``J v`` see :func:`linearize_map`."""
    return scene.render(heights).irradiance


def linearize_map(heights, scene: Scene):
    """``(map, jvp, vjp)`` of :func:`forward_map` at ``heights``: ``jvp(v) = J v`` (heights
    ``(N, N)`` to a map ``(M, M)``) and ``vjp(u) = J^T u`` (back), from one linearisation: ``vjp`` is the renderer's hand-written VJP, ``jvp`` the VJP of that VJP.
    Works under ``jit``; second derivatives are not provided."""
    out, vjp = jax.vjp(lambda h: forward_map(h, scene), heights)
    _, vjp_of_vjp = jax.vjp(vjp, jnp.zeros_like(out))
    return out, (lambda v: vjp_of_vjp((v,))[0]), (lambda u: vjp(u)[0])
