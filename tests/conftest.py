import os

import jax
import pytest

# the CLI keeps a persistent compile cache in ~/.cache; tests must not write there
os.environ["JAXCAUSTICS_NO_CACHE"] = "1"

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture
def getkey():
    keys = iter(jax.random.split(jax.random.PRNGKey(0), 1000))
    return lambda: next(keys)


# The fits and the envelope figures compile large programs: the fast development subset
# (`python -m pytest -q -m "not slow"`) leaves these modules out; CI runs everything.
_SLOW_MODULES = {"test_inverse.py", "test_inverse_photo.py", "test_vortex.py", "test_envelope.py", "test_readme_figures.py"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in _SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
