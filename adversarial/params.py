"""Typed values from text, TOML and JSON: one converter for hyperparameters and system parameters.

Both :class:`~adversarial.config.TrainConfig` and a plugin's ``Params`` dataclass are frozen
dataclasses with type hints; values arrive as strings (``--set H=40``, ``--system cars=8``),
TOML values or JSON values (``config.json``) and are converted to the declared type here, with
one :class:`~adversarial.errors.ConfigError` per bad value naming the key, where it came from,
what was received and what was expected.

Supported field types: ``bool``, ``int``, ``float``, ``str``, ``tuple[X, ...]`` of those, and
``X | None``.

Example:
    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class P:
    ...     cars: int = 2
    ...     gains: tuple[float, ...] = (1.0,)
    >>> build(P, {"cars": "8", "gains": "0.5, 2"}, where="--system", what="system parameter")
    P(cars=8, gains=(0.5, 2.0))
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from typing import Any

from adversarial.errors import ConfigError
from stl._names import did_you_mean

__all__ = ["build", "coerce", "describe", "parse_pair", "to_json"]


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _fields(cls: type) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls) if f.init}


def _options(hint: Any) -> tuple[Any, ...]:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return typing.get_args(hint)
    return (hint,)


def _describe(tp: Any) -> str:
    if tp is type(None):
        return "none"
    if typing.get_origin(tp) is tuple:
        return f"a list of {_describe(typing.get_args(tp)[0])}"
    return getattr(tp, "__name__", str(tp))


def _coerce_to(tp: Any, value: Any) -> Any:
    if tp is type(None):
        if value is None or (isinstance(value, str) and value.strip().lower() in ("none", "null", "")):
            return None
        raise ValueError("not none")
    if typing.get_origin(tp) is tuple:
        item = typing.get_args(tp)[0]
        if isinstance(value, str):
            text = value.strip().strip("[]()")
            value = [v for v in (p.strip().strip("'\"") for p in text.split(",")) if v]
        if not isinstance(value, (list, tuple)):
            raise TypeError("not a list")
        return tuple(_coerce_to(item, v) for v in value)
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.strip().lower() in ("true", "1", "yes")
        raise TypeError("not a bool")
    if tp is int:
        if isinstance(value, bool):
            raise TypeError("bool is not int")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, str):
            return int(value.strip())
        raise TypeError("not an int")
    if tp is float:
        if isinstance(value, bool):
            raise TypeError("bool is not float")
        if isinstance(value, (int, float)):
            try:
                return float(value)
            except OverflowError:  # an int beyond the float range
                raise ValueError("out of range") from None
        if isinstance(value, str):
            return float(value.strip())
        raise TypeError("not a float")
    if tp is str:
        if isinstance(value, str):
            return value.strip()
        raise TypeError("not a string")
    raise TypeError(f"unsupported type {tp}")


def coerce(cls: type, key: str, value: Any, where: str) -> Any:
    """``value`` converted to the declared type of field ``key`` of dataclass ``cls``.

    Raises:
        ConfigError: the value does not convert (``key = value (where): expected ...``).
    """
    options = _options(_hints(cls)[key])
    for tp in options:
        try:
            return _coerce_to(tp, value)
        except (TypeError, ValueError):
            continue
    expected = " or ".join(_describe(tp) for tp in options)
    raise ConfigError(f"{key} = {value!r}{_at(where)}: expected {expected}")


def _at(where: str) -> str:
    return f" ({where})" if where else ""


def _unknown(key: str, cls: type, where: str, what: str) -> ConfigError:
    known = list(_fields(cls))
    listing = f"; known: {', '.join(known)}" if known else f"; {_name(cls)} has none"
    return ConfigError(f"unknown {what} {key!r}{_at(where)}{did_you_mean(key, known)}{listing}")


def _name(cls: type) -> str:
    return getattr(cls, "__qualname__", cls.__name__)


def build(cls: type, values: Mapping[str, Any], *, where: str, what: str = "parameter",
          base: Any = None) -> Any:
    """An instance of dataclass ``cls`` from ``values`` (converted), on top of ``base``'s values.

    The dataclass's own ``__post_init__`` checks ranges; a ``ValueError`` or ``TypeError`` it
    raises becomes one :class:`ConfigError`. ``where`` (a file, a flag; may be empty) and
    ``what`` ("hyperparameter", "platoon system parameter") name the input in messages.

    Raises:
        ConfigError: an unknown key, a value of the wrong type, or a value the class refuses.
    """
    fields = _fields(cls)
    merged = dataclasses.asdict(base) if base is not None else {}
    merged = {k: v for k, v in merged.items() if k in fields}
    for key, value in values.items():
        if key not in fields:
            raise _unknown(str(key), cls, where, what)
        merged[key] = coerce(cls, key, value, where)
    try:
        return cls(**merged)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{what}s{_at(where)}: {' '.join(str(exc).split())}") from None


def parse_pair(text: str, flag: str) -> tuple[str, str]:
    """``"KEY=VALUE"`` -> ``("KEY", "VALUE")`` (stripped).

    Raises:
        ConfigError: no ``=`` or an empty key.
    """
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"{flag} {text!r}: expected KEY=VALUE")
    return key.strip(), value.strip()


def to_json(obj: Any) -> dict[str, Any]:
    """A dataclass instance as a JSON-ready dict (tuples become lists, non-finite floats stay)."""
    def plain(v: Any) -> Any:
        return [plain(x) for x in v] if isinstance(v, (tuple, list)) else v

    return {k: plain(v) for k, v in dataclasses.asdict(obj).items()}


def describe(cls: type) -> list[tuple[str, str, str, str]]:
    """``(name, type, default, doc)`` of every field of ``cls``.

    The doc is the field's ``metadata["doc"]`` (with ``metadata["unit"]`` in brackets), if given.
    """
    rows = []
    hints = _hints(cls)
    for name, f in _fields(cls).items():
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else "(required)")
        doc = str(f.metadata.get("doc", ""))
        unit = f.metadata.get("unit")
        if unit:
            doc = f"{doc} [{unit}]".strip()
        rows.append((name, " | ".join(_describe(t) for t in _options(hints[name])), repr(default), doc))
    return rows
