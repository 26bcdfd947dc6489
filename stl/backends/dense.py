"""Dense-time robustness with piecewise-constant signals (``interpolation="previous"``), NumPy.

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
operator is computed by the sampled (discrete-time) backend on a grid that holds, for every
output atom's position ``s``, the points ``s``, ``s + a``, ``s + b`` and every atom of the
argument: on such a grid the windowed min/max and the until over grid points are the dense ones
(every atom meeting a window has a grid point inside it). The sample times are always
breakpoints, so the result is read off at the samples; ``breakpoints=True`` returns every
breakpoint instead.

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
from typing import Any

import numpy as np

from stl import syntax as S
from stl.backends import numpy as sampled
from stl.backends._dispatch import Rules
from stl.backends._inputs import check_time
from stl.backends._windows import time_tolerance
from stl.errors import STLError

__all__ = ["DENSE", "robustness"]

_POINTWISE_LEAVES = (S.Compare, S.TrueF, S.FalseF)


class _Signal:
    """Breakpoints ``b [n]`` and values ``atoms [..., 2n - 1]`` (points at even indices)."""

    __slots__ = ("atoms", "b")

    def __init__(self, b: np.ndarray, atoms: np.ndarray) -> None:
        self.b = b
        self.atoms = atoms

    def at(self, q: np.ndarray, eps: float) -> np.ndarray:
        """The values at the times ``q`` (each inside ``[t_0, t_last]``)."""
        return self.atoms[..., _atom_index(self.b, q, eps)]


class _Ctx:
    def __init__(self, signals: Mapping[str, Any], time: np.ndarray) -> None:
        self.signals = signals
        self.time = time
        self.eps = time_tolerance(time)
        self.t0, self.t1 = float(time[0]), float(time[-1])


def robustness(
    formula: S.Formula,
    signals: Mapping[str, Any],
    time: Any = None,
    *,
    dt: float | None = None,
    breakpoints: bool = False,
) -> Any:
    """Dense-time robustness of ``formula``, signals held constant between samples.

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
    for node in formula.walk():
        # rise/fall: defined by prev; prev/next of a value count samples too.
        if isinstance(node, (S.Prev, S.Next, S.Rise, S.Fall, S.ValueStep)):
            raise STLError(
                f"'{node}' counts samples: it has no meaning in dense time "
                "(use interpolation='samples')"
            )
    # The sampled backend checks the signals and the time base, and gives the output shape.
    shape = sampled.robustness(formula, signals, time, dt=dt).shape
    n = shape[-1]
    t, step = check_time(time, dt, n)
    t = np.arange(n, dtype=np.float64) * step if t is None else t
    ctx = _Ctx(signals, t)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out: _Signal = DENSE.evaluate(formula, ctx)
    batch = shape[:-1]
    if breakpoints:
        return out.b.copy(), np.array(np.broadcast_to(out.atoms[..., ::2], batch + out.b.shape))
    return np.array(np.broadcast_to(out.at(t, 0.0), batch + (n,)), dtype=np.float64)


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


def _merge(ctx: _Ctx, *args: _Signal) -> tuple[np.ndarray, list[np.ndarray]]:
    b = np.unique(np.concatenate([a.b for a in args]))
    pos = _positions(b)
    return b, [a.at(pos, ctx.eps) for a in args]


DENSE = Rules("dense-time NumPy backend")


@DENSE.rule(*_POINTWISE_LEAVES, S.Derived, operands=False)
def _leaf(ctx: _Ctx, node: S.Formula) -> _Signal:
    if isinstance(node, S.Derived):
        return DENSE.evaluate(node.expand(), ctx)
    # A predicate of held signals is held: its value on (t_k, t_k+1) is the one at t_k.
    values = np.asarray(sampled.robustness(node, ctx.signals, ctx.time), dtype=np.float64)
    return _Signal(ctx.time, np.repeat(values, 2, axis=-1)[..., :-1])


def _pointwise(fn):
    def rule(ctx: _Ctx, node: S.Formula, *args: _Signal) -> _Signal:
        b, atoms = _merge(ctx, *args)
        return _Signal(b, fn(*atoms))

    return rule


DENSE.rule(S.Not)(_pointwise(np.negative))
DENSE.rule(S.And)(_pointwise(np.minimum))
DENSE.rule(S.Or)(_pointwise(np.maximum))
DENSE.rule(S.Implies)(_pointwise(lambda a, b: np.maximum(-a, b)))
DENSE.rule(S.Iff)(_pointwise(lambda a, b: np.minimum(np.maximum(-a, b), np.maximum(a, -b))))

_P, _Q = S.Var("p"), S.Var("q")
_ATOM_P = S.Compare(">", _P, S.Const(0.0))  # robustness p - 0 == p exactly
_ATOM_Q = S.Compare(">", _Q, S.Const(0.0))


def _window(ctx: _Ctx, node: S.Formula, *args: _Signal) -> _Signal:
    iv = node.interval
    past = isinstance(node, (S.Historically, S.Once, S.Since))
    b_in, atoms_in = _merge(ctx, *args)
    # Output breakpoints: where t + a or t + b (t - a, t - b) crosses an argument's breakpoint.
    shifts = [-iv.lo, -iv.hi] if not past else [iv.lo, iv.hi]
    cand = [b_in, ctx.time] + [b_in + d for d in shifts if math.isfinite(d)]
    b_out = np.unique(np.clip(np.concatenate(cand), ctx.t0, ctx.t1))
    out_pos = _positions(b_out)
    # The grid: output positions, their window ends, every atom of the arguments.
    ends = [out_pos - d for d in shifts if math.isfinite(d)]
    grid = np.concatenate([out_pos, _positions(b_in), *ends])
    grid = np.unique(grid[(grid >= ctx.t0) & (grid <= ctx.t1)])
    idx = _atom_index(b_in, grid, ctx.eps)
    values = {name: a[..., idx] for name, a in zip("pq", atoms_in)}
    if isinstance(node, (S.Until, S.Since)):
        op = type(node)(_ATOM_P, _ATOM_Q, iv)
    else:
        op = type(node)(_ATOM_P, iv)
    rho = sampled.robustness(op, values, grid)
    return _Signal(b_out, rho[..., np.searchsorted(grid, out_pos)])


DENSE.rule(S.Always, S.Eventually, S.Historically, S.Once, S.Until, S.Since)(_window)
