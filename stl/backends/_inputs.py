"""Input checks shared by every backend: the signals mapping, shapes, and the time base.

Each backend converts values its own way (``np.asarray``, ``torch.as_tensor``); everything else
about a call is checked here, once, with the same messages:

* :func:`used_signals` — ``signals`` is a mapping, and holds every signal the formula uses
  (else the package's one unknown-signal message, with did-you-mean);
* :func:`trace_shape` — the result shape ``[..., T]``: the broadcast batch shape of the signals
  the formula uses, or, for a formula that uses none (``G(true)``), of every signal given, or
  ``[T]`` from ``time``; lengths must agree and ``T >= 1``;
* :func:`check_time` — ``time`` (finite, strictly increasing, ``[T]``) or ``dt`` (finite, > 0).

Example:
    >>> trace_shape({"x": (2, 5), "y": (1, 5)}, {}, None)
    (2, 5)
    >>> trace_shape({}, {"x": np.zeros((2, 5))}, None)  # a signal-free formula, batched input
    (2, 5)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from stl import syntax as S
from stl._names import check_signals
from stl.errors import STLError, TraceError

__all__ = ["check_time", "trace_shape", "used_signals"]


def used_signals(formula: S.Formula, signals: Any) -> dict[str, Any]:
    """``{name: value}`` of the signals ``formula`` uses, in sorted name order.

    Raises:
        STLError: ``formula`` is not a Formula.
        TraceError: ``signals`` is not a mapping.
        UnknownNameError: a signal the formula uses is missing (first use, did-you-mean).
    """
    if not isinstance(formula, S.Formula):
        raise STLError(f"expected a Formula, got {type(formula).__name__}")
    if not isinstance(signals, Mapping):
        raise TraceError(f"signals must be a mapping of name -> values, got {type(signals).__name__}")
    used = formula.signals
    if any(name not in signals for name in used):
        check_signals(formula, [str(k) for k in signals])
    return {name: signals[name] for name in used}


def trace_shape(
    used: Mapping[str, tuple[int, ...]], given: Mapping[str, Any], time: Any
) -> tuple[int, ...]:
    """The result shape ``[..., T]`` of a call (see the module docstring for the rule).

    Args:
        used: shape of each signal the formula uses (already converted: ``ndim >= 1``).
        given: every signal passed (only read when ``used`` is empty).
        time: the time stamps passed, or ``None``.

    Raises:
        TraceError: a scalar signal, lengths that differ, batch shapes that do not broadcast,
            no samples, or nothing to tell the trace length from.
    """
    shapes = dict(used)
    if not shapes:  # a signal-free formula: the shape of whatever was passed
        shapes = {str(k): tuple(np.shape(v)) for k, v in given.items() if np.ndim(v) >= 1}
        if not shapes:
            if time is not None and np.ndim(time) == 1:
                shapes = {"time": tuple(np.shape(time))}
            else:
                raise TraceError("cannot tell the trace length: give time or at least one signal")
    for name, shape in shapes.items():
        if not shape:
            raise TraceError(f"signal {name!r} is a scalar; expected shape [..., T]")
    first = next(iter(shapes))
    n = shapes[first][-1]
    for name, shape in shapes.items():
        if shape[-1] != n:
            raise TraceError(f"signal {name!r} has {shape[-1]} samples but signal {first!r} has {n}")
    if n == 0:
        raise TraceError("the trace has no samples")
    try:
        batch = tuple(np.broadcast_shapes(*(s[:-1] for s in shapes.values())))
    except ValueError:
        listing = ", ".join(f"{k}: {list(s)}" for k, s in shapes.items())
        raise TraceError(f"signal batch shapes do not broadcast together ({listing})") from None
    return (*batch, int(n))


def check_time(time: Any, dt: float | None, n: int | None) -> tuple[np.ndarray | None, float | None]:
    """Validate the time base of a call: ``(time [T] float64, None)`` or ``(None, dt)``.

    With neither given the period is 1 (times are sample indices). A time tensor must already
    be on the host.

    Raises:
        TraceError: both given; a ``dt`` that is not a finite positive number; time stamps that
            are not a 1-D array of ``n`` finite, strictly increasing numbers.

    Example:
        >>> check_time(None, 0.5, 3)
        (None, 0.5)
        >>> check_time([0.0, 0.5, 2.0], None, 3)[0].tolist()
        [0.0, 0.5, 2.0]
    """
    if time is not None and dt is not None:
        raise TraceError("give time or dt, not both")
    if time is None:
        step = 1.0 if dt is None else dt
        try:
            step = float(step)
        except (TypeError, ValueError):
            raise TraceError(f"dt must be a positive number, got {dt!r}") from None
        if not (math.isfinite(step) and step > 0):
            raise TraceError(f"dt must be a positive number, got {dt!r}")
        if n is not None and n > 1 and not math.isfinite(step * (n - 1)):
            raise TraceError(
                f"dt = {step!r} over {n} samples puts the last time stamp beyond the largest "
                "float; rescale time"
            )
        return None, step
    try:
        t = np.asarray(time, dtype=np.float64)
    except (TypeError, ValueError):
        raise TraceError("time must be a sequence of numbers") from None
    if t.ndim != 1:
        raise TraceError(f"time must have shape [T], got {list(t.shape)}")
    if n is not None and len(t) != n:
        raise TraceError(f"time has {len(t)} stamps but the signals have {n} samples")
    bad = ~np.isfinite(t)
    if bad.any():
        raise TraceError(f"time stamps must be finite (first bad one at sample {int(np.flatnonzero(bad)[0])})")
    with np.errstate(over="ignore"):
        steps = np.diff(t)
        span = t[-1] - t[0] if len(t) else 0.0
    if not math.isfinite(span):
        raise TraceError(
            f"time stamps from {float(t[0])!r} to {float(t[-1])!r} span more than the largest "
            "float: window arithmetic would overflow; shift or rescale time"
        )
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise TraceError(
            f"time must be strictly increasing: time[{k + 1}] = {float(t[k + 1])!r} "
            f"after time[{k}] = {float(t[k])!r}"
        )
    return t, None
