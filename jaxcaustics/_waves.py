"""Water in motion: the dispersion relation of water waves and Max's (1981) sum of sines.

Units: metres, seconds, radians. A wave ``A sin(kx x + ky y + phase - omega t)`` travels along
its wave vector ``(kx, ky)``; ``omega(k)`` follows the gravity-capillary dispersion relation
(Lamb, *Hydrodynamics*, section 267; e.g. Phillips, *The Dynamics of the Upper Ocean*, eq. 3.2.9)

    omega^2 = (g k + sigma k^3 / rho) tanh(k H),

with ``g = 9.81 m/s^2``, surface tension ``sigma = 0.0728 N/m`` and density ``rho = 998 kg/m^3``
(clean water at 20 degrees C) and water depth ``H`` (``inf``: deep water, ``tanh = 1``).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from . import _budget, _checks
from ._api import raise_refused
from ._maps import render_core
from ._scene import Floor, Sun, Water
from ._surfaces import SineWaves

GRAVITY = 9.81  # m/s^2
SURFACE_TENSION = 0.0728  # N/m, clean water at 20 degrees C
DENSITY = 998.0  # kg/m^3


def _check_water_depth(water_depth) -> float:
    try:
        h = float(water_depth)
    except (TypeError, ValueError):
        raise ValueError(f"water_depth must be a positive number or inf (m), got {water_depth!r}") from None
    if not (h > 0):  # also NaN
        raise ValueError(f"water_depth must be a positive number or inf (m), got {water_depth!r}")
    return h


def dispersion(k, water_depth=math.inf, surface_tension: bool = True):
    """Angular frequency ``omega`` (rad/s) of water waves of wave number ``k`` (rad/m, >= 0).

    ``omega^2 = (g k + sigma k^3 / rho) tanh(k H)`` (see the module docstring), without the
    capillary term when ``surface_tension`` is False. ``water_depth`` ``H`` in metres (a
    static number; ``inf`` for deep water). Works under ``jit``/``grad``/``vmap`` in ``k``; the
    gradient at ``k = 0`` is finite (0 in deep water, where ``d omega / dk`` is infinite, by the
    double-where convention of this package).
    """
    h = _check_water_depth(water_depth)
    kc = _checks.concrete(k)
    if kc is not None and (not np.all(np.isfinite(kc)) or np.any(kc < 0)):
        raise ValueError("k must be finite wave numbers >= 0 (rad/m)")
    k = jnp.asarray(k, jnp.result_type(k, float))
    tension = SURFACE_TENSION / DENSITY if surface_tension else 0.0
    w2 = (GRAVITY * k + tension * k**3) * (1.0 if math.isinf(h) else jnp.tanh(k * h))
    ok = w2 > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, w2, 1.0)), 0.0)


class SineSeries(eqx.Module):
    """Max's (1981) sum of sines, animated by the dispersion relation.

    ``h(x, y, t) = sum_i A_i sin(kx_i x + ky_i y + phase_i - omega_i t)`` with
    ``omega_i = dispersion(|k_i|, water_depth, surface_tension)``; periodic over the square of
    side ``size`` (every wave vector a multiple of ``2 pi / size``, checked).

    **Arguments:** `amplitude` (m), `kx`, `ky` (rad/m), `phase` (rad): 1-D arrays of one length;
    `size` (m) and `resolution` (mesh nodes per side) as for :class:`SineWaves`;
    `water_depth` (m, ``inf`` deep); `surface_tension`; `period` (s, optional): when given,
    every ``omega`` is rounded to the nearest multiple of ``2 pi / period`` (never to 0 for a
    moving wave: at least one step), so the motion loops exactly: ``at(t + period)`` equals
    ``at(t)``.

    ``at(t)`` is the frozen surface at time ``t`` (s): a :class:`SineWaves` that
    :func:`jaxcaustics.render`, :func:`caustic_frames` (and so the fits) accept; ``t`` may be
    traced (``jit``/``vmap`` over times).
    """

    amplitude: jnp.ndarray
    kx: jnp.ndarray
    ky: jnp.ndarray
    phase: jnp.ndarray
    size: float = eqx.field(static=True)
    resolution: int = eqx.field(static=True, default=256)
    water_depth: float = eqx.field(static=True, default=math.inf)
    surface_tension: bool = eqx.field(static=True, default=True)
    period: float | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        _check_water_depth(self.water_depth)
        if self.period is not None and not (float(self.period) > 0 and math.isfinite(float(self.period))):
            raise ValueError(f"period must be a positive finite number of seconds, got {self.period!r}")
        self.at(0.0)  # the wave vectors, shapes and size, checked by SineWaves

    @property
    def omega(self):
        """Angular frequency of each wave (rad/s), quantised when `period` is given."""
        w = dispersion(jnp.hypot(self.kx, self.ky), self.water_depth, self.surface_tension)
        if self.period is None:
            return w
        step = 2 * math.pi / float(self.period)
        n = jnp.round(w / step)
        return jnp.where(w > 0, jnp.maximum(n, 1.0), 0.0) * step

    def at(self, t) -> SineWaves:
        """The surface at time ``t`` (s)."""
        t = jnp.asarray(t, jnp.result_type(self.amplitude, float))
        return SineWaves(self.amplitude, self.kx, self.ky, self.phase - self.omega * t, self.size, self.resolution, True)


def caustic_frames(waves, times, *, depth, resolution, ior=1.333, sun=(0.0, 0.0, -1.0), fresnel=False, absorption=None,
                   oversample: int = 1, batch: int | None = None, memory_budget=None, progress=None):
    """Caustic maps of a moving surface: ``(T, M, M)`` mean irradiance (W/m², E0 = 1) of
    ``waves.at(t)`` on the floor at ``z = -depth`` for each ``t`` in ``times`` (s).

    The frames are rendered in calls of one compiled program (kept across calls and
    processes: JAX's persistent cache) over a batch of times, the batch's frame axis sharded
    over ``jax.devices()`` (a 1-D ``Mesh`` named ``"frames"``, a ``NamedSharding`` and
    ``shard_map``; each device renders its share one frame after the other, see
    :func:`_frames_program`). A frame the model refuses (heights reaching the floor, facets lit
    from behind) raises ``ValueError``, as :func:`jaxcaustics.render`. `batch`: frames per device per call
    (default: as many as fit half the memory budget, at most the frames there are);
    `memory_budget` as in :func:`jaxcaustics.render` (one frame that does not fit: ``ValueError``);
    `progress`: a callable ``progress(done, total)`` called after each call. The last call is
    padded by repeating the last time, so every call has one shape (one compile). Scene
    arguments as for :func:`jaxcaustics.caustic_map`.

    **Several processes** (``jax.distributed.initialize`` before the first computation, so
    ``jax.process_count() > 1`` and ``jax.devices()`` lists every process's devices): every
    process calls ``caustic_frames`` with the same arguments (all of `times`). The mesh spans all
    global devices; each call's times are one global array of which each process provides the
    shards of its own devices (``jax.make_array_from_callback``), each device renders its frames,
    and the call's maps are gathered to every process
    (``jax.experimental.multihost_utils.process_allgather(..., tiled=True)``), so every process
    returns the full ``(T, M, M)`` array, equal to a one-process run, and every process calls
    `progress`. A call renders ``batch * jax.device_count()`` frames; the default `batch` is sized
    from each process's budget for its own devices (``jax.local_device_count()`` frames at a time
    per process), the smallest over the processes, so all run one program. (Write files from
    ``jax.process_index() == 0`` only.) One process is exactly the one-host path above.
    """
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)):
        raise ValueError(f"times must be a non-empty 1-D array of finite seconds, got shape {t.shape}")
    if not callable(getattr(waves, "at", None)):
        raise ValueError(f"waves must have an at(t) method (a SineSeries or an Ocean), got {type(waves).__name__}")
    _checks.integer("oversample", oversample, 1)
    light, water, floor = Sun(sun), Water(ior, fresnel=fresnel, absorption=absorption), Floor(depth, resolution)
    first = jax.eval_shape(lambda: waves.at(t[0]).mesh(oversample))  # shapes and dtype, nothing computed
    dtype = first.h.dtype
    nodes = first.n
    one = _budget.render_bytes(nodes, resolution, jnp.dtype(dtype).itemsize)
    _budget.check(f"rendering one {nodes}^2-mesh frame onto a {resolution}^2 map", one, "resolution or the waves' resolution",
                  memory_budget)
    from jax.experimental import multihost_utils

    devices = jax.devices()  # every process's devices when several processes run
    several = jax.process_count() > 1
    if batch is None:
        room = _budget.budget(memory_budget)[0] // 2
        local = len(jax.local_devices())  # the devices sharing this process's memory (all of them in one process)
        batch = int(max(1, min(-(-t.size // len(devices)), room // (one * local))))
        if several:  # one program everywhere: the smallest batch any process can hold
            batch = int(np.min(multihost_utils.process_allgather(np.asarray(batch, np.int64))))
    batch = _checks.integer("batch", batch, 1)
    per_call = batch * len(devices)
    mesh = Mesh(np.asarray(devices), ("frames",))
    frames = NamedSharding(mesh, PartitionSpec("frames"))
    out = []
    for start in range(0, t.size, per_call):
        chunk = t[start:start + per_call]
        padded = np.concatenate([chunk, np.full(per_call - chunk.size, chunk[-1])])
        if several:  # each process puts the shards of its own devices; the maps gathered to all
            host = np.asarray(padded, dtype)
            ts = jax.make_array_from_callback(host.shape, frames, lambda index, host=host: host[index])
        else:
            ts = jax.device_put(jnp.asarray(padded, dtype), frames)
        maps, refused = _frames_program(waves, light, water, floor, ts, oversample, mesh)
        if several:
            maps, refused = multihost_utils.process_allgather((maps, refused), tiled=True)
        raise_refused(np.max(np.asarray(refused)))
        out.append(np.asarray(maps)[:chunk.size])
        if progress is not None:
            progress(min(start + per_call, t.size), t.size)
    return np.concatenate(out, axis=0)


@eqx.filter_jit
def _frames_program(waves, light, water, floor, ts, oversample, mesh):
    """The maps of ``waves.at(t)`` for the times ``ts`` (sharded over `mesh`'s ``"frames"``
    axis) and each device's ``refused`` flags: one program per scene structure, shapes and
    mesh, kept across calls (and in JAX's persistent cache: the model's checks are flags, no
    host callback). Each device renders its frames one after the other (``lax.map`` inside
    ``shard_map``): under ``vmap`` the renderer's skipped paths (long edges, degenerate
    triangles; ``lax.cond``) would become selects that always run."""

    def frame(tt):
        res = render_core(waves.at(tt), light, water, floor, oversample=oversample, checks=False, memory_budget=1 << 62)
        return res.irradiance, res.refused

    def local(ts):
        maps, refused = jax.lax.map(frame, ts)
        return maps, jnp.max(refused)[None]

    spec = PartitionSpec("frames")
    # check_vma off: the rasteriser's loops start their carries from constants, not per-device values
    return jax.shard_map(local, mesh=mesh, in_specs=spec, out_specs=(spec, spec), check_vma=False)(ts)
