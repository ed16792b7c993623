"""A memory budget: every entry point knows its peak memory from its sizes before it allocates.

The budget is, in order: the ``memory_budget`` argument of the call (bytes, or a string such
as ``"8G"``, ``"512M"``), the environment variable ``JAXCAUSTICS_MEMORY_BUDGET`` (same forms),
or half of the memory available now (``MemAvailable`` in ``/proc/meminfo``; the physical
memory where that file does not exist). A call whose estimate exceeds it raises a
``ValueError`` that names the size argument to reduce, before anything is allocated.

The estimate of a render (:func:`render_bytes`) covers the forward pass *and* its gradient
(the larger of the two, so a ``jax.grad`` of it fits too). Its constants were fitted to
XLA's own buffer sizes (``jax.jit(f).lower(...).compile().memory_analysis()``: arguments +
outputs + temporaries) of the forward and of the gradient of a scalar loss, float32 and
float64, periodic and bounded, mesh and map sizes 64-512 (``tests/test_budget.py`` checks the
estimate is an upper bound within a factor 2.5 of XLA's figure on a few sizes).
"""

from __future__ import annotations

import os
import re

ENV = "JAXCAUSTICS_MEMORY_BUDGET"

# bytes per mesh node and per map pixel, per byte of the float type (fitted, see module doc),
# and a fixed part (the long-edge chunks and small buffers)
PER_NODE = 240.0  # fitted: ~210 (the 256^2 gradient: 65.7 MiB)
PER_PIXEL = 60.0  # fitted: ~53
FIXED = 1 << 20
PER_LAYER_NODE = 16.0  # per flat interface (jaxcaustics._layers); fitted: 12.3-12.6 (the 128^2 gradient, 2 layers)

_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def parse_bytes(value, name: str = "memory_budget") -> int:
    """Bytes from an int/float or a string like ``"8G"``, ``"512 MiB"``, ``"2e9"``."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number of bytes or a size like '8G', got {value!r}")
    if isinstance(value, (int, float)):
        v = float(value)
    else:
        mt = re.fullmatch(r"\s*([0-9.eE+]+)\s*([kKmMgGtT]?)(i?[bB])?\s*", str(value))
        try:
            v = float(mt.group(1)) * _UNITS[mt.group(2).upper()] if mt else float("nan")
        except ValueError:
            v = float("nan")
    if not (v > 0 and v < float("inf")):
        raise ValueError(f"{name} must be a positive number of bytes or a size like '8G', got {value!r}")
    return int(v)


def available_bytes() -> int:
    """Memory available to this process now (bytes)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def budget(memory_budget=None) -> tuple[int, str]:
    """``(bytes, where it came from)`` of the budget in force."""
    if memory_budget is not None:
        return parse_bytes(memory_budget), "memory_budget"
    env = os.environ.get(ENV)
    if env:
        return parse_bytes(env, ENV), ENV
    return available_bytes() // 2, "half of the available memory"


def render_bytes(nodes: int, pixels: int, itemsize: int) -> int:
    """Peak bytes of a render (forward and gradient) with an ``nodes x nodes`` specular mesh
    and a ``pixels x pixels`` map in a float type of ``itemsize`` bytes."""
    return int(itemsize * (PER_NODE * nodes * nodes + PER_PIXEL * pixels * pixels) + FIXED)


def layer_bytes(nodes: int, layers: int, itemsize: int) -> int:
    """Extra peak bytes of a render's flat interfaces (:mod:`jaxcaustics._layers`): per layer
    and mesh node, ``PER_LAYER_NODE`` values of the float type (forward and gradient)."""
    return int(itemsize * PER_LAYER_NODE * layers * nodes * nodes)


def _gib(b: float) -> str:
    return f"{b / 2**30:.2f} GiB" if b >= 2**28 else f"{b / 2**20:.0f} MiB"


def check(what: str, need: int, argument: str, memory_budget=None) -> None:
    """Raise ``ValueError`` if ``need`` bytes exceed the budget; ``argument`` names the size to reduce."""
    limit, source = budget(memory_budget)
    if need > limit:
        raise ValueError(
            f"{what} would need about {_gib(need)}, more than the memory budget of {_gib(limit)} "
            f"({source}); reduce {argument}, or raise the budget with memory_budget= or {ENV}"
        )
