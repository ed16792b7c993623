"""Command line: ``jaxcaustics render | demo | bench``.

Bad input prints one line ``jaxcaustics: error: ...`` and exits with status 2.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time


def _floats(text, n, name):
    try:
        v = tuple(float(t) for t in text.split(","))
    except ValueError:
        raise ValueError(f"{name} must be {n} comma-separated numbers, got {text!r}") from None
    if len(v) != n:
        raise ValueError(f"{name} must be {n} comma-separated numbers, got {text!r}")
    return v


def _parser():
    p = argparse.ArgumentParser(prog="jaxcaustics", description="Differentiable water caustics by backward beam tracing.")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="render a caustic map from a height field (.npy) or the built-in waves")
    src = r.add_mutually_exclusive_group(required=True)
    src.add_argument("heights", nargs="?", help="(N, N) .npy height field in metres (DESIGN grid)")
    src.add_argument("--waves", action="store_true", help="use the built-in default wave field (256^2 samples)")
    r.add_argument("--size", type=float, default=1.0, help="side of the square, m (default 1)")
    r.add_argument("--depth", type=float, default=1.0, help="floor depth below mean level, m (default 1)")
    r.add_argument("--resolution", type=int, default=256, help="map pixels per side (default 256)")
    r.add_argument("--ior", type=float, default=1.333)
    r.add_argument("--sun", default="0,0,-1", help="direction of travel x,y,z (default 0,0,-1)")
    r.add_argument("--fresnel", action="store_true", help="apply the Fresnel transmittance")
    r.add_argument("--bounded", action="store_true", help="the field is a bounded patch, not periodic")
    r.add_argument("--oversample", type=int, default=1, help="specular mesh refinement (default 1)")
    r.add_argument("-o", "--output", help="write the raw irradiance (W/m^2, float64) to this .npy")
    r.add_argument("--png", help="write a picture: grey = (E / E_99.5%%)^(1/2.2), y up")

    d = sub.add_parser("demo", help="render the built-in default scene and write demo_out/caustic.png")
    d.add_argument("--out", default="demo_out", help="output folder (default demo_out)")

    b = sub.add_parser("bench", help="speed against error benchmark (writes JSON and a PNG plot)")
    b.add_argument("--out", default="bench_out")
    b.add_argument("--quick", action="store_true", help="smaller sizes, for a fast check")

    v = sub.add_parser("fit-vortex", help="recover vortex centres, core radii and circulations from a caustic image (.npy)")
    v.add_argument("image", help="(M, M) .npy image of the floor square (row = y, column = x; any gain and offset)")
    v.add_argument("--size", type=float, required=True, help="side of the imaged floor square, m")
    v.add_argument("--depth", type=float, required=True, help="floor depth below mean level, m")
    v.add_argument("--ior", type=float, default=1.333)
    v.add_argument("--model", default="rankine", choices=("rankine", "lamb_oseen"))
    v.add_argument("--count", type=int, default=1, help="number of vortices (default 1)")
    v.add_argument("--resolution", type=int, default=256, help="surface mesh nodes per side of the fit (default 256)")
    v.add_argument("--png", help="write the observed | fitted pair as a PNG")
    b.add_argument("--no-mitsuba", action="store_true", help="skip the Mitsuba 3 column even when Mitsuba is installed")
    b.add_argument("--inverse", action="store_true", help="benchmark the inverse fits (heights from caustic images) instead")

    f = sub.add_parser("fit", help="recover a height field from an observed caustic image (.png/.tif/.npy)")
    f.add_argument("observed", help="image file (grey/RGB/RGBA, 8/16-bit or float) or (M, M) .npy in DESIGN orientation")
    f.add_argument("--size", type=float, required=True, help="side of the imaged floor square, m")
    f.add_argument("--depth", type=float, required=True, help="floor depth below the mean water level, m")
    f.add_argument("--grid", type=int, help="heights per side (default: the image resolution)")
    f.add_argument("--resolution", type=int, help="resize the image to this many pixels per side first")
    f.add_argument("--ior", type=float, default=1.333)
    f.add_argument("--sun", default="0,0,-1", help="direction of travel x,y,z (default 0,0,-1)")
    f.add_argument("--noise", type=float, help="image noise std relative to the image mean (sets the prior weight)")
    f.add_argument("--offset", action="store_true", help="also fit an image offset (ambient light, black level)")
    f.add_argument("--method", default="lm", choices=("lm", "gauss-newton", "bfgs"))
    f.add_argument("--psf", type=float, default=0.0, help="Gaussian camera blur sigma, pixels (default 0)")
    f.add_argument("--gamma", type=float, default=1.0, help="image encoding exponent: linear = value**gamma (default 1)")
    f.add_argument("--denoise", choices=("tv", "nl-means"), help="denoise the image first")
    f.add_argument("--bounded", action="store_true", help="the field is a bounded patch, not periodic")
    f.add_argument("--max-steps", type=int, default=50, help="outer solver steps per level (default 50)")
    f.add_argument("--oversample", type=int, help="mesh refinement of the fit's forward model (2: ~4x less model error, ~3x slower)")
    f.add_argument("-o", "--output", required=True, help="write the heights (m, float64, DESIGN grid) to this .npy")
    f.add_argument("--report", help="write a PNG report (observed, re-rendered, residual, heights)")
    return p


def _render(args):
    import numpy as np

    import jaxcaustics as jc

    from ._io import load_heights, to_png
    from ._scenes import default_waves

    if args.heights is None and not args.waves:
        raise ValueError("give a heights .npy file or --waves")
    sun = _floats(args.sun, 3, "--sun")
    if args.waves:
        if args.size != 1.0:
            raise ValueError("--waves is defined on a 1 m square; omit --size")
        h = np.asarray(default_waves(256).sample(256))
    else:
        h = load_heights(args.heights)
    if not args.output and not args.png:
        raise ValueError("nothing to write: give -o out.npy and/or --png out.png")
    t = time.perf_counter()
    e = jc.caustic_map(
        h,
        size=args.size,
        depth=args.depth,
        resolution=args.resolution,
        ior=args.ior,
        sun=sun,
        fresnel=args.fresnel,
        periodic=not args.bounded,
        oversample=args.oversample,
    )
    e = np.asarray(e, np.float64)
    dt = time.perf_counter() - t
    print(f"rendered {h.shape[0]}^2 surface -> {args.resolution}^2 map in {dt:.2f} s (incl. compile); E min {e.min():.3f}, mean {e.mean():.4f}, max {e.max():.3f} W/m^2")
    if args.output:
        np.save(args.output, e)
        print(f"wrote {args.output} (raw irradiance, W/m^2, row = y, column = x)")
    if args.png:
        w = to_png(e, args.png)
        print(f"wrote {args.png} (grey = (E / {w:.3f})^(1/2.2), y up)")


def _demo(args):
    import numpy as np

    import jaxcaustics as jc

    from ._io import to_png
    from ._scenes import DEFAULT_DEPTH, default_waves

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    h = np.asarray(default_waves(256).sample(256), np.float32)
    t = time.perf_counter()
    e = np.asarray(jc.caustic_map(h, size=1.0, depth=DEFAULT_DEPTH, resolution=512, oversample=2))
    dt = time.perf_counter() - t
    np.save(out / "caustic.npy", e.astype(np.float64))
    w = to_png(e, out / "caustic.png")
    print("jaxcaustics demo: default scene = 6 periodic waves (max slope 0.15) over a 1 m square, floor 1 m deep, sun overhead")
    print(f"  backward beam tracing, 256^2 heights x2 oversampled -> 512^2 caustic map in {dt:.2f} s (incl. compile)")
    print(f"  irradiance min {e.min():.3f}, mean {e.mean():.4f} (energy: exactly 1), max {e.max():.2f} W/m^2 (E0 = 1)")
    print(f"  wrote {out / 'caustic.npy'} (raw W/m^2) and {out / 'caustic.png'} (grey = (E/{w:.2f})^(1/2.2), y up)")


def _fit(args):
    import numpy as np

    from inverse import fit_heights, load_observation
    from inverse._report import write_report

    sun = _floats(args.sun, 3, "--sun")
    if not args.output.endswith(".npy"):
        raise ValueError(f"-o must name a .npy file, got {args.output!r}")
    obs = load_observation(args.observed, resolution=args.resolution, gamma=args.gamma, denoise=args.denoise)
    m = obs.image.shape[0]
    print(f"fitting {m}^2 image {args.observed} (size {args.size} m, depth {args.depth} m, ior {args.ior})", file=sys.stderr)

    def progress(line):
        print("  " + line, file=sys.stderr, flush=True)

    r = fit_heights(
        obs.image,
        size=args.size,
        depth=args.depth,
        ior=args.ior,
        sun=sun,
        grid=args.grid,
        periodic=not args.bounded,
        noise=args.noise,
        method=args.method,
        offset=args.offset,
        mask=obs.mask,
        psf=args.psf,
        max_steps=args.max_steps,
        oversample=args.oversample,
        log=progress,
    )
    np.save(args.output, r.heights.astype(np.float64))
    print(f"{r.message}")
    print(f"time {r.seconds:.1f} s (incl. compile), {r.steps} steps, final relative misfit {r.misfit:.4f}, gain {r.gain:.4f}, offset {r.offset:.4f}")
    print(f"wrote {args.output} ({r.heights.shape[0]}^2 heights, m, mean 0, rms {1e3 * np.sqrt(np.mean(r.heights**2)):.4f} mm)")
    if args.report:
        write_report(args.report, obs.image, r, size=args.size)
        print(f"wrote {args.report}")
    return 0 if r.converged else 1


def _fit_vortex(args):
    import numpy as np

    from inverse import fit_vortex

    from ._io import tone_map

    path = pathlib.Path(args.image)
    if not path.is_file():
        raise ValueError(f"image file {args.image!r} does not exist")
    try:
        img = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:  # corrupt or not an .npy
        raise ValueError(f"image file {args.image!r} is not a readable .npy array ({type(e).__name__})") from None
    if not isinstance(img, np.ndarray) or img.dtype.kind not in "fiu":
        raise ValueError(f"image file {args.image!r} must hold a numeric array")
    t = time.perf_counter()
    r = fit_vortex(img, size=args.size, depth=args.depth, ior=args.ior, model=args.model, count=args.count,
                   resolution=args.resolution)
    dt = time.perf_counter() - t
    print(f"{r.message}: {r.steps} Levenberg-Marquardt steps in {dt:.1f} s (incl. compile), rms residual {r.rms:.4g}, gain {r.gain:.4f}, offset {r.offset:.4f}")
    se = r.uncertainty
    for i in range(args.count):
        print(f"vortex {i + 1}: centre ({r.center[i, 0]:+.5f} ± {se.center[i, 0]:.1e}, {r.center[i, 1]:+.5f} ± {se.center[i, 1]:.1e}) m, "
              f"core radius {r.core_radius[i]:.5f} ± {se.core_radius[i]:.1e} m, circulation {r.circulation[i]:.5f} ± {se.circulation[i]:.1e} m^2/s")
    if args.png:
        import imageio.v3 as iio

        left, white = tone_map(img)
        right, _ = tone_map(r.rendered, white)
        iio.imwrite(args.png, np.concatenate([left, np.full((left.shape[0], 2), 255, np.uint8), right], axis=1))
        print(f"wrote {args.png} (observed | fitted, grey = (E / {white:.3f})^(1/2.2), y up)")
    return 0 if r.converged else 1


def _persistent_compile_cache():
    """Keep compiled programs on disk between runs (a fit's solver step takes ~1 min to compile;
    a later run of the same shapes loads it): ``$XDG_CACHE_HOME/jaxcaustics/xla`` (default
    ``~/.cache``), unless ``JAX_COMPILATION_CACHE_DIR`` names another or ``JAXCAUSTICS_NO_CACHE``
    is set."""
    if os.environ.get("JAXCAUSTICS_NO_CACHE") or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return
    import jax

    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    jax.config.update("jax_compilation_cache_dir", os.path.join(base, "jaxcaustics", "xla"))


def main(argv=None):
    args = _parser().parse_args(argv)
    from ._alloc import keep_freed_memory

    keep_freed_memory()  # XLA's per-call temporaries reuse heap memory (see _alloc)
    if args.command in ("fit", "fit-vortex"):
        _persistent_compile_cache()
    try:
        if args.command == "render":
            _render(args)
        elif args.command == "demo":
            _demo(args)
        elif args.command == "fit-vortex":
            return _fit_vortex(args)
        elif args.command == "fit":
            return _fit(args)
        elif args.command == "bench" and args.inverse:
            from inverse._bench import run as run_inverse

            run_inverse(args.out, quick=args.quick)
        elif args.command == "bench":
            from ._bench import run

            run(args.out, quick=args.quick, mitsuba=not args.no_mitsuba)
    except (ValueError, OSError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        print(f"jaxcaustics: error: {msg}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
