"""Report files: JSON schema, markdown, plots, and scenario CSVs that `stl check` accepts."""

from __future__ import annotations

import json

import pytest

from adversarial.evaluation import EVERY_REQUIREMENT, evaluate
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
        "defender-1.csv", "defender-2.csv", "pd-1.csv", "pd-2.csv", "spec.stl"]
    assert not list(report_dir.rglob(".*tmp*"))


def _toy_truth(csv_path):
    """The toy spec's robustness of a scenario, computed here from its definition alone.

    ``G(G[0, 0.2](abs(x) <= 1))`` over a whole trace is ``min_t (1 - |x_t|)`` (every window
    lies inside the trace or is clipped to it), ``speed`` likewise with ``1.5 - |v_t|``: no
    code of the project is involved, not even its CSV reader.
    """
    import csv

    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {"position": min(1.0 - abs(float(r["x"])) for r in rows),
            "speed": min(1.5 - abs(float(r["v"])) for r in rows)}


@pytest.mark.slow  # one `stl check` process per scenario
def test_scenarios_recheck_with_stl_check_to_the_reports_verdicts(report_dir):
    """The real `stl check` CLI, on every scenario of the run, against the report's numbers."""
    import subprocess
    import sys

    report = json.loads((report_dir / "report.json").read_text())
    assert report["scenario_spec"] == "scenarios/spec.stl" and report["scenarios"]
    spec = report_dir / report["scenario_spec"]
    for s in report["scenarios"]:
        truth = _toy_truth(report_dir / s["file"])
        assert s["requirements"] == pytest.approx(truth, rel=1e-12, abs=1e-12)
        assert set(s["violated"]) == {k for k, rho in truth.items() if rho <= 0}
        proc = subprocess.run([sys.executable, "-m", "stl", "check", str(spec),
                               str(report_dir / s["file"]), "--json"],
                              capture_output=True, text=True, timeout=120)
        out = json.loads(proc.stdout)
        # The exit status against the independent truth, not against the report.
        assert proc.returncode == (1 if min(truth.values()) <= 0 else 0), proc.stderr
        got = {r["name"]: r for r in out["requirements"]}
        assert set(got) == set(s["requirements"])
        for name, rho in s["requirements"].items():
            assert got[name]["robustness"] == pytest.approx(rho, rel=1e-12, abs=1e-12)
            assert got[name]["satisfied"] == (name not in s["violated"])


def test_report_md_leads_with_the_compact_tables(report_dir):
    md = (report_dir / "report.md").read_text()
    compact, full = md.index("## Satisfied fraction"), md.index("## Evaluation (every row)")
    assert compact < full
    assert "**position: satisfied fraction, test set 'all'**" in md
    assert "| controller | attacker | zero | push |" in md


def test_attacker_strength_per_controller(report_dir):
    """One row per controller: the attacker's falsified share beside the best scripted
    environment's, recomputed here from the evaluation rows' own definition (some requirement
    violated); the defender's row is the score's."""

    report = json.loads((report_dir / "report.json").read_text())
    rows = report["attacker_strength"]
    assert [r["controller"] for r in rows] == ["defender", "pd"]
    for r in rows:
        assert set(r) == {"controller", "states", "attacker", "network", "own", "best_scripted",
                          "scripted", "at_least_as_strong"}
        assert r["network"] is None and r["own"] is None  # no refinement in this run
        assert 0 <= r["attacker"] <= 1 and 0 <= r["scripted"] <= 1 and r["states"] > 0
        assert r["at_least_as_strong"] == (r["attacker"] >= r["scripted"])
        per_req = {x["requirement"]: x["satisfied_fraction"] for x in report["evaluation"]
                   if x["controller"] == r["controller"] and x["environment"] == "attacker"
                   and x["test_set"] == "all"}
        # The union of the violations is at least each requirement's and at most their sum.
        assert max(1 - v for v in per_req.values()) - 1e-9 <= r["attacker"] <= sum(1 - v for v in per_req.values()) + 1e-9
    md = (report_dir / "report.md").read_text()
    assert "## Attacker strength" in md and "| defender |" in md.split("## Attacker strength")[1]


def test_a_weaker_attacker_is_flagged():
    import numpy as np

    from adversarial.evaluation import Evaluation, PairResult
    from adversarial.report import _markdown

    bad, ok = np.array([-0.1, 0.2, 0.3]), np.array([-0.1, -0.2, 0.3])
    ev = Evaluation(rows=[], certification={}, codes=np.zeros(3), falsification=[], scenarios=[],
                    time=np.zeros(1), initial=None, controllers=["pd"], environments=["attacker", "runaway"],
                    pairs={("pd", "attacker"): PairResult("pd", "attacker", {"r": bad}, bad),
                           ("pd", "runaway"): PairResult("pd", "runaway", {"r": ok}, ok)})
    (row,) = ev.attacker_strength()
    assert row["best_scripted"] == "runaway" and not row["at_least_as_strong"]
    assert row["attacker"] == pytest.approx(1 / 3) and row["scripted"] == pytest.approx(2 / 3)
    md = _markdown({"plugin": "x", "iterations": 1, "train_seconds": 1.0, "evaluation": [],
                    "certification": {"viable": 0, "lost": 0, "undetermined": 3}, "falsification": [],
                    "attacker_strength": [row], "scenarios": [], "plots": []})
    assert "| pd | 0.333 | runaway 0.667 | **weaker** |" in md


def test_paired_counts_agree_with_the_satisfied_fractions(report_dir):
    """The state-by-state split of each (baseline, environment, requirement) accounts exactly for
    the two satisfied fractions' difference, and the report shows it."""
    report = json.loads((report_dir / "report.json").read_text())
    frac = {(r["controller"], r["environment"], r["requirement"]): r["satisfied_fraction"]
            for r in report["evaluation"] if r["test_set"] == "all"}
    n = report["attacker_strength"][0]["states"]
    rows = [r for r in report["paired"] if r["test_set"] == "all"]
    joint = [r for r in rows if r["requirement"] == EVERY_REQUIREMENT]
    rows = [r for r in rows if r["requirement"] != EVERY_REQUIREMENT]
    assert {(r["baseline"], r["environment"], r["requirement"]) for r in rows} == {
        k for k in frac if k[0] != "defender"}
    for r in rows:
        gap = frac["defender", r["environment"], r["requirement"]] - frac[r["baseline"], r["environment"], r["requirement"]]
        assert gap * n == pytest.approx(r["defender_only"] - r["baseline_only"], abs=1e-6)
        assert 0 < r["p_value"] <= 1
    # The joint verdict against the attacker: the falsified shares of the attacker's strength.
    rate = {r["controller"]: r["attacker"] for r in report["attacker_strength"]}
    (r,) = [r for r in joint if r["environment"] == "attacker"]
    assert (rate[r["baseline"]] - rate["defender"]) * n == pytest.approx(
        r["defender_only"] - r["baseline_only"], abs=1e-6)
    assert {r["environment"] for r in joint} == {e for _, e, _ in frac}
    md = (report_dir / "report.md").read_text()
    assert "## The defender against each baseline, state by state" in md
    assert "**position: states only the defender keeps / only the baseline keeps, test set 'all'**" in md


@pytest.mark.parametrize("a, b", [(0, 0), (0, 1), (0, 3), (2, 5), (7, 7), (1, 20), (40, 25)])
def test_mcnemar_p_is_the_exact_binomial_test(a, b):
    from math import comb

    from adversarial.evaluation import mcnemar_p

    n = a + b
    # Two-sided by the doubling rule, from the binomial probabilities themselves.
    expected = 1.0 if n == 0 else min(1.0, 2 * sum(comb(n, k) for k in range(0, min(a, b) + 1)) * 0.5**n)
    assert mcnemar_p(a, b) == pytest.approx(expected, rel=1e-12)
    assert mcnemar_p(a, b) == mcnemar_p(b, a)
    if n:
        scipy = pytest.importorskip("scipy.stats")
        assert mcnemar_p(a, b) == pytest.approx(scipy.binomtest(min(a, b), n, 0.5).pvalue, rel=1e-9)


def test_a_collapsed_training_is_reported(toy, toy_spec, fast_config, tmp_path):
    """A satisfied share that falls to 0 and stays there is a warning in report.json and .md."""
    trainer = Trainer(toy, toy_spec, fast_config())
    trainer.train()
    ev = evaluate(toy, toy_spec, trainer.defender, trainer.attacker, trainer.config)
    fell = [{"iteration": i, "satisfied": 0.8 if i <= 30 else 0.0, "J_defender": 0.0, "J_attacker": 0.0}
            for i in range(1, 41)]
    report = write_report(tmp_path, toy, ev, train_seconds=1.0, iterations=40, metrics=fell, plots=False)
    assert report["training_warnings"] == [
        "training collapsed at iteration 31: the satisfied share in training fell from 0.80 "
        "(iteration 1) to 0 and stayed there for the last 10 iterations"]
    assert "- **warning**: training collapsed at iteration 31" in (tmp_path / "report.md").read_text()
    # A share that recovers, or one that never was healthy, is no collapse.
    for metrics in ([*fell, {"iteration": 41, "satisfied": 0.1}],
                    [{"iteration": i, "satisfied": 0.3 if i <= 30 else 0.0} for i in range(1, 41)]):
        assert write_report(tmp_path, toy, ev, train_seconds=1.0, iterations=40, metrics=metrics,
                            plots=False)["training_warnings"] == []
