"""keep_freed_memory: a freed large block is reused instead of page-faulted afresh."""

import subprocess
import sys
import textwrap

import pytest

from jaxcaustics._alloc import glibc

# Allocates, touches and frees a block twice, in the main thread (64 MiB) and in a new thread
# (96 MiB: more than a thread arena holds); prints the minor page faults of each second touch.
# Run in a child process: the tuning is process-wide.
_CHILD = textwrap.dedent(
    """
    import ctypes, ctypes.util, resource, sys, threading
    import jaxcaustics  # applies the tuning on import, unless JAXCAUSTICS_DEFAULT_MALLOC is set
    applied = jaxcaustics._alloc.applied()
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    libc.malloc.restype = ctypes.c_void_p
    libc.free.argtypes = (ctypes.c_void_p,)

    def second_touch(n, out):
        faults = []
        for _ in range(2):
            p = libc.malloc(n)
            before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
            ctypes.memset(p, 1, n)
            faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
            libc.free(p)
        out.append(faults[1])

    out = []
    second_touch(64 << 20, out)
    t = threading.Thread(target=second_touch, args=(96 << 20, out))
    t.start()
    t.join()
    print(applied, *out)
    """
)


def _second_touch_faults(mode, env=None):
    import os

    env = dict(os.environ if env is None else env)
    if mode == "default":
        env["JAXCAUSTICS_DEFAULT_MALLOC"] = "1"
    out = subprocess.run([sys.executable, "-c", _CHILD, mode], capture_output=True, text=True, check=True, env=env)
    applied, main, thread = out.stdout.split()
    return applied == "True", int(main), int(thread)


@pytest.mark.skipif(not sys.platform.startswith("linux") or glibc() is None, reason="glibc only")
def test_freed_block_is_reused_without_page_faults():
    # "tuned": a plain `import jaxcaustics` (the tuning is on by default)
    pages = (64 << 20) // 4096
    applied, tuned, tuned_thread = _second_touch_faults("tuned")
    assert applied
    default_applied, default, default_thread = _second_touch_faults("default")
    assert not default_applied
    # glibc maps the blocks afresh: every page faults again
    assert default > pages // 2 and default_thread > pages // 2
    assert tuned < pages // 50 and tuned_thread < pages // 50  # the heap blocks are reused


def test_opt_out_changes_nothing():
    import os

    env = dict(os.environ, JAXCAUSTICS_DEFAULT_MALLOC="1")
    applied, *_ = _second_touch_faults("tuned", env=env)
    assert not applied
