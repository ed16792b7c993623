"""Large surfaces in tiles: each tile's beams land in one shared map (a ``psum`` of partial maps).

The caustic map is a sum over the mesh's triangles, so a periodic mesh cut into ``k x k``
blocks of cells renders block by block: each block (a *tile*, ``(t + 1)^2`` nodes with the
nodes its last cells share with the next block) is rendered as a bounded patch onto the
periodic floor, and the partial maps add up to the map of the whole mesh (to rounding: every
edge keeps its exact geometry; the two triangles beside a tile's boundary edge are counted in
their own tiles). The tiles are spread over ``jax.devices()`` with ``jax.shard_map`` (each
device renders its tiles one after the other with ``lax.map``), and one ``psum`` sums the maps.

Memory: the rasteriser's working set (~1 kB per mesh node forward and backward,
:mod:`jaxcaustics._budget`) is what limits one device; a tile needs ``1 / k^2`` of it. The
mesh sample itself (heights and two slopes, 3 numbers per node) and the map are whole on every
device.
"""

from __future__ import annotations


import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from . import _budget, _checks
from ._api import raise_refused
from ._maps import BACKLIT, BELOW_FLOOR, RenderResult, render_core
from ._scene import Sun, Water
from ._bases import AbstractSurface
from ._surfaces import MeshSample


class _Tile(AbstractSurface):
    """A surface whose mesh is a given tile (:class:`MeshSample` with ``tile=True``)."""

    sample: MeshSample

    @property
    def resolution(self) -> int:
        return self.sample.n

    def mesh(self, oversample: int = 1) -> MeshSample:
        return self.sample


def tile_blocks(mesh: MeshSample, tiles: int):
    """``(h, hx, hy, origins)``: the ``tiles^2`` blocks of ``(t + 1)^2`` nodes (``t = n / tiles``)
    of a periodic mesh, stacked along a first axis (row-major over the blocks), and their first
    nodes ``(row, col)`` in the mesh, ``(tiles^2, 2)`` int32."""
    n = mesh.n
    t = n // tiles
    idx = (np.arange(tiles)[:, None] * t + np.arange(t + 1)[None, :]) % n  # (tiles, t + 1)
    rows = idx[:, None, :, None]
    cols = idx[None, :, None, :]

    def blocks(a):
        return a[rows, cols].reshape(tiles * tiles, t + 1, t + 1)

    origins = np.stack(np.meshgrid(np.arange(tiles) * t, np.arange(tiles) * t, indexing="ij"), -1).reshape(-1, 2)
    return blocks(mesh.h), blocks(mesh.hx), blocks(mesh.hy), jnp.asarray(origins, jnp.int32)


def render_tiled(surface, light=None, water=None, floor=None, *, tiles: int = 2, oversample: int = 1, devices=None,
                 memory_budget=None) -> RenderResult:
    """The caustic map of a periodic ``surface`` rendered in ``tiles x tiles`` tiles spread over
    `devices` (default ``jax.devices()``), their partial maps summed with ``psum``: equal to
    :func:`jaxcaustics.render` (to rounding), with ``1 / tiles^2`` of the rasteriser's memory
    per tile (see the module docstring). `tiles` must divide the mesh's nodes per side
    (``surface.resolution * oversample``); other arguments as for :func:`jaxcaustics.render`.
    Works under ``jit``/``grad`` (a refused scene: ``EquinoxRuntimeError`` inside a trace,
    ``ValueError`` on values, as :func:`jaxcaustics.render`).

    **Returns:** a :class:`RenderResult` (``irradiance``, ``incident``, ``escaped``; no
    ``refused`` flags: they are raised).
    """
    light = Sun() if light is None else light
    water = Water() if water is None else water
    if floor is None:
        raise ValueError("floor is required: Floor(depth=..., resolution=...)")
    tiles = _checks.integer("tiles", tiles, 1)
    _checks.integer("oversample", oversample, 1)
    devices = list(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must hold at least one device")
    mesh = surface.mesh(oversample)
    if not mesh.periodic:
        raise ValueError("render_tiled: the surface must be periodic (a bounded patch is rendered whole by render())")
    n, m = mesh.n, floor.resolution
    if n % tiles:
        raise ValueError(f"tiles ({tiles}) must divide the mesh's {n} nodes per side (surface resolution x oversample)")
    t = n // tiles
    item = max(jnp.dtype(mesh.h.dtype).itemsize, 4)
    per_device = _budget.render_bytes(t + 1, m, item) + 3 * n * n * item
    _budget.check(f"rendering {tiles}x{tiles} tiles of {t + 1}^2 nodes onto a {m}^2 map", per_device,
                  "tiles (more tiles need less memory each), resolution or oversample", memory_budget)
    h, hx, hy, origins = tile_blocks(mesh, tiles)
    count = tiles * tiles
    pad = -count % len(devices)  # repeats of tile 0 with no weight, so every device has as many tiles
    active = jnp.concatenate([jnp.ones(count, h.dtype), jnp.zeros(pad, h.dtype)])
    if pad:
        h, hx, hy, origins = (jnp.concatenate([a, jnp.repeat(a[:1], pad, 0)]) for a in (h, hx, hy, origins))
    grid = Mesh(np.asarray(devices), ("tiles",))
    img, inc, esc, refused = _tiles_program(light, water, floor, h, hx, hy, origins, active, mesh.size, mesh.divisions, grid)
    if isinstance(refused, jax.core.Tracer):
        zero = eqx.branched_error_if(jnp.zeros((), img.dtype), refused != 0, jnp.where(refused >= 2, 0, 1), (BELOW_FLOOR, BACKLIT))
        img = img + zero
    else:
        raise_refused(refused)
    return RenderResult(img, inc, esc, None, None)


@eqx.filter_jit
def _tiles_program(light, water, floor, h, hx, hy, origins, active, size, divisions, grid):
    """The summed map, incident and escaped flux and the largest ``refused`` flags of the tiles
    (stacked along the first axis of ``h, hx, hy, origins, active``, sharded over `grid`'s
    ``"tiles"`` axis): one program per scene structure, shapes and device mesh."""

    def one(args):
        bh, bx, by, org, w = args
        sample = MeshSample(bh, bx, by, size, divisions, False, org, True)
        res = render_core(_Tile(sample), light, water, floor, checks=False, memory_budget=1 << 62)  # checked per device
        return w * res.irradiance, w * res.incident, w * res.escaped, jnp.where(w > 0, res.refused, 0)

    def shard(bh, bx, by, org, w):
        img, inc, esc, ref = jax.lax.map(one, (bh, bx, by, org, w))
        total = jax.lax.psum((jnp.sum(img, 0), jnp.sum(inc), jnp.sum(esc)), "tiles")
        return (*total, jax.lax.pmax(jnp.max(ref), "tiles"))

    spec = PartitionSpec("tiles")
    # check_vma off: the rasteriser's loops start their carries from constants, not per-device values
    run = jax.shard_map(shard, mesh=grid, in_specs=(spec,) * 5, out_specs=PartitionSpec(), check_vma=False)
    return run(h, hx, hy, origins, active)
