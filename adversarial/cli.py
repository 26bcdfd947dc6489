"""The ``advtrain`` and ``adveval`` commands.

``advtrain --plugin NAME [--spec FILE] [--iterations N] [--seed S] [--device D] [--dt DT]
[--out DIR] [--resume DIR] [--set KEY=VALUE ...] [--system KEY=VALUE ...] [--config FILE.toml]
[--list-plugins] [--check-plugin NAME] [--list-params] [--tensorboard DIR]`` trains, evaluates
and writes a run directory (default ``runs/<plugin>-<timestamp>/``)::

    config.json     resolved hyperparameters, system parameters and dt, seed, versions,
                    command line, git commit
    spec.stl        the spec as used
    checkpoint.pt   networks, optimisers, RNG states, iteration (see adversarial.training)
    metrics.jsonl   one line per iteration
    report.json, report.md, plots/*.png, scenarios/*.csv   (see adversarial.report)

``--set`` sets training hyperparameters (``adversarial.config``), ``--system`` the plugin's
physical parameters (its ``Params``; also a ``[system]`` table of the TOML config). Before any
training the plugin passes :func:`adversarial.check_system` (``--check-plugin NAME`` runs only
that).

``adveval RUN_DIR [--device D] [--system KEY=VALUE ...] [--out DIR]`` re-evaluates a run from its
checkpoint and rewrites its report; with ``--system`` (only the parameters the plugin lists in
``evaluation_params``) the trained networks are evaluated on the changed system and the report
goes to ``--out`` (default ``RUN_DIR/eval-KEY=VALUE...``).

Exit status: 0 done; 1 training diverged (non-finite objective, gradient or network output: the
last good checkpoint is kept); 2 bad input (unknown plugin, a plugin that fails its check or
produces NaN/inf during the run, bad spec or signal names, bad ``--set`` / ``--system``, missing
files, a damaged or edited run directory, a write that failed: disk full, read-only), one line on
stderr; 3 an unexpected internal error, one line (the traceback with ``--debug`` or
``STL_ADVERSARIAL_DEBUG=1``); 130 interrupted by Ctrl-C (a checkpoint was saved: continue with
``--resume``; a second Ctrl-C stops at once, the last complete checkpoint standing).

A run records the sha256 of its ``spec.stl``; ``--resume`` and ``adveval`` refuse a run whose
spec was edited since. ``advtrain --resume RUN_DIR --new-run NEW_DIR`` continues the checkpoint
as a new run with the edited spec (``config.json`` records its ``parent``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from adversarial import runs
from stl._main import DEBUG_ENV, guarded
from stl.errors import STLError

__all__ = ["eval_main", "run_settings", "train_main"]



def _train_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="advtrain", description="Adversarial training of a controller against an STL spec.")
    p.add_argument("--plugin", help="system plugin name (see --list-plugins)")
    p.add_argument("--spec", help="spec file (.stl); default: the plugin's")
    p.add_argument("--iterations", type=int, help="training iterations (total, also on --resume)")
    p.add_argument("--seed", type=int, help="seed of every random stream of training")
    p.add_argument("--device", help="cpu or cuda")
    p.add_argument("--dt", help="sampling period (default: the plugin's dt)")
    p.add_argument("--out", help="run directory (default runs/<plugin>-<timestamp>)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR exactly")
    p.add_argument("--new-run", metavar="NEW_DIR",
                   help="with --resume: continue RUN_DIR's checkpoint as a new run in NEW_DIR, with "
                        "RUN_DIR's current spec.stl (when it was edited)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a training hyperparameter (repeatable)")
    p.add_argument("--system", action="append", default=[], metavar="KEY=VALUE",
                   help="set a physical parameter of the plugin (repeatable; see --list-params)")
    p.add_argument("--config", metavar="FILE.toml",
                   help="hyperparameters (top level or [train]) and system parameters ([system])")
    p.add_argument("--list-plugins", action="store_true", help="list plugins and exit")
    p.add_argument("--list-params", action="store_true",
                   help="list the physical parameters of --plugin and exit")
    p.add_argument("--check-plugin", metavar="NAME",
                   help="run the conformance check on plugin NAME (with --system, --dt) and exit")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-eval", action="store_true", help="train only; evaluate later with adveval")
    p.add_argument("--tensorboard", metavar="DIR", help="also log the training metrics for "
                   "TensorBoard into DIR (needs the tensorboard extra)")
    p.add_argument("--debug", action="store_true",
                   help=f"show the traceback of an internal error (also {DEBUG_ENV}=1)")
    return p


def run_settings(argv: Sequence[str]) -> runs.RunSettings:
    """The new run an ``advtrain`` command line asks for (advsweep's trials are advtrain
    command lines, recorded as such).

    Example:
        >>> run_settings(["--plugin", "platoon", "--set", "iterations=5", "--seed", "2"])
        RunSettings(plugin='platoon', spec=None, config=None, sets=('iterations=5',), system=(), dt=None, iterations=None, seed=2, device=None, out=None)
    """
    return _run_settings(_train_parser().parse_args(list(argv)))


def _run_settings(args: argparse.Namespace) -> runs.RunSettings:
    return runs.RunSettings(plugin=args.plugin, spec=args.spec, config=args.config,
                            sets=tuple(args.set), system=tuple(args.system), dt=args.dt,
                            iterations=args.iterations, seed=args.seed, device=args.device,
                            out=args.out)


def _fail(prog: str, err: BaseException) -> int:
    print(f"{prog}: error: {err}", file=sys.stderr)
    context = err.context() if isinstance(err, STLError) else ""
    if context:
        print(context, file=sys.stderr)
    return 2


















def _list_plugins() -> int:
    from adversarial.registry import list_plugins

    plugins = list_plugins()
    if not plugins:
        print("no plugins found (is the package installed? pip install -e .)")
    width = max((len(n) for n in plugins), default=0)
    for name, cls in plugins.items():
        print(f"{name:<{width}}  {getattr(cls, 'description', '')}")
    return 0




def _print_table(report: dict[str, Any]) -> None:
    """The worst case over the environments per test set (controllers x requirements), then one
    small table per (requirement, test set): controllers x environments -> satisfied share.

    The full rows (mean and min robustness too) are in report.md and report.json; the terminal
    gets the figure people look for first.
    """
    from rich.console import Console
    from rich.table import Table

    from adversarial.report import satisfaction_tables, worst_case_tables

    console = Console()
    if not console.is_terminal:  # piped or captured: do not squeeze the table into 80 columns
        console = Console(width=140)
    for title, header, body in worst_case_tables(report) + satisfaction_tables(report):
        table = Table(title=title, title_justify="left")
        table.add_column("controller")
        for column in header[1:]:
            table.add_column(column, justify="right")
        for row in body:
            table.add_row(*row)
        console.print(table)
    cert = report["certification"]
    print(f"certified test states: viable {cert['viable']}, lost {cert['lost']}, "
          f"undetermined {cert['undetermined']}")
    for f in report["falsification"]:
        if f["environment"] == "attacker":
            on = f" (on {', '.join(f['requirements'])})" if f.get("requirements") else ""
            print(f"attacker falsifies {f['controller']} on {f['falsified_fraction']:.1%} "
                  f"of {f['lost_states']} lost states{on}")


def _print_score(run_dir: Path) -> None:
    from adversarial.score import read_score

    score = read_score(run_dir)
    if score is not None:
        print(f"score: {score.value:.3f} (defender's worst satisfied fraction on the {score.states} "
              f"states not certified lost, against {score.environment}; tie-break "
              f"{score.tiebreak:.4g})")


def _num(x: Any) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)
























def _check_plugin(args: argparse.Namespace) -> int:
    from adversarial.config import user_values
    from adversarial.registry import load_plugin

    cls = load_plugin(args.check_plugin)
    dt = user_values(config_file=args.config, overrides=args.set, dt=args.dt).get("dt")
    system = runs.checked_system(cls, runs.system_values(args.config, args.system), dt)
    print(f"plugin {args.check_plugin!r} conforms ({type(system).__module__}.{type(system).__name__},"
          f" dt = {system.dt:g}, {system.params})")
    return 0


def _list_params(args: argparse.Namespace) -> int:
    from adversarial.errors import TrainingError
    from adversarial.params import describe
    from adversarial.registry import load_plugin

    if not args.plugin:
        raise TrainingError("--list-params needs --plugin NAME")
    cls = load_plugin(args.plugin)
    rows = [("dt", "float", repr(cls.dt), "sampling period (default of --dt)")]
    rows += describe(cls.Params)
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    for row in rows:
        print("  ".join(x.ljust(w) for x, w in zip(row[:3], widths)) + "  " + row[3])
    return 0


def train_main(argv: Sequence[str] | None = None) -> int:
    """``advtrain``: train, evaluate, write the run directory; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _train_parser().parse_args(argv)
    inputs = [args.resume or args.plugin or args.check_plugin or "", args.spec or "",
              args.config or ""]
    return guarded("advtrain", lambda: _train(args, argv), inputs=inputs, debug=args.debug)


def _write_failed(prog: str, err: OSError, trainer: Any) -> int:
    """A write failed mid-run (disk full, read-only): one line, the checkpoint kept, exit 2."""
    where = f" {err.filename}" if err.filename else ""
    kept = (f"the last checkpoint (iteration {_checkpoint_iteration(trainer.last_checkpoint)}) "
            f"is intact" if trainer.last_checkpoint is not None else "no checkpoint was written")
    print(f"{prog}: error: cannot write{where}: {err.strerror or err}; {kept}", file=sys.stderr)
    return 2


def _checkpoint_iteration(path: Path) -> Any:
    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=True)["iteration"]
    except Exception:  # the message is about the write that failed; this is a detail
        return "?"


def _train(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from adversarial.errors import TrainingError
    from adversarial.training import METRICS, collapsed, read_metrics

    try:
        if args.list_plugins:
            return _list_plugins()
        if args.check_plugin:
            return _check_plugin(args)
        if args.list_params:
            return _list_params(args)
        if args.new_run and not args.resume:
            raise TrainingError("--new-run NEW_DIR starts from a checkpoint: give --resume RUN_DIR")
        if args.resume:
            ignored = [f for f in ("plugin", "spec", "seed", "out", "config", "dt") if getattr(args, f)]
            if ignored or args.set or args.system:
                raise TrainingError("--resume continues a run with its saved settings; only "
                                    "--iterations and --device may change")
            run_dir = Path(args.resume)
            if args.new_run:
                runs.fork_run(run_dir, Path(args.new_run), ["advtrain", *argv])
                run_dir = Path(args.new_run)
            trainer, _ = runs.open_run(run_dir, args.device, args.iterations)
        else:
            trainer, run_dir = runs.new_run(_run_settings(args), ["advtrain", *argv])
        callbacks = []
        if args.tensorboard:
            from adversarial.tensorboard import TensorBoardLog

            callbacks.append(TensorBoardLog(args.tensorboard))
    except (STLError, OSError) as err:
        return _fail("advtrain", err)
    runs.set_threads(trainer.config.threads)
    try:
        result = trainer.train(progress=not args.no_progress, callbacks=callbacks)
    except TrainingError as err:  # diverged: exit 1
        print(f"advtrain: error: {err}", file=sys.stderr)
        return 1
    except STLError as err:  # the plugin produced NaN/inf (NonFiniteError): its fault, exit 2
        return _fail("advtrain", err)
    except OSError as err:
        return _write_failed("advtrain", err, trainer)
    except KeyboardInterrupt:  # a second Ctrl-C: checkpoints are atomic, the last one stands
        kept = (f"the last checkpoint is {trainer.last_checkpoint}" if trainer.last_checkpoint
                else "no checkpoint was written")
        print(f"advtrain: interrupted; {kept}; continue with advtrain --resume {run_dir}",
              file=sys.stderr)
        return 130
    if result.interrupted:
        print(f"interrupted at iteration {result.iterations}; checkpoint saved; continue with "
              f"advtrain --resume {run_dir}", file=sys.stderr)
        return 130
    print(f"trained {result.iterations} iterations in {result.train_seconds:.1f} s")
    warning = collapsed(read_metrics(run_dir / METRICS))
    if warning:
        print(f"advtrain: warning: {warning}", file=sys.stderr)
    if args.no_eval:
        return 0
    try:
        report = runs.evaluate_and_report(trainer, run_dir)
    except TrainingError as err:  # the attacker's adaptation diverged
        print(f"advtrain: error: {err}", file=sys.stderr)
        return 1
    except STLError as err:
        return _fail("advtrain", err)
    except OSError as err:
        return _write_failed("advtrain", err, trainer)
    except KeyboardInterrupt:
        print(f"interrupted during evaluation; the checkpoint is saved: adveval {run_dir}",
              file=sys.stderr)
        return 130
    _print_table(report)
    _print_score(run_dir)
    print(f"report: {run_dir / 'report.md'}")
    return 0


def eval_main(argv: Sequence[str] | None = None) -> int:
    """``adveval RUN_DIR [--device D] [--system KEY=VALUE] [--out DIR]``: evaluate a run's checkpoint."""
    p = argparse.ArgumentParser(prog="adveval", description="Evaluate a trained run.")
    p.add_argument("run_dir", help="a directory written by advtrain")
    p.add_argument("--device", help="cpu or cuda")
    p.add_argument("--system", action="append", default=[], metavar="KEY=VALUE",
                   help="evaluate on a changed system (parameters the plugin allows; repeatable)")
    p.add_argument("--out", help="report directory (default: RUN_DIR; with --system: "
                                 "RUN_DIR/eval-KEY=VALUE...)")
    p.add_argument("--debug", action="store_true",
                   help=f"show the traceback of an internal error (also {DEBUG_ENV}=1)")
    argv = list(sys.argv[1:] if argv is None else argv)
    args = p.parse_args(argv)
    return guarded("adveval", lambda: _evaluate(args, argv), inputs=[args.run_dir],
                    debug=args.debug)


def _evaluate(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from adversarial.errors import TrainingError

    run_dir = Path(args.run_dir)
    trainer, evaluating = None, False
    try:
        if not (args.out or args.system):
            runs.refuse_links(run_dir)
        trainer, _ = runs.open_run(run_dir, args.device, system_changes=args.system)
        out_dir = Path(args.out) if args.out else None
        if args.system and out_dir is None:
            out_dir = run_dir / ("eval-" + ",".join(t.replace(" ", "") for t in args.system))
        if out_dir is not None:
            out_dir.mkdir(parents=True, exist_ok=True)
            runs.write_json(out_dir / "evaluation.json", {
                "run": str(run_dir), "system": runs.system_record(trainer.system),
                "changes": list(args.system), "versions": runs.versions(),
                "command": ["adveval", *argv],
            })
        runs.set_threads(trainer.config.threads)
        evaluating = True
        report = runs.evaluate_and_report(trainer, run_dir, out_dir)
    except TrainingError as err:
        if evaluating:  # the attacker's adaptation diverged
            print(f"adveval: error: {err}", file=sys.stderr)
            return 1
        return _fail("adveval", err)
    except STLError as err:
        return _fail("adveval", err)
    except OSError as err:
        return _write_failed("adveval", err, trainer) if evaluating else _fail("adveval", err)
    except KeyboardInterrupt:
        print("adveval: interrupted; the run directory is unchanged but for complete files",
              file=sys.stderr)
        return 130
    _print_table(report)
    _print_score(out_dir or run_dir)
    print(f"report: {(out_dir or run_dir) / 'report.md'}")
    return 0
