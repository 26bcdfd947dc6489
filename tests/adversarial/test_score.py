"""The run score: worst satisfied fraction over the environments, lost states left out."""

from __future__ import annotations

import json
import math

import numpy as np

from adversarial.evaluation import evaluate
from adversarial.policies import AttackerPopulation, Defender
from adversarial.score import SCORE_JSON, Score, progress_score, read_score, score_evaluation
from adversarial.system import Verdict


def _evaluation(toy, toy_spec, cfg):
    defender = Defender(toy, cfg.defender_hidden)
    attacker = AttackerPopulation(toy, 2, cfg.attacker_hidden, cfg.noise_dim)
    return evaluate(toy, toy_spec, defender, attacker, cfg), (defender, attacker)


def test_score_is_the_worst_environment_on_states_not_lost(toy, toy_spec, fast_config):
    cfg = fast_config("n_test=64")
    ev, _ = _evaluation(toy, toy_spec, cfg)
    keep = ev.codes != Verdict.LOST
    assert 0 < keep.sum() < len(keep)  # the toy certifies some states lost, not all
    fractions, means = {}, {}
    for env in ev.environments:
        pair = ev.pairs["defender", env]
        ok = np.ones(len(keep), dtype=bool)
        for rho in pair.robustness.values():
            ok &= rho >= 0  # every requirement over the whole trajectory (stl check's verdict)
        fractions[env] = ok[keep].mean()
        means[env] = pair.combined[keep].mean()
    score = score_evaluation(ev)
    assert score.value == min(fractions.values())
    assert fractions[score.environment] == score.value
    assert math.isclose(score.tiebreak, min(means.values()))
    assert score.states == int(keep.sum())


def test_score_records_the_attacker_against_the_best_scripted_environment(toy, toy_spec,
                                                                          fast_config, tmp_path):
    ev, _ = _evaluation(toy, toy_spec, fast_config("n_test=64"))
    rates = {}
    for env in ev.environments:  # falsified on ALL states, lost ones included
        ok = np.all([rho >= 0 for rho in ev.pairs["defender", env].robustness.values()], axis=0)
        rates[env] = 1 - ok.mean()
    score = score_evaluation(ev)
    scripted = {k: v for k, v in rates.items() if k != "attacker"}
    assert math.isclose(score.attacker_rate, rates["attacker"])
    assert math.isclose(score.scripted_rate, max(scripted.values()))
    assert rates[score.scripted_best] == max(scripted.values())
    assert score.weak_attacker == (rates["attacker"] < max(scripted.values()))
    (tmp_path / SCORE_JSON).write_text(json.dumps(score.to_dict()))
    assert read_score(tmp_path) == score


def test_weak_attacker_flag():
    assert Score(1.0, 0.1, "attacker", 5, 0.1, 0.2, "full_brake").weak_attacker
    assert not Score(1.0, 0.1, "attacker", 5, 0.2, 0.2, "full_brake").weak_attacker
    assert not Score(1.0, 0.1, "attacker", 5).weak_attacker  # nothing measured: no claim


def test_all_lost_scores_nan_and_sorts_last(toy, toy_spec, fast_config):
    ev, _ = _evaluation(toy, toy_spec, fast_config())
    ev.codes = np.full_like(ev.codes, Verdict.LOST)
    score = score_evaluation(ev)
    assert math.isnan(score.value) and score.states == 0
    assert score.key() < Score(0.0, -5.0, "attacker", 1).key()
    assert score.to_dict()["value"] is None


def test_progress_score_leaves_random_streams_alone(toy, toy_spec, fast_config):
    import torch

    cfg = fast_config()
    _, (defender, attacker) = _evaluation(toy, toy_spec, cfg)
    torch.manual_seed(3)
    before = torch.get_rng_state()
    score = progress_score(toy, toy_spec, defender, attacker, cfg, 16)
    assert torch.equal(torch.get_rng_state(), before)
    assert 0 <= score.value <= 1
