"""The abstract syntax of STL: immutable nodes, their canonical text, horizon and signals.

Two kinds of node:

* expressions (:class:`Expr`): real-valued terms over signals — :class:`Const`, :class:`Var`,
  :class:`Neg`, :class:`BinOp` (``+ - * /``), :class:`Abs` and the functions :class:`Func`
  (``sqrt exp log``) and :class:`Func2` (``pow min max``);
* formulas (:class:`Formula`): :class:`TrueF`, :class:`FalseF`, :class:`Compare`, :class:`Not`,
  :class:`And`, :class:`Or`, :class:`Xor`, :class:`Implies`, :class:`Iff`, the future operators
  :class:`Always`, :class:`Eventually`, :class:`Until`, :class:`Next`, the past operators
  :class:`Historically`, :class:`Once`, :class:`Since`, :class:`Prev`, and the edges
  :class:`Rise`, :class:`Fall`.

:class:`Xor`, :class:`Rise` and :class:`Fall` are defined by other operators
(:meth:`Derived.expand`); backends evaluate that expansion, so each has one definition.

Nodes are frozen dataclasses. Each carries the :class:`Span` of source text it was parsed from;
spans are ignored by ``==`` and ``hash`` so that ``parse(str(phi)) == phi``.

Backends are functions of this tree (a dispatch on node type), never methods on the nodes: see
``stl.backends``. A formula is evaluated with :meth:`Formula.robustness`, which picks the backend
from the type of the signals (NumPy arrays or torch tensors).

Example:
    >>> phi = Always(Compare("<=", Var("x"), Const(3.0)), Interval(0.0, 10.0))
    >>> str(phi)
    'G[0, 10](x <= 3)'
    >>> phi.horizon, phi.signals
    (10.0, ('x',))
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:  # pragma: no cover
    pass

__all__ = [
    "Abs", "Always", "And", "BinOp", "Compare", "Const", "Derived", "Eventually", "Expr", "Fall",
    "FalseF", "Formula", "Func", "Func2", "Historically", "Iff", "Implies", "Interval", "Neg",
    "Next", "Node", "Not", "Once", "Or", "Prev", "Rise", "Since", "Span", "TrueF", "Until", "Var",
    "Xor",
]


@dataclass(frozen=True)
class Span:
    """Where a node came from: 1-based line and column of its first and last character."""

    line: int
    column: int
    end_line: int
    end_column: int


def _span_field() -> Any:
    return field(default=None, compare=False, repr=False, kw_only=True)


def _num(value: float) -> str:
    """Shortest text that parses back to exactly ``value``."""
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if value == int(value) and abs(value) < 1e16:
        return str(int(value))
    return repr(float(value))


@dataclass(frozen=True)
class Interval:
    """A time interval ``[lo, hi]`` in the trace's time units; ``hi`` may be ``inf``.

    Example:
        >>> str(Interval(0.0, math.inf)), Interval(1.0, 2.5).is_unbounded
        ('[0, inf]', False)
    """

    lo: float = 0.0
    hi: float = math.inf

    def __post_init__(self) -> None:
        if not (self.lo >= 0 and self.hi >= self.lo) or math.isinf(self.lo):
            raise ValueError(f"interval [{self.lo}, {self.hi}] must satisfy 0 <= lo <= hi, lo finite")

    @property
    def is_unbounded(self) -> bool:
        return math.isinf(self.hi)

    @property
    def is_full(self) -> bool:
        """True for ``[0, inf]``, the interval of an operator written without one."""
        return self.lo == 0 and self.is_unbounded

    def __str__(self) -> str:
        return f"[{_num(self.lo)}, {_num(self.hi)}]"


class Node:
    """Base of every AST node (expressions and formulas)."""

    span: Span | None

    def children(self) -> tuple[Node, ...]:
        """The direct sub-nodes, left to right."""
        return tuple(v for v in vars(self).values() if isinstance(v, Node))

    def walk(self) -> Iterator[Node]:
        """Every node of the tree, parents before children.

        Example:
            >>> [type(n).__name__ for n in Not(TrueF()).walk()]
            ['Not', 'TrueF']
        """
        yield self
        for child in self.children():
            yield from child.walk()

    @property
    def signals(self) -> tuple[str, ...]:
        """Names of the signals used, sorted."""
        return tuple(sorted({n.name for n in self.walk() if isinstance(n, Var)}))

    # Printing: every node knows its precedence; children that bind looser get parentheses.
    precedence: ClassVar[int] = 100

    def _wrap(self, child: Node, min_prec: int) -> str:
        text = str(child)
        return f"({text})" if child.precedence < min_prec else text


# ---------------------------------------------------------------------------------------------
# Expressions
# ---------------------------------------------------------------------------------------------


class Expr(Node):
    """A real-valued term over signals."""


@dataclass(frozen=True)
class Const(Expr):
    """A number."""

    value: float
    span: Span | None = _span_field()

    def __str__(self) -> str:
        return _num(self.value)

    @property
    def precedence(self) -> int:  # type: ignore[override]
        return 90 if self.value < 0 else 100  # "-3" needs parentheses under "*" and unary minus


@dataclass(frozen=True)
class Var(Expr):
    """A signal, by name."""

    name: str
    span: Span | None = _span_field()

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True)
class Neg(Expr):
    """Unary minus."""

    arg: Expr
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 90

    def __str__(self) -> str:
        if isinstance(self.arg, Const):
            # "-1" reads back as the number -1, so a negated number keeps its parentheses.
            return f"-({self.arg})"
        return f"-{self._wrap(self.arg, 91)}"


_ARITH_PREC = {"+": 70, "-": 70, "*": 80, "/": 80}


@dataclass(frozen=True)
class BinOp(Expr):
    """``left op right`` with ``op`` one of ``+ - * /`` (left-associative)."""

    op: str
    left: Expr
    right: Expr
    span: Span | None = _span_field()

    def __post_init__(self) -> None:
        if self.op not in _ARITH_PREC:
            raise ValueError(f"unknown arithmetic operator {self.op!r}")

    @property
    def precedence(self) -> int:  # type: ignore[override]
        return _ARITH_PREC[self.op]

    def __str__(self) -> str:
        p = self.precedence
        return f"{self._wrap(self.left, p)} {self.op} {self._wrap(self.right, p + 1)}"


@dataclass(frozen=True)
class Abs(Expr):
    """``abs(arg)``."""

    arg: Expr
    span: Span | None = _span_field()

    def __str__(self) -> str:
        return f"abs({self.arg})"


FUNCTIONS: dict[str, int] = {"sqrt": 1, "exp": 1, "log": 1, "pow": 2, "min": 2, "max": 2}
"""Functions of expressions and their number of arguments (``docs/stl-language.md``)."""


@dataclass(frozen=True)
class Func(Expr):
    """``name(arg)`` for ``name`` in ``sqrt exp log``; outside the domain (``sqrt`` or ``log`` of
    a negative number) evaluation raises :class:`~stl.errors.STLError`, never returns NaN.

    Example:
        >>> str(Func("sqrt", BinOp("+", Var("x"), Const(1.0))))
        'sqrt(x + 1)'
    """

    name: str
    arg: Expr
    span: Span | None = _span_field()

    def __post_init__(self) -> None:
        if FUNCTIONS.get(self.name) != 1:
            raise ValueError(f"unknown one-argument function {self.name!r}")

    def __str__(self) -> str:
        return f"{self.name}({self.arg})"


@dataclass(frozen=True)
class Func2(Expr):
    """``name(left, right)`` for ``name`` in ``pow min max``; ``pow`` of a negative base to a
    non-integer exponent raises :class:`~stl.errors.STLError` (never NaN).

    Example:
        >>> str(Func2("pow", Var("x"), Const(2.0))), str(Func2("max", Var("x"), Neg(Var("y"))))
        ('pow(x, 2)', 'max(x, -y)')
    """

    name: str
    left: Expr
    right: Expr
    span: Span | None = _span_field()

    def __post_init__(self) -> None:
        if FUNCTIONS.get(self.name) != 2:
            raise ValueError(f"unknown two-argument function {self.name!r}")

    def __str__(self) -> str:
        return f"{self.name}({self.left}, {self.right})"


# ---------------------------------------------------------------------------------------------
# Formulas
# ---------------------------------------------------------------------------------------------


class Formula(Node):
    """A Signal Temporal Logic formula.

    Every formula has a robustness signal (one value per sample, see ``docs/semantics.md``),
    computed by the NumPy backend for arrays and by the torch backend for tensors.
    """

    @property
    def horizon(self) -> float:
        """Future depth: how far past a sample its robustness looks (``inf`` if unbounded)."""
        return max((c.horizon for c in self.children() if isinstance(c, Formula)), default=0.0)

    def robustness(
        self,
        signals: Mapping[str, Any],
        time: Any = None,
        *,
        dt: float | None = None,
        semantics: str = "exact",
        temperature: float | None = None,
    ) -> Any:
        """Robustness signal of this formula.

        Args:
            signals: signal name -> values of shape ``[..., T]`` (NumPy arrays, sequences or torch
                tensors; leading dimensions are batch dimensions and broadcast together).
            time: strictly increasing timestamps, shape ``[T]``. Give ``time`` or ``dt``; with
                neither, ``dt = 1`` (times are sample indices).
            dt: uniform sampling period (alternative to ``time``).
            semantics: ``"exact"`` (both backends) or a smooth variant (torch backend only):
                ``"smooth"`` (the default smooth variant) and the others ``stl.backends.torch``
                documents.
            temperature: sharpness of the smooth semantics (ignored by ``"exact"``).

        Returns:
            robustness of shape ``[..., T]``: a NumPy ``float64`` array for array input, a tensor
            on the signals' device and dtype for tensor input.

        Raises:
            UnknownNameError: a signal the formula uses is not in ``signals``.
            TraceError: bad shapes, bad time stamps.

        Example:
            >>> import numpy as np
            >>> phi = Eventually(Compare(">", Var("x"), Const(0.5)), Interval(0.0, 1.0))
            >>> phi.robustness({"x": np.array([0.0, 1.0, 0.0, 0.0])}).tolist()
            [0.5, 0.5, -0.5, -0.5]
        """
        from stl.backends import evaluate

        return evaluate(self, signals, time, dt=dt, semantics=semantics, temperature=temperature)


@dataclass(frozen=True)
class TrueF(Formula):
    """``true``: robustness +inf."""

    span: Span | None = _span_field()

    def __str__(self) -> str:
        return "true"


@dataclass(frozen=True)
class FalseF(Formula):
    """``false``: robustness -inf."""

    span: Span | None = _span_field()

    def __str__(self) -> str:
        return "false"


_CMP = ("<", "<=", ">", ">=", "==", "!=")


@dataclass(frozen=True)
class Compare(Formula):
    """Predicate ``left op right``, ``op`` in ``< <= > >= == !=``.

    Robustness: ``right - left`` for ``<``/``<=``, ``left - right`` for ``>``/``>=``,
    ``-|left - right|`` for ``==`` and ``|left - right|`` for ``!=``.
    """

    op: str
    left: Expr
    right: Expr
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 60

    def __post_init__(self) -> None:
        if self.op not in _CMP:
            raise ValueError(f"unknown comparison {self.op!r}")

    def __str__(self) -> str:
        return f"{self.left} {self.op} {self.right}"


@dataclass(frozen=True)
class Not(Formula):
    """``!arg``."""

    arg: Formula
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 50

    def __str__(self) -> str:
        # Comparisons are parenthesised so that "!(x > 0)" never reads as arithmetic.
        return f"!{self._wrap(self.arg, 61)}"


@dataclass(frozen=True)
class And(Formula):
    """``left & right``: robustness ``min``."""

    left: Formula
    right: Formula
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 30

    def __str__(self) -> str:
        return f"{self._wrap(self.left, 30)} & {self._wrap(self.right, 31)}"


@dataclass(frozen=True)
class Or(Formula):
    """``left | right``: robustness ``max``."""

    left: Formula
    right: Formula
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 20

    def __str__(self) -> str:
        return f"{self._wrap(self.left, 20)} | {self._wrap(self.right, 21)}"


class Derived(Formula):
    """An operator defined by others: backends and the reference evaluate :meth:`expand`."""

    def expand(self) -> Formula:  # pragma: no cover - every subclass defines it
        """The same formula written with the core operators (one level)."""
        raise NotImplementedError


@dataclass(frozen=True)
class Xor(Derived):
    """``left xor right`` (left-associative, between ``|`` and ``&``): exactly one holds.

    Robustness ``max(min(l, -r), min(-l, r))``, i.e. ``!(left <-> right)``: positive iff the
    operands have opposite signs, with magnitude ``min(|l|, |r|)`` (rtamt's ``|l - r|`` is not
    sign-correct: see ``docs/semantics.md``).

    Example:
        >>> str(Xor(Compare(">", Var("x"), Const(0.0)), Compare(">", Var("y"), Const(0.0))).expand())
        '!(x > 0 <-> y > 0)'
    """

    left: Formula
    right: Formula
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 25

    def __str__(self) -> str:
        return f"{self._wrap(self.left, 25)} xor {self._wrap(self.right, 26)}"

    def expand(self) -> Formula:
        return Not(Iff(self.left, self.right))


@dataclass(frozen=True)
class Implies(Formula):
    """``left -> right`` (right-associative): robustness ``max(-left, right)``."""

    left: Formula
    right: Formula
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 10

    def __str__(self) -> str:
        return f"{self._wrap(self.left, 11)} -> {self._wrap(self.right, 10)}"


@dataclass(frozen=True)
class Iff(Formula):
    """``left <-> right`` (non-associative): robustness ``min(max(-l, r), max(l, -r))``."""

    left: Formula
    right: Formula
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 5

    def __str__(self) -> str:
        return f"{self._wrap(self.left, 6)} <-> {self._wrap(self.right, 6)}"


class _Unary(Formula):
    """A temporal operator with one argument and an interval."""

    keyword: ClassVar[str]
    arg: Formula
    interval: Interval
    precedence: ClassVar[int] = 50

    def __str__(self) -> str:
        iv = "" if self.interval.is_full else str(self.interval)
        return f"{self.keyword}{iv}({self.arg})"


class _Binary(Formula):
    """A temporal operator with two arguments and an interval (until, since)."""

    keyword: ClassVar[str]
    left: Formula
    right: Formula
    interval: Interval
    precedence: ClassVar[int] = 40

    def __str__(self) -> str:
        iv = "" if self.interval.is_full else str(self.interval)
        return f"{self._wrap(self.left, 41)} {self.keyword}{iv} {self._wrap(self.right, 41)}"


@dataclass(frozen=True)
class Always(_Unary):
    """``G[a,b](arg)``: windowed min over the future window ``[t+a, t+b]``."""

    arg: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "G"

    @property
    def horizon(self) -> float:
        return self.interval.hi + self.arg.horizon


@dataclass(frozen=True)
class Eventually(_Unary):
    """``F[a,b](arg)``: windowed max over the future window ``[t+a, t+b]``."""

    arg: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "F"

    @property
    def horizon(self) -> float:
        return self.interval.hi + self.arg.horizon


@dataclass(frozen=True)
class Until(_Binary):
    """``left U[a,b] right``, inclusive (Donzé–Maler) form: see ``docs/semantics.md``."""

    left: Formula
    right: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "U"

    @property
    def horizon(self) -> float:
        return self.interval.hi + max(self.left.horizon, self.right.horizon)


@dataclass(frozen=True)
class Historically(_Unary):
    """``H[a,b](arg)``: windowed min over the past window ``[t-b, t-a]``."""

    arg: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "H"


@dataclass(frozen=True)
class Once(_Unary):
    """``O[a,b](arg)``: windowed max over the past window ``[t-b, t-a]``."""

    arg: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "O"


@dataclass(frozen=True)
class Since(_Binary):
    """``left S[a,b] right``: the past mirror of until."""

    left: Formula
    right: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "S"


class _Step(Formula):
    """``prev(arg)`` / ``next(arg)``: the robustness of ``arg`` one sample before / after."""

    keyword: ClassVar[str]
    arg: Formula

    def __str__(self) -> str:
        return f"{self.keyword}({self.arg})"


@dataclass(frozen=True)
class Prev(_Step):
    """``prev(arg)``: ``arg`` at the previous sample; ``+inf`` at the first sample (like the
    empty window of ``H``: nothing before the trace contradicts it). ``!prev(!arg)`` is the
    strong form, ``-inf`` there.

    Example:
        >>> str(Prev(Compare(">", Var("x"), Const(0.0))))
        'prev(x > 0)'
    """

    arg: Formula
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "prev"


@dataclass(frozen=True)
class Next(_Step):
    """``next(arg)``: ``arg`` at the next sample; ``+inf`` at the last sample (like the empty
    window of ``G``). Its horizon is the argument's plus one sample, which ``horizon`` (in time
    units) does not count.

    Example:
        >>> str(Next(Next(TrueF())))
        'next(next(true))'
    """

    arg: Formula
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "next"


@dataclass(frozen=True)
class Rise(Derived):
    """``rise(arg)``: ``arg`` holds now and did not at the previous sample,
    ``arg & prev(!arg)``; at the first sample that is ``arg`` itself (as in rtamt).

    Example:
        >>> str(Rise(Compare(">", Var("x"), Const(0.0))).expand())
        'x > 0 & prev(!(x > 0))'
    """

    arg: Formula
    span: Span | None = _span_field()

    def __str__(self) -> str:
        return f"rise({self.arg})"

    def expand(self) -> Formula:
        return And(self.arg, Prev(Not(self.arg)))


@dataclass(frozen=True)
class Fall(Derived):
    """``fall(arg)``: ``arg`` does not hold now but did at the previous sample,
    ``!arg & prev(arg)``; at the first sample that is ``!arg`` (as in rtamt).

    Example:
        >>> str(Fall(Compare(">", Var("x"), Const(0.0))).expand())
        '!(x > 0) & prev(x > 0)'
    """

    arg: Formula
    span: Span | None = _span_field()

    def __str__(self) -> str:
        return f"fall({self.arg})"

    def expand(self) -> Formula:
        return And(Not(self.arg), Prev(self.arg))
