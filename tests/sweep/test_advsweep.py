"""advsweep end to end on a local Ray: a sweep with a failing trial, a seed study, resume.

Ray starts once for the module (``local_ray``); the budgets are tiny toy runs.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from adversarial.cli import train_main
from adversarial.sweep.cli import main
from tests.sweep.conftest import SETS

pytestmark = pytest.mark.slow

SPACE = "[space]\nlr_defender = { log_range = [1e-3, 1e-2] }\n"


def _rows(out: Path) -> list[dict]:
    with (out / "leaderboard.csv").open() as f:
        return list(csv.DictReader(f))


def test_a_sweep_records_a_failing_trial_and_finishes_the_others(registered_toy, local_ray,
                                                                 tmp_path, capsys):
    space = tmp_path / "space.toml"
    space.write_text(SPACE + "attackers = { grid = [1, 0] }\n")  # no attacker: a bad configuration
    out = tmp_path / "sweep"
    assert main(["--plugin", "toy", *SETS, "--space", str(space), "--trials", "2",
                 "--search", "random", "--eval-every", "2", "--out", str(out)]) == 0
    rows = _rows(out)
    assert sorted(r["status"] for r in rows) == ["done", "done", "error", "error"]
    for r in rows:
        if r["status"] == "error":
            assert r["error"] == "ConfigError: attackers = 0: expected an integer >= 1"
            assert r["attackers"] == "0"
        else:
            assert r["attackers"] == "1" and 0 <= float(r["score"]) <= 1 and r["iterations"] == "4"
    assert [r["rank"] for r in rows[:2]] == ["1", "2"]
    assert float(rows[0]["score"]) >= float(rows[1]["score"])
    assert "failed: ConfigError: attackers = 0" in capsys.readouterr().out
    assert (out / "plots" / "influence.png").is_file()
    # The best configuration trains unchanged with advtrain, to the best trial's hyperparameters.
    again = tmp_path / "again"
    assert train_main(["--plugin", "toy", "--no-progress", "--config", str(out / "best.toml"),
                       "--out", str(again), "--no-eval"]) == 0
    best = json.loads((Path(rows[0]["run_dir"]) / "config.json").read_text())["config"]
    assert json.loads((again / "config.json").read_text())["config"] == best


def test_seeds_study(registered_toy, local_ray, tmp_path):
    out = tmp_path / "study"
    assert main(["--plugin", "toy", *SETS, "--seeds", "2", "--seed", "5", "--out", str(out)]) == 0
    result = json.loads((out / "study.json").read_text())
    assert result["seeds"] == [5, 6] and not result["failed"]
    for stats in [result["score"], result["train_seconds"], *result["rows"]]:
        assert stats["n"] == 2 and stats["min"] <= stats["mean"] <= stats["max"]
        assert stats["ci_low"] <= stats["mean"] <= stats["ci_high"]
    assert "mean [95% confidence interval] (minimum)" in (out / "study.md").read_text()
    assert (out / "study.csv").read_text().startswith("metric,controller,environment")
    # The attacker's strength, seed by seed (a check each seed must pass, never averaged).
    strength = result["strength"]
    assert sorted({(e["seed"], e["controller"]) for e in strength}) == [
        (s, c) for s in (5, 6) for c in ("defender", "pd")]
    md = (out / "study.md").read_text()
    assert "## attacker strength" in md and "| seed 5 | seed 6 |" in md


def test_resume_after_an_interruption_keeps_finished_trials(registered_toy, local_ray, tmp_path):
    space = tmp_path / "space.toml"
    space.write_text(SPACE)
    out = tmp_path / "sweep"
    argv = ["--plugin", "toy", *SETS, "--set", "iterations=60", "--space", str(space),
            "--trials", "3", "--max-concurrent", "1", "--no-early-stop", "--out", str(out)]
    code = ("import sys\nfrom adversarial.registry import register\n"
            "from tests.adversarial.toy import DoubleIntegrator\nregister('toy', DoubleIntegrator)\n"
            "from adversarial.sweep.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSTARTUP"}
    proc = subprocess.Popen([sys.executable, "-c", code, *argv, "--address", local_ray],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 120
    while not list(out.glob("trials/*/score.json")) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()[0]
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    output = proc.communicate(timeout=120)[0]
    assert proc.returncode == 130, output
    done = [p.parent for p in out.glob("trials/*/score.json")]
    assert 1 <= len(done) < 3, output
    finished = {p: p.stat().st_mtime_ns for d in done for p in (d / "score.json", d / "checkpoint.pt")}
    assert main(["--resume", str(out)]) == 0
    assert [r["status"] for r in _rows(out)] == ["done"] * 3
    assert all(p.stat().st_mtime_ns == t for p, t in finished.items())  # not run again


def test_resume_takes_only_the_saved_settings(tmp_path, capsys):
    assert main(["--resume", str(tmp_path), "--trials", "3"]) == 2
    assert "--trials cannot be given with it" in capsys.readouterr().err
