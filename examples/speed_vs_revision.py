"""The 256² forward and gradient of this tree against another git revision, in one run.

Each measurement is a fresh process (``jaxcaustics._bench._beam_fn``: the bench's jitted
default scene, float32, 256² surface onto a 256² map; the gradient of ``sum(map²)``), best of
20 calls after compilation; the two trees alternate for ``--rounds`` rounds so that a change
in the machine's load hits both. Reports the best and the median over the rounds.

    python examples/speed_vs_revision.py 09fb007 --rounds 5

The other revision is checked out with ``git worktree`` into a temporary folder (removed
afterwards); both must have ``jaxcaustics._bench._beam_fn`` and ``_best_time``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import subprocess
import sys
import tempfile

CHILD = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import jax, jax.numpy as jnp
from jaxcaustics import _bench
from jaxcaustics._scenes import default_waves
n = int(sys.argv[2])
h = jnp.asarray(default_waves(n, jnp.float32).sample(n))
fwd = _bench._beam_fn(h, n, 1)
grad = jax.jit(jax.grad(lambda x: jnp.sum(fwd(x) ** 2)))
tf = _bench._best_time(fwd, h, repeats=20)
tg = _bench._best_time(grad, h, repeats=20)
import jaxcaustics
print(json.dumps(dict(forward=tf, grad=tg, where=jaxcaustics.__file__)))
"""


def measure(tree: str, n: int) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, tree, str(n)], capture_output=True, text=True, check=True,
                         cwd=tree)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    if not r["where"].startswith(str(pathlib.Path(tree).resolve())):
        raise RuntimeError(f"the child imported {r['where']}, not the tree {tree}")
    return r


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("revision", help="git revision to compare with (e.g. 09fb007)")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--size", type=int, default=256)
    a = p.parse_args(argv)
    here = str(pathlib.Path(__file__).resolve().parents[1])
    with tempfile.TemporaryDirectory() as tmp:
        other = str(pathlib.Path(tmp) / "other")
        subprocess.run(["git", "-C", here, "worktree", "add", "--detach", other, a.revision], check=True,
                       capture_output=True)
        try:
            runs = {"this tree": [], a.revision: []}
            for i in range(a.rounds):
                for name, tree in (("this tree", here), (a.revision, other)):
                    r = measure(tree, a.size)
                    runs[name].append(r)
                    print(f"round {i + 1}: {name:>10}: forward {r['forward'] * 1e3:6.2f} ms, "
                          f"gradient {r['grad'] * 1e3:6.2f} ms", flush=True)
        finally:
            subprocess.run(["git", "-C", here, "worktree", "remove", "--force", other], check=False,
                           capture_output=True)
    base = runs[a.revision]
    for name, rs in runs.items():
        for key in ("forward", "grad"):
            v = [r[key] * 1e3 for r in rs]
            print(f"{name:>10} {key:8}: best {min(v):6.2f} ms, median {statistics.median(v):6.2f} ms")
    for key in ("forward", "grad"):
        best = min(r[key] for r in runs["this tree"]) / min(r[key] for r in base)
        med = statistics.median(r[key] for r in runs["this tree"]) / statistics.median(r[key] for r in base)
        print(f"this tree / {a.revision} {key}: best {best:.3f}, median {med:.3f}")


if __name__ == "__main__":
    main()
