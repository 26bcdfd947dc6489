"""Training hyperparameters: one dataclass, resolved from four layers.

Resolution order (later wins): library defaults (:class:`TrainConfig`) < the plugin's
``default_hparams`` < a TOML file (``--config FILE.toml``, flat ``key = value`` pairs, optionally
under a ``[train]`` table) < ``--set KEY=VALUE`` overrides. Every layer is checked: an unknown key
or a value of the wrong type is one :class:`~adversarial.errors.ConfigError` naming the key, what was
received and what was expected, with a "did you mean" for near misses.

Example:
    >>> cfg = resolve_config(plugin_defaults={"H": 60}, overrides=["iterations=10", "semantics=smooth"])
    >>> cfg.H, cfg.iterations, cfg.semantics, cfg.defender_hidden
    (60, 10, 'smooth', (10, 10))
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from adversarial.errors import ConfigError
from adversarial.params import coerce, parse_pair
from stl._names import did_you_mean

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser, as a package
    import tomli as tomllib  # type: ignore[no-redef]

__all__ = ["TrainConfig", "parse_override", "read_config_file", "requirement_values", "resolve_config",
           "user_values"]



def _semantics() -> tuple[str, ...]:
    """The exact semantics and the smooth variants the torch backend offers."""
    from stl.backends.torch import SEMANTICS

    return tuple(SEMANTICS)


@dataclass(frozen=True)
class TrainConfig:
    """Every knob of training and evaluation (defaults: the paper's recipe, Appendix B).

    Time and horizons:
        dt: sampling period, in the plugin's time unit (``None``: the plugin's ``dt``; a value
            overrides it explicitly). A run records the period it used here.
        H: training rollout length in steps; a rollout has ``H + 1`` states ``s_0 .. s_H``.
        h: window length in samples over which each requirement is scored (the paper's h).
        H_max: if set, a curriculum grows the training horizon linearly from ``H`` to ``H_max``
            over the first ``curriculum_fraction`` of the iterations.
        curriculum_fraction: share of the iterations over which ``H`` grows to ``H_max``.
        H_test: evaluation rollout length in steps (200 = 10 s at dt 0.05).
        n_test: number of test initial states.

    Optimisation:
        iterations: training iterations; each is ``attacker_steps`` Adam steps for the attacker
            (minimising J) then ``defender_steps`` for the defender (maximising J);
            ``attacker_steps = 0`` trains the defender against a fixed (initial) attacker.
        batch_size: initial states per iteration (one batch, shared by both phases).
        lr_attacker, lr_defender: Adam learning rates.
        grad_clip: max global gradient norm per player (``None``: no clipping).
        semantics: ``"exact"`` or a smooth variant of the torch backend (training only;
            evaluation is always exact, in float64).
        violation_weight: a window's negative robustness counts this many times in J (1: the
            paper's J, where a violation costs as much as the same margin gains; larger values
            make training care about violations, not margins: see
            :func:`adversarial.objective.weigh_violations`).
        violation_margins: ``NAME=MARGIN`` pairs: in training's J, a window of requirement
            ``NAME`` counts as violated (``violation_weight`` times) below ``MARGIN`` instead of
            below 0, in the requirement's robustness units (empty: below 0 for all). Training
            only: satisfaction, the adapted attacker and evaluation keep the spec's bounds. A
            defender trained on the bound itself settles on it, and a state it has not met
            exactly may then land a hair past it; a margin makes it keep some room.
        violation_weights: ``NAME=WEIGHT`` pairs: requirement ``NAME``'s violated windows
            count ``WEIGHT`` times instead of ``violation_weight`` times (each >= 1; empty:
            ``violation_weight`` for all). Where two requirements pull a state two ways (the
            pole caught at the cost of the distance), it says which violation costs more.
        temperature: smooth-semantics temperature (``None``: the backend's default).
        temperature_final: if set, the temperature moves geometrically from ``temperature`` to
            ``temperature_final`` over training.

    Networks:
        attacker_hidden, defender_hidden: hidden layer widths (LeakyReLU between layers).
        defender_residual: the defender learns a residual on the system's classical law
            (:meth:`adversarial.system.System.defender_prior`): its raw output is the prior's
            plus the network's, whose last layer starts at zero, so the untrained defender is
            the prior (residual policy learning). Needs a system that declares a prior.
        noise_dim: attacker noise dimension (``None``: the plugin's ``noise_dim``).

    Strategy knobs (beyond the paper):
        attackers: size K of the attacker population, trained in parallel (vectorised).
        defender_target: ``"worst"`` trains the defender against the member with the lowest J
            per initial state, ``"all"`` against the mean over members.
        attacker_bias_spread: initial output biases of the members spread evenly over
            ``[-spread, +spread]`` (raw units before the tanh squash), so the population starts
            from diverse behaviours across the action box (0: all start near the centre).
        attacker_restarts: number of evenly spaced moments at which the weakest attacker (the
            highest mean J) is re-initialised, optimiser state included.
        scripted_mix: fraction of each defender batch rolled out against scripted environments
            (those of ``scripted_mix_envs``) instead of the attackers.
        scripted_envs: names of the scripted environments to mix in (empty: all of them).
        scripted_mix_envs: names of the environments of the ``scripted_mix`` rows (empty: those
            of ``scripted_envs``); with ``scripted_worst``, the calm environments whose rollouts
            join the worst case in the defender's batch.
        scripted_mix_weights: ``NAME=WEIGHT`` pairs: the weight of requirement ``NAME`` in the
            J of the ``scripted_mix`` rows, in place of the spec's (empty: the spec's). Training
            only, and only those rows: the attackers, the worst case and evaluation keep the
            spec's weights. Behind calm leaders a secondary requirement (energy, comfort) is the
            defender's own choice, and weighing it more there teaches the trade-off without
            loosening what it must do under attack.
        scripted_worst: the defender's batch (all but the ``scripted_mix`` rows) is also rolled
            out against every one of
            ``scripted_envs``, and its objective per initial state is the minimum of J over the
            attacker members and those environments (a worst case over known threats, so the
            defender cannot overfit the co-trained attacker).

    Evaluation:
        eval_attacker_steps: before evaluation, a copy of the trained attacker is trained for
            this many more Adam steps against each controller (the defender and every baseline,
            frozen), at the final training horizon; each controller then faces its own adapted
            attacker. Every controller meets an attacker that has studied it, so the comparison
            with the baselines is fair and a falsification rate measures the attacker (0: off).
        eval_attacker_horizon: the horizon (steps) of those adaptation rollouts (``None``: the
            final training horizon). A test rollout (``H_test``) may be longer than any training
            rollout; an attacker adapted on the training horizon never plays the later steps
            against the controller under test (cart-pole: 100 steps adapted, 200 tested).
        eval_attacker_lr: the Adam learning rate of those adaptation steps (``None``:
            ``lr_attacker``). Training's rate suits a co-evolving game; a frozen target can take
            a larger one, which moves further in the same (costly) number of steps.
        eval_attacker_batch: initial states per adaptation step (``None``: ``batch_size``).
            Where few states can be falsified (a few percent), a training-sized batch holds a
            handful of them per step, and the falsifier's gradient is mostly noise.
        eval_falsifier_per_requirement: with two or more certified requirements, the evaluated
            attacker also gets one falsifier copy per certified requirement, each breaking that
            requirement alone (``2 + R`` copies instead of 2; the adaptation costs that much more).
            The joint falsifier follows the gradient of whichever requirement is lowest in each
            rollout, and learns the attack that works on most states; a state that only another
            requirement's attack breaks (cart-pole: a target running away with full friction on
            the distance) is left to chance.
        eval_refine_steps: after the attacker's members have played a controller, every test
            state they did not falsify is attacked once more by local search: the most violating
            member's action sequence improved by this many projected Adam steps on the
            evaluation's own robustness (:mod:`adversarial.refinement`; 0: off). A policy
            misses states whose attack lies in a corner it did not learn; a search per state
            does not need a policy. Costs about ``eval_refine_steps`` rollouts of the test set,
            forward and backward, per controller.
        eval_refine_lr: the Adam learning rate of that search, in action-box coordinates (each
            box is 2 wide).
        eval_refine_from_scripted: the search also starts from each scripted environment's
            sequence (on the states nothing has falsified yet), and the evaluated attacker keeps
            the most violating scenario of every start: the strongest falsifier for the
            satisfied fractions. The attacker's strength is still judged without these starts
            (:meth:`~adversarial.evaluation.Evaluation.attacker_strength`). Costs one search
            per scripted environment more.

    Bookkeeping:
        seed: seeds every random stream of training (initial states, noise, initialisation).
        test_seed: seeds the test set and the evaluation noise (the same for every run, so that
            runs with different seeds are compared on the same test states).
        device: ``"cpu"`` or ``"cuda"`` (or ``"cuda:N"``).
        threads: CPU threads for torch, set by the CLIs (``None``: torch's default). One thread
            is the default because the tensors are small: a second intra-op thread buys little,
            and on a busy machine spinning threads slow small ops down a hundredfold.
        dtype: ``"float32"`` or ``"float64"`` for training.
        checkpoint_every: iterations between checkpoints (one is always written at the end).
        n_scenarios: most violating test scenarios saved per controller.
    """

    dt: float | None = None
    H: int = 40
    h: int = 10
    H_max: int | None = None
    curriculum_fraction: float = 0.5
    H_test: int = 200
    n_test: int = 1000
    iterations: int = 500
    attacker_steps: int = 1
    defender_steps: int = 2
    batch_size: int = 256
    lr_attacker: float = 1e-3
    lr_defender: float = 1e-3
    grad_clip: float | None = 10.0
    semantics: str = "exact"
    violation_weight: float = 1.0
    violation_margins: tuple[str, ...] = field(default_factory=tuple)
    violation_weights: tuple[str, ...] = field(default_factory=tuple)
    temperature: float | None = None
    temperature_final: float | None = None
    attacker_hidden: tuple[int, ...] = (10,)
    defender_hidden: tuple[int, ...] = (10, 10)
    defender_residual: bool = False
    noise_dim: int | None = None
    attackers: int = 1
    defender_target: str = "worst"
    attacker_bias_spread: float = 0.0
    attacker_restarts: int = 0
    scripted_mix: float = 0.0
    scripted_envs: tuple[str, ...] = field(default_factory=tuple)
    scripted_mix_envs: tuple[str, ...] = field(default_factory=tuple)
    scripted_mix_weights: tuple[str, ...] = field(default_factory=tuple)
    scripted_worst: bool = False
    eval_attacker_steps: int = 0
    eval_attacker_horizon: int | None = None
    eval_attacker_lr: float | None = None
    eval_attacker_batch: int | None = None
    eval_falsifier_per_requirement: bool = False
    eval_refine_steps: int = 0
    eval_refine_lr: float = 0.05
    eval_refine_from_scripted: bool = False
    seed: int = 0
    test_seed: int = 2021
    device: str = "cpu"
    threads: int | None = 1
    dtype: str = "float32"
    checkpoint_every: int = 50
    n_scenarios: int = 3

    def __post_init__(self) -> None:
        _validate(self)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (tuples become lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes`` applied (checked like any other layer)."""
        for key in changes:
            if key not in _FIELDS:
                raise _unknown_key(key, "replace")
        coerced = {k: _coerce(k, v, "replace") for k, v in changes.items()}
        return dataclasses.replace(self, **coerced)

    def horizon_at(self, iteration: int) -> int:
        """Training horizon (steps) at 0-based ``iteration``, following the curriculum."""
        if self.H_max is None or self.H_max == self.H:
            return self.H
        span = max(1, round(self.curriculum_fraction * self.iterations) - 1)
        frac = min(1.0, iteration / span)
        return int(round(self.H + (self.H_max - self.H) * frac))

    def temperature_at(self, iteration: int) -> float | None:
        """Smooth-semantics temperature at 0-based ``iteration`` (geometric schedule)."""
        if self.temperature is None or self.temperature_final is None:
            return self.temperature
        frac = iteration / max(1, self.iterations - 1)
        return float(self.temperature * (self.temperature_final / self.temperature) ** frac)


_FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}


_SEED_MAX = 2**63 - 8  # torch generators take 64-bit seeds; training uses seed + 0..2
_BIAS_SPREAD_MAX = 100.0  # raw units before tanh: beyond ~20 every member is already saturated
_DEVICE = re.compile(r"cpu|cuda(:\d+)?")


def _validate(cfg: TrainConfig) -> None:
    def need(ok: bool, key: str, what: str) -> None:
        if not ok:
            raise ConfigError(f"{key} = {getattr(cfg, key)!r}: expected {what}")

    def positive(x: float | None) -> bool:
        return x is not None and math.isfinite(x) and x > 0

    for key in ("H", "h", "H_test", "n_test", "iterations", "defender_steps",
                "batch_size", "attackers", "checkpoint_every"):
        need(getattr(cfg, key) >= 1, key, "an integer >= 1")
    for key in ("attacker_steps", "attacker_restarts", "n_scenarios", "eval_attacker_steps",
                "eval_refine_steps"):
        need(getattr(cfg, key) >= 0, key, "an integer >= 0")
    need(cfg.h <= cfg.H + 1, "h", f"a window of at most H + 1 = {cfg.H + 1} samples")
    need(cfg.H_max is None or cfg.H_max >= cfg.H, "H_max", f"None or an integer >= H = {cfg.H}")
    need(cfg.eval_attacker_horizon is None or cfg.eval_attacker_horizon >= max(1, cfg.h - 1),
         "eval_attacker_horizon", f"None (the final training horizon) or an integer >= max(1, h - 1) = {max(1, cfg.h - 1)}")
    need(0 < cfg.curriculum_fraction <= 1, "curriculum_fraction", "a number in (0, 1]")
    need(cfg.dt is None or positive(cfg.dt), "dt", "None (the plugin's) or a positive number")
    for key in ("lr_attacker", "lr_defender"):
        need(positive(getattr(cfg, key)), key, "a positive number")
    need(cfg.eval_attacker_batch is None or cfg.eval_attacker_batch >= 1, "eval_attacker_batch",
         "None (batch_size) or an integer >= 1")
    need(cfg.eval_attacker_lr is None or positive(cfg.eval_attacker_lr), "eval_attacker_lr",
         "None (lr_attacker) or a positive number")
    need(positive(cfg.eval_refine_lr), "eval_refine_lr", "a positive number")
    need(cfg.grad_clip is None or positive(cfg.grad_clip), "grad_clip", "None or a positive number")
    need(positive(cfg.violation_weight) and cfg.violation_weight >= 1, "violation_weight",
         "a finite number >= 1 (1: the paper's J)")
    need(_weight_pairs(cfg.violation_margins) is not None, "violation_margins",
         "NAME=MARGIN pairs, each name once, margins finite and >= 0")
    need(not cfg.violation_margins or cfg.violation_weight > 1, "violation_margins",
         "empty with violation_weight = 1 (a margin only moves where the weight starts; "
         "clear it with violation_margins=)")
    weights = _weight_pairs(cfg.violation_weights)
    need(weights is not None and all(w >= 1 for w in weights.values()), "violation_weights",
         "NAME=WEIGHT pairs, each name once, weights finite and >= 1")
    need(cfg.semantics in _semantics(), "semantics", "one of " + ", ".join(_semantics()))
    for key in ("temperature", "temperature_final"):
        need(getattr(cfg, key) is None or positive(getattr(cfg, key)), key,
             "None or a positive finite number")
    need(all(w >= 1 for w in cfg.attacker_hidden), "attacker_hidden", "a list of widths >= 1")
    need(all(w >= 1 for w in cfg.defender_hidden), "defender_hidden", "a list of widths >= 1")
    need(cfg.noise_dim is None or cfg.noise_dim >= 0, "noise_dim", "None or an integer >= 0")
    need(cfg.defender_target in ("worst", "all"), "defender_target", "'worst' or 'all'")
    need(0 <= cfg.attacker_bias_spread <= _BIAS_SPREAD_MAX, "attacker_bias_spread",
         f"a number in [0, {_BIAS_SPREAD_MAX:g}] (raw units before the tanh squash)")
    need(0 <= cfg.scripted_mix < 1, "scripted_mix", "a fraction in [0, 1)")
    need(_weight_pairs(cfg.scripted_mix_weights) is not None, "scripted_mix_weights",
         "NAME=WEIGHT pairs, each name once, weights finite and >= 0")
    for key in ("seed", "test_seed"):
        need(0 <= getattr(cfg, key) <= _SEED_MAX, key, f"an integer in [0, {_SEED_MAX}]")
    need(cfg.dtype in ("float32", "float64"), "dtype", "'float32' or 'float64'")
    need(cfg.threads is None or cfg.threads >= 1, "threads", "None or an integer >= 1")
    need(_DEVICE.fullmatch(cfg.device) is not None, "device", "'cpu', 'cuda' or 'cuda:N'")


def _weight_pairs(pairs: tuple[str, ...]) -> dict[str, float] | None:
    out: dict[str, float] = {}
    for text in pairs:
        name, sep, value = text.partition("=")
        try:
            weight = float(value)
        except ValueError:
            return None
        if not sep or not name.strip() or name.strip() in out or not (math.isfinite(weight) and weight >= 0):
            return None
        out[name.strip()] = weight
    return out


def requirement_values(cfg: TrainConfig, key: str) -> dict[str, float]:
    """A ``NAME=VALUE`` field of ``cfg`` (``scripted_mix_weights``, ``violation_margins``) as a
    mapping (the pairs are checked when ``cfg`` is built).

    Example:
        >>> requirement_values(TrainConfig(scripted_mix_weights=("energy=0.5",)), "scripted_mix_weights")
        {'energy': 0.5}
    """
    return _weight_pairs(getattr(cfg, key)) or {}


def _unknown_key(key: str, where: str) -> ConfigError:
    return ConfigError(f"unknown hyperparameter {key!r} ({where}){did_you_mean(key, _FIELDS)}")


def _coerce(key: str, value: Any, where: str) -> Any:
    return coerce(TrainConfig, key, value, where)


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``KEY=VALUE`` and convert VALUE to the type of KEY.

    Raises:
        ConfigError: no ``=``, an unknown key, or a value of the wrong type.

    Example:
        >>> parse_override("defender_hidden=16,16")
        ('defender_hidden', (16, 16))
    """
    key, value = parse_pair(text, "--set")
    if key not in _FIELDS:
        raise _unknown_key(key, "--set")
    return key, _coerce(key, value, "--set")


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None


def read_config_file(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(hyperparameters, system parameters)`` of a TOML config file.

    Hyperparameters are the top-level ``key = value`` pairs and those of a ``[train]`` table;
    system parameters are those of a ``[system]`` table (unchecked here: the plugin's ``Params``
    checks them).

    Raises:
        ConfigError: the file is missing, unreadable or not TOML, or ``train`` / ``system`` is
            not a table.
    """
    data = _read_toml(Path(path))
    for table in ("train", "system"):
        if table in data and not isinstance(data[table], dict):
            raise ConfigError(f"{path}: {table!r} must be a table ([{table}]), "
                              f"got {type(data[table]).__name__}")
    train = {k: v for k, v in data.items() if k not in ("train", "system")}
    train.update(data.get("train", {}))
    return train, dict(data.get("system", {}))


def _layer(where: str, layer: Mapping[str, Any]) -> dict[str, Any]:
    values = {}
    for key, value in layer.items():
        if key not in _FIELDS:
            raise _unknown_key(str(key), where)
        values[key] = _coerce(key, value, where)
    return values


def user_values(
    *, config_file: str | Path | None = None, overrides: Iterable[str] = (), **explicit: Any
) -> dict[str, Any]:
    """The hyperparameters the user set: TOML file < ``--set`` < dedicated flags, converted.

    ``None`` flags are ignored. The CLIs read ``dt`` from here to create the system before
    resolving the rest on top of the system's ``default_hparams``.

    Example:
        >>> user_values(overrides=["dt=0.1", "H=20"], iterations=None)
        {'dt': 0.1, 'H': 20}
    """
    values: dict[str, Any] = {}
    if config_file is not None:
        values.update(_layer(str(config_file), read_config_file(config_file)[0]))
    for text in overrides:
        key, value = parse_override(text)
        values[key] = value
    values.update(_layer("argument", {k: v for k, v in explicit.items() if v is not None}))
    return values


def resolve_config(
    *,
    base: TrainConfig | None = None,
    plugin_defaults: Mapping[str, Any] | None = None,
    recorded: Mapping[str, Any] | None = None,
    config_file: str | Path | None = None,
    overrides: Iterable[str] = (),
    **explicit: Any,
) -> TrainConfig:
    """Resolve the layers into one checked :class:`TrainConfig`.

    Args:
        base: the starting point (default: the library defaults).
        plugin_defaults: the plugin's ``default_hparams`` (``dt`` is refused here: a plugin
            declares its sampling period as its ``dt`` attribute).
        recorded: a run's recorded configuration (``config.json``), on top of the plugin's.
        config_file: a TOML file of ``key = value`` pairs (top level or a ``[train]`` table; a
            ``[system]`` table is for the system, see :func:`read_config_file`).
        overrides: ``"KEY=VALUE"`` strings (``--set``), applied in order.
        **explicit: values from dedicated CLI flags (``iterations=...``); ``None`` is ignored.

    Returns:
        the resolved configuration.

    Raises:
        ConfigError: an unknown key, a value of the wrong type, or an inconsistent combination.

    Example:
        >>> resolve_config(overrides=["batch_size=64"]).batch_size
        64
    """
    values = dataclasses.asdict(base) if base is not None else {}
    defaults = dict(plugin_defaults or {})
    if "dt" in defaults:
        raise ConfigError("dt (plugin default_hparams): declare the plugin's sampling period "
                          "as its class attribute dt, not as a hyperparameter")
    values.update(_layer("plugin default_hparams", defaults))
    if recorded is not None:
        if not isinstance(recorded, Mapping):
            raise ConfigError(f"recorded configuration: expected a mapping, got {type(recorded).__name__}")
        values.update(_layer("config.json", recorded))
    values.update(user_values(config_file=config_file, overrides=overrides, **explicit))
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    return TrainConfig(**values)
