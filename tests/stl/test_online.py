"""The online monitor: everything it returns, concatenated, is the offline robustness."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stl import parse
from stl import syntax as S
from stl.errors import STLError, TraceError, UnknownNameError
from stl.online import Monitor
from tests.stl import _peers as P
from tests.stl.strategies import formulas, intervals, predicates, traces

SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def bounded(node: S.Node) -> S.Node:
    """``node`` with every unbounded future interval ``[a, inf]`` cut to ``[a, a + 3]``."""
    changes = {}
    for f in dataclasses.fields(node):
        value = getattr(node, f.name)
        if isinstance(value, S.Node):
            changes[f.name] = bounded(value)
    if isinstance(node, (S.Always, S.Eventually, S.Until)) and node.interval.is_unbounded:
        changes["interval"] = S.Interval(node.interval.lo, node.interval.lo + 3.0)
    return dataclasses.replace(node, **changes) if changes else node


def run_online(phi: S.Formula, signals, time, sizes, **kw) -> tuple[np.ndarray, np.ndarray]:
    """Feed the trace in blocks of the given sizes (cycled); return all (time, robustness)."""
    mon = Monitor(phi, **kw)
    stamps, values = [], []
    k, n, s = 0, len(time), 0
    while k < n:
        size = sizes[s % len(sizes)]
        s += 1
        block = slice(k, k + size)
        if size == 1 and s % 2:  # scalars too, not only 1-element arrays
            chunk = mon.update(float(time[k]), {name: float(v[k]) for name, v in signals.items()})
        else:
            chunk = mon.update(time[block], {name: v[block] for name, v in signals.items()})
        stamps += chunk.time.tolist()
        values += chunk.robustness.tolist()
        k += size
    chunk = mon.finish()
    return np.array(stamps + chunk.time.tolist()), np.array(values + chunk.robustness.tolist())


@SETTINGS
@given(formulas(max_leaves=7, extended=True), traces(max_len=30),
       st.lists(st.integers(1, 7), min_size=1, max_size=6))
def test_online_equals_offline(phi, trace, sizes):
    phi = bounded(phi)
    signals, time = trace
    offline = phi.robustness(signals, time)
    stamps, online = run_online(phi, signals, time, sizes)
    np.testing.assert_array_equal(stamps, time)
    # Equal as numbers (0.0 == -0.0): min/max pick the same value in any order, up to the sign
    # of a zero.
    np.testing.assert_array_equal(online, offline, err_msg=str(phi))


@SETTINGS
@given(formulas(max_leaves=5, equality=True, extended=True), traces(max_len=30, uniform=False))
def test_online_equals_offline_one_sample_at_a_time(phi, trace):
    phi = bounded(phi)
    signals, time = trace
    stamps, online = run_online(phi, signals, time, [1])
    np.testing.assert_array_equal(online, phi.robustness(signals, time), err_msg=str(phi))


@settings(max_examples=50, deadline=None)
@given(formulas(max_leaves=5, past=True), st.integers(1, 40))
def test_long_windows_and_large_blocks(phi, block):
    """Windows much longer than a block and blocks much longer than a window."""
    phi = bounded(phi)
    rng = np.random.default_rng(block)
    n = 400
    signals = {name: rng.integers(-8, 9, size=n) / 4.0 for name in "xyz"}
    time = np.arange(n) * 0.01  # intervals of up to 7 time units span hundreds of samples
    _, online = run_online(phi, signals, time, [block, 3 * block + 1])
    np.testing.assert_array_equal(online, phi.robustness(signals, time), err_msg=str(phi))


def test_values_are_returned_once_final():
    mon = Monitor(parse("F[0,2](x > 0) & H[0,1](x < 5)"))
    assert len(mon.update([0.0, 1.0], {"x": [1.0, -1.0]})) == 0
    chunk = mon.update(2.5, {"x": -2.0})  # closes the window of t = 0 only
    assert chunk.pairs() == [(0.0, 1.0)]
    assert mon.update(3.5, {"x": 0.0}).pairs() == [(1.0, -1.0)]
    assert mon.finish().pairs() == [(2.5, -0.0), (3.5, 0.0)]
    assert len(mon.finish()) == 0


def test_past_only_formula_is_final_at_once():
    mon = Monitor(parse("H[0,1](x > 0) | x > 3"), dt=0.5)
    assert mon.update(None, {"x": [1.0, 2.0, -1.0]}).pairs() == [(0.0, 1.0), (0.5, 1.0), (1.0, -1.0)]


def test_dt_matches_offline_dt():
    phi = parse("G[0, 0.3](x > 0) & O[0.2, 0.2](x > 1)")
    x = np.sin(np.arange(50) * 0.7)
    mon = Monitor(phi, dt=0.1)
    values = [v for k in range(50) for _, v in mon.update(None, {"x": x[k]})]
    values += [v for _, v in mon.finish()]
    np.testing.assert_array_equal(values, phi.robustness({"x": x}, dt=0.1))


def test_memory_stays_bounded_on_a_long_stream():
    # Unbounded past operators too: they keep a running best, not the stream.
    mon = Monitor(parse("G[0,100](x <= 3 & x >= -3) | (x > 0) S[0, 20] (x < 1) | H(x > -9)"
                        " | (x > 1) S (x < 2) | O[2, inf](x > 5)"))
    rng = np.random.default_rng(0)
    for k in range(30):
        t = np.arange(k * 1000, (k + 1) * 1000, dtype=float)
        mon.update(t, {"x": rng.normal(size=1000) * 2})
        sizes = [len(mon._clock.t)] + [len(n.buf) for n in mon._nodes + mon._leaves]
        assert max(sizes) < 2 * 1024 + 200, sizes  # a window plus the compaction slack


def test_prev_next_rise_fall():
    phi = parse("rise(x > 0) | next(x > 1) & prev(x < 0)")
    x = np.array([1.0, -1.0, 2.0, 3.0, -2.0])
    mon = Monitor(phi)
    assert mon.update([0.0, 1.0], {"x": x[:2]}).pairs() == [(0.0, 1.0)]  # next at 1 waits for 2
    rest = mon.update([2.0, 3.0, 4.0], {"x": x[2:]}).pairs() + mon.finish().pairs()
    np.testing.assert_array_equal([v for _, v in rest], phi.robustness({"x": x})[1:])


def test_unbounded_future_is_refused():
    with pytest.raises(STLError, match=r"bounded future operators: F\[0, inf\].* at 1:10"):
        Monitor(parse("H(x>0) & F(x > 0)"))
    with pytest.raises(STLError, match="U"):
        Monitor(parse("(x > 0) U[1, inf] (y > 0)"))
    Monitor(parse("H(x > 0) & O[2, inf](x > 1) & (x > 0) S (y > 0)"))  # unbounded past is fine


@pytest.mark.parametrize(
    ("time", "signals", "message"),
    [
        ([0.0, 0.0], {"x": [1.0, 2.0]}, "strictly increasing"),
        ([0.0, math.inf], {"x": [1.0, 2.0]}, "finite"),
        ([0.0, 1.0], {"x": [1.0]}, "has 1 samples but time has 2"),
        ([[0.0, 1.0]], {"x": [[1.0, 2.0]]}, "1-D"),
        ([0.0], {"x": ["a"]}, "numbers"),
        ([0.0, 1.0], {"x": [0.0, math.nan]}, "NaN at sample 1"),
    ],
)
def test_bad_input(time, signals, message):
    mon = Monitor(parse("G[0,1](x > 0)"))
    with pytest.raises(TraceError, match=message):
        mon.update(time, signals)
    # A refused block changes nothing: the stream goes on as if it had not been sent.
    first = mon.update([0.0, 1.0, 2.0], {"x": [1.0, -1.0, 2.0]})
    assert first.pairs() + mon.finish().pairs() == [(0.0, -1.0), (1.0, -1.0), (2.0, 2.0)]


def test_time_must_continue_and_names_must_exist():
    mon = Monitor(parse("G[0,1](speed > 0)"))
    mon.update(1.0, {"speed": 1.0})
    with pytest.raises(TraceError, match="after 1.0"):
        mon.update(0.5, {"speed": 1.0})
    with pytest.raises(UnknownNameError, match="unknown signal 'speed'"):
        mon.update(2.0, {"sped": 1.0})
    with pytest.raises(TraceError, match="no dt"):
        mon.update(None, {"speed": 1.0})
    mon.finish()
    with pytest.raises(TraceError, match="finished"):
        mon.update(3.0, {"speed": 1.0})


def test_tolerance_growing_past_a_decided_boundary_is_refused():
    """eps grows with the stream's span; a window closed earlier may then miss a sample."""
    phi = parse("G[0,1](x > 0)")
    time = np.array([0.0, 1.0 + 1e-6, 2.0, 5000.0])  # eps at the end: 5e-6 > 1e-6
    x = np.array([1.0, -1.0, 1.0, 1.0])
    offline = phi.robustness({"x": x}, time)
    assert offline[0] == -1.0  # offline, the sample at 1 + 1e-6 is inside the window of 0
    mon = Monitor(phi)
    assert mon.update(time[:3], {"x": x[:3]}).pairs() == [(0.0, 1.0)]
    with pytest.raises(TraceError, match="within the window tolerance"):
        mon.update(time[3], {"x": x[3]})


# ---------------------------------------------------------------------------------------------
# Signals held between samples (interpolation="previous")
# ---------------------------------------------------------------------------------------------

_CONNECTIVES = (S.Not, S.And, S.Or, S.Implies, S.Iff)


def _pointwise(inner):
    return st.one_of(st.builds(S.Not, inner), *[st.builds(c, inner, inner) for c in _CONNECTIVES[1:]])


def flat_formulas(max_leaves: int = 5) -> st.SearchStrategy[S.Formula]:
    """Boolean combinations of temporal operators over formulas without temporal operators."""
    inner = st.recursive(st.one_of(predicates(), st.sampled_from([S.TrueF(), S.FalseF()])),
                         _pointwise, max_leaves=3)
    unary = [S.Always, S.Eventually, S.Historically, S.Once]
    temporal = st.one_of(
        *[st.builds(op, inner, intervals()) for op in unary],
        *[st.builds(op, inner, inner, intervals()) for op in (S.Until, S.Since)],
    )
    return st.recursive(st.one_of(temporal, inner), _pointwise, max_leaves=max_leaves)


@st.composite
def held_traces(draw):
    """The shared traces, or time stamps with arbitrary spacing (window ends inside pieces)."""
    signals, time = draw(traces(max_len=25))
    if draw(st.booleans()):
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        time = np.cumsum(rng.uniform(0.05, 1.5, size=len(time)))
    return signals, time


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(flat_formulas(), held_traces(), st.lists(st.integers(1, 7), min_size=1, max_size=6))
def test_held_online_equals_offline_dense(phi, trace, sizes):
    phi = bounded(phi)
    signals, time = trace
    stamps, online = run_online(phi, signals, time, sizes, interpolation="previous")
    np.testing.assert_array_equal(stamps, time)
    offline = phi.robustness(signals, time, interpolation="previous")
    np.testing.assert_array_equal(online, offline, err_msg=str(phi))


def test_held_worked_example_and_refusals():
    mon = Monitor(parse("F[1,2](x > 0)"), interpolation="previous")
    chunk = mon.update([0.0, 5.0, 10.0, 15.0], {"x": [1.0, -1.0, 3.0, -2.0]})
    assert chunk.pairs() + mon.finish().pairs() == [(0.0, 1.0), (5.0, -1.0), (10.0, 3.0),
                                                    (15.0, -math.inf)]
    with pytest.raises(STLError, match="'F.*' is inside 'G"):
        Monitor(parse("G[0,1](F[0,1](x > 0))"), interpolation="previous")
    with pytest.raises(STLError, match="counts samples"):
        Monitor(parse("prev(x > 0)"), interpolation="previous")
    with pytest.raises(STLError, match="'samples' or 'previous'"):
        Monitor(parse("x > 0"), interpolation="linear")


# ---------------------------------------------------------------------------------------------
# Intervals of the values not final yet (RoSI)
# ---------------------------------------------------------------------------------------------


def _check_intervals(phi, signals, time, sizes, **kw):
    """Feed in blocks; every interval reported holds the offline value and nests in the last."""
    offline = phi.robustness(signals, time, **kw)
    mon = Monitor(phi, intervals=True, **kw)
    last: dict[float, tuple[float, float]] = {}
    k, s, n = 0, 0, len(time)
    while k < n:
        size = sizes[s % len(sizes)]
        s += 1
        chunk = mon.update(time[k : k + size], {name: v[k : k + size] for name, v in signals.items()})
        k += size
        for t, v in chunk:  # a value that became final lies in its last interval
            if t in last:
                lo, hi = last.pop(t)
                assert lo <= v <= hi, (str(phi), t, lo, v, hi)
        assert chunk.pending is not None
        for t, lo, hi in chunk.pending.triples():
            want = offline[int(np.searchsorted(time, t))]
            assert lo <= want <= hi, (str(phi), t, lo, want, hi)
            if t in last:
                plo, phi_ = last[t]
                assert plo <= lo and hi <= phi_, (str(phi), t, (plo, phi_), (lo, hi))
            last[t] = (lo, hi)
    mon.finish()
    assert len(mon.intervals()) == 0


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas(max_leaves=6, extended=True), traces(max_len=25),
       st.lists(st.integers(1, 5), min_size=1, max_size=4))
def test_intervals_hold_the_final_value_and_shrink(phi, trace, sizes):
    _check_intervals(bounded(phi), *trace, sizes)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(flat_formulas(), held_traces(), st.lists(st.integers(1, 5), min_size=1, max_size=4))
def test_held_intervals_hold_the_final_value_and_shrink(phi, trace, sizes):
    _check_intervals(bounded(phi), *trace, sizes, interpolation="previous")


def test_a_violation_is_flagged_as_soon_as_it_is_certain():
    mon = Monitor(parse("G[0,100](x <= 3 & x >= -3)"), intervals=True)
    for k, x in enumerate([0.0, 1.0, 2.5, 4.0]):
        chunk = mon.update(float(k), {"x": x})
        assert len(chunk) == 0  # nothing final before t = 100
    assert chunk.pending.violated.tolist() == [True, True, True, True]
    assert chunk.pending.upper.tolist() == [-1.0] * 4
    reach = Monitor(parse("F[0,5](x > 1)"))
    reach.update([0.0, 1.0], {"x": [0.0, 2.0]})
    assert reach.intervals().satisfied.tolist() == [True, True]
    assert reach.intervals().triples() == [(0.0, 1.0, math.inf), (1.0, 1.0, math.inf)]


def _shrink(node: S.Node, by: float) -> S.Node:
    """``node`` with the upper bound of its outermost future operators lowered by ``by``."""
    if isinstance(node, (S.Always, S.Eventually, S.Until)):
        return dataclasses.replace(node, interval=S.Interval(node.interval.lo, node.interval.hi - by))
    changes = {f.name: _shrink(getattr(node, f.name), by) for f in dataclasses.fields(node)
               if isinstance(getattr(node, f.name), S.Node)}
    return dataclasses.replace(node, **changes) if changes else node


@pytest.mark.skipif(P.peer_missing("stlrom") is not None, reason=str(P.peer_missing("stlrom")))
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from([S.Always, S.Eventually]), predicates(), st.integers(0, 4), st.integers(1, 5),
       traces(min_len=2, max_len=20, uniform=True))
def test_intervals_equal_stlrom_online_bounds(op, pred, a, width, trace):
    """stlrom's ``get_online_rob`` (its RoSI ``[lower, upper]``) on every pending sample.

    Comparable on one ``G``/``F`` of a predicate, time ``0, 1, 2...``: stlrom's point
    evaluations read ``[t + a, t + b)``, which on that grid is our ``[a, b - 0.5]``
    (``docs/online.md``, "The peers' online modes"); it writes infinity as ``+-10000``.
    Before a window has a sample, stlrom bounds ``G`` by ``[-10000, -10000]``, which the final
    value need not lie in (ours: ``[-inf, inf]``): only windows that have started are compared.
    Conjunctions of such operators differ (stlrom's upper bound is looser or reads the held
    signal differently); its until can crash it. Both are left out.
    """
    import stlrom

    signals, _ = trace
    phi = op(pred, S.Interval(float(a), float(a + width)))
    driver = stlrom.STLDriver()
    assert driver.parse_string(f"signal x, y, z\nphi := {P.to_stlrom(phi, span=100.0)}\n")
    driver.set_interpol("PREVIOUS")
    mon = Monitor(_shrink(phi, 0.5), intervals=True)
    n = len(signals["x"])
    for k in range(n):
        row = {name: float(v[k]) for name, v in signals.items()}
        driver.add_sample([float(k), row["x"], row["y"], row["z"]])
        for t, lo, hi in mon.update(float(k), row).pending.triples():
            if t + a > k:
                continue
            _, theirs_lo, theirs_hi = driver.get_online_rob("phi", t)
            big = [math.copysign(math.inf, v) if abs(v) >= 1e4 else v for v in (theirs_lo, theirs_hi)]
            assert (lo, hi) == tuple(big), (str(phi), k, t)
