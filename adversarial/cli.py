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
import hashlib
import json
import platform
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from stl._main import DEBUG_ENV, guarded
from stl._output import atomic_write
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


def _write_text(path: Path, text: str) -> None:
    # Atomic (a temporary file renamed over the old one, removed on failure): a reader never
    # sees half a record.
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def _write_json(path: Path, data: Any) -> None:
    _write_text(path, json.dumps(data, indent=2) + "\n")


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


# Every name advtrain writes in a run directory: none may be a symbolic link (whose target,
# anywhere on the machine, would be replaced).
_RUN_NAMES = (CONFIG_JSON, SPEC_FILE, "checkpoint.pt", "metrics.jsonl", "report.json", "report.md",
              "plots", "scenarios", "evaluation.json", "score.json")


def _refuse_links(run_dir: Path) -> None:
    from adversarial.errors import TrainingError

    for name in _RUN_NAMES:
        if (run_dir / name).is_symlink():
            raise TrainingError(f"{run_dir / name} is a symbolic link; advtrain writes only "
                                "regular files in a run directory: remove it or choose another --out")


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
            print(f"attacker falsifies {f['controller']} on {f['falsified_fraction']:.1%} "
                  f"of {f['lost_states']} lost states")


def _print_score(run_dir: Path) -> None:
    from adversarial.score import read_score

    score = read_score(run_dir)
    if score is not None:
        print(f"score: {score.value:.3f} (defender's worst satisfied fraction on the {score.states} "
              f"states not certified lost, against {score.environment}; tie-break "
              f"{score.tiebreak:.4g})")


def _num(x: Any) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def _system_values(config_file: str | None, pairs: Sequence[str]) -> dict[str, Any]:
    """System parameters: the TOML ``[system]`` table, then ``--system KEY=VALUE`` in order."""
    from adversarial.config import read_config_file
    from adversarial.params import parse_pair

    values = dict(read_config_file(config_file)[1]) if config_file else {}
    for text in pairs:
        key, value = parse_pair(text, "--system")
        values[key] = value
    return values


def _checked_system(cls: Any, params: Any, dt: Any) -> Any:
    """The plugin instance, after it passed the conformance check (else SystemCheckError)."""
    from adversarial.checks import check_system
    from adversarial.registry import make_system

    system = make_system(cls, params, dt)
    check_system(system)
    return system


def _system_record(system: Any) -> dict[str, Any]:
    from adversarial.params import to_json

    return {"dt": system.dt, "params": to_json(system.params)}


def _check_device(device: str) -> None:
    import torch

    from adversarial.errors import ConfigError

    if not device.startswith("cuda"):
        return
    if not torch.cuda.is_available():
        raise ConfigError(f"device = {device!r}: CUDA is not available here (torch "
                          f"{torch.__version__}, {torch.cuda.device_count()} GPU(s)); use --device cpu")
    index = int(device.partition(":")[2] or 0)
    if index >= torch.cuda.device_count():
        raise ConfigError(f"device = {device!r}: this machine has {torch.cuda.device_count()} GPU(s)")


def _evaluate_and_report(trainer: Any, run_dir: Path, out_dir: Path | None = None) -> dict[str, Any]:
    from adversarial.evaluation import evaluate
    from adversarial.report import write_report
    from adversarial.score import SCORE_JSON, score_evaluation
    from adversarial.training import METRICS, read_metrics

    ev = evaluate(trainer.system, trainer.spec, trainer.defender, trainer.attacker, trainer.config)
    metrics = read_metrics(run_dir / METRICS)
    report = write_report(out_dir or run_dir, trainer.system, ev,
                          train_seconds=trainer.train_seconds, iterations=trainer.iteration,
                          metrics=metrics)
    _write_json((out_dir or run_dir) / SCORE_JSON, score_evaluation(ev).to_dict())
    return report


def _read_record(run_dir: Path) -> dict[str, Any]:
    from adversarial.errors import TrainingError

    cfg_path = run_dir / CONFIG_JSON
    if not cfg_path.is_file():
        raise TrainingError(f"{run_dir} is not a run directory (no {CONFIG_JSON})")
    try:
        saved = json.loads(cfg_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TrainingError(f"{cfg_path}: invalid JSON: {exc}") from None
    if not isinstance(saved, dict):
        raise TrainingError(f"{cfg_path}: expected a JSON object, got {type(saved).__name__}")
    for key, kind in (("plugin", str), ("config", dict)):
        if not isinstance(saved.get(key), kind):
            raise TrainingError(f"{cfg_path}: {key!r} is missing or not a {kind.__name__}")
    system = saved.get("system", {"params": {}})
    if not (isinstance(system, dict) and isinstance(system.get("params", {}), dict)):
        raise TrainingError(f"{cfg_path}: 'system' must be an object with a 'params' object")
    return saved


def _open_run(run_dir: Path, device: str | None = None, iterations: int | None = None,
              system_changes: Sequence[str] = ()) -> tuple[Any, dict[str, Any]]:
    """A :class:`Trainer` restored from ``run_dir`` (config.json, spec.stl, checkpoint.pt).

    ``system_changes`` (``KEY=VALUE``, adveval only) change parameters the plugin lists in
    ``evaluation_params``; the networks are then loaded into the changed system.
    """
    from adversarial.config import resolve_config
    from adversarial.errors import ConfigError, TrainingError
    from adversarial.registry import load_plugin
    from adversarial.training import CHECKPOINT, Trainer

    saved = _read_record(run_dir)
    cls = load_plugin(saved["plugin"])
    recorded = dict(saved["config"])
    record = saved.get("system", {})
    params = dict(record.get("params", {}))
    dt = recorded.get("dt", record.get("dt"))
    trained = _checked_system(cls, params, dt)
    system = trained
    if system_changes:
        changes = _system_values(None, system_changes)
        allowed = tuple(trained.evaluation_params)
        refused = [k for k in changes if k not in allowed]
        if refused:
            raise ConfigError(
                f"--system {refused[0]}: plugin {trained.name!r} does not declare that its trained "
                f"networks fit another {refused[0]} (evaluation_params: "
                f"{', '.join(allowed) if allowed else 'none'})")
        system = _checked_system(cls, {**params, **changes}, trained.dt)
        _check_same_interfaces(trained, system)
    cfg = resolve_config(recorded=recorded, iterations=iterations, device=device)
    _check_device(cfg.device)
    _check_spec_unchanged(run_dir, saved)
    spec = _load_spec(run_dir / SPEC_FILE, system)
    trainer = Trainer(system, spec, cfg, run_dir)
    trainer.load_checkpoint(run_dir / CHECKPOINT)
    if iterations is not None and iterations < trainer.iteration:
        raise TrainingError(f"--iterations {iterations} is below the {trainer.iteration} iterations "
                            f"already done in {run_dir}; give at least {trainer.iteration}")
    return trainer, saved


def _check_spec_unchanged(run_dir: Path, saved: dict[str, Any]) -> None:
    """The run's spec.stl is the one it was trained on (its recorded sha256), or an error."""
    from adversarial.errors import TrainingError

    recorded = saved.get("spec_sha256")
    path = run_dir / SPEC_FILE
    if recorded is None or not path.is_file():  # older runs recorded no hash; load_spec reports
        return
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise TrainingError(f"cannot read {path}: {exc}") from None
    if _sha256(text) != recorded:
        raise TrainingError(
            f"{path} was edited after the run recorded it (sha256 {_sha256(text)[:12]}, recorded "
            f"{str(recorded)[:12]}): the run record must stay true; restore it, or continue from "
            f"this checkpoint with the edited spec as a new run: advtrain --resume {run_dir} "
            "--new-run NEW_DIR")


def _fork_run(run_dir: Path, new_dir: Path, argv: Sequence[str]) -> None:
    """Start ``new_dir`` from ``run_dir``'s checkpoint with ``run_dir``'s current spec.stl.

    The new run records where it came from (``parent``: run, iteration, the spec hash the parent
    recorded); ``run_dir`` itself is not touched.
    """
    from adversarial.errors import TrainingError
    from adversarial.training import CHECKPOINT, METRICS, read_metrics

    saved = _read_record(run_dir)
    if new_dir.exists() and any(new_dir.iterdir()):
        raise TrainingError(f"--new-run {new_dir}: the directory exists and is not empty")
    if not (run_dir / CHECKPOINT).is_file():
        raise TrainingError(f"{run_dir} has no {CHECKPOINT} to start a new run from")
    try:
        spec_text = (run_dir / SPEC_FILE).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise TrainingError(f"cannot read {run_dir / SPEC_FILE}: {exc}") from None
    import torch

    ckpt = torch.load(run_dir / CHECKPOINT, map_location="cpu", weights_only=True)
    iteration = int(ckpt.get("iteration", 0)) if isinstance(ckpt, dict) else 0
    new_dir.mkdir(parents=True, exist_ok=True)
    atomic_write(new_dir / CHECKPOINT, lambda tmp: shutil.copyfile(run_dir / CHECKPOINT, tmp))
    records = [r for r in read_metrics(run_dir / METRICS) if r["iteration"] <= iteration]
    _write_text(new_dir / METRICS, "".join(json.dumps(r) + "\n" for r in records))
    _write_text(new_dir / SPEC_FILE, spec_text)
    _write_json(new_dir / CONFIG_JSON, {
        **saved, "spec_sha256": _sha256(spec_text), "command": ["advtrain", *argv],
        "created": time.strftime("%Y%m%d-%H%M%S"),
        "parent": {"run": str(run_dir), "iteration": iteration,
                   "spec_sha256": saved.get("spec_sha256")},
    })


def _check_same_interfaces(trained: Any, changed: Any) -> None:
    """The networks of ``trained`` fit ``changed``: same observation and action sizes."""
    from adversarial.errors import ConfigError

    # A defender shared by K copies maps one block of observations to one block of actions.
    for what, get in (("defender observations per copy", lambda s: len(s.defender_obs) // s.defender_copies),
                      ("attacker observations", lambda s: len(s.attacker_obs)),
                      ("defender actions per copy", lambda s: s.defender_action.dim // s.defender_copies),
                      ("attacker actions", lambda s: s.attacker_action.dim),
                      ("noise_dim", lambda s: s.noise_dim)):
        if get(trained) != get(changed):
            raise ConfigError(f"--system: the changed system has {get(changed)} {what}, the trained "
                              f"networks {get(trained)}; they do not fit")


def _new_run(args: argparse.Namespace, argv: Sequence[str]) -> tuple[Any, Path]:
    from adversarial.config import resolve_config, user_values
    from adversarial.errors import TrainingError
    from adversarial.registry import load_plugin
    from adversarial.training import CHECKPOINT, Trainer

    if not args.plugin:
        raise TrainingError("give --plugin NAME (see --list-plugins) or --resume RUN_DIR")
    cls = load_plugin(args.plugin)
    # dt is needed to create the system, whose declarations (default_hparams) come next.
    dt = user_values(config_file=args.config, overrides=args.set, dt=args.dt).get("dt")
    system = _checked_system(cls, _system_values(args.config, args.system), dt)
    cfg = resolve_config(plugin_defaults=system.default_hparams, config_file=args.config,
                         overrides=args.set, iterations=args.iterations, seed=args.seed,
                         device=args.device, dt=system.dt)
    _check_device(cfg.device)
    spec_path = Path(args.spec) if args.spec else Path(system.default_spec)
    spec = _load_spec(spec_path, system)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(args.out) if args.out else Path("runs") / f"{args.plugin}-{stamp}"
    if (run_dir / CHECKPOINT).exists():
        raise TrainingError(f"{run_dir} already holds a run; continue it with --resume {run_dir}")
    _refuse_links(run_dir)
    trainer = Trainer(system, spec, cfg, run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    _write_text(run_dir / SPEC_FILE, spec.text)
    _write_json(run_dir / CONFIG_JSON, {
        "plugin": args.plugin, "config": cfg.to_dict(), "system": _system_record(system),
        "seed": cfg.seed, "spec": str(spec_path), "spec_sha256": _sha256(spec.text),
        "versions": _versions(),
        "command": ["advtrain", *argv], "git_commit": _git_commit(), "created": stamp,
    })
    return trainer, run_dir


def _check_plugin(args: argparse.Namespace) -> int:
    from adversarial.config import user_values
    from adversarial.registry import load_plugin

    cls = load_plugin(args.check_plugin)
    dt = user_values(config_file=args.config, overrides=args.set, dt=args.dt).get("dt")
    system = _checked_system(cls, _system_values(args.config, args.system), dt)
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
                _fork_run(run_dir, Path(args.new_run), argv)
                run_dir = Path(args.new_run)
            trainer, _ = _open_run(run_dir, args.device, args.iterations)
        else:
            trainer, run_dir = _new_run(args, argv)
        callbacks = []
        if args.tensorboard:
            from adversarial.tensorboard import TensorBoardLog

            callbacks.append(TensorBoardLog(args.tensorboard))
    except (STLError, OSError) as err:
        return _fail("advtrain", err)
    _set_threads(trainer.config.threads)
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
    if args.no_eval:
        return 0
    try:
        report = _evaluate_and_report(trainer, run_dir)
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
            _refuse_links(run_dir)
        trainer, _ = _open_run(run_dir, args.device, system_changes=args.system)
        out_dir = Path(args.out) if args.out else None
        if args.system and out_dir is None:
            out_dir = run_dir / ("eval-" + ",".join(t.replace(" ", "") for t in args.system))
        if out_dir is not None:
            out_dir.mkdir(parents=True, exist_ok=True)
            _write_json(out_dir / "evaluation.json", {
                "run": str(run_dir), "system": _system_record(trainer.system),
                "changes": list(args.system), "versions": _versions(),
                "command": ["adveval", *argv],
            })
        _set_threads(trainer.config.threads)
        evaluating = True
        report = _evaluate_and_report(trainer, run_dir, out_dir)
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
