"""The strategy knobs beyond the paper: stacked environments, scripted worst case, diverse
attacker populations, and adapting the attacker to each controller before evaluation."""

from __future__ import annotations

import pytest
import torch

from adversarial import adaptation
from adversarial.adaptation import adapt_attacker, adaptation_horizon, adapted_attacker
from adversarial.errors import ConfigError
from adversarial.game import Game
from adversarial.objective import falsification, objective
from adversarial.policies import AttackerEnvironment, AttackerPopulation, DefenderController
from adversarial.rollout import StackedEnvironment, rollout
from adversarial.training import Trainer


def test_stacked_environment_equals_separate_rollouts(toy):
    init = toy.sample_initial(5, torch.Generator().manual_seed(0))
    ctrl = toy.baselines()["pd"]
    envs = toy.scripted_environments()
    parts = [(envs["zero"], 5), (envs["push"], 5)]
    both = rollout(toy, ctrl, StackedEnvironment(parts), torch.cat([init, init]), 12)
    zero = rollout(toy, ctrl, envs["zero"], init, 12)
    push = rollout(toy, ctrl, envs["push"], init, 12)
    torch.testing.assert_close(both.states, torch.cat([zero.states, push.states]))
    torch.testing.assert_close(both.u_e, torch.cat([zero.u_e, push.u_e]))


def test_bias_spread_starts_members_across_the_box(toy):
    pop = AttackerPopulation(toy, members=3, hidden=(4,), generator=torch.Generator().manual_seed(0),
                             bias_spread=3.0)
    assert pop.net.biases[-1][:, 0].tolist() == [-3.0, 0.0, 3.0]
    obs, z = torch.zeros(3 * 8, 2), torch.zeros(3 * 8, 1)
    u = pop(obs, z).reshape(3, 8)
    assert u[0].mean() < u[1].mean() < u[2].mean()
    pop.reinitialise([2], torch.Generator().manual_seed(5))
    assert pop.net.biases[-1][2, 0].item() == 3.0


def test_scripted_worst_trains_and_is_deterministic(toy, toy_spec, fast_config):
    cfg = fast_config("scripted_worst=true", "scripted_envs=push,zero", "attackers=2")
    a, b = Trainer(toy, toy_spec, cfg), Trainer(toy, toy_spec, cfg)
    a.train()
    b.train()
    for pa, pb in zip(a.defender.parameters(), b.defender.parameters()):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0)


def test_scripted_worst_objective_is_the_minimum_over_opponents(toy, toy_spec, fast_config):
    cfg = fast_config("scripted_worst=true", "scripted_envs=push,zero")
    trainer = Trainer(toy, toy_spec, cfg)
    initial = toy.sample_initial(6, torch.Generator().manual_seed(3))
    J, _ = trainer.defender_objective(initial, cfg.H, None)
    for env in trainer.scripted.values():
        Js, _ = trainer.game.play(initial, DefenderController(trainer.defender), env, cfg.H,
                                  generator=trainer.noise_gen)
        assert (J <= Js + 1e-6).all()


def test_violation_weight_reaches_both_players_objective(toy, toy_spec, fast_config):
    plain, weighted = Trainer(toy, toy_spec, fast_config()), Trainer(toy, toy_spec, fast_config("violation_weight=50"))
    assert weighted.game.violation_weight == 50 and plain.game.violation_weight == 1
    initial = toy.sample_initial(8, torch.Generator().manual_seed(4))
    J = [t.game.against_population(initial, DefenderController(plain.defender), plain.attacker, 20,
                                   generator=torch.Generator().manual_seed(5))
         for t in (plain, weighted)]
    violated = ~J[0][1]
    assert violated.any()  # the untrained defender violates somewhere: the weight must show there
    assert (J[1][0][violated] < J[0][0][violated]).all()
    torch.testing.assert_close(J[1][0][~violated], J[0][0][~violated])


def test_scripted_mix_rows_join_the_worst_case(toy, toy_spec, fast_config):
    # The first quarter of the batch plays the mix environment alone (its own J), the rest the
    # worst case over the attacker and the scripted_envs.
    cfg = fast_config("scripted_worst=true", "scripted_envs=push", "scripted_mix=0.25",
                      "scripted_mix_envs=zero")
    trainer = Trainer(toy, toy_spec, cfg)
    assert list(trainer.scripted) == ["push"] and list(trainer.mixed) == ["zero"]
    initial = toy.sample_initial(8, torch.Generator().manual_seed(3))
    controller = DefenderController(trainer.defender)
    J, ok = trainer.defender_objective(initial, cfg.H, None)
    assert J.shape == ok.shape == (8,)
    zero, _ = trainer.game.play(initial[:2], controller, trainer.mixed["zero"], cfg.H)
    torch.testing.assert_close(J[6:], zero)
    push, _ = trainer.game.play(initial[2:], controller, trainer.scripted["push"], cfg.H)
    assert (J[:6] <= push + 1e-6).all()
    trainer.train()  # and it trains


def test_scripted_mix_weights_reweigh_only_the_mix_rows(toy, toy_spec, fast_config):
    base = ("scripted_worst=true", "scripted_envs=push", "scripted_mix=0.25", "scripted_mix_envs=zero")
    plain = Trainer(toy, toy_spec, fast_config(*base))
    heavy = Trainer(toy, toy_spec, fast_config(*base, "scripted_mix_weights=speed=5"))
    assert heavy.game.mixed_weights == {"speed": 5.0}
    initial = toy.sample_initial(8, torch.Generator().manual_seed(3))
    controller = DefenderController(plain.defender)  # the same network in both games
    Js = [t.game.defender_objective(initial, controller, plain.attacker, t.scripted, 20,
                                    scripted_worst=True, scripted_mix=0.25, mixed=t.mixed,
                                    generator=torch.Generator().manual_seed(5))[0] for t in (plain, heavy)]
    torch.testing.assert_close(Js[1][:6], Js[0][:6])  # the worst case keeps the spec's weights
    run = rollout(toy, controller, plain.mixed["zero"], initial[:2], 20)
    expected = objective(toy_spec, toy.signal_values(run.states), plain.config.h, dt=toy.dt, per_sample=True,
                         weights={"speed": 5.0})
    torch.testing.assert_close(Js[1][6:], expected)
    assert not torch.allclose(Js[1][6:], Js[0][6:])
    # The attackers' J is the spec's.
    J = [t.game.against_population(initial, controller, plain.attacker, 20,
                                   generator=torch.Generator().manual_seed(5))[0] for t in (plain, heavy)]
    torch.testing.assert_close(J[1], J[0])


@pytest.mark.parametrize(("setting", "message"), [
    ("scripted_mix_weights=sped=2", "scripted_mix_weights: the spec has no requirement 'sped'.*speed"),
    ("scripted_mix_weights=speed", "scripted_mix_weights = .*NAME=WEIGHT"),
    ("scripted_mix_weights=speed=-1", "scripted_mix_weights = .*NAME=WEIGHT"),
    ("scripted_mix_weights=speed=1,speed=2", "scripted_mix_weights = .*NAME=WEIGHT"),
    ("violation_margins=sped=0.1", "violation_margins: the spec has no requirement 'sped'.*speed"),
    ("violation_margins=speed=-0.1", "violation_margins = .*NAME=MARGIN"),
    ("violation_margins=speed", "violation_margins = .*NAME=MARGIN"),
    ("violation_weights=sped=20", "violation_weights: the spec has no requirement 'sped'.*speed"),
    ("violation_weights=speed=0.5", "violation_weights = .*weights finite and >= 1"),
])
def test_per_requirement_pairs_are_checked(toy, toy_spec, fast_config, setting, message):
    with pytest.raises(ConfigError, match=message):
        Trainer(toy, toy_spec, fast_config("scripted_mix=0.5", "violation_weight=10", setting))


def test_violation_margins_change_only_the_J_of_training(toy, toy_spec, fast_config):
    plain = Trainer(toy, toy_spec, fast_config("violation_weight=10"))
    margin = Trainer(toy, toy_spec, fast_config("violation_weight=10", "violation_margins=speed=1"))
    assert margin.game.violation_margins == {"speed": 1.0} and plain.game.violation_margins == {}
    initial = toy.sample_initial(16, torch.Generator().manual_seed(3))
    controller = DefenderController(plain.defender)
    played = [t.game.play(initial, controller, AttackerEnvironment(plain.attacker), 20,
                          generator=torch.Generator().manual_seed(5)) for t in (plain, margin)]
    (J0, ok0), (J1, ok1) = played
    assert torch.equal(ok0, ok1)  # satisfied: the spec's bound, not the margin
    assert (J1 <= J0 + 1e-6).all() and (J1 < J0 - 1e-6).any()
    falsified = [t.game.falsification_against_population(initial, controller, plain.attacker, 20,
                                                         generator=torch.Generator().manual_seed(5))
                 for t in (plain, margin)]
    torch.testing.assert_close(falsified[1], falsified[0])


def test_violation_margins_need_a_violation_weight(fast_config):
    with pytest.raises(ConfigError, match="violation_margins = .*violation_weight = 1"):
        fast_config("violation_weight=1", "violation_margins=speed=0.1")


def test_scripted_mix_envs_are_checked(toy, toy_spec, fast_config):
    with pytest.raises(ConfigError, match="scripted_mix_envs.*'zeor'"):
        Trainer(toy, toy_spec, fast_config("scripted_mix=0.5", "scripted_mix_envs=zeor"))


def test_adapting_the_attacker_lowers_J_against_a_frozen_controller(toy, toy_spec, fast_config):
    cfg = fast_config("batch_size=32", "lr_attacker=0.05")
    pop = AttackerPopulation(toy, members=1, hidden=(6,), generator=torch.Generator().manual_seed(0))
    pd = toy.baselines()["pd"]

    def J(attacker):
        init = toy.sample_initial(64, torch.Generator().manual_seed(9))
        with torch.no_grad():
            run = rollout(toy, pd, AttackerEnvironment(attacker), init, cfg.H,
                          generator=torch.Generator().manual_seed(9))
        return objective(toy_spec, toy.signal_values(run.states), cfg.h, dt=toy.dt).item()

    adapted = adapt_attacker(toy, toy_spec, pd, pop, cfg, 30, seed=1)
    assert J(adapted) < J(pop)
    # The original is left untouched, and zero steps is a copy.
    same = adapt_attacker(toy, toy_spec, pd, pop, cfg, 0, seed=1)
    for p, q in zip(pop.parameters(), same.parameters()):
        torch.testing.assert_close(p, q)


def test_the_adaptation_horizon_is_opt_in(toy, toy_spec, fast_config, monkeypatch):
    """``eval_attacker_horizon`` unset: the final training horizon, bit for bit as before the
    knob; set: the adaptation rolls out that many steps (both copies)."""
    cfg = fast_config("batch_size=16", "lr_attacker=0.05", "H_max=14")
    pop = AttackerPopulation(toy, members=2, hidden=(6,), generator=torch.Generator().manual_seed(0))
    pd = toy.baselines()["pd"]
    final = cfg.horizon_at(cfg.iterations - 1)
    assert final == 14 and adaptation_horizon(cfg) == final
    default = adapted_attacker(toy, toy_spec, pd, pop, cfg, 5, seed=1)
    explicit = adapted_attacker(toy, toy_spec, pd, pop, cfg.replace(eval_attacker_horizon=final), 5, seed=1)
    longer = adapted_attacker(toy, toy_spec, pd, pop, cfg.replace(eval_attacker_horizon=cfg.H_test), 5, seed=1)
    for p, q in zip(default.parameters(), explicit.parameters()):
        assert torch.equal(p, q)
    assert any(not torch.equal(p, q) for p, q in zip(default.parameters(), longer.parameters()))
    seen = []
    real = adaptation.attacker_phase

    def spy(game, controller, attacker, opt, batches, horizon, **kw):
        seen.append(horizon)
        return real(game, controller, attacker, opt, batches, horizon, **kw)

    monkeypatch.setattr(adaptation, "attacker_phase", spy)
    adapted_attacker(toy, toy_spec, pd, pop, cfg.replace(eval_attacker_horizon=cfg.H_test), 2, seed=1)
    assert seen == [cfg.H_test, cfg.H_test]


def test_the_adaptation_learning_rate_is_opt_in(toy, toy_spec, fast_config):
    """``eval_attacker_lr`` unset: ``lr_attacker``, bit for bit; set: that rate."""
    cfg = fast_config("batch_size=16", "lr_attacker=0.05")
    pop = AttackerPopulation(toy, members=2, hidden=(6,), generator=torch.Generator().manual_seed(0))
    pd = toy.baselines()["pd"]
    default = adapted_attacker(toy, toy_spec, pd, pop, cfg, 5, seed=1)
    explicit = adapted_attacker(toy, toy_spec, pd, pop, cfg.replace(eval_attacker_lr=0.05), 5, seed=1)
    faster = adapted_attacker(toy, toy_spec, pd, pop, cfg.replace(eval_attacker_lr=0.2), 5, seed=1)
    same_as_fast = adapted_attacker(toy, toy_spec, pd, pop, cfg.replace(lr_attacker=0.2), 5, seed=1)
    for p, q, r, t in zip(default.parameters(), explicit.parameters(), faster.parameters(),
                          same_as_fast.parameters()):
        assert torch.equal(p, q) and torch.equal(r, t)
    assert any(not torch.equal(p, r) for p, r in zip(default.parameters(), faster.parameters()))


def test_the_adaptation_batch_is_opt_in(toy, toy_spec, fast_config, monkeypatch):
    """``eval_attacker_batch`` unset: ``batch_size`` states per step, bit for bit; set: that many."""
    cfg = fast_config("batch_size=16", "lr_attacker=0.05")
    pop = AttackerPopulation(toy, members=2, hidden=(6,), generator=torch.Generator().manual_seed(0))
    pd = toy.baselines()["pd"]
    default = adapted_attacker(toy, toy_spec, pd, pop, cfg, 3, seed=1)
    explicit = adapted_attacker(toy, toy_spec, pd, pop, cfg.replace(eval_attacker_batch=16), 3, seed=1)
    for p, q in zip(default.parameters(), explicit.parameters()):
        assert torch.equal(p, q)
    sizes = []
    real = toy.sample_initial

    def spy(n, *args, **kw):
        sizes.append(n)
        return real(n, *args, **kw)

    monkeypatch.setattr(toy, "sample_initial", spy)
    adapted_attacker(toy, toy_spec, pd, pop, cfg.replace(eval_attacker_batch=40), 3, seed=1)
    assert sizes == [40] * 6


def test_falsification_is_the_lowest_robustness_with_violations_shrunk():
    per_req = {"a": torch.tensor([[0.5, 0.2, 0.3], [0.3, -1.0, 0.4]]),
               "b": torch.tensor([[0.1, 0.4, 0.6], [2.0, 2.0, -0.5]])}
    assert falsification(per_req, shrink=0.1).tolist() == pytest.approx([0.1, -0.1])
    assert falsification(per_req, shrink=1.0).tolist() == pytest.approx([0.1, -1.0])


def test_the_evaluated_attacker_is_the_training_copy_and_a_falsifier(toy, toy_spec, fast_config):
    cfg = fast_config("batch_size=32", "lr_attacker=0.05")
    pop = AttackerPopulation(toy, members=2, hidden=(6,), generator=torch.Generator().manual_seed(0))
    pd = toy.baselines()["pd"]
    both = adapted_attacker(toy, toy_spec, pd, pop, cfg, 20, seed=1)
    trained = adapt_attacker(toy, toy_spec, pd, pop, cfg, 20, seed=1)
    falsifier = adapt_attacker(toy, toy_spec, pd, pop, cfg, 20, seed=1, objective="falsify")
    assert both.members == 4 and not any(p.requires_grad for p in both.parameters())
    for p, q, r in zip(both.parameters(), trained.parameters(), falsifier.parameters()):
        torch.testing.assert_close(p, torch.cat([q, r]))
    # The falsifier lowers what it minimises, on test-split states it did not train on.
    game = Game(toy, toy_spec, cfg.h)
    init = toy.sample_initial(64, torch.Generator().manual_seed(9), "test")
    with torch.no_grad():
        before, after = (game.falsification_against_population(init, pd, a, cfg.H,
                                                               generator=torch.Generator().manual_seed(9)).mean()
                         for a in (pop, falsifier))
    assert after < before
    assert adapted_attacker(toy, toy_spec, pd, pop, cfg, 0, seed=1).members == 2
    with pytest.raises(ValueError, match="objective"):
        adapt_attacker(toy, toy_spec, pd, pop, cfg, 1, seed=1, objective="mean")


def test_the_falsifier_breaks_the_certified_requirements(toy, toy_spec, fast_config, monkeypatch):
    """A certificate about part of the spec: the falsifier minimises the falsification of that
    part only (an uncovered requirement that every rollout violates would hide it)."""
    cfg = fast_config("batch_size=32", "lr_attacker=0.05")
    pop = AttackerPopulation(toy, members=2, hidden=(6,), generator=torch.Generator().manual_seed(0))
    pd = toy.baselines()["pd"]
    game = Game(toy, toy_spec, cfg.h)
    init = toy.sample_initial(64, torch.Generator().manual_seed(9), "test")

    def values(attacker, requirements=None):
        with torch.no_grad():
            return game.falsification_against_population(init, pd, attacker, cfg.H, requirements=requirements,
                                                         generator=torch.Generator().manual_seed(9))

    with torch.no_grad():
        per_req = game.windows(init.repeat(2, 1), pd, AttackerEnvironment(pop), cfg.H,
                               generator=torch.Generator().manual_seed(9))
    torch.testing.assert_close(values(pop, ["speed"]), falsification({"speed": per_req["speed"]}).reshape(2, -1))
    torch.testing.assert_close(values(pop), falsification(per_req).reshape(2, -1))
    every = adapt_attacker(toy, toy_spec, pd, pop, cfg, 20, seed=1, objective="falsify")
    monkeypatch.setattr(toy, "certified_requirements", lambda spec: ("speed",), raising=False)
    speed = adapt_attacker(toy, toy_spec, pd, pop, cfg, 20, seed=1, objective="falsify")
    assert values(speed, ["speed"]).mean() < values(pop, ["speed"]).mean()
    assert any(not torch.equal(p, q) for p, q in zip(every.parameters(), speed.parameters()))
    # The training copy is J whatever the certificate covers.
    trained = adapt_attacker(toy, toy_spec, pd, pop, cfg, 20, seed=1)
    monkeypatch.undo()
    for p, q in zip(trained.parameters(), adapt_attacker(toy, toy_spec, pd, pop, cfg, 20, seed=1).parameters()):
        torch.testing.assert_close(p, q)


def test_a_falsifier_per_requirement_is_opt_in(toy, toy_spec, fast_config):
    """``eval_falsifier_per_requirement``: the training copy, the joint falsifier, then one
    falsifier per certified requirement breaking that one alone; off, or with one certified
    requirement, the two copies as before."""
    cfg = fast_config("batch_size=16", "lr_attacker=0.05")
    pop = AttackerPopulation(toy, members=2, hidden=(6,), generator=torch.Generator().manual_seed(0))
    pd = toy.baselines()["pd"]
    names = list(toy_spec.names)
    assert len(names) >= 2
    on = cfg.replace(eval_falsifier_per_requirement=True)
    every = adapted_attacker(toy, toy_spec, pd, pop, on, 5, seed=1)
    parts = [adapt_attacker(toy, toy_spec, pd, pop, cfg, 5, seed=1),
             adapt_attacker(toy, toy_spec, pd, pop, cfg, 5, seed=1, objective="falsify")]
    parts += [adapt_attacker(toy, toy_spec, pd, pop, cfg, 5, seed=1, objective="falsify", requirements=[n])
              for n in names]
    assert every.members == 2 * (2 + len(names))
    for p, *qs in zip(every.parameters(), *(q.parameters() for q in parts)):
        torch.testing.assert_close(p, torch.cat(qs))
    # Each one-requirement copy lowers its own requirement's falsification; one of them is the
    # joint copy where that requirement is the lowest in every rollout, not all of them.
    game = Game(toy, toy_spec, cfg.h)
    init = toy.sample_initial(64, torch.Generator().manual_seed(9), "test")

    def value(attacker, name):
        with torch.no_grad():
            return game.falsification_against_population(init, pd, attacker, cfg.H, requirements=[name],
                                                         generator=torch.Generator().manual_seed(9)).mean()

    for name, part in zip(names, parts[2:]):
        assert value(part, name) < value(pop, name)
    assert any(any(not torch.equal(p, q) for p, q in zip(part.parameters(), parts[1].parameters()))
               for part in parts[2:])
    off = adapted_attacker(toy, toy_spec, pd, pop, cfg, 5, seed=1)
    assert off.members == 4


def test_a_falsifier_per_requirement_needs_two_certified(toy, toy_spec, fast_config, monkeypatch):
    cfg = fast_config("batch_size=16", "lr_attacker=0.05", "eval_falsifier_per_requirement=true")
    pop = AttackerPopulation(toy, members=1, hidden=(6,), generator=torch.Generator().manual_seed(0))
    pd = toy.baselines()["pd"]
    monkeypatch.setattr(toy, "certified_requirements", lambda spec: ("speed",), raising=False)
    assert adapted_attacker(toy, toy_spec, pd, pop, cfg, 2, seed=1).members == 2


@pytest.mark.parametrize("kw, message", [
    ({"requirements": []}, "non-empty"),
    ({"requirements": ["nope"]}, "non-empty list of the spec's"),
    ({"requirements": ["speed"], "objective": "J"}, "objective='falsify'"),
])
def test_falsifier_requirements_are_checked(toy, toy_spec, fast_config, kw, message):
    cfg = fast_config("batch_size=8")
    pop = AttackerPopulation(toy, members=1, hidden=(6,), generator=torch.Generator().manual_seed(0))
    kw = {"objective": "falsify", **kw}
    with pytest.raises(ValueError, match=message):
        adapt_attacker(toy, toy_spec, toy.baselines()["pd"], pop, cfg, 1, seed=1, **kw)


def test_violation_weights_reach_the_game(toy, toy_spec, fast_config):
    # With a margin of 1 some windows count as violated; the weight says how much.
    plain = Trainer(toy, toy_spec, fast_config("violation_weight=10", "violation_margins=speed=1"))
    heavy = Trainer(toy, toy_spec, fast_config("violation_weight=10", "violation_margins=speed=1",
                                               "violation_weights=speed=40"))
    assert heavy.game.violation_weights == {"speed": 40.0} and plain.game.violation_weights == {}
    initial = toy.sample_initial(16, torch.Generator().manual_seed(3))
    controller = DefenderController(plain.defender)
    (J0, ok0), (J1, ok1) = [t.game.play(initial, controller, AttackerEnvironment(plain.attacker), 20,
                                        generator=torch.Generator().manual_seed(5)) for t in (plain, heavy)]
    assert torch.equal(ok0, ok1) and (J1 <= J0 + 1e-6).all() and (J1 < J0 - 1e-6).any()
