"""Window geometry and the O(n) kernels of ``stl.backends._windows``, against naive loops."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stl import syntax as S
from stl.backends import _windows as W
from tests.stl import reference

SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _naive(x: np.ndarray, lo, hi, op, fill) -> np.ndarray:
    out = np.full(x.shape, fill)
    for i in range(x.shape[-1]):
        if lo[i] <= hi[i]:
            out[..., i] = op.reduce(x[..., lo[i] : hi[i] + 1], axis=-1)
    return out


@st.composite
def monotone_windows(draw, max_len: int = 60):
    """``(x [B, T], lo, hi)``: random non-decreasing bounds (some windows empty, some clipped)."""
    n = draw(st.integers(1, max_len))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    kind = draw(st.sampled_from(["random", "offsets", "suffix", "prefix", "long"]))
    idx = np.arange(n)
    if kind == "random":
        lo = np.minimum(np.sort(rng.integers(0, n + 1, n)), n)
        hi = np.sort(rng.integers(-1, n, n))
    elif kind == "offsets":
        c = int(rng.integers(-n - 3, n + 3))
        e = c + int(rng.integers(-2, 2 * n + 3))
        lo, hi = np.clip(idx + c, 0, n), np.clip(idx + e, -1, n - 1)
    elif kind == "suffix":
        lo, hi = np.minimum(np.sort(rng.integers(0, n + 1, n)), n), np.full(n, n - 1)
    elif kind == "prefix":
        lo, hi = np.zeros(n, np.int64), np.sort(rng.integers(-1, n, n))
    else:  # windows longer than the trace, with jitter: the sparse table's upper levels
        lo = np.maximum(idx - int(rng.integers(0, 3)) * rng.integers(0, 2, n), 0)
        lo = np.maximum.accumulate(lo)
        hi = np.full(n, n - 1)
        hi[: n // 2] = np.maximum.accumulate(rng.integers(n // 2, n, n // 2)) if n >= 2 else hi[: n // 2]
    batch = draw(st.sampled_from([(), (2,), (2, 3)]))
    x = rng.integers(-5, 6, size=batch + (n,)).astype(np.float64)
    return x, lo.astype(np.int64), hi.astype(np.int64)


@SETTINGS
@given(monotone_windows())
def test_sliding_min_max(case):
    x, lo, hi = case
    np.testing.assert_array_equal(W.sliding_min(x, lo, hi), _naive(x, lo, hi, np.minimum, math.inf))
    np.testing.assert_array_equal(W.sliding_max(x, lo, hi), _naive(x, lo, hi, np.maximum, -math.inf))


@SETTINGS
@given(st.integers(1, 50), st.integers(-60, 60), st.integers(-5, 120), st.integers(0, 2**32 - 1))
def test_sliding_offsets(n, c, width, seed):
    x = np.random.default_rng(seed).normal(size=(2, n))
    e = c + width - 1
    idx = np.arange(n)
    lo, hi = np.clip(idx + c, 0, n), np.clip(idx + e, -1, n - 1)
    for op, fill in ((np.minimum, math.inf), (np.maximum, -math.inf)):
        np.testing.assert_array_equal(W.sliding_offsets(x, c, e, op, fill), _naive(x, lo, hi, op, fill))


@pytest.mark.parametrize("chunk", [1, 7, 64])
def test_doubling_chunks(monkeypatch, chunk):
    """Chunked doubling (tiny chunks here) equals the naive windows, clipped at both ends."""
    monkeypatch.setattr(W, "_CHUNK", chunk)
    rng = np.random.default_rng(chunk)
    for n, c, e in [(200, 0, 20), (200, -50, 0), (200, -7, 13), (150, 3, 40), (90, -100, 100)]:
        x = rng.integers(-9, 9, size=(3, n)).astype(np.float64)
        idx = np.arange(n)
        lo, hi = np.clip(idx + c, 0, n), np.clip(idx + e, -1, n - 1)
        for op, fill in ((np.minimum, math.inf), (np.maximum, -math.inf)):
            got = W._doubling(x, c, e, op, fill)
            np.testing.assert_array_equal(got, _naive(x, lo, hi, op, fill))


def test_wide_windows_use_van_herk():
    x = np.random.default_rng(0).normal(size=(1, 70_000))
    got = W.sliding_offsets(x, 0, 66_000, np.minimum, math.inf)
    assert got[0, 0] == x[0, :66_001].min() and got[0, -1] == x[0, -1]
    np.testing.assert_array_equal(got, W._van_herk(x, 0, 66_001, np.minimum, math.inf))


def test_sparse_table_direct():
    """Windows that are not constant offsets, with lengths at every power-of-two boundary."""
    rng = np.random.default_rng(3)
    n = 300
    x = rng.normal(size=(2, n))
    lengths = rng.integers(0, 130, n)
    lo = np.arange(n)
    hi = lo + lengths - 1
    hi = np.minimum(hi, n - 1)
    for op, fill in ((np.minimum, math.inf), (np.maximum, -math.inf)):
        np.testing.assert_array_equal(W._sparse_table(x, lo, hi, op, fill), _naive(x, lo, hi, op, fill))


def test_long_window_and_single_sample():
    x = np.array([[4.0, -1.0, 2.0]])
    assert W.sliding_offsets(x, 0, 10**9, np.minimum, math.inf).tolist() == [[-1.0, -1.0, 2.0]]
    assert W.sliding_offsets(x, -(10**9), 0, np.maximum, -math.inf).tolist() == [[4.0, 4.0, 4.0]]
    one = np.array([7.0])
    assert W.sliding_min(one, np.array([0]), np.array([0])).tolist() == [7.0]
    assert W.sliding_max(one, np.array([1]), np.array([0])).tolist() == [-math.inf]
    lo, hi = W.window_bounds(np.array([0.0]), 0.0, 5.0, past=False)
    assert (lo.tolist(), hi.tolist()) == ([0], [0])
    lo, hi = W.window_bounds(np.array([0.0]), 1.0, 5.0, past=True)
    assert lo[0] > hi[0]


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------

_times = st.one_of(
    st.builds(lambda n, dt, t0: t0 + np.arange(n) * dt, st.integers(1, 40),
              st.sampled_from([0.1, 0.25, 0.5, 1.0, 1e-3, 3.0]), st.sampled_from([0.0, 5.0, 1e6])),
    st.builds(lambda steps: np.cumsum(steps) - steps[0],
              st.lists(st.sampled_from([0.1, 0.25, 0.5, 1.0, 1.3]), min_size=1, max_size=40).map(np.array)),
)
_bound = st.sampled_from([0.0, 0.1, 0.25, 0.3, 0.5, 0.7, 1.0, 2.0, 3.0, 10.0, 1e9])


@SETTINGS
@given(_times, _bound, _bound, st.booleans(), st.booleans())
def test_window_bounds_match_definition(time, a, width, unbounded, past):
    b = math.inf if unbounded else a + width
    lo, hi = W.window_bounds(time, a, b, past)
    assert lo.dtype == np.int64 and hi.dtype == np.int64
    assert np.all(np.diff(lo) >= 0) and np.all(np.diff(hi) >= 0)
    iv = S.Interval(a, b)
    for i in range(len(time)):
        members = reference.window(list(time), i, iv, past)
        got = list(range(lo[i], hi[i] + 1))
        assert got == members, (i, a, b, past)


@SETTINGS
@given(_times, _bound, _bound, st.booleans())
def test_sample_window_is_exact(time, a, width, past):
    """Closed form and binary search agree whenever the closed form is offered."""
    b = a + width
    offsets = W.sample_window(time, a, b, past)
    if offsets is None:
        return
    ka, kb = offsets
    n = len(time)
    idx = np.arange(n)
    lo, hi = (np.maximum(idx - kb, 0), np.minimum(idx - ka, idx)) if past else (
        np.minimum(idx + ka, n), np.minimum(idx + kb, n - 1))
    for i in range(n):
        members = reference.window(list(time), i, S.Interval(a, b), past)
        assert list(range(lo[i], hi[i] + 1)) == members


_dt = st.sampled_from([1.0, 0.1, 0.05, 1 / 3, 0.01, 2.5, 1e-3, 7.0])


@SETTINGS
@given(st.integers(1, 300), _dt, st.integers(0, 305), st.integers(0, 305),
       st.sampled_from([0.0, 1.0, -1.0, 1 - 1e-7, -(1 - 1e-7), 0.5]), st.booleans(), st.booleans())
def test_uniform_window_equals_sample_window(n, dt, ka, kb, nudge, unbounded, past):
    """The O(1) proof for arange(n) * dt never disagrees with the O(T) check, even with window
    edges exactly at, or within round-off of, the tolerance around a sample."""
    eps = 1e-9 * (n - 1) * dt
    a = max(0.0, ka * dt + nudge * eps)
    b = math.inf if unbounded else max(a, kb * dt - nudge * eps)
    expected = W.sample_window(np.arange(n) * dt, a, b, past)
    assert W.uniform_window(n, dt, a, b, past) == expected


def test_uniform_time_uses_closed_form():
    t = np.arange(1000) * 0.1  # round-off in i * 0.1 must not defeat detection
    assert W.sample_window(t, 0.3, 0.7, past=False) == (3, 7)
    assert W.sample_window(t, 0.3, 0.7, past=True) == (3, 7)
    assert W.sample_window(t, 0.0, math.inf, past=False) == (0, 999)
    assert W.sample_window(t, 0.0, 1e12, past=True) == (0, 999)
    jitter = t + np.where(np.arange(1000) % 7 == 3, 0.04, 0.0)
    assert W.sample_window(jitter, 0.3, 0.7, past=False) is None


def test_tolerance_scales_with_time():
    assert W.time_tolerance(np.array([0.0])) == 0.0
    assert W.time_tolerance(np.array([1e6, 1e6 + 1])) == pytest.approx(1e-9 * (1e6 + 1))


# ---------------------------------------------------------------------------------------------
# Unbounded until / since (the clamp-map scan)
# ---------------------------------------------------------------------------------------------


def _until_naive(phi, psi):
    """max over j >= i of min(psi[j], min phi[i..j]), with a running min over j (O(n^2))."""
    n = len(phi)
    out = []
    for i in range(n):
        best, run = -math.inf, math.inf
        for j in range(i, n):
            run = min(run, phi[j])
            best = max(best, min(psi[j], run))
        out.append(best)
    return out


def _since_naive(phi, psi):
    return _until_naive(phi[::-1], psi[::-1])[::-1]


@pytest.mark.parametrize("n", [1, 2, 15, 16, 17, 255, 256, 257, 700])
def test_unbounded_scans(n):
    rng = np.random.default_rng(n)
    phi = rng.integers(-4, 5, size=(2, n)).astype(float)
    psi = rng.integers(-4, 5, size=(2, n)).astype(float)
    phi[0, ::5] = math.inf  # constants mixed in
    psi[1, ::3] = -math.inf
    u, s = W.until_unbounded(phi, psi), W.since_unbounded(phi, psi)
    assert u.shape == s.shape == (2, n)
    for k in range(2):
        np.testing.assert_array_equal(u[k], _until_naive(phi[k], psi[k]))
        np.testing.assert_array_equal(s[k], _since_naive(phi[k], psi[k]))


def test_unbounded_scan_broadcasts():
    phi = np.array([2.0, 1.0, 3.0])
    psi = np.array([[-1.0, 0.0, 5.0], [9.0, 9.0, 9.0]])
    assert W.until_unbounded(phi, psi).tolist() == [[1.0, 1.0, 3.0], [2.0, 1.0, 3.0]]
