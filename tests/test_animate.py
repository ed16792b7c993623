"""`jaxcaustics animate`: the GIF and MP4 read back with their frame count, size and timing; the
GIF's frames are caustic_frames' maps tone-mapped with one white level (worked out here); bad
options exit 2 with one line and write nothing."""

import gc
import pathlib
import warnings

import numpy as np
import pytest

import jaxcaustics as jc
from jaxcaustics import _animate
from jaxcaustics.cli import main

iio = pytest.importorskip("imageio.v3")


def _read_mp4(path):
    """``(metadata, frames)`` of an MP4 by imageio's ffmpeg plugin. It starts ffmpeg by
    subprocess (JAX's at-fork warning does not apply to fork + exec) and leaves its pipes to the
    garbage collector (ResourceWarnings, collected here)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResourceWarning)
        warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
        meta = iio.immeta(path, plugin="FFMPEG")
        frames = iio.imread(path, plugin="FFMPEG", index=None)
        gc.collect()
    return meta, frames


def _tone(maps):
    """grey = (E / E_99.5%)^(1/2.2), the percentile over all frames, y up (row 0 at the top is +y)."""
    white = np.percentile(maps, 99.5)
    v = np.clip(maps / white, 0, 1) ** (1 / 2.2)
    return (v[:, ::-1, :] * 255 + 0.5).astype(np.uint8)


def test_gif_of_the_ocean_reads_back_and_its_frames_are_the_tone_mapped_maps(tmp_path, capsys):
    out = tmp_path / "c.gif"
    assert main(["animate", "--ocean", "--resolution", "32", "--frames", "4", "--fps", "12", "--seed", "3",
                 "--wind-direction", "0.5", "-o", str(out)]) == 0
    cap = capsys.readouterr()
    assert "\rframes 2/4" in cap.err and "\rframes 4/4\n" in cap.err
    assert f"wrote {out}" in cap.out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.gif"]  # no temporary file left
    frames = iio.imread(out, index=None)
    assert frames.shape[:3] == (4, 32, 32)
    meta = [iio.immeta(out, index=i) for i in range(4)]
    assert [m["duration"] for m in meta] == [80] * 4  # 1000 / 12 ms, in a GIF's 1/100 s
    assert iio.immeta(out)["loop"] == 0
    grey = frames[..., 0] if frames.ndim == 4 else frames
    # the same sea built here: period = frames / fps, times = arange(frames) / fps, floor 4 m
    w = jc.Ocean(size=10.0, resolution=32, wind_speed=5.0, wind_direction=0.5, period=4 / 12, seed=3)
    maps = jc.caustic_frames(w, np.arange(4) / 12, depth=4.0, resolution=32, batch=2)
    want = _tone(maps)
    # 8-bit grey is exact in a GIF palette; allow one level where rounding falls on a .5
    diff = np.abs(grey.astype(int) - want.astype(int))
    assert diff.max() <= 1 and np.mean(diff) < 1e-3
    assert np.std(grey[0]) > 10  # a caustic net, not a flat grey
    # the function the command encodes from gives the same frames
    np.testing.assert_array_equal(_animate.tone_frames(maps)[0], want)


def test_mp4_of_the_default_waves_reads_back(tmp_path, capsys):
    pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "c.mp4"
    assert main(["animate", "--resolution", "32", "--frames", "4", "--fps", "8", "-o", str(out)]) == 0
    assert "rendered 4 frames of the default scene" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.mp4"]
    meta, frames = _read_mp4(out)
    assert meta["fps"] == 8.0 and meta["size"] == (32, 32)
    assert frames.shape[:3] == (4, 32, 32)
    assert frames.std() > 5  # lossy, but not blank


def _unwritable_folder(tmp_path):
    """A folder this process cannot create files in: a read-only one, or (as root, who may
    write anywhere on disk) /sys."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        (ro / "probe").touch()
    except OSError:
        return ro
    (ro / "probe").unlink()
    sys_dir = pathlib.Path("/sys")
    try:
        (sys_dir / "jaxcaustics-probe.gif").touch()
    except OSError:
        return sys_dir
    pytest.skip("no unwritable folder to test with")


@pytest.mark.parametrize("argv, match", [
    (["-o", "{tmp}/c.png"], "-o must name a .gif or .mp4 file"),
    (["-o", "{tmp}/missing/c.gif"], "does not exist"),
    (["-o", "{unwritable}/c.gif"], "cannot write in folder"),
    (["--frames", "0", "-o", "{tmp}/c.gif"], "--frames must be a positive integer"),
    (["--fps", "-1", "-o", "{tmp}/c.gif"], "--fps must be a positive finite number"),
    (["--fps", "80", "-o", "{tmp}/c.gif"], "--fps 80"),
    (["--wind-speed", "4", "-o", "{tmp}/c.gif"], "--wind-speed needs --ocean"),
    (["--size", "3", "-o", "{tmp}/c.gif"], "--size"),
    (["--ocean", "--resolution", "31", "-o", "{tmp}/c.gif"], "resolution must be an even integer"),
    (["--resolution", "33", "-o", "{tmp}/c.mp4"], "--resolution must be even for an .mp4"),
    (["--ocean", "--spectrum", "pm", "-o", "{tmp}/c.gif"], "spectrum must be one of"),
    (["--depth", "-1", "-o", "{tmp}/c.gif"], "depth"),
    (["--sun", "0,0,1", "-o", "{tmp}/c.gif"], "sun must point downward"),
    (["--frames", "x", "-o", "{tmp}/c.gif"], "--frames"),
])
def test_bad_options_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, argv, match):
    work = tmp_path / "work"
    work.mkdir()
    unwritable = _unwritable_folder(tmp_path) if any("{unwritable}" in a for a in argv) else None
    argv = [a.format(tmp=work, unwritable=unwritable) for a in argv]
    assert main(["animate", "--resolution", "32", "--frames", "2"] + argv if "--resolution" not in argv
                else ["animate", "--frames", "2"] + argv) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("jaxcaustics: error: ") and match in lines[0], cap.err
    assert list(work.iterdir()) == []
    if unwritable is not None:
        assert not (unwritable / "c.gif").exists()


def test_help_lists_every_option(tmp_path, capsys):
    assert main(["animate", "--help"]) == 0
    text = capsys.readouterr().out
    for flag in ("--ocean", "--frames", "--fps", "--size", "--depth", "--resolution", "--wind-speed",
                 "--wind-direction", "--spectrum", "--seed", "--sun", "--ior", "--output"):
        assert flag in text
    assert _animate.gif_delay_ms(24) == 40 and _animate.gif_delay_ms(15) == 70
    assert _animate.check_output(str(tmp_path / "x.GIF")).name == "x.GIF"  # the suffix in any case
    assert list(tmp_path.iterdir()) == []  # the write probe leaves nothing
