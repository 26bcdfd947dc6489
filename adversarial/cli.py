"""The ``advtrain`` and ``adveval`` commands.

``advtrain --plugin NAME [--spec FILE] [--iterations N] [--seed S] [--device D] [--out DIR]
[--resume DIR] [--set KEY=VALUE ...] [--config FILE.toml] [--list-plugins]`` trains, evaluates and
writes a run directory (default ``runs/<plugin>-<timestamp>/``)::

    config.json     resolved hyperparameters, seed, versions, command line, git commit
    spec.stl        the spec as used
    checkpoint.pt   networks, optimisers, RNG states, iteration (see adversarial.training)
    metrics.jsonl   one line per iteration
    report.json, report.md, plots/*.png, scenarios/*.csv   (see adversarial.report)

``adveval RUN_DIR`` re-evaluates a run from its checkpoint and rewrites the report.

Exit status: 0 done; 1 training failed (non-finite objective: the last good checkpoint is kept);
2 bad input (unknown plugin, bad spec or signal names, bad ``--set``, missing files), one line on
stderr; 130 interrupted by Ctrl-C (a checkpoint was saved: continue with ``--resume``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from stl.errors import STLError

__all__ = ["eval_main", "train_main"]

CONFIG_JSON, SPEC_FILE = "config.json", "spec.stl"


def _train_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="advtrain", description="Adversarial training of a controller against an STL spec.")
    p.add_argument("--plugin", help="system plugin name (see --list-plugins)")
    p.add_argument("--spec", help="spec file (.stl); default: the plugin's")
    p.add_argument("--iterations", type=int, help="training iterations (total, also on --resume)")
    p.add_argument("--seed", type=int, help="seed of every random stream of training")
    p.add_argument("--device", help="cpu or cuda")
    p.add_argument("--out", help="run directory (default runs/<plugin>-<timestamp>)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR exactly")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a hyperparameter (repeatable)")
    p.add_argument("--config", metavar="FILE.toml", help="hyperparameters from a TOML file")
    p.add_argument("--list-plugins", action="store_true", help="list plugins and exit")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-eval", action="store_true", help="train only; evaluate later with adveval")
    return p


def _fail(prog: str, err: BaseException) -> int:
    print(f"{prog}: error: {err}", file=sys.stderr)
    context = err.context() if isinstance(err, STLError) else ""
    if context:
        print(context, file=sys.stderr)
    return 2


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _versions() -> dict[str, str]:
    import numpy
    import torch

    try:
        from importlib.metadata import version

        own = version("stl-adversarial")
    except Exception:
        import stl

        own = getattr(stl, "__version__", "unknown")
    return {"python": platform.python_version(), "torch": torch.__version__,
            "numpy": numpy.__version__, "stl-adversarial": own}


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


def _set_threads(threads: int | None) -> None:
    import torch

    if threads is not None:
        torch.set_num_threads(threads)


def _list_plugins() -> int:
    from adversarial.registry import list_plugins

    plugins = list_plugins()
    if not plugins:
        print("no plugins found (is the package installed? pip install -e .)")
    width = max((len(n) for n in plugins), default=0)
    for name, cls in plugins.items():
        print(f"{name:<{width}}  {getattr(cls, 'description', '')}")
    return 0


def _load_spec(path: str | Path, system: Any) -> Any:
    from stl.spec import load_spec

    spec = load_spec(path)
    spec.check_signals(system.signal_names())
    return spec


def _print_table(report: dict[str, Any]) -> None:
    """One small table per (requirement, test set): controllers x environments -> satisfied share.

    The full rows (mean and min robustness too) are in report.md and report.json; the terminal
    gets the figure people look for first.
    """
    rows = report["evaluation"]
    envs = list(dict.fromkeys(r["environment"] for r in rows))
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    cell = {(r["requirement"], r["test_set"], r["controller"], r["environment"]):
            r["satisfied_fraction"] for r in rows}
    groups = list(dict.fromkeys((r["requirement"], r["test_set"]) for r in rows))
    counts = report.get("certification") or {}
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # pragma: no cover - rich is part of the train extra
        Console = Table = None  # noqa: N806
    console = None
    if Console is not None:
        console = Console()
        if not console.is_terminal:  # piped or captured: do not squeeze the table into 80 columns
            console = Console(width=140)
    for req, test_set in groups:
        n = counts.get(test_set, counts.get("total")) if test_set != "all" else counts.get("total")
        title = f"{req}: satisfied fraction, test set '{test_set}'" + (f" ({n} states)" if n else "")
        body = [[c] + [_fraction(cell.get((req, test_set, c, e))) for e in envs] for c in ctrls]
        if console is None:
            print(title)
            widths = [max(len(x) for x in col) for col in zip(["controller", *envs], *body)]
            for row in (["controller", *envs], *body):
                print("  ".join(x.rjust(w) if i else x.ljust(w)
                                for i, (x, w) in enumerate(zip(row, widths))))
            print()
            continue
        table = Table(title=title, title_justify="left")
        table.add_column("controller")
        for env in envs:
            table.add_column(env, justify="right")
        for row in body:
            table.add_row(*row)
        console.print(table)
    cert = report["certification"]
    print(f"certified test states: viable {cert['viable']}, lost {cert['lost']}, "
          f"undetermined {cert['undetermined']}")
    for f in report["falsification"]:
        if f["environment"] == "attacker":
            print(f"attacker falsifies {f['controller']} on {f['falsified_fraction']:.1%} "
                  f"of {f['lost_states']} lost states")


def _print_score(run_dir: Path) -> None:
    from adversarial.score import read_score

    score = read_score(run_dir)
    if score is not None:
        print(f"score: {score.value:.3f} (defender's worst satisfied fraction on the {score.states} "
              f"states not certified lost, against {score.environment}; tie-break "
              f"{score.tiebreak:.4g})")


def _fraction(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def _num(x: Any) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def _evaluate_and_report(trainer: Any, run_dir: Path) -> dict[str, Any]:
    from adversarial.evaluation import evaluate
    from adversarial.report import write_report
    from adversarial.score import SCORE_JSON, score_evaluation
    from adversarial.training import METRICS

    ev = evaluate(trainer.system, trainer.spec, trainer.defender, trainer.attacker, trainer.config)
    metrics_path = run_dir / METRICS
    metrics = [json.loads(ln) for ln in metrics_path.read_text().splitlines() if ln.strip()] \
        if metrics_path.exists() else []
    report = write_report(run_dir, trainer.system, ev, train_seconds=trainer.train_seconds,
                          iterations=trainer.iteration, metrics=metrics)
    _write_json(run_dir / SCORE_JSON, score_evaluation(ev).to_dict())
    return report


def _open_run(run_dir: Path, device: str | None = None, iterations: int | None = None) -> Any:
    """A :class:`Trainer` restored from ``run_dir`` (config.json, spec.stl, checkpoint.pt)."""
    from adversarial.config import resolve_config
    from adversarial.errors import TrainingError
    from adversarial.registry import load_plugin, make_system
    from adversarial.training import CHECKPOINT, Trainer

    cfg_path = run_dir / CONFIG_JSON
    if not cfg_path.is_file():
        raise TrainingError(f"{run_dir} is not a run directory (no {CONFIG_JSON})")
    try:
        saved = json.loads(cfg_path.read_text())
    except json.JSONDecodeError as exc:
        raise TrainingError(f"{cfg_path}: invalid JSON: {exc}") from None
    cls = load_plugin(saved["plugin"])
    defaults = {k: tuple(v) if isinstance(v, list) else v for k, v in saved["config"].items()}
    cfg = resolve_config(plugin_defaults=defaults, iterations=iterations, device=device)
    system = make_system(cls, cfg.dt)
    spec = _load_spec(run_dir / SPEC_FILE, system)
    trainer = Trainer(system, spec, cfg, run_dir)
    trainer.load_checkpoint(run_dir / CHECKPOINT)
    return trainer, saved


def _new_run(args: argparse.Namespace, argv: Sequence[str]) -> tuple[Any, Path]:
    from adversarial.config import resolve_config
    from adversarial.errors import TrainingError
    from adversarial.registry import load_plugin, make_system
    from adversarial.training import CHECKPOINT, Trainer

    if not args.plugin:
        raise TrainingError("give --plugin NAME (see --list-plugins) or --resume RUN_DIR")
    cls = load_plugin(args.plugin)
    cfg = resolve_config(plugin_defaults=getattr(cls, "default_hparams", {}),
                         config_file=args.config, overrides=args.set,
                         iterations=args.iterations, seed=args.seed, device=args.device)
    system = make_system(cls, cfg.dt)
    spec_path = Path(args.spec) if args.spec else Path(cls.default_spec)
    spec = _load_spec(spec_path, system)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(args.out) if args.out else Path("runs") / f"{args.plugin}-{stamp}"
    if (run_dir / CHECKPOINT).exists():
        raise TrainingError(f"{run_dir} already holds a run; continue it with --resume {run_dir}")
    trainer = Trainer(system, spec, cfg, run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / SPEC_FILE).write_text(spec.text)
    _write_json(run_dir / CONFIG_JSON, {
        "plugin": args.plugin, "config": cfg.to_dict(), "seed": cfg.seed,
        "spec": str(spec_path), "versions": _versions(), "command": ["advtrain", *argv],
        "git_commit": _git_commit(), "created": stamp,
    })
    return trainer, run_dir


def train_main(argv: Sequence[str] | None = None) -> int:
    """``advtrain``: train, evaluate, write the run directory; returns the exit status."""
    from adversarial.errors import TrainingError

    argv = list(sys.argv[1:] if argv is None else argv)
    args = _train_parser().parse_args(argv)
    try:
        if args.list_plugins:
            return _list_plugins()
        if args.resume:
            ignored = [f for f in ("plugin", "spec", "seed", "out", "config") if getattr(args, f)]
            if ignored or args.set:
                raise TrainingError("--resume continues a run with its saved settings; only "
                                    "--iterations and --device may change")
            run_dir = Path(args.resume)
            trainer, _ = _open_run(run_dir, args.device, args.iterations)
        else:
            trainer, run_dir = _new_run(args, argv)
    except (STLError, OSError) as err:
        return _fail("advtrain", err)
    _set_threads(trainer.config.threads)
    try:
        result = trainer.train(progress=not args.no_progress)
    except TrainingError as err:
        print(f"advtrain: error: {err}", file=sys.stderr)
        return 1
    if result.interrupted:
        print(f"interrupted at iteration {result.iterations}; checkpoint saved; continue with "
              f"advtrain --resume {run_dir}", file=sys.stderr)
        return 130
    print(f"trained {result.iterations} iterations in {result.train_seconds:.1f} s")
    if args.no_eval:
        return 0
    try:
        report = _evaluate_and_report(trainer, run_dir)
    except KeyboardInterrupt:
        print(f"interrupted during evaluation; the checkpoint is saved: adveval {run_dir}",
              file=sys.stderr)
        return 130
    _print_table(report)
    _print_score(run_dir)
    print(f"report: {run_dir / 'report.md'}")
    return 0


def eval_main(argv: Sequence[str] | None = None) -> int:
    """``adveval RUN_DIR [--device D]``: evaluate a run's checkpoint and rewrite its report."""
    p = argparse.ArgumentParser(prog="adveval", description="Evaluate a trained run.")
    p.add_argument("run_dir", help="a directory written by advtrain")
    p.add_argument("--device", help="cpu or cuda")
    args = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    run_dir = Path(args.run_dir)
    try:
        trainer, _ = _open_run(run_dir, args.device)
        _set_threads(trainer.config.threads)
        report = _evaluate_and_report(trainer, run_dir)
    except (STLError, OSError) as err:
        return _fail("adveval", err)
    _print_table(report)
    _print_score(run_dir)
    print(f"report: {run_dir / 'report.md'}")
    return 0
