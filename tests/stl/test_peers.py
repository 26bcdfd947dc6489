"""Differential tests against the peer monitors rtamt and stlrom (see ``docs/peers.md``).

What is compared, and why:

* **rtamt** (offline discrete time): every sample, on uniformly sampled traces with interval
  bounds that are multiples of ``dt``. rtamt pads the trace end with +-inf, which is exactly our
  clipping with ``min/max`` of an empty window = +-inf, so nothing needs masking. Its until and
  since drop the left operand at the instant the right one holds, and its iff is ``-|a-b|``:
  the adapter rewrites both (``tests/stl/_peers.py``), and fixed cases below pin the differences.
* **stlrom** (dense time, piecewise-constant interpolation): the samples where no window is empty
  at any level of nesting (:func:`nonempty_mask`): there stlrom holds the last value it has
  instead of +-inf. Future operators only (stlrom has no past ones), intervals on the sample
  grid, and until only where stlrom 0.3.0 does not crash (top level, whole-trace evaluation).

"Ours" is both the NumPy backend and the naive reference (``tests/stl/reference.py``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stl import parse
from stl import syntax as S
from tests.stl import _peers as P
from tests.stl import reference
from tests.stl.strategies import formulas, predicates, traces

RTAMT_MISSING = P.peer_missing("rtamt")
STLROM_MISSING = P.peer_missing("stlrom")
needs_rtamt = pytest.mark.skipif(RTAMT_MISSING is not None, reason=str(RTAMT_MISSING))
needs_stlrom = pytest.mark.skipif(STLROM_MISSING is not None, reason=str(STLROM_MISSING))

_SETTINGS = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


def _ours(phi: S.Formula, signals, time) -> np.ndarray:
    """Our NumPy backend, checked against the naive reference on the way."""
    fast = np.asarray(phi.robustness(signals, time), dtype=float)
    naive = np.asarray(reference.robustness(phi, signals, time), dtype=float)
    np.testing.assert_allclose(fast, naive, rtol=1e-9, atol=1e-9)
    return fast


def _uniform(signals_time):
    signals, time = signals_time
    return signals, np.arange(len(time)) * 0.5


def _close(ours: np.ndarray, peer: np.ndarray, mask: np.ndarray, text: str) -> None:
    ours, peer = ours[mask], peer[mask]
    same_inf = np.isinf(ours) & (ours == peer)
    ok = same_inf | np.isclose(ours, peer, rtol=1e-9, atol=1e-9)
    assert ok.all(), f"{text}\nours={ours.tolist()}\npeer={peer.tolist()}"


# ---------------------------------------------------------------------------------------------
# rtamt
# ---------------------------------------------------------------------------------------------


@needs_rtamt
@_SETTINGS
@given(phi=formulas(max_leaves=5, constants=False, equality=True), tr=traces(min_len=2, max_len=20))
def test_rtamt_matches_on_every_sample(phi, tr):
    signals, time = _uniform(tr)
    text = P.to_rtamt(phi, dt=0.5)
    _close(_ours(phi, signals, time), P.rtamt_robustness(phi, signals, time), np.ones(len(time), bool), text)


def _rtamt_has(phi: S.Formula) -> bool:
    """No function rtamt lacks (it has sqrt, exp and pow, not log, min or max)."""
    return not any(getattr(n, "name", None) in ("log", "min", "max") for n in phi.walk()
                   if isinstance(n, (S.Func, S.Func2)))


@needs_rtamt
@_SETTINGS
@given(phi=formulas(max_leaves=4, constants=False, extended=True).filter(_rtamt_has),
       tr=traces(min_len=2, max_len=15))
def test_rtamt_matches_extended_operators(phi, tr):
    """prev, next, rise, fall, xor (spelt out) and sqrt, exp, pow against rtamt (issue 13)."""
    signals, time = _uniform(tr)
    text = P.to_rtamt(phi, dt=0.5)
    _close(_ours(phi, signals, time), P.rtamt_robustness(phi, signals, time), np.ones(len(time), bool), text)


@needs_rtamt
@_SETTINGS
@given(phi=formulas(max_leaves=3, constants=False, until=False, value_steps=True),
       tr=traces(min_len=2, max_len=15))
def test_rtamt_matches_value_steps(phi, tr):
    """prev/next of values inside expressions (rtamt's "prev x") against rtamt. Where ours is
    NaN (inf - inf past the trace) rtamt's Python min/max may drop the NaN: not compared. No
    until/since: with a NaN operand their fast algorithms spread the NaN further than the
    reference does (docs/semantics.md), which `_ours` would report before rtamt is asked."""
    signals, time = _uniform(tr)
    ours, peer = _ours(phi, signals, time), P.rtamt_robustness(phi, signals, time)
    _close(ours, peer, ~np.isnan(ours), P.to_rtamt(phi, dt=0.5))


@needs_rtamt
def test_rtamt_xor_is_not_sign_correct():
    """rtamt's xor is |a - b|; ours is max(min(a, -b), min(-a, b)) = !(a <-> b). Where exactly
    one operand holds (opposite signs) rtamt gives |a| + |b| and we give min(|a|, |b|); where
    both or neither hold rtamt still gives ||a| - |b|| >= 0, we give -min(|a|, |b|) <= 0."""
    phi, signals, time = parse("x > 2 xor y > 0"), {"x": _X, "y": _Y}, np.arange(8.0)
    peer = P.rtamt_robustness(phi, signals, time, spec_text="(x > 2) xor (y > 0)")
    a, b = _X - 2, _Y
    assert peer.tolist() == np.abs(a - b).tolist()
    ours = _ours(phi, signals, time)
    opposite = np.sign(a) * np.sign(b) < 0
    np.testing.assert_array_equal(ours[opposite], np.minimum(np.abs(a), np.abs(b))[opposite])
    np.testing.assert_array_equal(peer[opposite], (np.abs(a) + np.abs(b))[opposite])
    same = np.sign(a) * np.sign(b) > 0
    np.testing.assert_array_equal(ours[same], -np.minimum(np.abs(a), np.abs(b))[same])
    assert (peer[same] >= 0).all() and same.any()


RTAMT_FIXED = [
    # (our formula, the same in rtamt's own syntax, x, y): each line is exact on every sample.
    ("G[0,2](x > 0)", "always[0,2](x > 0)", None),
    ("F[1,3](x > 0)", "eventually[1,3](x > 0)", None),  # the last sample: empty window, -inf
    ("H[0,2](x > 0)", "historically[0,2](x > 0)", None),
    ("O[1,2](x > 0)", "once[1,2](x > 0)", None),  # the first sample: empty window, -inf
    # Our inclusive until is rtamt's until with "left and right" on the right:
    ("(x > 3) U[0,2] (y > 0)", "(x > 3) until[0,2] ((x > 3) and (y > 0))", None),
    ("(x > 3) U (y > 0)", "(x > 3) until ((x > 3) and (y > 0))", None),
    ("(x > 3) S[1,2] (y > 0)", "(x > 3) since[1,2] ((x > 3) and (y > 0))", None),
    # The same formulas spelt naively differ (rtamt does not take x > 3 at the instant y > 0):
    ("(x > 3) U[0,2] (y > 0)", "(x > 3) until[0,2] (y > 0)", [-1.0, -1.0, 2.0, -1.0, 2.0, 3.0, 3.0, -1.0]),
    ("(x > 3) S[0,2] (y > 0)", "(x > 3) since[0,2] (y > 0)", [-1.0, -1.0, 2.0, -1.0, -1.0, -1.0, 3.0, 3.0]),
    # Issue 13's operators, in rtamt's own spelling (prev/next: +inf past the trace in both).
    ("prev(x > 2)", "prev(x > 2)", None),
    ("next(x > 2)", "next(x > 2)", None),
    ("rise(x > 2)", "rise(x > 2)", None),
    ("fall(y > 0)", "fall(y > 0)", None),
    ("sqrt(x) + pow(y, 2) > exp(y)", "sqrt(x) + pow(y, 2) > exp(y)", None),
    ("sqrt(x) + y ** 2 > exp(y)", "sqrt(x) + pow(y, 2) > exp(y)", None),  # rtamt has no **
    # prev/next of values; rtamt needs the parentheses: it reads "prev(x) <= 1" as "prev(x <= 1)".
    ("x - prev(x) <= 0.5", "(x - (prev(x))) <= 0.5", None),
    ("next(x) - x >= 1", "((next(x)) - x) >= 1", None),
    ("abs(y - prev(y)) < 2 & G[0,2](x - prev(x) < 3)",
     "(abs(y - (prev(y))) < 2) and (always[0,2]((x - (prev(x))) < 3))", None),
    # rtamt's iff is -|a - b|, not min(max(-a, b), max(a, -b)):
    ("(x > 0) <-> (y > 0)", "(x > 0) iff (y > 0)", [-4.0, -2.0, -2.0, -2.0, -6.0, -10.0, -1.0, -7.0]),
]
_X = np.array([3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0])
_Y = np.array([-1.0, -1.0, 2.0, -1.0, -1.0, -1.0, 3.0, -1.0])


@needs_rtamt
@pytest.mark.parametrize(("ours", "theirs", "expected"), RTAMT_FIXED)
def test_rtamt_fixed(ours, theirs, expected):
    phi, signals, time = parse(ours), {"x": _X, "y": _Y}, np.arange(8.0)
    peer = P.rtamt_robustness(phi, signals, time, spec_text=theirs)
    if expected is None:
        _close(_ours(phi, signals, time), peer, np.ones(8, bool), theirs)
    else:
        assert peer.tolist() == expected
        assert not np.allclose(_ours(phi, signals, time), peer)


@needs_rtamt
def test_rtamt_counts_windows_in_samples_not_time():
    """rtamt ignores time stamps: [0,2] is 2 samples of the 1 s default period, whatever dt."""
    phi = parse("G[0,2](x > 0)")
    spaced = P.rtamt_robustness(phi, {"x": _X}, np.arange(8.0) * 0.5, spec_text="always[0,2](x > 0)")
    assert spaced.tolist() == _ours(phi, {"x": _X}, np.arange(8.0)).tolist()
    with pytest.raises(P.PeerUnsupported, match="uniformly"):
        P.rtamt_robustness(phi, {"x": _X[:3]}, np.array([0.0, 1.0, 3.0]))


# ---------------------------------------------------------------------------------------------
# stlrom
# ---------------------------------------------------------------------------------------------


def _stlrom_compare(phi, signals, time):
    try:
        peer = P.stlrom_robustness(phi, signals, time)
    except P.PeerUnsupported as exc:
        assume(False)
        raise AssertionError("unreachable") from exc
    mask = P.interior_mask(phi, time, open_end=True) & ~np.isnan(peer)
    _close(_ours(phi, signals, time), peer, mask, P.to_stlrom(phi, span=float(time[-1] - time[0])))
    return mask


@needs_stlrom
@_SETTINGS
@given(
    phi=formulas(max_leaves=5, past=False, until=False, constants=False, equality=True),
    tr=traces(max_len=20),
)
def test_stlrom_matches_where_no_window_is_empty(phi, tr):
    signals, time = _uniform(tr)
    _stlrom_compare(phi, signals, time)


# Temporal-free operands: the only untils stlrom 0.3.0 evaluates without crashing.
_boolean = st.recursive(
    predicates(),
    lambda inner: st.one_of(
        st.builds(S.Not, inner), st.builds(S.And, inner, inner), st.builds(S.Or, inner, inner)
    ),
    max_leaves=3,
)


@needs_stlrom
@settings(max_examples=40, deadline=None)
@given(
    left=_boolean,
    right=_boolean,
    lo=st.sampled_from([0.0, 0.5, 1.0, 2.0]),
    width=st.sampled_from([0.0, 0.5, 1.5, 3.0]),
    tr=traces(min_len=10, max_len=20),
)
def test_stlrom_until_is_inclusive_like_ours(left, right, lo, width, tr):
    """stlrom's until is Donzé-Maler's (left taken at the instant right holds), like ours."""
    signals, time = _uniform(tr)
    phi = S.Until(left, right, S.Interval(lo, lo + width))
    _stlrom_compare(phi, signals, time)


@needs_stlrom
def test_stlrom_pointwise_equals_whole_signal():
    phi = parse("G[0,2](F[1,2](x > 4)) | !(x < 2)")
    signals = {"x": _X}
    whole = P.stlrom_robustness(phi, signals)
    points = P.stlrom_robustness(phi, signals, method="pointwise")
    assert whole.tolist() == points.tolist()


@needs_stlrom
def test_stlrom_holds_the_last_value_where_our_window_is_empty():
    phi = parse("F[1,3](x > 0)")
    peer = P.stlrom_robustness(phi, {"x": _X})
    ours = _ours(phi, {"x": _X}, np.arange(8.0))
    assert P.nonempty_mask(phi, np.arange(8.0)).tolist() == [True] * 7 + [False]
    assert ours[-1] == -math.inf and peer[-1] == 6.0  # stlrom: x[7] held past the end
    assert ours[:-1].tolist() == peer[:-1].tolist()


@needs_stlrom
def test_stlrom_refuses_the_untils_that_crash_it():
    nested = parse("F[0,2]((x > 3) U[0,2] (y > 0))")
    with pytest.raises(P.PeerUnsupported, match="crash"):
        P.stlrom_robustness(nested, {"x": _X, "y": _Y})
    with pytest.raises(P.PeerUnsupported, match="crash"):
        P.stlrom_robustness(parse("G[1,2](x > 0) U[0,1] (y > 0)"), {"x": _X, "y": _Y})
    with pytest.raises(P.PeerUnsupported, match="crash"):
        P.stlrom_robustness(parse("(x > 3) U[0,2] (y > 0)"), {"x": _X, "y": _Y}, method="pointwise")


@needs_stlrom
def test_stlrom_rejects_past_operators():
    with pytest.raises(P.PeerUnsupported, match="Historically"):
        P.to_stlrom(parse("H[0,1](x > 0)"), span=5.0)


# ---------------------------------------------------------------------------------------------
# The adapters' own helpers
# ---------------------------------------------------------------------------------------------


def test_nonempty_mask_follows_nesting():
    p = S.Compare(">", S.Var("x"), S.Const(0.0))
    time = np.arange(6.0)
    assert P.nonempty_mask(S.Once(p, S.Interval(1.0, 2.0)), time).tolist() == [False] + [True] * 5
    until = S.Until(p, S.Eventually(p, S.Interval(2.0, 2.0)), S.Interval(0.0, 1.0))
    assert P.nonempty_mask(until, time).tolist() == [True] * 3 + [False] * 3


def test_renderers_rewrite_what_peers_spell_differently():
    assert P.to_rtamt(parse("G[1, inf](x > 0)"), dt=0.5) == "always[2,2](always(x > 0))"
    assert P.to_rtamt(parse("-x > 0")) == "(0 - x) > 0"
    assert P.to_stlrom(parse("x == 1"), span=3.0) == "(x[t] < 1) and (x[t] > 1)"
    assert P.to_stlrom(parse("F[1, inf](x >= -2)"), span=3.0) == "ev_[1,5] ((x[t] > (-2)))"
    with pytest.raises(P.PeerUnsupported, match="multiple"):
        P.to_rtamt(parse("G[0, 0.7](x > 0)"), dt=0.5)
