"""Early stopping waits for the curriculum; trials with a weak attacker rank after the others."""

from __future__ import annotations

import math
from pathlib import Path

from adversarial.config import TrainConfig
from adversarial.sweep.cli import _curriculum_end
from adversarial.sweep.leaderboard import DONE, ERROR, STOPPED, Row, _order
from adversarial.sweep.runner import Experiment
from adversarial.sweep.space import parse_space
from adversarial.sweep.trial import TrialSetup


def _experiment(eval_every: int, max_iterations: int, curriculum_end: int) -> Experiment:
    setup = TrialSetup(plugin="toy", plugin_class=object, common=(), spec="", trials_dir="",
                       eval_every=eval_every, progress_states=8)
    return Experiment(directory=Path("."), name="x", setup=setup, param_space={},
                      early_stopping=True, max_iterations=max_iterations,
                      curriculum_end=curriculum_end)


def test_first_rung_comes_after_the_longest_curriculum():
    space = parse_space({"space": {"curriculum_fraction": {"range": [0.3, 0.8]}}})
    cfg = TrainConfig(iterations=120, H=40, H_max=100, curriculum_fraction=0.5)
    assert _curriculum_end(space, cfg, 120) == 96  # the space's largest fraction, not the base's
    assert _experiment(20, 120, 96).grace_period == 96
    assert _curriculum_end(None, cfg, 120) == 60
    assert _curriculum_end(None, TrainConfig(iterations=120, H=40), 120) == 0  # no curriculum
    searched = parse_space({"space": {"H_max": {"range": [60, 140]}}})
    assert _curriculum_end(searched, TrainConfig(iterations=120, H=40), 120) == 60
    assert _experiment(20, 120, 0).grace_period == 30  # a quarter of training at least
    # a curriculum over the whole run leaves nothing to stop: no scheduler at all
    assert _experiment(20, 120, 120).grace_period is None
    assert _experiment(0, 120, 0).grace_period is None


def _row(name: str, status: str, score: float, weak: bool = False) -> Row:
    return Row(trial=name, status=status, score=score, tiebreak=0.0, environment="attacker",
               iterations=10, train_seconds=1.0, params={}, run_dir=Path(name), weak_attacker=weak)


def test_weak_attackers_rank_after_every_trial_with_a_strong_one():
    rows = [_row("a", DONE, 0.99, weak=True), _row("b", DONE, 0.90), _row("c", STOPPED, 0.95),
            _row("d", ERROR, math.nan), _row("e", DONE, 0.80, weak=True), _row("f", DONE, 0.85)]
    order = [r.trial for r in sorted(rows, key=_order)]
    assert order == ["b", "f", "a", "e", "c", "d"]
    assert [r.attacker for r in rows] == ["weak", "ok", "", "", "weak", "ok"]


def test_influence_falls_back_to_the_leaderboard_place_when_the_score_saturates(tmp_path):
    from adversarial.sweep.leaderboard import influence, plot_influence

    space = parse_space({"space": {"lr_defender": {"log_range": [1e-4, 1e-2]},
                                   "batch_size": {"choice": [32, 64]}}})
    def row(i, score, tiebreak, lr, batch):
        return Row(trial=f"t{i}", status=DONE, score=score, tiebreak=tiebreak,
                   environment="attacker", iterations=1, train_seconds=1.0,
                   params={"lr_defender": lr, "batch_size": batch}, run_dir=Path("."))
    # most scores 1.0: the place (score, then tie-break) follows lr exactly, not the batch size
    rows = [row(i, 1.0 if i else 0.99, 0.01 * i, 1e-4 * (i + 1), (32, 64)[i % 2]) for i in range(6)]
    ranked = dict((d.key, s) for d, s in influence(rows, space.dimensions))
    assert math.isclose(ranked["lr_defender"], 1.0) and ranked["batch_size"] < 0.5
    assert plot_influence(rows, influence(rows, space.dimensions), tmp_path / "i.png").is_file()
    # with a spread of scores, the score decides (here it follows the batch size, not lr)
    rows = [row(i, 0.5 + 0.4 * (i % 2) + 0.01 * i, -0.01 * i, 1e-4 * (i + 1), (32, 64)[i % 2])
            for i in range(6)]
    ranked = influence(rows, space.dimensions)
    assert ranked[0][0].key == "batch_size" and ranked[0][1] > 0.95
