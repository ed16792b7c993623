"""Recovering vortices (centre, core radius, circulation) from a caustic image.

The image is modelled as ``gain * render(vortices) + offset`` with the gain and offset
eliminated in closed form (:func:`inverse._objective.projected_residual`), and the remaining
parameters are fitted by Levenberg–Marquardt. The fit is a description and a driver, as
``fit_heights`` and ``fit_video`` are: :class:`VortexProblem` (an ``eqx.Module``: geometry and
mesh, observation, depth, index, offset) and its residual function, stepped by
:func:`inverse._driver.run_levels` (:mod:`inverse._solve`'s steps, stopping, one log line per
step, :func:`inverse._driver.verdict`), one level per surface mesh. Per vortex the unknowns are
``(x / size, y / size, log a, log Γ)``: centres in units of the square, radius and circulation
on a log scale (both positive; the sign of ``Γ`` is invisible since ``η ∝ Γ²``).

Which combinations an image determines. Paraxially a ray through slope ``∇η`` lands
``(1 - 1/n) depth ∇η`` away, and ``η ∝ Γ²/g``, so the image depends on ``depth Γ² (1 - 1/n) / g``
(``K`` of :func:`jaxcaustics.rankine_shadow`) and on ``a`` and the centre: with the depth known
``Γ²`` is determined; a wrong depth gives a wrong ``Γ`` with ``depth Γ²`` right. Exact Snell and
the ``η`` term in the path length break the trade-off only weakly: for a maximum slope of 0.24
the images of ``(depth, Γ)`` and ``(2 depth, Γ/√2)`` differ as little as a 0.5 % change of
``K``, for slopes of 0.03 as a 0.01 % change (tested). ``a``
and ``Γ`` are correlated (the outer caustic fixes ``K`` alone, the core fixes ``K / a⁴``): see
``VortexFit.correlation``.

Jacobians. The rasteriser has a hand-written reverse mode only, and a dense reverse-mode
Jacobian of an image costs one backward pass per pixel. The residual's forward derivative is
therefore supplied by a ``custom_jvp`` built from the VJP itself: the VJP ``c -> Jᵀc`` is
linear in ``c``, and *its* VJP at any ``c`` with cotangent ``v`` is ``J v`` (reverse over
reverse: exact, about three backward passes per column). The rule builds the dense
``(M², 4k)`` Jacobian once per linearisation (:func:`_linearised_map`), so the tangent is a
matrix product: the solver's ``J^T u`` (the transposed rule) and ``J v`` (its VJP) inside a
step are products with that matrix, and its inner solve (LSMR, ``4k + 2`` iterations: exact for
``4k`` unknowns) costs next to nothing beside the Jacobian. The residual function also returns
that Jacobian (:func:`solver_residuals`' aux), so the driver hands back the one the solver was
linearised with at the solution, and the standard errors use it: no program beyond the
solver's step is compiled for them.

The fit mesh (:func:`fit_mesh`). The rasteriser interpolates the ray map linearly across each
mesh triangle, so the fitted model is biased by the mesh, and the bias is what limits a
noise-free fit. The Rankine surface is C¹ with a curvature jump at ``r = a``: the triangles that
straddle the core edge misplace its light by O(h) there: a 128² mesh on 128² images left
-0.64 to -1.29 % in ``a`` (three scenes of ``examples/vortex_defaults.py``; on the smallest
core, 10 px, Levenberg–Marquardt did not converge in 100 steps), the default 512² mesh -0.02 to
-0.06 %. Lamb–Oseen is smooth and converges as O(h²): 1 node per pixel leaves <= 0.08 %. The default mesh
therefore depends on the model, the image and the core radius read off the image: at least
``4`` nodes per pixel and ``32`` nodes per core radius for Rankine, ``1`` per pixel and ``12``
per core radius for Lamb–Oseen (measured against an independent photon-histogram reference:
``examples/vortex_defaults.py``, ``tests/test_vortex.py``), rounded up to a ladder of sizes
(fewer compiled variants) and capped at :data:`MAX_MESH` nodes per side (the time and memory
bound, see :func:`fit_mesh`). Both figures are needed: on a 32² image of a core 2.6 px in
radius, 4 nodes per pixel (10 per core radius) left -1.7 % in ``a`` (the default 512² mesh: +0.23 %).
"""

from __future__ import annotations

import dataclasses
import math
import time
from functools import partial
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax.custom_derivatives import SymbolicZero

import jaxcaustics as jc
from jaxcaustics.internal import (
    GRAVITY, MODELS, check_choice, check_float_dtype, check_image, check_integer, check_length, check_memory_budget,
    check_positive, enable_compile_cache, raise_refused, render_core,
)

from ._driver import run_levels, verdict
from ._objective import gain_offset, projected_residual


@dataclasses.dataclass(frozen=True)
class _Spec:
    """Static description of the rendered scene (hashable: a jit cache key)."""

    size: float
    image: int  # pixels per side
    mesh: int  # surface nodes per side
    model: str
    count: int
    gravity: float
    memory_budget: object = None  # passed to jc.render (an int, a string like "8G", or None)

    # the driver's `scene` (inverse._driver.lm_step): one render program, never a fast one to leave
    fast_only = False


def _surface(spec: _Spec, p):
    q = p.reshape(spec.count, 4)
    return jc.Vortices(q[:, :2] * spec.size, jnp.exp(q[:, 2]), jnp.exp(q[:, 3]), spec.size, spec.mesh,
                       spec.model, spec.gravity)


def _render_result(spec: _Spec, p, depth, ior):
    """The scene's :class:`jaxcaustics.RenderResult`, rendered with ``checks=False`` (the model's
    refusals as flags: no host callback, so JAX's persistent cache keeps the compiled solve)."""
    floor = jc.Floor(depth, spec.image)
    return render_core(_surface(spec, p), jc.Sun(), jc.Water(ior), floor, memory_budget=spec.memory_budget,
                       checks=False)


def _plain_and_flags(spec: _Spec, p, depth, ior):
    """The map, NaN where the model refuses the surface (it reaches the floor): the solver
    rejects a trial point whose residual is NaN; and the renderer's refused flags."""
    res = _render_result(spec, p, depth, ior)
    return jnp.where(res.refused != 0, jnp.nan, res.irradiance), res.refused


def _render_plain(spec: _Spec, p, depth, ior):
    return _plain_and_flags(spec, p, depth, ior)[0]


@partial(jax.jit, static_argnums=0)
def _linearised_map(spec: _Spec, p, depth, ior):
    """At ``p``: the map (NaN where refused), its dense ``p``-Jacobian ``(4k, M, M)`` and the
    refused flags. The VJP ``c -> J^T c`` is linear in ``c``, and its VJP with cotangent ``e_j``
    is column ``j`` of ``J``. One jitted function: the trace of the render's VJP of its VJP
    (seconds) is made once per shape and reused by every trace that calls it (the driver
    traces its step twice: for the state's shapes, then to compile)."""
    out, vjp, refused = jax.vjp(lambda q: _plain_and_flags(spec, q, depth, ior), p, has_aux=True)
    _, vjp2 = jax.vjp(vjp, jnp.zeros_like(out))
    jp = jax.vmap(lambda e: vjp2((e,))[0])(jnp.eye(p.shape[0], dtype=p.dtype))
    return out, jp, refused


def _map_tangent(spec: _Spec, primals, tangents, jp):
    """The map's tangent: ``J_p dp`` (a product with the dense Jacobian `jp`, so every later use
    of the linearisation, materialising or transposing, stays cheap), plus ``J_depth dd +
    J_ior di`` where those tangents are not zero (VJPs of the VJP)."""
    dp, dd, di = tangents
    tangent = jnp.zeros(jp.shape[1:], jp.dtype)
    if not isinstance(dp, SymbolicZero):
        tangent = tangent + jnp.tensordot(dp, jp, axes=1)
    if not (isinstance(dd, SymbolicZero) and isinstance(di, SymbolicZero)):
        out, vjp = jax.vjp(partial(_render_plain, spec), *primals)
        _, vjp2 = jax.vjp(vjp, jnp.zeros_like(out))
        zero = tuple(jnp.zeros_like(a) for a in primals)
        for k, t in ((1, dd), (2, di)):
            if not isinstance(t, SymbolicZero):
                tangent = tangent + vjp2(tuple(t if j == k else zero[j] for j in range(3)))[0]
    return tangent


@partial(jax.custom_jvp, nondiff_argnums=(0,))
def render_params(spec: _Spec, p, depth, ior):
    """Caustic map ``(M, M)`` of the vortices with parameter vector ``p`` (see the module
    docstring), floor ``depth`` (m) and index ``ior``, with an exact JVP built from the VJP."""
    return _render_plain(spec, p, depth, ior)


def _render_params_jvp(spec, primals, tangents):
    out, jp, _ = _linearised_map(spec, *primals)
    return out, _map_tangent(spec, primals, tangents, jp)


render_params.defjvp(_render_params_jvp, symbolic_zeros=True)


@partial(jax.custom_jvp, nondiff_argnums=(0,))
def _map_and_jacobian(spec: _Spec, p, depth, ior):
    """:func:`render_params` and its dense ``p``-Jacobian ``(4k, M, M)`` from one linearisation:
    the solver differentiates the map and keeps the Jacobian it was linearised with (the
    Jacobian's own tangent is left at zero: it is data, never differentiated)."""
    out, jp, _ = _linearised_map(spec, p, depth, ior)
    return out, jp


def _map_and_jacobian_jvp(spec, primals, tangents):
    out, jp, _ = _linearised_map(spec, *primals)
    return (out, jp), (_map_tangent(spec, primals, tangents, jp), jnp.zeros_like(jp))


_map_and_jacobian.defjvp(_map_and_jacobian_jvp, symbolic_zeros=True)


class VortexParams(NamedTuple):
    """Vortex parameters (or their standard errors): ``center`` ``(k, 2)`` (x, y) in metres,
    ``core_radius`` ``(k,)`` in metres, ``circulation`` ``(k,)`` in m²/s."""

    center: np.ndarray
    core_radius: np.ndarray
    circulation: np.ndarray


class VortexFit(NamedTuple):
    """Result of :func:`fit_vortex`.

    - `center`, `core_radius`, `circulation`: the fitted vortices (shapes ``(k, 2)``, ``(k,)``,
      ``(k,)``; metres, metres, m²/s, ``Γ ≥ 0``), sorted by ``x``.
    - `uncertainty`: :class:`VortexParams` of standard errors, from ``σ² (JᵀJ)⁻¹`` with ``J`` the
      projected residual's Jacobian at the solution and ``σ²`` the residual variance.
    - `correlation`: ``(4k, 4k)`` correlation matrix of ``(x, y, log a, log Γ)`` per vortex.
    - `jacobian`: ``(M², 4k)`` exact Jacobian of the projected residual with respect to
      ``(x / size, y / size, log a, log Γ)`` per vortex, at the solution (same vortex order).
    - `initial`: :class:`VortexParams` read from the image (the starting point).
    - `rendered`: the fitted model image ``gain * render + offset`` (same shape as the input).
    - `gain`, `offset`: the closed-form camera gain and offset.
    - `rms`: root-mean-square residual (image units); `steps`: solver steps (of both solves
      when the default mesh was refined).
    - `converged`: the solver reported success (:func:`inverse._driver.verdict` with no misfit
      limit); `message`: ``"converged: relative misfit m after s steps"`` (the RMS residual over
      the image mean), or ``"not converged: "`` and what the solver reported.
    - `resolution`: nodes per side of the surface mesh the fit rendered.
    """

    center: np.ndarray
    core_radius: np.ndarray
    circulation: np.ndarray
    uncertainty: VortexParams
    correlation: np.ndarray
    jacobian: np.ndarray
    initial: VortexParams
    rendered: np.ndarray
    gain: float
    offset: float
    rms: float
    steps: int
    converged: bool
    message: str
    resolution: int


class VortexProblem(eqx.Module):
    """The description of a :func:`fit_vortex` solve (the ``args`` of :func:`residuals` and of
    the driver's residual function; one per surface mesh).

    - `observed`: ``(M, M)`` image in its own units (the residuals, and so ``atol``, are in them);
    - `depth` (m), `ior`: scalar arrays;
    - `scene`: the static :class:`_Spec` (square, image and mesh sizes, model, count, gravity,
      memory budget): the driver's ``scene``, one render program (no ``fast_only`` switch);
    - `offset`: fit the camera offset as well as the gain (static).

    The unknowns ``y`` are ``(x / size, y / size, log a, log Γ)`` per vortex, a ``(4k,)`` array;
    the driver's host estimate is a :class:`VortexParams` (:meth:`to_params`, :meth:`carry`).
    """

    observed: jnp.ndarray
    depth: jnp.ndarray
    ior: jnp.ndarray
    scene: _Spec = eqx.field(static=True)
    offset: bool = eqx.field(static=True, default=True)

    def render(self, y):
        """The caustic map of the unknowns ``y`` (:func:`render_params`: NaN where refused)."""
        return render_params(self.scene, y, self.depth, self.ior)

    def to_params(self, x):
        """Host side: the unknowns of the vortices ``x`` (a :class:`VortexParams`, metres)."""
        return jnp.asarray(_pack_host(x, self.scene.size), self.observed.dtype)

    def carry(self, y, last):
        """Host side: the :class:`VortexParams` (float64) of the unknowns ``y``."""
        return _unpack(y, self.scene.size)


def residuals(y, problem: VortexProblem):
    """The projected residual ``gain * render + offset - observed`` ``(M²,)`` of the unknowns
    ``y`` (image units; :func:`inverse._objective.projected_residual`)."""
    return projected_residual(problem.render(y), problem.observed, offset=problem.offset).ravel()


_NO_PRIOR = (0,)  # the driver's prior residual: none (zero-size)


def solver_residuals(y, problem: VortexProblem):
    """The driver's residual function (the layout of :func:`inverse._objective.solver_residuals`):
    ``((data, prior), (y, (raw, jacobian), misfit, refused, incomplete))`` with `data`
    :func:`residuals`, no prior (a zero-size array), the map `raw` (NaN where refused: the
    solver rejects the trial point) and the data's ``(M², 4k)`` Jacobian (the one the solver
    is linearised with: the driver returns both at the solution), the RMS data residual relative
    to the image mean, the renderer's refused flags (its checks as flags: no host callback in the
    compiled step) and ``incomplete`` False (one program)."""
    raw, jmap = _map_and_jacobian(problem.scene, y, problem.depth, problem.ior)
    sg = jax.lax.stop_gradient

    def project(m):
        return projected_residual(m, problem.observed, offset=problem.offset).ravel()

    data = project(raw)
    # the residual's Jacobian: the projection's derivative applied to the map's columns
    jac = jax.vmap(lambda col: jax.jvp(project, (sg(raw),), (col,))[1], out_axes=1)(sg(jmap))
    # the flags of the same render (its trace reused, nothing differentiated; the rest of this call is dead code)
    refused = _linearised_map(problem.scene, sg(y), problem.depth, problem.ior)[2]
    misfit = jnp.sqrt(jnp.mean(data * data)) / jnp.mean(problem.observed)
    return (data, jnp.zeros(_NO_PRIOR, data.dtype)), (y, (raw, jac), misfit, refused, jnp.zeros((), bool))


# --- initial guess read from the image -------------------------------------------------------


def initial_guess(image, *, size, depth, ior=1.333, count=1, gravity=GRAVITY) -> VortexParams:
    """Vortices read off a caustic image (Rankine shadow geometry, paraxial).

    For each vortex, darkest first: the dark disk is the connected region below half-way
    between the darkest smoothed pixel and the background (the median); its centroid is the
    centre, and its darkest level ``1/(1 + u)²`` gives ``u = K/a⁴``. The brightest radius of
    the azimuthally averaged profile is the ring: the caustic ``(4/3)(3K)^(1/4)`` when
    ``u > 1/3`` (a fold exists), else the core disk edge ``a (1 + u)``. Then
    ``Γ² = 4π² g K / ((1 - 1/n) depth)``. A disk of 1.5 ring radii around each vortex is
    masked off before looking for the next (so shadows should not overlap).
    """
    from scipy import ndimage

    img = np.asarray(image, np.float64)
    m = img.shape[0]
    px = size / m
    smooth = ndimage.gaussian_filter(img, 1.0, mode="nearest")
    bg = float(np.median(smooth))
    if not bg > 0:
        raise ValueError("image must have a positive median (a lit floor)")
    rel = smooth / bg
    yy, xx = np.mgrid[0:m, 0:m]
    free = np.ones((m, m), bool)
    centers, radii, circs = [], [], []
    for _ in range(count):
        masked = np.where(free, rel, np.inf)
        i0, j0 = np.unravel_index(np.argmin(masked), masked.shape)
        dark = float(rel[i0, j0])
        if not dark < 0.97:
            raise ValueError(f"image shows no dark vortex shadow for vortex {len(centers) + 1} of count={count}")
        labels, _ = ndimage.label(free & (rel < 0.5 * (dark + 1.0)))
        region = labels == labels[i0, j0]
        w = np.where(region, 1.0 - rel, 0.0)
        ci, cj = (w * yy).sum() / w.sum(), (w * xx).sum() / w.sum()
        r_dark = math.sqrt(region.sum() / math.pi)
        rr = np.hypot(yy - ci, xx - cj)
        edges = np.arange(0.0, 4 * r_dark + 3, 0.5)
        idx = np.digitize(rr.ravel(), edges)
        prof = np.bincount(idx, weights=rel.ravel(), minlength=len(edges) + 1)[1:len(edges)]
        cnt = np.bincount(idx, minlength=len(edges) + 1)[1:len(edges)]
        prof = np.where(cnt > 0, prof / np.maximum(cnt, 1), -np.inf)
        r_ring = (edges[np.argmax(prof)] + 0.25) * px
        u = max(dark, 1e-3) ** -0.5 - 1.0
        if u > 1 / 3:
            k = (0.75 * r_ring) ** 4 / 3
            a = (k / u) ** 0.25
        else:
            a = r_ring / (1 + u)
            k = u * a**4
        circs.append(math.sqrt(k * 4 * math.pi**2 * gravity / ((1 - 1 / ior) * depth)))
        centers.append(((cj + 0.5) * px - size / 2, (ci + 0.5) * px - size / 2))
        radii.append(a)
        free &= rr > 1.5 * max(r_ring / px, r_dark)
    return VortexParams(np.array(centers), np.array(radii), np.array(circs))


# --- the fit ----------------------------------------------------------------------------------


def _pack_host(v: VortexParams, size):
    v = VortexParams(*(np.asarray(a, np.float64) for a in v))
    return np.concatenate([v.center / size, np.log(v.core_radius)[:, None], np.log(v.circulation)[:, None]], axis=1).ravel()


def _pack(v: VortexParams, size):
    return jnp.asarray(_pack_host(v, size))


def _unpack(p, size) -> VortexParams:
    q = np.asarray(p).reshape(-1, 4)
    return VortexParams(q[:, :2] * size, np.exp(q[:, 2]), np.exp(q[:, 3]))


# Default fit mesh: (nodes per image pixel, nodes per core radius) by model. Measured against
# photon-histogram references (examples/vortex_defaults.py, float64): Rankine at 4 / px on 128²
# images -0.02 to -0.06 % in a (at 1 / px -0.64 to -1.29 %, at 2 / px -0.22 / -0.36 %); on 32²
# images at 10 per core radius -1.7 %, at 19 -0.47 %, at 34-38 -0.01 to -0.16 %. Lamb–Oseen at
# 1 / px on 128² images <= 0.08 %; on 32² at 12-15 per core radius <= 0.18 %.
MESH_RULE = {"rankine": (4, 32), "lamb_oseen": (1, 12)}
MESH_LADDER = (64, 96, 128, 192, 256, 384, 512, 768, 1024)
MAX_MESH = MESH_LADDER[-1]


def fit_mesh(image_side, *, size, core_radius, model="rankine") -> int:
    """Default surface mesh (nodes per side) of :func:`fit_vortex` for an ``image_side``² image
    of the square of side ``size`` showing vortices of (smallest) ``core_radius`` (m).

    The larger of ``per_px * image_side`` and the mesh whose spacing ``size / (n - 1)`` puts
    ``per_a`` nodes on the smallest core radius, with ``(per_px, per_a)`` from
    :data:`MESH_RULE` (Rankine ``(4, 32)``: its curvature jump at ``r = a`` makes the mesh bias
    O(h); Lamb–Oseen ``(1, 12)``), rounded up to the next size of :data:`MESH_LADDER` (one
    compiled solver per size) and capped at :data:`MAX_MESH` = 1024.

    The cap is a time and memory bound. One Levenberg–Marquardt step renders the mesh and
    forms the dense Jacobian (about three backward passes per parameter), so its cost grows
    as ``n²``: on 128² images (2-core CPU, float64, loaded) a step took ~0.3 s at a 128² mesh
    and ~2 s at 512² (``examples/vortex_defaults.py``), ~8 s expected at 1024²; the memory is
    :func:`fit_bytes`, 2.9 GiB for one vortex at 1024² in float64 (checked against the budget
    before the fit). Past the cap the rule is not met: 4 nodes per pixel (Rankine) hold up to
    256² images and 32 per core radius down to cores of 3 % of ``size``; pass ``resolution``
    to override, or crop the image around the vortex.
    """
    check_choice("model", model, MODELS)
    side = check_integer("image_side", image_side)
    check_positive("size", size)
    a = np.asarray(core_radius, np.float64)
    if a.size == 0 or not np.all(np.isfinite(a) & (a > 0)):
        raise ValueError(f"core_radius must be positive and finite, got {a.tolist()!r}")
    per_px, per_a = MESH_RULE[model]
    need = max(per_px * side, math.ceil(per_a * float(size) / float(a.min())) + 1)
    return next((n for n in MESH_LADDER if n >= need), MAX_MESH)


def fit_bytes(image_side: int, mesh: int, count: int, itemsize: int) -> int:
    """Peak bytes of one :func:`fit_vortex` solve: ``itemsize * ((130 + 240 count) mesh² +
    (60 + 16 count) image_side²)`` plus 4 MiB. XLA's buffers of the compiled solve (arguments,
    outputs, temporaries) were ``itemsize * (100 + 190 count)`` per mesh node: 37 MiB at 128²
    nodes on a 32² image, one vortex, float64 (19 MiB float32); 146 MiB at 256² on 64², one
    vortex; 243 MiB at 256², two vortices. The constants above are those plus 25 %. The
    driver's compiled step (since 2026-12-17) needs 1-5 % less than that solve (side by side,
    ``memory_analysis()``: 33.5, 134.7, 226.9 MiB against 35.3, 141.7, 229.4 MiB)."""
    return int(itemsize * ((130 + 240 * count) * mesh * mesh + (60 + 16 * count) * image_side * image_side) + (4 << 20))


@eqx.filter_jit
def _refused(spec: _Spec, p, depth, ior):
    return _render_result(spec, p, depth, ior).refused


def _check_start(spec: _Spec, p, depth, ior):
    """Refuse a starting point the model cannot render (the solve would start from NaN)."""
    try:
        raise_refused(_refused(spec, jnp.asarray(p), jnp.asarray(depth), jnp.asarray(ior)))
    except ValueError as e:
        raise ValueError(f"the fit's starting vortices cannot be rendered (init or initial_guess): {e}") from None


def fit_vortex(
    image,
    *,
    size,
    depth,
    ior=1.333,
    model="rankine",
    count=1,
    resolution=None,
    offset=True,
    init=None,
    gravity=GRAVITY,
    rtol=1e-5,
    atol=1e-7,
    max_steps=100,
    memory_budget=None,
    log=None,
) -> VortexFit:
    """Fit ``count`` vortices to a caustic image of a floor under an overhead sun.

    **Arguments:**

    - `image`: ``(M, M)`` image of the floor square ``[-size/2, size/2]²`` (row = y, column = x,
      DESIGN convention), any gain and offset (e.g. a map of :func:`jaxcaustics.render`).
    - `size`: side of the square (m); `depth`: floor depth below the mean level (m), known;
      `ior`: refractive index of the water.
    - `model`: ``"rankine"`` or ``"lamb_oseen"``; `count`: number of vortices.
    - `resolution`: nodes per side of the surface mesh rendered by the fit; default
      :func:`fit_mesh` of the image size, the model and the smallest core radius of the
      starting point (Rankine: >= 4 nodes per pixel and >= 32 per core radius; Lamb–Oseen:
      >= 1 and >= 12; at most 1024), checked again at the fitted core radii: if the fit found
      a smaller core than the guess, it is refined once from there. The mesh used is
      ``VortexFit.resolution``.
    - `offset`: fit a camera offset as well as the gain (both in closed form).
    - `init`: optional :class:`VortexParams` to start from (default: :func:`initial_guess`).
    - `gravity` (m/s²); `rtol`, `atol`, `max_steps`: Levenberg–Marquardt settings: the
      driver's (:func:`inverse._driver.run_levels`) Cauchy test, optimistix's, on the RMS over
      the unknowns of ``|Δy| / (atol + rtol |y|)`` and over the pixels of ``|Δr| / (atol + rtol
      |r|)`` (residuals ``r`` in image units), both below 1; no stall test (the driver's `ftol`
      is off) and no misfit target; `max_steps` bounds the steps (accepted or not) per mesh.
      (Until 2026-12 the test was optimistix's own ``LevenbergMarquardt``'s, with its default
      max norm: every unknown and every residual. The RMS test ends the default fits of
      ``tests/test_vortex.py`` 0-1 steps sooner, at the same values to 4e-8.)
    - `memory_budget`: bytes (or ``"8G"``) the fit may use; default ``$JAXCAUSTICS_MEMORY_BUDGET``
      or half the available memory. A fit whose estimate (:func:`fit_bytes`) exceeds it raises
      ``ValueError`` naming `resolution` before anything is allocated.
    - `log`: optional callable ``log(str)`` for progress, one line per step (``mesh N^2 step s
      loss L misfit m``, the misfit relative to the image mean), as :func:`inverse.fit_heights`.

    **Returns:** a :class:`VortexFit` (check ``converged``).

    Runs in JAX's default float dtype (float32 unless x64 is enabled; both converge on the
    test scene to the same figures). The solver's step compiles once per image size, mesh,
    model, count and `size` (the mesh coordinates are static): on a 2-core CPU (float64, loaded
    machine) the first fit of a 32² test image took 24 s (Lamb–Oseen, 96² mesh, 6 steps;
    optimistix's whole solve in one program, before 2026-12-17: 30 s) and 24 s (Rankine, 256²
    mesh, 10 steps; before: 32 s, 16 steps), a repeat 0.35 s and 1.4 s (before: 0.34 s and 2.1 s);
    on 128² images, before: 51-58 s (Lamb–Oseen, 128²-192² mesh) and 77-100 s (Rankine, 512²
    mesh), a repeat 1.5-2.6 s and 27-47 s (``examples/vortex_defaults.py``). The compiled step
    is kept in JAX's persistent cache (``jaxcaustics/_cache.py``): a later process of the same
    shapes loads it and only traces (a float32 32² Lamb–Oseen fit on a 96² mesh: 24.4 s, then
    7.9 s in the next process).
    """
    if not (hasattr(image, "shape") and hasattr(image, "dtype")):
        try:
            image = np.asarray(image)
        except (TypeError, ValueError):
            raise ValueError("image must be a numeric array") from None
    check_float_dtype("image", image.dtype)  # the dtype first: complex, float16, object refused
    img = np.asarray(image, np.float64)
    if img.ndim != 2 or img.shape[0] != img.shape[1] or img.shape[0] < 8:
        raise ValueError(f"image must be a square (M, M) array with M >= 8, got shape {img.shape}")
    if not np.all(np.isfinite(img)):
        raise ValueError("image must be finite (found NaN or inf)")
    img = check_image(img, "image", min_side=8)  # an irradiance: positive mean
    check_length("size", size)
    check_length("depth", depth)
    check_positive("ior", ior)
    check_positive("gravity", gravity)
    check_choice("model", model, MODELS)
    count = check_integer("count", count)
    max_steps = check_integer("max_steps", max_steps)
    if resolution is not None:
        resolution = check_integer("resolution", resolution, minimum=8)
    size, depth, ior = float(size), float(depth), float(ior)
    start = initial_guess(img, size=size, depth=depth, ior=ior, count=count, gravity=gravity) if init is None else init
    if np.shape(start.center) != (count, 2):
        raise ValueError(f"init must describe count={count} vortices, got center shape {np.shape(start.center)}")
    auto = resolution is None
    if auto:
        resolution = fit_mesh(img.shape[0], size=size, core_radius=start.core_radius, model=model)
    x = VortexParams(*(np.asarray(a, np.float64) for a in start))
    observed = jnp.asarray(img)
    t0 = time.perf_counter()
    itemsize = max(jnp.dtype(jnp.asarray(0.0).dtype).itemsize, 4)

    def check_memory(n, argument):
        what = f"fitting {count} vortices on a {n}^2 mesh to a {img.shape[0]}^2 image"
        check_memory_budget(what, fit_bytes(img.shape[0], n, count, itemsize), argument, memory_budget)

    check_memory(resolution, f"resolution (the default here: fit_mesh(...) = {resolution}) or the image size" if auto
                 else "resolution (nodes per side of the fit mesh)")
    enable_compile_cache()  # the solver step compiles for tens of seconds; a later process of the same shapes loads it

    def level(band, sigma, spec):  # one level per mesh: no band, no blur
        return VortexProblem(observed, jnp.asarray(depth), jnp.asarray(ior), spec, bool(offset))

    def solve(spec, x):
        return run_levels([(None, 0.0, None)], level, x, spec, fn=solver_residuals, rtol=rtol, atol=atol, ftol=None,
                          inner=4 * count + 2, max_steps=max_steps, log=log, t0=t0,
                          label=lambda li, kmax, sigma: f"mesh {spec.mesh}^2")

    spec = _Spec(size, img.shape[0], int(resolution), model, int(count), float(gravity), memory_budget)
    _check_start(spec, level(None, 0.0, spec).to_params(x), depth, ior)
    fit = solve(spec, x)
    total = fit.steps
    if fit.last is None:  # the start's image is not finite (the model did not refuse it)
        raise ValueError("the fit's starting vortices render a non-finite image (init or initial_guess)")
    if auto and fit.result == optx.RESULTS.successful:
        # the rule at the fitted core radii: the guess read off the image is good to ~25 %,
        # and a core smaller than guessed needs a finer mesh (at most one more solve, from here)
        need = fit_mesh(img.shape[0], size=size, core_radius=fit.x.core_radius, model=model)
        if need > resolution:
            try:
                check_memory(need, "")
                refined = solve(dataclasses.replace(spec, mesh=int(need)), fit.x)
            except ValueError:  # over the memory budget, or the start refused on the finer mesh
                refined = None  # keep the first solve rather than fail after it
            if refined is not None:
                total += refined.steps
                if refined.last is not None:
                    fit, resolution = refined, need
    # at the solution: the solver's own map and Jacobian there (its linearisation at the accepted point)
    p, result = fit.y, fit.result
    raw, jac = (np.asarray(a, np.float64) for a in fit.last[1])
    r = projected_residual(raw, img, offset=bool(offset)).ravel()  # NumPy
    g, c = gain_offset(raw, img, offset=bool(offset))
    dof = max(r.size - p.size - (2 if offset else 1), 1)
    sigma2 = float(r @ r) / dof
    cov = sigma2 * np.linalg.pinv(jac.T @ jac)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    corr = cov / np.maximum(np.outer(se, se), np.finfo(float).tiny)
    val = _unpack(p, size)
    se4 = se.reshape(-1, 4)
    unc = VortexParams(se4[:, :2] * size, se4[:, 2] * val.core_radius, se4[:, 3] * val.circulation)
    order = np.argsort(val.center[:, 0], kind="stable")
    sort = lambda v: VortexParams(v.center[order], v.core_radius[order], v.circulation[order])
    perm = (4 * order[:, None] + np.arange(4)[None, :]).ravel()
    rms = float(np.sqrt(np.mean(r * r)))
    ok, message = verdict(result, rms / float(np.mean(img)), None, total, "")
    val, unc = sort(val), sort(unc)
    return VortexFit(
        val.center, val.core_radius, val.circulation, unc, corr[np.ix_(perm, perm)], jac[:, perm], start,
        img + r.reshape(img.shape), float(g), float(c), rms, total, ok, message, int(resolution),
    )
