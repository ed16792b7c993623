"""The inverse commands of the ``jaxcaustics`` command line: ``fit``, ``fit-vortex`` and
``bench --inverse``.

They are registered on the one ``jaxcaustics`` console script through the entry-point group
``jaxcaustics.commands`` (``pyproject.toml``; see ``jaxcaustics.cli._plugins``), so that
``jaxcaustics`` itself never imports ``inverse``. Bad input: one line ``jaxcaustics: error:
...`` on stderr, exit status 2, nothing written; a fit that ran but did not converge: exit
status 1 (its heights and report are still written).
"""

from __future__ import annotations

import pathlib
import sys
import time

FIT_MAX_RESOLUTION = 256  # pixels per side a fit works at unless --resolution or --grid says otherwise


def register_fit(subparsers, parsers) -> None:
    """Add ``jaxcaustics fit``."""
    f = subparsers.add_parser(
        "fit",
        help="recover a height field from an observed caustic image (.png/.tif/.npy)",
        description="Recover a height field from an observed caustic image. Images larger than "
        f"{FIT_MAX_RESOLUTION} pixels per side are resampled to {FIT_MAX_RESOLUTION} (anti-aliased, scikit-image) "
        "unless --resolution or --grid is given.",
    )
    f.add_argument("observed", help="image file (grey/RGB/RGBA, 8/16-bit or float) or (M, M) .npy in the docs/design.md orientation")
    f.add_argument("--size", type=float, required=True, help="side of the imaged floor square, m")
    f.add_argument("--depth", type=float, required=True, help="floor depth below the mean water level, m")
    f.add_argument("--grid", type=int, help="heights per side (default: the image resolution)")
    f.add_argument(
        "--resolution", type=int,
        help=f"resize the image to this many pixels per side first (default: the image's own, at most {FIT_MAX_RESOLUTION} "
        f"unless --grid is given: larger images are resampled to {FIT_MAX_RESOLUTION}, anti-aliased)",
    )
    f.add_argument("--ior", type=float, default=1.333)
    f.add_argument("--sun", default="0,0,-1", help="direction of travel x,y,z (default 0,0,-1)")
    f.add_argument("--noise", type=float, help="image noise std relative to the image mean (sets the prior weight)")
    f.add_argument("--offset", action="store_true", help="also fit an image offset (ambient light, black level)")
    f.add_argument("--method", default="lm", choices=("lm", "gauss-newton", "bfgs"))
    f.add_argument("--psf", type=float, default=0.0, help="Gaussian camera blur sigma, pixels (default 0)")
    f.add_argument("--gamma", default="1",
                   help="image encoding: an exponent (linear = value**gamma, default 1), 'srgb' (the sRGB curve of "
                   "phone and camera JPEG/PNG files, undone exactly), or 'auto': fit the camera's power law "
                   "(value = (gain E)^(1/gamma) + offset) with the heights")
    f.add_argument("--denoise", choices=("tv", "nl-means"), help="denoise the image first")
    f.add_argument("--bounded", action="store_true", help="the field is a bounded patch, not periodic")
    f.add_argument("--max-steps", type=int, default=50, help="outer solver steps per level (default 50)")
    f.add_argument("--oversample", type=int, help="mesh refinement of the fit's forward model (2: ~4x less model error, ~3x slower)")
    f.add_argument("-o", "--output", required=True, help="write the heights (m, float64, docs/design.md grid convention) to this .npy")
    f.add_argument("--report", help="write a PNG report (observed, re-rendered, residual, heights)")
    f.set_defaults(run=fit_command, compile_cache=True)
    parsers["fit"] = f


def register_fit_vortex(subparsers, parsers) -> None:
    """Add ``jaxcaustics fit-vortex``."""
    v = subparsers.add_parser("fit-vortex", help="recover vortex centres, core radii and circulations from a caustic image (.npy)")
    v.add_argument("image", help="(M, M) .npy image of the floor square (row = y, column = x; any gain and offset)")
    v.add_argument("--size", type=float, required=True, help="side of the imaged floor square, m")
    v.add_argument("--depth", type=float, required=True, help="floor depth below mean level, m")
    v.add_argument("--ior", type=float, default=1.333)
    v.add_argument("--model", default="rankine", choices=("rankine", "lamb_oseen"))
    v.add_argument("--count", type=int, default=1, help="number of vortices (default 1)")
    v.add_argument("--resolution", type=int, default=None,
                   help="surface mesh nodes per side of the fit (default: chosen from the image and the model, inverse.vortex.fit_mesh)")
    v.add_argument("--png", help="write the observed | fitted pair as a PNG")
    v.set_defaults(run=fit_vortex_command, compile_cache=True)
    parsers["fit-vortex"] = v


def register_bench(subparsers, parsers) -> None:
    """Add ``--inverse`` and ``--video`` to ``jaxcaustics bench``."""
    parsers["bench"].add_argument(
        "--inverse", dest="run", action="store_const", const=bench_command,
        help="benchmark the inverse fits (heights from caustic images) instead",
    )
    parsers["bench"].add_argument(
        "--video", dest="run", action="store_const", const=bench_video_command,
        help="benchmark the video inversion (fit_video against frame-by-frame fits) instead",
    )


def _scene_numbers(args):
    from jaxcaustics.internal import check_length, check_positive

    check_length("size", args.size)
    check_length("depth", args.depth)
    check_positive("ior", args.ior)


def _gamma_arg(text: str):
    """``--gamma`` read: ``"auto"``, ``"srgb"`` or a positive number (else ValueError naming it)."""
    if text == "auto" or text.lower() == "srgb":
        return text.lower()
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value > 0 and value < float("inf")):
        raise ValueError(f"--gamma must be a positive number, 'srgb' or 'auto', got {text!r}")
    return value


def _say(line):
    print("  " + line, file=sys.stderr, flush=True)


def fit_command(args) -> int:
    import numpy as np

    import jaxcaustics as jc
    from jaxcaustics.internal import check_integer, check_output, check_positive, check_positive_number, parse_floats, write_files

    from . import fit_heights, load_observation
    from ._report import write_report

    # every argument the fit does not check before its solver compiles, checked here first
    _scene_numbers(args)
    sun = parse_floats("--sun", args.sun, 3)
    jc.Sun(sun)  # points downward
    if args.noise is not None:
        check_positive_number("noise", args.noise)
    check_positive("psf", args.psf, allow_zero=True)
    check_integer("--max-steps", args.max_steps, 1)
    check_output(args.output, ".npy", "-o")
    if args.report:
        check_output(args.report, ".png", "--report")
    gamma = _gamma_arg(args.gamma)
    auto = gamma == "auto"
    cap = FIT_MAX_RESOLUTION if args.resolution is None and args.grid is None else None
    obs = load_observation(args.observed, resolution=args.resolution, max_resolution=cap, gamma=1.0 if auto else gamma,
                           denoise=args.denoise)
    m = obs.image.shape[0]
    side = min(obs.source_shape[:2])
    if cap is not None and m < side:
        print(f"resampled the {side}^2 image to {m}^2 (anti-aliased, scikit-image; --resolution or --grid to choose)", file=sys.stderr)
    print(f"fitting {m}^2 image {args.observed} (size {args.size} m, depth {args.depth} m, ior {args.ior})", file=sys.stderr)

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
        response="gamma" if auto else "linear",
        quantum=obs.quantum,
        max_steps=args.max_steps,
        oversample=args.oversample,
        log=_say,
    )
    heights = np.asarray(r.heights, np.float64)
    if not np.all(np.isfinite(heights)):
        raise ValueError("the fit returned non-finite heights; nothing written")
    files = [(args.output, lambda f: np.save(f, heights))]
    if args.report:
        files.append((args.report, lambda f: write_report(f, obs.image, r, size=args.size)))
    write_files(files)
    print(f"{r.message}")
    fitted = f", gamma {r.gamma:.3f} (fitted)" if auto else ""
    print(f"time {r.seconds:.1f} s (incl. compile), {r.steps} steps, final relative misfit {r.misfit:.4f}, gain {r.gain:.4f}, "
          f"offset {r.offset:.4f}{fitted}")
    print(f"wrote {args.output} ({heights.shape[0]}^2 heights, m, mean 0, rms {1e3 * np.sqrt(np.mean(heights**2)):.4f} mm)")
    print(r.uncertainty_summary())
    if args.report:
        print(f"wrote {args.report}")
    return 0 if r.converged else 1


def fit_vortex_command(args) -> int:
    import imageio.v3 as iio
    import numpy as np

    from jaxcaustics.internal import check_output, load_npy, tone_map, write_files

    from . import fit_vortex

    _scene_numbers(args)
    if args.png:
        check_output(args.png, ".png", "--png")
    img = load_npy(pathlib.Path(args.image), "image")
    # progress as `jaxcaustics fit` prints it, headed by what is fitted once the fit's checks passed
    what = "vortex" if args.count == 1 else "vortices"
    head = [f"fitting {args.count} {args.model} {what} to {args.image} (size {args.size} m, depth {args.depth} m, ior {args.ior})"]

    def say(line):
        if head:
            print(head.pop(), file=sys.stderr)
        _say(line)

    t = time.perf_counter()
    r = fit_vortex(img, size=args.size, depth=args.depth, ior=args.ior, model=args.model, count=args.count,
                   resolution=args.resolution, log=say)
    dt = time.perf_counter() - t
    white = None
    if args.png:
        left, white = tone_map(img)
        right, _ = tone_map(r.rendered, white)
        pair = np.concatenate([left, np.full((left.shape[0], 2), 255, np.uint8), right], axis=1)
        png = iio.imwrite("<bytes>", pair, extension=".png")
        write_files([(args.png, lambda f: f.write(png))])
    print(r.message)
    print(f"time {dt:.1f} s (incl. compile), {r.steps} Levenberg-Marquardt steps on a {r.resolution}^2 mesh, rms residual {r.rms:.4g}, "
          f"gain {r.gain:.4f}, offset {r.offset:.4f}")
    se = r.uncertainty
    for i in range(args.count):
        print(f"vortex {i + 1}: centre ({r.center[i, 0]:+.5f} ± {se.center[i, 0]:.1e}, {r.center[i, 1]:+.5f} ± {se.center[i, 1]:.1e}) m, "
              f"core radius {r.core_radius[i]:.5f} ± {se.core_radius[i]:.1e} m, circulation {r.circulation[i]:.5f} ± {se.circulation[i]:.1e} m^2/s")
    if args.png:
        print(f"wrote {args.png} (observed | fitted, grey = (E / {white:.3f})^(1/2.2), y up)")
    return 0 if r.converged else 1


def bench_command(args) -> None:
    from ._bench import run

    run(args.out, quick=args.quick)


def bench_video_command(args) -> None:
    from ._bench import run_video

    run_video(args.out, quick=args.quick)
