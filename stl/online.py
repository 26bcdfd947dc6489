"""Online monitoring: robustness of a formula on a stream, each value as soon as it is final.

A :class:`Monitor` is fed samples one at a time or in blocks (:meth:`Monitor.update`) and returns
the robustness values that no later sample can change, with their time stamps: at once for a
formula without future operators, once the formula's horizon has passed for bounded future ones.
:meth:`Monitor.finish` closes the stream and returns the rest, computed on windows clipped at the
last sample exactly as the offline backends clip them (``docs/semantics.md``). Everything a
monitor returns, concatenated, equals the offline robustness of the whole stream.

How (``docs/online.md``): the maximal subformulas without temporal operators are evaluated per
block, pointwise; every temporal operator keeps a monotone deque (``G F H O``) or a two-stack
queue of clamp maps (the window part of ``U S``), so each sample costs O(1) amortised per
operator and memory is bounded by the window lengths, not by the length of the stream. An
unbounded future operator (``G``, ``F[a, inf]``, ``U``) is refused: its value is final only at
the end of the stream.

Example:
    >>> from stl import parse
    >>> mon = Monitor(parse("G[0, 2](x <= 3)"))
    >>> mon.update([0, 1, 2, 3], {"x": [1, 2, 5, 0]}).pairs()
    [(0.0, -2.0)]
    >>> mon.update(4, {"x": 1}).pairs()
    [(1.0, -2.0)]
    >>> mon.finish().pairs()
    [(2.0, -2.0), (3.0, 2.0), (4.0, 2.0)]
"""

from __future__ import annotations

import dataclasses
import math
from bisect import bisect_left, bisect_right
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import numpy as np

from stl import syntax as S
from stl._functions import apply_scalar
from stl._names import check_signals
from stl.backends._windows import time_tolerance
from stl.backends.dense import refuse_sample_operators
from stl.errors import STLError, TraceError

__all__ = ["Chunk", "Intervals", "Monitor", "Prepared"]

_INF = math.inf
_TEMPORAL = (S.Always, S.Eventually, S.Historically, S.Once, S.Until, S.Since, S.Prev, S.Next)
_FUTURE = (S.Always, S.Eventually, S.Until)


class Chunk:
    """Robustness values that became final in one call, in time order.

    ``time`` and ``robustness`` are ``float64`` arrays (built on first access); ``pairs()`` gives
    ``(time, robustness)`` tuples; ``len()`` counts the values. ``pending`` holds the intervals
    of the values not final yet when the monitor was built with ``intervals=True``.

    Example:
        >>> c = Chunk([0.0, 1.0], [2.0, -1.0])
        >>> len(c), c.robustness.tolist(), c.pairs()
        (2, [2.0, -1.0], [(0.0, 2.0), (1.0, -1.0)])
    """

    __slots__ = ("_t", "_v", "pending")

    def __init__(self, time: list[float], values: list[float]) -> None:
        self._t = time
        self._v = values
        self.pending: Intervals | None = None
        """With ``Monitor(..., intervals=True)``: :meth:`Monitor.intervals` after this call."""

    @property
    def time(self) -> np.ndarray:
        """Time stamps of the samples the values belong to."""
        return np.array(self._t, dtype=np.float64)

    @property
    def robustness(self) -> np.ndarray:
        """The robustness values, one per time stamp."""
        return np.array(self._v, dtype=np.float64)

    def pairs(self) -> list[tuple[float, float]]:
        """``[(time, robustness), ...]``."""
        return list(zip(self._t, self._v))

    def __iter__(self) -> Iterator[tuple[float, float]]:
        return iter(zip(self._t, self._v))

    def __len__(self) -> int:
        return len(self._v)

    def __repr__(self) -> str:
        return f"Chunk({self.pairs()!r})"


class Intervals:
    """For every sample not final yet, the interval of robustness values still possible.

    ``time``, ``lower`` and ``upper`` are ``float64`` arrays, oldest sample first; the final value
    of each sample lies in ``[lower, upper]`` whatever the samples still to come (the bounds may
    be infinite). ``violated`` / ``satisfied`` mark the samples whose verdict is already certain
    (``upper < 0`` / ``lower >= 0``); ``triples()`` gives ``(time, lower, upper)`` tuples.

    Example:
        >>> iv = Intervals([2.0, 3.0], [-math.inf, -math.inf], [-1.0, 2.0])
        >>> iv.violated.tolist(), iv.triples()
        ([True, False], [(2.0, -inf, -1.0), (3.0, -inf, 2.0)])
    """

    __slots__ = ("lower", "time", "upper")

    def __init__(self, time: list[float], lower: list[float], upper: list[float]) -> None:
        self.time = np.array(time, dtype=np.float64)
        self.lower = np.array(lower, dtype=np.float64)
        self.upper = np.array(upper, dtype=np.float64)

    @property
    def violated(self) -> np.ndarray:
        """True where the final robustness is certain to be negative."""
        return self.upper < 0

    @property
    def satisfied(self) -> np.ndarray:
        """True where the final robustness is certain to be ``>= 0``."""
        return self.lower >= 0

    def triples(self) -> list[tuple[float, float, float]]:
        """``[(time, lower, upper), ...]``."""
        return list(zip(self.time.tolist(), self.lower.tolist(), self.upper.tolist()))

    def __len__(self) -> int:
        return len(self.time)

    def __repr__(self) -> str:
        return f"Intervals({self.triples()!r})"


class Prepared:
    """A block checked by :meth:`Monitor.prepare`, to be fed with :meth:`Monitor.commit`."""

    __slots__ = ("count", "monitor", "times", "values")

    def __init__(self, monitor: Monitor, count: int, times: list[float], values: list[Any]) -> None:
        self.monitor = monitor
        self.count = count
        self.times = times
        self.values = values


class Monitor:
    """An online monitor of one formula.

    Args:
        formula: the formula to monitor; every future operator must have a bounded interval.
        dt: a uniform sampling period; then :meth:`update` may be given ``time=None`` and the
            time stamps are ``k * dt`` (``k`` the sample number), as offline with ``dt``.
        interpolation: ``"samples"`` (the default) or ``"previous"``: signals held between
            samples, as offline with ``interpolation="previous"`` (``docs/semantics.md``, "Dense
            time"), for formulas without nested temporal operators (``docs/online.md``).
        intervals: attach to every chunk :meth:`update` returns the intervals of the values
            not final yet (``chunk.pending``, see :meth:`intervals`).

    Raises:
        STLError: ``formula`` has an unbounded future operator (named, with its position); with
            ``"previous"``, a sample operator or a temporal operator inside another.

    Example:
        >>> from stl import parse
        >>> mon = Monitor(parse("H[0, 1](x > 0) & F[0, 1](y > 0)"), dt=0.5)
        >>> [len(mon.update(None, {"x": 1.0, "y": -1.0})) for _ in range(4)]
        [0, 0, 0, 1]
        >>> mon.finish().robustness.tolist()
        [-1.0, -1.0, -1.0]
        >>> held = Monitor(parse("F[1, 2](x > 0)"), interpolation="previous")
        >>> held.update([0, 5, 10, 15], {"x": [1, -1, 3, -2]}).pairs()
        [(0.0, 1.0), (5.0, -1.0), (10.0, 3.0)]
    """

    def __init__(
        self,
        formula: S.Formula,
        *,
        dt: float | None = None,
        interpolation: str = "samples",
        intervals: bool = False,
    ) -> None:
        if not isinstance(formula, S.Formula):
            raise TypeError(f"expected a Formula, got {type(formula).__name__}")
        if interpolation not in ("samples", "previous"):
            raise STLError(
                f"interpolation must be 'samples' or 'previous' for online monitoring, got "
                f"{interpolation!r}" + (" ('linear' is offline only: stl check, "
                                        "Formula.robustness)" if interpolation == "linear" else "")
            )
        self._held = interpolation == "previous"
        if self._held:
            refuse_sample_operators(formula)
        core = _expand(formula)
        _refuse_unbounded(core)
        if self._held:
            _refuse_nested(core)
        if dt is not None:
            dt = float(dt)
            if not (math.isfinite(dt) and dt > 0):
                raise TraceError(f"dt must be a positive number, got {dt!r}")
        self.formula = formula
        self.dt = dt
        self.interpolation = interpolation
        self.with_intervals = intervals
        self._signals = formula.signals
        self._clock = _Clock()
        self._leaves: list[_Leaf] = []
        self._nodes: list[_Node] = []  # stateful nodes, children before parents
        self._root = self._build(core)
        self._emitted = 0
        self._finished = False

    # -- building --------------------------------------------------------------------------

    def _build(self, node: S.Formula) -> _Node:
        if not any(isinstance(n, _TEMPORAL) for n in node.walk()):
            leaf = _Leaf(_formula_column(node))
            self._leaves.append(leaf)
            return leaf
        clock = self._clock
        built: _Node
        if isinstance(node, (S.Always, S.Eventually, S.Historically, S.Once)):
            is_min = isinstance(node, (S.Always, S.Historically))
            past = isinstance(node, (S.Historically, S.Once))
            bounds = _Bounds(clock, node.interval, past, self._held)
            built = _Window(clock, self._build(node.arg), bounds, is_min, node.interval.is_unbounded)
        elif isinstance(node, S.Until):
            bounds = _Bounds(clock, node.interval, False, self._held)
            built = _Until(clock, self._build(node.left), self._build(node.right), bounds)
        elif isinstance(node, S.Since):
            bounds = _Bounds(clock, node.interval, True, self._held)
            built = _Since(clock, self._build(node.left), self._build(node.right), bounds,
                           node.interval.is_unbounded)
        elif isinstance(node, (S.Prev, S.Next)):
            built = _Step(clock, self._build(node.arg), 1 if isinstance(node, S.Next) else -1)
        elif isinstance(node, S.Not):
            built = _Pointwise(_neg1, self._build(node.arg))
        elif isinstance(node, (S.And, S.Or, S.Implies, S.Iff)):
            built = _Pointwise(_BOOL2[type(node)], self._build(node.left), self._build(node.right))
        else:  # pragma: no cover - every node type with a temporal descendant is listed above
            raise STLError(f"online monitoring cannot evaluate {type(node).__name__}")
        self._nodes.append(built)
        return built

    # -- feeding ---------------------------------------------------------------------------

    def update(self, time: Any, signals: Mapping[str, Any]) -> Chunk:
        """Feed one sample or a block of samples; return the values that became final.

        Args:
            time: the time stamp(s): a number or a 1-D sequence, strictly increasing and later
                than every earlier sample; ``None`` with a monitor built with ``dt``.
            signals: signal name -> one value, or a 1-D sequence as long as ``time``. Signals
                the formula does not use are ignored.

        Returns:
            a :class:`Chunk` of the values that became final, oldest first (possibly empty).

        Raises:
            UnknownNameError: a signal the formula uses is missing.
            TraceError: bad time stamps, lengths or values, a NaN robustness, a time stamp so
                far from the start that the tolerance of windows has grown past a window
                boundary already decided (see ``docs/online.md``); or the stream is finished.
                A block refused for bad input changes nothing: the stream can go on.
        """
        return self.commit(self.prepare(time, signals))

    def prepare(self, time: Any, signals: Mapping[str, Any]) -> Prepared:
        """The checks and pointwise work of :meth:`update`, without changing the monitor.

        ``update(time, signals)`` is ``commit(prepare(time, signals))``; a caller that feeds the
        same rows to several monitors prepares all of them first, so that a row refused by one
        (a NaN robustness) is refused by all. Raises as :meth:`update`.
        """
        if self._finished:
            raise TraceError("the monitor is finished: build a new Monitor for a new stream")
        times, columns = self._read(time, signals)
        n = len(times)
        # One sample is a column of floats, which the column functions treat as constants.
        values = [leaf.column(columns, n) for leaf in self._leaves] if n else []
        return Prepared(self, self._clock.count, times, values)

    def commit(self, prepared: Prepared) -> Chunk:
        """Feed a block checked by :meth:`prepare` (on this monitor, with nothing fed since)."""
        if prepared.monitor is not self or prepared.count != self._clock.count or self._finished:
            raise STLError("commit() takes the result of this monitor's last prepare()")
        times = prepared.times
        if not times:
            chunk = Chunk([], [])
            if self.with_intervals:
                chunk.pending = self.intervals()
            return chunk
        n = len(times)
        self._clock.append(times)
        for leaf, out in zip(self._leaves, prepared.values):
            leaf.feed(out, n)
        chunk = self._advance(False)
        if self.with_intervals:
            chunk.pending = self.intervals()
        return chunk

    def intervals(self) -> Intervals:
        """For every sample not final yet, the interval of values still possible (RoSI).

        The bounds assume nothing of the samples to come: each may hold any values, arrive at
        any later time, or never arrive (the stream may end). So the final value of each sample
        lies in its interval, and the intervals of a sample only shrink as samples arrive. A
        violation is certain as soon as an upper bound is negative. Cost: O(pending samples +
        their windows) per call, monotone deques again (``docs/online.md``, "Intervals").

        Example:
            >>> from stl import parse
            >>> mon = Monitor(parse("G[0, 10](x <= 3)"))
            >>> len(mon.update([0, 1, 2], {"x": [1, 5, 2]}))
            0
            >>> mon.intervals().triples()  # x = 5 at t = 1 decides t = 0 and t = 1
            [(0.0, -inf, -2.0), (1.0, -inf, -2.0), (2.0, -inf, 1.0)]
        """
        clock = self._clock
        n = clock.count
        if self._finished:
            return Intervals([], [], [])
        lower, upper = self._root.pending(n)
        start = self._root.count
        return Intervals(clock.t[start - clock.base : n - clock.base], lower, upper)

    def finish(self) -> Chunk:
        """Close the stream: return every remaining value, on windows clipped at the last sample.

        Calling it again returns an empty chunk.
        """
        if self._finished:
            return Chunk([], [])
        self._finished = True
        return self._advance(True)

    # -- internals -------------------------------------------------------------------------

    def _advance(self, final: bool) -> Chunk:
        clock = self._clock
        for node in self._nodes:
            node.advance(final)
        if clock.eps >= clock.alarm:
            clock.check_gaps()
        root = self._root
        emitted = self._emitted
        stop = root.count
        if stop == emitted:
            return Chunk([], [])
        values = root.buf[emitted - root.base :]
        stamps = clock.t[emitted - clock.base : stop - clock.base]
        self._emitted = stop
        root.drop(stop)
        if len(clock.t) >= 2048:
            clock.compact(self._oldest_time_needed())
        return Chunk(stamps, values)

    def _oldest_time_needed(self) -> int:
        oldest = self._emitted
        for node in self._nodes:
            oldest = min(oldest, node.oldest_time())
        return oldest

    def _read(self, time: Any, signals: Mapping[str, Any]) -> tuple[list[float], dict[str, Any]]:
        used = self._signals
        for name in used:
            if name not in signals:
                check_signals(self.formula, [str(k) for k in signals])
        clock = self._clock
        if time is not None and isinstance(time, (float, int)) and not isinstance(time, bool):
            # The one-sample fast path: floats throughout.
            t = float(time)
            if not (t > clock.last and t - t == 0):
                _check_times([t], clock.last)
            columns: dict[str, Any] = {}
            for name in used:
                v = signals[name]
                if isinstance(v, (float, int)) and not isinstance(v, bool):
                    columns[name] = float(v)
                else:
                    col = _as_list(f"signal {name!r}", v)
                    if len(col) != 1:
                        raise TraceError(f"signal {name!r} has {len(col)} samples but time has 1")
                    columns[name] = col[0]
            return [t], columns
        if time is None:
            if self.dt is None:
                raise TraceError("time is None but the monitor has no dt: pass time stamps")
            n = _length(signals, used)
            k0 = clock.count
            times = [float(k) * self.dt for k in range(k0, k0 + n)]
        else:
            times = _as_list("time", time)
            n = len(times)
            _check_times(times, clock.last)
        columns = {}
        for name in used:
            col = _as_list(f"signal {name!r}", signals[name])
            if len(col) != n:
                raise TraceError(f"signal {name!r} has {len(col)} samples but time has {n}")
            columns[name] = col[0] if n == 1 else col
        return times, columns


def _expand(node: S.Node) -> S.Node:
    """``node`` with every derived operator (``xor rise fall``) replaced by its definition."""
    if isinstance(node, S.Derived):
        return _expand(node.expand())
    changes = {}
    for f in dataclasses.fields(node):
        value = getattr(node, f.name)
        if isinstance(value, S.Formula):
            new = _expand(value)
            if new is not value:
                changes[f.name] = new
    return dataclasses.replace(node, **changes) if changes else node


def _refuse_unbounded(formula: S.Formula) -> None:
    for node in formula.walk():
        if isinstance(node, _FUTURE) and node.interval.is_unbounded:
            where = f" at {node.span.line}:{node.span.column}" if node.span else ""
            raise STLError(
                f"online monitoring needs bounded future operators: {node.keyword}{node.interval} "
                f"in '{node}'{where} is final only when the stream ends (bound its interval, "
                "or evaluate the whole trace offline)"
            )


def _refuse_nested(formula: S.Formula) -> None:
    for node in formula.walk():
        if isinstance(node, _TEMPORAL):
            for kid in node.children():
                inner = next((n for n in kid.walk() if isinstance(n, _TEMPORAL)), None)
                if inner is not None:
                    raise STLError(
                        f"online monitoring with interpolation='previous' reads the signals "
                        f"held between samples only under one temporal operator: '{inner}' is "
                        f"inside '{node}' (evaluate the trace offline, or use "
                        "interpolation='samples')"
                    )


def _length(signals: Mapping[str, Any], used: tuple[str, ...]) -> int:
    if not used:
        raise TraceError("cannot tell how many samples arrived: give time stamps")
    return len(_as_list(f"signal {used[0]!r}", signals[used[0]]))


def _as_list(what: str, value: Any) -> list[float]:
    if isinstance(value, (float, int)) and not isinstance(value, bool):
        return [float(value)]
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TraceError(f"{what} must be a number or a 1-D sequence of numbers") from None
    if arr.ndim > 1:
        raise TraceError(f"{what} must be a number or 1-D, got shape {list(arr.shape)}")
    return arr.reshape(-1).tolist()


def _check_times(times: list[float], last: float) -> None:
    prev = last
    for k, t in enumerate(times):
        if not math.isfinite(t):
            raise TraceError(f"time stamps must be finite, got {t!r} (sample {k} of this block)")
        if not t > prev:
            raise TraceError(
                f"time must be strictly increasing: {t!r} (sample {k} of this block) after {prev!r}"
            )
        prev = t


# ---------------------------------------------------------------------------------------------
# The shared clock: time stamps (a sliding buffer), the window tolerance, decided boundaries
# ---------------------------------------------------------------------------------------------


class _Clock:
    """Time stamps seen so far, the current tolerance ``eps`` and the closest decided boundary.

    ``eps`` (``docs/semantics.md``) depends on the first and the last time stamp, so it grows
    with the stream. A window boundary decided now stays right as long as no sample it left out
    comes within the final ``eps`` of it: ``gap`` is the smallest such distance seen, and
    :meth:`check_gaps` refuses to go on once ``eps`` reaches it.
    """

    def __init__(self) -> None:
        self.t: list[float] = []  # t[k - base] is the time of sample k
        self.base = 0
        self.count = 0
        self.first = math.nan
        self.last = -_INF
        self.eps = 0.0
        self.gap = self.alarm = _INF
        self.gap_where: tuple[float, float] = (math.nan, math.nan)

    def append(self, times: list[float]) -> None:
        if not self.count:
            self.first = times[0]
        self.t.extend(times)
        self.count += len(times)
        self.last = times[-1]
        self.eps = time_tolerance((self.first, self.last))

    def note_gap(self, sample: float, boundary: float) -> None:
        """A sample at time ``sample`` was left out of a window ending/starting at ``boundary``."""
        gap = abs(sample - boundary)
        if gap < self.gap:
            self.gap = gap
            self.gap_where = (sample, boundary)
            # Alarm a few ulps early: (t[i] + b) + eps rounds, and so did the distance.
            self.alarm = gap - 4 * math.ulp(max(abs(sample), abs(boundary)))

    def check_gaps(self) -> None:
        """Raise if ``eps`` has reached the closest boundary decided so far."""
        if self.eps >= self.alarm:
            sample, boundary = self.gap_where
            raise TraceError(
                f"the sample at time {sample!r} lies {abs(sample - boundary):.3g} from the window "
                f"boundary {boundary!r}, within the window tolerance eps = {self.eps:.3g} of the "
                "stream so far (eps grows with the stream's span): an online value already "
                "returned left it out; evaluate the trace offline"
            )

    def compact(self, oldest: int) -> None:
        k = oldest - self.base
        if k >= 1024 and k >= len(self.t) - k:
            del self.t[:k]
            self.base = oldest


# ---------------------------------------------------------------------------------------------
# Pointwise subformulas: columns of Python floats, per block
# ---------------------------------------------------------------------------------------------

# A column is a list of floats (one per sample of the block) or a float (a constant).
Column = Callable[[dict[str, list[float]], int], "list[float] | float"]


def _div(a: float, b: float) -> float:
    """IEEE division as NumPy does it (``x / 0`` is ``+-inf``, ``0 / 0`` is ``nan``)."""
    if b == 0:
        if a == 0 or a != a:
            return math.nan
        return math.copysign(_INF, a) * math.copysign(1.0, b)
    return a / b


def _lift(fn: Callable[[float, float], float], left: Column, right: Column) -> Column:
    def column(cols: dict[str, list[float]], n: int) -> list[float] | float:
        a, b = left(cols, n), right(cols, n)
        if isinstance(a, float):
            if isinstance(b, float):
                return fn(a, b)
            return [fn(a, y) for y in b]
        if isinstance(b, float):
            return [fn(x, b) for x in a]
        return list(map(fn, a, b))

    return column


def _lift1(fn: Callable[[float], float], arg: Column) -> Column:
    def column(cols: dict[str, list[float]], n: int) -> list[float] | float:
        a = arg(cols, n)
        return fn(a) if isinstance(a, float) else list(map(fn, a))

    return column


def _add(a: float, b: float) -> float:
    return a + b


def _sub(a: float, b: float) -> float:
    return a - b


def _mul(a: float, b: float) -> float:
    return a * b


def _neg1(a: float) -> float:
    return -a


def _min2(a: float, b: float) -> float:
    return a if a < b else b


def _max2(a: float, b: float) -> float:
    return a if a > b else b


def _implies(a: float, b: float) -> float:
    return _max2(-a, b)


def _iff(a: float, b: float) -> float:
    return _min2(_max2(-a, b), _max2(a, -b))


def _dist(a: float, b: float) -> float:
    return abs(a - b)


def _negdist(a: float, b: float) -> float:
    return -abs(a - b)


_ARITH = {"+": _add, "-": _sub, "*": _mul, "/": _div}
_BOOL2: dict[type, Callable[[float, float], float]] = {
    S.And: _min2, S.Or: _max2, S.Implies: _implies, S.Iff: _iff,
}

Bounds = tuple[float, float]


def _not_bounds(a: Bounds) -> Bounds:
    return -a[1], -a[0]


def _implies_bounds(a: Bounds, b: Bounds) -> Bounds:
    return _max2(-a[1], b[0]), _max2(-a[0], b[1])


def _iff_bounds(a: Bounds, b: Bounds) -> Bounds:
    # min(max(-a, b), max(a, -b)): each part is monotone in each operand.
    return (_min2(_max2(-a[1], b[0]), _max2(a[0], -b[1])),
            _min2(_max2(-a[0], b[1]), _max2(a[1], -b[0])))


# The connectives on intervals of possible values (interval arithmetic: each is monotone).
_INTERVAL: dict[Callable[..., float], Callable[..., Bounds]] = {
    _neg1: _not_bounds,
    _min2: lambda a, b: (_min2(a[0], b[0]), _min2(a[1], b[1])),
    _max2: lambda a, b: (_max2(a[0], b[0]), _max2(a[1], b[1])),
    _implies: _implies_bounds,
    _iff: _iff_bounds,
}
_UNKNOWN: Bounds = (-_INF, _INF)


def _expr_column(e: S.Expr) -> Column:
    if isinstance(e, S.Const):
        value = float(e.value)
        return lambda cols, n: value
    if isinstance(e, S.Var):
        name = e.name
        return lambda cols, n: cols[name]
    if isinstance(e, S.Neg):
        return _lift1(_neg1, _expr_column(e.arg))
    if isinstance(e, S.Abs):
        return _lift1(abs, _expr_column(e.arg))
    if isinstance(e, S.BinOp):
        return _lift(_ARITH[e.op], _expr_column(e.left), _expr_column(e.right))
    if isinstance(e, S.Func):
        name = e.name
        return _lift1(lambda a: apply_scalar(name, a), _expr_column(e.arg))
    if isinstance(e, S.Func2):
        name = e.name
        return _lift(lambda a, b: apply_scalar(name, a, b), _expr_column(e.left), _expr_column(e.right))
    if isinstance(e, S.ValueStep):
        raise STLError(f"online monitoring cannot evaluate '{e}' (prev/next of a value) yet; "
                       "prev/next of a formula it can")
    raise STLError(f"online monitoring cannot evaluate {type(e).__name__}")


def _compare_column(node: S.Compare) -> Column:
    left, right = _expr_column(node.left), _expr_column(node.right)
    if node.op in ("<", "<="):
        raw = _lift(_sub, right, left)
    elif node.op in (">", ">="):
        raw = _lift(_sub, left, right)
    else:
        raw = _lift(_negdist if node.op == "==" else _dist, left, right)
    text = str(node)

    def column(cols: dict[str, list[float]], n: int) -> list[float] | float:
        out = raw(cols, n)
        # NaN (0/0, inf - inf) would make the windows' min/max order-dependent: refuse it here.
        if isinstance(out, float):
            if out != out:
                raise TraceError(f"the robustness of '{text}' is NaN (0/0 or inf - inf)")
        elif any(v != v for v in out):
            raise TraceError(
                f"the robustness of '{text}' is NaN at sample {out.index(next(v for v in out if v != v))} "
                "of this block (0/0 or inf - inf)"
            )
        return out

    return column


def _formula_column(f: S.Formula) -> Column:
    if isinstance(f, S.TrueF):
        return lambda cols, n: _INF
    if isinstance(f, S.FalseF):
        return lambda cols, n: -_INF
    if isinstance(f, S.Compare):
        return _compare_column(f)
    if isinstance(f, S.Not):
        return _lift1(_neg1, _formula_column(f.arg))
    if isinstance(f, (S.And, S.Or, S.Implies, S.Iff)):
        return _lift(_BOOL2[type(f)], _formula_column(f.left), _formula_column(f.right))
    if isinstance(f, S.Derived):
        return _formula_column(f.expand())
    raise STLError(f"online monitoring cannot evaluate {type(f).__name__}")


# ---------------------------------------------------------------------------------------------
# Nodes: each produces its robustness signal as a growing prefix
# ---------------------------------------------------------------------------------------------


class _Node:
    """The final values of one subformula: ``buf[k - base]`` for samples ``base <= k < count``.

    Its one parent reads ``value(k)`` and says with :meth:`drop` what it no longer needs.
    """

    def __init__(self) -> None:
        self.buf: list[float] = []
        self.base = 0

    @property
    def count(self) -> int:
        return self.base + len(self.buf)

    def drop(self, upto: int) -> None:
        k = upto - self.base
        # Deleting a prefix costs the length of what remains: do it rarely enough to amortise.
        if k >= 1024 and k >= len(self.buf) - k:
            del self.buf[:k]
            self.base = upto

    def advance(self, final: bool) -> None:
        """Append every value that has become final (all of them if ``final``)."""

    def oldest_time(self) -> int:
        """The oldest sample whose time stamp this node may still read."""
        return self.count

    def pending(self, n: int) -> tuple[list[float], list[float]]:
        """Bounds ``(lower, upper)`` of the values not final yet, samples ``count .. n-1``,
        whatever the samples still to come (``docs/online.md``, "Intervals")."""
        return [], []

    def bounds_reader(self, n: int) -> Callable[[int], tuple[float, float]]:
        """``j -> (lower, upper)`` for any arrived sample ``j`` this node's parent still reads:
        the final value twice, or the bounds of :meth:`pending`."""
        low, up = self.pending(n)
        buf, base, count = self.buf, self.base, self.count

        def at(j: int) -> tuple[float, float]:
            if j < count:
                v = buf[j - base]
                return v, v
            return low[j - count], up[j - count]

        return at


class _Leaf(_Node):
    """A subformula without temporal operators: evaluated on each block as it arrives."""

    def __init__(self, column: Column) -> None:
        super().__init__()
        self.column = column

    def feed(self, out: list[float] | float, n: int) -> None:
        if isinstance(out, float):
            self.buf.extend([out] * n)
        else:
            self.buf.extend(out)


class _Pointwise(_Node):
    """A Boolean connective over subformulas of which at least one is temporal."""

    def __init__(self, fn: Callable[..., float], *args: _Node) -> None:
        super().__init__()
        self.fn = fn
        self.args = args
        self.interval_fn = _INTERVAL[fn]

    def pending(self, n: int) -> tuple[list[float], list[float]]:
        readers = [a.bounds_reader(n) for a in self.args]
        low, up = [], []
        for j in range(self.count, n):
            lo, hi = self.interval_fn(*[r(j) for r in readers])
            low.append(lo)
            up.append(hi)
        return low, up

    def advance(self, final: bool) -> None:
        start = self.count
        stop = min(a.count for a in self.args)
        if stop <= start:
            return
        parts = [a.buf[start - a.base : stop - a.base] for a in self.args]
        self.buf.extend(map(self.fn, *parts))
        for a in self.args:
            a.drop(stop)


class _Step(_Node):
    """``prev`` (``offset = -1``) / ``next`` (``+1``): the child one sample before / after,
    ``+inf`` where there is none (the first sample / the last one, known at the end)."""

    def __init__(self, clock: _Clock, child: _Node, offset: int) -> None:
        super().__init__()
        self.clock = clock
        self.child = child
        self.offset = offset

    def advance(self, final: bool) -> None:
        child, out, off = self.child, self.buf, self.offset
        i, n = self.count, self.clock.count
        while i < n:
            j = i + off
            if 0 <= j < child.count:
                out.append(child.buf[j - child.base])
            elif j < 0 or (final and j >= n):
                out.append(_INF)
            else:
                break
            i += 1
        child.drop(max(i + off, 0))

    def pending(self, n: int) -> tuple[list[float], list[float]]:
        at = self.child.bounds_reader(n)
        low, up = [], []
        for i in range(self.count, n):
            j = i + self.offset
            # Before the first sample: +inf; past the last one: the next sample's, or +inf.
            lo, hi = (_INF, _INF) if j < 0 else at(j) if j < n else _UNKNOWN
            low.append(lo)
            up.append(hi)
        return low, up


class _Bounds:
    """Window ``lo .. hi`` of each sample, from the time stamps, as in ``docs/semantics.md``.

    The future window of ``i`` holds ``j >= i`` with ``t[j] >= (t[i] + a) - eps`` and
    ``t[j] <= (t[i] + b) + eps``; the past one ``j <= i`` with ``t[j] >= (t[i] - b) - eps`` and
    ``t[j] <= (t[i] - a) + eps``. Both ends only move forward.

    ``held`` (signals held between samples, of a temporal operator over pointwise operands):
    a window whose earlier end lies inside a piece ``(t[k], t[k+1])``, not within ``eps`` of a
    sample, also holds sample ``k``, whose value that piece holds (``docs/online.md``).
    """

    def __init__(self, clock: _Clock, interval: S.Interval, past: bool, held: bool = False) -> None:
        self.clock = clock
        self.held = held
        self.a = interval.lo
        self.b = interval.hi
        self.past = past
        self.lo = 0  # the window of the last sample decided
        self.hi = -1
        self.pending = -1  # a future window still open at the end of the stream so far
        self.plo = self.phi = 0
        self.wait_until = -_INF

    def of(self, i: int, final: bool) -> bool:
        """Set ``lo``/``hi`` to the window of sample ``i``; False if later samples could change it."""
        clock = self.clock
        if i == self.pending and not final and clock.last <= self.wait_until:
            return False
        t, base, n, eps = clock.t, clock.base, clock.count, clock.eps
        ti = t[i - base]
        if self.past:
            lo, hi = self.lo, self.hi
            if not math.isinf(self.b):
                low = ti - self.b
                target = low - eps
                while t[lo - base] < target:
                    lo += 1
                if lo > 0:
                    clock.note_gap(t[lo - 1 - base], low)
                    if self.held and t[lo - base] > low + eps:
                        clock.note_gap(t[lo - base], low)
                        lo -= 1
            high = ti - self.a
            target = high + eps
            if hi < lo - 1:
                hi = lo - 1
            while hi < i and t[hi + 1 - base] <= target:
                hi += 1
            if hi < i:
                clock.note_gap(t[hi + 1 - base], high)
            self.lo, self.hi = lo, hi
            return True
        low = ti + self.a
        target = low - eps
        floor = self.lo if self.lo > i else i
        if i == self.pending:
            lo, hi = self.plo, self.phi
            # eps has grown since: samples the lower scan skipped may have come inside.
            while lo > floor and t[lo - 1 - base] >= target:
                lo -= 1
        else:
            lo, hi = floor, self.hi
        while lo < n and t[lo - base] < target:
            lo += 1
        high = ti + self.b
        top = high + eps
        if hi < lo - 1:
            hi = lo - 1
        while hi + 1 < n and t[hi + 1 - base] <= top:
            hi += 1
        if hi + 1 >= n and not final:
            self.pending, self.plo, self.phi = i, lo, hi
            self.wait_until = top  # eps only grows: no sample at or before this closes it
            return False
        if lo > i:
            clock.note_gap(t[lo - 1 - base], low)
            if self.held and lo < n and t[lo - base] > low + eps:
                clock.note_gap(t[lo - base], low)
                lo -= 1
        if hi + 1 < n:
            clock.note_gap(t[hi + 1 - base], high)
        self.lo, self.hi = lo, hi
        self.pending = -1
        return True

    def peek(self, i: int, n: int) -> tuple[int, int, bool]:
        """The window ``lo, hi`` of sample ``i`` among the ``n`` samples so far, and whether
        samples still to come may join it; changes nothing (for :meth:`_Node.pending`)."""
        clock = self.clock
        t, base, eps = clock.t, clock.base, clock.eps
        ti = t[i - base]
        if self.past:
            lo = 0
            if not math.isinf(self.b):
                low = ti - self.b
                lo = max(bisect_left(t, low - eps) + base, 0)
                if self.held and lo > 0 and t[lo - base] > low + eps:
                    lo -= 1
            hi = min(bisect_right(t, (ti - self.a) + eps) + base - 1, i)
            return lo, hi, False
        low = ti + self.a
        lo = max(bisect_left(t, low - eps) + base, i)
        if self.held and i < lo < n and t[lo - base] > low + eps:
            lo -= 1
        hi = bisect_right(t, (ti + self.b) + eps) + base - 1
        return lo, hi, hi == n - 1

    def oldest(self) -> int:
        """The oldest sample whose time stamp a later call may read."""
        if self.past and math.isinf(self.b):  # no lower end to scan
            return max(0, self.hi + 1)
        return max(0, min(self.lo - 1, self.hi + 1))


class _MinDeque:
    """Sliding minimum (or maximum) over indices pushed in order: a monotone deque."""

    def __init__(self, is_min: bool, keep_first: bool = False) -> None:
        self.is_min = is_min
        self.keep_first = keep_first  # windows that never drop old samples need the front only
        self.j: deque[int] = deque()
        self.v: deque[float] = deque()

    def push(self, k: int, value: float) -> None:
        js, vs = self.j, self.v
        if self.is_min:
            while vs and vs[-1] >= value:
                vs.pop()
                js.pop()
        else:
            while vs and vs[-1] <= value:
                vs.pop()
                js.pop()
        if self.keep_first and vs:
            return
        vs.append(value)
        js.append(k)

    def evict(self, lo: int) -> None:
        js, vs = self.j, self.v
        while js and js[0] < lo:
            js.popleft()
            vs.popleft()

    def best(self) -> float:
        if self.v:
            return self.v[0]
        return _INF if self.is_min else -_INF


def _sweep(at: Callable[[int], Bounds], windows: list[tuple[int, int]], is_min: bool) -> list[Bounds]:
    """min (or max) of the lower and of the upper bounds ``at(j)`` over each window ``lo .. hi``.

    The windows are monotone (both ends non-decreasing), so two monotone deques slide over them:
    O(windows + samples), not their product. An empty window gives the identity.
    """
    low, up = _MinDeque(is_min), _MinDeque(is_min)
    out = []
    nxt = 0
    for lo, hi in windows:
        if nxt < lo:
            nxt = lo
        while nxt <= hi:
            x, y = at(nxt)
            low.push(nxt, x)
            up.push(nxt, y)
            nxt += 1
        low.evict(lo)
        up.evict(lo)
        out.append((low.best(), up.best()))
    return out


class _Window(_Node):
    """``G F H O``: a monotone deque over the window of each sample."""

    def __init__(self, clock: _Clock, child: _Node, bounds: _Bounds, is_min: bool, unbounded: bool) -> None:
        super().__init__()
        self.child = child
        self.bounds = bounds
        self.dq = _MinDeque(is_min, keep_first=bounds.past and unbounded)
        self.nxt = 0  # next child sample to push
        self.clock = clock

    def advance(self, final: bool) -> None:
        child, bounds, dq, out = self.child, self.bounds, self.dq, self.buf
        i = self.count
        n = self.clock.count
        while i < n:
            if not bounds.of(i, final):
                break
            lo, hi = bounds.lo, bounds.hi
            if child.count <= hi:
                break
            nxt = self.nxt
            if nxt < lo:
                nxt = lo
            cbuf, cbase = child.buf, child.base
            while nxt <= hi:
                dq.push(nxt, cbuf[nxt - cbase])
                nxt += 1
            self.nxt = nxt
            dq.evict(lo)
            out.append(dq.best())
            i += 1
        # A window from the start of the stream (H, O[a, inf]) keeps only its deque's best.
        child.drop(self.nxt if self.dq.keep_first else min(self.nxt, self.bounds.lo))

    def pending(self, n: int) -> tuple[list[float], list[float]]:
        dq = self.dq
        is_min = dq.is_min
        op = _min2 if is_min else _max2
        # The samples before nxt are in the deque only (a stream-long window keeps its best).
        start = self.nxt if dq.keep_first else 0
        head = dq.best()
        windows = [self.bounds.peek(i, n) for i in range(self.count, n)]
        found = _sweep(self.child.bounds_reader(n),
                       [(max(lo, start), hi) for lo, hi, _ in windows], is_min)
        low, up = [], []
        for (_, _, open_), (a, b) in zip(windows, found):
            if dq.keep_first:
                a, b = op(head, a), op(head, b)
            if open_:  # samples to come may join: any value below (G) / above (F)
                if is_min:
                    a = -_INF
                else:
                    b = _INF
            low.append(a)
            up.append(b)
        return low, up

    def oldest_time(self) -> int:
        return min(self.count, self.bounds.oldest())


class _ClampQueue:
    """Sliding composition of clamp maps ``v -> min(h, max(l, v))`` (a two-stack queue).

    Until over the window ``s .. e`` is ``(f_s o ... o f_e)(-inf)`` and since is
    ``(f_e o ... o f_s)(-inf)`` with ``f_j = clamp to [min(p_j, q_j), p_j]`` (``docs/semantics.md``,
    the clamp scan); applied to ``-inf`` a clamp gives its lower end. Compositions are associative,
    so a queue of two stacks (suffix compositions in front, one running composition at the back)
    slides in O(1) amortised. Every bound is a min/max of the inputs, so the value is exact.
    """

    def __init__(self, newest_inside: bool, keep_all: bool = True) -> None:
        # Until composes older o newer (the oldest map is applied last); since the reverse.
        self.newest_inside = newest_inside
        self.keep_all = keep_all
        self.back: list[tuple[int, float, float]] = []
        self.back_agg: tuple[float, float] | None = None
        self.front: list[tuple[int, float, float]] = []  # (index, composed l, composed h)

    def _compose(self, older: tuple[float, float], newer: tuple[float, float]) -> tuple[float, float]:
        if self.newest_inside:
            (lo1, hi1), (lo2, hi2) = older, newer
        else:
            (lo1, hi1), (lo2, hi2) = newer, older
        # outer o inner with outer = (lo1, hi1): clamp the inner's bounds to the outer's.
        lo = lo2 if lo2 > lo1 else lo1
        hi = hi2 if hi2 > lo1 else lo1
        return (lo if lo < hi1 else hi1, hi if hi < hi1 else hi1)

    def push(self, k: int, low: float, high: float) -> None:
        agg = self.back_agg
        self.back_agg = (low, high) if agg is None else self._compose(agg, (low, high))
        if self.keep_all:
            self.back.append((k, low, high))

    def evict(self, lo: int) -> None:
        front = self.front
        while True:
            if not front:
                if not self.back or self.back[0][0] >= lo:
                    return
                # Move the back stack to the front as suffix compositions (newest first pushed).
                agg = None
                for k, low, high in reversed(self.back):
                    agg = (low, high) if agg is None else self._compose((low, high), agg)
                    front.append((k, agg[0], agg[1]))
                self.back.clear()
                self.back_agg = None
            if front[-1][0] >= lo:
                return
            front.pop()

    def value(self) -> float:
        """The composition of the window applied to ``-inf``; ``-inf`` for an empty window."""
        if self.front:
            _, low, high = self.front[-1]
            if self.back_agg is not None:
                low, high = self._compose((low, high), self.back_agg)
            return low
        return self.back_agg[0] if self.back_agg is not None else -_INF


class _Until(_Node):
    """``p U[a,b] q`` at ``i`` = ``min(min p[i .. lo-1], (f_lo o ... o f_hi)(-inf))``."""

    def __init__(self, clock: _Clock, left: _Node, right: _Node, bounds: _Bounds) -> None:
        super().__init__()
        self.clock = clock
        self.left, self.right = left, right
        self.bounds = bounds
        self.before = _MinDeque(is_min=True)
        self.maps = _ClampQueue(newest_inside=True)
        self.nxt_before = 0
        self.nxt_maps = 0

    def advance(self, final: bool) -> None:
        p, q, bounds, out = self.left, self.right, self.bounds, self.buf
        before, maps = self.before, self.maps
        i = self.count
        n = self.clock.count
        while i < n:
            if not bounds.of(i, final):
                break
            lo, hi = bounds.lo, bounds.hi
            need = hi if hi >= lo - 1 else lo - 1
            if p.count <= need or q.count <= hi:
                break
            pbuf, pbase, qbuf, qbase = p.buf, p.base, q.buf, q.base
            k = max(self.nxt_before, i)
            while k < lo:
                before.push(k, pbuf[k - pbase])
                k += 1
            self.nxt_before = k
            before.evict(i)
            k = max(self.nxt_maps, lo)
            while k <= hi:
                pv, qv = pbuf[k - pbase], qbuf[k - qbase]
                maps.push(k, qv if qv < pv else pv, pv)
                k += 1
            self.nxt_maps = k
            maps.evict(lo)
            head = before.best()
            window = maps.value()
            out.append(head if head < window else window)
            i += 1
        p.drop(min(i, self.nxt_maps))
        q.drop(min(self.nxt_maps, self.bounds.lo))

    def pending(self, n: int) -> tuple[list[float], list[float]]:
        p, q = self.left.bounds_reader(n), self.right.bounds_reader(n)
        idx = range(self.count, n)
        windows = [self.bounds.peek(i, n) for i in idx]
        # min p over i .. lo-1 (the samples arrived), and over the window (its upper bound).
        before = _sweep(p, [(i, min(lo, n) - 1) for i, (lo, _, _) in zip(idx, windows)], True)
        inside = _sweep(p, [(lo, hi) for lo, hi, _ in windows], True)
        # (f_lo o ... o f_hi)(-inf) on the lower and on the upper bounds, sliding.
        maps_l, maps_u = _ClampQueue(newest_inside=True), _ClampQueue(newest_inside=True)
        nxt = 0
        low, up = [], []
        for (lo, hi, open_), (bl, bu), (_, tail) in zip(windows, before, inside):
            if nxt < lo:
                nxt = lo
            while nxt <= hi:
                (pl, pu), (ql, qu) = p(nxt), q(nxt)
                maps_l.push(nxt, _min2(ql, pl), pl)
                maps_u.push(nxt, _min2(qu, pu), pu)
                nxt += 1
            maps_l.evict(lo)
            maps_u.evict(lo)
            wl, wu = maps_l.value(), maps_u.value()
            if open_:
                # A sample to come, at j, adds min(q_j, min p[i .. j]) to the sup: at most the
                # min of p so far; at least nothing, unless the window has not started yet
                # (then samples to come fall before it too, where p may be anything).
                wu = _max2(wu, tail)
                if lo >= n:
                    bl = -_INF
            low.append(_min2(bl, wl))
            up.append(_min2(bu, wu))
        return low, up

    def oldest_time(self) -> int:
        return min(self.count, self.bounds.oldest())


class _Since(_Node):
    """``p S[a,b] q`` at ``i`` = ``min(min p[hi+1 .. i], (f_hi o ... o f_lo)(-inf))``."""

    def __init__(self, clock: _Clock, left: _Node, right: _Node, bounds: _Bounds, unbounded: bool) -> None:
        super().__init__()
        self.clock = clock
        self.left, self.right = left, right
        self.bounds = bounds
        self.after = _MinDeque(is_min=True)
        self.maps = _ClampQueue(newest_inside=False, keep_all=not unbounded)
        self.nxt_after = 0
        self.nxt_maps = 0

    def advance(self, final: bool) -> None:
        p, q, bounds, out = self.left, self.right, self.bounds, self.buf
        after, maps = self.after, self.maps
        i = self.count
        n = self.clock.count
        while i < n:
            if p.count <= i:
                break
            bounds.of(i, final)
            lo, hi = bounds.lo, bounds.hi
            if q.count <= hi:
                break
            pbuf, pbase, qbuf, qbase = p.buf, p.base, q.buf, q.base
            k = max(self.nxt_after, hi + 1)
            while k <= i:
                after.push(k, pbuf[k - pbase])
                k += 1
            self.nxt_after = k
            after.evict(hi + 1)
            k = max(self.nxt_maps, lo)
            while k <= hi:
                pv, qv = pbuf[k - pbase], qbuf[k - qbase]
                maps.push(k, qv if qv < pv else pv, pv)
                k += 1
            self.nxt_maps = k
            maps.evict(lo)
            tail = after.best()
            window = maps.value()
            out.append(tail if tail < window else window)
            i += 1
        # Bounded: the window's p and q stay readable (intervals()); unbounded: only the
        # running composition of the maps is kept.
        if self.maps.keep_all:
            p.drop(min(self.nxt_after, self.nxt_maps, self.bounds.lo))
            q.drop(min(self.nxt_maps, self.bounds.lo))
        else:
            p.drop(min(self.nxt_after, self.nxt_maps))
            q.drop(self.nxt_maps)

    def pending(self, n: int) -> tuple[list[float], list[float]]:
        p, q = self.left.bounds_reader(n), self.right.bounds_reader(n)
        idx = range(self.count, n)
        windows = [self.bounds.peek(i, n) for i in idx]
        after = _sweep(p, [(hi + 1, i) for i, (_, hi, _) in zip(idx, windows)], True)
        bounded = self.maps.keep_all
        # Bounded: (f_hi o ... o f_lo)(-inf) slides. Unbounded: the windows only grow, from the
        # running composition of the maps already pushed.
        maps_l, maps_u = _ClampQueue(newest_inside=False), _ClampQueue(newest_inside=False)
        wl = wu = self.maps.value()
        nxt = 0 if bounded else self.nxt_maps
        low, up = [], []
        for (lo, hi, _), (al, au) in zip(windows, after):
            if nxt < lo:
                nxt = lo
            while nxt <= hi:
                (pl, pu), (ql, qu) = p(nxt), q(nxt)
                if bounded:
                    maps_l.push(nxt, _min2(ql, pl), pl)
                    maps_u.push(nxt, _min2(qu, pu), pu)
                else:
                    wl = _min2(pl, _max2(ql, wl))
                    wu = _min2(pu, _max2(qu, wu))
                nxt += 1
            if bounded:
                maps_l.evict(lo)
                maps_u.evict(lo)
                wl, wu = maps_l.value(), maps_u.value()
            low.append(_min2(al, wl))
            up.append(_min2(au, wu))
        return low, up

    def oldest_time(self) -> int:
        return min(self.count, self.bounds.oldest())
