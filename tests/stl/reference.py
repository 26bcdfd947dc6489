"""A deliberately naive robustness evaluator: the executable copy of ``docs/semantics.md``.

Plain Python floats and loops over samples and windows (O(T * w) per operator, worse for until):
nothing clever, so that it can be checked against the document line by line. Every backend is
tested against it. It imports nothing from ``stl.backends``; windows and the ``eps`` tolerance are
computed here afresh, from the definitions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

from stl import syntax as S

INF = math.inf


def tolerance(time: Sequence[float]) -> float:
    """``eps = 1e-9 * max(|time[0]|, |time[-1]|, time[-1] - time[0])``."""
    t0, t1 = float(time[0]), float(time[-1])
    return 1e-9 * max(abs(t0), abs(t1), t1 - t0)


def window(time: Sequence[float], i: int, interval: S.Interval, past: bool) -> list[int]:
    """The samples of the window of sample ``i``, in increasing order (possibly none)."""
    eps = tolerance(time)
    a, b = interval.lo, interval.hi
    t = time[i]
    out = []
    for j in range(len(time)):
        if past:
            ok = j <= i and (time[j] <= (t - a) + eps) and (math.isinf(b) or time[j] >= (t - b) - eps)
        else:
            ok = j >= i and (time[j] >= (t + a) - eps) and (math.isinf(b) or time[j] <= (t + b) + eps)
        if ok:
            out.append(j)
    return out


def _min(values) -> float:
    """min, ``+inf`` if empty, ``nan`` if any value is (as ``np.minimum``: docs/semantics.md)."""
    values = list(values)
    return math.nan if any(math.isnan(v) for v in values) else min(values, default=INF)


def _max(values) -> float:
    """max, ``-inf`` if empty, ``nan`` if any value is."""
    values = list(values)
    return math.nan if any(math.isnan(v) for v in values) else max(values, default=-INF)


def _min2(*values: float) -> float:
    return _min(values)


def _max2(*values: float) -> float:
    return _max(values)


def _expr(e: S.Expr, signals: Mapping[str, Sequence[float]], i: int, n: int) -> float:
    if isinstance(e, S.Const):
        return float(e.value)
    if isinstance(e, S.Var):
        return float(signals[e.name][i])
    if isinstance(e, S.Neg):
        return -_expr(e.arg, signals, i, n)
    if isinstance(e, S.Abs):
        return abs(_expr(e.arg, signals, i, n))
    if isinstance(e, S.BinOp):
        left, right = _expr(e.left, signals, i, n), _expr(e.right, signals, i, n)
        if e.op == "+":
            return left + right
        if e.op == "-":
            return left - right
        if e.op == "*":
            return left * right
        # IEEE division, as NumPy does it: x/0 is +-inf, 0/0 is nan.
        if right == 0:
            return math.nan if left == 0 or math.isnan(left) else math.copysign(INF, left) * (
                math.copysign(1.0, right)
            )
        return left / right
    if isinstance(e, S.ValueStep) and e.keyword == "prev":
        return INF if i == 0 else _expr(e.arg, signals, i - 1, n)
    if isinstance(e, S.ValueStep) and e.keyword == "next":
        return INF if i == n - 1 else _expr(e.arg, signals, i + 1, n)
    if isinstance(e, (S.Func, S.Func2)):
        args = [_expr(c, signals, i, n) for c in e.children()]
        return _function(e.name, args)
    raise TypeError(f"not an expression: {e!r}")


class DomainError(ValueError):
    """A function applied outside its domain (the backends raise STLError there)."""


def _function(name: str, args: list[float]) -> float:
    x = args[0]
    if name == "sqrt":
        if x < 0:
            raise DomainError(name)
        return math.sqrt(x)
    if name == "log":
        if x < 0:
            raise DomainError(name)
        return -INF if x == 0 else math.log(x)
    if name == "exp":
        return INF if x > 709.78 else math.exp(x)
    if name == "pow":
        k = args[1]
        if x < 0 and math.isfinite(k) and k != int(k):
            raise DomainError(name)
        if x == 0 and k < 0:  # IEEE: +inf, or -inf for -0 to an odd integer power
            odd = k == int(k) and int(k) % 2 == 1
            return math.copysign(INF, x) if odd else INF
        try:
            return math.pow(x, k)
        except OverflowError:
            return INF if x > 0 or k % 2 == 0 else -INF
    return _min(args) if name == "min" else _max(args)


def rho_at(
    phi: S.Formula,
    i: int,
    r: Callable[[S.Formula, int], float],
    signals: Mapping[str, Sequence[float]],
    time: Sequence[float],
) -> float:
    """Robustness of ``phi`` at sample ``i``, straight from the definitions.

    ``r(f, k)`` is the robustness of a subformula ``f`` at sample ``k``.
    """
    if isinstance(phi, S.TrueF):
        return INF
    if isinstance(phi, S.FalseF):
        return -INF
    if isinstance(phi, S.Compare):
        left, right = _expr(phi.left, signals, i, len(time)), _expr(phi.right, signals, i, len(time))
        if phi.op in ("<", "<="):
            return right - left
        if phi.op in (">", ">="):
            return left - right
        if phi.op == "==":
            return -abs(left - right)
        return abs(left - right)
    if isinstance(phi, S.Not):
        return -r(phi.arg, i)
    if isinstance(phi, S.And):
        return _min2(r(phi.left, i), r(phi.right, i))
    if isinstance(phi, S.Or):
        return _max2(r(phi.left, i), r(phi.right, i))
    if isinstance(phi, S.Implies):
        return _max2(-r(phi.left, i), r(phi.right, i))
    if isinstance(phi, S.Iff):
        a, b = r(phi.left, i), r(phi.right, i)
        return _min2(_max2(-a, b), _max2(a, -b))
    if isinstance(phi, S.Xor):
        a, b = r(phi.left, i), r(phi.right, i)
        return _max2(_min2(a, -b), _min2(-a, b))
    if isinstance(phi, S.Prev):
        return INF if i == 0 else r(phi.arg, i - 1)
    if isinstance(phi, S.Next):
        return INF if i == len(time) - 1 else r(phi.arg, i + 1)
    if isinstance(phi, S.Rise):
        now = r(phi.arg, i)
        return now if i == 0 else _min2(now, -r(phi.arg, i - 1))
    if isinstance(phi, S.Fall):
        now = -r(phi.arg, i)
        return now if i == 0 else _min2(now, r(phi.arg, i - 1))
    if isinstance(phi, S.Always):
        return _min(r(phi.arg, j) for j in window(time, i, phi.interval, past=False))
    if isinstance(phi, S.Eventually):
        return _max(r(phi.arg, j) for j in window(time, i, phi.interval, past=False))
    if isinstance(phi, S.Historically):
        return _min(r(phi.arg, j) for j in window(time, i, phi.interval, past=True))
    if isinstance(phi, S.Once):
        return _max(r(phi.arg, j) for j in window(time, i, phi.interval, past=True))
    if isinstance(phi, S.Until):
        return _max(
            _min2(r(phi.right, j), _min(r(phi.left, k) for k in range(i, j + 1)))
            for j in window(time, i, phi.interval, past=False)
        )
    if isinstance(phi, S.Since):
        return _max(
            _min2(r(phi.right, j), _min(r(phi.left, k) for k in range(j, i + 1)))
            for j in window(time, i, phi.interval, past=True)
        )
    raise TypeError(f"not a formula: {phi!r}")


def robustness(
    phi: S.Formula, signals: Mapping[str, Sequence[float]], time: Sequence[float]
) -> list[float]:
    """The robustness signal of ``phi``: one float per sample of the 1-D trace ``signals``/``time``.

    Subformulas are memoised per sample so that nested windows stay affordable on short traces;
    the memo changes nothing in the arithmetic.
    """
    time = [float(t) for t in time]
    signals = {k: [float(v) for v in vals] for k, vals in signals.items()}
    memo: dict[tuple[S.Formula, int], float] = {}

    def r(f: S.Formula, k: int) -> float:
        if (f, k) not in memo:
            memo[f, k] = rho_at(f, k, r, signals, time)
        return memo[f, k]

    return [r(phi, i) for i in range(len(time))]


def dense_robustness(
    phi: S.Formula, signals: Mapping[str, Sequence[float]], time: Sequence[float], step: float
) -> list[float]:
    """Dense time with signals held constant between samples, on a fine grid; at the samples.

    The signals are held (``x(t) = x[k]`` for ``t_k <= t < t_k+1``) and sampled on the grid
    ``time`` united with the multiples of ``step`` in ``[t_0, t_last]``; the sampled semantics on
    that grid is the dense one wherever the grid holds every breakpoint of every subformula and a
    point inside every piece between them. Error bound: exact (0) when every time stamp and every
    interval bound is a multiple of ``2 * step`` (breakpoints are then multiples of ``2 * step``,
    the pieces between them at least that long); otherwise a piece shorter than ``step`` can be
    missed, and no bound on the value holds.
    """
    time = [float(t) for t in time]
    t0, t1 = time[0], time[-1]
    grid = sorted(set(time) | {k * step for k in range(math.ceil(t0 / step), math.floor(t1 / step) + 1)})
    held = {}
    for name, vals in signals.items():
        vals = [float(v) for v in vals]
        k, out = 0, []
        for g in grid:
            while k + 1 < len(time) and time[k + 1] <= g:
                k += 1
            out.append(vals[k])
        held[name] = out
    rho = robustness(phi, held, grid)
    at = {g: r for g, r in zip(grid, rho)}
    return [at[t] for t in time]


def _grid(time: Sequence[float], step: float) -> list[float]:
    """The sample times united with the multiples of ``step`` in ``[t_0, t_last]``."""
    t0, t1 = time[0], time[-1]
    return sorted(set(time) | {k * step for k in range(math.ceil(t0 / step), math.floor(t1 / step) + 1)})


def _slope(e: S.Expr, slopes: Mapping[str, float]) -> float:
    """A Lipschitz constant (in time) of an affine/abs/min/max expression of linear signals."""
    if isinstance(e, S.Var):
        return slopes[e.name]
    if isinstance(e, S.Const):
        return 0.0
    if isinstance(e, (S.Neg, S.Abs)):
        return _slope(e.arg, slopes)
    if isinstance(e, S.Func2) and e.name in ("min", "max"):
        return max(_slope(e.left, slopes), _slope(e.right, slopes))
    if isinstance(e, S.BinOp) and e.op in "+-":
        return _slope(e.left, slopes) + _slope(e.right, slopes)
    if isinstance(e, S.BinOp) and e.op == "*" and not (e.left.signals and e.right.signals):
        const, other = (e.left, e.right) if not e.left.signals else (e.right, e.left)
        return abs(_expr(const, {}, 0, 1)) * _slope(other, slopes)
    if isinstance(e, S.BinOp) and e.op == "/" and not e.right.signals:
        return _slope(e.left, slopes) / abs(_expr(e.right, {}, 0, 1))
    raise TypeError(f"not piecewise linear: {e}")


def linear_robustness(
    phi: S.Formula, signals: Mapping[str, Sequence[float]], time: Sequence[float], step: float
) -> tuple[list[float], float]:
    """Dense time with signals interpolated linearly between samples, on a fine grid.

    The signals are interpolated linearly at the grid points (``time`` and the multiples of
    ``step`` in ``[t_0, t_last]``) and the sampled semantics is applied there; the result is
    read at the samples. Returns ``(values, bound)``.

    Error bound (``bound``): when every time stamp and every interval bound is a multiple of
    ``step``, every window of a grid point has grid points at its ends, and every time of a
    window is within ``step`` of a grid point of the window on the same side of any jump (jumps
    sit at multiples of ``step``: they are where windows leave the trace). Every finite piece of
    every robustness signal is ``L``-Lipschitz, ``L`` the largest Lipschitz constant of the
    predicates (their slopes between samples), so each temporal operator errs by at most
    ``L * step`` over what its arguments err: ``|value - exact| <= n * L * step``, ``n`` the
    number of temporal operators. Infinite values (empty windows, ``true``/``false``) are exact.
    """
    time = [float(t) for t in time]
    grid = _grid(time, step)
    slopes, lines = {}, {}
    for name, vals in signals.items():
        vals = [float(v) for v in vals]
        slopes[name] = max((abs(vals[k + 1] - vals[k]) / (time[k + 1] - time[k])
                            for k in range(len(time) - 1)), default=0.0)
        k, out = 0, []
        for g in grid:
            while k + 2 < len(time) and time[k + 1] <= g:
                k += 1
            if len(time) == 1 or g == time[k]:
                out.append(vals[k])
            elif g == time[k + 1]:
                out.append(vals[k + 1])
            else:
                w = (g - time[k]) / (time[k + 1] - time[k])
                out.append(vals[k] + (vals[k + 1] - vals[k]) * w)
        lines[name] = out
    rho = robustness(phi, lines, grid)
    at = dict(zip(grid, rho))
    predicates = [n for n in phi.walk() if isinstance(n, S.Compare)]
    lipschitz = max((_slope(n.left, slopes) + _slope(n.right, slopes) for n in predicates), default=0.0)
    temporal = sum(isinstance(n, (S.Always, S.Eventually, S.Historically, S.Once, S.Until, S.Since))
                   for n in phi.walk())
    return [at[t] for t in time], temporal * lipschitz * step
