"""Spec files: parameters, definitions and weighted requirements.

A spec file (see ``docs/stl-language.md``)::

    # comments run to the end of the line
    param dmin = 2, dmax = 10
    safe := d >= dmin & d <= dmax               # a named formula or expression, usable below
    require distance: G[0,0.5](safe) weight 0.98
    require energy:   G[0,0.5](e <= emax) weight 0.02

Parameters are numbers (or constant expressions of earlier parameters) and are inlined as
:class:`~stl.syntax.Const`; definitions are expanded where they are used; every other name in a
formula is a signal, checked later against a trace or a plugin with :meth:`Spec.check_signals`
or :func:`check_signals`. Nothing in a spec is ever executed. Spans of the formulas are
positions in the spec text, so errors point at the right line and column of the file.

Example:
    >>> spec = parse_spec("param dmax = 10\\nrequire near: G(d <= dmax) weight 2")
    >>> print(spec)
    param dmax = 10
    require near: G(d <= 10) weight 2
    >>> spec.names, spec.signals, spec.weights
    (('near',), ('d',), {'near': 2.0})
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lark import Token, Tree

from stl._names import (
    check_all_signals,
    check_signals,
    did_you_mean,
    unknown_name,
    unknown_signal_error,
)
from stl._output import exact as _num
from stl.errors import SpecError, STLError, UnknownNameError
from stl.parser import _build, _param_values, _tree
from stl.syntax import Const, Formula, Node

__all__ = [
    "Requirement",
    "Spec",
    "check_signals",
    "load_spec",
    "parse_spec",
    "unknown_signal_error",
]


@dataclass(frozen=True)
class Requirement:
    """One named, weighted requirement of a spec.

    Args:
        name: the requirement's name (an identifier).
        formula: what must hold.
        weight: its weight in the combined robustness, ``> 0``.

    Raises:
        SpecError: the weight is not a finite number ``> 0``.

    Example:
        >>> from stl.parser import parse
        >>> Requirement("safe", parse("G(x > 0)")).weight
        1.0
    """

    name: str
    formula: Formula
    weight: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.formula, Formula):
            raise TypeError(f"requirement '{self.name}': expected a Formula, got {type(self.formula).__name__}")
        weight = float(self.weight)
        if not (math.isfinite(weight) and weight > 0):
            raise SpecError(f"requirement '{self.name}': weight must be a finite number > 0, got {self.weight}")
        object.__setattr__(self, "weight", weight)


@dataclass(frozen=True)
class Spec:
    """A parsed spec: requirements in file order, the parameter values used, the source text.

    ``text`` and ``source`` say where the spec came from (for error context) and are ignored by
    ``==``, so ``parse_spec(str(spec)) == spec``.

    Example:
        >>> spec = parse_spec("require a: F[0, 1] x > 1\\nrequire b: G[0, 3](y < 0)")
        >>> spec.horizon, len(spec), spec["b"].formula.signals
        (3.0, 2, ('y',))
    """

    requirements: tuple[Requirement, ...]
    params: dict[str, float] = field(default_factory=dict)
    text: str = field(default="", compare=False, repr=False)
    source: str = field(default="<spec>", compare=False)

    def __hash__(self) -> int:
        return hash((self.requirements, tuple(sorted(self.params.items()))))

    @property
    def names(self) -> tuple[str, ...]:
        """Requirement names, in file order."""
        return tuple(r.name for r in self.requirements)

    @property
    def weights(self) -> dict[str, float]:
        """Requirement name -> weight, in file order."""
        return {r.name: r.weight for r in self.requirements}

    @property
    def signals(self) -> tuple[str, ...]:
        """Every signal any requirement uses, sorted."""
        return tuple(sorted({s for r in self.requirements for s in r.formula.signals}))

    @property
    def horizon(self) -> float:
        """The largest future horizon of the requirements (``inf`` if one is unbounded)."""
        return max((r.formula.horizon for r in self.requirements), default=0.0)

    def __len__(self) -> int:
        return len(self.requirements)

    def __iter__(self) -> Iterator[Requirement]:
        return iter(self.requirements)

    def __getitem__(self, name: str) -> Requirement:
        """The requirement called ``name``; UnknownNameError (with did-you-mean) if none."""
        for req in self.requirements:
            if req.name == name:
                return req
        raise unknown_name(
            "requirement", name, self.names, available="the spec has", source=self.source
        )

    def __str__(self) -> str:
        lines = []
        if self.params:
            lines.append("param " + ", ".join(f"{k} = {_num(v)}" for k, v in self.params.items()))
        for req in self.requirements:
            weight = "" if req.weight == 1 else f" weight {_num(req.weight)}"
            lines.append(f"require {req.name}: {req.formula}{weight}")
        return "\n".join(lines)

    def check_signals(self, available: Iterable[str]) -> None:
        """Raise at the first use (in file order) of a signal that is not ``available``.

        Args:
            available: the signal names a trace or a plugin provides.

        Raises:
            UnknownNameError: with the use's line and column in the spec, a caret context and a
                did-you-mean over ``available``.

        Example:
            >>> parse_spec("require r: G(speed < 3)").check_signals(["sped"])
            Traceback (most recent call last):
              ...
            stl.errors.UnknownNameError: <spec>:1:14: unknown signal 'speed' (did you mean 'sped'?); available signals: sped
        """
        check_all_signals([r.formula for r in self.requirements], available, self.text, self.source)

    def robustness(
        self,
        signals: Mapping[str, Any],
        time: Any = None,
        *,
        dt: float | None = None,
        semantics: str = "exact",
        temperature: float | None = None,
        interpolation: str = "samples",
    ) -> dict[str, Any]:
        """Robustness signal of every requirement (see :meth:`stl.syntax.Formula.robustness`).

        Args:
            signals: signal name -> values of shape ``[..., T]``.
            time: time stamps ``[T]`` (or give ``dt``).
            dt: uniform sampling period.
            semantics: ``"exact"`` or a smooth variant (torch only).
            temperature: sharpness of smooth semantics.
            interpolation: ``"samples"``, ``"previous"`` or ``"linear"`` (see
                :meth:`Formula.robustness`).

        Returns:
            requirement name -> robustness of shape ``[..., T]``, in file order.

        Raises:
            UnknownNameError: a signal is missing (raised by the backend).
            TraceError: bad shapes or time stamps.
        """
        return {
            r.name: r.formula.robustness(
                signals, time, dt=dt, semantics=semantics, temperature=temperature,
                interpolation=interpolation,
            )
            for r in self.requirements
        }


def parse_spec(
    text: str, params: Mapping[str, float] | None = None, *, source: str = "<spec>"
) -> Spec:
    """Parse a spec file's text.

    Args:
        text: the spec (``param``, ``name := ...`` and ``require`` statements, ``#`` comments).
        params: values overriding declared parameters (parameters computed from them follow).
        source: the input's name (a file name), used in error messages.

    Returns:
        the :class:`Spec`, with parameters inlined and definitions expanded.

    Raises:
        STLSyntaxError: the text does not parse, or a formula stands where an expression is
            expected (or the reverse), e.g. a definition used in the wrong kind of position.
        SpecError: no requirement, a duplicate name, a weight that is not > 0.
        UnknownNameError: ``params`` overrides a parameter the spec does not declare, or a
            parameter value or weight uses a name that is not an earlier parameter.

    Example:
        >>> spec = parse_spec('''
        ... param dmin = 2, dmax = 5 * dmin
        ... safe := d >= dmin & d <= dmax
        ... require distance: G[0, 0.5](safe) weight 0.98
        ... ''', params={"dmin": 3})
        >>> print(spec["distance"].formula)
        G[0, 0.5](d >= 3 & d <= 15)
        >>> spec.params
        {'dmin': 3.0, 'dmax': 15.0}
    """
    tree = _tree(text, "spec", source)
    overrides = _param_values(params, source)
    state = _SpecBuilder(text, source, overrides)
    for statement in tree.children:
        getattr(state, statement.data)(statement)
    unknown = sorted(set(overrides) - set(state.params))
    if unknown:
        name, known = unknown[0], tuple(state.params)
        listing = ", ".join(known) if known else "none"
        raise UnknownNameError(
            f"cannot override parameter '{name}': the spec does not declare it"
            f"{did_you_mean(name, known)}; declared parameters: {listing}",
            name=name,
            known=known,
            source=source,
        )
    if not state.requirements:
        raise SpecError(
            "the spec has no requirement; add one, e.g. 'require safe: G(x >= 0)'",
            source=source,
            text=text,
        )
    return Spec(tuple(state.requirements), dict(state.params), text, source)


def load_spec(path: str | Path, params: Mapping[str, float] | None = None) -> Spec:
    """Read and parse a spec file; errors name the file as their source.

    Args:
        path: the ``.stl`` file.
        params: overrides for declared parameters (see :func:`parse_spec`).

    Returns:
        the :class:`Spec`.

    Raises:
        STLError: the file cannot be read (missing, a directory, not UTF-8), plus everything
            :func:`parse_spec` raises.

    Example:
        >>> load_spec("no/such/file.stl")
        Traceback (most recent call last):
          ...
        stl.errors.STLError: no/such/file.stl: spec file not found
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise STLError("spec file not found", source=source) from None
    except IsADirectoryError:
        raise STLError("is a directory, not a spec file", source=source) from None
    except UnicodeDecodeError as err:
        raise STLError(f"spec file is not UTF-8 text ({err.reason})", source=source) from None
    except OSError as err:
        raise STLError(f"cannot read spec file: {err.strerror or err}", source=source) from None
    return parse_spec(text, params, source=source)


class _SpecBuilder:
    """Walks the statements of a spec tree in order, one method per statement rule."""

    def __init__(self, text: str, source: str, overrides: dict[str, float]) -> None:
        self.text = text
        self.source = source
        self.overrides = overrides
        self.env: dict[str, Node] = {}
        self.params: dict[str, float] = {}
        self.requirements: list[Requirement] = []
        self._claimed: dict[str, tuple[str, int]] = {}

    def _claim(self, tok: Token, kind: str) -> str:
        name = str(tok)
        if name in self._claimed:
            other, line = self._claimed[name]
            raise self._error(f"duplicate name '{name}': already used for a {other} on line {line}",
                              tok.line, tok.column)
        self._claimed[name] = (kind, tok.line)
        return name

    def _error(self, message: str, line: int, column: int) -> SpecError:
        """A SpecError at ``line:column`` of this spec (the message shows the line)."""
        return SpecError(message, source=self.source, line=line, column=column, text=self.text)

    def _build(self, tree: Tree, **kw: Any) -> Any:
        return _build(tree, self.env, text=self.text, source=self.source, **kw)

    def param_decl(self, statement: Tree) -> None:
        for item in statement.children:
            tok, value_tree = item.children
            name = self._claim(tok, "parameter")
            what = f"the value of parameter '{name}'"
            value = self._build(value_tree, expect="constant", role=f"as {what}", what=what)
            value = self.overrides.get(name, value)
            self.params[name] = value
            self.env[name] = Const(value)

    def definition(self, statement: Tree) -> None:
        tok, body = statement.children
        name = self._claim(tok, "definition")
        self.env[name] = self._build(body, expect=None)

    def requirement(self, statement: Tree) -> None:
        tok, body, weight_tree = statement.children
        name = self._claim(tok, "requirement")
        formula = self._build(body, expect="formula", role=f"in requirement '{name}'")
        weight = 1.0
        if weight_tree is not None:
            what = f"the weight of requirement '{name}'"
            weight = self._build(weight_tree, expect="constant", role=f"as {what}", what=what)
            if not (math.isfinite(weight) and weight > 0):
                raise self._error(f"{what} must be a finite number > 0, got {_num(weight)}",
                                  weight_tree.meta.line, weight_tree.meta.column)
        self.requirements.append(Requirement(name, formula, weight))
