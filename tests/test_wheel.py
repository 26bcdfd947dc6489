"""The wheel works outside the source tree.

Build the wheel from a copy of the tracked files, install it (not editable) in a fresh virtual
environment without system site packages, and from a folder outside the source tree run
``stl check`` and ``advtrain --plugin platoon`` with its default spec (which must come from the
package data, not from the source tree). torch is installed first, pinned to the version this
suite runs on (``STL_ADVERSARIAL_WHEEL_TORCH`` overrides the requirement), so that pip never
resolves another build.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
SOURCES = ("stl", "adversarial", "plugins", "specs")


def _tracked_copy(dest: Path) -> None:
    """The files git tracks (plus untracked, not ignored ones), without build outputs."""
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, check=True,
                         capture_output=True, text=True).stdout.split("\n")
    for rel in filter(None, out):
        src = REPO / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


def _run(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"
    proc = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{args}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.mark.slow
def test_the_wheel_works_from_a_fresh_venv(tmp_path: Path) -> None:
    src, dist, work = tmp_path / "src", tmp_path / "dist", tmp_path / "work"
    for d in (src, dist, work):
        d.mkdir()
    _tracked_copy(src)
    _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
          "-w", str(dist), str(src)], cwd=tmp_path)
    [wheel] = dist.glob("stl_adversarial-*.whl")

    names = set(zipfile.ZipFile(wheel).namelist())
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))}
    assert tops == {"stl", "adversarial", "stl_adversarial_plugins"}  # never a bare "plugins"
    assert "stl_adversarial_plugins/specs/platoon.stl" in names
    assert "stl_adversarial_plugins/specs/platoon-energy.stl" in names
    assert {"stl_adversarial_plugins/data/efficiency_map.csv",
            "stl_adversarial_plugins/data/torque_limit.csv"} <= names  # the powertrain tables
    installed = {"plugins": "stl_adversarial_plugins", "specs": "stl_adversarial_plugins/specs"}
    for top in SOURCES:  # every source file is in the wheel (a package missing from pyproject)
        for f in (REPO / top).rglob("*"):
            if f.is_file() and f.suffix in (".py", ".lark", ".stl") and "__pycache__" not in f.parts:
                rel = f.relative_to(REPO / top).as_posix()
                assert f"{installed.get(top, top)}/{rel}" in names, f"{top}/{rel} is not in the wheel"

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], cwd=tmp_path)
    py = venv / "bin" / "python"
    torch_req = os.environ.get("STL_ADVERSARIAL_WHEEL_TORCH", f"torch=={torch.__version__}")
    _run([str(py), "-m", "pip", "install", "-q", "--no-compile", torch_req], cwd=tmp_path)
    _run([str(py), "-m", "pip", "install", "-q", "--no-compile", f"{wheel}[train]"], cwd=tmp_path)

    # From outside the source tree: nothing may be found there.
    check = _run([str(py), "-c", "import importlib.util, stl_adversarial_plugins as p; "
                  "print(importlib.util.find_spec('plugins'), p.__file__)"], cwd=work)
    assert check.stdout.startswith("None ") and str(venv) in check.stdout

    trace = work / "trace.csv"
    trace.write_text("time,d\n0,4\n0.05,5\n0.1,6\n")
    out = _run([str(venv / "bin" / "stl"), "check", "G(d >= 2 & d <= 10)", str(trace)], cwd=work)
    assert "SATISFIED" in out.stdout

    tiny = ["--set", "iterations=1", "--set", "H=10", "--set", "H_max=none", "--set", "batch_size=8",
            "--set", "n_test=8", "--set", "H_test=20", "--set", "eval_attacker_steps=0",
            "--set", "attackers=1"]
    _run([str(venv / "bin" / "advtrain"), "--plugin", "platoon", "--out", "run", "--no-progress",
          *tiny], cwd=work)
    assert (work / "run" / "spec.stl").read_text() == (REPO / "specs" / "platoon.stl").read_text()
    assert (work / "run" / "report.json").is_file()
