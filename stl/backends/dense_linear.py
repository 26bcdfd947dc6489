"""Dense-time robustness with piecewise-linear signals (``interpolation="linear"``).

The sampled signals are read as functions of continuous time on ``[t_0, t_last]``, linear from
each sample to the next (Breach's reading): ``x(t) = x[k] + (x[k+1] - x[k]) (t - t_k) / (t_{k+1}
- t_k)`` for ``t_k <= t <= t_{k+1}``. Windows are intervals of time clipped to ``[t_0, t_last]``,
as with ``interpolation="previous"`` (``stl.backends.dense``): ``G[a,b] p`` at ``t`` is the
infimum of ``p`` over ``[t + a, t + b]``. Robustness is exact for that reading
(``docs/semantics.md``, "Dense time, linear"), up to the rounding of the crossing times.

Every subformula's robustness is then piecewise linear too, as long as every expression is
(affine in the signals, ``abs``, ``min``, ``max``: :func:`refuse_nonlinear` refuses the rest).
A signal (:class:`Linear`) is held as its breakpoints ``b [n]``, its value at each breakpoint
``pt [..., n]``, and on each open piece ``(b_k, b_{k+1})`` the line from ``lo[..., k]`` (its
limit at ``b_k``) to ``hi[..., k]`` (its limit at ``b_{k+1}``). Values may jump at a
breakpoint, where a window stops reaching the trace (to ``+-inf``).

* ``min``/``max`` (``& | -> <->``, ``abs``, ``==``, the functions ``min max``) add the crossing
  points of their operands as breakpoints, so that the result is one operand on each piece.
* A window ``[t + a, t + b]`` covers new parts of its argument ``p`` only where ``t + a`` or
  ``t + b`` crosses a breakpoint ``beta`` of ``p``: between consecutive candidate breakpoints
  (``beta - a``, ``beta - b``, the sample times), ``F[a,b] p`` is the max of a constant (the
  values and one-sided limits of ``p`` strictly inside the window, a range maximum over the
  interleaved sequence ``pt_0, lo_0, hi_0, pt_1, ...``) and the two lines ``p(t + a)`` and
  ``p(t + b)``; their crossings are the only other breakpoints.
* The unbounded until on a piece where ``p`` and ``q`` are linear (their crossing added) is
  ``U(t) = min(p(t), max(q(t), K))`` with ``K`` a constant: the sampled until's clamp recursion
  run on the interleaved sequences gives every ``K`` and every value at a breakpoint. Bounded
  until reduces to it: ``p U[a,b] q = min(G[0,a] p, F[a,a](p U q), F[a,b] q)`` (the dense
  version of the identity in ``docs/semantics.md``, "Algorithms"); since is the mirror image.

The sample times are always breakpoints: the result is read off there (``breakpoints=True``
gives every breakpoint, :func:`signal` the whole signal, readable at any time). Batched signals share the union of their rows' crossing points. The
tolerance ``eps`` of ``docs/semantics.md`` applies as elsewhere: a window end within ``eps`` of
a breakpoint counts as on it, and no two breakpoints are closer than ``eps``.

Example:
    >>> import numpy as np
    >>> from stl import parse
    >>> phi = parse("F[0,1](x > 0 & y > 0)")  # x rises through 0 while y falls through 0
    >>> robustness(phi, {"x": [-1.0, 1.0, -1.0], "y": [1.0, -1.0, 1.0]}, [0.0, 2.0, 4.0]).tolist()
    [0.0, 0.0, -1.0]
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from stl import syntax as S
from stl._functions import apply_numpy
from stl.backends._dispatch import Rules
from stl.backends._windows import range_reduce, since_unbounded, time_tolerance, until_unbounded
from stl.backends.dense import checked_trace, refuse_sample_operators
from stl.errors import STLError

__all__ = ["Linear", "refuse_nonlinear", "robustness", "signal"]

_INF = math.inf


class Linear:
    """A piecewise-linear signal: breakpoints ``b [n]``, values ``pt [..., n]`` at them, and the
    limits ``lo``, ``hi [..., n - 1]`` of each open piece at its left and right end.

    ``const`` marks a value that does not depend on the signals (a constant subexpression), so
    that products and quotients by it stay linear.
    """

    __slots__ = ("b", "const", "hi", "lo", "pt", "time")

    def __init__(self, b: np.ndarray, pt: Any, lo: Any, hi: Any, const: bool = False,
                 time: np.ndarray | None = None) -> None:
        self.b, self.pt, self.lo, self.hi, self.const = b, pt, lo, hi, const
        self.time = time  # the sample times, on a result of signal()

    def at(self, times: Any) -> np.ndarray:
        """The values at ``times`` (in ``[b_0, b_last]``): a breakpoint's own value within
        ``eps`` of it (docs/semantics.md), the piece's line elsewhere. ``float64 [..., Q]``."""
        q = np.asarray(times, dtype=np.float64)
        if q.ndim != 1 or not np.all((q >= self.b[0]) & (q <= self.b[-1])):
            raise STLError(f"times must be a 1-D array inside [{self.b[0]!r}, {self.b[-1]!r}]")
        eps = 0.0 if self.time is None else time_tolerance(self.time)
        with np.errstate(invalid="ignore"):
            return np.array(_at(self, q, eps), dtype=np.float64)

    def map(self, fn, const: bool | None = None) -> Linear:
        """``fn`` applied to every value and limit (exact for an affine ``fn``)."""
        return Linear(self.b, fn(self.pt), fn(self.lo), fn(self.hi),
                      self.const if const is None else const)


def refuse_nonlinear(formula: S.Formula) -> None:
    """Raise if an expression of ``formula`` is not piecewise linear in the signals.

    Linear interpolation is exact for affine expressions, ``abs``, ``min`` and ``max`` (and any
    function of constants): a product or quotient of signals, or ``sqrt exp log pow`` of one, is
    curved between samples, and resampling it would be an approximation.

    Raises:
        STLError: naming the first such expression.

    Example:
        >>> from stl import parse
        >>> refuse_nonlinear(parse("G[0,1](abs(x - 2 * y) <= max(y, 1))"))  # fine
        >>> refuse_nonlinear(parse("x * y > 0"))
        Traceback (most recent call last):
        ...
        stl.errors.STLError: 'x * y' is not piecewise linear in the signals: interpolation='linear' is exact for affine expressions, abs, min and max only (use interpolation='samples' or 'previous')
    """
    refuse_sample_operators(formula)
    for node in formula.walk():
        curved = False
        if isinstance(node, S.BinOp) and node.op == "*":
            curved = bool(node.left.signals) and bool(node.right.signals)
        elif isinstance(node, S.BinOp) and node.op == "/":
            curved = bool(node.right.signals)
        elif isinstance(node, (S.Func, S.Func2)) and node.name not in ("min", "max"):
            curved = bool(node.signals)
        if curved:
            raise STLError(
                f"'{node}' is not piecewise linear in the signals: interpolation='linear' is "
                "exact for affine expressions, abs, min and max only (use "
                "interpolation='samples' or 'previous')"
            )


def robustness(formula: S.Formula, signals: Mapping[str, Any], time: Any = None, *,
               dt: float | None = None, breakpoints: bool = False) -> Any:
    """Dense-time robustness of ``formula`` on NumPy signals interpolated linearly.

    Args:
        formula: the formula; sample operators (``prev next rise fall``) and expressions that
            are not piecewise linear in the signals are refused (:func:`refuse_nonlinear`).
        signals: name -> values ``[..., T]`` (batch dimensions broadcast).
        time: time stamps ``[T]``, strictly increasing (or give ``dt``; default ``dt = 1``).
        dt: uniform sampling period.
        breakpoints: also every breakpoint of the result (the zero crossings and the sample
            times among them): return ``(times, values there)``.

    Returns:
        ``float64`` robustness ``[..., T]`` at the sample times (or the pair above).

    Raises:
        STLError: a refused operator or expression; the errors of the sampled backend for bad
            signals and time stamps.

    Example:
        >>> from stl import parse
        >>> t, rho = robustness(parse("x > 0"), {"x": [1.0, -3.0]}, [0.0, 2.0], breakpoints=True)
        >>> t.tolist(), rho.tolist()  # the zero crossing at t = 0.5 is a breakpoint
        ([0.0, 0.5, 2.0], [1.0, 0.0, -3.0])
    """
    out = signal(formula, signals, time, dt=dt)
    if breakpoints:
        return out.b.copy(), np.array(out.pt, dtype=np.float64)
    return np.array(out.pt[..., np.searchsorted(out.b, out.time)], dtype=np.float64)


def signal(formula: S.Formula, signals: Mapping[str, Any], time: Any = None, *,
           dt: float | None = None) -> Linear:
    """The whole robustness signal of ``formula`` under linear interpolation.

    Arguments and errors as :func:`robustness`. The result holds every breakpoint (the zero
    crossings among them), the value at each, and the one-sided limits of each piece; read it
    at any times with :meth:`Linear.at`.

    Example:
        >>> from stl import parse
        >>> rho = signal(parse("F[1,1](x > 0)"), {"x": [0.0, 2.0, 4.0]}, [0.0, 2.0, 4.0])
        >>> rho.at([0.0, 0.5, 2.5, 3.0, 3.5]).tolist()  # x(t + 1); empty window past t = 3
        [1.0, 1.5, 3.5, 4.0, -inf]
    """
    refuse_nonlinear(formula)
    shape, t = checked_trace(formula, signals, time, dt)
    arrays = {k: np.asarray(signals[k], dtype=np.float64) for k in formula.signals}
    ctx = _Ctx(t, arrays)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = _with_zeros(LINEAR.evaluate(formula, ctx), ctx.eps)
    pt, lo, hi = (np.broadcast_to(v, shape[:-1] + v.shape[-1:]) for v in (out.pt, out.lo, out.hi))
    return Linear(out.b, pt, lo, hi, out.const, time=t)


class _Ctx:
    def __init__(self, time: np.ndarray, signals: dict[str, np.ndarray]) -> None:
        self.time = time
        self.signals = signals
        self.eps = time_tolerance(time)
        self.t0, self.t1 = float(time[0]), float(time[-1])

    def const(self, value: Any) -> Linear:
        v = np.asarray(value, dtype=np.float64)
        n = self.time.shape[0]
        return Linear(self.time, np.broadcast_to(v, (n,)), np.broadcast_to(v, (n - 1,)),
                      np.broadcast_to(v, (n - 1,)), const=True)


# ---------------------------------------------------------------------------------------------
# Signals: reading, refining, combining
# ---------------------------------------------------------------------------------------------


def _lerp(lo: Any, hi: Any, w: np.ndarray) -> Any:
    """``lo + (hi - lo) w``, exactly ``lo`` / ``hi`` at ``w = 0`` / ``1`` and on constant
    (possibly infinite) pieces."""
    mid = lo + (hi - lo) * w
    return np.where(w <= 0, lo, np.where(w >= 1, hi, np.where(lo == hi, lo, mid)))


def _locate(b: np.ndarray, q: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """``(k, on)``: ``q`` is breakpoint ``k`` (within ``eps``) where ``on``, else inside piece ``k``."""
    n = b.shape[0]
    p = np.searchsorted(b, q - eps, side="left")
    on = (p < n) & (b[np.minimum(p, n - 1)] <= q + eps)
    k = np.where(on, p, p - 1)
    return np.clip(k, 0, np.where(on, n - 1, max(n - 2, 0))), on


def _at(s: Linear, q: np.ndarray, eps: float) -> Any:
    """``s`` at the times ``q`` (inside ``[b_0, b_last]``): a breakpoint's value, or the line."""
    k, on = _locate(s.b, q, eps)
    if s.b.shape[0] == 1:
        return s.pt[..., k]
    j = np.minimum(k, s.b.shape[0] - 2)
    w = np.clip((q - s.b[j]) / (s.b[j + 1] - s.b[j]), 0.0, 1.0)
    return np.where(on, s.pt[..., k], _lerp(s.lo[..., j], s.hi[..., j], w))


def _refine(s: Linear, b: np.ndarray) -> Linear:
    """``s`` on the breakpoints ``b``, a superset of ``s.b`` (the same floats)."""
    if b.shape == s.b.shape:
        return s
    pt = _at(s, b, 0.0)
    # Each new piece lies inside the old piece that holds its midpoint.
    j = np.clip(np.searchsorted(s.b, 0.5 * (b[:-1] + b[1:])) - 1, 0, s.b.shape[0] - 2)
    left, span = s.b[j], s.b[j + 1] - s.b[j]
    lo = _lerp(s.lo[..., j], s.hi[..., j], (b[:-1] - left) / span)
    hi = _lerp(s.lo[..., j], s.hi[..., j], (b[1:] - left) / span)
    return Linear(b, pt, lo, hi, s.const)


def _merge(*args: Linear) -> list[Linear]:
    """The arguments on the union of their breakpoints."""
    b = args[0].b
    if any(a.b.shape != b.shape or not np.array_equal(a.b, b) for a in args[1:]):
        b = np.unique(np.concatenate([a.b for a in args]))
    return [_refine(a, b) for a in args]


def _pointwise(fn, *args: Linear) -> Linear:
    """``fn`` of the arguments at every breakpoint and piece end (exact for affine ``fn``)."""
    args = _merge(*args)
    return Linear(args[0].b, fn(*(a.pt for a in args)), fn(*(a.lo for a in args)),
                  fn(*(a.hi for a in args)), all(a.const for a in args))


def _crossings(b: np.ndarray, d_lo: Any, d_hi: Any, eps: float) -> np.ndarray:
    """Times inside pieces where a difference running linearly from ``d_lo`` to ``d_hi``
    changes sign, in any batch row (farther than ``eps`` from the piece's ends)."""
    d_lo, d_hi = np.broadcast_arrays(d_lo, d_hi)
    sign = ((d_lo < 0) & (d_hi > 0)) | ((d_lo > 0) & (d_hi < 0))
    sign &= np.isfinite(d_lo) & np.isfinite(d_hi)
    if not sign.any():
        return b[:0]
    start = np.broadcast_to(b[:-1], sign.shape)[sign]
    end = np.broadcast_to(b[1:], sign.shape)[sign]
    lo, hi = d_lo[sign], d_hi[sign]
    s = start + (end - start) * (lo / (lo - hi))
    return np.unique(s[(s > start + eps) & (s < end - eps)])


def _combine(op, a: Linear, b: Linear, eps: float) -> Linear:
    """``op`` (``np.minimum``/``np.maximum``) of two signals, their crossings added."""
    a, b = _merge(a, b)
    extra = _crossings(a.b, a.lo - b.lo, a.hi - b.hi, eps)
    if extra.size:
        grid = np.unique(np.concatenate([a.b, extra]))
        a, b = _refine(a, grid), _refine(b, grid)
    return Linear(a.b, op(a.pt, b.pt), op(a.lo, b.lo), op(a.hi, b.hi), a.const and b.const)


def _interleave(s: Linear) -> Any:
    """``pt_0, lo_0, hi_0, pt_1, ..., pt_last``: the signal's values in time order (a limit
    stands just inside its piece)."""
    n = s.b.shape[0]
    pt, lo, hi = np.broadcast_arrays(s.pt[..., :-1], s.lo, s.hi) if n > 1 else (s.pt[..., :0],) * 3
    body = np.stack([pt, lo, hi], axis=-1).reshape(pt.shape[:-1] + (3 * (n - 1),))
    last = np.broadcast_to(s.pt[..., -1:], body.shape[:-1] + (1,))
    return np.concatenate([body, last], axis=-1)


def _simplify(s: Linear, keep: np.ndarray) -> Linear:
    """Drop the breakpoints (not in ``keep``) inside a constant stretch, in every row."""
    if s.b.shape[0] < 3:
        return s
    pt = s.pt[..., 1:-1]
    flat = (s.hi[..., :-1] == pt) & (s.lo[..., 1:] == pt) & (s.lo[..., :-1] == pt) & (s.hi[..., 1:] == pt)
    flat = np.all(flat.reshape(-1, flat.shape[-1]), axis=0) & ~np.isin(s.b[1:-1], keep)
    if not flat.any():
        return s
    stay = np.concatenate([[True], ~flat, [True]])
    idx = np.flatnonzero(stay)
    # Piece k of the result runs from kept breakpoint idx[k] to idx[k+1]: its limits are the
    # left limit of the first old piece and the right limit of the last one.
    return Linear(s.b[idx], s.pt[..., idx], s.lo[..., idx[:-1]], s.hi[..., idx[1:] - 1], s.const)


# ---------------------------------------------------------------------------------------------
# Windows
# ---------------------------------------------------------------------------------------------


def _candidates(ctx: _Ctx, parts: list[np.ndarray]) -> np.ndarray:
    """The union of ``parts`` and the sample times inside ``[t_0, t_last]``, without the points
    within ``eps`` of a sample or of the point before them (``eps``: docs/semantics.md)."""
    c = np.unique(np.clip(np.concatenate([ctx.time, *parts]), ctx.t0, ctx.t1))
    if c.shape[0] < 2 or np.diff(c).min() > ctx.eps:
        return c
    t = ctx.time
    j = np.searchsorted(t, c)
    gap = np.minimum(np.abs(c - t[np.minimum(j, t.shape[0] - 1)]), np.abs(c - t[np.maximum(j - 1, 0)]))
    sample = gap == 0
    c, sample = c[sample | (gap > ctx.eps)], sample[sample | (gap > ctx.eps)]
    keep = np.concatenate([[True], (np.diff(c) > ctx.eps) | sample[1:]])
    return c[keep]


def _window(ctx: _Ctx, p: Linear, a: float, b: float, past: bool, op, fill: float) -> Linear:
    """``op`` of ``p`` over the window ``[t + a, t + b]`` (``[t - b, t - a]`` if ``past``)."""
    eps = ctx.eps
    shifts = (a, b) if past else (-a, -b)
    c = _candidates(ctx, [p.b + d for d in shifts if math.isfinite(d)])
    elements = _interleave(p)

    def ends(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if past:
            u, v = np.maximum(t - b, ctx.t0), t - a
            empty = v < ctx.t0 - eps
        else:
            u, v = t + a, np.minimum(t + b, ctx.t1)
            empty = u > ctx.t1 + eps
        return np.clip(u, ctx.t0, ctx.t1), np.clip(v, ctx.t0, ctx.t1), empty

    def inside(t: np.ndarray, tol: float) -> Any:
        """``op`` over the values and limits strictly inside the window of each ``t``."""
        u, v, empty = ends(t)
        ku, on_u = _locate(p.b, u, tol)
        kv, on_v = _locate(p.b, v, tol)
        first = np.where(on_u, 3 * ku, 3 * ku + 2)
        last = np.where(on_v, 3 * kv, 3 * kv + 1)
        last = np.where(empty, first - 1, last)
        return range_reduce(elements, first, last, op, fill)

    def line(end: np.ndarray, mid: np.ndarray, empty: np.ndarray) -> tuple[Any, Any]:
        """Limits of ``p(end(t))`` at the two ends of each piece; ``mid`` locates the piece of
        ``p`` the window end runs through (a breakpoint where it is clipped: constant)."""
        k, on = _locate(p.b, mid, 0.0)
        if p.b.shape[0] == 1:
            v = np.where(empty, fill, p.pt[..., k])
            return v, v
        j = np.minimum(k, p.b.shape[0] - 2)
        left, span = p.b[j], p.b[j + 1] - p.b[j]
        lo_j, hi_j, pt_k = p.lo[..., j], p.hi[..., j], p.pt[..., k]
        out = []
        for at in (end[:-1], end[1:]):
            w = np.clip((at - left) / span, 0.0, 1.0)
            out.append(np.where(empty, fill, np.where(on, pt_k, _lerp(lo_j, hi_j, w))))
        return out[0], out[1]

    mid = 0.5 * (c[:-1] + c[1:])
    u_c, v_c, empty_c = ends(c)
    u_m, v_m, empty_m = ends(mid)
    body_pt = np.where(empty_c, fill, inside(c, eps))
    body = np.where(empty_m, fill, inside(mid, 0.0))
    body_sig = Linear(c, body_pt, body, body)
    start_lo, start_hi = line(u_c, u_m, empty_m)
    end_lo, end_hi = line(v_c, v_m, empty_m)
    start = Linear(c, np.where(empty_c, fill, _at(p, u_c, eps)), start_lo, start_hi)
    end = Linear(c, np.where(empty_c, fill, _at(p, v_c, eps)), end_lo, end_hi)
    out = _combine(op, body_sig, _combine(op, start, end, eps), eps)
    return _simplify(out, ctx.time)


# ---------------------------------------------------------------------------------------------
# The rules
# ---------------------------------------------------------------------------------------------

LINEAR = Rules("dense-time linear backend")


@LINEAR.rule(S.Const)
def _const(ctx: _Ctx, node: S.Const) -> Linear:
    return ctx.const(float(node.value))


@LINEAR.rule(S.TrueF)
def _true(ctx: _Ctx, node: S.TrueF) -> Linear:
    return ctx.const(_INF)


@LINEAR.rule(S.FalseF)
def _false(ctx: _Ctx, node: S.FalseF) -> Linear:
    return ctx.const(-_INF)


@LINEAR.rule(S.Var)
def _var(ctx: _Ctx, node: S.Var) -> Linear:
    x = ctx.signals[node.name]
    return Linear(ctx.time, x, x[..., :-1], x[..., 1:])


@LINEAR.rule(S.Neg, S.Not)
def _neg(ctx: _Ctx, node: S.Node, x: Linear) -> Linear:
    return x.map(np.negative)


@LINEAR.rule(S.Abs)
def _abs(ctx: _Ctx, node: S.Abs, x: Linear) -> Linear:
    return _combine(np.maximum, x, x.map(np.negative), ctx.eps)


_ARITH = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}


@LINEAR.rule(S.BinOp)
def _binop(ctx: _Ctx, node: S.BinOp, left: Linear, right: Linear) -> Linear:
    # refuse_nonlinear has checked that a product has a constant factor, a quotient a
    # constant divisor: the map is affine on each piece.
    return _pointwise(_ARITH[node.op], left, right)


@LINEAR.rule(S.Func, S.Func2)
def _func(ctx: _Ctx, node: S.Func | S.Func2, *args: Linear) -> Linear:
    if node.name in ("min", "max"):
        return _combine(np.minimum if node.name == "min" else np.maximum, *args, ctx.eps)
    # A function of constants (refuse_nonlinear): constant, with the shared domain errors.
    return _pointwise(lambda *v: apply_numpy(node.name, *v), *args)


@LINEAR.rule(S.Compare)
def _compare(ctx: _Ctx, node: S.Compare, left: Linear, right: Linear) -> Linear:
    if node.op in ("<", "<="):
        return _with_zeros(_pointwise(np.subtract, right, left), ctx.eps)
    diff = _pointwise(np.subtract, left, right)
    if node.op in (">", ">="):
        return _with_zeros(diff, ctx.eps)
    minus = diff.map(np.negative)
    if node.op == "==":  # -|l - r|
        return _combine(np.minimum, diff, minus, ctx.eps)
    return _combine(np.maximum, diff, minus, ctx.eps)


def _with_zeros(s: Linear, eps: float) -> Linear:
    """``s`` with its zero crossings (where the verdict changes) as breakpoints."""
    zeros = _crossings(s.b, s.lo, s.hi, eps)
    return _refine(s, np.unique(np.concatenate([s.b, zeros]))) if zeros.size else s


@LINEAR.rule(S.And)
def _and(ctx: _Ctx, node: S.And, a: Linear, b: Linear) -> Linear:
    return _combine(np.minimum, a, b, ctx.eps)


@LINEAR.rule(S.Or)
def _or(ctx: _Ctx, node: S.Or, a: Linear, b: Linear) -> Linear:
    return _combine(np.maximum, a, b, ctx.eps)


@LINEAR.rule(S.Implies)
def _implies(ctx: _Ctx, node: S.Implies, a: Linear, b: Linear) -> Linear:
    return _combine(np.maximum, a.map(np.negative), b, ctx.eps)


@LINEAR.rule(S.Iff)
def _iff(ctx: _Ctx, node: S.Iff, a: Linear, b: Linear) -> Linear:
    forward = _combine(np.maximum, a.map(np.negative), b, ctx.eps)
    backward = _combine(np.maximum, a, b.map(np.negative), ctx.eps)
    return _combine(np.minimum, forward, backward, ctx.eps)


@LINEAR.rule(S.Derived, operands=False)
def _derived(ctx: _Ctx, node: S.Derived) -> Linear:
    return LINEAR.evaluate(node.expand(), ctx)


@LINEAR.rule(S.Always, S.Eventually, S.Historically, S.Once)
def _temporal(ctx: _Ctx, node: S.Formula, x: Linear) -> Linear:
    iv = node.interval
    past = isinstance(node, (S.Historically, S.Once))
    if isinstance(node, (S.Always, S.Historically)):
        return _window(ctx, x, iv.lo, iv.hi, past, np.minimum, _INF)
    return _window(ctx, x, iv.lo, iv.hi, past, np.maximum, -_INF)


@LINEAR.rule(S.Until, S.Since)
def _until(ctx: _Ctx, node: S.Until | S.Since, p: Linear, q: Linear) -> Linear:
    past = isinstance(node, S.Since)
    unbounded = _unbounded_until(ctx, p, q, past)
    a, b = node.interval.lo, node.interval.hi
    if a == 0 and math.isinf(b):
        return unbounded
    # p U[a,b] q = min(G[0,a] p, F[a,a](p U q), F[a,b] q); since: the past mirror.
    out = _window(ctx, q, a, b, past, np.maximum, -_INF)
    if a > 0:
        out = _combine(np.minimum, out, _window(ctx, unbounded, a, a, past, np.maximum, -_INF), ctx.eps)
        out = _combine(np.minimum, out, _window(ctx, p, 0.0, a, past, np.minimum, _INF), ctx.eps)
    else:
        out = _combine(np.minimum, out, unbounded, ctx.eps)
    return _simplify(out, ctx.time)


def _unbounded_until(ctx: _Ctx, p: Linear, q: Linear, past: bool) -> Linear:
    """``p U q`` (``p S q`` if ``past``) over the whole trace.

    With ``p`` and ``q`` linear on a piece (their crossing added), the until there is
    ``min(p(t), max(q(t), K))``, ``K`` the until's limit at the piece's far end: the clamp
    recursion of the sampled until, run over the interleaved values and limits, gives every
    ``K`` (at the far-end limit's slot) and the value at every breakpoint.
    """
    p, q = _merge(p, q)
    extra = _crossings(p.b, p.lo - q.lo, p.hi - q.hi, ctx.eps)
    if extra.size:
        grid = np.unique(np.concatenate([p.b, extra]))
        p, q = _refine(p, grid), _refine(q, grid)
    scan = (since_unbounded if past else until_unbounded)(_interleave(p), _interleave(q))
    none = np.full(scan.shape[:-1] + (1,), -_INF)
    if past:  # K: the limit at the piece's start; at a breakpoint, the limit from the left
        k, before = scan[..., 1::3], np.concatenate([none, scan[..., 2::3]], axis=-1)
    else:  # K: the limit at the piece's end; at a breakpoint, the limit from the right
        k, before = scan[..., 2::3], np.concatenate([scan[..., 1::3], none], axis=-1)
    carried = Linear(p.b, before, k, k)
    return _combine(np.minimum, p, _combine(np.maximum, q, carried, ctx.eps), ctx.eps)
