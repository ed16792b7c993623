"""Benchmark: speed against error of beam tracing and photon splatting on the default scene.

Run with ``jaxcaustics bench``. All timings are after compilation, best of ``repeats`` runs,
``block_until_ready``; float32 unless stated. Errors are relative L2 against a converged
float64 reference of the same scene (analytic normals, Richardson extrapolation of two fine
meshes), which is also compared with the independent reference shipped with the tests.
"""

from __future__ import annotations

import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

from ._alloc import keep_freed_memory
from ._api import render as render_sized
from ._photons import photon_map
from ._maps import render_core as render
from ._scene import Floor, Sun, Water
from ._scenes import DEFAULT_DEPTH, default_waves
from ._surfaces import HeightField
from ._waves import SineSeries, caustic_frames


def _best_time(fn, *args, repeats=5):
    jax.block_until_ready(fn(*args))
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best


def _best_times(fns, *args, repeats=20, rounds=1):
    """Best times of several functions measured in alternation: `rounds` rounds, each taking
    ``repeats // rounds`` calls of every function in turn (so a change in a shared machine's
    load hits all of them, and their ratio is not that of two different moments)."""
    best = [np.inf] * len(fns)
    per = max(1, repeats // rounds)
    for _ in range(rounds):
        for k, fn in enumerate(fns):
            best[k] = min(best[k], _best_time(fn, *args, repeats=per))
    return best


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; the machine type elsewhere): the benchmarks'
    figures depend on it (this VM has come up on Intel Xeon and AMD EPYC hosts)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _rel(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def reference_map(m: int, fine: tuple[int, int] = (1024, 2048), log=print):
    """float64 converged reference of the default scene at an ``m x m`` map."""
    with jax.enable_x64(True):
        maps = []
        for n in fine:
            t = time.perf_counter()
            res = render_sized(default_waves(n, jnp.float64), Sun(), Water(), Floor(DEFAULT_DEPTH, m))
            maps.append(np.asarray(res.irradiance))
            log(f"  reference mesh {n}^2 float64: {time.perf_counter() - t:.1f} s")
        coarse, finer = maps
        ref = finer + (finer - coarse) / 3.0  # Richardson, second order
        return ref, _rel(finer, ref)


def _beam_fn(h, m, oversample):
    """The jitted forward map of this scene."""
    floor = Floor(DEFAULT_DEPTH, m)

    @jax.jit
    def f(x):
        return render(HeightField(x, 1.0), Sun(), Water(), floor, oversample=oversample).irradiance

    return f


def _memory_mb(jitted, *args):
    try:
        ma = jitted.lower(*args).compile().memory_analysis()
        tot = ma.temp_size_in_bytes + ma.argument_size_in_bytes + ma.output_size_in_bytes
        return tot / 2**20
    except Exception:  # backend without memory analysis
        return float("nan")


def _page_faults(jitted, *args, calls=5):
    """Minor page faults per call of ``jitted`` (after a warm-up call); NaN without getrusage."""
    try:
        import resource
    except ImportError:
        return float("nan")
    jax.block_until_ready(jitted(*args))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(calls):
        jax.block_until_ready(jitted(*args))
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / calls


def _equal_time_fit(runs):
    """``a`` of ``e = a * t^(-1/2)`` through Monte Carlo runs (dicts with seconds, rel_l2)."""
    t = np.array([r["seconds"] for r in runs])
    e = np.array([r["rel_l2"] for r in runs])
    return float(np.exp(np.mean(np.log(e) + 0.5 * np.log(t))))


def mitsuba_runs(ref, m, spps, log=print):
    """Mitsuba 3 ptracer on the default scene (512 mesh nodes per side, analytic normals,
    Fresnel divided out) at ``spps`` photons per pixel: error against ``ref`` and render time."""
    from ._mitsuba import available, mitsuba_map

    variant = available()
    if variant is None:
        log("  mitsuba: not installed (pip install '.[mitsuba]'), no Mitsuba column")
        return []
    runs = []
    for spp in spps:
        e, info = mitsuba_map(default_waves(512), depth=DEFAULT_DEPTH, resolution=m, spp=spp, nodes=512)
        runs.append(dict(spp=spp, photons=info["photons"], seconds=info["seconds"], build_seconds=info["build_seconds"], variant=variant, rel_l2=_rel(e, ref)))
        log(f"  mitsuba {variant} ptracer {info['photons']:10d} photons: {info['seconds'] * 1e3:8.0f} ms  rel L2 {runs[-1]['rel_l2']:.2e}")
    return runs


_TIMING_CHILD = """
import sys, time, json
import jaxcaustics as jc
import jax, jax.numpy as jnp
from jaxcaustics._bench import _beam_fn, _best_times
from jaxcaustics._scenes import default_waves
n = int(sys.argv[1])
h = jnp.asarray(default_waves(n, jnp.float32).sample(n))
fwd = _beam_fn(h, n, 1)
grad = jax.jit(jax.grad(lambda x: jnp.sum(fwd(x) ** 2)))
tf, tg = _best_times((fwd, grad), h, repeats=40, rounds=4)
print(json.dumps(dict(tuned=jc._alloc.applied(), forward_s=tf, grad_s=tg)))
"""


def _untuned(n, log):
    """The 256^2 forward and gradient in a child process with glibc's default malloc."""
    env = dict(os.environ, JAXCAUSTICS_DEFAULT_MALLOC="1")
    out = subprocess.run([sys.executable, "-c", _TIMING_CHILD, str(n)], capture_output=True, text=True, env=env, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    log(f"  {n}^2 -> {n}^2 with glibc's default malloc (JAXCAUSTICS_DEFAULT_MALLOC=1): forward {r['forward_s'] * 1e3:.1f} ms, "
        f"gradient {r['grad_s'] * 1e3:.1f} ms ({r['grad_s'] / r['forward_s']:.2f}x)")
    return dict(surface=n, forward_s=r["forward_s"], grad_s=r["grad_s"], grad_over_forward=r["grad_s"] / r["forward_s"])


def _cold_render(log, n=256):
    """End-to-end wall time of a fresh ``jaxcaustics render`` of an n^2 field: no compile
    cache, then twice with a new cache (the second run loads the compiled program)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        np.save(os.path.join(tmp, "h.npy"), np.asarray(default_waves(n).sample(n)))
        cmd = [sys.executable, "-m", "jaxcaustics.cli", "render", os.path.join(tmp, "h.npy"), "--size", "1", "--depth",
               str(DEFAULT_DEPTH), "-o", os.path.join(tmp, "E.npy")]
        for label, env in (("no cache", dict(os.environ, JAXCAUSTICS_NO_CACHE="1")),
                           ("new cache", dict(os.environ, XDG_CACHE_HOME=tmp, JAXCAUSTICS_NO_CACHE="")),
                           ("cache filled", dict(os.environ, XDG_CACHE_HOME=tmp, JAXCAUSTICS_NO_CACHE=""))):
            env.pop("JAX_COMPILATION_CACHE_DIR", None)
            t = time.perf_counter()
            subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
            rows.append(dict(surface=n, cache=label, seconds=time.perf_counter() - t))
            log(f"  cold jaxcaustics render {n}^2 ({label}): {rows[-1]['seconds']:.2f} s end to end")
    return rows


def run(out_dir="bench_out", quick=False, mitsuba=True, log=print):
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m = 128
    malloc = "glibc, freed memory kept (on import of jaxcaustics)" if keep_freed_memory() else "default"
    log(f"malloc: {malloc}")
    log("jaxcaustics bench: default scene (6 waves, max slope 0.15, size 1 m, depth 1 m), map 128^2")
    ref, ref_err = reference_map(m, (512, 1024) if quick else (1024, 2048), log)
    log(f"  reference self-check (finest vs extrapolated): {ref_err:.2e}")
    extra = {}
    ind = pathlib.Path(__file__).resolve().parents[1] / "tests" / "data" / "waves1.npz"
    if ind.is_file():
        extra["reference_vs_independent_waves1"] = _rel(ref, np.load(ind)["irradiance"])
        log(f"  reference vs independent tests/data/waves1.npz: {extra['reference_vs_independent_waves1']:.2e}")

    beams = []
    grid = [(64, 1), (128, 1), (128, 2), (256, 1), (256, 2), (512, 1)]
    if quick:
        grid = grid[:4]
    for n, s in grid:
        h = jnp.asarray(default_waves(n, jnp.float32).sample(n))
        f = _beam_fn(h, m, s)
        t = _best_time(f, h)
        e = _rel(f(h), ref)
        beams.append(dict(surface=n, oversample=s, seconds=t, rel_l2=e))
        log(f"  beams   surface {n:4d}^2 x{s}: {t * 1e3:8.2f} ms  rel L2 {e:.2e}")

    photons = []
    surf = default_waves(256, jnp.float32)
    counts = [2**18, 2**20, 2**22] + ([] if quick else [2**24])
    for c in counts:
        f = jax.jit(lambda k, c=c: photon_map(surf, Sun(), Water(), Floor(DEFAULT_DEPTH, m), c, k, batch=min(c, 2**20)))
        key = jax.random.PRNGKey(1)
        t = _best_time(f, key, repeats=3)
        e = _rel(f(key), ref)
        photons.append(dict(photons=c, seconds=t, rel_l2=e))
        log(f"  photons {c:10d}:        {t * 1e3:8.2f} ms  rel L2 {e:.2e}")

    mits = mitsuba_runs(ref, m, [16, 64] if quick else [16, 64, 256], log) if mitsuba else []

    # Monte Carlo error at equal time: fit e = a t^-1/2 to the photon (and Mitsuba) runs
    a = _equal_time_fit(photons)
    am = _equal_time_fit(mits) if mits else None
    for b in beams:
        b["photon_rel_l2_at_equal_time"] = a / np.sqrt(b["seconds"])
        b["advantage"] = b["photon_rel_l2_at_equal_time"] / b["rel_l2"]
        if am is not None:
            b["mitsuba_rel_l2_at_equal_time"] = am / np.sqrt(b["seconds"])
            b["advantage_over_mitsuba"] = b["mitsuba_rel_l2_at_equal_time"] / b["rel_l2"]

    perf = []
    sizes = [256] if quick else [256, 1024]
    for n in sizes:
        h = jnp.asarray(default_waves(n, jnp.float32).sample(n))
        fwd = _beam_fn(h, n, 1)
        loss = lambda x: jnp.sum(fwd(x) ** 2)  # noqa: E731
        grad = jax.jit(jax.grad(loss))
        vg = jax.jit(jax.value_and_grad(loss))
        # best of 40 where a call is milliseconds, forward and gradient alternating in 4 rounds
        tf, tg = _best_times((fwd, grad), h, repeats=40, rounds=4) if n <= 256 else _best_times((fwd, grad), h, repeats=5)
        mem = _memory_mb(vg, h)
        faults = _page_faults(grad, h)
        perf.append(dict(surface=n, map=n, forward_s=tf, grad_s=tg, grad_over_forward=tg / tf, fwd_grad_memory_mb=mem,
                         grad_page_faults_per_call=faults))
        log(f"  {n}^2 -> {n}^2: forward {tf * 1e3:.1f} ms, gradient {tg * 1e3:.1f} ms ({tg / tf:.2f}x), "
            f"forward+grad buffers {mem:.0f} MiB, {faults:.0f} page faults per gradient")
    untuned = _untuned(256, log)
    cold = _cold_render(log)

    result = dict(
        date=time.strftime("%Y-%m-%d"),
        machine=f"{platform.machine()} {cpu_model()}, {os.cpu_count()} CPUs, {platform.system()}, jax {jax.__version__} {jax.devices()[0].platform}",
        malloc=malloc,
        map=m,
        reference_self_error=ref_err,
        beams=beams,
        photons=photons,
        mitsuba=mits,
        performance=perf,
        performance_default_malloc=untuned,
        cold_render=cold,
        **extra,
    )
    (out / "bench.json").write_text(json.dumps(result, indent=1))
    _plot(result, out / "bench.png")
    log(f"wrote {out / 'bench.json'} and {out / 'bench.png'}")
    return result


def _plot(result, path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for s in sorted({b["oversample"] for b in result["beams"]}):
        bs = [b for b in result["beams"] if b["oversample"] == s]
        ax.loglog([b["seconds"] for b in bs], [b["rel_l2"] for b in bs], "o-", label=f"beam tracing, oversample {s}")
        for b in bs:
            # oversampled labels below the point: 128² x2 and 256² x1 coincide
            ax.annotate(f"{b['surface']}²", (b["seconds"], b["rel_l2"]), fontsize=7, xytext=(3, 3 if s == 1 else -9),
                        textcoords="offset points")
    ph = result["photons"]
    ax.loglog([p["seconds"] for p in ph], [p["rel_l2"] for p in ph], "s--", label="photon splatting")
    for p in ph:
        ax.annotate(f"{p['photons'] / 2**20:g}M", (p["seconds"], p["rel_l2"]), fontsize=7, xytext=(3, -9), textcoords="offset points")
    mi = result.get("mitsuba") or []
    if mi:
        ax.loglog([r["seconds"] for r in mi], [r["rel_l2"] for r in mi], "^:", label=f"Mitsuba 3 ptracer ({mi[0]['variant']})")
        for r in mi:
            ax.annotate(f"{r['photons'] / 2**20:g}M", (r["seconds"], r["rel_l2"]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.axhline(result["reference_self_error"], color="grey", lw=0.8, ls=":", label="reference uncertainty")
    ax.set_xlabel("wall time after compile (s)")
    ax.set_ylabel("relative L2 error (128² map)")
    ax.set_title(f"default scene, float32, {result['date']}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- frames per second of moving water: `jaxcaustics bench --frames` --------------------------

FRAMES_BATCHES = (1, 2, 4, 8, 16, 32)
FRAMES_DEVICES = (1, 2, 4)
FRAMES_TARGET_FPS = 100.0  # the issue "Water in motion": 256^2 -> 256^2 frames in batches, 2-core CPU


def frames_series(n: int, dtype=jnp.float32) -> SineSeries:
    """The default scene's six waves set in motion (a :class:`SineSeries` looping every 4 s) on
    an ``n x n`` mesh: at the default depth (1 m) its caustics are well developed (folds)."""
    w = default_waves(n, dtype)
    return SineSeries(w.amplitude, w.kx, w.ky, w.phase, size=w.size, resolution=n, period=4.0)


def frames_fps(n: int, m: int, batches, calls: int = 3, log=print):
    """Frames per second of :func:`jaxcaustics.caustic_frames` in this process, over its
    ``len(jax.devices())`` devices: ``n^2`` mesh onto an ``m^2`` map, float32, for each `batch`
    (frames per device per call). One ``caustic_frames`` run of ``calls + 1`` calls per batch;
    the first call compiles (``first_call_s``); the others are timed between the `progress`
    callbacks (``caustic_frames`` returns numpy, so each call is finished), best of `calls`.
    A batch whose memory estimate exceeds the budget is skipped (``skipped``)."""
    from ._budget import budget, render_bytes

    d = len(jax.devices())
    waves = frames_series(n)
    one, room = render_bytes(n, m, 4), budget()[0]
    rows = []
    for b in batches:
        per_call = b * d
        if per_call * one > room:
            rows.append(dict(batch=b, devices=d, frames_per_call=per_call, skipped=f"over the memory budget ({room / 2**30:.1f} GiB)"))
            log(f"  {d} device(s), batch {b:2d}: skipped ({per_call} frames over the memory budget)")
            continue
        stamps = []
        times = np.linspace(0.0, 4.0, (calls + 1) * per_call, endpoint=False)
        t0 = time.perf_counter()
        caustic_frames(waves, times, depth=DEFAULT_DEPTH, resolution=m, batch=b, progress=lambda done, total, stamps=stamps: stamps.append(time.perf_counter()))
        best = float(np.min(np.diff(stamps)))
        rows.append(dict(batch=b, devices=d, frames_per_call=per_call, seconds_per_call=best, fps=per_call / best,
                         first_call_s=stamps[0] - t0, timed_calls=calls))
        log(f"  {d} device(s), batch {b:2d}: {per_call / best:7.1f} frames/s ({best * 1e3:.0f} ms per call of {per_call}; "
            f"first call with compile {stamps[0] - t0:.1f} s)")
    return dict(devices=d, platform=jax.devices()[0].platform, rows=rows)


_FRAMES_CHILD = """
import json, sys
from jaxcaustics._bench import frames_fps
a = json.loads(sys.argv[1])
r = frames_fps(a["n"], a["m"], a["batches"], a["calls"], log=lambda s: print("FRAMES_LOG " + s, file=sys.stderr, flush=True))
print("FRAMES_JSON " + json.dumps(r))
"""


def _frames_child(n, m, batches, devices, calls, log):
    """:func:`frames_fps` in a fresh process with `devices` forced host devices (XLA fixes the
    device count when JAX starts)."""
    flags = [f for f in os.environ.get("XLA_FLAGS", "").split() if not f.startswith("--xla_force_host_platform_device_count")]
    env = dict(os.environ, XLA_FLAGS=" ".join(flags + [f"--xla_force_host_platform_device_count={devices}"]), JAX_PLATFORMS="cpu")
    arg = json.dumps(dict(n=n, m=m, batches=list(batches), calls=calls))
    err = []
    with subprocess.Popen([sys.executable, "-c", _FRAMES_CHILD, arg], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True) as p:
        for line in p.stderr:  # the child's progress lines as they come (its stdout: one JSON line)
            err.append(line)
            if line.startswith("FRAMES_LOG "):
                log(line[len("FRAMES_LOG "):].rstrip("\n"))
        out = p.stdout.read()
    if p.returncode != 0:
        raise RuntimeError(f"frames benchmark child ({devices} devices) failed:\n{''.join(err)[-3000:]}")
    r = json.loads([ln for ln in out.splitlines() if ln.startswith("FRAMES_JSON ")][-1].split(" ", 1)[1])
    if r["devices"] != devices:
        raise RuntimeError(f"asked for {devices} host devices, the child had {r['devices']}")
    return r


def run_frames(out_dir="bench_out", quick=False, log=print, n=None, m=None, batches=None, devices=None, calls=3):
    """``jaxcaustics bench --frames``: frames per second of :func:`caustic_frames` for each
    batch size and forced host device count (a fresh process each); writes ``frames.json`` and
    ``frames.png`` (fps against batch, a line per device count) in `out_dir` and prints a table.
    Default 256^2 mesh -> 256^2 map, batches 1..32, 1, 2, 4 devices; `quick`: 128^2, batches
    1, 2, 4, 1 and 2 devices. (`n`, `m`, `batches`, `devices`, `calls` override, for tests.)"""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    size = 128 if quick else 256
    n, m = n or size, m or size
    batches = tuple(batches or ((1, 2, 4) if quick else FRAMES_BATCHES))
    devices = tuple(devices or ((1, 2) if quick else FRAMES_DEVICES))
    log(f"jaxcaustics bench --frames: default waves in motion (SineSeries, 6 waves, 4 s loop), mesh {n}^2 -> map {m}^2, "
        f"depth {DEFAULT_DEPTH} m, float32; batches {list(batches)}, host devices {list(devices)}, best of {calls} calls after compile")
    rows, platform_name = [], "cpu"
    for d in devices:
        r = _frames_child(n, m, batches, d, calls, log)
        rows += r["rows"]
        platform_name = r["platform"]
    timed = [r for r in rows if "fps" in r]
    best = max(timed, key=lambda r: r["fps"]) if timed else None
    result = dict(
        date=time.strftime("%Y-%m-%d"),
        machine=f"{platform.machine()} {cpu_model()}, {os.cpu_count()} CPUs, {platform.system()}, jax {jax.__version__} {platform_name}",
        surface=n, map=m, depth=DEFAULT_DEPTH, dtype="float32", scene="default waves as a SineSeries (period 4 s)",
        batches=list(batches), devices=list(devices), timed_calls=calls, rows=rows,
        best=None if best is None else dict(fps=best["fps"], batch=best["batch"], devices=best["devices"]),
        target_fps=FRAMES_TARGET_FPS,
    )
    (out / "frames.json").write_text(json.dumps(result, indent=1))
    _plot_frames(result, out / "frames.png")
    log(_frames_table(result))
    log(f"wrote {out / 'frames.json'} and {out / 'frames.png'}")
    return result


def _frames_table(result):
    batches, devices = result["batches"], result["devices"]
    fps = {(r["devices"], r["batch"]): r.get("fps") for r in result["rows"]}
    lines = [f"frames per second, {result['surface']}^2 mesh -> {result['map']}^2 map ({result['machine']}):",
             "  devices " + "".join(f"{f'batch {b}':>10}" for b in batches)]
    for d in devices:
        lines.append(f"  {d:7d} " + "".join(f"{'-' if fps.get((d, b)) is None else format(fps[(d, b)], '.1f'):>10}" for b in batches))
    if result["best"]:
        b = result["best"]
        lines.append(f"  best {b['fps']:.1f} frames/s (batch {b['batch']}, {b['devices']} device(s)); target {result['target_fps']:g}")
    return "\n".join(lines)


def _plot_frames(result, path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for d in result["devices"]:
        rs = [r for r in result["rows"] if r["devices"] == d and "fps" in r]
        if rs:
            ax.plot([r["batch"] for r in rs], [r["fps"] for r in rs], "o-", label=f"{d} host device{'s' if d > 1 else ''}")
    ax.axhline(result["target_fps"], color="grey", lw=0.8, ls=":", label=f"target {result['target_fps']:g} frames/s")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xticks(result["batches"], [str(b) for b in result["batches"]])
    ax.set_xlabel("batch (frames per device per call)")
    ax.set_ylabel("frames per second (after compile)")
    ax.set_title(f"caustic_frames {result['surface']}² → {result['map']}², float32, {result['date']}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
