"""Training runs under garbage values, damaged run directories and faults (issue 14, "Training
runs"): one line and a documented exit status each, never a traceback, a damaged file or a lost
checkpoint.
"""

from __future__ import annotations

import errno
import json
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from adversarial import training
from adversarial.cli import eval_main, train_main
from adversarial.training import CHECKPOINT, METRICS, MetricsLog
from tests.adversarial.conftest import FAST

SETS = [a for s in FAST for a in ("--set", s)]  # 4 iterations, a checkpoint every 2
REPO = Path(__file__).resolve().parents[2]


def _train(*args: str) -> int:
    return train_main(["--plugin", "toy", "--no-progress", *SETS, *args])


def _line(capsys, status_prog: str = "advtrain") -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"{status_prog}:"), err
    return err


def _temporaries(run: Path) -> list[str]:
    return [p.name for p in run.iterdir() if p.name.startswith(".")]


def _iteration(run: Path) -> int:
    return torch.load(run / CHECKPOINT, weights_only=True)["iteration"]


@pytest.fixture
def run(registered_toy, tmp_path) -> Path:
    """A finished 4-iteration toy run without evaluation."""
    out = tmp_path / "run"
    assert _train("--out", str(out), "--no-eval") == 0
    return out


# --- garbage values: one line, exit 2, before training ----------------------------------------


@pytest.mark.parametrize("args, needle", [
    (["--seed", "99999999999999999999999"], "seed = 99999999999999999999999: expected an integer in"),
    (["--set", "seed=-1"], "seed = -1: expected an integer in"),
    (["--set", "temperature=inf"], "temperature = inf: expected None or a positive finite number"),
    (["--set", "temperature=nan"], "temperature = nan"),
    (["--set", "attacker_bias_spread=1e308"], "attacker_bias_spread = 1e+308: expected a number in [0, 100]"),
    (["--set", "lr_defender=inf"], "lr_defender = inf: expected a positive number"),
    (["--set", "device=gpu"], "device = 'gpu': expected 'cpu', 'cuda' or 'cuda:N'"),
])
def test_garbage_values_exit_2(registered_toy, tmp_path, capsys, args, needle):
    out = tmp_path / "run"
    assert _train("--out", str(out), *args) == 2
    assert needle in _line(capsys)
    assert not out.exists()


@pytest.mark.parametrize("args", [["--device", "cuda"], ["--set", "device=cuda:0"]])
def test_cuda_without_cuda_exits_2(registered_toy, tmp_path, capsys, monkeypatch, args):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert _train("--out", str(tmp_path / "run"), *args) == 2
    assert "CUDA is not available here" in _line(capsys)


def test_a_missing_gpu_index_exits_2(registered_toy, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    assert _train("--out", str(tmp_path / "run"), "--device", "cuda:3") == 2
    assert "device = 'cuda:3': this machine has 1 GPU(s)" in _line(capsys)


# --- damaged run directories: one line, exit 2 ---------------------------------------------


@pytest.mark.parametrize("content", [{"a": 1}, [1, 2, 3], {"format": 1, "iteration": 2}])
def test_a_checkpoint_of_the_wrong_structure(run, capsys, content):
    torch.save(content, run / CHECKPOINT)
    assert train_main(["--resume", str(run), "--iterations", "6", "--no-progress"]) == 2
    err = _line(capsys)
    assert "does not fit this run" in err or "checkpoint format" in err, err
    assert eval_main([str(run)]) == 2
    _line(capsys, "adveval")


@pytest.mark.parametrize("edit, needle", [
    (lambda c: c["config"].update(defender_hidden=[3]), "does not fit this run"),
    (lambda c: c.pop("plugin"), "'plugin' is missing or not a str"),
    (lambda c: c["config"].update(H="long"), "H = 'long' (config.json): expected int"),
    (lambda c: c.update(config=[1]), "'config' is missing or not a dict"),
    (lambda c: c["config"].update(bogus=1), "unknown hyperparameter 'bogus' (config.json)"),
    (lambda c: c.update(system={"params": {"mass": 2}}), "unknown toy system parameter 'mass'"),
    (lambda c: c.update(system=[]), "'system' must be an object"),
])
def test_an_edited_config_json(run, capsys, edit, needle):
    record = json.loads((run / "config.json").read_text())
    edit(record)
    (run / "config.json").write_text(json.dumps(record))
    assert train_main(["--resume", str(run), "--iterations", "6", "--no-progress"]) == 2
    assert needle in _line(capsys)


def test_a_config_json_that_is_not_json(run, capsys):
    (run / "config.json").write_text('{"plugin": "toy", ')
    assert eval_main([str(run)]) == 2
    assert "config.json: invalid JSON" in _line(capsys, "adveval")


def test_a_truncated_last_metrics_line_is_tolerated(run):
    with (run / METRICS).open("a") as f:
        f.write('{"iteration": 5, "J_att')  # what a kill during the write leaves
    assert train_main(["--resume", str(run), "--iterations", "6", "--no-progress"]) == 0
    lines = (run / METRICS).read_text().splitlines()
    assert [json.loads(ln)["iteration"] for ln in lines] == [1, 2, 3, 4, 5, 6]
    with (run / METRICS).open("a") as f:
        f.write('{"iteration"')
    assert eval_main([str(run)]) == 0


def test_an_edited_spec_is_refused_unless_a_new_run_is_asked_for(run, tmp_path, capsys):
    spec = run / "spec.stl"
    original = spec.read_text()
    spec.write_text(original.replace("xmax = 1", "xmax = 5"))
    assert train_main(["--resume", str(run), "--iterations", "6", "--no-progress"]) == 2
    assert "spec.stl was edited after the run recorded it" in _line(capsys)
    assert eval_main([str(run)]) == 2
    assert "--new-run NEW_DIR" in _line(capsys, "adveval")
    assert _iteration(run) == 4

    new = tmp_path / "forked"
    assert train_main(["--resume", str(run), "--new-run", str(new), "--iterations", "6",
                       "--no-progress", "--no-eval"]) == 0
    record = json.loads((new / "config.json").read_text())
    assert record["parent"]["run"] == str(run) and record["parent"]["iteration"] == 4
    assert (new / "spec.stl").read_text() == spec.read_text() and _iteration(new) == 6
    assert _iteration(run) == 4  # the parent run is untouched
    assert train_main(["--resume", str(run), "--new-run", str(new)]) == 2
    assert "exists and is not empty" in _line(capsys)


def test_out_never_writes_through_a_symlink(registered_toy, tmp_path, capsys):
    victim = tmp_path / "precious.txt"
    victim.write_text("keep me\n")
    out = tmp_path / "run"
    out.mkdir()
    (out / "spec.stl").symlink_to(victim)
    assert _train("--out", str(out)) == 2
    assert "spec.stl is a symbolic link" in _line(capsys)
    assert victim.read_text() == "keep me\n"


# --- faults mid-run: the previous checkpoint survives, no temporary file is left --------------


def _fail_on_call(n: int, exc: BaseException):
    """An atomic_write for checkpoints that works ``n - 1`` times, then writes half a file and
    raises ``exc`` (what a full disk or a Ctrl-C in the middle of the write does)."""
    real, calls = training.atomic_write, []

    def write(path, writer, **kwargs):
        calls.append(1)
        if len(calls) < n:
            return real(path, writer, **kwargs)

        def half(tmp):
            Path(tmp).write_bytes(b"PK\x03\x04 half a checkpoint")
            raise exc

        return real(path, half, **kwargs)

    return write


@pytest.mark.parametrize("exc, status, needle", [
    (OSError(errno.ENOSPC, "No space left on device"), 2, "No space left on device; the last "
                                                           "checkpoint (iteration 2) is intact"),
    (OSError(errno.EROFS, "Read-only file system"), 2, "Read-only file system"),
    (KeyboardInterrupt(), 130, "interrupted; the last checkpoint is"),  # a second Ctrl-C
])
def test_a_failed_checkpoint_write_keeps_the_previous_one(registered_toy, tmp_path, capsys,
                                                          monkeypatch, exc, status, needle):
    monkeypatch.setattr(training, "atomic_write", _fail_on_call(2, exc))  # the second checkpoint
    out = tmp_path / "run"
    assert _train("--out", str(out)) == status
    assert needle in _line(capsys)
    assert _temporaries(out) == [] and _iteration(out) == 2
    monkeypatch.undo()
    assert train_main(["--resume", str(out), "--no-progress", "--no-eval"]) == 0  # and it resumes


def test_a_full_disk_for_metrics_or_the_report(registered_toy, tmp_path, capsys, monkeypatch):
    def full(self, trainer, record):
        if record["iteration"] == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        MetricsLog.__dict__["_real"](self, trainer, record)

    monkeypatch.setattr(MetricsLog, "_real", MetricsLog.on_iteration_end, raising=False)
    monkeypatch.setattr(MetricsLog, "on_iteration_end", full)
    out = tmp_path / "run"
    assert _train("--out", str(out)) == 2
    assert "cannot write " in (err := _line(capsys)) and "metrics.jsonl: No space left" in err
    assert _iteration(out) == 2
    monkeypatch.undo()

    import adversarial.report

    def no_space(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", "report.md")

    monkeypatch.setattr(adversarial.report, "write_report", no_space)
    assert eval_main([str(out)]) == 2
    assert "cannot write report.md: No space left on device" in _line(capsys, "adveval")


def test_a_full_disk_while_plotting_leaves_no_temporary_file(run, capsys, monkeypatch):
    from matplotlib.figure import Figure

    def half_a_png(self, fname, *args, **kwargs):
        Path(fname).write_bytes(b"\x89PNG half")
        raise OSError(errno.ENOSPC, "No space left on device", str(fname))

    monkeypatch.setattr(Figure, "savefig", half_a_png)
    assert eval_main([str(run)]) == 2
    assert "No space left on device" in _line(capsys, "adveval")
    assert [p for p in run.rglob(".*") if p.is_file()] == []


def test_a_second_ctrl_c_during_an_iteration_exits_130(registered_toy, tmp_path, capsys, monkeypatch):
    real = training.Trainer._iteration

    def twice(self, it):
        if it == 2:
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)
        return real(self, it)

    monkeypatch.setattr(training.Trainer, "_iteration", twice)
    out = tmp_path / "run"
    assert _train("--out", str(out)) == 130
    assert "interrupted" in _line(capsys)
    assert _temporaries(out) == [] and _iteration(out) == 2


@pytest.mark.slow  # a subprocess: imports torch again
def test_ulimit_f_during_a_checkpoint_write(run):
    """A real file-size limit: the write fails (EFBIG), the previous checkpoint stays whole."""
    before = (run / CHECKPOINT).read_bytes()
    limit = len(before) // 2
    code = ("import sys; from adversarial.registry import register; "
            "from tests.adversarial.toy import DoubleIntegrator; register('toy', DoubleIntegrator); "
            "from adversarial.cli import train_main; "
            f"sys.exit(train_main(['--resume', {str(run)!r}, '--iterations', '6', '--no-progress']))")
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit)))
    assert proc.returncode == 2, proc.stderr
    assert "File too large" in proc.stderr and "Traceback" not in proc.stderr
    assert (run / CHECKPOINT).read_bytes() == before and _temporaries(run) == []


# --- unexpected errors: exit 3, one line, the traceback on request ---------------------------


def _boom(*args, **kwargs):
    raise ZeroDivisionError("injected fault")


def test_an_internal_error_exits_3(run, capsys, monkeypatch):
    import adversarial.evaluation

    monkeypatch.setattr(adversarial.evaluation, "evaluate", _boom)
    assert eval_main([str(run)]) == 3
    err = _line(capsys, "adveval")
    assert "internal error on " in err and "ZeroDivisionError: injected fault" in err
    assert "--debug" in err
    assert eval_main([str(run), "--debug"]) == 3
    assert "Traceback" in capsys.readouterr().err
    monkeypatch.setenv("STL_ADVERSARIAL_DEBUG", "1")
    assert train_main(["--resume", str(run), "--iterations", "4", "--no-progress"]) == 3
    assert "Traceback" in capsys.readouterr().err
