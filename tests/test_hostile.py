"""Hostile inputs: every bad input gets one clear error and leaves nothing behind.

The library raises one ``ValueError`` naming the argument; the command line prints one line
``jaxcaustics: error: ...``, exits with status 2, prints nothing on stdout and writes no file
(not even a partial one). Every case here is rejected before anything is compiled, so the
module stays fast.
"""

import os
import pathlib
import shutil
import subprocess
import sys
import warnings

import jax.numpy as jnp
import numpy as np
import pytest

import inverse as inv
import jaxcaustics as jc
import jaxcaustics.envelope  # noqa: F401  (jc.envelope)
from jaxcaustics._io import write_files
from jaxcaustics.cli import main

N = 16  # heights per side of the good field
M = 32  # pixels per side of the good image


def _image(n=M, t=None):
    t = np.arange(n) / n if t is None else t
    return 1.0 + 0.3 * np.sin(2 * np.pi * 2 * t)[None, :] * np.cos(2 * np.pi * 3 * t)[:, None]


@pytest.fixture(scope="module")
def d(tmp_path_factory):
    """A folder of good and bad input files."""
    d = tmp_path_factory.mktemp("hostile")
    t = np.arange(N) / N
    np.save(d / "good.npy", 1e-3 * np.sin(2 * np.pi * t)[None, :] * np.ones((N, 1)))
    np.save(d / "image.npy", _image())
    (d / "corrupt.npy").write_bytes(np.random.default_rng(0).bytes(300))
    (d / "empty_file.npy").write_bytes(b"")
    np.save(d / "truncated.npy", np.ones((64, 64)))
    (d / "truncated.npy").write_bytes((d / "truncated.npy").read_bytes()[:200])
    np.save(d / "pickle.npy", np.array([{"a": 1}, None], dtype=object), allow_pickle=True)
    with open(d / "archive.npy", "wb") as f:  # an .npz archive under an .npy name
        np.savez(f, a=np.ones((8, 8)))
    np.save(d / "strings.npy", np.array([["a", "b"], ["c", "d"]]))
    for name, a in {
        "complex": np.ones((N, N), complex),
        "f16": np.ones((N, N), np.float16),
        "zero_size": np.ones((0, 0)),
        "one": np.ones((1, 1)),
        "empty1d": np.ones(0),
        "cube": np.ones((N, N, 5)),
        "nan": np.where(np.eye(N) > 0, np.nan, 0.0),
        "inf": np.where(np.eye(N) > 0, np.inf, 0.0),
    }.items():
        np.save(d / f"{name}.npy", a)
    img = _image()
    for name, a in {
        "img_complex": img.astype(complex),
        "img_f16": img.astype(np.float16),
        "img_nan": np.where(img > 1.2, np.nan, img),
        "img_inf": np.where(img > 1.2, np.inf, img),
        "img_negative": -img,
        "img_zero": np.zeros_like(img),
        "img_one": np.ones((1, 1)),
        "img_zero_size": np.ones((0, 0)),
        "img_cube": np.ones((M, M, 5)),
        "img_small": np.ones((8, 8)),
    }.items():
        np.save(d / f"{name}.npy", a)
    (d / "corrupt.png").write_bytes(b"\x89PNG\r\n\x1a\n" + np.random.default_rng(1).bytes(200))
    (d / "empty.png").write_bytes(b"")
    (d / "text.png").write_text("this is not a picture\n")
    (d / "folder.npy").mkdir()
    return d


def _cli_fails(argv, capsys, outputs, match):
    """``main(argv)`` exits 2 with one ``jaxcaustics: error:`` line matching ``match``, prints
    nothing on stdout and leaves none of ``outputs`` (nor temporary files) behind."""
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    errors = [s for s in lines if s.startswith("jaxcaustics: error: ")]
    assert rc == 2, cap.err
    assert len(errors) == 1 and lines[-1] == errors[0], cap.err  # progress lines may precede it
    assert match in errors[0], errors[0]
    assert "Traceback" not in cap.err and cap.out == "", cap.out
    for p in outputs:
        p = pathlib.Path(p)
        assert not p.exists(), p
        assert not list(p.parent.glob(f".{p.name}.*.part")), p
    return errors[0]


# --- jaxcaustics render --------------------------------------------------------------------

RENDER = [
    ("missing file", ["{d}/nope.npy"], "does not exist"),
    ("corrupt .npy", ["{d}/corrupt.npy"], "not a readable .npy"),
    ("empty file", ["{d}/empty_file.npy"], "not a readable .npy"),
    ("truncated .npy", ["{d}/truncated.npy"], "not a readable .npy"),
    ("pickled objects", ["{d}/pickle.npy"], "not a readable .npy"),
    ("an .npz archive", ["{d}/archive.npy"], "one numeric array"),
    ("strings", ["{d}/strings.npy"], "numeric"),
    ("complex", ["{d}/complex.npy"], "must be real"),
    ("float16", ["{d}/f16.npy"], "float32 or float64"),
    ("0-size", ["{d}/zero_size.npy"], "heights"),
    ("1x1", ["{d}/one.npy"], "heights must have at least 4 x 4"),
    ("empty 1-D", ["{d}/empty1d.npy"], "heights must be a square"),
    ("3-D", ["{d}/cube.npy"], "heights must be a square"),
    ("NaN", ["{d}/nan.npy"], "NaN"),
    ("inf", ["{d}/inf.npy"], "NaN or inf"),
    ("size 1e300", ["{good}", "--size", "1e300"], "size"),
    ("size 1e-300", ["{good}", "--size", "1e-300"], "size"),
    ("size 0", ["{good}", "--size", "0"], "size"),
    ("size -1", ["{good}", "--size", "-1"], "size"),
    ("size nan", ["{good}", "--size", "nan"], "size"),
    ("depth 0", ["{good}", "--depth", "0"], "depth"),
    ("depth -1", ["{good}", "--depth", "-1"], "depth"),
    ("depth 1e300", ["{good}", "--depth", "1e300"], "depth"),
    ("depth inf", ["{good}", "--depth", "inf"], "depth"),
    ("resolution 0", ["{good}", "--resolution", "0"], "resolution"),
    ("resolution -5", ["{good}", "--resolution", "-5"], "resolution"),
    ("resolution 1.5", ["{good}", "--resolution", "1.5"], "--resolution"),
    ("upward sun", ["{good}", "--sun", "0,0,1"], "sun"),
    ("zero sun", ["{good}", "--sun", "0,0,0"], "sun"),
    ("horizontal sun", ["{good}", "--sun", "1,0,0"], "sun"),
    ("NaN sun", ["{good}", "--sun", "nan,0,-1"], "--sun"),
    ("two-number sun", ["{good}", "--sun", "0,-1"], "--sun"),
    ("sun words", ["{good}", "--sun", "up"], "--sun"),
    ("ior 0", ["{good}", "--ior", "0"], "ior"),
    ("ior -1.3", ["{good}", "--ior", "-1.3"], "ior"),
    ("ior nan", ["{good}", "--ior", "nan"], "ior"),
    ("oversample 0", ["{good}", "--oversample", "0"], "oversample"),
    ("waves on 2 m", ["--waves", "--size", "2"], "--waves"),
    ("file and waves", ["{good}", "--waves"], "not allowed with"),
]


@pytest.mark.parametrize("argv,match", [c[1:] for c in RENDER], ids=[c[0] for c in RENDER])
def test_render_rejects(d, tmp_path, capsys, argv, match):
    out, png = tmp_path / "E.npy", tmp_path / "E.png"
    argv = [a.format(d=d, good=d / "good.npy") for a in argv]
    _cli_fails(["render", *argv, "-o", out, "--png", png], capsys, [out, png], match)


@pytest.mark.parametrize(
    "outputs,match",
    [
        (["-o", "{t}/E.png"], "-o must name a .npy file"),
        (["-o", "{t}/E"], "-o must name a .npy file"),
        (["-o", "{t}/no/such/folder/E.npy"], "does not exist"),
        (["-o", "{d}/folder.npy"], "is a folder"),
        (["-o", "{t}/E.npy", "--png", "{t}/E.jpg"], "--png must name a .png file"),
        (["-o", "{t}/E.npy", "--png", "{t}/missing/E.png"], "does not exist"),
        ([], "nothing to write"),
    ],
    ids=["-o .png", "-o no suffix", "-o folder missing", "-o a folder", "--png .jpg", "--png folder missing", "no output"],
)
def test_render_output_paths_checked_before_any_work(d, tmp_path, capsys, outputs, match):
    outputs = [a.format(t=tmp_path, d=d) for a in outputs]
    written = [pathlib.Path(a) for a in outputs if not a.startswith("-") and not a.endswith("folder.npy")]
    _cli_fails(["render", d / "good.npy", *outputs], capsys, written, match)


def test_render_absurd_resolution_refused(d, tmp_path, capsys):
    pytest.importorskip("jaxcaustics._budget", reason="the memory budget (issue 11 item 2) is not in yet")
    out = tmp_path / "E.npy"
    _cli_fails(["render", d / "good.npy", "--resolution", str(10**9), "-o", out], capsys, [out], "resolution")


# --- jaxcaustics fit -----------------------------------------------------------------------

FIT = [
    ("missing file", ["{d}/nope.png"], "does not exist"),
    ("corrupt .png", ["{d}/corrupt.png"], "not a readable image"),
    ("empty .png", ["{d}/empty.png"], "not a readable image"),
    ("text as .png", ["{d}/text.png"], "not a readable image"),
    ("corrupt .npy", ["{d}/corrupt.npy"], "not a readable .npy"),
    ("pickled objects", ["{d}/pickle.npy"], "not a readable .npy"),
    ("complex", ["{d}/img_complex.npy"], "must be real"),
    ("float16", ["{d}/img_f16.npy"], "float32 or float64"),
    ("NaN", ["{d}/img_nan.npy"], "NaN"),
    ("inf", ["{d}/img_inf.npy"], "NaN or inf"),
    ("negative mean", ["{d}/img_negative.npy"], "positive mean"),
    ("all zero", ["{d}/img_zero.npy"], "all zero"),
    ("1x1", ["{d}/img_one.npy"], "at least 16 x 16"),
    ("0-size", ["{d}/img_zero_size.npy"], "image"),
    ("8x8", ["{d}/img_small.npy"], "at least 16 x 16"),
    ("3-D", ["{d}/img_cube.npy"], "grey, RGB or RGBA"),
    ("size 1e300", ["{img}", "--size", "1e300"], "size"),
    ("size 0", ["{img}", "--size", "0"], "size"),
    ("size nan", ["{img}", "--size", "nan"], "size"),
    ("depth 0", ["{img}", "--depth", "0"], "depth"),
    ("depth -1", ["{img}", "--depth", "-1"], "depth"),
    ("depth 1e300", ["{img}", "--depth", "1e300"], "depth"),
    ("ior -1", ["{img}", "--ior", "-1"], "ior"),
    ("noise -0.1", ["{img}", "--noise", "-0.1"], "noise"),
    ("noise 0", ["{img}", "--noise", "0"], "noise"),
    ("noise nan", ["{img}", "--noise", "nan"], "noise"),
    ("psf -1", ["{img}", "--psf", "-1"], "psf"),
    ("psf nan", ["{img}", "--psf", "nan"], "psf"),
    ("gamma -2", ["{img}", "--gamma", "-2"], "gamma"),
    ("gamma 0", ["{img}", "--gamma", "0"], "gamma"),
    ("gamma nan", ["{img}", "--gamma", "nan"], "gamma"),
    ("resolution 0", ["{img}", "--resolution", "0"], "resolution"),
    ("resolution -5", ["{img}", "--resolution", "-5"], "resolution"),
    ("resolution 10**9", ["{img}", "--resolution", str(10**9)], "resolution"),
    ("grid 3", ["{img}", "--grid", "3"], "grid"),
    ("grid 24", ["{img}", "--grid", "24"], "grid"),
    ("upward sun", ["{img}", "--sun", "0,0,1"], "sun"),
    ("zero sun", ["{img}", "--sun", "0,0,0"], "sun"),
    ("max-steps 0", ["{img}", "--max-steps", "0"], "--max-steps"),
    ("oversample 0", ["{img}", "--oversample", "0"], "oversample"),
    ("method", ["{img}", "--method", "newton"], "--method"),
    ("denoise", ["{img}", "--denoise", "median"], "--denoise"),
]


@pytest.mark.parametrize("argv,match", [c[1:] for c in FIT], ids=[c[0] for c in FIT])
def test_fit_rejects(d, tmp_path, capsys, argv, match):
    out, rep = tmp_path / "h.npy", tmp_path / "fit.png"
    argv = [a.format(d=d, img=d / "image.npy") for a in argv]
    size = [] if "--size" in argv else ["--size", "1"]
    depth = [] if "--depth" in argv else ["--depth", "0.5"]
    _cli_fails(["fit", *argv, *size, *depth, "-o", out, "--report", rep], capsys, [out, rep], match)


@pytest.mark.parametrize(
    "outputs,match",
    [
        (["-o", "{t}/h.txt"], "-o must name a .npy file"),
        (["-o", "{t}/missing/h.npy"], "does not exist"),
        (["-o", "{t}/h.npy", "--report", "{t}/fit.pdf"], "--report must name a .png file"),
        (["-o", "{t}/h.npy", "--report", "{t}/missing/fit.png"], "does not exist"),
    ],
    ids=["-o .txt", "-o folder missing", "--report .pdf", "--report folder missing"],
)
def test_fit_output_paths_checked_before_any_work(d, tmp_path, capsys, outputs, match):
    outputs = [a.format(t=tmp_path) for a in outputs]
    written = [pathlib.Path(a) for a in outputs if not a.startswith("-")]
    _cli_fails(["fit", d / "image.npy", "--size", "1", "--depth", "0.5", *outputs], capsys, written, match)


def test_fit_resamples_large_images(tmp_path, capsys):
    """An image above 256 px per side is fitted at 256 (anti-aliased) unless --resolution or
    --grid is given, and the command says so; 128^2 is left alone."""
    np.save(tmp_path / "big.npy", _image(600))
    np.save(tmp_path / "small.npy", _image(128))
    big = inv.load_observation(tmp_path / "big.npy", max_resolution=256)
    assert big.image.shape == (256, 256)
    # a smooth image resamples to itself: new pixel k's centre lies at old pixel (k + 1/2) 600/256 - 1/2
    expect = _image(t=(np.arange(256) + 0.5) / 256 - 0.5 / 600)
    np.testing.assert_allclose(big.image, expect / expect.mean(), atol=1e-3)
    small = inv.load_observation(tmp_path / "small.npy", max_resolution=256)
    np.testing.assert_array_equal(small.image, inv.load_observation(tmp_path / "small.npy").image)
    # the command: stop the fit right after loading (oversample is checked after the linear solve)
    out = tmp_path / "h.npy"
    _cli_fails(["fit", tmp_path / "big.npy", "--size", "1", "--depth", "0.5", "--oversample", "0", "-o", out], capsys, [out], "oversample")
    rc = main(["fit", str(tmp_path / "big.npy"), "--size", "1", "--depth", "0.5", "--oversample", "0", "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "resampled the 600^2 image to 256^2" in err and "fitting 256^2 image" in err
    for extra in (["--resolution", "300"], ["--grid", "300"]):  # the user's choice wins
        main(["fit", str(tmp_path / "big.npy"), "--size", "1", "--depth", "0.5", "--oversample", "0", *extra, "-o", str(out)])
        err = capsys.readouterr().err
        assert "resampled" not in err and ("fitting 300^2" in err or "fitting 600^2" in err), err
    main(["fit", str(tmp_path / "small.npy"), "--size", "1", "--depth", "0.5", "--oversample", "0", "-o", str(out)])
    err = capsys.readouterr().err
    assert "resampled" not in err and "fitting 128^2 image" in err


def test_fit_help_states_the_default_resolution(capsys):
    assert main(["fit", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "larger images are resampled to 256" in text


# --- jaxcaustics fit-vortex ----------------------------------------------------------------

VORTEX = [
    ("missing file", ["{d}/nope.npy"], "image file"),
    ("corrupt .npy", ["{d}/corrupt.npy"], "not a readable .npy"),
    ("complex", ["{d}/img_complex.npy"], "must be real"),
    ("float16", ["{d}/img_f16.npy"], "float32 or float64"),
    ("NaN", ["{d}/img_nan.npy"], "finite"),
    ("negative", ["{d}/img_negative.npy"], "image"),
    ("1x1", ["{d}/img_one.npy"], "image must be a square"),
    ("0-size", ["{d}/img_zero_size.npy"], "image must be a square"),
    ("size 1e300", ["{img}", "--size", "1e300"], "size"),
    ("depth 0", ["{img}", "--depth", "0"], "depth"),
    ("ior nan", ["{img}", "--ior", "nan"], "ior"),
    ("count 0", ["{img}", "--count", "0"], "count"),
    ("resolution 0", ["{img}", "--resolution", "0"], "resolution"),
    ("model", ["{img}", "--model", "burgers"], "--model"),
    ("png .jpg", ["{img}", "--png", "{t}/pair.jpg"], "--png must name a .png file"),
]


@pytest.mark.parametrize("argv,match", [c[1:] for c in VORTEX], ids=[c[0] for c in VORTEX])
def test_fit_vortex_rejects(d, tmp_path, capsys, argv, match):
    png = tmp_path / "pair.png"
    argv = [a.format(d=d, img=d / "image.npy", t=tmp_path) for a in argv]
    size = [] if "--size" in argv else ["--size", "0.2"]
    depth = [] if "--depth" in argv else ["--depth", "0.5"]
    written = [png, tmp_path / "pair.jpg"]
    _cli_fails(["fit-vortex", *argv, *size, *depth, *([] if "--png" in argv else ["--png", png])], capsys, written, match)


# --- the console script in a real process: no traceback ------------------------------------


def _script():
    here = shutil.which("jaxcaustics", path=os.path.dirname(sys.executable)) or shutil.which("jaxcaustics")
    assert here, "the jaxcaustics console script is not installed (pip install -e .)"
    return here


@pytest.mark.parametrize(
    "argv,match",
    [
        (["render", "{d}/corrupt.npy", "--size", "1", "-o", "{t}/E.npy"], "not a readable .npy"),
        (["fit", "{d}/corrupt.png", "--size", "1", "--depth", "0.5", "-o", "{t}/E.npy"], "not a readable image"),
    ],
    ids=["render", "fit"],
)
def test_console_script_one_line_no_traceback(d, tmp_path, argv, match):
    argv = [a.format(d=d, t=tmp_path) for a in argv]
    env = dict(os.environ, JAXCAUSTICS_NO_CACHE="1")
    p = subprocess.run([_script(), *argv], capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert lines == [lines[-1]] and lines[0].startswith("jaxcaustics: error: ") and match in lines[0], p.stderr
    assert p.stdout == "" and "Traceback" not in p.stderr
    assert not (tmp_path / "E.npy").exists()


# --- all-or-nothing writes -----------------------------------------------------------------


def test_write_files_writes_all_or_nothing(tmp_path):
    a, b = tmp_path / "a.npy", tmp_path / "b.png"

    def broken(f):
        f.write(b"half a picture")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_files([(a, lambda f: np.save(f, np.ones(3))), (b, broken)])
    assert sorted(tmp_path.iterdir()) == []  # neither file, no temporaries
    write_files([(a, lambda f: np.save(f, np.ones(3))), (b, lambda f: f.write(b"png"))])
    np.testing.assert_array_equal(np.load(a), np.ones(3))
    assert b.read_bytes() == b"png" and sorted(p.name for p in tmp_path.iterdir()) == ["a.npy", "b.png"]


# --- the library: one ValueError naming the argument ----------------------------------------

H = np.zeros((8, 8))
IMG = _image()
FLAT = np.ones((16, 16))


def _strict(call):
    """``call`` with every warning an error (a complex-to-real cast warns before it renders)."""

    def run():
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            return call()

    return run



def _map(**kw):
    args = dict(size=1.0, depth=1.0, resolution=8)
    h = kw.pop("heights", H)
    args.update(kw)
    return lambda: jc.caustic_map(h, **args)


LIBRARY = [
    ("map: empty", _map(heights=np.array([])), "heights"),
    ("map: 0-size", _map(heights=np.zeros((0, 0))), "heights"),
    ("map: 1x1", _map(heights=np.zeros((1, 1))), "heights"),
    ("map: 3-D", _map(heights=np.zeros((8, 8, 2))), "heights"),
    ("map: float16", _map(heights=H.astype(np.float16)), "heights must be float32 or float64"),
    pytest.param("map: complex", _strict(_map(heights=H.astype(complex))), "heights must be real"),
    pytest.param("map: object", _map(heights=H.astype(object)), "heights must be a numeric"),
    ("map: NaN", _map(heights=np.full((8, 8), np.nan)), "heights"),
    ("map: size 1e300", _map(size=1e300), "size"),
    ("map: size 1e-300", _map(size=1e-300), "size"),
    ("map: size inf", _map(size=np.inf), "size"),
    ("map: depth 1e300", _map(depth=1e300), "depth"),
    ("map: depth -1", _map(depth=-1.0), "depth"),
    ("map: depth array", _map(depth=np.ones(2)), "depth"),
    ("map: resolution -5", _map(resolution=-5), "resolution"),
    ("map: resolution True", _map(resolution=True), "resolution"),
    ("map: resolution 8.0", _map(resolution=8.0), "resolution"),
    ("map: upward sun", _map(sun=(0.0, 0.0, 1.0)), "sun"),
    ("map: zero sun", _map(sun=(0.0, 0.0, 0.0)), "sun"),
    ("map: NaN sun", _map(sun=(np.nan, 0.0, -1.0)), "sun"),
    ("map: complex sun", _map(sun=np.array([0, 0, -1], complex)), "sun"),
    ("map: ior nan", _map(ior=np.nan), "ior"),
    ("map: ior complex", _map(ior=1.3 + 0.1j), "ior"),
    ("map: ior True", _map(ior=True), "ior"),
    ("map: oversample 1.5", _map(oversample=1.5), "oversample"),
    ("map: absorption nan", _map(absorption=np.nan), "absorption"),
    ("map: absorption array", _map(absorption=np.ones(3)), "absorption"),
    ("focal_distances: complex", lambda: jc.envelope.focal_distances(H.astype(complex), size=1.0), "heights must be real"),
    ("focal_distances: object", lambda: jc.envelope.focal_distances(H.astype(object), size=1.0), "heights must be a numeric"),
    ("focal_distances: NaN", lambda: jc.envelope.focal_distances(np.full((8, 8), np.nan), size=1.0), "heights must be finite"),
    ("HeightField: complex", lambda: jc.HeightField(jnp.ones((8, 8), complex), 1.0), "heights must be real"),
    ("HeightField: object", lambda: jc.HeightField(np.ones((8, 8), object), 1.0), "heights must be a numeric"),
    ("HeightField: float16", lambda: jc.HeightField(jnp.ones((8, 8), jnp.float16), 1.0), "heights must be float32 or float64"),
    ("HeightField: NaN", lambda: jc.HeightField(np.full((8, 8), np.nan), 1.0), "heights"),
    ("HeightField: size 1e300", lambda: jc.HeightField(H, 1e300), "size"),
    ("SineWaves: resolution 1", lambda: jc.SineWaves(jnp.ones(1), jnp.ones(1), jnp.ones(1), jnp.ones(1), 1.0, 1, False), "resolution"),
    ("Sun: irradiance -1", lambda: jc.Sun(irradiance=-1.0), "irradiance"),
    ("Sun: 2-vector", lambda: jc.Sun((0.0, -1.0)), "sun"),
    ("PointLight: under water", lambda: jc.PointLight((0.0, 0.0, -1.0)), "position"),
    ("Floor: resolution 1", lambda: jc.Floor(1.0, 1), "resolution"),
    ("Vortices: core radius 0", lambda: jc.Vortices((0.0, 0.0), 0.0, 0.1, 0.2, 16), "core_radius"),
    ("Vortices: size 1e300", lambda: jc.Vortices((0.0, 0.0), 0.01, 0.1, 1e300, 16), "size"),
    ("Vortices: NaN centre", lambda: jc.Vortices((np.nan, 0.0), 0.01, 0.1, 0.2, 16), "center"),
    ("rankine_shadow: depth 0", lambda: jc.rankine_shadow(0.01, 0.1, 0.0), "depth"),
    ("fit: empty", lambda: inv.fit_heights(np.array([]), size=1.0, depth=0.5), "image"),
    ("fit: 0-size", lambda: inv.fit_heights(np.zeros((0, 0)), size=1.0, depth=0.5), "image"),
    ("fit: 1x1", lambda: inv.fit_heights(np.ones((1, 1)), size=1.0, depth=0.5), "image"),
    ("fit: complex", lambda: inv.fit_heights(IMG.astype(complex), size=1.0, depth=0.5), "image must be real"),
    ("fit: object", lambda: inv.fit_heights(IMG.astype(object), size=1.0, depth=0.5), "image must be a numeric"),
    ("fit: float16", lambda: inv.fit_heights(IMG.astype(np.float16), size=1.0, depth=0.5), "image must be float32 or float64"),
    ("fit: NaN", lambda: inv.fit_heights(np.where(IMG > 1.2, np.nan, IMG), size=1.0, depth=0.5), "image"),
    ("fit: negative mean", lambda: inv.fit_heights(-IMG, size=1.0, depth=0.5), "image"),
    ("fit: noise -0.1", lambda: inv.fit_heights(IMG, size=1.0, depth=0.5, noise=-0.1), "noise"),
    ("fit: grid 3", lambda: inv.fit_heights(IMG, size=1.0, depth=0.5, grid=3), "grid"),
    ("fit: size 1e300", lambda: inv.fit_heights(IMG, size=1e300, depth=0.5), "size"),
    ("fit: depth 1e-300", lambda: inv.fit_heights(IMG, size=1.0, depth=1e-300), "depth"),
    ("fit: psf -1", lambda: inv.fit_heights(IMG, size=1.0, depth=0.5, psf=-1.0), "psf"),
    ("fit: psf nan", lambda: inv.fit_heights(IMG, size=1.0, depth=0.5, psf=float("nan")), "psf"),
    ("linear: size 1e300", lambda: inv.linear_heights(IMG, size=1e300, depth=0.5), "size"),
    ("linear: depth 1e300", lambda: inv.linear_heights(IMG, size=1.0, depth=1e300), "depth"),
    ("linear: weight -1", lambda: inv.linear_heights(IMG, size=1.0, depth=0.5, weight=-1.0), "weight"),
    ("linear: complex", lambda: inv.linear_heights(IMG.astype(complex), size=1.0, depth=0.5), "image must be real"),
    ("blur: sigma -1", lambda: inv.blur_matrix(8, -1.0), "sigma"),
    ("blur: sigma nan", lambda: inv.blur_matrix(8, np.nan), "sigma"),
    ("vortex: NaN", lambda: inv.fit_vortex(np.where(IMG > 1.2, np.nan, IMG), size=0.2, depth=0.5), "image"),
    ("vortex: 1x1", lambda: inv.fit_vortex(np.ones((1, 1)), size=0.2, depth=0.5), "image"),
    ("vortex: ior -1", lambda: inv.fit_vortex(IMG, size=0.2, depth=0.5, ior=-1.0), "ior"),
    # (a flat image: today these fail fast, finding no shadow, instead of naming the dtype)
    pytest.param("vortex: complex", _strict(lambda: inv.fit_vortex(FLAT.astype(complex), size=0.2, depth=0.5)), "image must be real"),
    pytest.param("vortex: float16", lambda: inv.fit_vortex(FLAT.astype(np.float16), size=0.2, depth=0.5), "image must be float32 or float64"),
    pytest.param("vortex: object", lambda: inv.fit_vortex(FLAT.astype(object), size=0.2, depth=0.5), "image must be a numeric"),
]


def _cases(table):
    out = []
    for c in table:
        if hasattr(c, "values"):  # a pytest.param
            out.append(pytest.param(*c.values[1:], marks=c.marks, id=c.values[0]))
        else:
            out.append(pytest.param(*c[1:], id=c[0]))
    return out


@pytest.mark.parametrize("call,match", _cases(LIBRARY))
def test_library_rejects(call, match):
    with pytest.raises(ValueError, match=match):
        call()


OBSERVATION = [
    ("corrupt .png", "corrupt.png", {}, "not a readable image"),
    ("empty .png", "empty.png", {}, "not a readable image"),
    ("corrupt .npy", "corrupt.npy", {}, "not a readable .npy"),
    ("complex", "img_complex.npy", {}, "must be real"),
    ("gamma -1", "image.npy", {"gamma": -1.0}, "gamma"),
    ("gamma 0", "image.npy", {"gamma": 0.0}, "gamma"),
    ("resolution 0", "image.npy", {"resolution": 0}, "resolution"),
    ("resolution 10**9", "image.npy", {"resolution": 10**9}, "resolution"),
    ("resolution 32.0", "image.npy", {"resolution": 32.0}, "resolution"),
    ("denoise", "image.npy", {"denoise": "median"}, "denoise"),
    ("crop of 2", "image.npy", {"crop": (1, 2)}, "crop"),
    ("crop outside", "image.npy", {"crop": (20, 20, 16)}, "crop"),
]


@pytest.mark.parametrize("name,kwargs,match", [pytest.param(*c[1:], id=c[0]) for c in OBSERVATION])
def test_load_observation_rejects(d, name, kwargs, match):
    with pytest.raises(ValueError, match=match):
        inv.load_observation(d / name, **kwargs)
