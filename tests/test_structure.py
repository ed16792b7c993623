"""One-way structure: ``jaxcaustics`` never imports ``inverse``; ``inverse`` and the examples use
only public ``jaxcaustics`` names and ``jaxcaustics.internal``; the inverse commands reach the
one ``jaxcaustics`` console script through entry points."""

import ast
import pathlib
import subprocess
import sys
from importlib.metadata import entry_points

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _imports(path):
    """``(module, names)`` of every import statement in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, ()) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            out.append((node.module, tuple(a.name for a in node.names)))
    return out


def _private_jaxcaustics(path):
    bad = []
    for module, names in _imports(path):
        parts = module.split(".")
        if parts[0] != "jaxcaustics":
            continue
        if len(parts) > 1 and parts[1] != "internal" and parts[1].startswith("_"):
            bad.append(module)
        bad += [f"{module}.{n}" for n in names if n.startswith("_")]
    src = path.read_text()
    bad += [f"jc.{w.split('.')[1].split('(')[0]}" for w in src.split() if w.startswith("jc._")]
    return bad


@pytest.mark.parametrize("path", sorted((ROOT / "jaxcaustics").glob("*.py")), ids=lambda p: p.name)
def test_jaxcaustics_never_imports_inverse(path):
    assert not [m for m, _ in _imports(path) if m.split(".")[0] == "inverse"]


_OWNED_ELSEWHERE = {}  # inverse files allowed a private import for now (none)


def _inverse_files():
    for p in sorted((ROOT / "inverse").glob("*.py")) + sorted((ROOT / "examples").glob("*.py")):
        reason = _OWNED_ELSEWHERE.get(p.name) if p.parent.name == "inverse" else None
        yield pytest.param(p, id=f"{p.parent.name}/{p.name}", marks=[pytest.mark.xfail(strict=True, reason=reason)] if reason else [])


@pytest.mark.parametrize("path", list(_inverse_files()))
def test_inverse_and_examples_use_public_names_or_internal(path):
    assert _private_jaxcaustics(path) == []


def test_inverse_commands_are_entry_points():
    eps = {ep.name: ep.value for ep in entry_points(group="jaxcaustics.commands")}
    assert eps == {
        "fit": "inverse.cli:register_fit",
        "fit-vortex": "inverse.cli:register_fit_vortex",
        "bench": "inverse.cli:register_bench",
    }, "reinstall after changing entry points: pip install -e ."


def test_render_does_not_import_inverse_and_fit_does():
    code = (
        "import sys\n"
        "from jaxcaustics.cli import main\n"
        "assert main(['render', '--help']) == 0 and 'inverse' not in sys.modules\n"
        "assert main(['bench', '--help']) == 0 and 'inverse' in sys.modules\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert "--inverse" in p.stdout and "--no-mitsuba" in p.stdout  # bench --inverse, registered by inverse
