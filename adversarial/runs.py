"""Run directories: create one, open one, fork one, evaluate and report; the one implementation.

``advtrain`` / ``adveval`` (:mod:`adversarial.cli`) and ``advsweep``'s trials
(:mod:`adversarial.sweep.trial`) all go through these functions, so a run directory written by
one is read by the others. A run directory holds::

    config.json     resolved hyperparameters, system parameters and dt, seed, versions,
                    command line, git commit, the spec's sha256
    spec.stl        the spec as used
    checkpoint.pt   networks, optimisers, RNG states, iteration (see adversarial.training)
    metrics.jsonl   one line per iteration
    report.json, report.md, plots/*.png, scenarios/*.csv, score.json   (see adversarial.report)

Every file is written atomically (:func:`stl._output.atomic_write`), and never through a
symbolic link.

Example:
    >>> import tempfile
    >>> settings = RunSettings("platoon", sets=("iterations=1", "batch_size=8", "H=12", "H_max=12"),
    ...                        seed=3, out=tempfile.mkdtemp())
    >>> trainer, run_dir = new_run(settings, command=["example"])
    >>> trainer.train(progress=False).iterations
    1
    >>> trainer, record = open_run(run_dir)
    >>> trainer.iteration, record["seed"], record["command"]
    (1, 3, ['example'])
"""

from __future__ import annotations

import hashlib
import json
import platform
import shutil
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stl._output import atomic_write, atomic_write_text

__all__ = [
    "CONFIG_JSON", "RUN_NAMES", "SPEC_FILE", "RunSettings", "checked_system", "evaluate_and_report",
    "fork_run", "load_checked_spec", "new_run", "open_run", "refuse_links", "set_threads",
    "system_record", "system_values", "versions", "write_json",
]

CONFIG_JSON, SPEC_FILE = "config.json", "spec.stl"

# Every name advtrain writes in a run directory: none may be a symbolic link (whose target,
# anywhere on the machine, would be replaced).
RUN_NAMES = (CONFIG_JSON, SPEC_FILE, "checkpoint.pt", "metrics.jsonl", "report.json", "report.md",
              "plots", "scenarios", "evaluation.json", "score.json")


@dataclass(frozen=True)
class RunSettings:
    """What a new run is made of: ``advtrain``'s options, each ``None`` or empty for the default.

    Attributes:
        plugin: the plugin's registered name.
        spec: spec file (default: the plugin's ``default_spec``).
        config: TOML file of hyperparameters (top level or ``[train]``) and ``[system]``.
        sets: ``KEY=VALUE`` hyperparameter overrides, in order (as ``--set``).
        system: ``KEY=VALUE`` physical parameters, in order (as ``--system``).
        dt: sampling period (text or number; default: the plugin's ``dt``).
        iterations, seed, device: as ``--iterations``, ``--seed``, ``--device``.
        out: the run directory (default ``runs/<plugin>-<timestamp>``).
    """

    plugin: str
    spec: str | None = None
    config: str | None = None
    sets: Sequence[str] = ()
    system: Sequence[str] = ()
    dt: Any = None
    iterations: int | None = None
    seed: int | None = None
    device: str | None = None
    out: str | None = None


def new_run(settings: RunSettings, command: Sequence[str]) -> tuple[Any, Path]:
    """A fresh :class:`~adversarial.training.Trainer` and its run directory, with ``config.json``
    (``command`` is recorded as the command line) and ``spec.stl`` written.

    The plugin passes :func:`adversarial.check_system` first; nothing is written before every
    input is checked.

    Raises:
        TrainingError, ConfigError, SystemCheckError, STLError: bad input (one line each).
    """
    from adversarial.config import resolve_config, user_values
    from adversarial.errors import TrainingError
    from adversarial.registry import load_plugin
    from adversarial.training import CHECKPOINT, Trainer

    s = settings
    if not s.plugin:
        raise TrainingError("give --plugin NAME (see --list-plugins) or --resume RUN_DIR")
    cls = load_plugin(s.plugin)
    # dt is needed to create the system, whose declarations (default_hparams) come next.
    dt = user_values(config_file=s.config, overrides=s.sets, dt=s.dt).get("dt")
    system = checked_system(cls, system_values(s.config, s.system), dt)
    cfg = resolve_config(plugin_defaults=system.default_hparams, config_file=s.config,
                         overrides=s.sets, iterations=s.iterations, seed=s.seed,
                         device=s.device, dt=system.dt)
    _check_device(cfg.device)
    spec_path = Path(s.spec) if s.spec else Path(system.default_spec)
    spec = load_checked_spec(spec_path, system)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(s.out) if s.out else Path("runs") / f"{s.plugin}-{stamp}"
    if (run_dir / CHECKPOINT).exists():
        raise TrainingError(f"{run_dir} already holds a run; continue it with --resume {run_dir}")
    refuse_links(run_dir)
    trainer = Trainer(system, spec, cfg, run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / SPEC_FILE, spec.text)
    write_json(run_dir / CONFIG_JSON, {
        "plugin": s.plugin, "config": cfg.to_dict(), "system": system_record(system),
        "seed": cfg.seed, "spec": str(spec_path), "spec_sha256": _sha256(spec.text),
        "versions": versions(),
        "command": list(command), "git_commit": _git_commit(), "created": stamp,
    })
    return trainer, run_dir


def versions() -> dict[str, str]:
    """Versions of Python, torch, NumPy and this package, as a run records them."""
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


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def write_json(path: Path, data: Any) -> None:
    """``data`` as indented JSON at ``path``, atomically."""
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def refuse_links(run_dir: Path) -> None:
    """TrainingError if any name of :data:`RUN_NAMES` in ``run_dir`` is a symbolic link."""
    from adversarial.errors import TrainingError

    for name in RUN_NAMES:
        if (run_dir / name).is_symlink():
            raise TrainingError(f"{run_dir / name} is a symbolic link; advtrain writes only "
                                "regular files in a run directory: remove it or choose another --out")


def set_threads(threads: int | None) -> None:
    """``torch.set_num_threads(threads)`` unless ``threads`` is ``None`` (config ``threads``)."""
    import torch

    if threads is not None:
        torch.set_num_threads(threads)


def load_checked_spec(path: str | Path, system: Any) -> Any:
    """The spec at ``path``, its signals checked against ``system``'s (else UnknownNameError)."""
    from stl.spec import load_spec

    spec = load_spec(path)
    spec.check_signals(system.signal_names())
    return spec


def system_values(config_file: str | None, pairs: Sequence[str]) -> dict[str, Any]:
    """System parameters: the TOML ``[system]`` table, then ``--system KEY=VALUE`` in order."""
    from adversarial.config import read_config_file
    from adversarial.params import parse_pair

    values = dict(read_config_file(config_file)[1]) if config_file else {}
    for text in pairs:
        key, value = parse_pair(text, "--system")
        values[key] = value
    return values


def checked_system(cls: Any, params: Any, dt: Any) -> Any:
    """The plugin instance, after it passed the conformance check (else SystemCheckError)."""
    from adversarial.checks import check_system
    from adversarial.registry import make_system

    system = make_system(cls, params, dt)
    check_system(system)
    return system


def system_record(system: Any) -> dict[str, Any]:
    """``{"dt": ..., "params": ...}`` of ``system``, as ``config.json`` records it."""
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


def open_run(run_dir: str | Path, device: str | None = None, iterations: int | None = None,
             system_changes: Sequence[str] = ()) -> tuple[Any, dict[str, Any]]:
    """A :class:`~adversarial.training.Trainer` restored from ``run_dir`` (config.json, spec.stl,
    checkpoint.pt), and the run's ``config.json`` record.

    ``device`` and ``iterations`` (the new total, for ``--resume``) may change; ``system_changes``
    (``KEY=VALUE``, adveval only) change parameters the plugin lists in ``evaluation_params``,
    and the networks are then loaded into the changed system.

    Raises:
        TrainingError, ConfigError: not a run directory, a damaged or edited record, a change
            the plugin does not allow, ``iterations`` below those done.
    """
    run_dir = Path(run_dir)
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
    trained = checked_system(cls, params, dt)
    system = trained
    if system_changes:
        changes = system_values(None, system_changes)
        allowed = tuple(trained.evaluation_params)
        refused = [k for k in changes if k not in allowed]
        if refused:
            raise ConfigError(
                f"--system {refused[0]}: plugin {trained.name!r} does not declare that its trained "
                f"networks fit another {refused[0]} (evaluation_params: "
                f"{', '.join(allowed) if allowed else 'none'})")
        system = checked_system(cls, {**params, **changes}, trained.dt)
        _check_same_interfaces(trained, system)
    cfg = resolve_config(recorded=recorded, iterations=iterations, device=device)
    _check_device(cfg.device)
    _check_spec_unchanged(run_dir, saved)
    spec = load_checked_spec(run_dir / SPEC_FILE, system)
    trainer = Trainer(system, spec, cfg, run_dir)
    trainer.load_checkpoint(run_dir / CHECKPOINT)
    if iterations is not None and iterations < trainer.iteration:
        raise TrainingError(f"--iterations {iterations} is below the {trainer.iteration} iterations "
                            f"already done in {run_dir}; give at least {trainer.iteration}")
    return trainer, saved


def fork_run(run_dir: Path, new_dir: Path, command: Sequence[str]) -> None:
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
    atomic_write_text(new_dir / METRICS, "".join(json.dumps(r) + "\n" for r in records))
    atomic_write_text(new_dir / SPEC_FILE, spec_text)
    write_json(new_dir / CONFIG_JSON, {
        **saved, "spec_sha256": _sha256(spec_text), "command": list(command),
        "created": time.strftime("%Y%m%d-%H%M%S"),
        "parent": {"run": str(run_dir), "iteration": iteration,
                   "spec_sha256": saved.get("spec_sha256")},
    })


def evaluate_and_report(trainer: Any, run_dir: Path, out_dir: Path | None = None) -> dict[str, Any]:
    """Evaluate ``trainer``'s networks (:func:`adversarial.evaluate`), write the report and
    ``score.json`` into ``out_dir`` (default ``run_dir``, whose metrics the report plots).

    Returns:
        the report (as ``report.json``).
    """
    from adversarial.evaluation import evaluate
    from adversarial.report import write_report
    from adversarial.score import SCORE_JSON, score_evaluation
    from adversarial.training import METRICS, read_metrics

    ev = evaluate(trainer.system, trainer.spec, trainer.defender, trainer.attacker, trainer.config)
    metrics = read_metrics(run_dir / METRICS)
    report = write_report(out_dir or run_dir, trainer.system, ev,
                          train_seconds=trainer.train_seconds, iterations=trainer.iteration,
                          metrics=metrics)
    write_json((out_dir or run_dir) / SCORE_JSON, score_evaluation(ev).to_dict())
    return report
