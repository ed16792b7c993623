"""``jaxcaustics bench --frames`` at a tiny size: the JSON it writes, a positive frame rate in
a child process with two forced host devices, the table and the plot. (One batch size and one
device count: every (batch, devices) pair compiles its own program, ~10 s on the 2-core CPU.)"""

import json

from jaxcaustics._bench import run_frames
from jaxcaustics.cli import _parser


def test_frames_bench_tiny(tmp_path):
    lines = []
    result = run_frames(tmp_path, n=16, m=16, batches=(1,), devices=(2,), calls=2, log=lines.append)
    saved = json.loads((tmp_path / "frames.json").read_text())
    assert saved == json.loads(json.dumps(result))
    assert (tmp_path / "frames.png").stat().st_size > 0
    for key in ("date", "machine", "surface", "map", "depth", "dtype", "batches", "devices", "rows", "best", "target_fps"):
        assert key in saved, key
    assert saved["surface"] == saved["map"] == 16 and saved["dtype"] == "float32"
    assert saved["machine"] and "jax" in saved["machine"]
    assert [(r["devices"], r["batch"]) for r in saved["rows"]] == [(2, 1)]  # the child had 2 devices (checked by run_frames)
    for r in saved["rows"]:
        assert r["fps"] > 0 and r["seconds_per_call"] > 0 and r["first_call_s"] > 0
        assert r["frames_per_call"] == r["batch"] * r["devices"]
    assert saved["best"]["fps"] == max(r["fps"] for r in saved["rows"])
    assert any("frames per second" in ln for ln in lines) and any("wrote" in ln for ln in lines)


def test_bench_frames_flag_selects_the_frames_benchmark():
    from jaxcaustics.cli import _bench, _bench_frames

    assert _parser().parse_args(["bench", "--frames", "--quick"]).run is _bench_frames
    assert _parser().parse_args(["bench"]).run is _bench
