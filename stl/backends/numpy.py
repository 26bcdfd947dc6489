"""Exact robustness on NumPy arrays (offline monitoring), O(T) per operator.

A function of the AST: :func:`robustness` validates the trace, then a dispatch table maps each
node type to a small evaluator. Every subformula is evaluated once (equal subformulas share the
result). The semantics is ``docs/semantics.md``; the windowed min/max and until/since kernels are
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
from stl.backends import _windows as W
from stl.errors import STLError, TraceError

__all__ = ["robustness"]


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
    used = formula.signals
    arrays = _signal_arrays(formula, signals, used)
    n = _trace_length(arrays, signals, time)
    t, step = W.check_time(time, dt, n)
    try:
        batch = np.broadcast_shapes(*(a.shape[:-1] for a in arrays.values()))
    except ValueError:
        shapes = ", ".join(f"{k}: {list(v.shape)}" for k, v in arrays.items())
        raise TraceError(f"signal batch shapes do not broadcast together ({shapes})") from None
    ctx = _Context(arrays, n, t, step)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = ctx.eval(formula)
    if out.shape == batch + (n,) and out.dtype == np.float64 and ctx.owns(out):
        return out
    return np.array(np.broadcast_to(out, batch + (n,)), dtype=np.float64)


# ---------------------------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------------------------


def _signal_arrays(
    formula: S.Formula, signals: Mapping[str, Any], used: tuple[str, ...]
) -> dict[str, np.ndarray]:
    if any(name not in signals for name in used):
        # One message for the whole package: the first use, did-you-mean, the available names.
        from stl.spec import check_signals

        check_signals(formula, [str(k) for k in signals])
    arrays = {}
    for name in used:
        try:
            value = np.asarray(signals[name], dtype=np.float64)
        except (TypeError, ValueError):
            raise TraceError(f"signal {name!r} is not an array of numbers") from None
        if value.ndim == 0:
            raise TraceError(f"signal {name!r} is a scalar; expected shape [..., T]")
        arrays[name] = value
    return arrays


def _trace_length(arrays: dict[str, np.ndarray], signals: Mapping[str, Any], time: Any) -> int:
    lengths = {k: v.shape[-1] for k, v in arrays.items()}
    if time is not None:
        n = int(np.shape(time)[0]) if np.ndim(time) == 1 else -1
        if n < 0:
            raise TraceError(f"time must be 1-D, got shape {list(np.shape(time))}")
    elif lengths:
        n = next(iter(lengths.values()))
    else:
        # No signal used (e.g. "true"): take the length of whatever was passed.
        others = [np.shape(v)[-1] for v in signals.values() if np.ndim(v) >= 1]
        if not others:
            raise TraceError("cannot tell the trace length: give time or at least one signal")
        n = int(others[0])
    for name, m in lengths.items():
        if m != n:
            what = "time has" if time is not None else f"signal {next(iter(lengths))!r} has"
            raise TraceError(f"signal {name!r} has {m} samples but {what} {n}")
    if n == 0:
        raise TraceError("the trace has no samples")
    return n


# ---------------------------------------------------------------------------------------------
# Evaluation: one function per node type
# ---------------------------------------------------------------------------------------------


class _Context:
    """Signals, time and the memo of one evaluation; ``eval`` dispatches on the node type."""

    def __init__(
        self, signals: dict[str, np.ndarray], n: int, time: np.ndarray | None, dt: float | None
    ) -> None:
        self.signals = signals
        self.n = n
        self._time = time
        self.dt = dt  # the period when time is uniform by construction (time=None)
        self.memo: dict[S.Node, np.ndarray] = {}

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

    def offsets(self, interval: S.Interval, past: bool) -> tuple[int, int] | None:
        """:func:`stl.backends._windows.sample_window` of ``interval``, O(1) for ``dt`` traces."""
        if self.dt is not None:
            return W.uniform_window(self.n, self.dt, interval.lo, interval.hi, past)
        return W.sample_window(self.time, interval.lo, interval.hi, past)

    def eval(self, node: S.Node) -> np.ndarray:
        out = self.memo.get(node)
        if out is None:
            try:
                rule = _RULES[type(node)]
            except KeyError:
                raise STLError(f"the NumPy backend cannot evaluate {type(node).__name__}") from None
            out = self.memo[node] = rule(self, node)
        return out

    def signal(self, node: S.Node) -> np.ndarray:
        """``eval(node)`` with at least the trace dimension (constants are 0-d until here)."""
        x = self.eval(node)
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


def _const(ctx: _Context, node: S.Const) -> np.ndarray:
    # A 0-d array: it broadcasts against signals, and temporal operators expand it to [T].
    return np.array(float(node.value))


def _var(ctx: _Context, node: S.Var) -> np.ndarray:
    return ctx.signals[node.name]


_ARITH: dict[str, Callable] = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}


def _binop(ctx: _Context, node: S.BinOp) -> np.ndarray:
    return _ARITH[node.op](ctx.eval(node.left), ctx.eval(node.right))


def _compare(ctx: _Context, node: S.Compare) -> np.ndarray:
    left, right = ctx.eval(node.left), ctx.eval(node.right)
    if node.op in ("<", "<="):
        return right - left
    if node.op in (">", ">="):
        return left - right
    if node.op == "==":
        return -np.abs(left - right)
    return np.abs(left - right)


def _iff(ctx: _Context, node: S.Iff) -> np.ndarray:
    a, b = ctx.eval(node.left), ctx.eval(node.right)
    return np.minimum(np.maximum(-a, b), np.maximum(a, -b))


def _temporal(op, fill: float, past: bool):
    def rule(ctx: _Context, node) -> np.ndarray:
        return ctx.windowed(ctx.signal(node.arg), node.interval, past, op, fill)

    return rule


def _until(ctx: _Context, node: S.Until) -> np.ndarray:
    """``min(min phi[i .. j0-1], U_inf[j0], max psi[j0 .. j1])`` for the window ``j0 .. j1``.

    See ``docs/semantics.md`` for the proof; an empty window gives ``max psi = -inf``.
    """
    phi, psi = np.broadcast_arrays(ctx.signal(node.left), ctx.signal(node.right))
    iv = node.interval
    unbounded = W.until_unbounded(phi, psi)
    offsets = ctx.offsets(iv, past=False)
    if offsets is not None:
        ka, kb = offsets
        before = W.sliding_offsets(phi, 0, ka - 1, np.minimum, math.inf)
        at_start = W.sliding_offsets(unbounded, ka, ka, np.minimum, -math.inf)
        best = W.sliding_offsets(psi, ka, kb, np.maximum, -math.inf)
    else:
        lo, hi = W.window_bounds(ctx.time, iv.lo, iv.hi, past=False)
        idx = np.arange(ctx.n)
        before = W.sliding_min(phi, idx, lo - 1)
        at_start = _take(unbounded, lo)
        best = W.sliding_max(psi, lo, hi)
    return np.minimum(np.minimum(before, at_start), best)


def _since(ctx: _Context, node: S.Since) -> np.ndarray:
    """Mirror of :func:`_until`: ``min(min phi[j1+1 .. i], S_inf[j1], max psi[j0 .. j1])``."""
    phi, psi = np.broadcast_arrays(ctx.signal(node.left), ctx.signal(node.right))
    iv = node.interval
    unbounded = W.since_unbounded(phi, psi)
    offsets = ctx.offsets(iv, past=True)
    if offsets is not None:
        ka, kb = offsets
        after = W.sliding_offsets(phi, -ka + 1, 0, np.minimum, math.inf)
        at_end = W.sliding_offsets(unbounded, -ka, -ka, np.minimum, -math.inf)
        best = W.sliding_offsets(psi, -kb, -ka, np.maximum, -math.inf)
    else:
        lo, hi = W.window_bounds(ctx.time, iv.lo, iv.hi, past=True)
        idx = np.arange(ctx.n)
        after = W.sliding_min(phi, hi + 1, idx)
        at_end = _take(unbounded, hi)
        best = W.sliding_max(psi, lo, hi)
    return np.minimum(np.minimum(after, at_end), best)


def _take(x: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``x[..., idx]`` with ``-inf`` where ``idx`` is outside the trace (an empty window)."""
    n = x.shape[-1]
    inside = (idx >= 0) & (idx < n)
    out = x[..., np.clip(idx, 0, n - 1)]
    out[..., ~inside] = -math.inf
    return out


_RULES: dict[type, Callable[[_Context, Any], np.ndarray]] = {
    S.Const: _const,
    S.Var: _var,
    S.Neg: lambda ctx, node: -ctx.eval(node.arg),
    S.Abs: lambda ctx, node: np.abs(ctx.eval(node.arg)),
    S.BinOp: _binop,
    S.TrueF: lambda ctx, node: np.array(math.inf),
    S.FalseF: lambda ctx, node: np.array(-math.inf),
    S.Compare: _compare,
    S.Not: lambda ctx, node: -ctx.eval(node.arg),
    S.And: lambda ctx, node: np.minimum(ctx.eval(node.left), ctx.eval(node.right)),
    S.Or: lambda ctx, node: np.maximum(ctx.eval(node.left), ctx.eval(node.right)),
    S.Implies: lambda ctx, node: np.maximum(-ctx.eval(node.left), ctx.eval(node.right)),
    S.Iff: _iff,
    S.Always: _temporal(np.minimum, math.inf, past=False),
    S.Eventually: _temporal(np.maximum, -math.inf, past=False),
    S.Historically: _temporal(np.minimum, math.inf, past=True),
    S.Once: _temporal(np.maximum, -math.inf, past=True),
    S.Until: _until,
    S.Since: _since,
}
