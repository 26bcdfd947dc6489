"""The evaluation's local search on the attacker's scenarios (adversarial.refinement)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from adversarial.errors import ConfigError
from adversarial.evaluation import ATTACKER, DEFENDER, evaluate
from adversarial.policies import AttackerPopulation, Defender
from adversarial.refinement import OpenLoop, refine
from adversarial.rollout import rollout
from tests.adversarial.toy import PD, Constant, DoubleIntegrator, RandomLevel


class Widening(DoubleIntegrator):
    """The toy with an attacker box that widens with |x|: ``[-0.5, 0.5 + |x|]``."""

    def action_bounds(self, state, player):
        if player == "defender":
            return super().action_bounds(state, player)
        return torch.full_like(state[:, :1], -0.5), 0.5 + state[:, :1].abs()


def _initial(n=16, seed=3):
    return DoubleIntegrator().sample_initial(n, torch.Generator().manual_seed(seed), "test", torch.float64)


@pytest.mark.parametrize("system", [DoubleIntegrator(dt=0.05), Widening(dt=0.05)], ids=["fixed box", "moving box"])
def test_open_loop_replays_a_rollout(system):
    pd = system.baselines()["pd"]
    initial = _initial()
    run = rollout(system, pd, RandomLevel(), initial, 30, generator=torch.Generator().manual_seed(1))
    replay = rollout(system, pd, OpenLoop(system, OpenLoop.coordinates(system, run)), initial, 30)
    torch.testing.assert_close(replay.u_e, run.u_e, rtol=0, atol=1e-12)
    torch.testing.assert_close(replay.states, run.states, rtol=0, atol=1e-12)


def test_open_loop_maps_the_box_edges_at_each_state():
    system = Widening(dt=0.05)
    state = torch.tensor([[2.0, 0.0], [0.0, 0.0]], dtype=torch.float64)
    w = torch.tensor([[[1.0]], [[-1.0]]], dtype=torch.float64)
    u, _ = OpenLoop(system, w).act(state, state, 0, None)
    assert u[:, 0].tolist() == [2.5, -0.5]


def test_refinement_falsifies_what_the_start_missed_and_keeps_the_rest(toy_spec):
    """From a calm start (no disturbance), the search finds the strongest push against a soft PD
    controller on the states it may refine, and leaves the others alone."""
    system = DoubleIntegrator(dt=0.05)
    soft = PD(kp=0.3, kd=1.0)
    initial = _initial(12) * 0.5
    run = rollout(system, soft, Constant(0.0), initial, 40)
    rows = torch.arange(12) % 2 == 0
    env = refine(system, toy_spec, soft, initial, run, 40, 0.2, seed=1, requirements=["position"], rows=rows)
    start, after = OpenLoop.coordinates(system, run), env.w
    torch.testing.assert_close(after[~rows], start[~rows], rtol=0, atol=0)
    assert after.abs().max() <= 1
    refined = rollout(system, soft, env, initial, 40)
    x = lambda r: r.states[..., 0].abs().amax(dim=1)  # noqa: E731
    # The best attack on a linear system is a full push one way: the search finds it.
    push = torch.maximum(*(x(rollout(system, soft, Constant(w), initial, 40)) for w in (-0.5, 0.5)))
    assert bool((x(refined)[rows] >= push[rows] - 1e-9).all())
    assert bool((push[rows] > x(run)[rows] + 0.05).all())
    # Longer, a full push breaks |x| <= 1: so does the search, from the calm start.
    run = rollout(system, soft, Constant(0.0), initial, 80)
    env = refine(system, toy_spec, soft, initial, run, 40, 0.2, seed=1, requirements=["position"])
    assert not bool((x(run) > 1).any()) and bool((x(rollout(system, soft, env, initial, 80)) > 1).all())


def test_no_steps_or_no_rows_is_the_start(toy_spec):
    system = DoubleIntegrator(dt=0.05)
    pd = system.baselines()["pd"]
    initial = _initial(4)
    run = rollout(system, pd, Constant(0.2), initial, 20)
    start = OpenLoop.coordinates(system, run)
    for kw in ({"steps": 0}, {"steps": 5, "rows": torch.zeros(4, dtype=torch.bool)}):
        steps = kw.pop("steps")
        env = refine(system, toy_spec, pd, initial, run, steps, 0.1, seed=1, requirements=["position"], **kw)
        torch.testing.assert_close(env.w, start, rtol=0, atol=0)


def _players(system, seed=0):
    gen = torch.Generator().manual_seed(seed)
    return (Defender(system, hidden=(6,), generator=gen),
            AttackerPopulation(system, members=2, hidden=(6,), generator=gen))


def test_evaluation_with_refinement_is_at_least_as_strong_and_says_what_the_network_found(
        toy, toy_spec, fast_config):
    cfg = fast_config("n_test=48", "H_test=40")
    defender, attacker = _players(toy)
    plain = evaluate(toy, toy_spec, defender, attacker, cfg)
    refined = evaluate(toy, toy_spec, defender, attacker, cfg.replace(eval_refine_steps=30, eval_refine_lr=0.2))
    for c in (DEFENDER, "pd"):
        before, after = plain.falsified(c, ATTACKER), refined.falsified(c, ATTACKER)
        np.testing.assert_array_equal(refined.network_falsified[c], before)
        assert bool((after >= before).all())
        # Per state the merged scenario is at most the network's (weighted robustness), or violates.
        worse = refined.pairs[c, ATTACKER].combined <= plain.pairs[c, ATTACKER].combined + 1e-12
        assert bool((worse | after).all())
        # Scripted environments are untouched.
        np.testing.assert_array_equal(refined.pairs[c, "push"].combined, plain.pairs[c, "push"].combined)
    assert refined.falsified("pd", ATTACKER).sum() > plain.falsified("pd", ATTACKER).sum()
    strength = {r["controller"]: r for r in refined.attacker_strength()}
    assert strength["pd"]["network"] == pytest.approx(plain.falsified("pd", ATTACKER).mean())
    assert strength["pd"]["attacker"] > strength["pd"]["network"]
    assert strength["pd"]["own"] == strength["pd"]["attacker"]  # no scripted starts
    assert all(r["network"] is None and r["own"] is None for r in plain.attacker_strength())
    # The scenario kept is a genuine rollout: it replays to the same robustness.
    pair = refined.pairs["pd", ATTACKER]
    replay = rollout(toy, toy.baselines()["pd"], OpenLoop(toy, OpenLoop.coordinates(toy, pair.rollout)),
                     refined.initial, cfg.H_test)
    torch.testing.assert_close(replay.states, pair.rollout.states, rtol=0, atol=1e-9)


@pytest.mark.parametrize("setting, message", [
    ("eval_refine_steps=-1", "eval_refine_steps = -1: expected an integer >= 0"),
    ("eval_refine_lr=0", "eval_refine_lr = 0.0: expected a positive number"),
])
def test_refinement_settings_are_checked(fast_config, setting, message):
    with pytest.raises(ConfigError, match=message):
        fast_config(setting)


def test_the_report_shows_the_members_share_beside_the_refined_one(toy, toy_spec, fast_config, tmp_path):
    from adversarial.report import write_report

    cfg = fast_config("n_test=32", "H_test=40", "eval_refine_steps=10", "eval_refine_lr=0.2")
    defender, attacker = _players(toy)
    ev = evaluate(toy, toy_spec, defender, attacker, cfg)
    write_report(tmp_path, toy, ev, train_seconds=0.0, iterations=0)
    md = (tmp_path / "report.md").read_text()
    assert "| controller | attacker | own search | members | best scripted | verdict |" in md
    pd = next(r for r in ev.attacker_strength() if r["controller"] == "pd")
    assert f"| pd | {pd['attacker']:.3f} | {pd['own']:.3f} | {pd['network']:.3f} |" in md


def test_searching_from_the_scripted_environments_too(toy, toy_spec, fast_config):
    """``eval_refine_from_scripted``: every scripted environment's falsifications are the
    attacker's too, the own search's are kept apart, and the verdict is the own search's."""
    cfg = fast_config("n_test=48", "H_test=40", "eval_refine_steps=10", "eval_refine_lr=0.2")
    defender, attacker = _players(toy)
    own = evaluate(toy, toy_spec, defender, attacker, cfg)
    every = evaluate(toy, toy_spec, defender, attacker, cfg.replace(eval_refine_from_scripted=True))
    for c in (DEFENDER, "pd"):
        np.testing.assert_array_equal(every.own_falsified[c], own.falsified(c, ATTACKER))
        np.testing.assert_array_equal(every.network_falsified[c], own.network_falsified[c])
        final = every.falsified(c, ATTACKER)
        assert bool((final >= own.falsified(c, ATTACKER)).all())
        for e in ("zero", "push", "random"):
            assert bool((final >= every.falsified(c, e)).all())
    for r, r_own in zip(every.attacker_strength(), own.attacker_strength()):
        assert r["own"] == r_own["attacker"] and r["attacker"] >= r["own"]
        assert r["at_least_as_strong"] == (r["own"] >= r["scripted"])
