"""Benchmark of the inverse fits: error of recovered heights and re-rendered images against time.

Run with ``jaxcaustics bench --inverse``. Cases (``inverse._regimes``): random periodic waves
(max slope 0.05, 1 m square) with the floor at 0.3 (weak), 0.8 (moderate) and 1.6 (strong,
folds on the floor) times the first focal depth; observations rendered in float64 from the
analytic surface on a mesh 8x finer than the fitted grid, plus 0 %, 1 % or 5 % Gaussian noise
(relative to the image mean). Methods: the linear FFT Poisson baseline and the nonlinear fit
(Levenberg-Marquardt, float32). Times are wall-clock on this machine; the first nonlinear fit
of a configuration includes compilation, later ones reuse it ("warm").

Cold start (:func:`cold_start`): ``jaxcaustics fit`` of the weak-regime image in fresh
processes, end to end (interpreter start, imports, tracing, compilation, the fit, writing the
heights): without the persistent compilation cache, with an empty one (it is filled), and with
the filled one, best of 3 each (1 with ``--quick``); the warm figure is the same fit again in
this process.

Issue 15's rows, each its own function (run them alone with :func:`run_parts`; ``--quick``:
64^2 instead of 128^2, fewer seeds): :func:`oblique` (the sun 62 degrees high, 25 round: the
linear baseline with and without its ``sun``, the fit with it), :func:`srgb_gamma` (an
sRGB-encoded 8-bit image fitted with an unknown exponent, against the linear response and
against the image decoded with the true curve) and :func:`calibration` (the fit's predicted
height error against its actual one on noisy images). Their sections go into
``inverse_bench.json`` beside the rows above, the calibration's scatter into
``inverse_calibration.png``.
"""

from __future__ import annotations

import itertools
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxcaustics as jc
from jaxcaustics.internal import cpu_model

from ._fit import fit_heights
from ._forward import Scene
from ._linear import linear_heights
from ._photo import image_metrics, load_observation, relative_rmse
from ._regimes import (
    OBLIQUE,
    REGIMES,
    RIPPLES,
    case,
    ripple_field,
    srgb_8bit,
    srgb_encode,
    sun_vector,
)
from ._uncertainty import band_rms


def _noisy(img, noise, seed):
    return img + noise * img.mean() * np.random.default_rng(seed).standard_normal(img.shape)


def _image_error(heights, depth, clean, oversample=1):
    """Metrics of the heights' map (the fit's own forward model, gain fitted) against ``clean``."""
    r = np.asarray(jc.caustic_map(np.asarray(heights, np.float32), size=1.0, depth=depth, resolution=clean.shape[0], oversample=oversample), np.float64)
    g = float(np.sum(r * clean) / np.sum(r * r))
    return image_metrics(clean, g * r)


_CLI = "import sys; from jaxcaustics.cli import main; sys.exit(main(sys.argv[1:]))"


def _cli_fit(image_path, depth, out_path, cache_home=None):
    """Seconds of ``jaxcaustics fit IMAGE --size 1 --depth D -o OUT`` in a fresh interpreter
    (end to end) and its exit status: ``cache_home`` None runs without the persistent
    compilation cache, else with ``XDG_CACHE_HOME=cache_home`` (cache in its jaxcaustics/xla)."""
    env = {k: v for k, v in os.environ.items() if k not in ("JAXCAUSTICS_NO_CACHE", "JAX_COMPILATION_CACHE_DIR")}
    if cache_home is None:
        env["JAXCAUSTICS_NO_CACHE"] = "1"
    else:
        env["XDG_CACHE_HOME"] = str(cache_home)
    cmd = [sys.executable, "-c", _CLI, "fit", str(image_path), "--size", "1", "--depth", repr(float(depth)), "-o", str(out_path)]
    t = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - t
    if done.returncode not in (0, 1):  # 1: ran, not converged
        raise RuntimeError(f"cold-start fit failed ({done.returncode}): {done.stderr.strip().splitlines()[-1:]}")
    return seconds, done.returncode


def cold_start(image, depth, repeats=3, log=print):
    """Cold and warm figures of one fit (see the module docstring), each the best of
    `repeats` fresh processes (a fresh empty cache for each "empty" run): a dict of seconds
    (``*_all``: every run)."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        np.save(tmp / "image.npy", np.asarray(image, np.float64))
        rows = {}
        for name in ("cold_no_cache", "cold_cache_empty", "cold_cache_filled"):
            runs = []
            for i in range(repeats):
                # the filled row reuses the first empty run's cache (in place: JAX's cache key
                # holds the cache's path, through XLA's autotuning-cache option)
                cache = None if name == "cold_no_cache" else tmp / ("empty0" if name == "cold_cache_filled" else f"empty{i}")
                seconds, status = _cli_fit(tmp / "image.npy", depth, tmp / "h.npy", cache)
                runs.append(seconds)
                rows[name + "_status"] = max(status, rows.get(name + "_status", 0))
            rows[name], rows[name + "_all"] = min(runs), runs
            log(f"  {name.replace('_', ' ')}: {min(runs):.1f} s best of {repeats} ({', '.join(f'{r:.1f}' for r in runs)}; fresh process, end to end)")
    return rows


def run(out="bench_out", quick=False, log=print):
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n, mesh, seeds = (64, 512, 4) if quick else (128, 1024, 10)
    noises = (0.0, 0.01, 0.05)
    rows = []
    log(f"inverse benchmark: {n}^2 images from {mesh}^2 analytic meshes (float64), fits in float32 on {cpu_model()}, {os.cpu_count()} cores")

    def one(regime, seed, noise, clean, depth, h, oversample=None):
        img = _noisy(clean, noise, 100 + seed) if noise else clean
        t = time.perf_counter()
        hl = linear_heights(img, size=1.0, depth=depth, noise=noise or None)
        t_lin = time.perf_counter() - t
        lin = {"regime": regime, "seed": seed, "noise": noise, "method": "linear", "seconds": t_lin, "height_err": relative_rmse(hl, h)}
        lin.update({f"image_{k}": v for k, v in _image_error(hl, depth, clean).items()})
        r = fit_heights(img, size=1.0, depth=depth, noise=noise or None, oversample=oversample)
        method = "lm" if oversample is None else f"lm-os{oversample}"
        nl = {"regime": regime, "seed": seed, "noise": noise, "method": method, "seconds": r.seconds, "height_err": relative_rmse(r.heights, h)}
        nl.update({f"image_{k}": v for k, v in _image_error(r.heights, depth, clean, oversample or 1).items()})
        nl.update({"steps": r.steps, "converged": r.converged, "misfit": r.misfit, "message": r.message, "weight": r.weight})
        per_level = {}
        for e in r.history:
            per_level[e["level"]] = per_level.get(e["level"], 0) + 1
        nl["steps_per_level"] = [per_level[k] for k in sorted(per_level)]
        for row in (lin, nl) if oversample is None else (nl,):
            rows.append(row)
            log(
                f"  {regime:8s} seed {seed} noise {noise:4.0%} {row['method']:6s} {row['seconds']:7.2f} s  heights {row['height_err']:.4f}"
                f"  image {row['image_rel_rmse']:.4f}  ssim {row['image_ssim']:.4f}" + (f"  steps {row['steps']} {row['converged']}" if row["method"] != "linear" else "")
            )
        return r

    with jax.enable_x64(True):
        cases = {r: case(r, 0, n=n, mesh=mesh) for r in ("weak", "moderate")}
        strong = [case("strong", s, n=n, mesh=mesh) for s in range(seeds)]
    for regime, (_, depth, clean, h) in cases.items():
        for noise in noises:
            one(regime, 0, noise, clean, depth, h)
    # warm timing of the very first case (its first run compiled the solver step)
    _, depth, clean, h = cases["weak"]
    t = time.perf_counter()
    fit_heights(clean, size=1.0, depth=depth)
    warm_first = time.perf_counter() - t
    log(f"  weak noise 0 % again (compiled): {warm_first:.2f} s")
    cold = cold_start(clean, depth, repeats=1 if quick else 3, log=log)
    # speed against error: the fit's forward model on a 2x finer mesh (its own discretisation ~4x lower)
    for regime, (_, depth, clean, h) in cases.items():
        one(regime, 0, 0.0, clean, depth, h, oversample=2)
    for s, (_, depth, clean, h) in enumerate(strong):
        one("strong", s, 0.0, clean, depth, h)

    strong_rows = [r for r in rows if r["regime"] == "strong" and r["method"] == "lm"]
    success = float(np.mean([r["height_err"] <= 0.05 and r["converged"] for r in strong_rows]))
    summary = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{cpu_model()}, {os.cpu_count()} cores",
        "jax": jax.__version__,
        "grid": n,
        "mesh": mesh,
        "regimes": REGIMES,
        "warm_seconds_weak_noise0": warm_first,
        "cold_start_weak_noise0": cold | {"warm": warm_first, "what": "jaxcaustics fit of the weak noise-0 image in a fresh process, end to end"},
        "strong_success_rate": success,
        "strong_success_rule": "converged and relative height RMSE <= 5 %",
        "rows": rows,
    }
    summary.update(_parts(tuple(PARTS), out, quick, log))  # issue 15's oblique, sRGB and calibration sections
    (out / "inverse_bench.json").write_text(json.dumps(summary, indent=1))
    _plot(rows, out / "inverse_bench.png", n)
    log(f"  strong regime success rate: {success} over {seeds} surfaces; wrote {out / 'inverse_bench.json'} and {out / 'inverse_bench.png'}")
    return summary


def _plot(rows, path, n):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    colors = {"weak": "tab:green", "moderate": "tab:orange", "strong": "tab:red"}
    marks = {0.0: "o", 0.01: "s", 0.05: "^"}
    for r in rows:
        face = "none" if r["method"] == "linear" else colors[r["regime"]]
        for ax, key in zip(axes, ("height_err", "image_rel_rmse")):
            ax.scatter(max(r["seconds"], 1e-3), r[key], marker="D" if r["method"] == "lm-os2" else marks[r["noise"]], edgecolors=colors[r["regime"]], facecolors=face, s=36)
    for ax, name in zip(axes, ("relative RMSE of heights", "relative RMSE of re-rendered image")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time (s), linear: open, nonlinear LM: filled")
        ax.set_ylabel(name)
        ax.grid(True, which="both", alpha=0.3)
    handles = [plt.Line2D([], [], color=c, marker="o", ls="", label=k) for k, c in colors.items()]
    handles += [plt.Line2D([], [], color="k", marker=m, ls="", mfc="none", label=f"noise {k:.0%}") for k, m in marks.items()]
    handles += [plt.Line2D([], [], color="k", marker="D", ls="", label="LM, mesh 2x (noise 0 %)")]
    axes[0].legend(handles=handles, fontsize=8)
    fig.suptitle(f"inverse fits, {n}^2 images (observations from 8x finer analytic meshes)")
    fig.savefig(path, dpi=90)
    plt.close(fig)


# --- issue 15: an oblique sun, an sRGB 8-bit image with an unknown exponent, the uncertainty's calibration


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.abs(np.asarray(x, np.float64)) ** 2)))


def _fit_fields(r, truth) -> dict:
    """A :class:`FitResult`'s row fields against the true heights."""
    return {"seconds": r.seconds, "height_err": relative_rmse(r.heights, truth), "steps": int(r.steps),
            "converged": bool(r.converged), "misfit": float(r.misfit), "message": r.message}


def _compile(image, log, what, **kw) -> float:
    """Seconds of a one-step, one-level :func:`fit_heights` of `image` (arguments `kw`): it
    compiles, or loads from the persistent cache, the solver step the part's later fits of the
    same shapes and program reuse (depth, sun and the prior's weights are data), so their times
    are warm ones. (A later fit that switches to the full render program for the first time still
    includes that compile.)"""
    t = time.perf_counter()
    fit_heights(image, max_steps=1, levels=1, **kw)
    seconds = time.perf_counter() - t
    log(f"  {what}: one-step fit (compiles or loads the step) {seconds:.1f} s")
    return seconds


def oblique(quick=False, *, n=None, regimes=("weak", "moderate"), noises=(0.0, 0.01), elevation=OBLIQUE[0],
            azimuth=OBLIQUE[1], log=print) -> dict:
    """The fits under an oblique sun, ``elevation`` degrees high and ``azimuth`` round from +x
    (issue 15: 62 and 25, as ``examples/oblique_baseline.py``).

    Scenes: the benchmark's random waves (:func:`inverse._regimes.case`, seed 0; the floor at the
    regime's fraction of the *overhead* first focal depth) rendered in float64 under that sun from
    the analytic surface on a mesh 8x finer than the ``n x n`` image (``n`` 128, ``quick`` 64),
    plus each of `noises` (Gaussian, relative to the mean; seed 100, as the rows of :func:`run`).
    Per image: :func:`linear_heights` with the scene's ``sun`` and without it (the overhead model:
    what the baseline gave before it took a sun), and :func:`fit_heights` under the sun (float32,
    default settings, so started from the first). Times: the linear solves alone; the fits after a
    one-step fit per regime (``compile_seconds``).

    **Returns:** a dict: the sun, sizes, ``compile_seconds`` and ``rows`` (``regime``, ``noise``,
    ``contrast`` (RMS of the image over its mean), ``method``, ``seconds``, ``height_err``; the
    fit's ``steps``, ``converged``, ``misfit``, ``message``)."""
    n = n or (64 if quick else 128)
    sun = sun_vector(elevation, azimuth)
    log(f"oblique sun {elevation:g} deg high, {azimuth:g} deg round (direction of travel {tuple(round(v, 4) for v in sun)}): "
        f"{n}^2 images from {8 * n}^2 analytic meshes (float64), fits in float32")
    with jax.enable_x64(True):
        cases = {r: case(r, 0, n=n, mesh=8 * n, sun=sun) for r in regimes}
    rows, compiled = [], {}
    for regime, (_, depth, clean, h) in cases.items():
        compiled[regime] = _compile(clean, log, f"oblique, {regime}", size=1.0, depth=depth, sun=sun)
        for noise in noises:
            img = _noisy(clean, noise, 100) if noise else clean
            base = {"regime": regime, "noise": noise, "contrast": float(np.std(clean / clean.mean()))}
            for method, s in (("linear, sun", sun), ("linear, overhead", (0.0, 0.0, -1.0))):
                t = time.perf_counter()
                hl = linear_heights(img, size=1.0, depth=depth, sun=s, noise=noise or None)
                rows.append(base | {"method": method, "seconds": time.perf_counter() - t, "height_err": relative_rmse(hl, h)})
            r = fit_heights(img, size=1.0, depth=depth, sun=sun, noise=noise or None)
            rows.append(base | {"method": "lm, sun"} | _fit_fields(r, h))
            lin, over, lm = rows[-3:]
            log(f"  {regime:8s} noise {noise:3.0%} (contrast {base['contrast']:.3f}): linear with sun {lin['height_err']:.4f} "
                f"({lin['seconds']:.3f} s), without {over['height_err']:.4f} | LM with sun {lm['height_err']:.4f} in "
                f"{lm['seconds']:.2f} s ({lm['steps']} steps, {'converged' if lm['converged'] else 'not converged'})")
    return {"what": "linear_heights with and without the scene's sun, fit_heights with it; heights: relative RMSE",
            "elevation_deg": elevation, "azimuth_deg": azimuth, "sun": list(sun), "grid": n, "mesh": 8 * n,
            "compile_seconds": compiled, "rows": rows}


def _power_law_gamma(linear, encoded) -> float:
    """The exponent of the pure power law ``g L^(1/γ)`` (no offset) closest to `encoded` over
    the pixels' linear values `linear` (least squares, ``g`` in closed form)."""
    from scipy.optimize import minimize_scalar

    x, v = np.ravel(linear), np.ravel(encoded)

    def cost(gamma):
        p = x ** (1 / gamma)
        return float(np.sum((v - np.dot(p, v) / np.dot(p, p) * p) ** 2))

    return float(minimize_scalar(cost, bounds=(1.0, 4.0), method="bounded", options={"xatol": 1e-5}).x)


def srgb_gamma(quick=False, *, n=None, regimes=("weak", "moderate"), peak=0.9, log=print) -> dict:
    """An sRGB-encoded 8-bit image fitted without knowing the camera's exponent.

    Scenes: the benchmark's waves (:func:`inverse._regimes.case`, seed 0, overhead sun, ``n x n``
    from an 8x finer analytic mesh in float64; ``n`` 128, ``quick`` 64), exposed so that the
    brightest pixel is at `peak` of full scale and encoded with the real sRGB curve (its linear
    toe and ``1.055 L^(1/2.4) - 0.055``, not a power law), rounded to ``uint8``
    (:func:`inverse._regimes.srgb_8bit`). Three fits (float32, default settings), each after a
    one-step fit of its kind (``compile_seconds``):

    - ``gamma``: the 8-bit image as it is, ``response="gamma"`` (``γ`` fitted; its 8-bit rounding
      is the noise level);
    - ``linear, encoded``: the same image with the linear response (the curve ignored);
    - ``linear, decoded``: the image decoded with the true curve, linear response, the rounding
      noise carried through the curve's slope given as `noise`.

    ``gamma_power_law`` per regime: the exponent of the pure power law closest to the sRGB curve
    over that image's linear values (what the fitted ``γ`` should approach; sRGB's nominal 2.2).

    **Returns:** a dict: per-regime ``scenes`` (depth, linear range, ``gamma_power_law``, the
    decoded image's noise) and ``rows`` (``regime``, ``fit``, ``gamma``, ``noise`` (the fit's),
    ``seconds``, ``height_err``, ``steps``, ``converged``, ``misfit``, ``message``)."""
    n = n or (64 if quick else 128)
    log(f"sRGB 8-bit images, gamma unknown: {n}^2 from {8 * n}^2 analytic meshes (float64), brightest pixel at {peak:g} of "
        "full scale, fits in float32")
    with jax.enable_x64(True):
        cases = {r: case(r, 0, n=n, mesh=8 * n) for r in regimes}
    rows, scenes, compiled = [], {}, {}
    for regime, (_, depth, clean, h) in cases.items():
        linear = peak * clean / clean.max()
        encoded = srgb_8bit(clean, peak)
        # decoded as a user would: load_observation(gamma="srgb") undoes the curve and carries the
        # 8-bit rounding through its slope (Observation.quantum, relative to the mean)
        with tempfile.TemporaryDirectory() as tmp:
            np.save(pathlib.Path(tmp) / "srgb.npy", encoded)
            obs = load_observation(pathlib.Path(tmp) / "srgb.npy", gamma="srgb")
        decoded, noise = obs.image, obs.quantum / np.sqrt(12)
        scenes[regime] = {"depth": depth, "linear_min": float(linear.min()), "linear_max": float(linear.max()),
                          "gamma_power_law": _power_law_gamma(linear, srgb_encode(linear)), "decoded_noise": noise}
        fits = (("gamma", encoded, {"response": "gamma"}), ("linear, encoded", encoded, {}),
                ("linear, decoded", decoded, {"noise": noise}))
        for name, img, kw in fits:
            compiled[f"{regime}, {name}"] = _compile(img, log, f"sRGB, {regime}, {name}", size=1.0, depth=depth, **kw)
            r = fit_heights(img, size=1.0, depth=depth, **kw)
            rows.append({"regime": regime, "fit": name, "gamma": float(r.gamma), "noise": float(r.noise)} | _fit_fields(r, h))
            row = rows[-1]
            log(f"  {regime:8s} {name:16s}: gamma {row['gamma']:.3f}, heights {row['height_err']:.4f} in {row['seconds']:.2f} s "
                f"({row['steps']} steps, misfit {row['misfit']:.4f} against noise {row['noise']:.4f}, "
                f"{'converged' if row['converged'] else 'not converged'})")
        log(f"  {regime:8s} linear values {scenes[regime]['linear_min']:.3f}-{scenes[regime]['linear_max']:.3f} of full scale: "
            f"closest pure power law to sRGB there has gamma {scenes[regime]['gamma_power_law']:.3f}")
    return {"what": "8-bit sRGB image: fit_heights response='gamma' (gamma unknown), linear response on it, linear response "
                    "on it decoded with the true curve; heights: relative RMSE",
            "grid": n, "mesh": 8 * n, "peak": peak, "scenes": scenes, "compile_seconds": compiled, "rows": rows}


def calibration(quick=False, *, n=None, noises=(0.01, 0.03), seeds=None, waves=None, wave_seeds=None, log=print) -> dict:
    """The fit's predicted height error against its actual one on noisy images.

    Prediction (:class:`FitResult`): ``predicted`` is the RMS of ``mode_error`` over the
    orthonormal modes (the expected RMS error per height sample: the noise the fit lets through
    plus the prior's bias, the one documented as calibrated; ``uncertainty_summary``'s "expected
    error"), ``predicted_std`` the posterior spread ``height_std`` alone. Actual: the RMS over
    pixels of fitted minus true heights (means removed). The issue's requirement: the ratio
    actual / ``predicted`` within a factor 2. Per band: the same ratio per octave of ``|k|``
    (rings 1, 2, 3-4, 5-8, ...) inside the resolved band, its smallest and largest.

    Scenes, each image plus white Gaussian noise of each of `noises` (relative to the mean, seed
    ``1000 + seed``), given to the fit as ``noise``; fits float32, default settings:

    - ``ripples`` (``seeds``: 0-3, ``quick`` 0-1): :func:`inverse._regimes.ripple_field` (RMS
      contrast 0.03, amplitude ~ k^-2 at 2.5-120 rad/m) in ``RIPPLES``' scene (2 m square, floor
      1.2 m, sun 27 degrees from vertical: ``examples/uncertainty.py``), rendered by the fit's own
      forward model in float64, so the actual error is what the noise and the prior make of it:
      what the prediction covers.
    - the benchmark's waves (``waves`` regimes: weak and moderate, ``quick`` weak; ``wave_seeds``
      0-1, ``quick`` 0; :func:`inverse._regimes.case`, overhead sun, an 8x finer analytic mesh):
      their error also holds the forward model's own discretisation, which the prediction leaves
      out (0.9 % of the heights noise-free at 128^2).

    ``n`` 128 (``quick`` 64). **Returns:** a dict: ``rows`` (``scene``, ``seed``, ``noise``,
    ``actual``, ``predicted``, ``predicted_std`` (m), ``ratio``, ``ratio_std``, ``within_factor_2``,
    ``band_ratio_min``/``max``, ``height_err``, ``resolved_band``, ``undetermined_fraction``,
    ``warning``, the fit's fields), and per scene the ratio's range and the fraction within 2."""
    n = n or (64 if quick else 128)
    seeds = tuple(range(2 if quick else 4)) if seeds is None else tuple(seeds)
    waves = (("weak",) if quick else ("weak", "moderate")) if waves is None else tuple(waves)
    wave_seeds = ((0,) if quick else (0, 1)) if wave_seeds is None else tuple(wave_seeds)
    sizes = {"ripples": RIPPLES["size"], **{w: 1.0 for w in waves}}
    log(f"uncertainty calibration: {n}^2 noisy images (ripples from the fit's own model, seeds {list(seeds)}; "
        f"waves {list(waves)} from {8 * n}^2 analytic meshes, seeds {list(wave_seeds)}), noise {list(noises)}")
    images = []  # (scene, seed, heights, clean image, fit_heights geometry)
    with jax.enable_x64(True):
        geom = {k: RIPPLES[k] for k in ("size", "depth", "ior", "sun")}
        own = Scene(geom["size"], geom["depth"], n, geom["ior"], geom["sun"])  # the fit's forward model
        for s in seeds:
            h = ripple_field(n, geom["size"], geom["depth"], geom["ior"], seed=s)
            images.append(("ripples", s, h, np.asarray(own.render(jnp.asarray(h)).irradiance, np.float64), geom))
        for w in waves:
            for s in wave_seeds:
                _, depth, clean, h = case(w, s, n=n, mesh=8 * n)
                images.append((w, s, h, clean, {"size": 1.0, "depth": depth}))
    rows, compiled = [], {}
    for scene, seed, h, clean, kw in images:
        if scene not in compiled:
            compiled[scene] = _compile(_noisy(clean, noises[0], 1000 + seed), log, f"calibration, {scene}", noise=noises[0], **kw)
        for noise in noises:
            r = fit_heights(_noisy(clean, noise, 1000 + seed), noise=noise, **kw)
            err = (r.heights - r.heights.mean()) - (h - h.mean())
            actual, predicted, std = _rms(err), _rms(r.mode_error), float(np.sqrt(np.mean(r.height_std**2)))
            bands = _band_ratios(err, r.mode_error, r.resolved_band, sizes[scene])
            rows.append({"scene": scene, "seed": seed, "noise": noise, "actual": actual, "predicted": predicted, "predicted_std": std,
                         "ratio": actual / predicted, "ratio_std": actual / std, "within_factor_2": bool(0.5 <= actual / predicted <= 2),
                         "band_ratio_min": min(bands, default=None), "band_ratio_max": max(bands, default=None),
                         "resolved_band": None if r.resolved_band is None else [float(v) for v in r.resolved_band],
                         "undetermined_fraction": float(r.undetermined_fraction), "warning": r.warning} | _fit_fields(r, h))
            row = rows[-1]
            band = "" if not bands else f", per band {row['band_ratio_min']:.2f}-{row['band_ratio_max']:.2f}"
            log(f"  {scene:8s} seed {seed} noise {noise:3.0%}: actual {1e3 * actual:.4f} mm, predicted {1e3 * predicted:.4f} mm "
                f"(ratio {row['ratio']:.2f}{band}), height_std {1e3 * std:.4f} mm (ratio {row['ratio_std']:.2f}); heights "
                f"{row['height_err']:.4f} in {row['seconds']:.2f} s ({row['steps']} steps{'' if row['converged'] else ', not converged'})")
    per_scene = {}
    for scene in dict.fromkeys(r["scene"] for r in rows):
        ratios = [r["ratio"] for r in rows if r["scene"] == scene]
        per_scene[scene] = {"ratio_min": min(ratios), "ratio_max": max(ratios),
                            "within_factor_2": float(np.mean([0.5 <= q <= 2 for q in ratios])), "fits": len(ratios)}
        log(f"  {scene}: actual / predicted {min(ratios):.2f}-{max(ratios):.2f} over {len(ratios)} fits, "
            f"{per_scene[scene]['within_factor_2']:.0%} within a factor 2")
    return {"what": "actual RMS height error against the FitResult's predicted one (RMS of mode_error; height_std: the "
                    "posterior alone); requirement: actual within a factor 2 of predicted",
            "grid": n, "mesh": 8 * n, "noises": list(noises), "ripples": {"seeds": list(seeds), **geom, "sun": list(geom["sun"]), "contrast": 0.03},
            "waves": {"regimes": list(waves), "seeds": list(wave_seeds)}, "compile_seconds": compiled,
            "per_scene": per_scene, "rows": rows}


def _band_ratios(err, mode_error, band, size) -> list:
    """Actual RMS error over ``mode_error``'s RMS per octave of ``|k|`` (ring edges 0.5, 1.5, 2.5,
    4.5, 8.5, ... times ``2 pi / size``) lying inside the resolved `band` (none if it is None)."""
    if band is None:
        return []
    n = err.shape[0]
    edges = 2 * np.pi / size * np.array([0.5, 1.5] + [2.0**j + 0.5 for j in range(1, int(np.log2(n)))])
    inside = [(a, b) for a, b in itertools.pairwise(edges) if a >= band[0] - 1e-9 and b <= band[1] + 1e-9]
    if not inside:
        return []
    edges = np.array([inside[0][0]] + [b for _, b in inside])
    got = band_rms(np.fft.fft2(err, norm="ortho"), size, edges)
    return [float(q) for q in got / band_rms(mode_error, size, edges)]


PARTS = {"oblique": oblique, "srgb": srgb_gamma, "calibration": calibration}


def _parts(names, out, quick, log) -> dict:
    """The sections of the parts `names` (keys of ``PARTS``), and the calibration's figure in `out`."""
    unknown = set(names) - set(PARTS)
    if unknown:
        raise ValueError(f"unknown benchmark parts {sorted(unknown)}; choose from {list(PARTS)}")
    sections = {name: PARTS[name](quick, log=log) for name in names}
    if "calibration" in sections:
        path = pathlib.Path(out) / "inverse_calibration.png"
        _plot_calibration(sections["calibration"], path)
        log(f"  wrote {path}")
    return sections


def run_parts(out="bench_out", parts=tuple(PARTS), quick=False, log=print) -> dict:
    """Only issue 15's parts (`parts`: names of ``PARTS``), without the rest of :func:`run`:
    writes ``inverse_parts.json`` (date, machine and each part's section) and, with the
    calibration, ``inverse_calibration.png`` in `out`; returns the JSON's dict."""
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"date": time.strftime("%Y-%m-%d"), "machine": f"{cpu_model()}, {os.cpu_count()} cores", "jax": jax.__version__,
               "quick": bool(quick)}
    summary.update(_parts(tuple(parts), out, quick, log))
    (out / "inverse_parts.json").write_text(json.dumps(summary, indent=1))
    log(f"  wrote {out / 'inverse_parts.json'}")
    return summary


def _plot_calibration(section, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = section["rows"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 4), constrained_layout=True, sharey=True)
    colors = {"ripples": "tab:blue", "weak": "tab:green", "moderate": "tab:orange"}
    noises = sorted({r["noise"] for r in rows})
    marks = dict(zip(noises, "osD^v<>"))
    every = [1e3 * r[k] for r in rows for k in ("actual", "predicted", "predicted_std")]
    lo, hi = min(every) / 1.5, max(every) * 1.5
    for ax, key, name in zip(axes, ("predicted", "predicted_std"), ("expected error (RMS of mode_error)", "height_std (posterior alone)")):
        t = np.geomspace(lo, hi, 2)
        ax.plot(t, t, "k-", lw=0.8)
        ax.fill_between(t, t / 2, 2 * t, color="0.9", zorder=0, label="within a factor 2")
        for r in rows:
            ax.scatter(1e3 * r[key], 1e3 * r["actual"], color=colors.get(r["scene"], "k"), marker=marks[r["noise"]], s=30)
        ax.set(xscale="log", yscale="log", xlim=(lo, hi), ylim=(lo, hi), xlabel=f"predicted: {name} (mm)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("actual RMS height error (mm)")
    handles = [plt.Line2D([], [], color=c, marker="o", ls="", label=k + (" (fit's own model)" if k == "ripples" else " waves (8x mesh)"))
               for k, c in colors.items() if any(r["scene"] == k for r in rows)]
    handles += [plt.Line2D([], [], color="k", marker=m, ls="", mfc="none", label=f"noise {k:.1%}") for k, m in marks.items()]
    axes[0].legend(handles=handles, fontsize=7, loc="upper left")
    fig.suptitle(f"uncertainty calibration: predicted against actual height error, {section['grid']}^2 noisy images", fontsize=10)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def run_video(out="bench_out", quick=False, log=print):
    """``jaxcaustics bench --video``: :func:`inverse.fit_video` against frame-by-frame
    :func:`inverse.fit_heights` on the same frames, height error and wall time for each noise
    level. Frames: :func:`inverse._video.video_case` (40 travelling waves in a pool of 0.3 m,
    RMS linear contrast 0.2, rendered in float64 from the analytic surface on a 2x finer mesh),
    ``16`` frames of ``128^2`` at 24 fps (``--quick``: 8 of ``64^2``). Each method is run once on
    the first noise level to compile; the times reported are after compile ("warm") unless
    marked. The water depth fit (``water_depth="fit"``) is reported on 2 % frames of the 0.3 m
    pool and of a 0.1 m one."""
    from ._video import fit_video, video_case

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n, frames = (64, 8) if quick else (128, 16)
    noises = (0.02,) if quick else (0.0, 0.01, 0.02, 0.05)
    machine = f"{cpu_model()}, {os.cpu_count()} cores"
    log(f"video benchmark: {frames} frames of {n}^2, float32 fits on {machine}")
    with jax.enable_x64(True):
        cases = {s: video_case(n, frames, seed=0, noise=s) for s in noises}
    rows = []

    def err(h, truth):
        return float(np.linalg.norm(h - truth) / np.linalg.norm(truth))

    t = time.perf_counter()
    first = cases[noises[0]]
    fit_video(first[0], first[1], size=1.0, depth=0.3, noise=noises[0] or None)
    compile_video = time.perf_counter() - t
    t = time.perf_counter()
    fit_heights(first[0][0], size=1.0, depth=0.3, noise=noises[0] or None)
    compile_frame = time.perf_counter() - t
    log(f"  first runs (with compile): video {compile_video:.1f} s, one frame {compile_frame:.1f} s")
    for noise, (obs, times, truth, _) in cases.items():
        r = fit_video(obs, times, size=1.0, depth=0.3, noise=noise or None)
        t = time.perf_counter()
        each = [fit_heights(o, size=1.0, depth=0.3, noise=noise or None) for o in obs]
        t_frames = time.perf_counter() - t
        fb = np.stack([e.heights for e in each])
        row = dict(noise=noise, video_err=err(r.heights, truth), video_seconds=r.seconds, video_steps=r.steps,
                   video_converged=r.converged, frames_err=err(fb, truth), frames_seconds=t_frames,
                   frames_converged=int(sum(e.converged for e in each)))
        rows.append(row)
        log(f"  noise {noise:4.0%}: video {row['video_err']:.4f} in {r.seconds:5.1f} s ({r.steps} steps) | "
            f"frame by frame {row['frames_err']:.4f} in {t_frames:5.1f} s ({row['frames_converged']}/{frames} converged) | "
            f"ratio {row['video_err'] / row['frames_err']:.2f}")
    # the water depth from the waves' speeds, 2 % noise: in the 0.3 m pool (its longest waves,
    # k H = 1.9, are the only ones whose speed depends on H, and their contrast is weakest) and in
    # a 0.1 m one (k H = 0.63 .. 2.5 for the four longest)
    depth_rows = []
    for pool in (0.3, 0.1):
        if pool == 0.3 and 0.02 in cases:
            obs, times, truth, _ = cases[0.02]
        else:
            with jax.enable_x64(True):
                obs, times, truth, _ = video_case(n, frames, seed=0, depth=pool, noise=0.02)
        r = fit_video(obs, times, size=1.0, depth=pool, noise=0.02, water_depth="fit")
        depth_rows.append(dict(true=pool, fitted=r.water_depth, height_err=err(r.heights, truth), seconds=r.seconds))
        log(f"  water depth from the waves' speeds (2 % noise, pool {pool} m): {r.water_depth:.4g} m, "
            f"heights {depth_rows[-1]['height_err']:.4f} in {r.seconds:.1f} s")
    depth_row = depth_rows
    summary = dict(date=time.strftime("%Y-%m-%d"), machine=machine, jax=jax.__version__, grid=n, frames=frames, fps=24.0,
                   compile_seconds=dict(video=compile_video, one_frame=compile_frame), rows=rows, water_depth=depth_row)
    (out / "video_bench.json").write_text(json.dumps(summary, indent=1))
    _plot_video(rows, out / "video_bench.png", n, frames)
    log(f"  wrote {out / 'video_bench.json'} and {out / 'video_bench.png'}")
    return summary


def _plot_video(rows, path, n, frames):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    noise = [r["noise"] for r in rows]
    axes[0].plot(noise, [r["video_err"] for r in rows], "o-", label="fit_video (all frames, dispersion prior)")
    axes[0].plot(noise, [r["frames_err"] for r in rows], "s--", label="fit_heights frame by frame")
    axes[0].set_xlabel("image noise (relative to the mean)")
    axes[0].set_ylabel("relative RMSE of heights")
    axes[1].scatter([r["video_seconds"] for r in rows], [r["video_err"] for r in rows], marker="o", label="fit_video")
    axes[1].scatter([r["frames_seconds"] for r in rows], [r["frames_err"] for r in rows], marker="s", label="frame by frame")
    axes[1].set_xlabel("wall time after compile (s)")
    axes[1].set_ylabel("relative RMSE of heights")
    for ax in axes:
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"video inversion: {frames} frames of {n}^2")
    fig.savefig(path, dpi=90)
    plt.close(fig)
