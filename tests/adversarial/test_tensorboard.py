"""advtrain --tensorboard: the training metrics as TensorBoard scalars, one step per iteration."""

from __future__ import annotations

from adversarial.cli import train_main
from tests.adversarial.conftest import FAST

SETS = [a for s in FAST for a in ("--set", s)]


def test_tensorboard_log(registered_toy, tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    log = tmp_path / "tb"
    assert train_main(["--plugin", "toy", "--no-progress", "--no-eval", *SETS,
                       "--out", str(tmp_path / "run"), "--tensorboard", str(log)]) == 0
    events = EventAccumulator(str(log))
    events.Reload()
    assert {"train/J_defender", "train/J_attacker", "train/satisfied", "train/H"} <= set(
        events.Tags()["scalars"])
    assert [e.step for e in events.Scalars("train/J_defender")] == [1, 2, 3, 4]


def test_tensorboard_missing_is_one_line(registered_toy, tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # as if not installed
    assert train_main(["--plugin", "toy", "--no-progress", *SETS, "--out", str(tmp_path / "run"),
                       "--tensorboard", str(tmp_path / "tb")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("advtrain: error: --tensorboard needs the tensorboard package")
