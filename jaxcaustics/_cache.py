"""A persistent compilation cache for the programs that take long to compile.

A fit's solver step compiles for seconds to tens of seconds (the renderer, its hand-written
VJP and the VJP of that VJP in one program); JAX's persistent cache keeps the compiled program
on disk, so a later process with the same shapes loads it instead. :func:`enable_compile_cache`
turns the cache on at first use of a fit (``inverse.fit_heights``) and in the command line's
``fit`` commands; it changes nothing where the user made a choice:

- ``JAXCAUSTICS_NO_CACHE`` set (to anything non-empty): no cache (the test suite sets it);
- ``JAX_COMPILATION_CACHE_DIR`` set, or ``jax_compilation_cache_dir`` already configured: JAX
  uses that cache, this module does not touch it;
- otherwise: ``$XDG_CACHE_HOME/jaxcaustics/xla`` (default ``~/.cache/jaxcaustics/xla``), if it
  can be created and written (else no cache, silently: the cache only saves time).

Programs that compile in less than ``jax_persistent_cache_min_compile_time_secs`` (JAX's default
1 s) are not written; the solver steps are far above it, and the limit is lowered to 1 s where
it was set higher. The cache holds executables for this machine's JAX version and is trusted
like any code the user runs (JAX's own warning: do not share the directory with users you do
not trust).
"""

from __future__ import annotations

import os

MIN_COMPILE_SECONDS = 1.0  # compile times below this are not cached (JAX's default)


def cache_dir() -> str:
    """The directory :func:`enable_compile_cache` uses: ``$XDG_CACHE_HOME/jaxcaustics/xla``."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxcaustics", "xla")


def enable_compile_cache() -> str | None:
    """Turn on JAX's persistent compilation cache for this process (see the module docstring
    for when it does nothing). Safe to call any number of times, before or after other JAX
    work (JAX opens the cache at the next compilation).

    **Returns:** the cache directory in use, or None where there is none (opted out, or not
    writable). With ``JAX_COMPILATION_CACHE_DIR`` or an already configured directory, that
    directory.
    """
    import jax

    if os.environ.get("JAXCAUSTICS_NO_CACHE"):
        return None
    own = os.environ.get("JAX_COMPILATION_CACHE_DIR") or jax.config.jax_compilation_cache_dir
    if own:
        return own
    path = cache_dir()
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    if not os.access(path, os.W_OK | os.X_OK):
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    if jax.config.jax_persistent_cache_min_compile_time_secs > MIN_COMPILE_SECONDS:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    return path
