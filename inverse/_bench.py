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
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import jax
import numpy as np

import jaxcaustics as jc
from jaxcaustics.internal import cpu_model

from ._fit import fit_heights
from ._linear import linear_heights
from ._photo import image_metrics, relative_rmse
from ._regimes import REGIMES, case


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
