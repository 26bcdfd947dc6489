"""Hypothesis strategies for random formulas and traces, shared by the STL test modules."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from stl import syntax as S

SIGNALS = ("x", "y", "z")

# Interval bounds in time units; with dt = 0.5 (or random time stamps of similar spacing) these
# give windows from 0 to ~8 samples, which exercises clipping at the trace end.
_bound = st.sampled_from([0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0])


@st.composite
def intervals(draw, allow_unbounded: bool = True) -> S.Interval:
    lo = draw(_bound)
    hi = lo + draw(_bound)
    if allow_unbounded and draw(st.integers(0, 9)) == 0:
        hi = math.inf
    return S.Interval(lo, hi)


def _const() -> st.SearchStrategy[S.Const]:
    return st.builds(S.Const, st.sampled_from([0.0, 0.5, 1.0, -1.0, 2.0, 0.25, -3.5]))


def expressions(
    max_leaves: int = 4, *, functions: bool = False, steps: bool = False, linear: bool = False
) -> st.SearchStrategy[S.Expr]:
    """Random expressions; ``functions`` adds ``sqrt exp log pow min max``, applied only where
    they are defined (``sqrt(abs(e))``, ``log(abs(e) + 1)``, integer powers...), so that
    evaluation never hits a domain error; ``steps`` adds ``prev(e)`` and ``next(e)`` (``+inf``
    past the trace, so ``inf - inf`` can make NaN there); ``linear`` keeps the expressions
    piecewise linear in the signals (products by constants only, plus ``min`` and ``max``)."""
    leaves = st.one_of(st.builds(S.Var, st.sampled_from(SIGNALS)), _const())

    def extend(inner):
        options = [
            st.builds(S.BinOp, st.sampled_from(["+", "-"] if linear else ["+", "-", "*"]), inner, inner),
            st.builds(S.Neg, inner),
            st.builds(S.Abs, inner),
        ]
        if linear:
            options += [
                st.builds(lambda e, c: S.BinOp("*", c, e), inner, _const()),
                st.builds(S.Func2, st.sampled_from(["min", "max"]), inner, inner),
            ]
        if functions:
            options += [
                st.builds(lambda e: S.Func("sqrt", S.Abs(e)), inner),
                st.builds(lambda e: S.Func("log", S.BinOp("+", S.Abs(e), S.Const(1.0))), inner),
                st.builds(lambda e: S.Func("exp", S.BinOp("*", e, S.Const(0.25))), inner),
                st.builds(S.Func2, st.just("pow"), inner, st.builds(S.Const, st.sampled_from([0.0, 1.0, 2.0, 3.0]))),
                st.builds(lambda e, k: S.Func2("pow", S.Abs(e), S.Const(k)), inner, st.sampled_from([0.5, 1.5])),
                st.builds(S.Func2, st.sampled_from(["min", "max"]), inner, inner),
            ]
        if steps:
            options.append(st.builds(S.ValueStep, st.sampled_from(["prev", "next"]), inner))
        return st.one_of(options)

    return st.recursive(leaves, extend, max_leaves=max_leaves)


def any_expressions(max_leaves: int = 4) -> st.SearchStrategy[S.Expr]:
    """Every expression form, functions with any arguments (for printing and parsing)."""
    leaves = st.one_of(st.builds(S.Var, st.sampled_from(SIGNALS)), _const())
    return st.recursive(
        leaves,
        lambda inner: st.one_of(
            st.builds(S.BinOp, st.sampled_from(["+", "-", "*", "/"]), inner, inner),
            st.builds(S.Neg, inner),
            st.builds(S.Abs, inner),
            st.builds(S.Func, st.sampled_from(["sqrt", "exp", "log"]), inner),
            st.builds(S.Func2, st.sampled_from(["pow", "min", "max"]), inner, inner),
        ),
        max_leaves=max_leaves,
    )


def predicates(
    functions: bool = False, steps: bool = False, linear: bool = False
) -> st.SearchStrategy[S.Compare]:
    return st.builds(
        S.Compare, st.sampled_from(["<", "<=", ">", ">="]),
        expressions(3, functions=functions, steps=steps, linear=linear),
        expressions(2, functions=functions, steps=steps, linear=linear),
    )


def formulas(
    max_leaves: int = 6,
    *,
    past: bool = True,
    until: bool = True,
    constants: bool = True,
    equality: bool = False,
    extended: bool = False,
    value_steps: bool = False,
    linear: bool = False,
) -> st.SearchStrategy[S.Formula]:
    """Random formulas over signals ``x, y, z``; flags switch operator families off.

    ``extended`` adds the operators of issue 13 (``xor prev next rise fall`` and functions in
    expressions), which not every evaluator (the peers, the online monitor) supports;
    ``value_steps`` adds ``prev``/``next`` of values in predicates (not monitored online);
    ``linear`` keeps every expression piecewise linear in the signals (``interpolation="linear"``)."""
    atoms = [predicates(functions=extended, steps=value_steps, linear=linear)]
    if constants:
        atoms.append(st.sampled_from([S.TrueF(), S.FalseF()]))
    if equality:
        atoms.append(
            st.builds(S.Compare, st.sampled_from(["==", "!="]), expressions(2, linear=linear),
                      expressions(2, linear=linear))
        )

    def extend(inner):
        options = [
            st.builds(S.Not, inner),
            st.builds(S.And, inner, inner),
            st.builds(S.Or, inner, inner),
            st.builds(S.Implies, inner, inner),
            st.builds(S.Iff, inner, inner),
            st.builds(S.Always, inner, intervals()),
            st.builds(S.Eventually, inner, intervals()),
        ]
        if until:
            options.append(st.builds(S.Until, inner, inner, intervals()))
        if extended:
            options += [
                st.builds(S.Xor, inner, inner),
                st.builds(S.Next, inner),
                st.builds(S.Rise, inner),
                st.builds(S.Fall, inner),
            ]
            if past:
                options.append(st.builds(S.Prev, inner))
        if past:
            options += [
                st.builds(S.Historically, inner, intervals()),
                st.builds(S.Once, inner, intervals()),
            ]
            if until:
                options.append(st.builds(S.Since, inner, inner, intervals()))
        return st.one_of(options)

    return st.recursive(st.one_of(atoms), extend, max_leaves=max_leaves)


@st.composite
def traces(draw, min_len: int = 1, max_len: int = 25, uniform: bool | None = None):
    """``(signals, time)``: a dict of ``[T]`` float64 arrays for ``x, y, z`` and time stamps.

    Values are drawn from a small grid so that ties (equal values) are frequent.
    """
    n = draw(st.integers(min_len, max_len))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    signals = {name: rng.integers(-8, 9, size=n) / 4.0 for name in SIGNALS}
    if uniform is None:
        uniform = draw(st.booleans())
    if uniform:
        time = np.arange(n) * 0.5
    else:
        time = np.cumsum(rng.choice([0.25, 0.5, 0.75, 1.0], size=n)) - 0.25
    return signals, time
