"""Report files: JSON schema, markdown, plots, and scenario CSVs that `stl check` accepts."""

from __future__ import annotations

import json

import pytest

from adversarial.evaluation import evaluate
from adversarial.report import write_report
from adversarial.training import METRICS, Trainer


@pytest.fixture
def report_dir(toy, toy_spec, fast_config, tmp_path):
    trainer = Trainer(toy, toy_spec, fast_config(), tmp_path)
    result = trainer.train()
    ev = evaluate(toy, toy_spec, trainer.defender, trainer.attacker, trainer.config)
    metrics = [json.loads(ln) for ln in (tmp_path / METRICS).read_text().splitlines()]
    write_report(tmp_path, toy, ev, train_seconds=result.train_seconds,
                 iterations=result.iterations, metrics=metrics)
    return tmp_path


def test_report_json_schema(report_dir):
    report = json.loads((report_dir / "report.json").read_text())
    assert set(report) >= {"train_seconds", "iterations", "evaluation", "certification",
                           "falsification", "scenarios", "plots"}
    assert isinstance(report["train_seconds"], float) and report["iterations"] == 4
    assert set(report["certification"]) == {"viable", "lost", "undetermined"}
    for row in report["evaluation"]:
        assert set(row) == {"controller", "environment", "test_set", "requirement",
                            "satisfied_fraction", "robustness_mean", "robustness_min"}
        assert isinstance(row["satisfied_fraction"], float)


def test_files_exist(report_dir):
    md = (report_dir / "report.md").read_text()
    assert "| defender | attacker | all | position |" in md
    for name in ("trajectory.png", "training.png", "scatter_position.png", "scatter_speed.png"):
        assert (report_dir / "plots" / name).stat().st_size > 1000
    assert sorted(p.name for p in (report_dir / "scenarios").iterdir()) == [
        "defender-1.csv", "defender-2.csv", "pd-1.csv", "pd-2.csv"]
    assert not list(report_dir.rglob(".*tmp*"))


def test_scenarios_pass_through_stl_check(report_dir, capsys):
    from stl.cli import main

    report = json.loads((report_dir / "report.json").read_text())
    spec = str(report_dir.parent / "toy.stl")
    from tests.adversarial.toy import DoubleIntegrator

    spec = str(DoubleIntegrator.default_spec)
    for s in report["scenarios"]:
        status = main(["check", spec, str(report_dir / s["file"]), "--json"])
        out = json.loads(capsys.readouterr().out)
        assert status == (0 if out["satisfied"] else 1)
        violated = {r["name"] for r in out["requirements"] if not r["satisfied"]}
        # stl check scores each requirement at t = 0 only: what it flags is a subset of G over time.
        assert violated <= set(s["violated"])
