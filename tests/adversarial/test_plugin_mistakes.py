"""Typical plugin-author mistakes, made on the thermostat plugin: each is one line, exit 2, before
any training (no run directory is created), from ``advtrain``, ``adveval`` and ``--check-plugin``.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from adversarial.cli import eval_main, train_main
from adversarial.registry import register, unregister
from tests.adversarial.conftest import FAST
from tests.adversarial.thermostat import Thermostat

SETS = [a for s in FAST for a in ("--set", s)]


class WrongShape(Thermostat):
    def step(self, state, u_a, u_e, t):
        return super().step(state, u_a, u_e, t)[:, :2]


class IndexesAMissingAction(Thermostat):
    def step(self, state, u_a, u_e, t):
        return super().step(state, u_a + u_a[:, 1, None], u_e, t)  # there is one defender action


class TransposedInitial(Thermostat):
    def sample_initial(self, n, generator, split="train", dtype=torch.float32):
        return super().sample_initial(n, generator, split, dtype).T


class TransposedStep(Thermostat):
    def step(self, state, u_a, u_e, t):
        return super().step(state, u_a, u_e, t).T


class MissingSignal(Thermostat):
    def signal_values(self, trajectory):
        return {"temp": trajectory[..., 0], "wall": trajectory[..., 1]}


class NumpyStep(Thermostat):
    def step(self, state, u_a, u_e, t):
        s, a, e = (np.asarray(x) for x in (state, u_a, u_e))  # raises: they require grad
        return torch.from_numpy(s + a + e)


class NumpyDetachedStep(Thermostat):
    def step(self, state, u_a, u_e, t):
        s, a, e = (x.detach().numpy() for x in (state, u_a, u_e))
        nxt = s.copy()
        nxt[:, 2] += (a[:, 0] - s[:, 2]) / self.params.tau
        nxt[:, 0] += self.params.power * s[:, 2] - 0.02 * (s[:, 0] - e[:, 0])
        return torch.from_numpy(nxt)


class NumpyResult(Thermostat):
    def step(self, state, u_a, u_e, t):
        return super().step(state, u_a, u_e, t).detach().numpy()


class DetachedAction(Thermostat):
    def step(self, state, u_a, u_e, t):
        return super().step(state, u_a.detach(), u_e, t)


class ItemOnAction(Thermostat):
    def step(self, state, u_a, u_e, t):
        window = u_e[:, 1].mean().item()  # the whole batch gets one plain float
        return super().step(state, u_a, torch.stack([u_e[:, 0], u_e[:, 0] * 0 + window], dim=1), t)


class ItemOnBatch(Thermostat):
    def step(self, state, u_a, u_e, t):
        return super().step(state, u_a * u_a.item(), u_e, t)


class NumpySignals(Thermostat):
    def signal_values(self, trajectory):
        return {k: v.detach().numpy() for k, v in super().signal_values(trajectory).items()}


class DtInHparams(Thermostat):
    default_hparams = {**Thermostat.default_hparams, "dt": 1.0}


class OutOfBoxBaseline(Thermostat):
    def baselines(self):
        from tests.adversarial.thermostat import Weather

        return {"too_much": Weather(2.0, 0.0)}  # two actions where one is declared


MISTAKES = [
    (WrongShape, "step has shape [8, 2], expected [8, 3]"),
    (IndexesAMissingAction, "step raised IndexError: index 1 is out of bounds"),
    (TransposedInitial, "sample_initial(split='train', dtype=torch.float32) has shape [3, 8], "
                        "expected [8, 3]"),
    (TransposedStep, "step has shape [3, 8], expected [8, 3]"),
    (MissingSignal, "signal_values lacks ['valve']"),
    (NumpyStep, "step raised RuntimeError: Can't call numpy() on Tensor that requires grad"),
    (NumpyDetachedStep, "step returns a tensor with no gradient: it cuts the graph"),
    (NumpyResult, "step returned ndarray, expected a tensor"),
    (DetachedAction, "no gradient reaches u_a through step"),
    (ItemOnAction, "gradient of step with respect to u_e[:, 1] ('window') is zero for all 8"),
    (ItemOnBatch, "step raised RuntimeError: a Tensor with 8 elements cannot be converted to Scalar"),
    (NumpySignals, "signal_values()['temp'] returned ndarray, expected a tensor"),
    (DtInHparams, "declare the plugin's sampling period as its class attribute dt"),
    (OutOfBoxBaseline, "baseline 'too_much' action at step 0 has shape [8, 2], expected [8, 1]"),
]


@pytest.fixture
def thermostat():
    register("thermostat", Thermostat)
    yield
    unregister("thermostat")


def _one_line(capsys, prog, needle):
    err = capsys.readouterr().err
    assert err.startswith(f"{prog}: error: plugin 'thermostat': "), err
    assert needle in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_the_thermostat_conforms_and_trains_in_minutes(thermostat, tmp_path, capsys):
    assert train_main(["--check-plugin", "thermostat"]) == 0
    assert "plugin 'thermostat' conforms" in capsys.readouterr().out
    out = tmp_path / "run"
    assert train_main(["--plugin", "thermostat", "--no-progress", "--out", str(out), *SETS]) == 0
    assert (out / "report.json").exists()


@pytest.mark.parametrize("cls, needle", MISTAKES, ids=[c.__name__ for c, _ in MISTAKES])
def test_each_mistake_is_one_line_before_training(tmp_path, capsys, cls, needle):
    register("thermostat", cls)
    try:
        out = tmp_path / "run"
        assert train_main(["--plugin", "thermostat", "--no-progress", "--out", str(out), *SETS]) == 2
        _one_line(capsys, "advtrain", needle)
        assert not out.exists()  # nothing was trained or written
        assert train_main(["--check-plugin", "thermostat"]) == 2
        _one_line(capsys, "advtrain", needle)
    finally:
        unregister("thermostat")


def test_adveval_checks_the_plugin_too(thermostat, tmp_path, capsys):
    out = tmp_path / "run"
    assert train_main(["--plugin", "thermostat", "--no-progress", "--no-eval", "--out", str(out),
                       *SETS, "--set", "iterations=1"]) == 0
    register("thermostat", MissingSignal)  # the plugin was edited since
    assert eval_main([str(out)]) == 2
    _one_line(capsys, "adveval", "signal_values lacks ['valve']")
    assert not (out / "report.json").exists()
