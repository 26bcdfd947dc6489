"""One trial outside Tune: the same run as advtrain, progress reports, one-line failures."""

from __future__ import annotations

import json

import pytest
import torch

from adversarial.cli import train_main
from adversarial.score import read_score
from adversarial.sweep.trial import TrialError, TrialSetup, common_argv, read_error, run_trial
from tests.adversarial.toy import DoubleIntegrator
from tests.sweep.conftest import SETS, TINY


def _setup(tmp_path, every=1):
    return TrialSetup(plugin="toy", plugin_class=DoubleIntegrator,
                      common=common_argv("toy", None, None, TINY), spec=str(DoubleIntegrator.default_spec),
                      trials_dir=str(tmp_path / "trials"), eval_every=every, progress_states=8)


def _metrics(run_dir):
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return [{k: v for k, v in json.loads(ln).items() if k != "seconds"} for ln in lines]


def test_a_trial_is_the_advtrain_run(registered_toy, tmp_path):
    reports = []
    run_trial({"lr_defender": 0.003}, _setup(tmp_path), reports.append, tmp_path / "trial")
    assert train_main(["--plugin", "toy", "--no-progress", *SETS, "--set", "lr_defender=0.003",
                       "--out", str(tmp_path / "plain")]) == 0
    trial, plain = tmp_path / "trial", tmp_path / "plain"
    # Progress scores between chunks of training change nothing: same iterations, same networks.
    assert _metrics(trial) == _metrics(plain)
    a, b = (torch.load(d / "checkpoint.pt", weights_only=True)["defender"] for d in (trial, plain))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert read_score(trial) == read_score(plain)
    assert [r["iteration"] for r in reports] == [1, 2, 3, 4]
    assert [r["final"] for r in reports] == [False, False, False, True]
    assert reports[-1]["score"] == read_score(trial).value
    command = json.loads((trial / "config.json").read_text())["command"]
    assert command[0] == "advtrain" and "lr_defender=0.003" in command


def test_a_bad_configuration_fails_in_one_line(registered_toy, tmp_path):
    with pytest.raises(TrialError) as info:
        run_trial({"h": 99}, _setup(tmp_path), lambda r: None, tmp_path / "bad")
    line = read_error(tmp_path / "bad")
    assert line == str(info.value)
    assert line.startswith("ConfigError: h = 99: expected a window of at most") and "\n" not in line


def test_searched_weights_go_into_the_run_spec(registered_toy, tmp_path):
    run_trial({"weight.position": 3.0}, _setup(tmp_path, every=0), lambda r: None, tmp_path / "w")
    assert "weight 3" in (tmp_path / "w" / "spec.stl").read_text()
