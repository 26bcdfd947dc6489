"""Differentiable robustness of STL formulas on torch tensors (exact and smooth semantics).

Signals are tensors of shape ``[..., T]`` (leading dimensions are batch dimensions and broadcast
together); the robustness is a tensor of shape ``[..., T]`` on the signals' device and dtype,
differentiable with respect to the signals. The exact semantics gives the same values as the NumPy
backend (``docs/semantics.md``); the smooth semantics trade exactness for gradients that reach every
sample (``docs/torch-backend.md``):

============  =====================================================================  ===========
semantics     min / max                                                              sound
============  =====================================================================  ===========
``exact``     true min / max; gradient to the arg-extremum, split evenly on ties     yes (exact)
``smooth``    (default smooth) a (lower, upper) pair of log-sum-exp bounds; returns  yes
              the lower one, always ``<=`` the exact robustness
``lse``       log-sum-exp soft min / max, within ``log(n) / temperature``           no
``softmax``   softmax-weighted mean, between the min and the max                     no
============  =====================================================================  ===========

Windows are clipped to the trace and reduced in ``O(B * T * log(window))`` time and memory with a
doubling table (``stl.backends._torch_windows``); ``until`` and ``since`` never build ``T x T`` masks.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor

from stl import syntax as S
from stl._functions import UNDEFINED, domain_message
from stl._names import did_you_mean
from stl.backends import _torch_windows as W
from stl.backends import dense
from stl.backends._dispatch import Rules
from stl.backends._inputs import check_time, trace_shape, used_signals
from stl.errors import STLError, TraceError

__all__ = ["DEFAULT_TEMPERATURE", "FIRST", "RULES", "SEMANTICS", "robustness", "sliding_robustness"]

SEMANTICS = ("exact", "smooth", "lse", "softmax")
"""The semantics this backend knows; every one but ``exact`` is smooth."""

DEFAULT_TEMPERATURE = 10.0
"""Temperature of the smooth semantics when none is given (in 1 / robustness units)."""


def robustness(
    formula: S.Formula,
    signals: Mapping[str, Any],
    time: Any = None,
    *,
    dt: float | None = None,
    semantics: str = "exact",
    temperature: float | None = None,
    interpolation: str = "samples",
) -> Tensor:
    """Robustness signal of ``formula`` on tensor ``signals``.

    Args:
        formula: the formula (an :mod:`stl.syntax` tree).
        signals: signal name -> tensor of shape ``[..., T]``; leading dimensions broadcast together.
            Non-tensor values (arrays, numbers per sample) are converted to the tensors' dtype.
        time: strictly increasing time stamps of shape ``[T]`` (array or tensor; a tensor is moved
            to the CPU once). Give ``time`` or ``dt``; with neither, ``dt = 1``.
        dt: uniform sampling period.
        semantics: ``"exact"``, ``"smooth"`` (sound lower bound), ``"lse"`` or ``"softmax"``.
        temperature: sharpness of the smooth semantics (default :data:`DEFAULT_TEMPERATURE`);
            larger is closer to exact. Ignored by ``"exact"``.
        interpolation: ``"samples"`` or ``"previous"`` (signals held between samples, windows
            of continuous time: :mod:`stl.backends.dense`; every semantics, on the dense grids).

    Returns:
        robustness of shape ``[..., T]`` (the broadcast shape of the signals), on their device and
        with their floating dtype.

    Raises:
        UnknownNameError: the formula uses a signal that is not in ``signals``.
        TraceError: bad shapes, devices, time stamps or ``dt``.
        STLError: unknown ``semantics`` or a non-positive ``temperature``.

    Example:
        >>> import torch
        >>> from stl.syntax import Always, Compare, Const, Interval, Var
        >>> phi = Always(Compare("<=", Var("x"), Const(3.0)), Interval(0.0, 1.0))
        >>> x = torch.tensor([1.0, 2.0, 4.0], requires_grad=True)
        >>> rho = robustness(phi, {"x": x}, dt=1.0)
        >>> rho.tolist()
        [1.0, -1.0, -1.0]
        >>> rho[0].backward()
        >>> x.grad.tolist() == [0.0, -1.0, 0.0]  # all of it to the sample at the window's min
        True
        >>> bool((robustness(phi, {"x": x}, dt=1.0, semantics="smooth") <= rho).all())
        True
        >>> late = Always(Compare("<=", Var("x"), Const(3.0)), Interval(0.5, 1.0))
        >>> robustness(late, {"x": x}, [0.0, 2.0, 3.0]).tolist()  # no sample in [0.5, 1]
        [inf, -1.0, inf]
        >>> robustness(late, {"x": x}, [0.0, 2.0, 3.0], interpolation="previous").tolist()
        [2.0, -1.0, inf]
    """
    ctx = _context(formula, signals, time, dt, semantics, temperature)
    if _dense(interpolation):
        return _dense_robustness(formula, ctx)
    lo, _ = RULES.evaluate(formula, ctx, ctx.memo)
    return lo


def sliding_robustness(
    formula: S.Formula,
    signals: Mapping[str, Any],
    window: int,
    *,
    dt: float,
    semantics: str = "exact",
    temperature: float | None = None,
    interpolation: str = "samples",
) -> Tensor:
    """Robustness at time 0 of ``formula`` on every sub-trace of ``window`` samples.

    Entry ``t`` is the robustness at the first sample of ``xi[..., t : t + window]``, with every
    window of the formula clipped to that sub-trace. Summed over ``t`` it is the objective ``J`` of
    the adversarial training (Bortolussi et al., 2021).

    Args:
        formula: the formula.
        signals: signal name -> tensor of shape ``[..., T]`` with ``T >= window``.
        window: sub-trace length in samples (``h`` in the paper).
        dt: sampling period.
        semantics: as in :func:`robustness`.
        temperature: as in :func:`robustness`.
        interpolation: as in :func:`robustness`.

    Returns:
        tensor of shape ``[..., T - window + 1]``.

    Raises:
        TraceError: ``window`` is not in ``[1, T]``, or as :func:`robustness`.

    Example:
        >>> import torch
        >>> from stl.syntax import Compare, Const, Eventually, Interval, Var
        >>> phi = Eventually(Compare(">", Var("x"), Const(0.0)), Interval(0.0, 5.0))
        >>> x = torch.tensor([-1.0, 2.0, -3.0, -4.0])
        >>> sliding_robustness(phi, {"x": x}, 2, dt=1.0).tolist()
        [2.0, 2.0, -3.0]
    """
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)):
        raise TraceError(f"window must be an integer number of samples, got {window!r}")
    tensors = _as_tensors(used_signals(formula, signals), signals)
    if not tensors:  # no signal used: slide whatever was passed, for its shape
        tensors = {k: v for k, v in signals.items() if isinstance(v, Tensor) and v.dim() >= 1}
    if not tensors:
        raise TraceError("sliding_robustness needs at least one signal tensor of shape [..., T]")
    T = trace_shape({k: tuple(v.shape) for k, v in tensors.items()}, {}, None)[-1]
    if not 1 <= window <= T:
        raise TraceError(f"window must be between 1 and the trace length {T}, got {window}")
    unfolded = {name: x.unfold(-1, int(window), 1) for name, x in tensors.items()}
    ctx = _context(formula, unfolded, None, dt, semantics, temperature)
    if _dense(interpolation):
        return _dense_robustness(formula, ctx)[..., 0]
    return FIRST.evaluate(formula, ctx)[0][..., 0]


# ---------------------------------------------------------------------------------------------
# Input checking
# ---------------------------------------------------------------------------------------------


@dataclass
class _Context:
    shape: tuple[int, ...]
    like: Tensor  # a scalar of the result's dtype and device
    signals: dict[str, Tensor]
    time: np.ndarray | None
    dt: float
    semantics: str
    temperature: float
    windows: dict = field(default_factory=dict)
    memo: dict = field(default_factory=dict)  # node -> value under RULES, shared by FIRST

    @property
    def T(self) -> int:
        return self.shape[-1]

    def window(self, interval: S.Interval, past: bool) -> W.Window:
        key = (interval.lo, interval.hi, past)
        if key not in self.windows:
            if self.time is None:
                win = W.uniform_window(self.T, self.dt, interval.lo, interval.hi, past)
            else:
                win = W.time_window(self.time, interval.lo, interval.hi, past)
            self.windows[key] = win
        return self.windows[key]


def _as_tensors(used: Mapping[str, Any], signals: Mapping[str, Any]) -> dict[str, Tensor]:
    """The used signals as tensors of one floating dtype, on the device of the given tensors."""
    tensors = [v for v in used.values() if isinstance(v, Tensor)]
    if not tensors:
        tensors = [v for v in signals.values() if isinstance(v, Tensor)]
    devices = {t.device for t in tensors}
    if len(devices) > 1:
        raise TraceError(f"signals are on different devices: {sorted(map(str, devices))}")
    device = tensors[0].device if tensors else None
    dtype = _float_dtype(tensors)
    out = {}
    for name, value in used.items():
        try:
            out[name] = torch.as_tensor(value, device=device).to(dtype)
        except (TypeError, ValueError, RuntimeError) as err:
            raise TraceError(f"signal {name!r} is not numeric: {err}") from None
    return out


def _float_dtype(tensors: list[Tensor]) -> torch.dtype:
    dtype = None
    for t in tensors:
        dtype = t.dtype if dtype is None else torch.promote_types(dtype, t.dtype)
    if dtype is None or not dtype.is_floating_point:
        return torch.get_default_dtype()
    return dtype


def _context(formula, signals, time, dt, semantics, temperature) -> _Context:
    if semantics not in SEMANTICS:
        raise STLError(
            f"unknown semantics {semantics!r}{did_you_mean(str(semantics), SEMANTICS)}; "
            f"expected one of {', '.join(SEMANTICS)}"
        )
    if temperature is None:
        temperature = DEFAULT_TEMPERATURE
    try:
        temperature = float(temperature)
    except (TypeError, ValueError):
        raise STLError(f"temperature must be a positive number, got {temperature!r}") from None
    if not (temperature > 0 and math.isfinite(temperature)):
        raise STLError(f"temperature must be a positive finite number, got {temperature!r}")
    tensors = _as_tensors(used_signals(formula, signals), signals)
    shape = trace_shape({k: tuple(v.shape) for k, v in tensors.items()}, signals, time)
    if tensors:
        like = next(iter(tensors.values())).new_zeros(())
    else:  # no signal used (e.g. "true"): the dtype and device of whatever tensor was passed
        given = [v for v in signals.values() if isinstance(v, Tensor)]
        like = given[0].new_zeros(()) if given else torch.zeros(())
        if not like.dtype.is_floating_point:
            like = like.to(torch.get_default_dtype())
    if isinstance(time, Tensor):
        time = time.detach().cpu().numpy()  # time is host-side data: moved once, here
    t, step = check_time(time, dt, shape[-1])
    return _Context(shape, like, tensors, t, 1.0 if step is None else step, semantics, temperature)


# ---------------------------------------------------------------------------------------------
# Evaluation: every formula gives a (lower, upper) pair; both are the same tensor except under
# the sound "smooth" semantics, where lower <= exact <= upper.
# ---------------------------------------------------------------------------------------------

Pair = tuple[Tensor, Tensor]


RULES = Rules("torch backend")
"""Node class -> ``rule(ctx, node, *operand values)``: expressions give tensors, formulas
(lower, upper) pairs."""

_ARITH = {"+": torch.add, "-": torch.sub, "*": torch.mul, "/": torch.div}


@RULES.rule(S.Const)
def _const(ctx: _Context, node: S.Const) -> Tensor:
    return ctx.like.new_tensor(float(node.value))


@RULES.rule(S.Var)
def _var(ctx: _Context, node: S.Var) -> Tensor:
    return ctx.signals[node.name]


@RULES.rule(S.Neg)
def _minus(ctx: _Context, node: S.Neg, x: Tensor) -> Tensor:
    return -x


@RULES.rule(S.Abs)
def _abs(ctx: _Context, node: S.Abs, x: Tensor) -> Tensor:
    return x.abs()


@RULES.rule(S.BinOp)
def _binop(ctx: _Context, node: S.BinOp, left: Tensor, right: Tensor) -> Tensor:
    return _ARITH[node.op](left, right)


@RULES.rule(S.Compare)
def _compare(ctx: _Context, node: S.Compare, left: Tensor, right: Tensor) -> Pair:
    if node.op in ("<", "<="):
        r = right - left
    elif node.op in (">", ">="):
        r = left - right
    elif node.op == "==":
        r = -(left - right).abs()
    else:
        r = (left - right).abs()
    return _same(torch.broadcast_to(r, ctx.shape))


def _same(x: Tensor) -> Pair:
    return x, x


@RULES.rule(S.TrueF)
def _true(ctx: _Context, node: S.TrueF) -> Pair:
    return _same(ctx.like.new_full(ctx.shape, math.inf))


@RULES.rule(S.FalseF)
def _false(ctx: _Context, node: S.FalseF) -> Pair:
    return _same(ctx.like.new_full(ctx.shape, -math.inf))


@RULES.rule(S.Not)
def _not(ctx: _Context, node: S.Not, p: Pair) -> Pair:
    return _neg(p)


@RULES.rule(S.And)
def _and(ctx: _Context, node: S.And, p: Pair, q: Pair) -> Pair:
    return _binary(p, q, ctx, is_min=True)


@RULES.rule(S.Or)
def _or(ctx: _Context, node: S.Or, p: Pair, q: Pair) -> Pair:
    return _binary(p, q, ctx, is_min=False)


@RULES.rule(S.Implies)
def _implies(ctx: _Context, node: S.Implies, p: Pair, q: Pair) -> Pair:
    return _binary(_neg(p), q, ctx, is_min=False)


@RULES.rule(S.Iff)
def _iff(ctx: _Context, node: S.Iff, a: Pair, b: Pair) -> Pair:
    fwd = _binary(_neg(a), b, ctx, is_min=False)
    bwd = _binary(a, _neg(b), ctx, is_min=False)
    return _binary(fwd, bwd, ctx, is_min=True)


def _temporal(is_min: bool, past: bool):
    def rule(ctx: _Context, node, p: Pair) -> Pair:
        return _windowed(p, ctx.window(node.interval, past), ctx, is_min)

    return rule


RULES.rule(S.Always)(_temporal(is_min=True, past=False))
RULES.rule(S.Eventually)(_temporal(is_min=False, past=False))
RULES.rule(S.Historically)(_temporal(is_min=True, past=True))
RULES.rule(S.Once)(_temporal(is_min=False, past=True))


@RULES.rule(S.Until)
def _until_rule(ctx: _Context, node: S.Until, phi: Pair, psi: Pair) -> Pair:
    return _until(phi, psi, ctx.window(node.interval, False), ctx)


@RULES.rule(S.Since)
def _since_rule(ctx: _Context, node: S.Since, phi: Pair, psi: Pair) -> Pair:
    # since is until on the time-reversed trace
    def flip(p: Pair) -> Pair:
        return torch.flip(p[0], (-1,)), torch.flip(p[1], (-1,))

    win = ctx.window(node.interval, True)
    return flip(_until(flip(phi), flip(psi), win.flipped(), ctx))


_FUNCS = {
    "sqrt": torch.sqrt, "exp": torch.exp, "log": torch.log, "pow": torch.pow,
    "min": torch.minimum, "max": torch.maximum,
}


@RULES.rule(S.Func, S.Func2)
def _func(ctx: _Context, node: S.Func | S.Func2, *args: Tensor) -> Tensor:
    """A function of expressions; where it is undefined, the one message of ``stl._functions``.

    The check costs one device-to-host sync per ``sqrt``/``log``/``pow`` node.
    """
    name = node.name
    out = _FUNCS[name](*args)
    if name in UNDEFINED:
        bad = torch.isnan(out)
        for a in args:
            bad = bad & ~torch.isnan(a)
        if bool(bad.any()):
            k = int(torch.nonzero(bad.reshape(-1))[0])
            values = tuple(float(torch.broadcast_to(a, out.shape).reshape(-1)[k]) for a in args)
            i = k % out.shape[-1] if out.ndim else 0
            raise STLError(domain_message(name, values, f"at sample {i}"))
    return out


def _shift(x: Tensor, offset: int) -> Tensor:
    """``x`` one sample later (offset -1: ``prev``) or earlier (+1: ``next``); ``+inf`` past the trace."""
    pad = x.new_full((*x.shape[:-1], 1), math.inf)
    if offset < 0:
        return torch.cat([pad, x[..., :-1]], -1)
    return torch.cat([x[..., 1:], pad], -1)


def _step(offset: int):
    """``prev`` (offset -1) / ``next`` (+1) of both tensors of a pair."""

    def rule(ctx: _Context, node, p: Pair) -> Pair:
        lo, up = p
        return _same(_shift(lo, offset)) if lo is up else (_shift(lo, offset), _shift(up, offset))

    return rule


RULES.rule(S.Prev)(_step(-1))
RULES.rule(S.Next)(_step(1))


@RULES.rule(S.ValueStep)
def _value_step(ctx: _Context, node: S.ValueStep, x: Tensor) -> Tensor:
    """``prev`` / ``next`` of an expression's values (a constant is 0-d until here)."""
    return _shift(x if x.ndim else x.expand(ctx.shape[-1]), node.offset)


@RULES.rule(S.Derived, operands=False)
def _derived(ctx: _Context, node: S.Derived) -> Pair:
    # xor, rise, fall: their definition, evaluated with the same rules (and memo).
    return RULES.evaluate(node.expand(), ctx, ctx.memo)


def _neg(p: Pair) -> Pair:
    lo, up = p
    if lo is up:
        return _same(-lo)
    return -up, -lo


def _map_pair(p: Pair, fn_lo, fn_up=None) -> Pair:
    """Apply ``fn_lo`` to the lower and ``fn_up`` to the upper bound (computed once when shared)."""
    lo, up = p
    if lo is up and fn_up is None:
        return _same(fn_lo(lo))
    return fn_lo(lo), (fn_up or fn_lo)(up)


# Soft and exact primitives. ``sign`` = +1 for max, -1 for min (min x = -max(-x)).


def _smooth_max2(a: Tensor, b: Tensor, t: float, sign: float) -> Tensor:
    return sign * W.logaddexp(sign * t * a, sign * t * b) / t


def _softmean2(a: Tensor, b: Tensor, t: float, sign: float) -> Tensor:
    ea, eb = W.softmean_elem(a, sign * t * a), W.softmean_elem(b, sign * t * b)
    mean = W.softmean_combine(ea, eb)[1]
    exact = torch.maximum(a, b) if sign > 0 else torch.minimum(a, b)
    # Infinite operands decide the result exactly; the mean only covers finite operands.
    mixed = torch.isinf(a) | torch.isinf(b)
    return torch.where(mixed, exact, mean)


def _binary(p: Pair, q: Pair, ctx: _Context, *, is_min: bool) -> Pair:
    sem, t = ctx.semantics, ctx.temperature
    sign = -1.0 if is_min else 1.0
    if sem == "exact":
        op = torch.minimum if is_min else torch.maximum
        return _same(op(p[0], q[0]))
    if sem == "lse":
        return _same(_smooth_max2(p[0], q[0], t, sign))
    if sem == "softmax":
        return _same(_softmean2(p[0], q[0], t, sign))
    # Sound: soft-min <= min <= soft-min + log(2)/t; max - log(2)/t <= soft-max - log(2)/t... mirrored.
    corr = math.log(2.0) / t
    lo = _smooth_max2(p[0], q[0], t, sign)
    up = _smooth_max2(p[1], q[1], t, sign)
    if is_min:
        return lo, up + corr
    return lo - corr, up


def _windowed(p: Pair, win: W.Window, ctx: _Context, is_min: bool) -> Pair:
    sem, t = ctx.semantics, ctx.temperature
    sign = -1.0 if is_min else 1.0
    if sem == "exact":
        if is_min:
            return _map_pair(p, lambda x: W.exact_window_min(x, win))
        return _map_pair(p, lambda x: -W.exact_window_min(-x, win))

    def soft(x: Tensor) -> Tensor:
        return sign * W.window_lse(sign * t * x, win) / t

    if sem == "lse":
        return _map_pair(p, soft)
    if sem == "softmax":

        def mean(x: Tensor) -> Tensor:
            with torch.no_grad():  # exact value decides infinite and empty windows
                exact = -sign * W.exact_window_min(-sign * x, win)
            m = W.window_softmean(x, sign * t * x, win)
            return torch.where(torch.isinf(exact), exact, m)

        return _map_pair(p, mean)
    corr = torch.log(torch.clamp(win.counts(ctx.like), min=1.0)) / t
    lo, up = soft(p[0]), soft(p[1])
    if is_min:
        return lo, up + corr
    return lo - corr, up


def _until(phi: Pair, psi: Pair, win: W.Window, ctx: _Context) -> Pair:
    """``phi U psi`` over future windows ``win``: prefix-min of phi, then the until core."""
    sem, t = ctx.semantics, ctx.temperature
    prefix = win.shifted_prefix()  # samples [i, j0 - 1] before the window starts
    if sem == "exact":
        def exact(f: Tensor, g: Tensor) -> Tensor:
            core = W.exact_until_core(f, g, win)
            return torch.minimum(W.exact_window_min(f, prefix), core)

        if phi[0] is phi[1] and psi[0] is psi[1]:
            return _same(exact(phi[0], psi[0]))
        return exact(phi[0], psi[0]), exact(phi[1], psi[1])

    def core(f: Tensor, g: Tensor, shift: Tensor | float) -> Tensor:
        with torch.no_grad():
            exact_core = W.exact_until_core(f, g, win)
        smooth = W.smooth_until_core(f, g, win, t) + shift
        return torch.where(torch.isinf(exact_core), exact_core, smooth)

    def soft_prefix(f: Tensor) -> Tensor:
        return -W.window_lse(-t * f, prefix) / t

    if sem in ("lse", "softmax"):
        def smooth(f: Tensor, g: Tensor) -> Tensor:
            return _smooth_max2(soft_prefix(f), core(f, g, 0.0), t, -1.0)

        if phi[0] is phi[1] and psi[0] is psi[1]:
            return _same(smooth(phi[0], psi[0]))
        return smooth(phi[0], psi[0]), smooth(phi[1], psi[1])
    # Sound: the core is within W log(3) / t of exact (W = samples in the window), soft-min of
    # n samples within log(n) / t below the min.
    delta = win.counts(ctx.like) * (math.log(3.0) / t)
    n_pre = torch.clamp(prefix.counts(ctx.like), min=1.0)
    lo = _smooth_max2(soft_prefix(phi[0]), core(phi[0], psi[0], -delta), t, -1.0)
    up_pre = soft_prefix(phi[1]) + torch.log(n_pre) / t
    up = _smooth_max2(up_pre, core(phi[1], psi[1], delta), t, -1.0) + math.log(2.0) / t
    return lo, up


# ---------------------------------------------------------------------------------------------
# Dense time: the geometry of stl.backends.dense, the values and rules of this backend
# ---------------------------------------------------------------------------------------------


def _dense(interpolation: str) -> bool:
    if interpolation == "samples":
        return False
    if interpolation != "previous":
        raise STLError(
            f"interpolation must be 'samples' or 'previous' in the torch backend, got "
            f"{interpolation!r}"
        )
    return True


class _DenseOps:
    """:class:`stl.backends.dense.Ops` on (lower, upper) pairs: each grid gets its own context
    (shape, time stamps, windows) and the placeholder operands come in through the memo."""

    def __init__(self, ctx: _Context, time: np.ndarray) -> None:
        self.ctx = ctx
        self.time = time

    def leaf(self, node: S.Formula) -> Pair:
        return RULES.evaluate(node, self.ctx, self.ctx.memo)

    def take(self, p: Pair, idx: np.ndarray) -> Pair:
        index = torch.as_tensor(idx, dtype=torch.long).to(p[0].device)
        return _map_pair(p, lambda x: x.index_select(-1, index))

    def apply(self, op: S.Formula, time: np.ndarray | None, operands: dict[str, Pair]) -> Pair:
        n = next(iter(operands.values()))[0].shape[-1]
        memo = {dense.ATOM_P: operands["p"]}
        if "q" in operands:
            memo[dense.ATOM_Q] = operands["q"]
        grid = dataclasses.replace(
            self.ctx, shape=(*self.ctx.shape[:-1], n), time=time, dt=1.0, windows={}, memo=memo
        )
        return RULES.evaluate(op, grid, memo)


def _dense_robustness(formula: S.Formula, ctx: _Context) -> Tensor:
    time = ctx.time if ctx.time is not None else np.arange(ctx.T, dtype=np.float64) * ctx.dt
    _, (lo, _) = dense.evaluate(formula, time, _DenseOps(ctx, time))
    return lo


# Only sample 0 of the root is needed by sliding_robustness: the top temporal operators reduce one
# window (a plain reduction over the last dimension) instead of every window.


def _first_by_slicing(ctx: _Context, node: S.Node) -> Pair:
    lo, up = RULES.evaluate(node, ctx, ctx.memo)
    return (lo[..., :1], lo[..., :1]) if lo is up else (lo[..., :1], up[..., :1])


FIRST = Rules("torch backend (first sample)", fallback=_first_by_slicing)
"""The pair of a node at sample 0 only, shape ``[..., 1]``: the connectives at the top combine
their operands' first samples, the top temporal operators reduce one window, and any other node
is evaluated whole (with :data:`RULES`) and sliced."""

FIRST.rule(S.Not)(_not)
FIRST.rule(S.And)(_and)
FIRST.rule(S.Or)(_or)
FIRST.rule(S.Implies)(_implies)


@FIRST.rule(S.Always, S.Eventually, operands=False)
def _first_window(ctx: _Context, node: S._Unary) -> Pair:
    win = ctx.window(node.interval, False)
    lo, n = int(win.lo[0]), int(win.length[0])
    p = RULES.evaluate(node.arg, ctx, ctx.memo)
    is_min = isinstance(node, S.Always)
    return _reduce_first(tuple(t[..., lo : lo + n] for t in p), n, ctx, is_min)  # type: ignore[arg-type]


def _reduce_first(p: Pair, n: int, ctx: _Context, is_min: bool) -> Pair:
    sem, t = ctx.semantics, ctx.temperature
    sign = -1.0 if is_min else 1.0
    if n == 0:
        return _same(ctx.like.new_full((*ctx.shape[:-1], 1), -sign * math.inf))

    def exact(x: Tensor) -> Tensor:
        return x.amin(-1, keepdim=True) if is_min else x.amax(-1, keepdim=True)

    if sem == "exact":
        return _map_pair(p, exact)
    m = W.big(ctx.like.dtype)

    def soft(x: Tensor) -> Tensor:
        r = torch.logsumexp((sign * t * x).clamp(-m, m), -1, keepdim=True)
        return sign * W.restore_inf(r, m) / t

    if sem == "lse":
        return _map_pair(p, soft)
    if sem == "softmax":

        def mean(x: Tensor) -> Tensor:
            logits, vals = W.softmean_elem(x, sign * t * x)
            avg = (torch.softmax(logits, -1) * vals).sum(-1, keepdim=True)
            ex = exact(x.detach())
            return torch.where(torch.isinf(ex), ex, avg)

        return _map_pair(p, mean)
    corr = math.log(n) / t
    lo, up = soft(p[0]), soft(p[1])
    return (lo, up + corr) if is_min else (lo - corr, up)
