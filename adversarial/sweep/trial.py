"""One trial of a sweep: one ``advtrain`` run (train, evaluate, its own run directory).

A trial builds the ``advtrain`` command line of its configuration (the sweep's common arguments,
then ``--set KEY=VALUE`` for every sampled value) and runs it through ``advtrain``'s own code, so
its run directory is exactly what ``advtrain`` writes, ``config.json`` records a command that
reproduces it, and ``score.json`` holds its :class:`~adversarial.score.Score`.

Every ``eval_every`` iterations a training callback reports a progress score (:func:`~adversarial.score.progress_score`,
on ``progress_states`` test states, the attacker not adapted) for early stopping; at the end, the
score of the full evaluation with ``final = True``. A trial that Tune restarts (after ``--resume``)
continues from its run directory's checkpoint. A failing trial writes its one-line error to
``error.txt`` and raises :class:`TrialError`, which Tune records; the sweep goes on.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from adversarial.sweep.space import WEIGHT, setting_text
from adversarial.training import Callback, Trainer

__all__ = ["ERROR_FILE", "SEED", "TrialError", "TrialSetup", "run_trial", "trial_argv"]

ERROR_FILE = "error.txt"
SEED = "seed"


class TrialError(RuntimeError):
    """A trial failed; the message is the one-line error."""


@dataclass(frozen=True)
class TrialSetup:
    """What every trial of a sweep shares.

    Attributes:
        plugin: the plugin name.
        plugin_class: the plugin class when it was registered in-process (it is registered again
            in the worker; ``None`` for entry-point plugins, which the worker imports itself).
        common: ``advtrain`` arguments of every trial (``--plugin``, ``--spec``, ``--config``,
            system parameters, ``--set`` of fixed values), paths absolute.
        spec: the spec file (absolute), needed when requirement weights are searched.
        trials_dir: where the trials' run directories go (one per trial id).
        eval_every: iterations between progress scores (0: none).
        progress_states: test states of a progress score.
    """

    plugin: str
    plugin_class: Any
    common: tuple[str, ...]
    spec: str
    trials_dir: str
    eval_every: int
    progress_states: int


def _weighted_spec(spec_path: str, weights: Mapping[str, float], run_dir: Path) -> Path:
    from dataclasses import replace

    from stl.spec import Spec, load_spec

    spec = load_spec(spec_path)
    reqs = tuple(replace(r, weight=float(weights.get(r.name, r.weight))) for r in spec.requirements)
    path = run_dir / "sweep-spec.stl"
    run_dir.mkdir(parents=True, exist_ok=True)
    path.write_text(str(Spec(reqs, spec.params)) + "\n")
    return path


def trial_argv(params: Mapping[str, Any], setup: TrialSetup, run_dir: Path) -> list[str]:
    """The ``advtrain`` arguments of the trial with sampled ``params`` (writes a weighted spec)."""
    argv = list(setup.common) + ["--out", str(run_dir), "--no-progress"]
    weights = {k[len(WEIGHT):]: v for k, v in params.items() if k.startswith(WEIGHT)}
    if weights:
        argv += ["--spec", str(_weighted_spec(setup.spec, weights, run_dir))]
    for key, value in params.items():
        if key == SEED:
            argv += ["--seed", str(value)]
        elif not key.startswith(WEIGHT):
            argv += ["--set", f"{key}={setting_text(value)}"]
    return argv


class _ProgressReport(Callback):
    """Every ``every`` iterations (not at the end: the final evaluation follows), report the
    progress score to Tune, for early stopping."""

    def __init__(self, every: int, states: int, report: Callable[[dict[str, Any]], None]) -> None:
        self.every, self.states, self.report = every, states, report

    def on_iteration_end(self, trainer: Trainer, record: dict[str, Any]) -> None:
        from adversarial.score import progress_score

        it = trainer.iteration
        if self.every <= 0 or it % self.every or it >= trainer.config.iterations:
            return
        score = progress_score(trainer.system, trainer.spec, trainer.defender, trainer.attacker,
                               trainer.config, self.states)
        self.report({"iteration": it, "score": score.value, "tiebreak": score.tiebreak,
                     "worst_environment": score.environment, "train_seconds": trainer.train_seconds,
                     "train_satisfied": record["satisfied"], "final": False})


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _run(params: Mapping[str, Any], setup: TrialSetup, run_dir: Path,
         report: Callable[[dict[str, Any]], None]) -> None:
    from adversarial import runs
    from adversarial.cli import run_settings
    from adversarial.registry import register
    from adversarial.score import read_score
    from adversarial.training import CHECKPOINT

    start = time.perf_counter()
    if setup.plugin_class is not None:
        register(setup.plugin, setup.plugin_class)
    restarted = (run_dir / CHECKPOINT).is_file()
    if restarted:  # restarted by Tune after an interruption: continue
        trainer, _ = runs.open_run(run_dir)
    else:
        argv = trial_argv(params, setup, run_dir)
        trainer, _ = runs.new_run(run_settings(argv), ["advtrain", *argv])
    runs.set_threads(trainer.config.threads)
    if trainer.iteration < trainer.config.iterations:  # a restarted, trained run is left as it is
        trainer.train(callbacks=[_ProgressReport(setup.eval_every, setup.progress_states, report)])
    score = read_score(run_dir) if restarted else None
    if score is None:  # else it was evaluated before an interruption: score.json comes last
        runs.evaluate_and_report(trainer, run_dir)
        score = read_score(run_dir)
        assert score is not None  # written by evaluate_and_report
    report({"iteration": trainer.iteration, "score": score.value, "tiebreak": score.tiebreak,
            "worst_environment": score.environment, "train_seconds": trainer.train_seconds,
            "wall_seconds": time.perf_counter() - start, "final": True})


def run_trial(params: dict[str, Any], setup: TrialSetup,
              report: Callable[[dict[str, Any]], None] | None = None,
              run_dir: str | Path | None = None) -> None:
    """Tune's trainable: run the trial with sampled ``params`` (``seed`` becomes ``--seed``).

    Outside Tune, pass ``report`` (called with each result) and ``run_dir``.

    Raises:
        TrialError: anything went wrong (bad configuration, diverged training, a plugin error);
            its message, one line, is also in the run directory's ``error.txt``.
    """
    if report is None or run_dir is None:
        from ray import tune

        report = report or tune.report
        run_dir = run_dir or Path(setup.trials_dir) / tune.get_context().get_trial_id()
    run_dir = Path(run_dir)
    try:
        _run(params, setup, run_dir, report)
    except Exception as exc:
        line = _one_line(exc)
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / ERROR_FILE).write_text(line + "\n")
        raise TrialError(line) from None


def read_error(run_dir: str | Path) -> str | None:
    """The one-line error a failed trial left, or ``None``."""
    path = Path(run_dir) / ERROR_FILE
    return path.read_text().strip() if path.is_file() else None


def common_argv(plugin: str, spec: str | None, config: str | None, sets: Sequence[str],
                system: Sequence[str] = ()) -> tuple[str, ...]:
    """The ``advtrain`` arguments every trial shares (paths made absolute)."""
    argv = ["--plugin", plugin]
    if spec:
        argv += ["--spec", str(Path(spec).resolve())]
    if config:
        argv += ["--config", str(Path(config).resolve())]
    argv += list(system)
    for s in sets:
        argv += ["--set", s]
    return tuple(argv)
