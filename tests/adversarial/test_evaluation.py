"""Evaluation rows, test sets, certification, falsification, the population's worst member."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from adversarial.errors import PluginError
from adversarial.evaluation import ATTACKER, DEFENDER, evaluate
from adversarial.system import Verdict
from adversarial.training import Trainer

ROW_KEYS = {"controller", "environment", "test_set", "requirement", "satisfied_fraction",
            "robustness_mean", "robustness_min"}


@pytest.fixture
def evaluation(toy, toy_spec, fast_config):
    trainer = Trainer(toy, toy_spec, fast_config("attackers=2"))
    trainer.train()
    return evaluate(toy, toy_spec, trainer.defender, trainer.attacker, trainer.config), trainer


def test_rows_cover_every_pair_set_and_requirement(evaluation, toy):
    ev, trainer = evaluation
    controllers = [DEFENDER, *toy.baselines()]
    environments = [ATTACKER, *toy.scripted_environments()]
    assert ev.controllers == controllers and ev.environments == environments
    sets = {"all"} | {s for s, n in (("viable", ev.certification["viable"]),
                                     ("lost", ev.certification["lost"])) if n}
    assert sets == {"all", "viable", "lost"}  # the toy's test split has both kinds
    assert ev.certification["undetermined"] > 0  # and undetermined ones: "not lost" too
    sets.add("not lost")
    keys = {(r["controller"], r["environment"], r["test_set"], r["requirement"]) for r in ev.rows}
    assert keys == {(c, e, s, q) for c in controllers for e in environments for s in sets
                    for q in ("position", "speed")}
    for r in ev.rows:
        assert set(r) == ROW_KEYS
        assert 0 <= r["satisfied_fraction"] <= 1 and r["robustness_min"] <= r["robustness_mean"]
    assert sum(ev.certification.values()) == trainer.config.n_test


def test_rows_agree_with_per_state_robustness(evaluation):
    ev, _ = evaluation
    pair = ev.pairs[DEFENDER, "push"]
    row = next(r for r in ev.rows if (r["controller"], r["environment"], r["test_set"],
                                      r["requirement"]) == (DEFENDER, "push", "viable", "position"))
    rho = pair.robustness["position"][ev.codes == 1]
    assert row["satisfied_fraction"] == pytest.approx((rho > 0).mean())
    assert row["robustness_min"] == pytest.approx(rho.min())
    row = next(r for r in ev.rows if (r["controller"], r["environment"], r["test_set"],
                                      r["requirement"]) == (DEFENDER, "push", "not lost", "position"))
    rho = pair.robustness["position"][ev.codes != 2]
    assert row["satisfied_fraction"] == pytest.approx((rho >= 0).mean())


def test_robustness_is_G_over_the_whole_trajectory(evaluation, toy):
    ev, _ = evaluation
    run = ev.pairs["pd", ATTACKER].rollout
    x = run.states[..., 0].numpy()
    # G(G[0,0.2](|x| <= 1)) at 0 is the minimum over the trajectory of 1 - |x|.
    np.testing.assert_allclose(ev.pairs["pd", ATTACKER].robustness["position"],
                               (1 - np.abs(x)).min(axis=1), rtol=1e-12)


def test_lost_states_are_falsified_and_reported(evaluation):
    ev, _ = evaluation
    # A toy state is lost when it starts outside |x| <= 1: every environment falsifies it.
    for f in ev.falsification:
        assert f["lost_states"] == ev.certification["lost"] and f["falsified_fraction"] == 1.0


def test_reported_requirements_are_rows_only(toy, toy_spec, fast_config, monkeypatch):
    """A plugin's report_requirements are scored on the same rollouts as the spec's, as rows of
    their own; the pairs, the attacker's choice and the scenarios stay the spec's."""
    from stl.spec import parse_spec

    trainer = Trainer(toy, toy_spec, fast_config("attackers=2"))
    trainer.train()
    base = evaluate(toy, toy_spec, trainer.defender, trainer.attacker, trainer.config)
    monkeypatch.setattr(toy, "report_requirements",
                        lambda spec: parse_spec("require near: G(x <= 0.5 & x >= -0.5)"), raising=False)
    ev = evaluate(toy, toy_spec, trainer.defender, trainer.attacker, trainer.config)
    assert ev.reported == ["near"] and base.reported == []
    assert [r for r in ev.rows if r["requirement"] != "near"] == base.rows
    for key, pair in ev.pairs.items():
        assert set(pair.robustness) == set(toy_spec.names)
        np.testing.assert_array_equal(pair.combined, base.pairs[key].combined)
        # the reported requirement's rows are its robustness on the pair's own rollouts
        x = ev.pairs[DEFENDER, ATTACKER].rollout.states[..., 0].numpy() if key == (DEFENDER, ATTACKER) else None
        if x is not None:
            rho = (0.5 - np.abs(x)).min(axis=1)
            row = next(r for r in ev.rows if (r["controller"], r["environment"], r["test_set"],
                                              r["requirement"]) == (DEFENDER, ATTACKER, "all", "near"))
            assert row["satisfied_fraction"] == pytest.approx((rho >= 0).mean())
    assert ev.scenarios == base.scenarios
    monkeypatch.setattr(toy, "report_requirements", lambda spec: toy_spec, raising=False)
    with pytest.raises(PluginError, match="report_requirements"):
        evaluate(toy, toy_spec, trainer.defender, trainer.attacker, trainer.config)


@pytest.mark.parametrize("certified", [None, ("speed",)])
def test_population_keeps_the_worst_member_per_state(toy, toy_spec, fast_config, monkeypatch,
                                                     certified):
    # "Violating" counts the certified requirements only (all of them by default).
    monkeypatch.setattr(toy, "certified_requirements", lambda spec: certified, raising=False)
    # Without noise a member acts alike alone and in the population, so they can be compared.
    trainer = Trainer(toy, toy_spec, fast_config("attackers=3", "noise_dim=0"))
    trainer.train()
    ev = evaluate(toy, toy_spec, trainer.defender, trainer.attacker, trainer.config)
    kept = ev.pairs[DEFENDER, ATTACKER]
    combined, violated = [], []
    for k in range(3):
        single = copy.deepcopy(trainer.attacker)
        single.members = 1
        for w, b in zip(single.net.weights, single.net.biases):
            w.data, b.data = w.data[k:k + 1], b.data[k:k + 1]
        pair = evaluate(toy, toy_spec, trainer.defender, single, trainer.config).pairs[DEFENDER, ATTACKER]
        combined.append(pair.combined)
        violated.append(np.stack([r < 0 for k, r in pair.robustness.items()
                                  if certified is None or k in certified]).any(axis=0))
    combined, violated = np.stack(combined), np.stack(violated)
    # A violating member if there is one, the lowest weighted robustness among the candidates.
    candidates = np.where(violated.any(axis=0), violated, True)
    expected = np.where(candidates, combined, np.inf).min(axis=0)
    np.testing.assert_allclose(kept.combined, expected, rtol=1e-12, atol=1e-12)
    kept_violated = np.stack([r < 0 for k, r in kept.robustness.items()
                              if certified is None or k in certified]).any(axis=0)
    np.testing.assert_array_equal(kept_violated, violated.any(axis=0))


def test_scenarios_are_the_pairs_rollouts(evaluation):
    ev, trainer = evaluation
    for ctrl in ev.controllers:
        mine = [s for s in ev.scenarios if s["controller"] == ctrl]
        assert [s["rank"] for s in mine] == [1, 2]
        pair = ev.pairs[ctrl, ATTACKER]
        for s in mine:
            assert s["robustness"] == pair.combined[s["state_index"]]
            assert s["requirements"] == {k: v[s["state_index"]] for k, v in pair.robustness.items()}
            assert s["best_other"] in set(ev.controllers) - {ctrl}


def test_scenarios_tell_controllers_apart():
    from adversarial.evaluation import PairResult, _rank_scenarios

    # state 0: everyone fails (hopeless); 1: a fails, b saves it by 0.5; 2: a fails, b by 0.1;
    # 3: both satisfy; 4: a fails worst of all but so does b.
    rho = {"a": np.array([-1.0, -0.2, -0.3, 0.4, -2.0]), "b": np.array([-0.9, 0.3, -0.2 + 0.3, 0.5, -1.5])}
    pairs = {(c, ATTACKER): PairResult(c, ATTACKER, {"r": v}, v) for c, v in rho.items()}
    got = _rank_scenarios(pairs, ["a", "b"], 4)
    a = [s for s in got if s["controller"] == "a"]
    assert [s["state_index"] for s in a] == [1, 2, 4, 0]  # then margins -0.5 (4), -0.1 (0, 3)
    assert [s["why"] for s in a] == ["fails where b succeeds"] * 2 + ["weaker than b"] * 2
    assert a[0]["best_other"] == "b" and a[0]["best_other_robustness"] == 0.3
    b = [s for s in got if s["controller"] == "b"]
    assert [s["state_index"] for s in b] == [0, 3, 2, 4]  # b fails nothing a saves: by margin
    alone = _rank_scenarios({("a", ATTACKER): pairs["a", ATTACKER]}, ["a"], 2)
    assert [s["state_index"] for s in alone] == [4, 0] and alone[0]["best_other"] is None


def test_certified_requirements_choose_what_falsifies_and_scores(toy, toy_spec, fast_config,
                                                                 monkeypatch):
    """A certificate about part of the spec: falsification on lost states and the score count
    violations of that part only; the rows and pairs still hold every requirement."""
    from adversarial.score import score_evaluation

    trainer = Trainer(toy, toy_spec, fast_config())
    trainer.train()
    base = evaluate(toy, toy_spec, trainer.defender, trainer.attacker, trainer.config)
    assert base.certified == [] and base.falsification[0]["requirements"] == ["position", "speed"]
    monkeypatch.setattr(toy, "certified_requirements", lambda spec: ("speed",), raising=False)
    ev = evaluate(toy, toy_spec, trainer.defender, trainer.attacker, trainer.config)
    # Only the adapted attacker's rows change: its falsifier copy now breaks "speed" alone.
    scripted = [[r for r in e.rows if r["environment"] != ATTACKER] for e in (base, ev)]
    assert ev.certified == ["speed"] and scripted[0] == scripted[1] and len(ev.rows) == len(base.rows)
    lost = ev.codes == Verdict.LOST
    assert lost.any() and ev.falsification
    for f in ev.falsification:
        rho = ev.pairs[f["controller"], f["environment"]].robustness["speed"]
        assert f["requirements"] == ["speed"]
        assert f["falsified_fraction"] == pytest.approx((rho[lost] < 0).mean())
    keep = ev.codes != Verdict.LOST
    worst = min((ev.pairs[DEFENDER, e].robustness["speed"][keep] >= 0).mean() for e in ev.environments)
    assert score_evaluation(ev).value == pytest.approx(worst)
    for bad in (("nope",), (), "speed", (1,)):
        monkeypatch.setattr(toy, "certified_requirements", lambda spec, bad=bad: bad, raising=False)
        with pytest.raises(PluginError, match="certified_requirements"):
            evaluate(toy, toy_spec, trainer.defender, trainer.attacker, trainer.config)
