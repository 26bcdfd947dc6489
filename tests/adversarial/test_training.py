"""Training: it learns, it resumes bit for bit, it stops cleanly on NaN and on Ctrl-C."""

from __future__ import annotations

import json
import os
import signal

import pytest
import torch

from adversarial.errors import ConfigError, NonFiniteError, TrainingError
from adversarial.objective import objective
from adversarial.policies import AttackerEnvironment, DefenderController
from adversarial.rollout import rollout
from adversarial.training import CHECKPOINT, METRICS, Trainer


def _fixed_batch_J(trainer, seed=0):
    """J of the current networks on a fixed batch with fixed noise."""
    initial = trainer.system.sample_initial(64, torch.Generator().manual_seed(seed))
    with torch.no_grad():
        run = rollout(trainer.system, DefenderController(trainer.defender),
                      AttackerEnvironment(trainer.attacker), initial, trainer.config.H,
                      generator=torch.Generator().manual_seed(seed))
        return objective(trainer.spec, trainer.system.signal_values(run.states), trainer.config.h,
                         dt=trainer.system.dt).item()


def test_defender_improves_against_a_fixed_attacker(toy, toy_spec, fast_config):
    cfg = fast_config("iterations=30", "attacker_steps=0", "defender_steps=1", "lr_defender=0.03",
                      "batch_size=32", "H=20")
    trainer = Trainer(toy, toy_spec, cfg)
    attacker_before = [p.detach().clone() for p in trainer.attacker.parameters()]
    before = _fixed_batch_J(trainer)
    trainer.train()
    after = _fixed_batch_J(trainer)
    assert after > before + 0.5, (before, after)
    for p, q in zip(attacker_before, trainer.attacker.parameters()):
        assert torch.equal(p, q)  # the attacker stayed fixed


def test_attacker_lowers_J_against_a_fixed_defender(toy, toy_spec, fast_config):
    cfg = fast_config("iterations=20", "attacker_steps=1", "lr_attacker=0.05", "lr_defender=1e-12",
                      "batch_size=32", "H=20")
    trainer = Trainer(toy, toy_spec, cfg)
    before = _fixed_batch_J(trainer)
    trainer.train()
    assert _fixed_batch_J(trainer) < before


def _state(trainer):
    sd = trainer.state_dict()
    return {k: sd[k] for k in ("defender", "attacker", "opt_defender", "opt_attacker", "iteration")}


def _assert_equal(a, b, path="state"):
    if isinstance(a, torch.Tensor):
        assert torch.equal(a, b), path
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _assert_equal(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_equal(x, y, f"{path}[{i}]")
    else:
        assert a == b, path


def _metrics(run_dir):
    lines = [json.loads(ln) for ln in (run_dir / METRICS).read_text().splitlines()]
    return [{k: v for k, v in m.items() if k != "seconds"} for m in lines]


KNOBS = ["attackers=2", "scripted_mix=0.25", "attacker_restarts=1", "H_max=14",
         "semantics=smooth", "temperature=5", "temperature_final=20"]


@pytest.mark.parametrize("extra", [[], KNOBS], ids=["paper", "all-knobs"])
def test_resume_is_bit_for_bit(toy, toy_spec, fast_config, tmp_path, extra):
    cfg = fast_config("iterations=6", "checkpoint_every=100", *extra)
    straight = Trainer(toy, toy_spec, cfg, tmp_path / "straight")
    straight.train()

    first = Trainer(toy, toy_spec, cfg, tmp_path / "split")
    first.train(until=3)
    second = Trainer(toy, toy_spec, cfg, tmp_path / "split")
    second.load_checkpoint(tmp_path / "split" / CHECKPOINT)
    assert second.iteration == 3
    second.train()
    _assert_equal(_state(straight), _state(second))
    assert _metrics(tmp_path / "straight") == _metrics(tmp_path / "split")


def test_extending_a_finished_run_equals_a_longer_run(toy, toy_spec, fast_config, tmp_path):
    long = Trainer(toy, toy_spec, fast_config("iterations=6"), tmp_path / "long")
    long.train()
    short = Trainer(toy, toy_spec, fast_config("iterations=3"), tmp_path / "short")
    short.train()
    more = Trainer(toy, toy_spec, fast_config("iterations=6"), tmp_path / "short")
    more.load_checkpoint(tmp_path / "short" / CHECKPOINT)
    more.train()
    _assert_equal(_state(long), _state(more))


def test_checkpoint_loads_with_weights_only(toy, toy_spec, fast_config, tmp_path):
    Trainer(toy, toy_spec, fast_config(), tmp_path).train()
    state = torch.load(tmp_path / CHECKPOINT, weights_only=True)
    assert state["iteration"] == 4 and set(state["rng"]) >= {"torch", "python", "numpy", "noise"}
    assert not [p for p in os.listdir(tmp_path) if ".tmp" in p]  # atomic writes left nothing


def test_nan_stops_with_a_clear_message_and_keeps_the_checkpoint(toy, toy_spec, fast_config, tmp_path):
    trainer = Trainer(toy, toy_spec, fast_config("iterations=10", "checkpoint_every=2"), tmp_path)
    trainer.train(until=4)
    good = torch.load(tmp_path / CHECKPOINT, weights_only=True)
    real_step = toy.step
    toy.step = lambda s, ua, ue, t: real_step(s, ua, ue, t) * float("nan")
    with pytest.raises(NonFiniteError, match=r"^plugin 'toy': step produced a non-finite state x = nan "
                                             r"at sample 1 .* attacker phase at iteration 5 \(step 1\)$"):
        trainer.train()
    kept = torch.load(tmp_path / CHECKPOINT, weights_only=True)
    _assert_equal(good["defender"], kept["defender"])


def test_divergence_exits_with_the_last_good_checkpoint(toy, toy_spec, fast_config, tmp_path):
    trainer = Trainer(toy, toy_spec, fast_config("iterations=10", "checkpoint_every=2"), tmp_path)
    trainer.train(until=4)
    with torch.no_grad():
        trainer.attacker.net.weights[0].fill_(float("inf"))  # as if an Adam step had blown up
    with pytest.raises(TrainingError, match=r"training stopped: the trained attacker network's action "
                                            r"w = nan .* diverged in the attacker phase at iteration 5"
                                            r".*last good checkpoint: .*iteration 4\)$"):
        trainer.train()


def test_ctrl_c_saves_a_checkpoint_and_stops(toy, toy_spec, fast_config, tmp_path):
    trainer = Trainer(toy, toy_spec, fast_config("iterations=50", "checkpoint_every=100"), tmp_path)
    calls = {"n": 0}
    real_step = toy.step

    def step(*args):
        calls["n"] += 1
        if calls["n"] == 25:  # somewhere inside iteration 1
            os.kill(os.getpid(), signal.SIGINT)
        return real_step(*args)

    toy.step = step
    result = trainer.train()
    assert result.interrupted and result.iterations < 50
    saved = torch.load(tmp_path / CHECKPOINT, weights_only=True)
    assert saved["iteration"] == result.iterations
    assert len((tmp_path / METRICS).read_text().splitlines()) == result.iterations


def test_unknown_scripted_environment(toy, toy_spec, fast_config):
    with pytest.raises(ConfigError, match=r"no scripted environment 'puhs' \(did you mean 'push'\?\); available: "):
        Trainer(toy, toy_spec, fast_config("scripted_mix=0.5", "scripted_envs=puhs"))


def test_metrics_record_both_phases(toy, toy_spec, fast_config, tmp_path):
    Trainer(toy, toy_spec, fast_config("H_max=12", "curriculum_fraction=1"), tmp_path).train()
    lines = [json.loads(ln) for ln in (tmp_path / METRICS).read_text().splitlines()]
    assert [m["iteration"] for m in lines] == [1, 2, 3, 4]
    assert [m["H"] for m in lines] == [10, 11, 11, 12]
    for m in lines:
        assert set(m) == {"iteration", "J_attacker", "J_defender", "satisfied", "H", "temperature",
                          "seconds"}
        assert 0 <= m["satisfied"] <= 1
