"""The scripts in benchmarks/ and examples/ import only names this project really has.

pytest does not collect those folders (they run for minutes), so a renamed function would break
them silently; this reads their imports without running them.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OURS = ("stl", "adversarial", "stl_adversarial_plugins", "tests", "_traces")
SCRIPTS = sorted([*ROOT.glob("benchmarks/*.py"), *ROOT.glob("examples/*.py")])


def _imports(path: Path) -> list[tuple[str, str | None, int]]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found += [(node.module, a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.Import):
            found += [(a.name, None, node.lineno) for a in node.names]
    return [f for f in found if f[0].split(".")[0] in OURS]


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_script_imports_exist(path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    for module, name, line in _imports(path):
        mod = importlib.import_module(module)
        if name is not None and name != "*":
            sub = hasattr(mod, "__path__") and importlib.util.find_spec(f"{module}.{name}")
            assert hasattr(mod, name) or sub, f"{path.name}:{line}: {module} has no {name}"


def test_scripts_are_found():
    assert len(SCRIPTS) >= 8


@pytest.mark.slow
def test_torch_ab_runs_two_checkouts_side_by_side():
    # In a subprocess: the script re-imports stl once per checkout.
    import subprocess
    import sys

    cmd = [sys.executable, str(ROOT / "benchmarks" / "stl_torch_ab.py"), f"{ROOT},{ROOT}",
           "--rounds", "1", "--batch", "2", "--length", "60"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=True).stdout
    rows = [line for line in out.splitlines() if "backward/forward" in line]
    assert len(rows) == 6 and all(str(ROOT) in line for line in rows), out
