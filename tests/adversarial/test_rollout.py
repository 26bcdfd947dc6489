"""Rollouts: shapes, determinism, differentiability."""

from __future__ import annotations

import torch

from adversarial.policies import (
    AttackerEnvironment,
    AttackerPopulation,
    Defender,
    DefenderController,
)
from adversarial.rollout import rollout


def _players(toy):
    gen = torch.Generator().manual_seed(0)
    return (DefenderController(Defender(toy, generator=gen)),
            AttackerEnvironment(AttackerPopulation(toy, generator=gen)))


def test_shapes_and_time(toy):
    ctrl, env = _players(toy)
    initial = toy.sample_initial(6, torch.Generator().manual_seed(1))
    run = rollout(toy, ctrl, env, initial, steps=7)
    assert run.states.shape == (6, 8, 2) and run.u_a.shape == (6, 7, 1) and run.u_e.shape == (6, 7, 1)
    assert torch.equal(run.states[:, 0], initial)
    torch.testing.assert_close(run.time, torch.arange(8, dtype=torch.float64) * 0.05)
    # One step by hand.
    torch.testing.assert_close(run.states[:, 1], toy.step(initial, run.u_a[:, 0], run.u_e[:, 0], 0.0))


def test_same_generator_seed_same_rollout(toy):
    ctrl, env = _players(toy)
    initial = toy.sample_initial(5, torch.Generator().manual_seed(1))
    a = rollout(toy, ctrl, env, initial, 10, generator=torch.Generator().manual_seed(3))
    b = rollout(toy, ctrl, env, initial, 10, generator=torch.Generator().manual_seed(3))
    c = rollout(toy, ctrl, env, initial, 10, generator=torch.Generator().manual_seed(4))
    assert torch.equal(a.states, b.states) and torch.equal(a.u_e, b.u_e)
    assert not torch.equal(a.u_e, c.u_e)  # fresh noise per seed


def test_rows_are_independent(toy):
    """Batching does not mix samples: a row's rollout equals the same row rolled out alone."""
    ctrl, _ = _players(toy)
    from tests.adversarial.toy import Constant

    initial = toy.sample_initial(4, torch.Generator().manual_seed(2))
    whole = rollout(toy, ctrl, Constant(0.3), initial, 6)
    alone = rollout(toy, ctrl, Constant(0.3), initial[2:3], 6)
    torch.testing.assert_close(whole.states[2:3], alone.states)


def test_gradients_reach_both_players(toy):
    gen = torch.Generator().manual_seed(0)
    defender, attacker = Defender(toy, generator=gen), AttackerPopulation(toy, generator=gen)
    initial = toy.sample_initial(4, torch.Generator().manual_seed(1))
    run = rollout(toy, DefenderController(defender), AttackerEnvironment(attacker), initial, 5,
                  generator=torch.Generator().manual_seed(0))
    run.states[:, -1, 0].sum().backward()
    for p in [*defender.parameters(), *attacker.parameters()]:
        assert p.grad is not None and torch.isfinite(p.grad).all()
