"""The NaN/inf guard: a plugin's NaN stops the run with one line naming it; the game's pieces."""

from __future__ import annotations

import pytest
import torch

from adversarial.cli import train_main
from adversarial.errors import NonFiniteError, TrainingError
from adversarial.game import frozen
from adversarial.policies import (
    AttackerEnvironment,
    AttackerPopulation,
    Defender,
    DefenderController,
)
from adversarial.profiles import Scripted, constant
from adversarial.registry import register, unregister
from adversarial.rollout import StackedEnvironment, rollout
from adversarial.training import Progress, Trainer
from tests.adversarial.conftest import FAST
from tests.adversarial.toy import DoubleIntegrator


class LateNaN(DoubleIntegrator):
    """The toy whose velocity becomes NaN from t = 0.3 on (after the conformance check's steps)."""

    def step(self, state, u_a, u_e, t):
        nxt = super().step(state, u_a, u_e, t)
        if t >= 0.3 - 1e-9:
            nxt = torch.stack([nxt[:, 0], nxt[:, 1] * float("nan")], dim=1)
        return nxt


class BadSignal(DoubleIntegrator):
    def signal_values(self, trajectory):
        out = super().signal_values(trajectory)
        return {**out, "v": out["v"] / (out["x"] - out["x"])}  # 0 / 0


def _pd(system):
    return system.baselines()["pd"]


def test_a_nan_state_names_plugin_step_and_component():
    system = LateNaN(dt=0.05)
    env = Scripted(system, "attacker", {"w": constant(0.1)})
    with pytest.raises(NonFiniteError, match=r"^plugin 'toy': step produced a non-finite state "
                                             r"v = nan at sample 7 .* in a test$"):
        rollout(system, _pd(system), env, torch.zeros(3, 2), 10, where="in a test")
    rollout(system, _pd(system), env, torch.zeros(3, 2), 6)  # fine before t = 0.3


def test_a_nan_signal_is_named():
    system = BadSignal(dt=0.05)
    trainer = Trainer(system, _spec(), _cfg())
    with pytest.raises(NonFiniteError, match=r"signal_values gave a non-finite signal v = (nan|inf|-inf) at sample 0 .*attacker phase at iteration 1"):
        trainer.train()


def test_a_scripted_player_nan_is_the_plugins_and_a_network_nan_is_divergence():
    system = DoubleIntegrator(dt=0.05)
    env = Scripted(system, "attacker", {"w": constant(0.1)})
    env.profiles[0].level = float("nan")  # a broken scripted environment
    with pytest.raises(NonFiniteError, match=r"attacker player Scripted gave a non-finite action w"):
        rollout(system, _pd(system), env, torch.zeros(2, 2), 3)
    pop = AttackerPopulation(system, 2, generator=torch.Generator().manual_seed(0))
    stacked = StackedEnvironment([(AttackerEnvironment(pop), 2), (env, 2)])
    with pytest.raises(NonFiniteError, match="Scripted"):  # blamed on the part that produced it
        rollout(system, _pd(system), stacked, torch.zeros(4, 2), 3, generator=torch.Generator())
    defender = Defender(system, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        defender.net.weights[0].fill_(float("nan"))
    with pytest.raises(TrainingError, match=r"trained defender network's action a = nan .* diverged"):
        rollout(system, DefenderController(defender), AttackerEnvironment(pop), torch.zeros(2, 2), 3,
                generator=torch.Generator())


def _spec():
    from stl.spec import load_spec

    return load_spec(DoubleIntegrator.default_spec)


def _cfg(*extra):
    from adversarial.config import resolve_config

    return resolve_config(plugin_defaults=DoubleIntegrator.default_hparams, overrides=[*FAST, *extra])


def test_training_names_the_phase_and_iteration(tmp_path):
    trainer = Trainer(LateNaN(dt=0.05), _spec(), _cfg("H=5", "H_max=10", "curriculum_fraction=1"), tmp_path)
    # the horizon grows 5 -> 10 over 4 iterations: a rollout first reaches step 7 at iteration 2
    with pytest.raises(NonFiniteError, match=r"at sample 7 .*in the attacker phase at iteration 2 \(step 1\)$"):
        trainer.train()
    assert trainer.defender.net.weights[0].requires_grad  # the phase's freeze was undone


def test_advtrain_exits_2_with_one_line(tmp_path, capsys):
    register("late-nan", LateNaN)
    try:
        sets = [a for s in [*FAST, "H=10"] for a in ("--set", s)]
        code = train_main(["--plugin", "late-nan", "--no-progress", *sets, "--out", str(tmp_path / "r")])
    finally:
        unregister("late-nan")
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("advtrain: error: plugin 'toy': step produced")
    assert "attacker phase at iteration 1" in err


def test_frozen_restores_flags_when_the_body_raises():
    a, b = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    b.bias.requires_grad_(False)
    with pytest.raises(RuntimeError), frozen(a, b):
        assert not any(p.requires_grad for p in [*a.parameters(), *b.parameters()])
        raise RuntimeError("a step failed")
    assert a.weight.requires_grad and a.bias.requires_grad and b.weight.requires_grad
    assert not b.bias.requires_grad


def test_progress_off_a_terminal_writes_few_lines(tmp_path):
    import io

    stream = io.StringIO()
    Trainer(DoubleIntegrator(dt=0.05), _spec(), _cfg("iterations=6")).train(
        callbacks=[Progress(stream, every=3600)])
    lines = stream.getvalue().splitlines()
    assert lines == [lines[-1]] and lines[0].startswith("iteration 6/6: J ")  # only the last


def test_an_action_outside_its_box_is_the_plugins():
    from adversarial.errors import PluginError

    class Unclipped(DoubleIntegrator.baselines(DoubleIntegrator())["pd"].__class__):
        def act(self, state, obs, step, memory):
            return torch.full((state.shape[0], 1), 2.0, dtype=state.dtype), memory

    system = DoubleIntegrator(dt=0.05)
    env = Scripted(system, "attacker", {"w": constant(0.1)})
    with pytest.raises(PluginError, match=r"defender player Unclipped left its action box: a = 2 "
                                          r"outside \[-1, 1\] at sample 0"):
        rollout(system, Unclipped(), env, torch.zeros(2, 2), 3)
