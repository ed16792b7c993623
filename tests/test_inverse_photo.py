"""inverse: observations from files (grey/RGB/RGBA, 8/16-bit, float), metrics, and the `fit` CLI."""

import numpy as np
import pytest
from skimage import io

import inverse as inv
from inverse._regimes import case
from jaxcaustics.cli import main


@pytest.fixture(scope="module")
def observed():
    _, depth, img, h = case("moderate", 0, n=32, mesh=256, kmax=3)
    return depth, img, h


def _pattern(n=48):
    t = np.arange(n) / n
    return 0.2 + 0.6 * (0.5 + 0.5 * np.sin(2 * np.pi * 2 * t)[None, :] * np.cos(2 * np.pi * 3 * t)[:, None])


@pytest.mark.parametrize("kind", ["grey8", "grey16", "rgb8", "rgba8", "float32"])
def test_load_observation_formats(tmp_path, kind):
    p = _pattern()
    if kind == "grey8":
        data, path = np.round(p * 255).astype(np.uint8), tmp_path / "a.png"
    elif kind == "grey16":
        data, path = np.round(p * 65535).astype(np.uint16), tmp_path / "a.png"
    elif kind == "rgb8":
        data, path = np.repeat(np.round(p * 255).astype(np.uint8)[..., None], 3, axis=2), tmp_path / "a.png"
    elif kind == "rgba8":
        g = np.round(p * 255).astype(np.uint8)
        alpha = np.full_like(g, 255)
        alpha[:4] = 0
        data, path = np.dstack([g, g, g, alpha]), tmp_path / "a.png"
    else:
        data, path = p.astype(np.float32), tmp_path / "a.tif"
    io.imsave(path, data, check_contrast=False)
    obs = inv.load_observation(path)
    expect = p[::-1]  # picture rows run top-down; DESIGN rows run along +y
    tol = {"grey8": 3e-3, "rgb8": 3e-3, "rgba8": 3e-3}.get(kind, 1e-4)
    assert obs.image.shape == (48, 48)
    if kind == "rgba8":
        assert obs.mask is not None and obs.mask[-4:].max() == 0 and obs.mask[:-4].min() == 1
        w = obs.mask
        assert np.allclose(obs.image, expect / ((expect * w).sum() / w.sum()), atol=tol * 3)
    else:
        assert obs.mask is None
        assert np.allclose(obs.image, expect / expect.mean(), atol=tol * 3)


def test_load_observation_crop_resize_gamma_denoise(tmp_path):
    p = _pattern(64)
    np.save(tmp_path / "p.npy", p)
    obs = inv.load_observation(tmp_path / "p.npy", resolution=32)
    box = p.reshape(32, 2, 32, 2).mean(axis=(1, 3))
    assert np.allclose(obs.image, box / box.mean(), atol=1e-12)
    enc = tmp_path / "g.npy"
    np.save(enc, p ** (1 / 2.2))
    assert np.allclose(inv.load_observation(enc, gamma=2.2).image, p / p.mean(), atol=1e-12)
    crop = inv.load_observation(tmp_path / "p.npy", crop=(8, 4, 32))
    assert np.allclose(crop.image, p[8:40, 4:36] / p[8:40, 4:36].mean(), atol=1e-12)
    noisy = p + 0.05 * np.random.default_rng(0).standard_normal(p.shape)
    np.save(tmp_path / "n.npy", noisy)
    for method in ("tv", "nl-means"):
        den = inv.load_observation(tmp_path / "n.npy", denoise=method).image
        assert np.linalg.norm(den - p / p.mean()) < 0.8 * np.linalg.norm(noisy / noisy.mean() - p / p.mean()), method
    with pytest.raises(ValueError, match="crop"):
        inv.load_observation(tmp_path / "p.npy", crop=(40, 40, 32))
    with pytest.raises(ValueError, match="denoise"):
        inv.load_observation(tmp_path / "p.npy", denoise="median")


def test_image_metrics_and_relative_rmse():
    p = _pattern(64)
    m = inv.image_metrics(p, p)
    assert m["ssim"] == pytest.approx(1.0) and m["psnr"] == np.inf and m["rel_rmse"] == 0.0
    noisy = p + 0.01 * np.random.default_rng(0).standard_normal(p.shape)
    m = inv.image_metrics(p, noisy)
    assert 30 < m["psnr"] < 45 and m["ssim"] < 1 and m["rel_rmse"] == pytest.approx(0.01 / np.sqrt(np.mean(p**2)), rel=0.05)
    assert inv.relative_rmse(2 * p + 3.0, 2 * p) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="same shape"):
        inv.relative_rmse(p, p[:10])


def _fit_cli(tmp_path, observed, capsys, *extra):
    depth, img, h = observed
    np.save(tmp_path / "obs.npy", img)
    out = tmp_path / "h.npy"
    argv = ["fit", str(tmp_path / "obs.npy"), "--size", "1", "--depth", str(depth), "--noise", "0.003", "-o", str(out), *extra]
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out.splitlines(), cap.err, out


def test_cli_fit_writes_heights_and_report(tmp_path, observed, capsys):
    # Measured: "converged: relative misfit 0.0025 <= 0.0060 after 17 steps", heights 2.4 %.
    rep = tmp_path / "report.png"
    rc, out, err, path = _fit_cli(tmp_path, observed, capsys, "--max-steps", "25", "--report", str(rep))
    assert rc == 0, "\n".join(out) + err
    assert out[0].startswith("converged: relative misfit "), out
    assert "level 1/3" in err and "final relative misfit" in out[1]
    assert inv.relative_rmse(np.load(path), observed[2]) < 0.05
    assert rep.stat().st_size > 10_000


def test_cli_fit_not_converged_exits_1(tmp_path, observed, capsys):
    # One step per level from the linear guess (12.9 % heights, 30 % image in this regime)
    # cannot reach the 0.6 % misfit that --noise 0.003 asks for: exit 1, the heights are
    # still written, and the summary says why.
    rc, out, err, path = _fit_cli(tmp_path, observed, capsys, "--max-steps", "1")
    assert rc == 1, "\n".join(out) + err
    assert out[0].startswith("not converged: "), out
    assert path.is_file() and np.all(np.isfinite(np.load(path)))


def test_cli_fit_bad_input_exits_2(tmp_path, capsys):
    np.save(tmp_path / "obs.npy", np.ones((32, 32)))
    assert main(["fit", str(tmp_path / "obs.npy"), "--size", "0", "--depth", "1", "-o", str(tmp_path / "h.npy")]) == 2
    assert "jaxcaustics: error: size" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "nope.png"), "--size", "1", "--depth", "1", "-o", str(tmp_path / "h.npy")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_cli_fit_keeps_a_persistent_compile_cache(tmp_path, monkeypatch, capsys):
    # the fit commands turn on the shared cache helper before they run (its rules:
    # tests/test_inverse.py::test_compile_cache_helper_respects_the_users_choices)
    from jaxcaustics import _cache

    calls = []
    monkeypatch.setattr(_cache, "enable_compile_cache", lambda: calls.append(1))
    np.save(tmp_path / "obs.npy", np.ones((16, 16)))
    assert main(["fit", str(tmp_path / "obs.npy"), "--size", "0", "--depth", "1", "-o", str(tmp_path / "h.npy")]) == 2
    assert "jaxcaustics: error: size" in capsys.readouterr().err
    assert calls == [1]
    assert main(["fit-vortex", str(tmp_path / "obs.npy"), "--size", "0", "--depth", "1"]) == 2
    assert calls == [1, 1]
