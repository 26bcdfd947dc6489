"""Exact robustness on NumPy arrays (offline monitoring), O(T) per operator.

A function of the AST: :func:`robustness` validates the trace (``stl.backends._inputs``), then
the rules table :data:`RULES` (``stl.backends._dispatch``) maps each node type to a small
evaluator of its operands' values. Every subformula is evaluated once (equal subformulas share
the result), children first and without recursion, so formulas of any depth evaluate. The semantics is ``docs/semantics.md``; the windowed min/max and until/since kernels are
in :mod:`stl.backends._windows`.

Arithmetic follows IEEE 754 as NumPy does: ``x / 0`` is ``+-inf`` and ``0 / 0`` is ``nan`` (no
warning, no error); signals themselves are checked for NaN by the trace reader, not here.

Example:
    >>> import numpy as np
    >>> from stl import syntax as S
    >>> phi = S.Always(S.Compare("<=", S.Var("x"), S.Const(3.0)), S.Interval(0.0, 1.0))
    >>> robustness(phi, {"x": np.array([1.0, 2.0, 4.0])}).tolist()
    [1.0, -1.0, -1.0]
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from stl import syntax as S
from stl._functions import apply_numpy
from stl.backends import _windows as W
from stl.backends._dispatch import Rules
from stl.backends._inputs import check_time, trace_shape, used_signals
from stl.errors import STLError, TraceError

__all__ = ["RULES", "robustness"]


def robustness(
    formula: S.Formula,
    signals: Mapping[str, Any],
    time: Any = None,
    *,
    dt: float | None = None,
    semantics: str = "exact",
    temperature: float | None = None,
) -> np.ndarray:
    """Exact robustness signal of ``formula``.

    Args:
        formula: the formula (an :class:`stl.syntax.Formula`).
        signals: signal name -> values of shape ``[..., T]`` (arrays or nested sequences of
            numbers); leading dimensions are batch dimensions and broadcast together.
        time: strictly increasing, finite time stamps, shape ``[T]``.
        dt: uniform sampling period ``> 0`` (alternative to ``time``); with neither, ``dt = 1``.
        semantics: only ``"exact"``; smooth semantics need torch tensors.
        temperature: ignored (smooth semantics only).

    Returns:
        ``float64`` array of shape ``[..., T]``, ``[...]`` the broadcast batch shape of the signals
        the formula uses.

    Raises:
        STLError: ``semantics`` other than ``"exact"``.
        UnknownNameError: a signal the formula uses is missing from ``signals``.
        TraceError: non-numeric signals, mismatched lengths or batch shapes, bad ``time``/``dt``.

    Example:
        >>> from stl import syntax as S
        >>> phi = S.Eventually(S.Compare(">", S.Var("x"), S.Const(0.5)), S.Interval(0.0, 1.0))
        >>> robustness(phi, {"x": [[0.0, 1.0, 0.0], [2.0, 0.0, 0.0]]}).tolist()
        [[0.5, 0.5, -0.5], [1.5, -0.5, -0.5]]
    """
    del temperature  # exact semantics has no temperature
    if semantics != "exact":
        raise STLError(
            f"semantics {semantics!r} needs torch tensors: the NumPy backend computes only "
            "'exact' robustness (pass torch tensors to use smooth semantics)"
        )
    arrays = _signal_arrays(used_signals(formula, signals))
    shape = trace_shape({k: v.shape for k, v in arrays.items()}, signals, time)
    t, step = check_time(time, dt, shape[-1])
    ctx = _Context(arrays, shape[-1], t, step)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = RULES.evaluate(formula, ctx)
    if out.shape == shape and out.dtype == np.float64 and ctx.owns(out):
        return out
    return np.array(np.broadcast_to(out, shape), dtype=np.float64)


def _signal_arrays(used: dict[str, Any]) -> dict[str, np.ndarray]:
    arrays = {}
    for name, value in used.items():
        try:
            arrays[name] = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise TraceError(f"signal {name!r} is not an array of numbers") from None
    return arrays


# ---------------------------------------------------------------------------------------------
# Evaluation: one rule per node type
# ---------------------------------------------------------------------------------------------


class _Context:
    """The signals and time base of one evaluation."""

    def __init__(
        self, signals: dict[str, np.ndarray], n: int, time: np.ndarray | None, dt: float | None
    ) -> None:
        self.signals = signals
        self.n = n
        self._time = time
        # The period when the time stamps are arange(n) * dt: given (time=None) or detected.
        self.dt = dt if time is None else W.grid_period(time)

    @property
    def time(self) -> np.ndarray:
        """The time stamps, built only when a window needs them (not for uniform offsets)."""
        if self._time is None:
            assert self.dt is not None
            self._time = np.arange(self.n, dtype=np.float64) * self.dt
        return self._time

    def owns(self, out: np.ndarray) -> bool:
        """True if ``out`` shares no memory with the caller's signals (it may be returned)."""
        return out.flags.owndata and not any(out is a for a in self.signals.values())

    def where(self, k: int, shape: tuple[int, ...]) -> str:
        """Position of the flat index ``k`` of an array of ``shape`` ``[..., T]``, for messages."""
        return f"at sample {k % shape[-1]}"

    def offsets(self, interval: S.Interval, past: bool) -> tuple[int, int] | None:
        """:func:`stl.backends._windows.sample_window` of ``interval``, O(1) on a uniform grid."""
        if self.dt is not None:
            return W.uniform_window(self.n, self.dt, interval.lo, interval.hi, past)
        return W.sample_window(self.time, interval.lo, interval.hi, past)

    def signal(self, x: np.ndarray) -> np.ndarray:
        """``x`` with at least the trace dimension (constants are 0-d until here)."""
        return x if x.ndim else np.broadcast_to(x, (self.n,))

    def windowed(self, x: np.ndarray, interval: S.Interval, past: bool, op, fill: float):
        """Windowed reduce of ``x`` over the window ``interval`` of every sample."""
        offsets = self.offsets(interval, past)
        if offsets is not None:
            ka, kb = offsets
            c, e = (-kb, -ka) if past else (ka, kb)
            return W.sliding_offsets(x, c, e, op, fill)
        lo, hi = W.window_bounds(self.time, interval.lo, interval.hi, past)
        return W.sliding_min(x, lo, hi) if op is np.minimum else W.sliding_max(x, lo, hi)


RULES = Rules("NumPy backend")
"""Node class -> ``rule(ctx, node, *operand values)``; values are float64 arrays ``[..., T]``
(or 0-d for constants)."""


@RULES.rule(S.Const)
def _const(ctx: _Context, node: S.Const) -> np.ndarray:
    # A 0-d array: it broadcasts against signals, and temporal operators expand it to [T].
    return np.array(float(node.value))


@RULES.rule(S.Var)
def _var(ctx: _Context, node: S.Var) -> np.ndarray:
    return ctx.signals[node.name]


_ARITH: dict[str, Callable] = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}


@RULES.rule(S.BinOp)
def _binop(ctx: _Context, node: S.BinOp, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    return _ARITH[node.op](left, right)


@RULES.rule(S.Neg, S.Not)
def _neg(ctx: _Context, node: S.Node, x: np.ndarray) -> np.ndarray:
    return -x


@RULES.rule(S.Abs)
def _abs(ctx: _Context, node: S.Abs, x: np.ndarray) -> np.ndarray:
    return np.abs(x)


@RULES.rule(S.TrueF)
def _true(ctx: _Context, node: S.TrueF) -> np.ndarray:
    return np.array(math.inf)


@RULES.rule(S.FalseF)
def _false(ctx: _Context, node: S.FalseF) -> np.ndarray:
    return np.array(-math.inf)


@RULES.rule(S.Compare)
def _compare(ctx: _Context, node: S.Compare, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    if node.op in ("<", "<="):
        return right - left
    if node.op in (">", ">="):
        return left - right
    if node.op == "==":
        return -np.abs(left - right)
    return np.abs(left - right)


@RULES.rule(S.And)
def _and(ctx: _Context, node: S.And, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.minimum(a, b)


@RULES.rule(S.Or)
def _or(ctx: _Context, node: S.Or, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.maximum(a, b)


@RULES.rule(S.Implies)
def _implies(ctx: _Context, node: S.Implies, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.maximum(-a, b)


@RULES.rule(S.Iff)
def _iff(ctx: _Context, node: S.Iff, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.minimum(np.maximum(-a, b), np.maximum(a, -b))


def _temporal(op, fill: float, past: bool):
    def rule(ctx: _Context, node, x: np.ndarray) -> np.ndarray:
        return ctx.windowed(ctx.signal(x), node.interval, past, op, fill)

    return rule


RULES.rule(S.Always)(_temporal(np.minimum, math.inf, past=False))
RULES.rule(S.Eventually)(_temporal(np.maximum, -math.inf, past=False))
RULES.rule(S.Historically)(_temporal(np.minimum, math.inf, past=True))
RULES.rule(S.Once)(_temporal(np.maximum, -math.inf, past=True))


@RULES.rule(S.Until, S.Since)
def _until_since(ctx: _Context, node: S.Until | S.Since, phi: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Until: ``min(min phi[i .. j0-1], U_inf[j0], max psi[j0 .. j1])`` for the window
    ``j0 .. j1``; since, its mirror: ``min(min phi[j1+1 .. i], S_inf[j1], max psi[j0 .. j1])``.

    See ``docs/semantics.md`` for the proof; an empty window gives ``max psi = -inf``. The guard
    on ``phi`` lies between ``i`` and the window, the unbounded operator is read at the window's
    end nearest to ``i``.
    """
    phi, psi = np.broadcast_arrays(ctx.signal(phi), ctx.signal(psi))
    iv, past = node.interval, isinstance(node, S.Since)
    unbounded = (W.since_unbounded if past else W.until_unbounded)(phi, psi)
    offsets = ctx.offsets(iv, past=past)
    if offsets is not None:
        ka, kb = offsets  # the window is i + ka .. i + kb (until), i - kb .. i - ka (since)
        (g0, g1), edge, (w0, w1) = ((1 - ka, 0), -ka, (-kb, -ka)) if past else ((0, ka - 1), ka, (ka, kb))
        guard = W.sliding_offsets(phi, g0, g1, np.minimum, math.inf)
        at_edge = W.sliding_offsets(unbounded, edge, edge, np.minimum, -math.inf)
        best = W.sliding_offsets(psi, w0, w1, np.maximum, -math.inf)
    else:
        lo, hi = W.window_bounds(ctx.time, iv.lo, iv.hi, past=past)
        idx = np.arange(ctx.n)
        guard = W.sliding_min(phi, hi + 1, idx) if past else W.sliding_min(phi, idx, lo - 1)
        at_edge = _take(unbounded, hi if past else lo)
        best = W.sliding_max(psi, lo, hi)
    return np.minimum(np.minimum(guard, at_edge), best)


def _take(x: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``x[..., idx]`` with ``-inf`` where ``idx`` is outside the trace (an empty window)."""
    n = x.shape[-1]
    inside = (idx >= 0) & (idx < n)
    out = x[..., np.clip(idx, 0, n - 1)]
    out[..., ~inside] = -math.inf
    return out


@RULES.rule(S.Func, S.Func2)
def _func(ctx: _Context, node: S.Func | S.Func2, *args: np.ndarray) -> np.ndarray:
    return apply_numpy(node.name, *args, where=ctx.where)


@RULES.rule(S.Prev, S.Next, S.ValueStep)
def _step(ctx: _Context, node: S.Prev | S.Next | S.ValueStep, x: np.ndarray) -> np.ndarray:
    """``prev`` / ``next`` of a formula or a value: the argument one sample away (before for
    ``prev``), ``+inf`` past the trace."""
    offset = 1 if isinstance(node, S.Next) else -1 if isinstance(node, S.Prev) else node.offset
    return W.sliding_offsets(ctx.signal(x), offset, offset, np.minimum, math.inf)


@RULES.rule(S.Derived, operands=False)
def _derived(ctx: _Context, node: S.Derived) -> np.ndarray:
    # xor, rise, fall: their definition, evaluated with the same rules.
    return RULES.evaluate(node.expand(), ctx)
