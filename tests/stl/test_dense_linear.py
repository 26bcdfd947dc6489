"""Dense time with signals interpolated linearly (``interpolation="linear"``): the exact
backend against a fine-grid reference, itself on refined traces, and stlrom's LINEAR monitor."""

from __future__ import annotations

import math
import os
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stl import parse
from stl import syntax as S
from stl.backends import dense_linear as linear
from stl.errors import STLError
from tests.stl import _peers as P
from tests.stl import reference
from tests.stl.strategies import formulas, intervals, traces

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
STLROM_MISSING = P.peer_missing("stlrom")
needs_stlrom = pytest.mark.skipif(STLROM_MISSING is not None, reason=str(STLROM_MISSING))


def _within(got: np.ndarray, want: list[float], bound: float, text: str) -> None:
    want = np.asarray(want, dtype=float)
    same_inf = np.isinf(got) & (got == want)
    finite = np.isfinite(got) & np.isfinite(want)
    err = np.abs(np.where(finite, got, 0.0) - np.where(finite, want, 0.0))
    ok = same_inf | (finite & (err <= bound + 1e-9))
    assert ok.all(), f"{text}: bound {bound}\ngot  {got.tolist()}\nwant {want.tolist()}"


@SETTINGS
@given(formulas(max_leaves=4, equality=True, until=False, linear=True), traces(max_len=7, uniform=False))
def test_matches_fine_grid_reference(phi, trace):
    # Time stamps are multiples of 0.25 and bounds of 0.5, so the grid of 1/16 meets the
    # conditions of the reference's error bound (tests/stl/reference.py, linear_robustness).
    signals, time = trace
    want, bound = reference.linear_robustness(phi, signals, time, step=1 / 16)
    _within(linear.robustness(phi, signals, time), want, bound, str(phi))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas(max_leaves=3, linear=True).filter(
    lambda f: any(isinstance(n, (S.Until, S.Since)) for n in f.walk())),
    traces(max_len=6, uniform=False))
def test_until_since_match_fine_grid_reference(phi, trace):
    signals, time = trace
    want, bound = reference.linear_robustness(phi, signals, time, step=1 / 8)
    _within(linear.robustness(phi, signals, time), want, bound, str(phi))


def _refined(signals, time, k: int):
    """The same piecewise-linear signals with ``k`` more samples in every interval."""
    w = np.arange(k + 1) / (k + 1)
    fine = np.concatenate([time[:-1, None] + np.diff(time)[:, None] * w, time[-1:, None]], axis=None)
    return {n: np.interp(fine, time, v) for n, v in signals.items()}, fine


@SETTINGS
@given(formulas(max_leaves=5, equality=True, linear=True), traces(max_len=8, uniform=False),
       st.integers(1, 3))
def test_more_samples_on_the_same_lines_change_nothing(phi, trace, k):
    """Adding samples on the interpolating lines leaves the dense signals, hence robustness
    at the original samples, unchanged (up to the rounding of crossing times)."""
    signals, time = trace
    want = linear.robustness(phi, signals, time)
    fine_signals, fine = _refined(signals, time, k)
    got = linear.robustness(phi, fine_signals, fine)[:: k + 1]
    same_inf = np.isinf(want) & (got == want)
    assert (same_inf | np.isclose(got, want, rtol=1e-9, atol=1e-9)).all(), (
        f"{phi}\n{got.tolist()}\n{want.tolist()}")


@SETTINGS
@given(formulas(max_leaves=5, equality=True, linear=True), traces(min_len=2, max_len=8, uniform=False),
       st.lists(st.integers(1, 9999), min_size=1, max_size=5))
def test_the_signal_between_samples(phi, trace, where):
    """The whole signal (breakpoints, values, one-sided limits), read at times between the
    samples, equals the robustness at those times made samples (their values on the lines)."""
    signals, time = trace
    # Fractions of the span: on a breakpoint or far (>> eps) from every one.
    q = np.unique(time[0] + (time[-1] - time[0]) * np.asarray(where) / 10000)
    q = q[~np.isin(q, time)]
    assume(q.size)
    want = linear.signal(phi, signals, time).at(q)
    fine = np.union1d(time, q)
    got = linear.robustness(phi, {n: np.interp(fine, time, v) for n, v in signals.items()}, fine)
    got = got[np.searchsorted(fine, q)]
    same_inf = np.isinf(want) & (got == want)
    assert (same_inf | np.isclose(got, want, rtol=1e-9, atol=1e-9)).all(), (
        f"{phi} at {q.tolist()}\n{got.tolist()}\n{want.tolist()}")


# ---------------------------------------------------------------------------------------------
# Worked examples (docs/semantics.md, "Dense time, linear")
# ---------------------------------------------------------------------------------------------


def test_worked_example_the_issue_trace():
    phi = parse("F[1,2](x > 0)")
    x, t = [1.0, -1.0, 3.0, -2.0], [0.0, 5.0, 10.0, 15.0]
    assert phi.robustness({"x": x}, t, interpolation="samples").tolist() == [-math.inf] * 4
    assert phi.robustness({"x": x}, t, interpolation="previous").tolist() == [1.0, -1.0, 3.0, -math.inf]
    got = phi.robustness({"x": x}, t, interpolation="linear")
    np.testing.assert_allclose(got, [0.6, 0.6, 2.0, -math.inf])


def test_worked_example_crossing_operands():
    # x rises through 0 while y falls: x > 0 & y > 0 peaks at 0 where they cross (t = 1).
    phi = parse("F[0,1](x > 0 & y > 0)")
    signals, time = {"x": [-1.0, 1.0, -1.0], "y": [1.0, -1.0, 1.0]}, [0.0, 2.0, 4.0]
    assert phi.robustness(signals, time).tolist() == [-1.0, -1.0, -1.0]
    assert phi.robustness(signals, time, interpolation="previous").tolist() == [-1.0, -1.0, -1.0]
    assert phi.robustness(signals, time, interpolation="linear").tolist() == [0.0, 0.0, -1.0]
    b, rho = linear.robustness(phi, signals, time, breakpoints=True)
    assert b.tolist() == [0.0, 1.0, 1.5, 2.0, 3.0, 4.0]
    assert rho.tolist() == [0.0, 0.0, -0.5, 0.0, 0.0, -1.0]


def test_worked_example_window_inside_a_segment():
    # G[0.5,1.5] at t = 0 reads x on [0.5, 1.5]: x(0.5) = 1, x(1) = 2, x(1.5) = 1.
    phi = parse("G[0.5,1.5](x > 0)")
    b, rho = linear.robustness(phi, {"x": [0.0, 2.0, 0.0, 4.0]}, [0.0, 1.0, 2.0, 3.0], breakpoints=True)
    assert b.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    assert rho.tolist() == [1.0, 0.0, 0.0, 0.0, 2.0, 4.0, math.inf]


def test_worked_example_until():
    # p U[0,2] q at t = 0: q > 0 only near s = 2 while p falls; min(q(s), inf p) peaks where
    # q(s) = -2 + 3 (s - 1) meets p(s) = 2 - 1.5 (s - 1), at s = 17/9, value 2/3.
    phi = parse("(x > 0) U[0,2] (y > 0)")
    signals = {"x": [1.0, 2.0, 0.5, 3.0], "y": [-1.0, -2.0, 1.0, -1.0]}
    b, rho = linear.robustness(phi, signals, [0.0, 1.0, 2.0, 3.0], breakpoints=True)
    np.testing.assert_allclose(b, [0.0, 1.0, 17 / 9, 2.0, 19 / 9, 2.5, 3.0])  # 2.5: a zero
    np.testing.assert_allclose(rho, [2 / 3, 2 / 3, 2 / 3, 0.5, 7 / 9, 0.0, -1.0], atol=1e-15)


def test_zero_crossings_are_breakpoints():
    b, rho = linear.robustness(parse("x > 0"), {"x": [1.0, -3.0]}, [0.0, 2.0], breakpoints=True)
    assert b.tolist() == [0.0, 0.5, 2.0] and rho.tolist() == [1.0, 0.0, -3.0]
    b, rho = linear.robustness(parse("abs(x) <= 1"), {"x": [-2.0, 2.0]}, [0.0, 4.0], breakpoints=True)
    assert b.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0] and rho.tolist() == [-1.0, 0.0, 1.0, 0.0, -1.0]


def test_batched_rows_share_breakpoints():
    phi = parse("G[0,0.7](x > y)")
    x = np.array([[1.0, 2.0, 0.5, 3.0], [0.0, -1.0, 1.0, 1.0]])
    t = np.array([0.0, 0.5, 1.0, 2.0])
    got = linear.robustness(phi, {"x": x, "y": [0.5, 0.0, 0.0, 1.0]}, t)
    assert got.shape == (2, 4)
    for row in range(2):
        np.testing.assert_array_equal(
            got[row], linear.robustness(phi, {"x": x[row], "y": [0.5, 0.0, 0.0, 1.0]}, t))


def test_one_sample_and_constants():
    assert linear.robustness(parse("G[0,1](x > 0) & true"), {"x": [2.0]}, [0.0]).tolist() == [2.0]
    assert linear.robustness(parse("F[1,2](x > 0)"), {"x": [2.0]}, [3.0]).tolist() == [-math.inf]
    got = linear.robustness(parse("2 * x - 3 / 2 + sqrt(4) > min(x, 1)"), {"x": [0.0, 1.0]}, [0.0, 1.0])
    assert got.tolist() == [0.5, 1.5]


# ---------------------------------------------------------------------------------------------
# Refusals and entry points
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["x * y > 0", "sqrt(abs(x)) > 1", "x / y > 0", "exp(x) > 1",
                                  "pow(x, 2) > 1", "G[0,1](1 / (x + 1) > 0)"])
def test_curved_expressions_are_refused(text):
    with pytest.raises(STLError, match="not piecewise linear"):
        parse(text).robustness({"x": [1.0, 2.0], "y": [1.0, 2.0]}, [0.0, 1.0], interpolation="linear")


def test_sample_operators_are_refused():
    with pytest.raises(STLError, match="counts samples"):
        linear.robustness(parse("next(x > 0)"), {"x": [1.0, 2.0]}, [0.0, 1.0])


def test_torch_and_online_refuse_linear():
    import torch

    from stl.online import Monitor

    phi = parse("x > 0")
    with pytest.raises(STLError, match="NumPy backend only"):
        phi.robustness({"x": torch.tensor([1.0, 2.0])}, [0.0, 1.0], interpolation="linear")
    with pytest.raises(STLError, match="'linear'"):
        Monitor(phi, interpolation="linear")


def test_entry_points(tmp_path, capsys):
    from stl import parse_spec
    from stl.cli import main

    x, t = [1.0, -1.0, 3.0, -2.0], [0.0, 5.0, 10.0, 15.0]
    spec = parse_spec("require r: F[1,2](x > 0)")
    np.testing.assert_allclose(spec.robustness({"x": x}, t, interpolation="linear")["r"], [0.6, 0.6, 2.0, -math.inf])
    csv = tmp_path / "t.csv"
    csv.write_text("time,x,y\n0,-1,1\n2,1,-1\n4,-1,1\n")
    assert main(["check", "F[0,1](x > 0 & y > 0)", str(csv), "--interpolation", "previous"]) == 1
    assert main(["check", "F[0,1](x > 0 & y > 0)", str(csv), "--interpolation", "linear"]) == 0
    capsys.readouterr()
    assert main(["check", "x * y > 0", str(csv), "--interpolation", "linear"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not piecewise linear" in err[0], err


# ---------------------------------------------------------------------------------------------
# stlrom's LINEAR interpolation
# ---------------------------------------------------------------------------------------------


def _stlrom_linear(phi, signals, time):
    try:
        peer = P.stlrom_robustness(phi, signals, time, interpol="LINEAR")
    except P.PeerUnsupported:
        assume(False)
    return peer


# stlrom's expressions: affine ones (it interpolates an expression's sample values, which is
# exact for those only: see test_stlrom_interpolates_expressions_not_signals).
_affine = st.recursive(
    st.one_of(st.builds(S.Var, st.sampled_from(["x", "y"])),
              st.builds(S.Const, st.sampled_from([0.0, 0.5, -1.0, 2.0]))),
    lambda inner: st.one_of(
        st.builds(S.BinOp, st.sampled_from(["+", "-"]), inner, inner),
        st.builds(lambda c, e: S.BinOp("*", S.Const(c), e), st.sampled_from([2.0, -0.5]), inner),
        st.builds(S.Neg, inner)),
    max_leaves=3,
)
_future = st.recursive(
    st.builds(S.Compare, st.sampled_from(["<", ">=", "==", "!="]), _affine, _affine),
    lambda inner: st.one_of(
        st.builds(S.Not, inner), st.builds(S.And, inner, inner), st.builds(S.Or, inner, inner),
        st.builds(S.Implies, inner, inner),
        st.builds(S.Always, inner, intervals(allow_unbounded=False)),
        st.builds(S.Eventually, inner, intervals(allow_unbounded=False))),
    max_leaves=4,
)


def _form(e: S.Expr) -> tuple[Fraction, ...]:
    """An affine expression as exact coefficients ``(x, y, 1)``."""
    if isinstance(e, S.Var):
        return (Fraction(1), Fraction(0), Fraction(0)) if e.name == "x" else (Fraction(0), Fraction(1), Fraction(0))
    if isinstance(e, S.Const):
        return (Fraction(0), Fraction(0), Fraction(e.value))
    if isinstance(e, S.Neg):
        return tuple(-c for c in _form(e.arg))
    if e.op == "*":
        return tuple(Fraction(e.left.value) * c for c in _form(e.right))
    sign = 1 if e.op == "+" else -1
    return tuple(a + sign * b for a, b in zip(_form(e.left), _form(e.right)))


def _stlrom_safe(phi: S.Formula) -> bool:
    """Away from two stlrom bugs (docs/peers.md): no predicate constant in exact arithmetic
    (``x < x``, ``0.5 < -1``: stlrom's until with a lower bound > 0 mis-evaluates them,
    test_stlrom_until_of_a_constant_operand), and no two predicates with the same robustness
    (or opposite ones) in exact arithmetic: stlrom's and/or of two lines equal up to rounding is
    wrong (test_stlrom_and_of_lines_equal_up_to_rounding), and so is its until where both
    operands follow the same line (test_stlrom_until_of_operands_on_one_line)."""
    seen: set[tuple[Fraction, ...]] = set()
    for node in phi.walk():
        if not isinstance(node, S.Compare):
            continue
        diff = tuple(a - b for a, b in zip(_form(node.left), _form(node.right)))
        if diff[:2] == (0, 0) or diff in seen:
            return False
        seen |= {diff, tuple(-c for c in diff)}
    return True


# The random comparisons with stlrom run the same examples every time (CI) unless STL_FUZZ=deep:
# they keep finding stlrom's own bugs (each one a test below and a line of docs/peers.md), which
# must not turn a run red at random.
PEER_SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow],
                     derandomize=os.environ.get("STL_FUZZ", "") != "deep")


# At least one window, so that the interpolation matters.
_windowed = st.builds(lambda op, f, iv: op(f, iv), st.sampled_from([S.Always, S.Eventually]),
                      _future, intervals(allow_unbounded=False)).filter(_stlrom_safe)


@st.composite
def _rough_traces(draw, min_len: int = 10, max_len: int = 40):
    """Values and time steps off any grid (two decimals, steps 0.1 to 1): window ends fall
    between samples, where the interpolation matters."""
    n = draw(st.integers(min_len, max_len))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    signals = {k: np.round(rng.normal(size=n) * 2, 2) for k in ("x", "y")}
    return signals, np.round(np.cumsum(rng.uniform(0.1, 1.0, size=n)), 3)


@needs_stlrom
@settings(max_examples=60, **PEER_SETTINGS)
@given(_windowed, _rough_traces())
def test_stlrom_linear_matches_where_windows_are_inside(phi, trace):
    """stlrom's piecewise-linear robustness equals ours at the samples whose every window lies
    inside ``[t_0, t_last)`` (its end-of-trace conventions, docs/peers.md, differ outside)."""
    signals, time = trace
    peer = _stlrom_linear(phi, signals, time)
    mask = P.interior_mask(phi, time, open_end=True) & ~np.isnan(peer)
    ours = linear.robustness(phi, signals, time)
    np.testing.assert_allclose(ours[mask], peer[mask], rtol=1e-9, atol=1e-9,
                               err_msg=P.to_stlrom(phi, span=float(time[-1] - time[0])))


@needs_stlrom
def test_stlrom_linear_differs_from_previous_and_agrees_with_ours():
    # docs/peers.md: F[0,1](x > 0 & y > 0) on crossing lines is 0 (both are 0 at t + 0.5).
    phi = parse("F[0,1](x > 0 & y > 0)")
    signals, time = {"x": [1.0, -1.0, 1.0, -1.0], "y": [-1.0, 1.0, -1.0, 1.0]}, np.arange(4.0)
    peer = P.stlrom_robustness(phi, signals, time, interpol="LINEAR")
    held = P.stlrom_robustness(phi, signals, time, interpol="PREVIOUS")
    ours = linear.robustness(phi, signals, time)
    assert peer[:2].tolist() == ours[:2].tolist() == [0.0, 0.0]
    assert held[:2].tolist() == [-1.0, -1.0]


@needs_stlrom
def test_stlrom_interpolates_expressions_not_signals():
    """stlrom evaluates an expression at the samples it holds and interpolates the result, so
    between samples ``abs(x)`` is the line from ``|x[k]|`` to ``|x[k+1]|``; ours is ``|x(t)|``.
    (stlrom also samples its operands where a window's horizon starts, so ``F[0.5,2.5]`` sees
    ``|x(0.5)|``: its value depends on the windows above.)"""
    signals, time = {"x": [-1.0, 1.0, 1.0, 1.0]}, np.array([0.0, 2.0, 4.0, 6.0])
    phi = parse("F[0,2](abs(x) < 2)")
    assert linear.robustness(phi, signals, time)[0] == 2.0  # x(1) = 0
    assert P.stlrom_robustness(phi, signals, time, interpol="LINEAR")[0] == 1.0
    shifted = parse("F[0.5,2.5](abs(x) < 2)")
    assert linear.robustness(shifted, signals, time)[0] == 2.0
    assert P.stlrom_robustness(shifted, signals, time, interpol="LINEAR")[0] == 1.5  # |x(0.5)|


# Temporal-free operands: the only untils stlrom 0.3.0 evaluates without crashing (docs/peers.md).
_boolean = st.recursive(
    st.builds(S.Compare, st.sampled_from(["<", ">="]), _affine, _affine),
    lambda inner: st.one_of(st.builds(S.Not, inner), st.builds(S.And, inner, inner),
                            st.builds(S.Or, inner, inner)),
    max_leaves=3,
)


@needs_stlrom
@settings(max_examples=40, **PEER_SETTINGS)
@given(_boolean, _boolean, st.sampled_from([0.0, 0.5, 1.5, 3.0]), _rough_traces())
def test_stlrom_linear_until_matches(left, right, width, trace):
    """Dense until on piecewise-linear operands (their running inf meets the right operand
    between samples): stlrom's segment sweep and ours agree, for windows ``[0, b]``; stlrom's
    until with a lower bound ``a > 0`` is wrong at some samples
    (test_stlrom_until_with_a_positive_lower_bound), ours is checked against the reference."""
    signals, time = trace
    phi = S.Until(left, right, S.Interval(0.0, width))
    assume(_stlrom_safe(phi))
    peer = _stlrom_linear(phi, signals, time)
    mask = P.interior_mask(phi, time, open_end=True) & ~np.isnan(peer)
    ours = linear.robustness(phi, signals, time)
    np.testing.assert_allclose(ours[mask], peer[mask], rtol=1e-9, atol=1e-9, err_msg=str(phi))


@needs_stlrom
def test_stlrom_and_of_lines_equal_up_to_rounding():
    """``y < 0`` and ``-x >= y - x`` are both ``-y``, but ``(-x) - (y - x)`` rounds: stlrom
    intersects the two almost parallel lines (dividing by a slope difference of ~1e-16) and
    returns values far from both; ours is ``-y``."""
    phi = parse("y < 0 & -x >= y - x")
    signals = {"x": [2.73, -1.33, 0.7, 1.81, 0.19, -1.49, -1.84, -0.92, 0.44],
               "y": [0.79, 0.86, 1.39, -2.37, -1.32, -0.87, -2.34, 3.48, -0.99]}
    time = np.array([14.42, 15.355, 16.326, 16.439, 17.316, 18.299, 19.261, 19.495, 20.47])
    ours = linear.robustness(phi, signals, time)
    np.testing.assert_allclose(ours, -np.array(signals["y"]), rtol=1e-12)
    peer = P.stlrom_robustness(phi, signals, time, interpol="LINEAR")
    np.testing.assert_allclose(peer[:6], ours[:6], rtol=1e-12)
    assert ours[6] == 2.34 and peer[6] < -4.5, peer.tolist()  # both operands are 2.34 there


@needs_stlrom
def test_stlrom_until_of_a_constant_operand():
    """``x < x`` is the constant 0; stlrom's until with a lower bound > 0 over it returns
    values below both operands' range (ours: ``min(inf of 2x over [t, t+1], 0)``)."""
    phi = parse("(x >= -x) U[1,1] (x < x)")
    x = np.array([-0.67, 1.14, -2.66, -0.13, 1.62, -0.58, -0.34, 2.02, 0.26, 1.45, -3.16, -2.82,
                  2.26, -0.68, 4.5, -2.68, -1.0, 0.71, 1.77])
    time = np.array([0.594, 0.797, 1.247, 2.232, 2.559, 2.921, 3.078, 3.489, 3.901, 4.751, 5.678,
                     6.647, 7.276, 7.789, 8.678, 8.957, 9.5, 10.2, 10.9])
    ours = linear.robustness(phi, {"x": x}, time)
    assert ours[14] == pytest.approx(-5.36)  # 2 x(8.957), the lowest point of [8.678, 9.678]
    peer = P.stlrom_robustness(phi, {"x": x}, time, interpol="LINEAR")
    assert peer[14] < -40, peer.tolist()
    assert (ours[:14] == pytest.approx(peer[:14], abs=1e-9))


@needs_stlrom
def test_stlrom_until_of_an_and_of_crossing_lines():
    """``l U[0,0] r`` at a sample is ``min(l(t), r(t))``; with ``l`` an or of two lines and
    ``r`` an and of two lines, stlrom returns one of ``r``'s lines at t = 19.518 instead of
    their min (found by the random test; each operand alone, and ``r`` rescaled, agree)."""
    phi = parse("(0 < x | y >= x) U[0,0] (-1 < -y & 2 * (0 - x) >= 2 * 0.5)")
    signals = {"x": [-1.45, -0.46, -0.15, 0.03, 0.9, -0.37], "y": [-0.8, -3.29, 1.98, -1.59, 0.03, 4.54]}
    time = np.array([19.018, 19.252, 19.518, 20.258, 21.004, 21.698])
    ours = linear.robustness(phi, signals, time)
    # l = max(-0.15, 1.98 + 0.15) = 2.13, r = min(1 - 1.98, 2 * 0.15 - 1) = -0.98
    assert ours[2] == pytest.approx(-0.98)
    assert P.stlrom_robustness(phi, signals, time, interpol="LINEAR")[2] == pytest.approx(-0.7)
    assert P.stlrom_robustness(parse("(0 < x | y >= x) U[0,0] (y < 1 & x <= -0.5)"), signals, time,
                               interpol="LINEAR")[2] == pytest.approx(-0.98)


@needs_stlrom
def test_stlrom_until_with_a_positive_lower_bound():
    """``p U[a,a] q`` is ``min(inf of p over [t, t+a], q(t+a))``; stlrom's value at t = 7.512
    is far below it (ours equals a brute-force evaluation on a grid of 1e-6). Windows
    ``[a, b]``, ``b > a > 0``, go wrong too (below)."""
    phi = parse("(x < 4*y) U[0.5,0.5] (-0.5*y >= -3)")
    signals = {"x": [2.26, -0.16, -2.1, 1.61, 1.18, 0.38, 0.93, -1.54, -0.55, -0.24, 0.99, 0.04,
                     -1.47, 0.64, 0.7, -1.91],
               "y": [-1.32, 1.75, -1.17, 0.8, 3.57, -0.1, -3.21, 2.55, -0.08, -0.18, 4.42,
                     -0.44, -4.22, -0.12, -1.9, 1.13]}
    time = np.array([0.576, 1.48, 2.329, 2.481, 3.252, 3.842, 4.332, 5.302, 5.577, 6.515, 7.512,
                     7.857, 8.82, 9.091, 9.812, 10.471])
    ours = linear.robustness(phi, signals, time)
    grid = np.linspace(time[10], time[10] + 0.5, 500001)
    p = 4 * np.interp(grid, time, signals["y"]) - np.interp(grid, time, signals["x"])
    q_end = 3 - 0.5 * np.interp(time[10] + 0.5, time, signals["y"])
    assert ours[10] == pytest.approx(min(p.min(), q_end), abs=1e-6)
    peer = P.stlrom_robustness(phi, signals, time, interpol="LINEAR")
    assert peer[10] < ours[10] - 5, peer.tolist()
    assert P.stlrom_robustness(parse("(x < 4*y) U[0.5,0.6] (-0.5*y >= -3)"), signals, time,
                               interpol="LINEAR")[10] == pytest.approx(
        linear.robustness(parse("(x < 4*y) U[0.5,0.6] (-0.5*y >= -3)"), signals, time)[10])
    phi = parse("-0.5 * 0.5 >= -0.5 * x - (y + -1) U[0.5, 1] 0 < x")
    x = np.array([-0.38, -1.4, 2.14, 0.34, -1.51, -1.69, -1.61, 3.33, -1.17, 4.73, 0.08])
    y = np.array([1.27, -1.49, -0.85, 1.19, -2.8, -2.61, -1.94, 1.97, 0.95, 1.05, 2.06])
    time = np.array([7.742, 7.966, 8.911, 9.855, 10.094, 10.888, 11.35, 11.611, 12.203, 12.703,
                     13.321])
    k = 7  # t = 11.611
    grid = np.linspace(time[k], time[k] + 1, 1000001)
    gx, gy = np.interp(grid, time, x), np.interp(grid, time, y)
    inside = grid >= time[k] + 0.5 - 1e-12
    brute = np.max(np.minimum(gx, np.minimum.accumulate(0.5 * gx + gy - 1.25))[inside])
    ours = linear.robustness(phi, {"x": x, "y": y}, time)
    assert ours[k] == pytest.approx(brute, abs=1e-5)
    peer = P.stlrom_robustness(phi, {"x": x, "y": y}, time, interpol="LINEAR")
    assert abs(peer[k] - ours[k]) > 0.05, peer.tolist()


@needs_stlrom
def test_stlrom_until_of_operands_on_one_line():
    """``2 * y >= x`` in both operands: where it is the smaller side of both, the until's
    operands follow one line, and stlrom's value is off (ours equals a brute-force evaluation)."""
    phi = parse("(2 * y >= x & y + y < -x) U[0, 0.5] (y < x & 2 * y >= x)")
    signals = {"x": [0.25, -0.26, 1.28, 0.21, -1.07, 0.72, 2.61, 1.89, -1.41, -2.53],
               "y": [-1.25, 0.08, -4.65, -0.44, -2.49, -1.46, -1.09, -0.63, 0.82, 2.09]}
    time = np.array([0.125, 0.337, 1.041, 1.723, 2.377, 2.823, 3.82, 4.803, 5.52, 6.205])
    grid = np.linspace(time[1], time[1] + 0.5, 500001)
    x, y = np.interp(grid, time, signals["x"]), np.interp(grid, time, signals["y"])
    p, q = np.minimum(2 * y - x, -x - 2 * y), np.minimum(x - y, 2 * y - x)
    brute = np.max(np.minimum(q, np.minimum.accumulate(p)))
    ours = linear.robustness(phi, signals, time)
    assert ours[1] == pytest.approx(brute, abs=1e-5)
    peer = P.stlrom_robustness(phi, signals, time, interpol="LINEAR")
    assert abs(peer[1] - ours[1]) > 0.1, peer.tolist()
