import os

# Compiling dominates the suite's time (each test module compiles its own programs): the tests
# compile at LLVM -O0 unless XLA_FLAGS sets a level (set before JAX starts; subprocesses inherit
# it). The same XLA programs, so the same results; measured on the TIR gradient tests (one
# forward+gradient compile each): 77 -> 60 s. The command line compiles its one-shot programs
# the same way (jaxcaustics/cli.py, ONE_SHOT).
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()

# One persistent compile cache for the whole run, in a temporary folder: the two xdist workers
# and the command-line subprocesses the tests start compile many of the same programs (same
# scenes, same sizes), and a cached program loads in milliseconds. Set here, in the controller
# process (this file is loaded before the workers start, and they inherit the environment),
# and removed when the run ends. The library's own cache in ~/.cache stays off
# (JAXCAUSTICS_NO_CACHE): tests must not write there. A run given JAX_COMPILATION_CACHE_DIR
# uses that folder instead.
_OWN_CACHE = None
if not os.environ.get("JAX_COMPILATION_CACHE_DIR"):
    import tempfile

    _OWN_CACHE = tempfile.mkdtemp(prefix="jaxcaustics-tests-xla-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _OWN_CACHE
    # programs compiling in under 0.3 s are not worth a file
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.3")
os.environ["JAXCAUSTICS_NO_CACHE"] = "1"

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture
def getkey():
    keys = iter(jax.random.split(jax.random.PRNGKey(0), 1000))
    return lambda: next(keys)


# The fits and the envelope figures compile large programs: the fast development subset
# (`python -m pytest -q -m "not slow"`) leaves these modules out; CI runs everything.
_SLOW_MODULES = {"test_inverse.py", "test_inverse_photo.py", "test_vortex.py", "test_envelope.py", "test_readme_figures.py"}


# The longest modules first: `--dist loadfile` hands whole modules to the two workers in
# collection order, so a long module collected last (alphabetically: test_vortex, test_video,
# test_uncertainty) kept one worker busy minutes after the other had finished. Heaviest first,
# the rest in their usual order, each module's tests in theirs.
_LONGEST_FIRST = ("test_vortex.py", "test_inverse.py", "test_shadows.py", "test_shadows_under.py", "test_gradients.py",
                  "test_video.py", "test_tir.py", "test_uncertainty.py", "test_reflection.py", "test_layers.py",
                  "test_pool.py", "test_budget.py", "test_raster_long.py", "test_forward.py", "test_tiles.py",
                  "test_response.py", "test_strong.py", "test_traced_checks.py", "test_robustness.py")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in _SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
    rank = {name: k for k, name in enumerate(_LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each module's order kept


# Every compiled XLA:CPU program keeps ~6 memory mappings for its code and data until it is
# dropped, and the whole suite compiles ~11,000 programs in one process: left alone, the
# mappings reach the kernel's limit (vm.max_map_count, 65,530 by default), the next mmap fails
# and XLA's compiler crashes with a segmentation fault (seen in CI, 92 % into the run). So once
# the mappings pass half the limit, drop JAX's compiled programs (later tests recompile what
# they use).
def _map_counts():
    try:
        with open("/proc/self/maps") as f:
            used = sum(1 for _ in f)
        with open("/proc/sys/vm/max_map_count") as f:
            return used, int(f.read())
    except (OSError, ValueError):  # not Linux
        return 0, 1


@pytest.fixture(autouse=True)
def _bounded_code_mappings():
    yield
    used, limit = _map_counts()
    if used > limit // 2:
        jax.clear_caches()


def pytest_unconfigure(config):
    if _OWN_CACHE is not None and not hasattr(config, "workerinput"):  # the process that made it
        import shutil

        shutil.rmtree(_OWN_CACHE, ignore_errors=True)
