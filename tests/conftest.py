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
