"""The camera's response in ``fit_heights``: a power law ``(gain E)^(1/γ) + offset`` with ``γ``
estimated with the heights (``response="gamma"``, ``jaxcaustics fit --gamma auto``), 8-bit
rounding as noise, the exponent's derivatives, and bad input.

The images are rendered by the fit's own forward model (a 32² map of the 32² heights of the
moderate test case: peaks 3.5 times the mean, RMS contrast 0.39, no folds), so what is left of a
fit's error is the camera model's and the solver's. Every power-law fit here shares one
configuration (32², float32, two levels): one compiled solver step for the module.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from skimage import io

import inverse as inv
from inverse._objective import encode
from inverse._regimes import REGIMES, first_focus_depth, srgb_8bit, srgb_decode, srgb_decode_slope
from inverse._regimes import srgb_encode as srgb
from jaxcaustics.cli import main
from jaxcaustics.internal import random_waves

N = 32


@pytest.fixture(scope="session")
def scene():
    """``(depth, heights, irradiance)``: the moderate case's heights and their map (W/m²)."""
    waves = random_waves(0, max_slope=0.05, kmax=3, resolution=N, dtype=jnp.float64)  # as inverse._regimes.case
    depth = REGIMES["moderate"] * first_focus_depth(waves)
    h = np.array(waves.sample(N), np.float64)
    h -= h.mean()
    s = inv.Scene(1.0, depth, N)
    e = np.asarray(jax.jit(lambda x: s.render(x, checks=False).irradiance)(jnp.asarray(h)), np.float64)  # one program
    return depth, h, e


@pytest.fixture(scope="session")
def srgb_png(scene, tmp_path_factory):
    """An 8-bit grey PNG of the map through the sRGB curve (brightest pixel at 0.9 of full scale)."""
    _, _, e = scene
    path = tmp_path_factory.mktemp("response") / "srgb.png"
    io.imsave(path, srgb_8bit(e, peak=0.9)[::-1], check_contrast=False)  # rows top-down
    return path


@pytest.fixture(scope="session")
def srgb_fit(scene, srgb_png):
    depth, _, _ = scene
    obs = inv.load_observation(srgb_png)  # as encoded (gamma=1)
    return obs, inv.fit_heights(obs.image, size=1.0, depth=depth, response="gamma", quantum=obs.quantum, max_steps=25)


def test_gamma_is_recovered_from_a_power_law_image(scene):
    # Noise-free, from the fit's own model: what limits gamma is the solver's stopping (the
    # Cauchy test, rtol 1e-3 on the unknowns, log gamma among them). Measured: gamma 2.1997
    # (-1.4e-4), heights 0.01 % off, 22 steps.
    # (From the linear image itself, gamma comes out 0.9996, heights 0.04 %, 25 steps: left out
    # here because that fit's trial points need the full render program, a second compile of
    # ~20 s. The default response="linear" keeps gamma = 1 without fitting it:
    # tests/test_inverse.py::test_recovery_per_regime.)
    depth, h, e = scene
    r = inv.fit_heights((0.9 * e / e.max()) ** (1 / 2.2), size=1.0, depth=depth, response="gamma", max_steps=25)
    print("power law: gamma", r.gamma, "heights", inv.relative_rmse(r.heights, h), r.steps, r.message)
    assert r.converged, r.message
    assert r.gamma == pytest.approx(2.2, rel=5e-3)
    assert inv.relative_rmse(r.heights, h) < 5e-3
    # the result's model of the image: gain E, encoded; its gain is the (gain E)^(1/gamma) one
    np.testing.assert_allclose(r.rendered, (0.9 * e / e.max()) ** (1 / 2.2), rtol=0, atol=2e-3)
    assert r.gain == pytest.approx(0.9 / e.max(), rel=2e-2)


def test_an_srgb_8bit_photo_fits_without_knowing_gamma(scene, srgb_fit):
    # sRGB is 1.055 L^(1/2.4) - 0.055, not a power law: without an offset the closest power law
    # over this image's L (0.12-0.9 of full scale) has gamma 2.19 (a 1-D least-squares fit, RMS
    # mismatch 0.17 % of the mean), and the heights absorb part of the mismatch. Measured: gamma
    # 2.143, heights 2.2 % off (float, unrounded: 2.168, 1.2 %), misfit 0.10 % within the 8-bit
    # rounding noise 0.21 %. Bounds: gamma between 2.0 and sRGB's own 2.4; heights within 5 %
    # (the model's mismatch, ~0.8 of the rounding noise, is what leaves the 2.2 %).
    depth, h, _ = scene
    obs, r = srgb_fit
    print("sRGB: gamma", r.gamma, "heights", inv.relative_rmse(r.heights, h), "misfit", r.misfit, "noise", r.noise, r.steps)
    expect = 1 / 255 / np.mean(np.round(255 * srgb(0.9 * scene[2] / scene[2].max())) / 255)
    assert obs.quantum == pytest.approx(expect, rel=1e-9)
    assert r.noise == pytest.approx(obs.quantum / np.sqrt(12), rel=1e-9)  # 8-bit rounding: the noise level
    assert r.converged, r.message
    assert 2.0 < r.gamma < 2.4, r.gamma
    assert inv.relative_rmse(r.heights, h) < 0.05
    assert r.height_std is not None and np.all(np.isfinite(r.height_std))


def test_an_srgb_photo_decoded_with_its_curve_fits_linearly(scene, srgb_png):
    # load_observation(gamma="srgb") undoes the sRGB curve exactly (its linear toe included), so
    # the linear fit sees the irradiance up to the 8-bit rounding, whose step in linear units is
    # the curve's slope times 1/255. Measured: heights 0.51 % off (the response="gamma" fit of the
    # same file: 2.2 %), misfit 0.17 % within the rounding noise, 0.46 % in linear units.
    depth, h, e = scene
    obs = inv.load_observation(srgb_png, gamma="srgb")
    v = np.round(255 * srgb(0.9 * e / e.max())) / 255
    lin = srgb_decode(v)
    np.testing.assert_allclose(obs.image, lin / lin.mean(), rtol=1e-12)
    assert obs.quantum == pytest.approx(np.sqrt(np.mean(srgb_decode_slope(v) ** 2)) / 255 / lin.mean(), rel=1e-9)
    r = inv.fit_heights(obs.image, size=1.0, depth=depth, quantum=obs.quantum, max_steps=25)
    err = inv.relative_rmse(r.heights, h)
    print("sRGB decoded: heights", err, "misfit", r.misfit, "noise", r.noise, r.steps, r.message)
    assert r.converged, r.message
    assert err < 0.015
    with pytest.raises(ValueError, match="gamma must be a positive number or 'srgb'"):
        inv.load_observation(srgb_png, gamma="rec709")


def test_objective_gradient_in_gamma_matches_finite_differences(scene):
    # the loss of a power-law problem (blur before the response, a level's blur after it, a
    # mask, an offset) in the unknowns (heights over gamma, log gamma), float64
    depth, h, e = scene
    rng = np.random.default_rng(0)
    mask = np.ones((N, N))
    mask[:4, :6] = 0.0
    camera = inv.Camera(jnp.asarray(inv.blur_matrix(N, 0.6)), jnp.asarray(mask), jnp.asarray(True), None,
                        jnp.asarray(inv.blur_matrix(N, 1.1)), free_gamma=True)
    observed = (0.9 * e / e.max()) ** (1 / 2.2) + 0.01 * rng.standard_normal((N, N))
    param = inv.PoissonGrid(N, jnp.asarray((1.0 / N) ** 2 / (depth * (1 - 1 / 1.333))))
    problem = inv.Problem(jnp.asarray(observed / observed.mean()), inv.Scene(1.0, depth, N), param, camera,
                          inv.Prior(jnp.asarray(1e-4), jnp.asarray(np.full((N, N), 3.0))))
    y = problem.to_params((0.9 * h, np.log(1.7)))
    assert np.allclose(np.asarray(problem.heights(y)), 0.9 * h)

    def loss_in_gamma(log_gamma):
        return inv.loss((y[0], log_gamma), problem)

    f = jax.jit(jax.value_and_grad(loss_in_gamma))  # one program for the loss and its gradient
    g = float(f(jnp.asarray(y[1]))[1])
    eps = 1e-5
    fd = (float(f(y[1] + eps)[0]) - float(f(y[1] - eps)[0])) / (2 * eps)
    assert g == pytest.approx(fd, rel=1e-6), (g, fd)
    assert abs(g) > 1e-3  # gamma matters to this loss


def test_encode_is_finite_at_zero_under_jit_and_grad():
    # shadows: E = 0 gives 0, and the gradient in E and gamma stays finite (double where)
    e = jnp.array([0.0, 0.25, 1.0, 2.0])

    def total(e, gamma):
        return jnp.sum(encode(e, gamma))

    ge, gg = jax.jit(jax.grad(total, argnums=(0, 1)))(e, jnp.asarray(2.2))
    assert np.all(np.isfinite(np.asarray(ge))) and np.isfinite(float(gg))
    np.testing.assert_allclose(np.asarray(encode(e, 2.2)), np.asarray(e) ** (1 / 2.2), rtol=1e-12)
    x = np.asarray(e)[1:]
    np.testing.assert_allclose(np.asarray(ge)[1:], x ** (1 / 2.2 - 1) / 2.2, rtol=1e-12)
    assert float(gg) == pytest.approx(float(np.sum(-(x ** (1 / 2.2)) * np.log(x) / 2.2**2)), rel=1e-12)
    assert float(ge[0]) == 0.0


@pytest.mark.parametrize("kwargs, match", [
    ({"response": "log"}, "response"),
    ({"response": None}, "response"),
    ({"gamma": 2.2}, "gamma"),  # a gamma with the linear response
    ({"response": "gamma", "gamma": -1.0}, "gamma"),
    ({"response": "gamma", "gamma": float("nan")}, "gamma"),
    ({"response": "gamma", "gamma": 50.0}, "gamma"),
    ({"response": "gamma", "gamma": "auto"}, "gamma"),
    ({"quantum": -1.0}, "quantum"),
])
def test_bad_response_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        inv.fit_heights(np.ones((16, 16)), size=1.0, depth=0.5, **kwargs)


def test_cli_gamma_auto_fits_the_encoded_photo(scene, srgb_png, srgb_fit, tmp_path, monkeypatch, capsys):
    # --gamma auto: the photo as encoded (not linearised), response="gamma", its 8-bit step; the
    # fit itself is the library's (srgb_fit), passed through
    depth, _, _ = scene
    obs, r = srgb_fit
    seen = {}

    def fit(image, **kw):
        seen.update(kw, image=image)
        return r

    monkeypatch.setattr(inv, "fit_heights", fit)
    out = tmp_path / "h.npy"
    rc = main(["fit", str(srgb_png), "--size", "1", "--depth", str(depth), "--gamma", "auto", "-o", str(out)])
    lines = capsys.readouterr().out.splitlines()
    assert rc == 0, lines
    assert seen["response"] == "gamma" and seen["quantum"] == obs.quantum
    np.testing.assert_array_equal(seen["image"], obs.image)
    assert f"gamma {r.gamma:.3f} (fitted)" in lines[1]
    np.testing.assert_array_equal(np.load(out), r.heights)


def test_cli_gamma_srgb_decodes_the_photo(scene, srgb_png, tmp_path, monkeypatch, capsys):
    depth, h, _ = scene
    seen = {}

    def fit(image, **kw):
        seen.update(kw, image=image)
        return inv.FitResult(h, image, [], 0.0, True, "converged", None, 1.0, 0.0, 0.0, 0.0, 1)

    monkeypatch.setattr(inv, "fit_heights", fit)
    out = tmp_path / "h.npy"
    rc = main(["fit", str(srgb_png), "--size", "1", "--depth", str(depth), "--gamma", "sRGB", "-o", str(out)])
    assert rc == 0, capsys.readouterr()
    obs = inv.load_observation(srgb_png, gamma="srgb")
    assert seen["response"] == "linear" and seen["quantum"] == obs.quantum
    np.testing.assert_array_equal(seen["image"], obs.image)


@pytest.mark.parametrize("value", ["abc", "-2", "0", "inf"])
def test_cli_bad_gamma_exits_2_with_one_line(srgb_png, tmp_path, capsys, value):
    out = tmp_path / "h.npy"
    assert main(["fit", str(srgb_png), "--size", "1", "--depth", "0.5", "--gamma", value, "-o", str(out)]) == 2
    cap = capsys.readouterr()
    assert cap.err.startswith("jaxcaustics: error: --gamma") and cap.err.count("\n") == 1 and "Traceback" not in cap.err
    assert cap.out == "" and not out.exists()
