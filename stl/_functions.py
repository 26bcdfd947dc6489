"""The functions of expressions (``sqrt exp log pow min max``): values and domain errors.

One definition for every evaluator: a function application is *undefined* where its IEEE
result is NaN although no argument is (``sqrt`` or ``log`` of a negative number, ``pow`` of a
negative base to a non-integer exponent). Evaluators raise :class:`~stl.errors.STLError` there,
with :func:`domain_message`, instead of returning NaN. Other IEEE results stand: ``log(0)`` is
``-inf``, ``pow(0, -1)`` is ``inf``, ``exp(1000)`` is ``inf``, as ``x / 0`` is.

Example:
    >>> apply_scalar("pow", 2.0, 10.0), apply_scalar("log", 0.0)
    (1024.0, -inf)
    >>> apply_scalar("sqrt", -4.0)
    Traceback (most recent call last):
    ...
    stl.errors.STLError: sqrt(-4) is undefined: sqrt of a negative number
"""

from __future__ import annotations

import math

import numpy as np

from stl.errors import STLError

__all__ = ["UNDEFINED", "apply_numpy", "apply_scalar", "domain_message"]

_WHY = {
    "sqrt": "sqrt of a negative number",
    "log": "log of a negative number",
    "pow": "a negative base to a non-integer power",
}

UNDEFINED = frozenset(_WHY)
"""The functions that are undefined somewhere (the others are defined everywhere)."""

_NUMPY = {
    "sqrt": np.sqrt, "exp": np.exp, "log": np.log, "pow": np.power,
    "min": np.minimum, "max": np.maximum,
}


def domain_message(name: str, args: tuple[float, ...], where: str = "") -> str:
    """``"sqrt(-4) is undefined at sample 3: sqrt of a negative number"``."""
    shown = ", ".join(_fmt(a) for a in args)
    at = f" {where}" if where else ""
    return f"{name}({shown}) is undefined{at}: {_WHY.get(name, 'not a number')}"


def _fmt(value: float) -> str:
    return f"{value:.6g}"


def apply_scalar(name: str, *args: float) -> float:
    """``name(*args)`` on Python floats (constant folding), with the domain error."""
    with np.errstate(all="ignore"):
        value = float(_NUMPY[name](*(np.float64(a) for a in args)))
    if math.isnan(value) and not any(math.isnan(a) for a in args):
        raise STLError(domain_message(name, tuple(args)))
    return value


def apply_numpy(name: str, *args: np.ndarray, where=None) -> np.ndarray:
    """``name(*args)`` elementwise on arrays of shape ``[..., T]`` (broadcasting).

    ``where(index)`` describes the position of a flat index of the broadcast result for the
    message (e.g. ``"at sample 3"``).

    Raises:
        STLError: the first element where the function is undefined.
    """
    with np.errstate(all="ignore"):
        out = _NUMPY[name](*args)
    bad = np.isnan(out)
    if name in UNDEFINED and bad.any():
        for a in args:
            bad &= ~np.isnan(a)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            values = tuple(float(np.broadcast_to(a, out.shape).flat[k]) for a in args)
            raise STLError(domain_message(name, values, where(k, out.shape) if where else ""))
    return out
