"""``jaxcaustics animate``: a seamlessly looping GIF or MP4 of moving caustics.

The waves loop over the clip: their ``period`` is ``frames / fps`` seconds and frame ``i`` is
the caustic map at ``t = i / fps`` (frame ``frames`` would be frame 0 again). Without
``--ocean`` the waves are the default scene (``jaxcaustics demo``: six periodic waves on a 1 m
square, floor 1 m deep, every wave vector a multiple of ``2 pi / size``) set in motion as a
:class:`jaxcaustics.SineSeries`; with ``--ocean`` a :class:`jaxcaustics.Ocean` (default a
10 m patch, 5 m/s Phillips sea, floor 4 m deep). The surface has ``--resolution`` samples per
side and the map as many pixels. One tone map for the whole clip: grey =
``(E / E_99.5%)^(1/2.2)`` with the 99.5th percentile over all frames (as ``jaxcaustics render
--png`` does per picture), y up.
"""

from __future__ import annotations

import os
import pathlib
import sys
import time

SUFFIXES = (".gif", ".mp4")
FRAMES_PER_CALL = 2  # per device: measured on the 2-core CPU (256^2), longer calls are no faster; the progress bar moves
OCEAN_DEFAULTS = dict(size=10.0, depth=4.0, wind_speed=5.0, wind_direction=0.0, spectrum="phillips", seed=0)
SINES_DEPTH = 1.0
MP4_QUALITY = 8  # imageio-ffmpeg's 0..10 scale (libx264 constant rate factor about 10): thin caustic lines survive


def add_parser(sub):
    """Register ``animate`` on the CLI's sub-parsers (``jaxcaustics.cli._parser``)."""
    a = sub.add_parser("animate", help="render a seamlessly looping GIF or MP4 of moving caustics")
    a.add_argument("--ocean", action="store_true",
                   help="a random FFT ocean (jc.Ocean) instead of the default scene's six waves")
    a.add_argument("--frames", type=int, default=48, help="frames in the loop (default 48)")
    a.add_argument("--fps", type=float, default=24.0, help="frames per second (default 24); the loop: frames/fps s")
    a.add_argument("-o", "--output", default="caustics.gif", help="a .gif or .mp4 file (default caustics.gif)")
    a.add_argument("--size", type=float, default=None,
                   help="side of the square, m (--ocean only; default 10; the default waves are on 1 m)")
    a.add_argument("--depth", type=float, default=None, help="floor depth below mean level, m (default 1; --ocean: 4)")
    a.add_argument("--resolution", type=int, default=256, help="surface samples and map pixels per side (default 256)")
    a.add_argument("--wind-speed", type=float, default=None, help="--ocean: wind speed, m/s (default 5)")
    a.add_argument("--wind-direction", type=float, default=None,
                   help="--ocean: direction the wind blows towards, radians from +x towards +y (default 0)")
    a.add_argument("--spectrum", default=None, help="--ocean: phillips or jonswap (default phillips)")
    a.add_argument("--seed", type=int, default=None, help="--ocean: random seed (default 0)")
    a.add_argument("--sun", default="0,0,-1", help="direction of travel x,y,z (default 0,0,-1)")
    a.add_argument("--ior", type=float, default=1.333, help="refractive index of the water (default 1.333)")
    a.set_defaults(run=run, compile_cache=True)
    return a


def check_output(path) -> pathlib.Path:
    """The output path, checked before any work: a ``.gif`` or ``.mp4`` name, not a folder, in
    an existing folder where a file can be created (tried, and removed)."""
    p = pathlib.Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise ValueError(f"-o must name a .gif or .mp4 file, got {str(path)!r}")
    if p.is_dir():
        raise ValueError(f"-o {str(path)!r} is a folder")
    if not p.parent.is_dir():
        raise ValueError(f"-o: folder {str(p.parent)!r} does not exist")
    probe = _temp_path(p)
    try:
        with open(probe, "xb"):
            pass
        os.unlink(probe)
    except OSError as e:
        raise ValueError(f"-o: cannot write in folder {str(p.parent)!r} ({e.strerror or type(e).__name__})") from None
    return p


def _temp_path(p: pathlib.Path) -> pathlib.Path:
    return p.with_name(f".{p.stem}.{os.getpid()}.part{p.suffix}")  # ffmpeg picks the format by the suffix


def gif_delay_ms(fps: float) -> int:
    """A GIF stores frame delays in hundredths of a second: ``1000 / fps`` ms rounded to 10 ms."""
    return 10 * round(100.0 / fps)


def default_sines(resolution: int, period: float):
    """The default scene (:func:`jaxcaustics._scenes.default_waves`) in motion: a
    :class:`SineSeries` whose ``at(0)`` is the default scene's surface."""
    from ._scenes import default_waves
    from ._waves import SineSeries

    w = default_waves(resolution)
    return SineSeries(w.amplitude, w.kx, w.ky, w.phase, size=w.size, resolution=resolution, period=period)


def scene(args):
    """``(waves, depth, description)`` from the command line's options (ValueError when they
    do not fit together)."""
    ocean_only = {"--wind-speed": args.wind_speed, "--wind-direction": args.wind_direction,
                  "--spectrum": args.spectrum, "--seed": args.seed}
    period = args.frames / args.fps
    if not args.ocean:
        given = [k for k, v in ocean_only.items() if v is not None]
        if given:
            raise ValueError(f"{given[0]} needs --ocean")
        if args.size is not None and args.size != 1.0:
            raise ValueError("--size: the default waves are defined on a 1 m square; omit --size or use --ocean")
        depth = SINES_DEPTH if args.depth is None else args.depth
        return default_sines(args.resolution, period), depth, "the default scene's 6 waves (1 m square)"
    from ._ocean import Ocean

    o = dict(OCEAN_DEFAULTS)
    for key, value in (("size", args.size), ("depth", args.depth), ("wind_speed", args.wind_speed),
                       ("wind_direction", args.wind_direction), ("spectrum", args.spectrum), ("seed", args.seed)):
        if value is not None:
            o[key] = value
    w = Ocean(size=o["size"], resolution=args.resolution, wind_speed=o["wind_speed"],
              wind_direction=o["wind_direction"], spectrum=o["spectrum"], period=period, seed=o["seed"])
    what = (f"an FFT ocean ({o['spectrum']}, wind {o['wind_speed']:g} m/s towards {o['wind_direction']:g} rad, "
            f"{o['size']:g} m square, height std {w.std:.3g} m)")
    return w, o["depth"], what


def render_maps(waves, frames: int, fps: float, *, depth, resolution, sun=(0.0, 0.0, -1.0), ior=1.333, progress=None):
    """The ``(frames, M, M)`` caustic maps (W/m², E0 = 1) at ``t = arange(frames) / fps`` by
    :func:`jaxcaustics.caustic_frames`, ``FRAMES_PER_CALL`` frames per device per call (fewer
    where the memory budget says so)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from . import _budget
    from ._waves import caustic_frames

    times = np.arange(frames) / fps
    first = jax.eval_shape(lambda: waves.at(0.0).mesh(1))
    one = _budget.render_bytes(first.n, resolution, jnp.dtype(first.h.dtype).itemsize)
    room = _budget.budget(None)[0] // 2
    batch = int(max(1, min(FRAMES_PER_CALL, room // (one * len(jax.local_devices())))))
    return caustic_frames(waves, times, depth=depth, resolution=resolution, ior=ior, sun=sun, batch=batch,
                          progress=progress)


def tone_frames(maps):
    """8-bit grey frames ``(T, M, M)`` of the maps with one white level for all: the 99.5th
    percentile over every frame; each frame as :func:`jaxcaustics._io.tone_map` (y up).
    Returns ``(frames, white)``."""
    import numpy as np

    from ._io import tone_map

    e = np.asarray(maps, np.float64)
    white = float(np.percentile(e, 99.5))
    return np.stack([tone_map(m, white)[0] for m in e]), white


def encode_gif(images, fps: float) -> bytes:
    """A looping GIF of the grey ``(T, M, M)`` uint8 frames (exact: 8-bit grey fits a GIF palette)."""
    import imageio.v3 as iio

    return iio.imwrite("<bytes>", images, extension=".gif", duration=gif_delay_ms(fps), loop=0)


def write_mp4(images, fps: float, path) -> None:
    """An H.264 MP4 (yuv420p) of the grey ``(T, M, M)`` uint8 frames, by imageio-ffmpeg."""
    import warnings

    import imageio.v3 as iio

    with warnings.catch_warnings():
        # imageio-ffmpeg starts ffmpeg by subprocess (fork + exec at once, in C); JAX's at-fork
        # warning about forking a multithreaded process does not apply to that
        warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
        iio.imwrite(path, images, plugin="FFMPEG", fps=fps, codec="libx264", quality=MP4_QUALITY, macro_block_size=2,
                    ffmpeg_log_level="error")


def _write(path: pathlib.Path, images, fps: float) -> None:
    """Write the clip to a temporary file beside ``path``, then rename it (all or nothing)."""
    import contextlib

    tmp = _temp_path(path)
    try:
        if path.suffix.lower() == ".gif":
            data = encode_gif(images, fps)
            with open(tmp, "xb") as f:
                f.write(data)
        else:
            write_mp4(images, fps, tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _progress(done: int, total: int) -> None:
    sys.stderr.write(f"\rframes {done}/{total}")
    if done >= total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def run(args):
    """``jaxcaustics animate``: check everything, render, tone map, write one file."""
    from ._checks import comma_floats, integer, positive_number

    frames = integer("--frames", args.frames, 1)
    fps = positive_number("--fps", args.fps)
    sun = comma_floats("--sun", args.sun, 3)
    try:
        import imageio.v3  # noqa: F401
    except ImportError:
        raise ValueError("animate needs imageio: pip install 'jaxcaustics[pictures]'") from None
    path = check_output(args.output)
    suffix = path.suffix.lower()
    if suffix == ".gif" and gif_delay_ms(fps) < 20:
        raise ValueError(f"--fps {fps:g}: a GIF's frame delay is a whole number of 1/100 s and viewers slow delays "
                         "under 0.02 s down; use --fps 50 or less, or an .mp4")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ValueError("an .mp4 needs imageio-ffmpeg: pip install 'jaxcaustics[pictures]'") from None
        if args.resolution % 2:
            raise ValueError(f"--resolution must be even for an .mp4 (H.264, 4:2:0), got {args.resolution}")
    waves, depth, what = scene(args)
    from ._scene import Floor, Sun, Water

    Sun(sun), Water(args.ior), Floor(depth, args.resolution)  # their checks, before any work
    t = time.perf_counter()
    maps = render_maps(waves, frames, fps, depth=depth, resolution=args.resolution, sun=sun, ior=args.ior,
                       progress=_progress)
    dt = time.perf_counter() - t
    import numpy as np

    if not np.all(np.isfinite(maps)):
        raise ValueError("the maps are not finite (NaN or inf): check --size, --depth and the waves")
    images, white = tone_frames(maps)
    _write(path, images, fps)
    print(f"rendered {frames} frames of {what}, floor {depth:g} m deep, {args.resolution}^2 maps, "
          f"in {dt:.2f} s (incl. compile); E max {maps.max():.3f} W/m^2")
    rate = f"{fps:g} fps" if suffix == ".mp4" else f"{gif_delay_ms(fps)} ms a frame"
    print(f"wrote {path} ({frames} frames, {rate}, a {frames / fps:.4g} s seamless loop; "
          f"grey = (E / {white:.3f})^(1/2.2), y up)")

