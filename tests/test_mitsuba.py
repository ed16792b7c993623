"""The optional Mitsuba 3 reference (``jaxcaustics._mitsuba``), run only where Mitsuba is
installed (``pip install '.[mitsuba]'``): its flat-water level and its agreement with the beam
tracer on the default scene, at the accuracy its Poisson noise allows."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics._mitsuba import available, mitsuba_map
from jaxcaustics._scenes import default_waves

pytestmark = pytest.mark.skipif(available() is None, reason="Mitsuba 3 is not installed")


def _flat():
    z = jnp.zeros(1)
    return jc.SineWaves(z, z, z, z, size=1.0)


def test_flat_water_level_and_noise():
    e, info = mitsuba_map(_flat(), depth=1.0, resolution=32, spp=64, nodes=32)
    assert info["photons"] == 64 * 32**2
    # Poisson: per-pixel relative std 1/sqrt(photons per pixel at E = 1); 1024 pixels
    ppp = info["photons_per_pixel_at_E1"]
    assert abs(e.mean() - 1.0) < 4 / np.sqrt(ppp * e.size)
    assert 0.9 < e.std() * np.sqrt(ppp) < 1.1


def test_default_scene_agrees_with_beams_within_noise():
    m, spp = 64, 64
    e, info = mitsuba_map(default_waves(256), depth=1.0, resolution=m, spp=spp, nodes=256)
    ref = np.asarray(jc.render(default_waves(512, jnp.float64), floor=jc.Floor(1.0, m)).irradiance)
    # The beam map is converged far below the photon noise, so the normalised residual is
    # chi-squared with m^2 = 4096 degrees of freedom (std of the mean 0.02): variance
    # E / (photons per pixel at E = 1).
    chi2 = np.mean((e - ref) ** 2 / (ref / info["photons_per_pixel_at_E1"]))
    assert 0.92 < chi2 < 1.1, chi2
    assert abs(np.corrcoef(e[::-1].ravel(), ref.ravel())[0, 1]) < 0.5  # orientation: not flipped
