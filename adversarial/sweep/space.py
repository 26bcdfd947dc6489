"""Search spaces: a TOML file of ranges, log ranges, choices and grids over any hyperparameter.

::

    [sweep]                      # optional defaults of the command's flags
    trials = 16
    search = "optuna"            # or "random"
    eval_every = 20

    [space]
    lr_defender = { log_range = [1e-3, 2e-2] }      # log-uniform
    attacker_bias_spread = { range = [0.0, 3.0] }   # uniform
    H_max = { range = [60, 140] }                   # an integer hyperparameter: integers, bounds included
    defender_hidden = { choice = [[16, 16], [32, 32]] }
    semantics = { grid = ["exact", "smooth"] }      # every value, in every sample (random search only)
    attackers = 4                                   # a plain value: fixed for every trial

    [space.weights]              # the spec's requirement weights, by requirement name
    distance = { range = [0.5, 2.0] }

Every key is a :class:`~adversarial.config.TrainConfig` field (unknown keys get a did-you-mean)
and every value is checked the way ``advtrain --set`` checks it, before anything runs.
Values travel to a trial as ``--set KEY=VALUE`` text, so a trial is exactly an ``advtrain`` run.

Example:
    >>> space = parse_space({"space": {"lr_defender": {"log_range": [1e-3, 1e-2]},
    ...                                "defender_hidden": {"choice": [[8], [16, 16]]}}})
    >>> [(d.key, d.kind, d.values) for d in space.dimensions]
    [('lr_defender', 'log_range', (0.001, 0.01)), ('defender_hidden', 'choice', ('8', '16,16'))]
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from adversarial.config import parse_override
from adversarial.errors import ConfigError
from stl._names import did_you_mean

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

__all__ = ["WEIGHT", "Dimension", "SearchSpace", "load_space", "parse_space", "setting_text"]

KINDS = ("range", "log_range", "choice", "grid")
WEIGHT = "weight."
SETTINGS = {"trials": int, "search": str, "eval_every": int}


@dataclass(frozen=True)
class Dimension:
    """One searched hyperparameter.

    Attributes:
        key: a hyperparameter name, or ``weight.NAME`` for a requirement's weight.
        kind: ``range``, ``log_range``, ``choice`` or ``grid``.
        values: ``(low, high)`` for ranges; the options as ``--set`` text for choices and grids.
        integer: a range over an integer hyperparameter (both bounds included).
    """

    key: str
    kind: str
    values: tuple[Any, ...]
    integer: bool = False

    def to_tune(self) -> Any:
        """The Ray Tune domain of this dimension."""
        from ray import tune

        lo, hi = (self.values + (None, None))[:2]
        if self.kind == "range":
            return tune.randint(lo, hi + 1) if self.integer else tune.uniform(lo, hi)
        if self.kind == "log_range":
            return tune.lograndint(lo, hi + 1) if self.integer else tune.loguniform(lo, hi)
        if self.kind == "choice":
            return tune.choice(list(self.values))
        return tune.grid_search(list(self.values))


@dataclass(frozen=True)
class SearchSpace:
    """Searched dimensions, values fixed by the file, and the file's ``[sweep]`` settings."""

    dimensions: tuple[Dimension, ...] = ()
    fixed: dict[str, str] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def keys(self) -> tuple[str, ...]:
        """The searched keys, in file order."""
        return tuple(d.key for d in self.dimensions)

    def without(self, keys: Iterable[str]) -> SearchSpace:
        """The space with ``keys`` neither searched nor fixed (``--set`` fixes them instead)."""
        drop = set(keys)
        return replace(self, dimensions=tuple(d for d in self.dimensions if d.key not in drop),
                       fixed={k: v for k, v in self.fixed.items() if k not in drop})

    def check_weights(self, requirements: Iterable[str], where: str = "space") -> None:
        """Every ``weight.NAME`` names a requirement of the spec.

        Raises:
            ConfigError: a weight of an unknown requirement (with a did-you-mean).
        """
        names = list(requirements)
        for key in (*self.keys, *self.fixed):
            if key.startswith(WEIGHT) and key[len(WEIGHT):] not in names:
                name = key[len(WEIGHT):]
                raise ConfigError(f"{where}: [space.weights] {name!r}: the spec has no such "
                                  f"requirement{did_you_mean(name, names)}; requirements: {', '.join(names)}")

    def to_tune(self) -> dict[str, Any]:
        """Tune's ``param_space``: one domain per dimension."""
        return {d.key: d.to_tune() for d in self.dimensions}


def setting_text(value: Any) -> str:
    """A TOML value as ``advtrain --set`` text.

    Example:
        >>> setting_text([32, 32]), setting_text(True), setting_text(0.005)
        ('32,32', 'true', '0.005')
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return ",".join(setting_text(v) for v in value)
    return str(value)


def _check_value(key: str, value: Any, where: str) -> Any:
    """``value`` parsed as hyperparameter ``key`` (weights: a positive number)."""
    if key.startswith(WEIGHT):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 \
                or not math.isfinite(value):
            raise ConfigError(f"{where}: {key} = {value!r}: expected a finite number > 0")
        return float(value)
    try:
        return parse_override(f"{key}={setting_text(value)}")[1]
    except ConfigError as exc:
        raise ConfigError(f"{where}: {str(exc).replace(' (--set)', '')}") from None


def _dimension(key: str, spec: Any, where: str) -> Dimension | str:
    if not isinstance(spec, Mapping):
        _check_value(key, spec, where)
        return setting_text(spec)
    kinds = [k for k in spec if k in KINDS]
    extra = [k for k in spec if k not in KINDS]
    if len(kinds) != 1 or extra:
        raise ConfigError(f"{where}: {key} = {dict(spec)!r}: expected one of "
                          + ", ".join(f"{{ {k} = [...] }}" for k in KINDS))
    kind = kinds[0]
    values = spec[kind]
    if not isinstance(values, list) or not values:
        raise ConfigError(f"{where}: {key}.{kind}: expected a non-empty list")
    if kind in ("choice", "grid"):
        for v in values:
            _check_value(key, v, where)
        return Dimension(key, kind, tuple(setting_text(v) for v in values))
    if len(values) != 2:
        raise ConfigError(f"{where}: {key}.{kind} = {values!r}: expected [low, high]")
    lo, hi = (_check_value(key, v, where) for v in values)
    if isinstance(lo, bool) or not isinstance(lo, (int, float)) or not isinstance(hi, (int, float)):
        raise ConfigError(f"{where}: {key}.{kind}: {key} is not a number, use choice or grid")
    if not lo < hi:
        raise ConfigError(f"{where}: {key}.{kind} = {values!r}: expected low < high")
    if kind == "log_range" and lo <= 0:
        raise ConfigError(f"{where}: {key}.log_range = {values!r}: expected low > 0")
    integer = isinstance(lo, int) and isinstance(hi, int) and not key.startswith(WEIGHT)
    return Dimension(key, kind, (lo, hi), integer)


def parse_space(data: Mapping[str, Any], where: str = "space") -> SearchSpace:
    """A :class:`SearchSpace` from parsed TOML (``[space]``, ``[space.weights]``, ``[sweep]``).

    Raises:
        ConfigError: an unknown table, key or setting, or a value ``advtrain`` would refuse.
    """
    unknown = [k for k in data if k not in ("space", "sweep")]
    if unknown:
        raise ConfigError(f"{where}: unknown table or key {unknown[0]!r} (expected [space] "
                          "and optionally [sweep])")
    table = data.get("space", {})
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: [space] must be a table")
    dims: list[Dimension] = []
    fixed: dict[str, str] = {}
    items = [(k, v) for k, v in table.items() if k != "weights"]
    weights = table.get("weights", {})
    if not isinstance(weights, Mapping):
        raise ConfigError(f"{where}: [space.weights] must be a table")
    items += [(WEIGHT + k, v) for k, v in weights.items()]
    for key, spec in items:
        dim = _dimension(key, spec, where)
        if isinstance(dim, Dimension):
            dims.append(dim)
        else:
            fixed[key] = dim
    settings = dict(data.get("sweep", {}))
    for key, value in settings.items():
        if key not in SETTINGS:
            raise ConfigError(f"{where}: [sweep] unknown setting {key!r}{did_you_mean(key, SETTINGS)}")
        if not isinstance(value, SETTINGS[key]) or isinstance(value, bool):
            raise ConfigError(f"{where}: [sweep] {key} = {value!r}: expected "
                              f"{SETTINGS[key].__name__}")
    return SearchSpace(tuple(dims), fixed, settings)


def load_space(path: str | Path) -> SearchSpace:
    """Read and check a search-space TOML file.

    Raises:
        ConfigError: the file is missing or not TOML, or :func:`parse_space` refuses it.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"search space not found: {path}") from None
    except OSError as exc:
        raise ConfigError(f"cannot read search space {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    return parse_space(data, str(path))
