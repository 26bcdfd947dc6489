"""Adapters to the peer monitors used by the differential tests and the benchmark.

Two peers, both optional test-only dependencies (the ``test`` extra):

* **rtamt** (``rtamt.StlDiscreteTimeSpecification``, offline ``evaluate``): discrete time, one
  output per input sample, windows counted in samples;
* **stlrom** (Breach's robust online monitor, ``stlrom.STLDriver``): dense time, by default
  with piecewise-constant (``"PREVIOUS"``) interpolation so that values at the sample times are
  the sampled semantics; ``interpol="LINEAR"`` (stlrom's own default) for
  ``interpolation="linear"``.

Each adapter renders one of our formula trees in the peer's syntax (rewriting what the peer
spells differently, see ``docs/peers.md``), runs the peer offline on a whole trace and returns
the robustness at every sample as a ``[T]`` float64 array. A construct the peer cannot express
raises :class:`PeerUnsupported`, so tests can filter formulas instead of failing.

:func:`nonempty_mask` says which samples never read a sub-formula over an empty window: that
is where stlrom's end-of-trace convention (hold the last value) cannot matter.

Example:
    >>> from stl import syntax as S
    >>> phi = S.Until(S.Compare(">", S.Var("x"), S.Const(0.0)),
    ...               S.Compare(">", S.Var("y"), S.Const(0.0)), S.Interval(0.0, 2.0))
    >>> to_rtamt(phi, dt=1.0)
    '(x > 0) until[0,2] ((x > 0) and (y > 0))'
    >>> to_stlrom(phi, span=10.0)
    '((x[t] > 0)) until_[0,2] ((y[t] > 0))'
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from stl import syntax as S

__all__ = [
    "PeerUnsupported",
    "interior_mask",
    "nonempty_mask",
    "peer_missing",
    "peer_version",
    "rtamt_prepare",
    "rtamt_robustness",
    "stlrom_evaluate",
    "stlrom_prepare",
    "stlrom_robustness",
    "to_rtamt",
    "to_stlrom",
]


class PeerUnsupported(ValueError):
    """The peer has no (exactly equivalent) spelling for this formula or trace."""


def peer_missing(name: str) -> str | None:
    """Why peer ``name`` (``"rtamt"`` or ``"stlrom"``) cannot be used, or ``None`` if it can.

    Example:
        >>> peer_missing("no-such-peer") is not None
        True
    """
    try:
        importlib.import_module(name)
    except Exception as exc:  # ImportError, or a broken native extension
        return f"{name} is not importable ({type(exc).__name__}: {exc}); pip install -e '.[test]'"
    return None


def peer_version(name: str) -> str:
    """Installed version of a peer distribution, or ``"missing"``."""
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "missing"


def _num(value: float) -> str:
    """A plain decimal literal (neither peer reads exponents or ``inf``)."""
    if not math.isfinite(value):
        raise PeerUnsupported(f"constant {value} has no literal in the peers' syntax")
    return np.format_float_positional(float(value), trim="-")


# ---------------------------------------------------------------------------------------------
# rtamt
# ---------------------------------------------------------------------------------------------


def _rtamt_expr(e: S.Expr) -> str:
    if isinstance(e, S.Var):
        return e.name
    if isinstance(e, S.Const):
        return _num(e.value)
    if isinstance(e, S.Neg):
        # rtamt's unary minus only applies to literals.
        return f"(0 - {_rtamt_expr(e.arg)})"
    if isinstance(e, S.Abs):
        return f"abs({_rtamt_expr(e.arg)})"
    if isinstance(e, S.BinOp):
        return f"({_rtamt_expr(e.left)} {e.op} {_rtamt_expr(e.right)})"
    if isinstance(e, S.Func) and e.name in ("sqrt", "exp"):
        return f"{e.name}({_rtamt_expr(e.arg)})"
    if isinstance(e, S.ValueStep):
        # Parenthesised: rtamt reads "prev(x) <= 1" as "prev((x) <= 1)".
        return f"({e.keyword}({_rtamt_expr(e.arg)}))"
    if isinstance(e, S.Func2) and e.name == "pow":
        return f"pow({_rtamt_expr(e.left)}, {_rtamt_expr(e.right)})"
    raise PeerUnsupported(f"rtamt: no expression {type(e).__name__} {getattr(e, 'name', '')}")


def _samples(bound: float, dt: float) -> int:
    n = round(bound / dt)
    if abs(n * dt - bound) > 1e-9 * max(1.0, abs(bound)):
        raise PeerUnsupported(f"rtamt: bound {bound} is not a multiple of the period {dt}")
    return n


_RTAMT_CMP = {"<": "<", "<=": "<=", ">": ">", ">=": ">=", "==": "==", "!=": "!=="}
# The connectives, {0} and {1} the operands. rtamt's iff is -|a - b| and its xor |a - b| (not
# sign-correct robustness): both are spelt out.
_RTAMT_BOOL = {
    S.Not: "not({0})", S.And: "({0}) and ({1})", S.Or: "({0}) or ({1})",
    S.Implies: "({0}) implies ({1})", S.Iff: "(({0}) implies ({1})) and (({1}) implies ({0}))",
    S.Xor: "(({0}) and not({1})) or (not({0}) and ({1}))",
}


def to_rtamt(phi: S.Formula, *, dt: float = 1.0) -> str:
    """``phi`` in rtamt's discrete-time syntax, interval bounds converted to samples of ``dt``.

    Rewrites (exact on every sample, see ``docs/peers.md``): ``a <-> b`` becomes
    ``(a implies b) and (b implies a)`` (rtamt's ``iff`` is ``-|a - b|``), ``a xor b`` becomes
    ``(a and not b) or (not a and b)`` (rtamt's ``xor`` is ``|a - b|``); our inclusive
    ``l U[a,b] r`` becomes rtamt's ``l until[a,b] (l and r)`` (rtamt's until does not take ``l``
    at the instant ``r`` is met), likewise for since; ``[a, inf]`` windows with ``a > 0``, which
    rtamt cannot bound, become an ``[a, a]`` shift of the unbounded operator.

    Args:
        phi: the formula.
        dt: the sampling period the trace will have.

    Returns:
        the specification text (without an ``out =`` assignment).

    Raises:
        PeerUnsupported: ``true``/``false``, a bound that is not a multiple of ``dt``.

    Example:
        >>> to_rtamt(S.Always(S.Compare("<=", S.Var("x"), S.Const(3.0)), S.Interval(0.0, 1.0)), dt=0.5)
        'always[0,2](x <= 3)'
    """

    def iv(i: S.Interval) -> str:
        return f"[{_samples(i.lo, dt)},{_samples(i.hi, dt)}]"

    def unary(word: str, arg: str, i: S.Interval) -> str:
        if i.is_full:
            return f"{word}({arg})"
        if i.is_unbounded:
            a = _samples(i.lo, dt)
            return f"{word}[{a},{a}]({word}({arg}))"
        return f"{word}{iv(i)}({arg})"

    def go(f: S.Formula) -> str:
        if isinstance(f, S.Compare):
            return f"{_rtamt_expr(f.left)} {_RTAMT_CMP[f.op]} {_rtamt_expr(f.right)}"
        if type(f) in _RTAMT_BOOL:
            return _RTAMT_BOOL[type(f)].format(*map(go, f.children()))
        if isinstance(f, (S.Prev, S.Next, S.Rise, S.Fall)):
            return f"{type(f).__name__.lower()}({go(f.arg)})"
        if isinstance(f, S.Always):
            return unary("always", go(f.arg), f.interval)
        if isinstance(f, S.Eventually):
            return unary("eventually", go(f.arg), f.interval)
        if isinstance(f, S.Historically):
            return unary("historically", go(f.arg), f.interval)
        if isinstance(f, S.Once):
            return unary("once", go(f.arg), f.interval)
        if isinstance(f, (S.Until, S.Since)):
            future = isinstance(f, S.Until)
            word, box, shift = ("until", "always", "eventually") if future else (
                "since", "historically", "once")
            lt, rt = go(f.left), go(f.right)
            i = f.interval
            core = f"({lt}) {word}%s (({lt}) and ({rt}))"
            if i.is_full:
                return core % ""
            if i.is_unbounded:
                # l U[a,inf] r == G[0,a] l  &  F[a,a](l U r)   (and the past mirror)
                a = _samples(i.lo, dt)
                return f"({box}[0,{a}]({lt})) and ({shift}[{a},{a}]({core % ''}))"
            return core % iv(i)
        raise PeerUnsupported(f"rtamt: no formula {type(f).__name__}")

    return go(phi)


def _uniform_dt(time: np.ndarray) -> float:
    if len(time) < 2:
        return 1.0
    steps = np.diff(time)
    dt = float(steps.mean())
    if not np.allclose(steps, dt, rtol=1e-9, atol=0.0):
        raise PeerUnsupported("rtamt's discrete-time monitor needs uniformly sampled traces")
    return dt


def rtamt_prepare(
    phi: S.Formula, signals: Mapping[str, Any], time: Any = None, *, spec_text: str | None = None
) -> tuple[Any, dict[str, list[float]]]:
    """A parsed rtamt specification for ``phi`` and the trace in rtamt's input format.

    ``spec.evaluate(data)`` then returns ``[[time, robustness], ...]``, one pair per sample;
    :func:`rtamt_robustness` does that. The benchmark times the evaluation alone.

    Raises:
        PeerUnsupported: see :func:`rtamt_robustness`.
    """
    import rtamt

    n = len(next(iter(signals.values())))
    if n < 2:
        # rtamt 0.4.10's offline evaluate raises UnboundLocalError on a one-sample trace.
        raise PeerUnsupported("rtamt cannot evaluate a trace of fewer than 2 samples")
    time = np.arange(n, dtype=float) if time is None else np.asarray(time, dtype=float)
    text = spec_text if spec_text is not None else to_rtamt(phi, dt=_uniform_dt(time))
    spec = rtamt.StlDiscreteTimeSpecification()
    for name in phi.signals:
        spec.declare_var(name, "float")
    spec.declare_var("out", "float")
    spec.spec = f"out = {text}"
    spec.parse()
    # Fresh lists: rtamt pads the lists it is handed in place.
    data = {"time": time.tolist()}
    data.update({name: np.asarray(signals[name], dtype=float).tolist() for name in phi.signals})
    return spec, data


def rtamt_robustness(
    phi: S.Formula, signals: Mapping[str, Any], time: Any = None, *, spec_text: str | None = None
) -> np.ndarray:
    """Robustness of ``phi`` at every sample by rtamt's offline discrete-time monitor.

    rtamt ignores the time stamps (it only counts sampling-period violations): windows are
    counted in samples of ``dt = time[1] - time[0]``, so traces must be uniform.

    Args:
        phi: the formula.
        signals: name -> ``[T]`` values.
        time: ``[T]`` uniform time stamps (default ``0, 1, ...``).
        spec_text: use this rtamt text instead of :func:`to_rtamt` (for fixed tests).

    Returns:
        ``[T]`` float64 robustness.

    Raises:
        PeerUnsupported: see :func:`to_rtamt`; non-uniform ``time``; fewer than 2 samples.

    Example:
        >>> phi = S.Eventually(S.Compare(">", S.Var("x"), S.Const(0.0)), S.Interval(0.0, 1.0))
        >>> rtamt_robustness(phi, {"x": np.array([-1.0, 2.0, -3.0])}).tolist()
        [2.0, 2.0, -3.0]
    """
    spec, data = rtamt_prepare(phi, signals, time, spec_text=spec_text)
    return np.array([v for _, v in spec.evaluate(data)], dtype=float)


# ---------------------------------------------------------------------------------------------
# stlrom
# ---------------------------------------------------------------------------------------------


# stlrom's connectives ({0}, {1}: the operands); it has no xor, and iff is spelt out.
_STLROM_BOOL = {
    S.Not: "(not {0})", S.And: "({0} and {1})", S.Or: "({0} or {1})", S.Implies: "({0} => {1})",
    S.Iff: "(({0} => {1}) and ({1} => {0}))",
}


def _stlrom_expr(e: S.Expr) -> str:
    if isinstance(e, S.Var):
        return f"{e.name}[t]"
    if isinstance(e, S.Const):
        text = _num(e.value)
        return f"({text})" if e.value < 0 else text
    if isinstance(e, S.Neg):
        return f"(-({_stlrom_expr(e.arg)}))"
    if isinstance(e, S.Abs):
        return f"abs({_stlrom_expr(e.arg)})"
    if isinstance(e, S.BinOp) and e.op in "+-*":
        return f"({_stlrom_expr(e.left)} {e.op} {_stlrom_expr(e.right)})"
    raise PeerUnsupported(f"stlrom: no expression {e}")


def to_stlrom(phi: S.Formula, *, span: float) -> str:
    """``phi`` in stlrom's syntax (``alw_[a,b]``, ``ev_[a,b]``, ``until_[a,b]``, ``x[t]``).

    stlrom has ``<`` and ``>`` only (``<=``/``>=`` are read as the same, which is what
    robustness does anyway); ``==``/``!=`` become ``(l < r) and (l > r)`` / ``... or ...``
    (``-|l-r|`` / ``|l-r|``); ``<->`` is expanded; an unbounded ``[a, inf]`` becomes
    ``[a, a + span]``, equal on a trace of time span ``span``.

    Args:
        phi: the formula.
        span: ``time[-1] - time[0]`` of the trace it will run on.

    Returns:
        the formula text (to be assigned with ``phi := ...``).

    Raises:
        PeerUnsupported: past operators, ``true``/``false``, division.

    Example:
        >>> to_stlrom(S.Always(S.Compare(">=", S.Var("x"), S.Const(-3.0)), S.Interval(0.0, 2.0)), span=5.0)
        'alw_[0,2] ((x[t] > (-3)))'
    """

    def iv(i: S.Interval) -> str:
        hi = i.lo + span + 1.0 if i.is_unbounded else i.hi
        return f"[{_num(i.lo)},{_num(hi)}]"

    def go(f: S.Formula) -> str:
        if isinstance(f, S.Compare):
            lt, rt = _stlrom_expr(f.left), _stlrom_expr(f.right)
            if f.op in ("<", "<="):
                return f"({lt} < {rt})"
            if f.op in (">", ">="):
                return f"({lt} > {rt})"
            glue = "and" if f.op == "==" else "or"
            return f"(({lt} < {rt}) {glue} ({lt} > {rt}))"
        if type(f) in _STLROM_BOOL:
            return _STLROM_BOOL[type(f)].format(*map(go, f.children()))
        if isinstance(f, S.Always):
            return f"alw_{iv(f.interval)} ({go(f.arg)})"
        if isinstance(f, S.Eventually):
            return f"ev_{iv(f.interval)} ({go(f.arg)})"
        if isinstance(f, S.Until):
            return f"({go(f.left)}) until_{iv(f.interval)} ({go(f.right)})"
        raise PeerUnsupported(f"stlrom: no formula {type(f).__name__}")

    text = go(phi)
    return text[1:-1] if text.startswith("(") and text.endswith(")") and _balanced(text[1:-1]) else text


def _balanced(text: str) -> bool:
    depth = 0
    for ch in text:
        depth += {"(": 1, ")": -1}.get(ch, 0)
        if depth < 0:
            return False
    return depth == 0


_INTERPOLS = ("PREVIOUS", "LINEAR")


def _stlrom_monitor(
    phi: S.Formula, signals: Mapping[str, Any], time: np.ndarray, text: str, interpol: str
):
    import stlrom

    if interpol not in _INTERPOLS:
        raise ValueError(f"interpol must be one of {_INTERPOLS}, got {interpol!r}")
    names = phi.signals or ("x",)
    driver = stlrom.STLDriver()
    if not driver.parse_string(f"signal {', '.join(names)}\nphi := {text}\n"):
        raise PeerUnsupported(f"stlrom could not parse {text!r}")
    # PREVIOUS: piecewise-constant interpolation, so that the value at a sample time is the
    # sample and a window [t+a, t+b] on the sample grid covers exactly the samples in it.
    # The monitor keeps the driver's setting (stlrom applies it when it evaluates).
    driver.set_interpol(interpol)
    n = len(time)
    if phi.signals:
        columns = [np.broadcast_to(np.asarray(signals[k], dtype=float), (n,)) for k in names]
    else:
        columns = [np.zeros(n)]
    # stlrom takes samples one at a time: [t, x1, x2, ...] in declaration order.
    for row in np.column_stack([time, *columns]).tolist():
        driver.add_sample(row)
    return driver.get_monitor("phi")


def _check_stlrom_until(phi: S.Formula, span: float, under_temporal: bool = False) -> None:
    """Refuse the until shapes that crash stlrom 0.3.0 (a segmentation fault, not an error).

    stlrom compares an until's bound with the *absolute* end time of its operands and runs its
    bounded-until kernel on operands shorter than the bound, which crashes. Operands are shorter
    than the trace when the until is under another temporal operator, when an operand has a
    temporal operator of its own, and in a point evaluation ``eval_rob(t)`` near the end; a lower
    bound ``a >= span`` crashes too. A whole-trace evaluation of an until of temporal-free
    operands, at top level or under boolean operators, with ``a < span``, is safe.
    """
    temporal = (S.Always, S.Eventually, S.Until)
    if isinstance(phi, S.Until):
        if under_temporal:
            raise PeerUnsupported("stlrom: an until under a temporal operator crashes stlrom 0.3.0")
        if any(isinstance(n, temporal) for side in (phi.left, phi.right) for n in side.walk()):
            raise PeerUnsupported("stlrom: an until of temporal operands crashes stlrom 0.3.0")
        if phi.interval.lo >= span:
            raise PeerUnsupported("stlrom: until with lower bound >= trace span crashes stlrom 0.3.0")
    for child in phi.children():
        if isinstance(child, S.Formula):
            _check_stlrom_until(child, span, under_temporal or isinstance(phi, temporal))


def stlrom_prepare(
    phi: S.Formula, signals: Mapping[str, Any], time: Any = None, *, interpol: str = "PREVIOUS"
):
    """An stlrom monitor for ``phi`` loaded with the trace (time shifted to start at 0).

    ``interpol``: stlrom's interpolation, ``"PREVIOUS"`` or ``"LINEAR"``.

    Returns:
        ``(monitor, time)``: pass both to :func:`stlrom_evaluate`.

    Raises:
        PeerUnsupported: see :func:`to_stlrom`, and the until shapes that crash stlrom.
    """
    n = len(next(iter(signals.values())))
    time = np.arange(n, dtype=float) if time is None else np.asarray(time, dtype=float)
    time = time - time[0]
    span = float(time[-1])
    if n < 2 and any(isinstance(node, S.Until) for node in phi.walk()):
        raise PeerUnsupported("stlrom: point evaluation of an until can crash stlrom 0.3.0")
    _check_stlrom_until(phi, span)
    return _stlrom_monitor(phi, signals, time, to_stlrom(phi, span=span), interpol), time


def stlrom_evaluate(monitor: Any, time: np.ndarray, *, method: str = "signal") -> np.ndarray:
    """Robustness at every sample time from a monitor made by :func:`stlrom_prepare`.

    See :func:`stlrom_robustness` for ``method``.
    """
    if method not in ("signal", "pointwise"):
        raise ValueError(f"method must be 'signal' or 'pointwise', got {method!r}")
    has_until = "until" in str(monitor)
    if has_until and method == "pointwise":
        raise PeerUnsupported("stlrom: point evaluation of an until can crash stlrom 0.3.0")
    if method == "pointwise":
        return np.array([monitor.eval_rob(t) for t in time.tolist()])
    n, span = len(time), float(time[-1])
    out = np.empty(n)
    out[-1] = np.nan if has_until else monitor.eval_rob(span)
    if n > 1:
        monitor.eval_rob(0.0, span)
        pieces = monitor.get_signal().get_samples_list()
        starts = np.array([p.time for p in pieces])
        values = np.array([p.value for p in pieces])
        slopes = np.array([p.derivative for p in pieces])
        # Right-continuous pieces: the value at t is that of the last piece starting at or
        # before t (a hair of tolerance for the i*dt round-off of the piece times), on its
        # line (slope 0 with PREVIOUS).
        idx = np.searchsorted(starts, time[:-1] + 1e-9 * max(1.0, span), side="right") - 1
        idx = np.clip(idx, 0, len(values) - 1)
        out[:-1] = values[idx] + slopes[idx] * (time[:-1] - starts[idx])
    return out


def stlrom_robustness(
    phi: S.Formula,
    signals: Mapping[str, Any],
    time: Any = None,
    *,
    method: str = "signal",
    interpol: str = "PREVIOUS",
) -> np.ndarray:
    """Robustness of ``phi`` at every sample time by stlrom (offline; PREVIOUS interpolation
    unless ``interpol="LINEAR"``).

    ``method="signal"`` evaluates once over the whole horizon (``eval_rob(t0, tN)``) and reads
    stlrom's piecewise-constant robustness signal at each sample time; the signal has no piece
    at ``tN`` itself, so the last sample is a point evaluation ``eval_rob(tN)`` (NaN for a formula
    with until, whose point evaluation can crash stlrom). ``method="pointwise"`` calls
    ``eval_rob(t)`` at each sample (quadratic; no until). Both give stlrom's plain robustness
    ``rob``, not the online bounds ``[lower_rob, upper_rob]``. Time is shifted to start at 0
    (robustness is shift-invariant; stlrom's until needs it, see ``_check_stlrom_until``).

    Args:
        phi: the formula (future fragment).
        signals: name -> ``[T]`` values.
        time: ``[T]`` time stamps (default ``0, 1, ...``).
        method: ``"signal"`` or ``"pointwise"``.
        interpol: stlrom's interpolation, ``"PREVIOUS"`` (piecewise constant) or ``"LINEAR"``.

    Returns:
        ``[T]`` float64 robustness.

    Raises:
        PeerUnsupported: see :func:`to_stlrom`, and the until shapes that crash stlrom.

    Example:
        >>> phi = S.Always(S.Compare(">", S.Var("x"), S.Const(0.0)), S.Interval(0.0, 1.0))
        >>> stlrom_robustness(phi, {"x": np.array([3.0, 1.0, 4.0])}).tolist()
        [1.0, 1.0, 4.0]
    """
    if method == "pointwise" and any(isinstance(node, S.Until) for node in phi.walk()):
        raise PeerUnsupported("stlrom: point evaluation of an until can crash stlrom 0.3.0")
    monitor, time = stlrom_prepare(phi, signals, time, interpol=interpol)
    return stlrom_evaluate(monitor, time, method=method)


# ---------------------------------------------------------------------------------------------
# Where no window is empty
# ---------------------------------------------------------------------------------------------


def nonempty_mask(phi: S.Formula, time: Any) -> np.ndarray:
    """``[T]`` bool: samples whose robustness never reads a sub-formula over an empty window.

    Windows may be clipped by the trace end, but each one consulted (at every level of nesting)
    keeps at least one sample. Our semantics gives ``+-inf`` for an empty window, stlrom holds the
    last value it has, so these are the samples where the two can be compared. Past windows
    count too (for rtamt, which has past operators).

    Args:
        phi: the formula.
        time: ``[T]`` strictly increasing time stamps.

    Returns:
        ``[T]`` bool mask.

    Example:
        >>> p = S.Compare(">", S.Var("x"), S.Const(0.0))
        >>> nonempty_mask(S.Always(S.Eventually(p, S.Interval(1.0, 1.0)), S.Interval(0.0, 1.0)),
        ...               np.arange(5.0)).tolist()
        [True, True, True, False, False]
    """
    time = np.asarray(time, dtype=float)
    n = len(time)
    eps = 1e-9 * max(1.0, float(abs(time[-1] - time[0])))

    def window(i: int, iv: S.Interval, future: bool) -> range:
        if future:
            lo = np.searchsorted(time, time[i] + iv.lo - eps, side="left")
            hi = np.searchsorted(time, time[i] + iv.hi + eps, side="right")
        else:
            lo = np.searchsorted(time, time[i] - iv.hi - eps, side="left")
            hi = np.searchsorted(time, time[i] - iv.lo + eps, side="right")
        return range(int(lo), int(hi))

    def go(f: S.Formula) -> np.ndarray:
        if isinstance(f, (S.Always, S.Eventually, S.Historically, S.Once)):
            arg = go(f.arg)
            future = isinstance(f, (S.Always, S.Eventually))
            ws = [window(i, f.interval, future) for i in range(n)]
            return np.array([len(w) > 0 and bool(arg[w.start:w.stop].all()) for w in ws])
        if isinstance(f, (S.Until, S.Since)):
            left, right = go(f.left), go(f.right)
            future = isinstance(f, S.Until)
            out = np.zeros(n, dtype=bool)
            for i in range(n):
                w = window(i, f.interval, future)
                if len(w) == 0:
                    continue
                span = left[i : w.stop] if future else left[w.start : i + 1]
                out[i] = bool(right[w.start : w.stop].all() and span.all())
            return out
        out = np.ones(n, dtype=bool)
        for child in f.children():
            if isinstance(child, S.Formula):
                out &= go(child)
        return out

    return go(phi)


def _offsets(phi: S.Formula) -> tuple[float, float]:
    """``(lo, hi)``: the robustness of ``phi`` at time ``t`` reads samples in ``[t+lo, t+hi]``."""
    if isinstance(phi, (S.Always, S.Eventually)):
        lo, hi = _offsets(phi.arg)
        return min(0.0, phi.interval.lo + lo), phi.interval.hi + hi
    if isinstance(phi, (S.Historically, S.Once)):
        lo, hi = _offsets(phi.arg)
        return -phi.interval.hi + lo, max(0.0, -phi.interval.lo + hi)
    if isinstance(phi, (S.Until, S.Since)):
        (llo, lhi), (rlo, rhi) = _offsets(phi.left), _offsets(phi.right)
        a, b = phi.interval.lo, phi.interval.hi
        if isinstance(phi, S.Until):
            return min(llo, a + rlo), b + max(lhi, rhi)
        return -b + min(llo, rlo), max(lhi, -a + rhi)
    offsets = [_offsets(c) for c in phi.children() if isinstance(c, S.Formula)]
    return min((o[0] for o in offsets), default=0.0), max((o[1] for o in offsets), default=0.0)


def interior_mask(phi: S.Formula, time: Any, *, open_end: bool = False) -> np.ndarray:
    """``[T]`` bool: samples at which every window of every sub-formula lies inside the trace.

    No window is clipped there, so no monitor's end-of-trace convention can matter. A formula
    with an unbounded future (past) operator has no interior sample.

    Args:
        phi: the formula.
        time: ``[T]`` strictly increasing time stamps.
        open_end: also exclude windows that reach the last sample: for stlrom, whose
            piecewise-constant signals live on ``[t0, tN)``, so that the last sample is a point of
            zero duration that a window ``[t+a, tN]`` does not see.

    Returns:
        ``[T]`` bool mask.

    Example:
        >>> p = S.Compare(">", S.Var("x"), S.Const(0.0))
        >>> phi = S.Eventually(S.Historically(p, S.Interval(0.0, 1.0)), S.Interval(1.0, 2.0))
        >>> interior_mask(phi, np.arange(6.0)).tolist()
        [True, True, True, True, False, False]
        >>> interior_mask(phi, np.arange(6.0), open_end=True).tolist()
        [True, True, True, False, False, False]
        >>> interior_mask(S.Once(p, S.Interval(1.0, 2.0)), np.arange(4.0)).tolist()
        [False, False, True, True]
    """
    time = np.asarray(time, dtype=float)
    lo, hi = _offsets(phi)
    eps = 1e-9 * max(1.0, float(abs(time[-1] - time[0])))
    start_ok = time + lo >= time[0] - eps
    if open_end and hi > 0:
        return start_ok & (time + hi < time[-1] - eps)
    return start_ok & (time + hi <= time[-1] + eps)
