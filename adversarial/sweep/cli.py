"""The ``advsweep`` command: hyperparameter sweeps and multi-seed studies on Ray Tune.

``advsweep --plugin NAME [--spec FILE] [--config FILE.toml] [--set KEY=VALUE ...]
[--system KEY=VALUE ...] [--dt DT]
[--space SPACE.toml] [--trials N] [--search random|optuna] [--seeds K] [--seed S]
[--eval-every N] [--no-early-stop] [--address auto|HOST:PORT] [--cpus-per-trial C]
[--gpus-per-trial G] [--max-concurrent M] [--out DIR] [--resume DIR]``

Each trial is one ``advtrain`` run. With ``--space``, a sweep over the space; with ``--seeds K``
alone, a study of one configuration over K seeds; with both, a sweep, then the best and the base
configuration over K seeds each, compared. See ``docs/sweeps.md``.

Output directory (default ``runs/sweep-<plugin>-<timestamp>``)::

    sweep.json          the command line, for --resume
    tune/<name>/        Tune's experiment (state, per-trial result.json, progress.csv, events)
    trials/<trial>/     each trial's advtrain run directory (score.json, report.json, ...)
    leaderboard.csv     every trial, ranked; best.toml: the best configuration for --config
    plots/influence.png score against the most influential hyperparameters
    study.{json,csv,md} (--seeds alone) or best/, base/ with the same, and comparison.md

Exit status: 0 done; 1 no trial finished; 2 bad input (one line); 3 internal error (one line;
``--debug`` or ``STL_ADVERSARIAL_DEBUG=1`` for the traceback); 130 interrupted (continue with
``--resume DIR``: finished trials are kept).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from stl._main import guarded
from stl.errors import STLError

__all__ = ["main"]

SWEEP_JSON = "sweep.json"
PROG = "advsweep"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Sweeps and multi-seed studies of advtrain "
                                "runs on Ray Tune.")
    p.add_argument("--plugin", help="system plugin name (see advtrain --list-plugins)")
    p.add_argument("--spec", help="spec file (.stl); default: the plugin's")
    p.add_argument("--config", metavar="FILE.toml", help="hyperparameters of every trial (as advtrain)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="fix a hyperparameter for every trial (repeatable; wins over the space)")
    p.add_argument("--system", action="append", default=[], metavar="KEY=VALUE",
                   help="a system parameter of every trial (repeatable; as advtrain)")
    p.add_argument("--dt", help="sampling period of every trial (as advtrain)")
    p.add_argument("--space", metavar="SPACE.toml", help="search space (see docs/sweeps.md)")
    p.add_argument("--trials", type=int, help="samples drawn from the space (default: the space's "
                   "[sweep] trials, else 16)")
    p.add_argument("--search", choices=("random", "optuna"), help="search algorithm (default: the "
                   "space's, else optuna)")
    p.add_argument("--seeds", type=int, help="run the configuration (after a sweep: the best and the "
                   "base one) over K seeds and summarise")
    p.add_argument("--seed", type=int, help="training seed of every trial; first seed of --seeds")
    p.add_argument("--eval-every", type=int, help="iterations between progress scores for early "
                   "stopping (default: the space's, else iterations / 6; 0: none)")
    p.add_argument("--progress-states", type=int, default=200,
                   help="test states of a progress score (default 200)")
    p.add_argument("--no-early-stop", action="store_true", help="no ASHA early stopping")
    p.add_argument("--address", help="join a Ray cluster (auto or HOST:PORT); default: a local Ray "
                   "started and stopped by this command")
    p.add_argument("--cpus-per-trial", type=float, default=1.0, help="CPUs per trial (default 1)")
    p.add_argument("--gpus-per-trial", type=float, default=0.0,
                   help="GPUs per trial (default 0; > 0 trains on cuda unless --set device=...)")
    p.add_argument("--max-concurrent", type=int, help="at most this many trials at once")
    p.add_argument("--out", help="output directory (default runs/sweep-<plugin>-<timestamp>)")
    p.add_argument("--resume", metavar="DIR", help="continue an interrupted sweep (finished trials "
                   "are kept); only --address may be given with it")
    p.add_argument("--debug", action="store_true", help="tracebacks for internal errors")
    return p


class _BadInput(Exception):
    pass


def _fail(err: BaseException) -> int:
    print(f"{PROG}: error: {' '.join(str(err).split())}", file=sys.stderr)
    return 2


def _need_ray() -> None:
    try:
        import optuna  # noqa: F401
        import ray.tune  # noqa: F401
    except ImportError as exc:
        raise _BadInput(f"advsweep needs Ray Tune and Optuna ({exc.name} is missing): "
                        "pip install 'stl-adversarial[distributed]'") from None


def _settings(argv: Sequence[str]) -> tuple[argparse.Namespace, list[str], bool]:
    """Parsed arguments, the argv to record, and whether this continues a saved sweep."""
    args = _parser().parse_args(argv)
    if not args.resume:
        return args, list(argv), False
    given = [a for a in argv if a.startswith("--") and a.split("=")[0] not in
             ("--resume", "--address", "--debug")]
    if given:
        raise _BadInput(f"--resume continues a sweep with its saved settings; {given[0]} cannot "
                        "be given with it (only --address)")
    path = Path(args.resume) / SWEEP_JSON
    if not path.is_file():
        raise _BadInput(f"{args.resume} is not a sweep directory (no {SWEEP_JSON})")
    saved = json.loads(path.read_text())["argv"]
    resumed = _parser().parse_args(saved)
    resumed.out, resumed.address, resumed.debug = args.resume, args.address, args.debug
    return resumed, saved, True


def _base_point(space: Any, cfg: Any, spec: Any) -> dict[str, Any] | None:
    """The base configuration's values of the searched keys, if it lies inside the space."""
    from adversarial.sweep.space import WEIGHT, setting_text

    point: dict[str, Any] = {}
    for dim in space.dimensions:
        if dim.key.startswith(WEIGHT):
            value = spec.weights[dim.key[len(WEIGHT):]]
        else:
            value = getattr(cfg, dim.key)
        if dim.kind == "grid":
            return None
        if dim.kind == "choice":
            if setting_text(value) not in dim.values:
                return None
            point[dim.key] = setting_text(value)
        else:
            lo, hi = dim.values
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
                return None
            point[dim.key] = int(value) if dim.integer else float(value)
    return point or None


def _max_iterations(space: Any, cfg: Any) -> int:
    for dim in space.dimensions if space is not None else ():
        if dim.key == "iterations":
            return int(max(float(v) for v in dim.values))
    return cfg.iterations


def _curriculum_end(space: Any, cfg: Any, max_iterations: int) -> int:
    """The latest iteration at which any trial's horizon curriculum ends (0: no curriculum)."""
    fixed = space.fixed if space is not None else {}
    dims = {d.key: d for d in space.dimensions} if space is not None else {}
    if (cfg.H_max is None or cfg.H_max == cfg.H) and "H_max" not in dims and "H_max" not in fixed:
        return 0
    fractions = [float(fixed.get("curriculum_fraction", cfg.curriculum_fraction))]
    if "curriculum_fraction" in dims:
        fractions += [float(v) for v in dims["curriculum_fraction"].values]
    return round(min(1.0, max(fractions)) * max_iterations)


def _interrupted(grid: Any, expected: int) -> bool:
    return len(grid) < expected or grid.num_terminated + grid.num_errors < len(grid)


def _run(args: argparse.Namespace, argv: list[str], resume: bool) -> int:
    from adversarial.config import parse_override, resolve_config, user_values
    from adversarial.registry import load_plugin
    from adversarial.runs import checked_system, load_checked_spec, system_values
    from adversarial.sweep.space import SearchSpace, load_space

    if not args.plugin:
        raise _BadInput("give --plugin NAME (see advtrain --list-plugins)")
    for flag, value, low in (("--trials", args.trials, 1), ("--seeds", args.seeds, 1),
                             ("--eval-every", args.eval_every, 0),
                             ("--progress-states", args.progress_states, 1),
                             ("--max-concurrent", args.max_concurrent, 1)):
        if value is not None and value < low:
            raise _BadInput(f"{flag} {value}: expected an integer >= {low}")
    if not args.space and not args.seeds:
        raise _BadInput("give --space SPACE.toml (a sweep) and/or --seeds K (a multi-seed study)")
    if not (args.cpus_per_trial > 0 and args.gpus_per_trial >= 0):
        raise _BadInput("--cpus-per-trial must be > 0 and --gpus-per-trial >= 0")
    _need_ray()
    cls = load_plugin(args.plugin)
    # As advtrain: dt first (it creates the system), then the system's declared defaults.
    dt = user_values(config_file=args.config, overrides=args.set, dt=args.dt).get("dt")
    system = checked_system(cls, system_values(args.config, args.system), dt)
    cfg = resolve_config(plugin_defaults=system.default_hparams, config_file=args.config,
                         overrides=args.set, seed=args.seed, dt=system.dt)
    spec_path = str(Path(args.spec).resolve() if args.spec else Path(system.default_spec))
    spec = load_checked_spec(spec_path, system)
    space = load_space(args.space) if args.space else None
    fixed_keys = [parse_override(s)[0] for s in args.set]
    if space is not None:
        space.check_weights(spec.names, args.space)
        overlap = [k for k in (*space.keys, *space.fixed) if k in fixed_keys]
        if overlap:
            print(f"note: --set fixes {', '.join(overlap)} for every trial (not searched)")
            space = space.without(overlap)
    space = space or SearchSpace()
    sets = [f"{k}={v}" for k, v in space.fixed.items() if not k.startswith("weight.")] + args.set
    if args.gpus_per_trial > 0 and "device" not in fixed_keys:
        sets.append("device=cuda")
    fixed_weights = {k: v for k, v in space.fixed.items() if k.startswith("weight.")}
    out = Path(args.out) if args.out else Path("runs") / f"sweep-{args.plugin}-{time.strftime('%Y%m%d-%H%M%S')}"
    if not resume and (out / SWEEP_JSON).exists():
        raise _BadInput(f"{out} already holds a sweep; continue it with --resume {out}")
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        from adversarial.runs import write_json

        write_json(out / SWEEP_JSON, {"argv": argv, "created": time.strftime("%Y%m%d-%H%M%S"),
                                       "cwd": os.getcwd()})
    eval_every = args.eval_every if args.eval_every is not None else \
        space.settings.get("eval_every", max(1, cfg.iterations // 6))
    ctx = _Context(args=args, cls=cls, cfg=cfg, spec=spec, spec_path=spec_path, space=space,
                   sets=sets, fixed_weights=fixed_weights, out=out, eval_every=eval_every,
                   resume=resume)
    from adversarial.sweep.runner import ray_session

    with ray_session(args.address):
        if args.space:
            status = _sweep(ctx)
            if status != 0 or not args.seeds:
                return status
            from adversarial.sweep.leaderboard import BEST_SPEC, BEST_TOML

            best_extra = ["--config", str((out / BEST_TOML).resolve())]
            if (out / BEST_SPEC).is_file():
                best_extra += ["--spec", str((out / BEST_SPEC).resolve())]
            best = _study(ctx, out / "best", "best configuration of the sweep", best_extra)
            base = _study(ctx, out / "base", "base configuration", [])
            if best is None or base is None:
                return 130
            _compare(out, best, base)
            return 0
        result = _study(ctx, out, f"{args.plugin}: {args.seeds} seeds", [])
        return 130 if result is None else (0 if result["seeds"] else 1)


class _Context:
    def __init__(self, **kw: Any) -> None:
        self.__dict__.update(kw)


def _setup(ctx: Any, directory: Path, extra: Sequence[str], weights: dict[str, float]) -> Any:
    from adversarial.sweep.trial import TrialSetup, common_argv

    system = [a for kv in ctx.args.system for a in ("--system", kv)]
    if ctx.args.dt:
        system += ["--dt", ctx.args.dt]
    common = common_argv(ctx.args.plugin, ctx.spec_path, ctx.args.config, ctx.sets, system)
    if weights:
        from adversarial.sweep.trial import _weighted_spec

        path = _weighted_spec(ctx.spec_path, {k[len("weight."):]: float(v) for k, v in weights.items()},
                              directory)
        common += ("--spec", str(path.resolve()))
    return TrialSetup(plugin=ctx.args.plugin, plugin_class=ctx.cls, common=(*common, *extra),
                      spec=ctx.spec_path, trials_dir=str((directory / "trials").resolve()),
                      eval_every=ctx.eval_every, progress_states=ctx.args.progress_states)


def _sweep(ctx: Any) -> int:
    from adversarial.sweep.leaderboard import (
        DONE,
        best_toml,
        influence,
        leaderboard_rows,
        plot_influence,
        print_leaderboard,
        write_leaderboard,
    )
    from adversarial.sweep.runner import Experiment, run_experiment

    args, space = ctx.args, ctx.space
    trials = args.trials or space.settings.get("trials", 16)
    search = args.search or space.settings.get("search", "optuna")
    grid = math.prod(len(d.values) for d in space.dimensions if d.kind == "grid")
    if grid > 1 and search == "optuna":
        raise _BadInput("grid dimensions need --search random (Optuna samples; it does not grid)")
    base = _base_point(space, ctx.cfg, ctx.spec)
    setup = _setup(ctx, ctx.out, [], ctx.fixed_weights)
    max_it = _max_iterations(space, ctx.cfg)
    exp = Experiment(directory=ctx.out, name="sweep", setup=setup, param_space=space.to_tune(),
                     trials=trials, search=search, seed=ctx.cfg.seed,
                     early_stopping=not args.no_early_stop,
                     max_iterations=max_it, curriculum_end=_curriculum_end(space, ctx.cfg, max_it),
                     cpus=args.cpus_per_trial,
                     gpus=args.gpus_per_trial, max_concurrent=args.max_concurrent,
                     points=(base,) if base else (), total=trials * grid)
    print(f"sweep of {args.plugin}: {trials * grid} trials, {search} search, "
          + (f"ASHA early stopping from iteration {exp.grace_period}" if exp.grace_period
             else "no early stopping")
          + f"; output {ctx.out}" + ("; the first trial is the base configuration" if base else ""))
    start = time.perf_counter()
    results = run_experiment(exp, resume=ctx.resume, quiet=not args.debug)
    wall = time.perf_counter() - start
    interrupted = _interrupted(results, trials * grid)
    rows = leaderboard_rows(results, Path(setup.trials_dir), base, interrupted)
    keys = list(space.keys)
    csv_path = write_leaderboard(rows, keys, ctx.out)
    print_leaderboard(rows, keys)
    done = [r for r in rows if r.status == DONE]
    counts = {s: sum(r.status == s for r in rows) for s in dict.fromkeys(r.status for r in rows)}
    print(f"{len(rows)} trials in {wall:.0f} s of wall time this run: "
          + ", ".join(f"{n} {s}" for s, n in counts.items()) + f"; {csv_path}")
    if done:
        best = done[0]
        path = best_toml(best, keys, ctx.out)
        print(f"best: trial {best.trial}, score {best.score:.3f}; configuration: {path}")
        if best.weak_attacker:
            print("note: every finished trial's attacker falsified fewer test states than the best "
                  "scripted environment, so every score is an upper bound")
        ranked = influence(rows, space.dimensions)
        plot = plot_influence(rows, ranked, ctx.out / "plots" / "influence.png")
        if ranked:
            print("influence on the score: " + ", ".join(f"{d.key} {s:.2f}" for d, s in ranked)
                  + (f"; plot: {plot}" if plot else ""))
    if interrupted:
        print(f"interrupted; continue with: advsweep --resume {ctx.out}", file=sys.stderr)
        return 130
    return 0 if done else 1


def _study(ctx: Any, directory: Path, title: str, extra: Sequence[str]) -> dict[str, Any] | None:
    from ray import tune

    from adversarial.sweep.runner import Experiment, run_experiment
    from adversarial.sweep.study import STUDY_MD, cell, study, write_study

    args = ctx.args
    seeds = list(range(ctx.cfg.seed, ctx.cfg.seed + args.seeds))
    setup = _setup(ctx, directory, extra, ctx.fixed_weights)
    exp = Experiment(directory=directory, name="seeds", setup=setup,
                     param_space={"seed": tune.grid_search(seeds)}, trials=1, search="random",
                     seed=ctx.cfg.seed, cpus=args.cpus_per_trial, gpus=args.gpus_per_trial,
                     max_concurrent=args.max_concurrent, total=len(seeds))
    setup = exp.setup
    print(f"{title}: {len(seeds)} seeds ({seeds[0]}..{seeds[-1]}); output {directory}")
    results = run_experiment(exp, resume=ctx.resume, quiet=not args.debug)
    if _interrupted(results, len(seeds)):
        print(f"interrupted; continue with: advsweep --resume {ctx.out}", file=sys.stderr)
        return None
    run_dirs = sorted((Path(setup.trials_dir) / Path(r.path).name for r in results),
                      key=lambda p: p.name)
    result = study(run_dirs)
    write_study(result, directory, title)
    print(f"{title}: score {cell(result['score'])}, training {cell(result['train_seconds'], 1)} s"
          f" over {len(result['seeds'])} seeds" + (f", {len(result['failed'])} failed"
                                                  if result["failed"] else "")
          + f"; {directory / STUDY_MD}")
    for row in result["rows"]:
        if row["controller"] == "defender" and row["test_set"] != "lost":
            print(f"  defender vs {row['environment']} ({row['requirement']}, {row['test_set']}):"
                  f" {cell(row)}")
    return result


def _compare(out: Path, best: dict[str, Any], base: dict[str, Any]) -> None:
    from adversarial.sweep.study import cell
    from stl._output import atomic_write_text

    lines = ["# Best against base configuration", "",
             "Each cell: mean [95% confidence interval] (minimum) over the seeds.", "",
             "| configuration | seeds | score | training time (s) |", "|---|---:|---:|---:|"]
    for name, r in (("best of the sweep", best), ("base", base)):
        lines.append(f"| {name} | {len(r['seeds'])} | {cell(r['score'])} | "
                     f"{cell(r['train_seconds'], 1)} |")
    verdict = _verdict(best["score"], base["score"])
    lines += ["", verdict, ""]
    atomic_write_text(out / "comparison.md", "\n".join(lines))
    print(verdict)


def _verdict(best: dict[str, float], base: dict[str, float]) -> str:
    """Better only if the intervals do not overlap; a tie is reported as a tie."""
    if best["n"] < 2 or base["n"] < 2:
        return "too few seeds for a comparison (need 2 or more each)"
    if best["ci_low"] > base["ci_high"]:
        return "the best configuration is better than the base (95% intervals do not overlap)"
    if best["ci_high"] < base["ci_low"]:
        return "the best configuration is worse than the base over these seeds"
    return "tie: the 95% intervals of the score overlap"


def main(argv: Sequence[str] | None = None) -> int:
    """``advsweep``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    return guarded(PROG, lambda: _main(argv), inputs=[" ".join(argv)], debug="--debug" in argv)


def _main(argv: list[str]) -> int:
    from adversarial.errors import TrainingError

    try:
        args, saved, resume = _settings(argv)
        return _run(args, saved, resume)
    except (_BadInput, STLError, TrainingError, OSError) as err:
        return _fail(err)
