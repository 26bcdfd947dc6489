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

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor

from stl import syntax as S
from stl._functions import UNDEFINED, domain_message
from stl.backends import _torch_windows as W
from stl.backends._windows import check_time
from stl.errors import STLError, TraceError

__all__ = ["DEFAULT_TEMPERATURE", "SEMANTICS", "robustness", "sliding_robustness"]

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
    """
    ctx = _context(formula, signals, time, dt, semantics, temperature)
    lo, _ = _eval(formula, ctx)
    return lo


def sliding_robustness(
    formula: S.Formula,
    signals: Mapping[str, Any],
    window: int,
    *,
    dt: float,
    semantics: str = "exact",
    temperature: float | None = None,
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
    tensors = _as_tensors(formula, signals)
    if not tensors:  # no signal used: slide whatever was passed, for its shape
        tensors = {k: v for k, v in signals.items() if isinstance(v, Tensor) and v.dim() >= 1}
    if not tensors:
        raise TraceError("sliding_robustness needs at least one signal tensor of shape [..., T]")
    T = _broadcast_shape(tensors)[-1]
    if not 1 <= window <= T:
        raise TraceError(f"window must be between 1 and the trace length {T}, got {window}")
    unfolded = {name: x.unfold(-1, int(window), 1) for name, x in tensors.items()}
    ctx = _context(formula, unfolded, None, dt, semantics, temperature)
    return _first(formula, ctx)[0][..., 0]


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


def _as_tensors(formula: S.Formula, signals: Mapping[str, Any]) -> dict[str, Tensor]:
    if not isinstance(signals, Mapping):
        raise TraceError(f"signals must be a mapping of name -> tensor, got {type(signals).__name__}")
    if any(name not in signals for name in formula.signals):
        # One message for the whole package: the first use, did-you-mean, the known names.
        from stl.spec import check_signals

        check_signals(formula, [str(k) for k in signals])
    used = {name: signals[name] for name in formula.signals}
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
            x = torch.as_tensor(value, device=device).to(dtype)
        except (TypeError, ValueError, RuntimeError) as err:
            raise TraceError(f"signal {name!r} is not numeric: {err}") from None
        if x.dim() == 0:
            raise TraceError(f"signal {name!r} must have shape [..., T], got a scalar")
        out[name] = x
    return out


def _float_dtype(tensors: list[Tensor]) -> torch.dtype:
    dtype = None
    for t in tensors:
        dtype = t.dtype if dtype is None else torch.promote_types(dtype, t.dtype)
    if dtype is None or not dtype.is_floating_point:
        return torch.get_default_dtype()
    return dtype


def _broadcast_shape(tensors: Mapping[str, Tensor]) -> tuple[int, ...]:
    if not tensors:
        return ()
    lengths = {name: t.shape[-1] for name, t in tensors.items()}
    first = next(iter(lengths))
    for name, n in lengths.items():
        if n != lengths[first]:
            raise TraceError(f"signal {name!r} has {n} samples but signal {first!r} has {lengths[first]}")
    if lengths[first] < 1:
        raise TraceError("the trace has no samples")
    try:
        batch = tuple(torch.broadcast_shapes(*(t.shape[:-1] for t in tensors.values())))
    except RuntimeError:
        shapes = ", ".join(f"{n}: {list(t.shape)}" for n, t in tensors.items())
        raise TraceError(f"signal batch shapes do not broadcast together ({shapes})") from None
    return (*batch, lengths[first])


def _check_time(time: Any, dt: float | None, T: int | None) -> tuple[np.ndarray | None, float]:
    if isinstance(time, Tensor):
        time = time.detach().cpu().numpy()  # time is host-side data: moved once, here
    t, step = check_time(time, dt, T)
    return (None, step) if t is None else (t, 1.0)


def _context(formula, signals, time, dt, semantics, temperature) -> _Context:
    if not isinstance(formula, S.Formula):
        raise STLError(f"expected a Formula, got {type(formula).__name__}")
    if semantics not in SEMANTICS:
        close = difflib.get_close_matches(str(semantics), SEMANTICS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise STLError(f"unknown semantics {semantics!r}: expected one of {', '.join(SEMANTICS)}{hint}")
    if temperature is None:
        temperature = DEFAULT_TEMPERATURE
    try:
        temperature = float(temperature)
    except (TypeError, ValueError):
        raise STLError(f"temperature must be a positive number, got {temperature!r}") from None
    if not (temperature > 0 and math.isfinite(temperature)):
        raise STLError(f"temperature must be a positive finite number, got {temperature!r}")
    tensors = _as_tensors(formula, signals)
    if tensors:
        shape = _broadcast_shape(tensors)
        like = next(iter(tensors.values())).new_zeros(())
    else:  # no signal used (e.g. "true"): the shape of whatever was passed, or of time
        others = [v for v in signals.values() if np.ndim(v) >= 1]
        if others:
            first = others[0]
            shape = tuple(first.shape) if isinstance(first, Tensor) else tuple(np.shape(first))
            like = first.new_zeros(()) if isinstance(first, Tensor) else torch.zeros(())
            if not like.dtype.is_floating_point:
                like = like.to(torch.get_default_dtype())
        elif time is not None and np.ndim(time) == 1 and len(time) > 0:
            shape, like = (len(time),), torch.zeros(())
        else:
            raise TraceError("cannot tell the trace length: give time or at least one signal")
        if shape[-1] < 1:
            raise TraceError("the trace has no samples")
    t, step = _check_time(time, dt, shape[-1])
    return _Context(shape, like, tensors, t, step, semantics, temperature)


# ---------------------------------------------------------------------------------------------
# Evaluation: every formula gives a (lower, upper) pair; both are the same tensor except under
# the sound "smooth" semantics, where lower <= exact <= upper.
# ---------------------------------------------------------------------------------------------

Pair = tuple[Tensor, Tensor]


def _expr(node: S.Expr, ctx: _Context) -> Tensor:
    if isinstance(node, S.Const):
        return ctx.like.new_tensor(float(node.value))
    if isinstance(node, S.Var):
        return ctx.signals[node.name]
    if isinstance(node, S.Neg):
        return -_expr(node.arg, ctx)
    if isinstance(node, S.Abs):
        return _expr(node.arg, ctx).abs()
    if isinstance(node, S.BinOp):
        left, right = _expr(node.left, ctx), _expr(node.right, ctx)
        if node.op == "+":
            return left + right
        if node.op == "-":
            return left - right
        if node.op == "*":
            return left * right
        return left / right
    if isinstance(node, (S.Func, S.Func2)):
        return _func(node.name, [_expr(c, ctx) for c in node.children()], ctx)
    raise STLError(f"the torch backend cannot evaluate expression {type(node).__name__}")


_FUNCS = {
    "sqrt": torch.sqrt, "exp": torch.exp, "log": torch.log, "pow": torch.pow,
    "min": torch.minimum, "max": torch.maximum,
}


def _func(name: str, args: list[Tensor], ctx: _Context) -> Tensor:
    """A function of expressions; where it is undefined, the one message of ``stl._functions``.

    The check costs one device-to-host sync per ``sqrt``/``log``/``pow`` node.
    """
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


def _step(p: Pair, offset: int) -> Pair:
    """``prev`` (offset -1) / ``next`` (+1) of both tensors of a pair; ``+inf`` past the trace."""

    def shift(x: Tensor) -> Tensor:
        pad = x.new_full((*x.shape[:-1], 1), math.inf)
        if offset < 0:
            return torch.cat([pad, x[..., :-1]], -1)
        return torch.cat([x[..., 1:], pad], -1)

    lo, up = p
    return _same(shift(lo)) if lo is up else (shift(lo), shift(up))


def _compare(node: S.Compare, ctx: _Context) -> Tensor:
    left, right = _expr(node.left, ctx), _expr(node.right, ctx)
    if node.op in ("<", "<="):
        r = right - left
    elif node.op in (">", ">="):
        r = left - right
    elif node.op == "==":
        r = -(left - right).abs()
    else:
        r = (left - right).abs()
    return torch.broadcast_to(r, ctx.shape)


def _same(x: Tensor) -> Pair:
    return x, x


def _eval(node: S.Formula, ctx: _Context) -> Pair:
    if isinstance(node, S.Compare):
        return _same(_compare(node, ctx))
    if isinstance(node, S.TrueF):
        return _same(ctx.like.new_full(ctx.shape, math.inf))
    if isinstance(node, S.FalseF):
        return _same(ctx.like.new_full(ctx.shape, -math.inf))
    if isinstance(node, S.Not):
        return _neg(_eval(node.arg, ctx))
    if isinstance(node, S.And):
        return _binary(_eval(node.left, ctx), _eval(node.right, ctx), ctx, is_min=True)
    if isinstance(node, S.Or):
        return _binary(_eval(node.left, ctx), _eval(node.right, ctx), ctx, is_min=False)
    if isinstance(node, S.Implies):
        return _binary(_neg(_eval(node.left, ctx)), _eval(node.right, ctx), ctx, is_min=False)
    if isinstance(node, S.Iff):
        a, b = _eval(node.left, ctx), _eval(node.right, ctx)
        fwd = _binary(_neg(a), b, ctx, is_min=False)
        bwd = _binary(a, _neg(b), ctx, is_min=False)
        return _binary(fwd, bwd, ctx, is_min=True)
    if isinstance(node, (S.Always, S.Eventually, S.Historically, S.Once)):
        past = isinstance(node, (S.Historically, S.Once))
        win = ctx.window(node.interval, past)
        is_min = isinstance(node, (S.Always, S.Historically))
        return _windowed(_eval(node.arg, ctx), win, ctx, is_min)
    if isinstance(node, (S.Prev, S.Next)):
        return _step(_eval(node.arg, ctx), -1 if isinstance(node, S.Prev) else 1)
    if isinstance(node, S.Derived):
        return _eval(node.expand(), ctx)
    if isinstance(node, (S.Until, S.Since)):
        past = isinstance(node, S.Since)
        win = ctx.window(node.interval, past)
        phi, psi = _eval(node.left, ctx), _eval(node.right, ctx)
        if past:  # since is until on the time-reversed trace
            flip = lambda p: tuple(torch.flip(t, (-1,)) for t in p)  # noqa: E731
            out = _until(flip(phi), flip(psi), win.flipped(), ctx)
            return flip(out)  # type: ignore[return-value]
        return _until(phi, psi, win, ctx)
    raise STLError(f"the torch backend cannot evaluate formula {type(node).__name__}")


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


# Only sample 0 of the root is needed by sliding_robustness: the top temporal operators reduce one
# window (a plain reduction over the last dimension) instead of every window.


def _first(node: S.Formula, ctx: _Context) -> Pair:
    """The pair of ``node`` at sample 0 only, shape ``[..., 1]``."""
    if isinstance(node, S.Not):
        return _neg(_first(node.arg, ctx))
    if isinstance(node, (S.And, S.Or)):
        is_min = isinstance(node, S.And)
        return _binary(_first(node.left, ctx), _first(node.right, ctx), ctx, is_min=is_min)
    if isinstance(node, S.Implies):
        return _binary(_neg(_first(node.left, ctx)), _first(node.right, ctx), ctx, is_min=False)
    if isinstance(node, (S.Always, S.Eventually)):
        win = ctx.window(node.interval, False)
        lo, n = int(win.lo[0]), int(win.length[0])
        is_min = isinstance(node, S.Always)
        p = _eval(node.arg, ctx)
        return _reduce_first(tuple(t[..., lo : lo + n] for t in p), n, ctx, is_min)  # type: ignore[arg-type]
    lo, up = _eval(node, ctx)
    return (lo[..., :1], lo[..., :1]) if lo is up else (lo[..., :1], up[..., :1])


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
