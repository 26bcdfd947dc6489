"""advtrain / adveval: exit codes, run directory, one-line errors."""

from __future__ import annotations

import json

import pytest

from adversarial.cli import eval_main, train_main
from tests.adversarial.conftest import FAST

SETS = [a for s in FAST for a in ("--set", s)]
RUN_FILES = {"config.json", "spec.stl", "checkpoint.pt", "metrics.jsonl", "report.json", "report.md",
             "plots", "scenarios"}


def _train(*args):
    return train_main(["--plugin", "toy", "--no-progress", *SETS, *args])


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err
    first = err.splitlines()[0]
    assert first.startswith("advtrain: error:") or first.startswith("adveval: error:"), err
    for n in needles:
        assert n in err, err
    assert "Traceback" not in err
    return err


def test_train_writes_the_run_directory(registered_toy, tmp_path, capsys):
    out = tmp_path / "run"
    assert _train("--out", str(out), "--seed", "3") == 0
    assert RUN_FILES <= {p.name for p in out.iterdir()}
    stdout = capsys.readouterr().out
    assert f"report: {out / 'report.md'}" in stdout and "defender" in stdout
    config = json.loads((out / "config.json").read_text())
    assert config["plugin"] == "toy" and config["seed"] == 3 and config["config"]["batch_size"] == 8
    assert set(config["versions"]) == {"python", "torch", "numpy", "stl-adversarial"}
    assert config["command"][:3] == ["advtrain", "--plugin", "toy"]
    assert "require position" in (out / "spec.stl").read_text()


def test_default_run_directory(registered_toy, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _train("--no-eval") == 0
    [run] = list((tmp_path / "runs").iterdir())
    assert run.name.startswith("toy-") and (run / "checkpoint.pt").exists()


def test_resume_and_adveval(registered_toy, tmp_path, capsys):
    out = tmp_path / "run"
    assert _train("--out", str(out), "--iterations", "2", "--no-eval") == 0
    assert train_main(["--resume", str(out), "--iterations", "4", "--no-progress"]) == 0
    assert json.loads((out / "report.json").read_text())["iterations"] == 4
    assert len((out / "metrics.jsonl").read_text().splitlines()) == 4
    (out / "report.json").unlink()
    assert eval_main([str(out)]) == 0
    assert json.loads((out / "report.json").read_text())["iterations"] == 4


def test_list_plugins(registered_toy, capsys):
    assert train_main(["--list-plugins"]) == 0
    assert "toy" in capsys.readouterr().out


def test_config_file(registered_toy, tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text("iterations = 3\n")
    out = tmp_path / "run"
    assert train_main(["--plugin", "toy", "--no-progress", "--no-eval", "--out", str(out),
                       "--config", str(toml), *SETS[2:]]) == 0
    assert json.loads((out / "config.json").read_text())["config"]["iterations"] == 3


@pytest.mark.parametrize("args, needles", [
    (["--plugin", "toyy"], ["unknown plugin 'toyy'", "did you mean 'toy'"]),
    (["--plugin", "toy", "--set", "batchsize=3"], ["unknown hyperparameter 'batchsize'"]),
    (["--plugin", "toy", "--set", "H=long"], ["H = 'long'"]),
    (["--plugin", "toy", "--spec", "no/such.stl"], ["spec file not found"]),
    (["--plugin", "toy", "--config", "no/such.toml"], ["config file not found"]),
    ([], ["give --plugin NAME"]),
    (["--resume", "no/such/run"], ["not a run directory"]),
    (["--plugin", "toy", "--set", "defender_residual=true"], ["declares no defender_prior"]),
])
def test_bad_input_exits_2(registered_toy, capsys, args, needles):
    assert train_main(["--no-progress", *args]) == 2
    _one_line_error(capsys, *needles)


def test_spec_naming_unknown_signals(registered_toy, tmp_path, capsys):
    spec = tmp_path / "bad.stl"
    spec.write_text("require r: G(abs(pos) <= 1)\n")
    assert _train("--spec", str(spec), "--out", str(tmp_path / "run")) == 2
    err = _one_line_error(capsys, "unknown signal 'pos'", "bad.stl:1:")
    assert "^" in err  # the caret context under the offending name


def test_resume_refuses_new_settings_and_existing_runs(registered_toy, tmp_path, capsys):
    out = tmp_path / "run"
    assert _train("--out", str(out), "--iterations", "1", "--no-eval") == 0
    assert train_main(["--resume", str(out), "--set", "H=12"]) == 2
    _one_line_error(capsys, "only --iterations and --device may change")
    assert _train("--out", str(out)) == 2
    _one_line_error(capsys, "already holds a run")


def test_adveval_bad_dir(capsys, tmp_path):
    assert eval_main([str(tmp_path)]) == 2
    _one_line_error(capsys, "not a run directory")
