"""advsweep's bad input: one line on stderr, exit status 2, before Ray starts."""

from __future__ import annotations

import pytest

from adversarial.sweep.cli import _verdict, main
from tests.sweep.conftest import SETS


@pytest.mark.parametrize("args, needle", [
    ([], "give --space SPACE.toml"),
    (["--space", "no/such.toml"], "search space not found: no/such.toml"),
    (["--seeds", "0"], "--seeds 0: expected an integer >= 1"),
    (["--seeds", "2", "--set", "batchsize=3"], "unknown hyperparameter 'batchsize'"),
    (["--seeds", "2", "--cpus-per-trial", "0"], "--cpus-per-trial must be > 0"),
])
def test_bad_input(registered_toy, capsys, args, needle):
    assert main(["--plugin", "toy", *SETS, *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("advsweep: error:") and needle in err and len(err.splitlines()) == 1


def test_unknown_plugin_and_weights(registered_toy, tmp_path, capsys):
    assert main(["--plugin", "toyy", "--seeds", "2"]) == 2
    assert "did you mean 'toy'" in capsys.readouterr().err
    space = tmp_path / "s.toml"
    space.write_text("[space.weights]\nvelocity = { range = [1, 2] }\n")
    assert main(["--plugin", "toy", "--space", str(space)]) == 2
    assert "no such requirement" in capsys.readouterr().err


def test_resume_needs_a_sweep_directory(tmp_path, capsys):
    assert main(["--resume", str(tmp_path)]) == 2
    assert "is not a sweep directory" in capsys.readouterr().err


def test_verdict_reports_ties_as_ties():
    def s(lo, hi):
        return {"n": 3, "ci_low": lo, "ci_high": hi}

    assert _verdict(s(0.9, 1.0), s(0.5, 0.8)).startswith("the best configuration is better")
    assert _verdict(s(0.7, 1.0), s(0.5, 0.8)).startswith("tie")
    assert "too few seeds" in _verdict({"n": 1}, s(0, 1))


def test_an_internal_error_is_one_line_with_exit_3(registered_toy, monkeypatch, capsys):
    import adversarial.sweep.cli as cli

    def broken(*_):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "_run", broken)
    monkeypatch.delenv("STL_ADVERSARIAL_DEBUG", raising=False)
    assert main(["--plugin", "toy", "--seeds", "2"]) == 3
    err = capsys.readouterr().err
    assert err.startswith("advsweep: internal error on --plugin toy --seeds 2: RuntimeError: a bug")
    assert len(err.splitlines()) == 1
