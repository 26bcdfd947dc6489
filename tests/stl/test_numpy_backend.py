"""The NumPy backend against the brute-force reference, the hand-written cases and bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import stl.errors
from stl import syntax as S
from stl.backends.numpy import robustness
from stl.parser import parse
from tests.stl import reference
from tests.stl.cases import BAD_INPUTS, CASES
from tests.stl.strategies import formulas, traces

SETTINGS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _parse(text: str, params=None) -> S.Formula:
    return parse(text, params=params)


def _check(phi: S.Formula, signals, time) -> None:
    got = robustness(phi, signals, time)
    expected = np.array(reference.robustness(phi, signals, time))
    assert got.dtype == np.float64 and got.shape == expected.shape
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12, err_msg=str(phi))


# ---------------------------------------------------------------------------------------------
# Fast == brute force
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(formulas(), traces())
def test_matches_reference(phi, trace):
    _check(phi, *trace)


@SETTINGS
@given(formulas(equality=True, constants=True), traces(uniform=False))
def test_matches_reference_nonuniform(phi, trace):
    _check(phi, *trace)


@SETTINGS
@given(formulas(extended=True), traces())
def test_extended_operators_match_reference(phi, trace):
    """xor, prev, next, rise, fall and functions in expressions (issue 13)."""
    signals, time = trace
    got = robustness(phi, signals, time)
    expected = np.array(reference.robustness(phi, signals, time))
    assert np.array_equal(np.isinf(got), np.isinf(expected)), str(phi)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12, err_msg=str(phi))


@SETTINGS
@given(formulas(max_leaves=5, until=False, extended=True, value_steps=True), traces())
def test_value_steps_match_reference(phi, trace):
    """prev/next of values inside expressions; NaN (inf - inf past the trace) must match too.

    No until/since here: their fast algorithms read a NaN from more samples than the definition
    does (NaN robustness is IEEE fallout, not a value anything relies on)."""
    signals, time = trace
    got = robustness(phi, signals, time)
    expected = np.array(reference.robustness(phi, signals, time))
    np.testing.assert_array_equal(np.isnan(got), np.isnan(expected), err_msg=str(phi))
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12, err_msg=str(phi))


@pytest.mark.parametrize(
    "text, message",
    [
        ("sqrt(x) > 0", r"sqrt\(-1\) is undefined at sample 1: sqrt of a negative number"),
        ("log(x - 1) > 0", r"log\(-2\) is undefined at sample 1: log of a negative number"),
        ("pow(x, 0.5) > 0", r"pow\(-1, 0.5\) is undefined at sample 1: a negative base"),
        ("G(pow(x, y) < 9)", r"pow\(-1, 0.5\) is undefined at sample 1"),
        ("x ** 0.5 > 0", r"pow\(-1, 0.5\) is undefined at sample 1: a negative base"),
    ],
)
def test_function_domain_errors(text, message):
    signals = {"x": np.array([4.0, -1.0, 0.0]), "y": np.array([2.0, 0.5, -1.0])}
    with pytest.raises(stl.errors.STLError, match=message):
        robustness(_parse(text), signals)


def test_functions_ieee_limits_are_not_errors():
    signals = {"x": np.array([0.0, 1000.0])}
    assert robustness(_parse("log(x) < 0"), signals)[0] == math.inf
    assert robustness(_parse("pow(x, -1) > 0"), signals)[0] == math.inf
    assert robustness(_parse("exp(x) > 0"), signals)[1] == math.inf


_real = st.floats(-5, 5, allow_nan=False, width=64)


@SETTINGS
@given(
    st.lists(st.tuples(_real, _real), min_size=1, max_size=40),
    st.integers(0, 12),
    st.integers(0, 12),
    st.booleans(),
    st.booleans(),
)
def test_until_since_long_windows(values, a, width, past, uniform):
    """Real-valued operands and windows up to the whole trace, incl. unbounded ones."""
    x = np.array([v[0] for v in values])
    y = np.array([v[1] for v in values])
    n = len(values)
    time = np.arange(n) * 0.5 if uniform else np.cumsum(np.linspace(0.3, 0.8, n))
    hi = math.inf if width == 12 else (a + width) * 0.5
    iv = S.Interval(a * 0.5, hi)
    left, right = S.Compare(">", S.Var("x"), S.Const(0.0)), S.Compare(">", S.Var("y"), S.Const(0.0))
    phi = S.Since(left, right, iv) if past else S.Until(left, right, iv)
    _check(phi, {"x": x, "y": y}, time)


# ---------------------------------------------------------------------------------------------
# Equivalences
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(formulas(max_leaves=3), traces(), st.sampled_from([(0.0, 1.0), (0.5, 2.0), (1.0, math.inf)]))
def test_duals(p, trace, bounds):
    signals, time = trace
    iv = S.Interval(*bounds)

    def rob(f):
        return robustness(f, signals, time)

    np.testing.assert_array_equal(rob(S.Always(p, iv)), rob(S.Not(S.Eventually(S.Not(p), iv))))
    np.testing.assert_array_equal(rob(S.Eventually(p, iv)), rob(S.Until(S.TrueF(), p, iv)))
    np.testing.assert_array_equal(rob(S.Historically(p, iv)), rob(S.Not(S.Once(S.Not(p), iv))))
    np.testing.assert_array_equal(rob(S.Once(p, iv)), rob(S.Since(S.TrueF(), p, iv)))


# ---------------------------------------------------------------------------------------------
# Hand-written cases and bad inputs
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_case(case):
    phi = _parse(case.formula, case.params or None)
    got = robustness(phi, case.signals, case.time, dt=case.dt)
    np.testing.assert_array_equal(got, np.array(case.expected, dtype=np.float64))


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_case_reference(case):
    """The reference agrees with the hand-worked expectations too (it is the contract)."""
    phi = _parse(case.formula, case.params or None)
    n = len(next(iter(case.signals.values())))
    time = case.time if case.time is not None else [i * (case.dt or 1.0) for i in range(n)]
    got = reference.robustness(phi, case.signals, time)
    np.testing.assert_array_equal(np.array(got), np.array(case.expected, dtype=np.float64))


@pytest.mark.parametrize("bad", BAD_INPUTS, ids=[b.id for b in BAD_INPUTS])
def test_bad_input(bad):
    phi = _parse(bad.formula)
    with pytest.raises(getattr(stl.errors, bad.error)) as info:
        robustness(phi, bad.signals, **bad.kwargs)
    assert "\n" not in str(info.value)


def test_unknown_signal_lists_known_names():
    phi = S.Always(S.Compare(">", S.Var("spd"), S.Const(0.0)))
    with pytest.raises(stl.errors.UnknownNameError) as info:
        robustness(phi, {"speed": [1.0], "dist": [2.0]})
    assert info.value.name == "spd" and set(info.value.known) == {"speed", "dist"}
    assert "speed" in str(info.value)


def test_smooth_semantics_need_torch():
    phi = S.Compare(">", S.Var("x"), S.Const(0.0))
    with pytest.raises(stl.errors.STLError, match="torch"):
        robustness(phi, {"x": [1.0]}, semantics="smooth", temperature=0.1)


# ---------------------------------------------------------------------------------------------
# Shapes, time, dispatch
# ---------------------------------------------------------------------------------------------


def test_batch_broadcast():
    rng = np.random.default_rng(0)
    n = 30
    x = rng.normal(size=(3, 2, n))
    y = rng.normal(size=n)
    time = np.arange(n) * 0.5
    p, q = S.Compare(">", S.Var("x"), S.Var("y")), S.Compare("<", S.Var("y"), S.Const(0.5))
    phi = S.And(S.Always(S.Eventually(p, S.Interval(0, 2)), S.Interval(0, 3)), S.Until(p, q, S.Interval(1, 4)))
    got = robustness(phi, {"x": x, "y": y}, time)
    assert got.shape == (3, 2, n)
    for i in range(3):
        for j in range(2):
            expected = reference.robustness(phi, {"x": x[i, j], "y": y}, time)
            np.testing.assert_array_equal(got[i, j], expected)


def test_constant_formula_takes_trace_shape():
    phi = S.Or(S.FalseF(), S.Always(S.TrueF(), S.Interval(0, 1)))
    assert robustness(phi, {"x": np.zeros(4)}).tolist() == [math.inf] * 4
    assert robustness(S.TrueF(), {}, time=[0.0, 1.0]).shape == (2,)
    # Batch dims come only from the signals the formula uses.
    phi = S.And(S.TrueF(), S.Compare(">", S.Var("x"), S.Const(0.0)))
    assert robustness(phi, {"x": np.ones((2, 5)), "unused": np.ones(5)}).shape == (2, 5)


def test_dt_and_time_agree():
    x = np.sin(np.arange(50) * 0.3)
    phi = S.Eventually(S.Compare(">", S.Var("x"), S.Const(0.5)), S.Interval(0.2, 0.7))
    np.testing.assert_array_equal(
        robustness(phi, {"x": x}, dt=0.1), robustness(phi, {"x": x}, np.arange(50) * 0.1)
    )
    # Default dt = 1: an interval in samples.
    phi1 = S.Eventually(S.Compare(">", S.Var("x"), S.Const(0.5)), S.Interval(2, 7))
    np.testing.assert_array_equal(robustness(phi1, {"x": x}), robustness(phi, {"x": x}, dt=0.1))


def test_inputs_unchanged_and_lists_accepted():
    x = np.array([3.0, 1.0, 2.0])
    phi = S.Always(S.Compare(">", S.Var("x"), S.Const(0.0)), S.Interval(0, 1))
    before = x.copy()
    out = robustness(phi, {"x": x})
    np.testing.assert_array_equal(x, before)
    np.testing.assert_array_equal(out, robustness(phi, {"x": [3, 1, 2]}))
    out[:] = 0  # the result is a fresh array, not a view of an input
    np.testing.assert_array_equal(x, before)


def test_formula_method_dispatches_here():
    phi = S.Eventually(S.Compare(">", S.Var("x"), S.Const(0.5)), S.Interval(0.0, 1.0))
    assert phi.robustness({"x": np.array([0.0, 1.0, 0.0, 0.0])}).tolist() == [0.5, 0.5, -0.5, -0.5]


def test_shared_subformula_evaluated_once(monkeypatch):
    from stl.backends import numpy as backend

    calls = []
    counting = backend.RULES.derive("counting NumPy backend")

    @counting.rule(S.Compare)
    def _(ctx, node, left, right):
        calls.append(node)
        return backend._compare(ctx, node, left, right)

    monkeypatch.setattr(backend, "RULES", counting)
    p = S.Compare(">", S.Var("x"), S.Const(0.0))
    # Equal but distinct objects count as the same subformula.
    q = S.Compare(">", S.Var("x"), S.Const(0.0))
    phi = S.And(S.Always(p, S.Interval(0, 1)), S.Or(q, S.Eventually(p)))
    robustness(phi, {"x": np.arange(5.0)})
    assert calls == [p]


def test_long_trace_shapes():
    """Window longer than the trace and a trace of a few thousand samples, non-uniform."""
    rng = np.random.default_rng(1)
    n = 3000
    time = np.cumsum(rng.uniform(0.5, 1.5, n))
    x = rng.normal(size=n)
    p = S.Compare(">", S.Var("x"), S.Const(0.0))
    for iv in (S.Interval(0, 1e9), S.Interval(5, 40), S.Interval(0, math.inf)):
        got = robustness(S.Always(p, iv), {"x": x}, time)
        lo = np.searchsorted(time, time + iv.lo - 1e-9 * time[-1])
        hi = np.searchsorted(time, time + iv.hi + 1e-9 * time[-1], "right")
        expected = [x[a:b].min() if b > a else math.inf for a, b in zip(lo, hi)]
        np.testing.assert_array_equal(got, expected)
