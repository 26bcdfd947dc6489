"""Dense-time robustness with piecewise-constant signals (``interpolation="previous"``).

The sampled signals are read as functions of continuous time on ``[t_0, t_last]``: ``x(t) =
x[k]`` for ``t_k <= t < t_{k+1}`` and ``x(t_last) = x[T-1]``. Windows are intervals of time,
clipped to ``[t_0, t_last]``: ``G[a,b] p`` at ``t`` is the infimum of ``p`` over
``[t + a, t + b]``. Robustness is exact for that reading (``docs/semantics.md``, "Dense time").

Every subformula's robustness is then piecewise constant too, with breakpoints that the window
bounds move: a window ``[t + a, t + b]`` covers other pieces only when ``t + a`` or ``t + b``
crosses a breakpoint ``beta`` of the argument, so the breakpoints of ``G[a,b] p`` lie among
``beta - a`` and ``beta - b``. A signal is held as its breakpoints ``B`` and its values on the
*atoms* ``B_0, (B_0, B_1), B_1, ..., B_{n-1}`` (points and the open intervals between them:
values may differ at a point, e.g. where a window stops reaching ``t_last``). Each temporal
operator is computed by a sampled (discrete-time) backend on a grid that holds, for every
output atom's position ``s``, the points ``s``, ``s + a``, ``s + b`` and every atom of the
argument: on such a grid the windowed min/max and the until over grid points are the dense ones
(every atom meeting a window has a grid point inside it). The sample times are always
breakpoints, so the result is read off at the samples; ``breakpoints=True`` returns every
breakpoint instead.

The geometry (breakpoints, grids, which atom each grid point reads) depends on the time stamps
and the formula only, never on the values: :func:`evaluate` computes it here, with NumPy, and
leaves the values to an :class:`Ops` of a sampled backend, which gathers them and applies its
own rules on each grid. This module's :func:`robustness` uses the NumPy backend;
``stl.backends.torch`` passes its own (batched, differentiable, every semantics).

The tolerance ``eps`` of ``docs/semantics.md`` applies as in the sampled semantics: a point within
``eps`` of a breakpoint counts as on it.

Example:
    >>> import numpy as np
    >>> from stl import parse
    >>> phi = parse("F[1,2](x > 0)")
    >>> robustness(phi, {"x": np.array([1.0, -1.0, 3.0, -2.0])}, np.array([0.0, 5.0, 10.0, 15.0])).tolist()
    [1.0, -1.0, 3.0, -inf]
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from stl import syntax as S
from stl.backends import numpy as sampled
from stl.backends._dispatch import Rules
from stl.backends._inputs import check_time
from stl.backends._windows import time_tolerance
from stl.errors import STLError

__all__ = [
    "DENSE", "Ops", "Signal", "checked_trace", "evaluate", "refuse_sample_operators", "robustness",
]

_POINTWISE_LEAVES = (S.Compare, S.TrueF, S.FalseF)

P, Q = S.Var("p"), S.Var("q")
ATOM_P = S.Compare(">", P, S.Const(0.0))
"""Placeholder operand: rules are applied to ``type(node)(ATOM_P, ...)`` with ``ATOM_P``'s value
given (a memo entry in the torch backend, the signal ``p`` in NumPy, where ``p - 0 == p``)."""
ATOM_Q = S.Compare(">", Q, S.Const(0.0))


class Ops(Protocol):
    """What the engine asks of a sampled backend; ``V`` is its value type (array, tensor pair).

    * ``leaf(node)``: the robustness of a formula without temporal operators at the samples;
    * ``take(values, idx)``: ``values[..., idx]`` for a host-side ``int64`` index array;
    * ``apply(op, time, operands)``: the sampled robustness of ``op`` (built on ``ATOM_P`` /
      ``ATOM_Q``) with ``operands = {"p": ..., "q": ...}`` on the time stamps ``time``
      (``None``: a pointwise ``op``, no time needed).
    """

    def leaf(self, node: S.Formula) -> Any: ...

    def take(self, values: Any, idx: np.ndarray) -> Any: ...

    def apply(self, op: S.Formula, time: np.ndarray | None, operands: dict[str, Any]) -> Any: ...


class Signal:
    """Breakpoints ``b [n]`` and values ``atoms [..., 2n - 1]`` (points at even indices)."""

    __slots__ = ("atoms", "b")

    def __init__(self, b: np.ndarray, atoms: Any) -> None:
        self.b = b
        self.atoms = atoms


class _Ctx:
    def __init__(self, time: np.ndarray, ops: Ops) -> None:
        self.time = time
        self.ops = ops
        self.eps = time_tolerance(time)
        self.t0, self.t1 = float(time[0]), float(time[-1])

    def at(self, s: Signal, q: np.ndarray, eps: float | None = None) -> Any:
        """``s``'s values at the times ``q`` (each inside ``[t_0, t_last]``)."""
        return self.ops.take(s.atoms, _atom_index(s.b, q, self.eps if eps is None else eps))


def refuse_sample_operators(formula: S.Formula) -> None:
    """Raise if ``formula`` counts samples (``prev next rise fall``, of formulas or values): no
    meaning in dense time."""
    for node in formula.walk():
        # rise/fall: defined by prev; prev/next of a value count samples too.
        if isinstance(node, (S.Prev, S.Next, S.Rise, S.Fall, S.ValueStep)):
            raise STLError(
                f"'{node}' counts samples: it has no meaning in dense time "
                "(use interpolation='samples')"
            )


def evaluate(formula: S.Formula, time: np.ndarray, ops: Ops) -> tuple[Signal, Any]:
    """The dense robustness signal of ``formula`` and its values at the samples ``time``.

    Args:
        formula: the formula (without sample operators: see :func:`refuse_sample_operators`).
        time: the time stamps ``[T]``, strictly increasing (checked by the caller's backend).
        ops: the sampled backend's operations.

    Returns:
        ``(signal, at_samples)``: every breakpoint with its atoms, and ``ops.take`` of them at
        the sample times.
    """
    refuse_sample_operators(formula)
    ctx = _Ctx(time, ops)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out: Signal = DENSE.evaluate(formula, ctx)
    return out, ctx.at(out, time, 0.0)


def robustness(
    formula: S.Formula,
    signals: Mapping[str, Any],
    time: Any = None,
    *,
    dt: float | None = None,
    breakpoints: bool = False,
) -> Any:
    """Dense-time robustness of ``formula`` on NumPy signals, held constant between samples.

    Args:
        formula: the formula; ``prev``, ``next``, ``rise`` and ``fall`` (sample operators) are
            refused.
        signals, time, dt: as :func:`stl.backends.numpy.robustness`.
        breakpoints: return ``(times, robustness)`` at every breakpoint of the robustness
            signal (the sample times among them) instead of the values at the samples.

    Returns:
        ``float64`` robustness ``[..., T]`` at the sample times, or the pair above.

    Raises:
        STLError: ``prev``/``next`` in the formula; the errors of the sampled backend for bad
            signals and time stamps.

    Example:
        >>> from stl import parse
        >>> t, rho = robustness(parse("G[0.5,0.5](x > 0)"), {"x": [1.0, -2.0]}, [0.0, 1.0],
        ...                     breakpoints=True)
        >>> t.tolist(), rho.tolist()
        ([0.0, 0.5, 1.0], [1.0, -2.0, inf])
    """
    refuse_sample_operators(formula)
    shape, t = checked_trace(formula, signals, time, dt)
    n = shape[-1]
    out, at_samples = evaluate(formula, t, _NumpyOps(signals, t))
    batch = shape[:-1]
    if breakpoints:
        return out.b.copy(), np.array(np.broadcast_to(out.atoms[..., ::2], batch + out.b.shape))
    return np.array(np.broadcast_to(at_samples, batch + (n,)), dtype=np.float64)


def checked_trace(
    formula: S.Formula, signals: Mapping[str, Any], time: Any, dt: float | None
) -> tuple[tuple[int, ...], np.ndarray]:
    """``(shape, time)``: the result shape ``[..., T]`` and the time stamps ``[T]`` of a call on
    NumPy signals, checked as the sampled backend checks them (with its messages)."""
    shape = sampled.robustness(formula, signals, time, dt=dt).shape
    n = shape[-1]
    t, step = check_time(time, dt, n)
    return shape, np.arange(n, dtype=np.float64) * step if t is None else t


class _NumpyOps:
    """:class:`Ops` of the NumPy backend (exact semantics)."""

    def __init__(self, signals: Mapping[str, Any], time: np.ndarray) -> None:
        self.signals = signals
        self.time = time

    def leaf(self, node: S.Formula) -> np.ndarray:
        return np.asarray(sampled.robustness(node, self.signals, self.time), dtype=np.float64)

    def take(self, values: np.ndarray, idx: np.ndarray) -> np.ndarray:
        return values[..., idx]

    def apply(self, op: S.Formula, time: np.ndarray | None, operands: dict[str, Any]) -> np.ndarray:
        return sampled.robustness(op, operands, time)


def _atom_index(b: np.ndarray, q: np.ndarray, eps: float) -> np.ndarray:
    """Index of the atom holding each time ``q``: ``2k`` on breakpoint ``k`` (within eps)."""
    p = np.searchsorted(b, q - eps, side="left")
    on = (p < b.shape[0]) & (b[np.minimum(p, b.shape[0] - 1)] <= q + eps)
    return np.where(on, 2 * p, 2 * p - 1).clip(0, 2 * b.shape[0] - 2)


def _positions(b: np.ndarray) -> np.ndarray:
    """Where each atom is represented: the breakpoints and the midpoints between them."""
    out = np.empty(2 * b.shape[0] - 1)
    out[::2] = b
    out[1::2] = 0.5 * (b[:-1] + b[1:])
    return out


def _merge(ctx: _Ctx, *args: Signal) -> tuple[np.ndarray, dict[str, Any]]:
    """The union of the arguments' breakpoints, and each argument's atoms on it (``p``, ``q``)."""
    b = np.unique(np.concatenate([a.b for a in args]))
    pos = _positions(b)
    return b, {name: ctx.at(a, pos) for name, a in zip("pq", args)}


DENSE = Rules("dense-time backend")


@DENSE.rule(*_POINTWISE_LEAVES, S.Derived, operands=False)
def _leaf(ctx: _Ctx, node: S.Formula) -> Signal:
    if isinstance(node, S.Derived):
        return DENSE.evaluate(node.expand(), ctx)
    # A predicate of held signals is held: its value on (t_k, t_k+1) is the one at t_k.
    n = ctx.time.shape[0]
    return Signal(ctx.time, ctx.ops.take(ctx.ops.leaf(node), np.arange(2 * n - 1) // 2))


@DENSE.rule(S.Not, S.And, S.Or, S.Implies, S.Iff)
def _pointwise(ctx: _Ctx, node: S.Formula, *args: Signal) -> Signal:
    b, operands = _merge(ctx, *args)
    op = S.Not(ATOM_P) if isinstance(node, S.Not) else type(node)(ATOM_P, ATOM_Q)
    return Signal(b, ctx.ops.apply(op, None, operands))


@DENSE.rule(S.Always, S.Eventually, S.Historically, S.Once, S.Until, S.Since)
def _window(ctx: _Ctx, node: S.Formula, *args: Signal) -> Signal:
    iv = node.interval
    past = isinstance(node, (S.Historically, S.Once, S.Since))
    b_in = np.unique(np.concatenate([a.b for a in args]))
    # Output breakpoints: where t + a or t + b (t - a, t - b) crosses an argument's breakpoint.
    shifts = [-iv.lo, -iv.hi] if not past else [iv.lo, iv.hi]
    cand = [b_in, ctx.time] + [b_in + d for d in shifts if math.isfinite(d)]
    b_out = np.unique(np.clip(np.concatenate(cand), ctx.t0, ctx.t1))
    out_pos = _positions(b_out)
    # The grid: output positions, their window ends, every atom of the arguments.
    ends = [out_pos - d for d in shifts if math.isfinite(d)]
    grid = np.concatenate([out_pos, _positions(b_in), *ends])
    grid = np.unique(grid[(grid >= ctx.t0) & (grid <= ctx.t1)])
    # Each grid point reads the merged atom it lies in (one gather per operand: indices compose).
    in_pos, on_grid = _positions(b_in), _atom_index(b_in, grid, ctx.eps)
    operands = {
        name: ctx.ops.take(a.atoms, _atom_index(a.b, in_pos, ctx.eps)[on_grid])
        for name, a in zip("pq", args)
    }
    if isinstance(node, (S.Until, S.Since)):
        op = type(node)(ATOM_P, ATOM_Q, iv)
    else:
        op = type(node)(ATOM_P, iv)
    rho = ctx.ops.apply(op, grid, operands)
    return Signal(b_out, ctx.ops.take(rho, np.searchsorted(grid, out_pos)))
