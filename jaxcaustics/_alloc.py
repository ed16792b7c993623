"""Keep freed heap memory for reuse (glibc only): XLA:CPU's temporaries stop page-faulting.

XLA:CPU allocates one temporary buffer per call of a compiled function, with ``malloc``.
glibc serves blocks above its mmap threshold (at most 32 MiB) by a fresh ``mmap`` and unmaps
them on ``free``, so every call touches its whole temporary buffer as new pages: one page
fault per 4 KiB. Blocks allocated by other threads are worse: glibc's per-thread arenas hold
blocks up to 64 MiB and map any larger one afresh. Measured on the 2-core Xeon of the README:
the 256² gradient's 59 MiB buffer took 15,000 faults per call (36 ms, 24 ms without), the
1024² gradient's 0.8 GiB buffer 216,000 (0.61 s, 0.48 s without).

:func:`keep_freed_memory` switches glibc to serve every block from the heap, from one arena
for all threads, and to return free memory to the OS only above 1 GiB, so a buffer freed by
one call is reused by the next. The cost: the process keeps up to that much freed memory, and
threads share one allocator lock (XLA's kernels do not allocate). It applies to threads that
have not allocated yet, so it must run before the first JAX computation: ``import
jaxcaustics`` applies it (a user who writes ``jax.grad(caustic_map)`` gets the fast figure
without knowing about it; measured, the 256² gradient is 3.4-3.8x the forward without it and
about 2x with it). ``JAXCAUSTICS_DEFAULT_MALLOC=1`` in the environment keeps glibc's defaults.
Why on import and not on a first render: by then JAX's worker threads may hold their own
arenas, and the setting would only half apply. What a user may notice: after a large
computation the process's resident memory stays up to 1 GiB higher (freed memory kept for
reuse, as JAX's own GPU allocator keeps device memory), and threads share one malloc arena.
The same can be had without jaxcaustics by setting ``MALLOC_MMAP_MAX_=0``,
``MALLOC_ARENA_MAX=1`` and ``MALLOC_TRIM_THRESHOLD_=1073741824`` in the environment.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_M_ARENA_MAX = -8
_TRIM_BYTES = 1 << 30


def glibc():
    """The process's C library if it is glibc (``ctypes.CDLL``), else None: ``mallopt``'s
    parameter numbers differ elsewhere."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return None
    return libc if hasattr(libc, "gnu_get_libc_version") and hasattr(libc, "mallopt") else None


_applied = None


def keep_freed_memory() -> bool:
    """Tune glibc's ``malloc`` as described in this module's docstring.

    Returns True if applied; False where the C library is not glibc (nothing changes) or
    ``JAXCAUSTICS_DEFAULT_MALLOC`` is set (to measure the default behaviour).
    """
    if os.environ.get("JAXCAUSTICS_DEFAULT_MALLOC"):
        return False
    libc = glibc()
    if libc is None:
        return False
    mallopt = libc.mallopt
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    settings = ((_M_MMAP_MAX, 0), (_M_ARENA_MAX, 1), (_M_TRIM_THRESHOLD, _TRIM_BYTES))
    applied = [mallopt(param, value) for param, value in settings]  # every one, then check
    global _applied
    _applied = all(applied)
    return _applied


def applied() -> bool:
    """True if :func:`keep_freed_memory` has tuned this process (``import jaxcaustics`` does)."""
    return bool(_applied)
