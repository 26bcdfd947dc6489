"""Ray and Ray Tune: start or join Ray, run (or restore) one Tune experiment of trials.

An experiment is stored by Tune itself under ``<dir>/tune/<name>`` (its experiment state, each
trial's ``result.json``, ``progress.csv`` and TensorBoard events from Tune's default loggers);
the trials' ``advtrain`` run directories go to ``<dir>/trials/<trial id>``. Restoring an
experiment keeps every finished and every failed trial and restarts only the unfinished ones,
which continue from their run directory's checkpoint.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from adversarial.sweep.trial import TrialSetup, run_trial

__all__ = ["Experiment", "ray_session", "run_experiment"]

# Tune's metric: the score, larger is better.
METRIC, MODE = "score", "max"


@contextmanager
def ray_session(address: str | None) -> Iterator[None]:
    """Join Ray at ``address`` (``auto``, ``HOST:PORT``) or start a local one; stop it after.

    If this process is already connected to Ray, that session is used as it is.

    A local Ray listens on the loopback interface only, and Ray's usage statistics are off unless
    the environment turns them on (``RAY_USAGE_STATS_ENABLED=1``).
    """
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    # Tune must not move trials into their Tune folders: paths given by the user stay valid.
    os.environ.setdefault("RAY_CHDIR_TO_TRIAL_DIR", "0")
    import ray

    if ray.is_initialized():  # the caller (a notebook, a test) holds a Ray session: use it
        yield
        return

    kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                          "logging_level": logging.WARNING}
    if address is None:
        kw.update(_node_ip_address="127.0.0.1", object_store_memory=256 * 1024**2)
    ray.init(address=address, **kw)
    try:
        yield
    finally:
        ray.shutdown()


@dataclass(frozen=True)
class Experiment:
    """One Tune experiment.

    Attributes:
        directory: where ``tune/`` and ``trials/`` go.
        name: the experiment's name (``tune/<name>``).
        setup: what every trial shares.
        param_space: Tune's parameter space (domains, grid searches, fixed values).
        trials: samples to draw (Tune's ``num_samples``; grids multiply it).
        search: ``"random"`` or ``"optuna"``.
        seed: seeds the search algorithm's sampler.
        early_stopping: ASHA on the progress score (needs ``setup.eval_every > 0``).
        max_iterations: the largest ``iterations`` of any trial (ASHA's ``max_t``).
        curriculum_end: the last iteration of any trial's horizon curriculum (0: none); ASHA's
            first rung comes after it, since a progress score taken on a short horizon says
            little about the final one.
        cpus, gpus: resources of one trial.
        max_concurrent: at most this many trials at once (``None``: as resources allow).
        points: configurations to evaluate first (e.g. the base configuration).
        total: the number of trials (``trials`` times the grid's size), for progress lines.
    """

    directory: Path
    name: str
    setup: TrialSetup
    param_space: dict[str, Any]
    trials: int = 1
    search: str = "random"
    seed: int = 0
    early_stopping: bool = False
    max_iterations: int = 1
    curriculum_end: int = 0
    cpus: float = 1.0
    gpus: float = 0.0
    max_concurrent: int | None = None
    points: tuple[dict[str, Any], ...] = ()
    total: int = 1

    @property
    def grace_period(self) -> int | None:
        """ASHA's first rung (iterations), or ``None`` when nothing can be stopped early."""
        if not (self.early_stopping and self.setup.eval_every > 0):
            return None
        grace = max(self.setup.eval_every, self.max_iterations // 4, self.curriculum_end)
        return grace if grace < self.max_iterations else None

    @property
    def path(self) -> Path:
        """Tune's experiment folder."""
        return self.directory / "tune" / self.name


def _search_algorithm(exp: Experiment) -> Any:
    if exp.search == "optuna":
        from ray.tune.search.optuna import OptunaSearch

        return OptunaSearch(metric=METRIC, mode=MODE, seed=exp.seed,
                            points_to_evaluate=list(exp.points) or None)
    from ray.tune.search.basic_variant import BasicVariantGenerator

    return BasicVariantGenerator(random_state=exp.seed, points_to_evaluate=list(exp.points) or None)


def _scheduler(exp: Experiment) -> Any:
    grace = exp.grace_period
    if grace is None:
        return None
    from ray.tune.schedulers import ASHAScheduler

    return ASHAScheduler(time_attr="iteration", max_t=exp.max_iterations, grace_period=grace,
                         reduction_factor=2)


def _echo(total: int, trials_dir: str) -> Any:
    """A Tune callback printing one line per finished or failed trial."""
    from ray.tune import Callback

    from adversarial.sweep.trial import read_error

    class Echo(Callback):
        def __init__(self) -> None:
            self.done = 0

        def _line(self, trial: Any, text: str) -> None:
            self.done += 1
            print(f"[{self.done}/{total}] trial {trial.trial_id}: {text}", flush=True)

        def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            result = trial.last_result or {}
            if result.get("final"):
                text = (f"score {result['score']:.3f} (worst: {result['worst_environment']}), "
                        f"{result['train_seconds']:.0f} s of training")
            else:
                text = (f"stopped early at iteration {result.get('iteration', 0)} "
                        f"(progress score {result.get('score', float('nan')):.3f})")
            self._line(trial, text)

        def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            error = read_error(Path(trials_dir) / trial.trial_id)
            self._line(trial, f"failed: {error or 'see the Tune error file'}")

    return Echo()


def run_experiment(exp: Experiment, *, resume: bool = False, quiet: bool = True) -> Any:
    """Run ``exp`` (or restore it when ``resume`` and Tune saved it); Tune's ``ResultGrid``.

    ``quiet`` silences Tune's own log lines (a failed trial's traceback among them: the trial's
    one-line error is printed and kept in its run directory, the traceback in Tune's folder).
    """
    loggers = [logging.getLogger(name) for name in ("ray.tune", "ray.train", "ray.air")]
    levels = [lg.level for lg in loggers]
    if quiet:
        for lg in loggers:
            lg.setLevel(logging.CRITICAL)
    try:
        return _fit(exp, resume)
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def _fit(exp: Experiment, resume: bool) -> Any:
    from ray import tune

    trainable = tune.with_parameters(_trainable, setup=exp.setup)
    trainable = tune.with_resources(trainable, {"cpu": exp.cpus, "gpu": exp.gpus})
    if resume and tune.Tuner.can_restore(str(exp.path)):
        tuner = tune.Tuner.restore(str(exp.path), trainable, resume_unfinished=True,
                                   resume_errored=False, restart_errored=False)
        return tuner.fit()
    from ray.tune import FailureConfig, RunConfig, TuneConfig

    def dirname(trial: Any) -> str:
        return trial.trial_id

    tuner = tune.Tuner(
        trainable,
        param_space=exp.param_space,
        tune_config=TuneConfig(metric=METRIC, mode=MODE, search_alg=_search_algorithm(exp),
                               scheduler=_scheduler(exp), num_samples=exp.trials,
                               max_concurrent_trials=exp.max_concurrent, reuse_actors=True,
                               trial_name_creator=dirname, trial_dirname_creator=dirname),
        run_config=RunConfig(name=exp.name, storage_path=str((exp.directory / "tune").resolve()),
                             failure_config=FailureConfig(max_failures=0, fail_fast=False),
                             verbose=0, callbacks=[_echo(exp.total, exp.setup.trials_dir)]),
    )
    return tuner.fit()


def _trainable(config: dict[str, Any], setup: TrialSetup) -> None:
    # Tune imports this module in its workers; the trial runs there.
    sys.stdout.flush()
    run_trial(dict(config), setup)
