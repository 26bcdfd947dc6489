"""The abstract syntax of STL: immutable nodes, their canonical text, horizon and signals.

Two kinds of node:

* expressions (:class:`Expr`): real-valued terms over signals — :class:`Const`, :class:`Var`,
  :class:`Neg`, :class:`BinOp` (``+ - * /``), :class:`Abs`, the functions :class:`Func`
  (``sqrt exp log``) and :class:`Func2` (``pow min max``, also written ``a ** b``), and the
  sample steps of a value :class:`ValueStep` (``prev(e)``, ``next(e)``);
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

import dataclasses
import functools
import importlib
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

from stl._output import exact as _num

__all__ = [
    "FUNCTIONS", "Abs", "Always", "And", "BinOp", "Compare", "Const", "Derived", "Eventually",
    "Expr", "Fall", "FalseF", "Formula", "Func", "Func2", "Historically", "Iff", "Implies",
    "Interval", "MAX_NESTING", "Neg", "Next", "Node", "Not", "Once", "Or", "Prev", "Rise", "Since",
    "Span", "TrueF", "Until", "ValueStep", "Var", "Xor",
]

T = TypeVar("T")


@dataclass(frozen=True)
class Span:
    """Where a node came from: 1-based line and column of its first and last character."""

    line: int
    column: int
    end_line: int
    end_column: int


def _span_field() -> Any:
    return field(default=None, compare=False, repr=False, kw_only=True)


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


MAX_NESTING = 2000
"""The deepest nesting the parser accepts (see :attr:`Node.nesting`); flat chains do not count.

Nothing in the package needs the limit: parsing, printing, horizons, equality, hashing and both
backends walk trees without recursion, at any depth. It bounds the input, far beyond what a
person writes, so that what code outside the package may walk recursively (``copy``,
``pickle``, a user's visitor) stays bounded, and deeper input gets a clear error instead of
running out of memory or time."""

_Piece = Any  # str | tuple[Node, int]: literal text, or a child and the precedence it needs


_FIELDS: dict[type, tuple[str, ...]] = {}


def _compared_fields(cls: type) -> tuple[str, ...]:
    names = _FIELDS.get(cls)
    if names is None:
        names = _FIELDS[cls] = tuple(f.name for f in dataclasses.fields(cls) if f.compare)
    return names


class Node:
    """Base of every AST node (expressions and formulas).

    Subclasses are ``@dataclass(frozen=True, eq=False)``: equality and hashing are Node's,
    structural and iterative (hashes are cached), so that trees of any depth compare, hash and
    memoize in linear time. Each subclass says how it prints with :meth:`_pieces`; everything
    else (walking, folding, printing) is written once here, without recursion.
    """

    span: Span | None

    #: Binding strength when printed: children that bind looser get parentheses.
    precedence: ClassVar[int] = 100
    #: Index of the child that continues a flat chain of the same operator (``a & b & c``),
    #: which does not count as nesting; ``None`` for nodes that form no chain.
    _chain: ClassVar[int | None] = None

    def _values(self) -> tuple[Any, ...]:
        """The compared field values, in field order (children and scalars)."""
        return tuple(getattr(self, name) for name in _compared_fields(type(self)))

    def children(self) -> tuple[Node, ...]:
        """The direct sub-nodes, left to right."""
        kids = self.__dict__.get("_children")
        if kids is None:  # nodes are immutable: computed once
            kids = tuple(v for v in self._values() if isinstance(v, Node))
            object.__setattr__(self, "_children", kids)
        return kids

    def walk(self) -> Iterator[Node]:
        """Every node of the tree, parents before children (left to right).

        Example:
            >>> [type(n).__name__ for n in Not(TrueF()).walk()]
            ['Not', 'TrueF']
        """
        stack: list[Node] = [self]
        while stack:
            node = stack.pop()
            yield node
            stack.extend(reversed(node.children()))

    def fold(self, fn: Callable[[Node, tuple[T, ...]], T]) -> T:
        """``fn(node, values of its children)`` from the leaves up; the root's value.

        Children are folded before their parent, without recursion (so trees of any depth
        work); a node object that appears several times in the tree is folded once.

        Example:
            >>> phi = Always(Compare("<", Var("x"), Const(1.0)), Interval(0.0, 2.0))
            >>> phi.fold(lambda node, kids: 1 + sum(kids))  # number of nodes
            4
        """
        done: dict[int, T] = {}
        stack: list[tuple[Node, bool]] = [(self, False)]
        while stack:
            node, ready = stack.pop()
            key = id(node)
            if key in done:
                continue
            kids = node.children()
            if ready:
                done[key] = fn(node, tuple(done[id(k)] for k in kids))
            else:
                stack.append((node, True))
                stack.extend((k, False) for k in reversed(kids) if id(k) not in done)
        return done[id(self)]

    @property
    def signals(self) -> tuple[str, ...]:
        """Names of the signals used, sorted."""
        return tuple(sorted({n.name for n in self.walk() if isinstance(n, Var)}))

    @property
    def nesting(self) -> int:
        """How deeply the tree nests: 0 for a leaf, 1 + the deepest child otherwise.

        A flat chain of one operator (``a & b & c``, ``x + 1 + 2``, ``a -> b -> c``) counts as
        one level, however long: it is written without nesting.

        Example:
            >>> from stl.parser import parse
            >>> parse("x > 0 & y > 0 & z > 0").nesting, parse("G(F(x > 0))").nesting
            (2, 3)
        """

        def level(node: Node, kids: tuple[int, ...]) -> int:
            out = 0
            for k, (child, depth) in enumerate(zip(node.children(), kids)):
                flat = k == node._chain and type(child) is type(node)
                out = max(out, depth if flat else depth + 1)
            return out

        return self.fold(level)

    # -- equality and hashing: structural, iterative, cached ------------------------------------

    def __hash__(self) -> int:
        cached = self.__dict__.get("_hash")
        if cached is None:

            def combine(node: Node, kids: tuple[int, ...]) -> int:
                h = node.__dict__.get("_hash")
                if h is None:
                    scalars = tuple(v for v in node._values() if not isinstance(v, Node))
                    h = hash((type(node).__qualname__, scalars, kids))
                    object.__setattr__(node, "_hash", h)
                return h

            cached = self.fold(combine)
        return cached

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if not isinstance(other, Node):
            return NotImplemented
        stack: list[tuple[Node, Node]] = [(self, other)]
        while stack:
            a, b = stack.pop()
            if a is b:
                continue
            if type(a) is not type(b) or hash(a) != hash(b):
                return False
            for va, vb in zip(a._values(), b._values()):
                if isinstance(va, Node) and isinstance(vb, Node):
                    stack.append((va, vb))
                elif va != vb:
                    return False
        return True

    def __getstate__(self) -> dict[str, Any]:
        # String hashes differ between processes: a cached hash must not travel in a pickle.
        state = dict(self.__dict__)
        state.pop("_hash", None)
        state.pop("_children", None)
        return state

    # -- printing ----------------------------------------------------------------------------

    def _pieces(self) -> tuple[_Piece, ...]:
        """The node's text: literal strings and ``(child, min_precedence)`` pairs."""
        raise NotImplementedError(type(self).__name__)

    def __str__(self) -> str:
        out: list[str] = []
        stack: list[_Piece] = [(self, 0)]
        while stack:
            item = stack.pop()
            if isinstance(item, str):
                out.append(item)
                continue
            node, min_prec = item
            pieces = node._pieces()
            if node.precedence < min_prec:
                pieces = ("(", *pieces, ")")
            stack.extend(reversed(pieces))
        return "".join(out)


# ---------------------------------------------------------------------------------------------
# Expressions
# ---------------------------------------------------------------------------------------------


class Expr(Node):
    """A real-valued term over signals."""


@dataclass(frozen=True, eq=False)
class Const(Expr):
    """A number."""

    value: float
    span: Span | None = _span_field()

    def _pieces(self) -> tuple[_Piece, ...]:
        return (_num(self.value),)

    @property
    def precedence(self) -> int:  # type: ignore[override]
        return 90 if self.value < 0 else 100  # "-3" needs parentheses under "*" and unary minus


@dataclass(frozen=True, eq=False)
class Var(Expr):
    """A signal, by name."""

    name: str
    span: Span | None = _span_field()

    def _pieces(self) -> tuple[_Piece, ...]:
        return (self.name,)


@dataclass(frozen=True, eq=False)
class Neg(Expr):
    """Unary minus."""

    arg: Expr
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 90

    def _pieces(self) -> tuple[_Piece, ...]:
        if isinstance(self.arg, Const):
            # "-1" reads back as the number -1, so a negated number keeps its parentheses.
            return ("-(", (self.arg, 0), ")")
        return ("-", (self.arg, 91))


_ARITH_PREC = {"+": 70, "-": 70, "*": 80, "/": 80}


@dataclass(frozen=True, eq=False)
class BinOp(Expr):
    """``left op right`` with ``op`` one of ``+ - * /`` (left-associative)."""

    op: str
    left: Expr
    right: Expr
    span: Span | None = _span_field()
    _chain: ClassVar[int | None] = 0

    def __post_init__(self) -> None:
        if self.op not in _ARITH_PREC:
            raise ValueError(f"unknown arithmetic operator {self.op!r}")

    @property
    def precedence(self) -> int:  # type: ignore[override]
        return _ARITH_PREC[self.op]

    def _pieces(self) -> tuple[_Piece, ...]:
        p = self.precedence
        return ((self.left, p), f" {self.op} ", (self.right, p + 1))


@dataclass(frozen=True, eq=False)
class Abs(Expr):
    """``abs(arg)``."""

    arg: Expr
    span: Span | None = _span_field()

    def _pieces(self) -> tuple[_Piece, ...]:
        return ("abs(", (self.arg, 0), ")")


FUNCTIONS: dict[str, int] = {"sqrt": 1, "exp": 1, "log": 1, "pow": 2, "min": 2, "max": 2}
"""Functions of expressions and their number of arguments (``docs/stl-language.md``)."""


@dataclass(frozen=True, eq=False)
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

    def _pieces(self) -> tuple[_Piece, ...]:
        return (f"{self.name}(", (self.arg, 0), ")")


@dataclass(frozen=True, eq=False)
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

    def _pieces(self) -> tuple[_Piece, ...]:
        return (f"{self.name}(", (self.left, 0), ", ", (self.right, 0), ")")


class _Shift:
    """The text of ``prev(arg)`` / ``next(arg)``, of a formula or of a value alike."""

    keyword: Any
    arg: Node

    def _pieces(self) -> tuple[_Piece, ...]:
        return (f"{self.keyword}(", (self.arg, 0), ")")


@dataclass(frozen=True, eq=False)
class ValueStep(_Shift, Expr):
    """``prev(e)`` / ``next(e)`` of an expression (``keyword`` is ``"prev"`` or ``"next"``): the
    value of ``e`` at the previous / next sample; ``+inf`` past the trace (the first sample for
    ``prev``, the last one for ``next``), as :class:`Prev` and :class:`Next` of a formula and as
    rtamt. So ``x - prev(x) <= 0.5`` holds at the first sample.

    Example:
        >>> str(Compare("<=", BinOp("-", Var("x"), ValueStep("prev", Var("x"))), Const(0.5)))
        'x - prev(x) <= 0.5'
    """

    keyword: str
    arg: Expr
    span: Span | None = _span_field()

    def __post_init__(self) -> None:
        if self.keyword not in ("prev", "next"):
            raise ValueError(f"a value step is 'prev' or 'next', not {self.keyword!r}")

    @property
    def offset(self) -> int:
        """-1 for ``prev``, +1 for ``next``: where the value is read from."""
        return -1 if self.keyword == "prev" else 1


# ---------------------------------------------------------------------------------------------
# Formulas
# ---------------------------------------------------------------------------------------------

_EVALUATOR = "stl.backends:evaluate"


@functools.cache
def _evaluator() -> Callable[..., Any]:
    """The backends' entry point, :func:`stl.backends.evaluate`, looked up by name once.

    The backends are the layer above the syntax (they dispatch on these node classes), so this
    module must not import them: that would be an import cycle. It names their entry point
    instead, as a registry names a plugin (``"module:attribute"``).
    """
    module, _, attr = _EVALUATOR.partition(":")
    return getattr(importlib.import_module(module), attr)


class Formula(Node):
    """A Signal Temporal Logic formula.

    Every formula has a robustness signal (one value per sample, see ``docs/semantics.md``),
    computed by the NumPy backend for arrays and by the torch backend for tensors.
    """

    def _horizon(self, kids: tuple[float, ...]) -> float:
        """This node's horizon from its children's (expressions count as 0)."""
        return max(kids, default=0.0)

    @property
    def horizon(self) -> float:
        """Future depth: how far past a sample its robustness looks (``inf`` if unbounded)."""
        return self.fold(lambda node, kids: node._horizon(kids) if isinstance(node, Formula) else 0.0)

    def robustness(
        self,
        signals: Mapping[str, Any],
        time: Any = None,
        *,
        dt: float | None = None,
        semantics: str = "exact",
        temperature: float | None = None,
        interpolation: str = "samples",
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
            interpolation: how signals are read between samples: ``"samples"`` (not at all,
                the default), ``"previous"`` (held constant until the next sample) or
                ``"linear"`` (interpolated linearly; NumPy arrays only, expressions affine in
                the signals, ``abs``, ``min``, ``max``). In both dense modes windows are
                intervals of continuous time and robustness is exact at the samples
                (``docs/semantics.md``, "Dense time").

        Returns:
            robustness of shape ``[..., T]``: a NumPy ``float64`` array for array input, a tensor
            on the signals' device and dtype for tensor input. ``[...]`` is the broadcast batch
            shape of the signals the formula uses; a formula that uses none (``G(true)``) takes
            that of all the signals given.

        Raises:
            UnknownNameError: a signal the formula uses is not in ``signals``.
            TraceError: bad shapes, bad time stamps.

        Example:
            >>> import numpy as np
            >>> phi = Eventually(Compare(">", Var("x"), Const(0.5)), Interval(0.0, 1.0))
            >>> phi.robustness({"x": np.array([0.0, 1.0, 0.0, 0.0])}).tolist()
            [0.5, 0.5, -0.5, -0.5]
        """
        return _evaluator()(
            self, signals, time, dt=dt, semantics=semantics, temperature=temperature,
            interpolation=interpolation,
        )


@dataclass(frozen=True, eq=False)
class TrueF(Formula):
    """``true``: robustness +inf."""

    span: Span | None = _span_field()

    def _pieces(self) -> tuple[_Piece, ...]:
        return ("true",)


@dataclass(frozen=True, eq=False)
class FalseF(Formula):
    """``false``: robustness -inf."""

    span: Span | None = _span_field()

    def _pieces(self) -> tuple[_Piece, ...]:
        return ("false",)


_CMP = ("<", "<=", ">", ">=", "==", "!=")


@dataclass(frozen=True, eq=False)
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

    def _pieces(self) -> tuple[_Piece, ...]:
        return ((self.left, 0), f" {self.op} ", (self.right, 0))


@dataclass(frozen=True, eq=False)
class Not(Formula):
    """``!arg``."""

    arg: Formula
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 50

    def _pieces(self) -> tuple[_Piece, ...]:
        # Comparisons are parenthesised so that "!(x > 0)" never reads as arithmetic.
        return ("!", (self.arg, 61))


@dataclass(frozen=True, eq=False)
class And(Formula):
    """``left & right``: robustness ``min``."""

    left: Formula
    right: Formula
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 30
    _chain: ClassVar[int | None] = 0

    def _pieces(self) -> tuple[_Piece, ...]:
        return ((self.left, 30), " & ", (self.right, 31))


@dataclass(frozen=True, eq=False)
class Or(Formula):
    """``left | right``: robustness ``max``."""

    left: Formula
    right: Formula
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 20
    _chain: ClassVar[int | None] = 0

    def _pieces(self) -> tuple[_Piece, ...]:
        return ((self.left, 20), " | ", (self.right, 21))


class Derived(Formula):
    """An operator defined by others: backends and the reference evaluate :meth:`expand`."""

    def expand(self) -> Formula:  # pragma: no cover - every subclass defines it
        """The same formula written with the core operators (one level)."""
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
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
    _chain: ClassVar[int | None] = 0

    def _pieces(self) -> tuple[_Piece, ...]:
        return ((self.left, 25), " xor ", (self.right, 26))

    def expand(self) -> Formula:
        return Not(Iff(self.left, self.right))


@dataclass(frozen=True, eq=False)
class Implies(Formula):
    """``left -> right`` (right-associative): robustness ``max(-left, right)``."""

    left: Formula
    right: Formula
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 10
    _chain: ClassVar[int | None] = 1

    def _pieces(self) -> tuple[_Piece, ...]:
        return ((self.left, 11), " -> ", (self.right, 10))


@dataclass(frozen=True, eq=False)
class Iff(Formula):
    """``left <-> right`` (non-associative): robustness ``min(max(-l, r), max(l, -r))``."""

    left: Formula
    right: Formula
    span: Span | None = _span_field()
    precedence: ClassVar[int] = 5

    def _pieces(self) -> tuple[_Piece, ...]:
        return ((self.left, 6), " <-> ", (self.right, 6))


class _Unary(Formula):
    """A temporal operator with one argument and an interval."""

    keyword: ClassVar[str]
    arg: Formula
    interval: Interval
    precedence: ClassVar[int] = 50

    def _pieces(self) -> tuple[_Piece, ...]:
        iv = "" if self.interval.is_full else str(self.interval)
        return (f"{self.keyword}{iv}(", (self.arg, 0), ")")


class _Binary(Formula):
    """A temporal operator with two arguments and an interval (until, since)."""

    keyword: ClassVar[str]
    left: Formula
    right: Formula
    interval: Interval
    precedence: ClassVar[int] = 40

    def _pieces(self) -> tuple[_Piece, ...]:
        iv = "" if self.interval.is_full else str(self.interval)
        return ((self.left, 41), f" {self.keyword}{iv} ", (self.right, 41))


@dataclass(frozen=True, eq=False)
class Always(_Unary):
    """``G[a,b](arg)``: windowed min over the future window ``[t+a, t+b]``."""

    arg: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "G"

    def _horizon(self, kids: tuple[float, ...]) -> float:
        return self.interval.hi + kids[0]


@dataclass(frozen=True, eq=False)
class Eventually(_Unary):
    """``F[a,b](arg)``: windowed max over the future window ``[t+a, t+b]``."""

    arg: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "F"

    def _horizon(self, kids: tuple[float, ...]) -> float:
        return self.interval.hi + kids[0]


@dataclass(frozen=True, eq=False)
class Until(_Binary):
    """``left U[a,b] right``, inclusive (Donzé–Maler) form: see ``docs/semantics.md``."""

    left: Formula
    right: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "U"

    def _horizon(self, kids: tuple[float, ...]) -> float:
        return self.interval.hi + max(kids)


@dataclass(frozen=True, eq=False)
class Historically(_Unary):
    """``H[a,b](arg)``: windowed min over the past window ``[t-b, t-a]``."""

    arg: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "H"


@dataclass(frozen=True, eq=False)
class Once(_Unary):
    """``O[a,b](arg)``: windowed max over the past window ``[t-b, t-a]``."""

    arg: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "O"


@dataclass(frozen=True, eq=False)
class Since(_Binary):
    """``left S[a,b] right``: the past mirror of until."""

    left: Formula
    right: Formula
    interval: Interval = Interval()
    span: Span | None = _span_field()
    keyword: ClassVar[str] = "S"


class _Step(_Shift, Formula):
    """``prev(arg)`` / ``next(arg)``: the robustness of ``arg`` one sample before / after."""

    arg: Formula


@dataclass(frozen=True, eq=False)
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


@dataclass(frozen=True, eq=False)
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


@dataclass(frozen=True, eq=False)
class Rise(Derived):
    """``rise(arg)``: ``arg`` holds now and did not at the previous sample,
    ``arg & prev(!arg)``; at the first sample that is ``arg`` itself (as in rtamt).

    Example:
        >>> str(Rise(Compare(">", Var("x"), Const(0.0))).expand())
        'x > 0 & prev(!(x > 0))'
    """

    arg: Formula
    span: Span | None = _span_field()

    def _pieces(self) -> tuple[_Piece, ...]:
        return ("rise(", (self.arg, 0), ")")

    def expand(self) -> Formula:
        return And(self.arg, Prev(Not(self.arg)))


@dataclass(frozen=True, eq=False)
class Fall(Derived):
    """``fall(arg)``: ``arg`` does not hold now but did at the previous sample,
    ``!arg & prev(arg)``; at the first sample that is ``!arg`` (as in rtamt).

    Example:
        >>> str(Fall(Compare(">", Var("x"), Const(0.0))).expand())
        '!(x > 0) & prev(x > 0)'
    """

    arg: Formula
    span: Span | None = _span_field()

    def _pieces(self) -> tuple[_Piece, ...]:
        return ("fall(", (self.arg, 0), ")")

    def expand(self) -> Formula:
        return And(Not(self.arg), Prev(self.arg))
