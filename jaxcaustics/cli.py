"""Command line: ``jaxcaustics render | demo | bench | animate``, and the commands other packages
register (``inverse``: ``fit``, ``fit-vortex``, ``bench --inverse``; see :func:`_plugins`).

Bad input prints one line ``jaxcaustics: error: ...`` and exits with status 2; nothing is
written then. This module never imports ``inverse``.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time


COMMANDS = "jaxcaustics.commands"  # entry-point group of the subcommands other packages add
BUILTIN = ("render", "demo", "bench", "animate")


def _floats(text, n, name):
    from ._checks import comma_floats

    return comma_floats(name, text, n)


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line, ``jaxcaustics: error: ...`` (exit status 2), like every other error."""

    def error(self, message):
        self.exit(2, f"jaxcaustics: error: {message} (see {self.prog} --help)\n")


def _parser(plugins=()):
    """The argument parser: the built-in commands, then what each plugin of :data:`COMMANDS`
    registers (see :func:`_plugins`)."""
    p = _Parser(prog="jaxcaustics", description="Differentiable water caustics by backward beam tracing.")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="render a caustic map from a height field (.npy) or the built-in waves")
    src = r.add_mutually_exclusive_group(required=True)
    src.add_argument("heights", nargs="?", help="(N, N) .npy height field in metres (docs/design.md grid convention)")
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
    r.set_defaults(run=_render, compile_cache=True)

    d = sub.add_parser("demo", help="render the built-in default scene and write demo_out/caustic.png")
    d.add_argument("--out", default="demo_out", help="output folder (default demo_out)")
    d.set_defaults(run=_demo, compile_cache=True)

    b = sub.add_parser("bench", help="speed against error benchmark (writes JSON and a PNG plot)")
    b.add_argument("--out", default="bench_out")
    b.add_argument("--quick", action="store_true", help="smaller sizes, for a fast check")
    b.add_argument("--no-mitsuba", action="store_true", help="skip the Mitsuba 3 column even when Mitsuba is installed")
    b.add_argument("--frames", dest="run", action="store_const", const=_bench_frames,
                   help="frames per second of caustic_frames (256^2 -> 256^2) by batch size and host device count "
                        "instead (writes frames.json and frames.png)")
    b.set_defaults(run=_bench)

    from ._animate import add_parser as _add_animate

    parsers = {"render": r, "demo": d, "bench": b, "animate": _add_animate(sub)}  # animate: jaxcaustics/_animate.py
    for ep in plugins:
        try:
            register = ep.load()
        except Exception as e:  # a broken installation: say which plugin, in one line
            detail = str(e).splitlines()[0] if str(e) else ""
            raise ValueError(f"cannot load the {ep.name!r} command from {ep.value} ({type(e).__name__}: {detail})") from None
        register(sub, parsers)
    return p


def _plugins(argv):
    """The entry points of :data:`COMMANDS` that ``argv`` needs.

    A plugin is an entry point ``name = "module:register"``: ``register(subparsers, parsers)``
    adds its subcommand ``name`` to ``subparsers`` (an argparse sub-parser action) or, when
    ``name`` is a command already there, extends ``parsers[name]``; each command sets
    ``run=handler`` (``handler(args)`` returns the exit status, None for 0) and may set
    ``compile_cache=True`` (:func:`jaxcaustics._cache.enable_compile_cache` before it runs). ``inverse`` registers
    ``fit``, ``fit-vortex`` and ``bench --inverse`` this way (``pyproject.toml``).

    Only the plugin named after the command line's command is imported (``jaxcaustics render``
    does not pay for importing ``inverse``); all are, for ``--help`` or an unknown command.
    """
    from importlib.metadata import entry_points

    eps = list(entry_points(group=COMMANDS))
    cmd = next((a for a in argv if not a.startswith("-")), None)
    if cmd in BUILTIN or cmd in {ep.name for ep in eps}:
        eps = [ep for ep in eps if ep.name == cmd]
    return eps


# A command renders once: compile for compile time. First a program without the long-edge and
# degenerate-triangle paths (about half the compile time; exact for scenes that need neither, as
# the default scene) at LLVM -O0; measured on the idle 2-core machine, 256^2 default scene:
# compile 5.1 s at -O2 and 3.0 s at -O0 with both paths, 1.8 s at -O0 without, run 14 -> 50 ms.
# A scene that needs them is compiled again in full at XLA's default optimisation: their loops
# ran 7x slower at -O0 (a 256^2 white-noise field: 15 s against 2.0 s).
ONE_SHOT = {"xla_backend_optimization_level": 0}


def _one_shot(h, **kw):
    """``caustic_map(h, **kw)`` compiled for one call (see :data:`ONE_SHOT`), its model checks
    as flags (no host callback: the persistent cache keeps the programs) raised as ValueError."""
    import jax

    from . import _api, _checks

    _checks.array("heights", h)

    def fn(h, fast_only):
        res = _api.caustic_map_result(h, checks=False, fast_only=fast_only, **kw)
        return res.irradiance, res.refused, res.incomplete

    e, refused, incomplete = jax.jit(lambda h: fn(h, True)).lower(h).compile(compiler_options=ONE_SHOT)(h)
    _api.raise_refused(refused)
    if bool(incomplete):
        e, _, _ = jax.jit(lambda h: fn(h, False))(h)
    return e


def _render(args):
    import numpy as np

    from ._io import check_output, load_heights, png_bytes, write_files
    from ._scenes import default_waves

    if args.heights is None and not args.waves:
        raise ValueError("give a heights .npy file or --waves")
    sun = _floats(args.sun, 3, "--sun")
    if not args.output and not args.png:
        raise ValueError("nothing to write: give -o out.npy and/or --png out.png")
    if args.output:
        check_output(args.output, ".npy", "-o")
    if args.png:
        check_output(args.png, ".png", "--png")
    if args.waves:
        if args.size != 1.0:
            raise ValueError("--waves is defined on a 1 m square; omit --size")
        h = np.asarray(default_waves(256).sample(256))
    else:
        h = load_heights(args.heights)
    t = time.perf_counter()
    e = _one_shot(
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
    if not np.all(np.isfinite(e)):  # never write a silent NaN
        raise ValueError("the map is not finite (NaN or inf): check --size, --depth and the heights' scale")
    files, w = [], None
    if args.output:
        files.append((args.output, lambda f: np.save(f, e)))
    if args.png:
        png, w = png_bytes(e)
        files.append((args.png, lambda f: f.write(png)))
    write_files(files)
    print(f"rendered {h.shape[0]}^2 surface -> {args.resolution}^2 map in {dt:.2f} s (incl. compile); E min {e.min():.3f}, mean {e.mean():.4f}, max {e.max():.3f} W/m^2")
    if args.output:
        print(f"wrote {args.output} (raw irradiance, W/m^2, row = y, column = x)")
    if args.png:
        print(f"wrote {args.png} (grey = (E / {w:.3f})^(1/2.2), y up)")


def _demo(args):
    import numpy as np

    from ._io import to_png
    from ._scenes import DEFAULT_DEPTH, default_waves

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    h = np.asarray(default_waves(256).sample(256), np.float32)
    t = time.perf_counter()
    e = np.asarray(_one_shot(h, size=1.0, depth=DEFAULT_DEPTH, resolution=512, oversample=2))
    dt = time.perf_counter() - t
    np.save(out / "caustic.npy", e.astype(np.float64))
    w = to_png(e, out / "caustic.png")
    print("jaxcaustics demo: default scene = 6 periodic waves (max slope 0.15) over a 1 m square, floor 1 m deep, sun overhead")
    print(f"  backward beam tracing, 256^2 heights x2 oversampled -> 512^2 caustic map in {dt:.2f} s (incl. compile)")
    print(f"  irradiance min {e.min():.3f}, mean {e.mean():.4f} (energy: exactly 1), max {e.max():.2f} W/m^2 (E0 = 1)")
    print(f"  wrote {out / 'caustic.npy'} (raw W/m^2) and {out / 'caustic.png'} (grey = (E/{w:.2f})^(1/2.2), y up)")


def _bench(args):
    from ._bench import run

    run(args.out, quick=args.quick, mitsuba=not args.no_mitsuba)


def _bench_frames(args):
    from ._bench import run_frames

    run_frames(args.out, quick=args.quick)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        parser = _parser(_plugins(argv))
    except ValueError as e:
        print(f"jaxcaustics: error: {e}", file=sys.stderr)
        return 2
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help (0) or a usage error (2, its one line already printed)
        return e.code if isinstance(e.code, int) else 2
    from ._alloc import keep_freed_memory

    keep_freed_memory()  # XLA's per-call temporaries reuse heap memory (see _alloc)
    if getattr(args, "compile_cache", False):  # keep compiled programs on disk between runs
        from . import _cache

        _cache.enable_compile_cache()
    import logging

    import equinox as eqx
    import jax

    # a failed runtime check is reported in one line below; JAX would also log its traceback
    logging.getLogger("jax._src.callback").setLevel(logging.CRITICAL)
    try:
        status = args.run(args)
    except (ValueError, OSError, OverflowError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        print(f"jaxcaustics: error: {msg}", file=sys.stderr)
        return 2
    except (eqx.EquinoxRuntimeError, jax.errors.JaxRuntimeError) as e:
        # a check on traced values (jaxcaustics' own, e.g. a sun grazing steep slopes): its message
        msg = _runtime_message(str(e))
        if msg is None:
            raise
        print(f"jaxcaustics: error: {msg}", file=sys.stderr)
        return 2
    return 0 if status is None else int(status)


def _runtime_message(text: str):
    """The message of an ``eqx.error_if`` check inside a (possibly wrapped) runtime error."""
    for line in text.splitlines():
        if "EquinoxRuntimeError: " in line:
            return line.split("EquinoxRuntimeError: ", 1)[1].strip()
    return None


if __name__ == "__main__":
    sys.exit(main())
