"""keep_freed_memory: a freed large block is reused instead of page-faulted afresh."""

import subprocess
import sys
import textwrap

import pytest

# Allocates, touches and frees a 64 MiB block twice; prints the minor page faults of the
# second touch. Run in a child process: the tuning is process-wide.
_CHILD = textwrap.dedent(
    """
    import ctypes, ctypes.util, resource, sys
    import jaxcaustics
    applied = jaxcaustics.keep_freed_memory() if sys.argv[1] == "tuned" else False
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    libc.malloc.restype = ctypes.c_void_p
    libc.free.argtypes = (ctypes.c_void_p,)
    n = 64 << 20
    faults = []
    for _ in range(2):
        p = libc.malloc(n)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        ctypes.memset(p, 1, n)
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
        libc.free(p)
    print(applied, faults[1])
    """
)


def _second_touch_faults(mode, env=None):
    out = subprocess.run([sys.executable, "-c", _CHILD, mode], capture_output=True, text=True, check=True, env=env)
    applied, faults = out.stdout.split()
    return applied == "True", int(faults)


def _is_glibc():
    import ctypes
    import ctypes.util

    try:
        return hasattr(ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6"), "gnu_get_libc_version")
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux") or not _is_glibc(), reason="glibc only")
def test_freed_block_is_reused_without_page_faults():
    pages = (64 << 20) // 4096
    applied, tuned = _second_touch_faults("tuned")
    assert applied
    _, default = _second_touch_faults("default")
    assert default > pages // 2  # glibc maps the block afresh: every page faults again
    assert tuned < pages // 50  # the heap block is reused


def test_opt_out_changes_nothing():
    import os

    env = dict(os.environ, JAXCAUSTICS_DEFAULT_MALLOC="1")
    applied, _ = _second_touch_faults("tuned", env=env)
    assert not applied
