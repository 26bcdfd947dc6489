"""Window geometry and O(n) windowed min/max kernels, shared by the STL backends.

Geometry (backend-neutral, used by the NumPy and the torch backend alike):

* :func:`time_tolerance` — the ``eps`` of ``docs/semantics.md``;
* :func:`window_bounds` — inclusive index bounds ``lo[i] .. hi[i]`` of the window of every sample;
* :func:`sample_window` — the same window as constant sample offsets ``(ka, kb)`` when the
  sampling makes that exact (uniform time), so that kernels can use fixed-width algorithms.

The future window of sample ``i`` for the interval ``[a, b]`` holds the samples ``j >= i`` with
``time[j] >= (time[i] + a) - eps`` and ``time[j] <= (time[i] + b) + eps``; the past window holds the
samples ``j <= i`` with ``time[j] >= (time[i] - b) - eps`` and ``time[j] <= (time[i] - a) + eps``.
Either may be empty (``lo > hi``). Because time is increasing, ``lo`` and ``hi`` are
non-decreasing in ``i`` (monotone windows).

Kernels (NumPy): :func:`sliding_min` / :func:`sliding_max` over windows ``[lo[i], hi[i]]`` along
the last axis, any leading batch dimensions, ``+inf`` / ``-inf`` for empty windows:

* constant-offset windows (uniform time): van Herk / Gil-Werman, O(T) whatever the width;
* windows that reach the end (or the start) of the trace: one suffix (prefix) accumulate, O(T);
* any other windows (non-uniform time): sparse-table doubling, O(T log w) for width ``w``.

:func:`until_unbounded` / :func:`since_unbounded` compute the unbounded until/since recursions
with a blocked scan of clamp maps (O(T) work, O(sqrt T) Python steps).

Example:
    >>> import numpy as np
    >>> t = np.arange(5) * 0.5
    >>> lo, hi = window_bounds(t, 0.0, 1.0, past=False)
    >>> lo.tolist(), hi.tolist()
    ([0, 1, 2, 3, 4], [2, 3, 4, 4, 4])
    >>> sample_window(t, 0.0, 1.0, past=False)
    (0, 2)
    >>> sliding_max(np.array([0.0, 3.0, 1.0, 2.0, -1.0]), lo, hi).tolist()
    [3.0, 3.0, 2.0, 2.0, -1.0]
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "grid_period",
    "range_reduce",
    "sample_window",
    "since_unbounded",
    "sliding_max",
    "sliding_min",
    "time_tolerance",
    "uniform_window",
    "until_unbounded",
    "window_bounds",
]

_RTOL = 1e-9


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------


def time_tolerance(time: np.ndarray) -> float:
    """The window tolerance ``eps = 1e-9 * max(|time[0]|, |time[-1]|, time[-1] - time[0])``.

    Round-off in ``i * dt`` is relative to the magnitude of the time stamps, so the tolerance scales
    with them; it is far below any sampling period a trace can have.

    Args:
        time: strictly increasing time stamps, shape ``[T]`` (``T >= 1``).

    Returns:
        ``eps >= 0`` as a Python float.

    Example:
        >>> time_tolerance(np.array([0.0, 0.5, 1.0]))
        1e-09
    """
    t0, t1 = float(time[0]), float(time[-1])
    return _RTOL * max(abs(t0), abs(t1), t1 - t0)


def _targets(time: np.ndarray, a: float, b: float, past: bool, eps: float):
    """Lower and upper time targets of every window (``None`` for an unbounded side).

    The float operations are exactly those of ``docs/semantics.md`` (and of the reference).
    """
    def shifted(delta: float, tol: float) -> np.ndarray:
        out = time + delta
        out += tol  # in place: the same two roundings as (time[i] + delta) + tol
        return out

    if past:
        low = None if math.isinf(b) else shifted(-b, -eps)
        high = shifted(-a, eps)
    else:
        low = shifted(a, -eps)
        high = None if math.isinf(b) else shifted(b, eps)
    return low, high


def window_bounds(
    time: np.ndarray, a: float, b: float, past: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Inclusive index bounds of the window ``[a, b]`` (future or past) of every sample.

    Uses the closed form of :func:`sample_window` when the sampling allows it, binary search
    otherwise; both give exactly the windows defined in ``docs/semantics.md``.

    Args:
        time: strictly increasing, finite time stamps, shape ``[T]``.
        a: window start, ``0 <= a`` (finite).
        b: window end, ``a <= b`` (may be ``inf``).
        past: ``False`` for ``[t + a, t + b]`` (G, F, U), ``True`` for ``[t - b, t - a]`` (H, O, S).

    Returns:
        ``(lo, hi)``, two ``int64`` arrays of shape ``[T]``; the window of sample ``i`` is
        ``lo[i] .. hi[i]`` inclusive, empty when ``lo[i] > hi[i]``. Both are non-decreasing,
        ``0 <= lo <= T`` and ``-1 <= hi <= T - 1``; future windows start at ``i`` or later, past
        windows end at ``i`` or earlier.

    Example:
        >>> lo, hi = window_bounds(np.array([0.0, 1.0, 2.5, 3.0]), 1.0, 2.0, past=True)
        >>> lo.tolist(), hi.tolist()
        ([0, 0, 1, 1], [-1, 0, 1, 1])
    """
    time = np.asarray(time, dtype=np.float64)
    n = time.shape[0]
    offsets = sample_window(time, a, b, past)
    idx = np.arange(n, dtype=np.int64)
    if offsets is not None:
        ka, kb = offsets
        if past:
            return np.maximum(idx - kb, 0), idx - ka
        return np.minimum(idx + ka, n), np.minimum(idx + kb, n - 1)
    low, high = _targets(time, a, b, past, time_tolerance(time))
    lo = np.zeros(n, np.int64) if low is None else np.searchsorted(time, low, "left")
    hi = np.full(n, n - 1, np.int64) if high is None else np.searchsorted(time, high, "right") - 1
    lo, hi = lo.astype(np.int64), hi.astype(np.int64)
    # Samples closer together than eps could otherwise pull sample i-1 into a future window.
    if past:
        hi = np.minimum(hi, idx)
    else:
        lo = np.maximum(lo, idx)
    return lo, hi


def sample_window(time: np.ndarray, a: float, b: float, past: bool) -> tuple[int, int] | None:
    """The window ``[a, b]`` as constant sample offsets, if the sampling makes that exact.

    For uniformly sampled time (period ``dt``) the window of sample ``i`` is, in samples,
    ``[i + ka, i + kb]`` (future) or ``[i - kb, i - ka]`` (past), clipped to the trace. The guess
    ``ka = ceil((a - eps) / dt)``, ``kb = floor((b + eps) / dt)`` is checked against the exact
    definition with O(T) vectorised comparisons, so the answer never differs from
    :func:`window_bounds`' binary search.

    Args:
        time: strictly increasing time stamps, shape ``[T]``.
        a, b: the interval, ``0 <= a <= b`` (``b`` may be ``inf``).
        past: past window (``True``) or future window (``False``).

    Returns:
        ``(ka, kb)`` with ``0 <= ka <= T`` and ``kb <= T - 1`` (``kb = T - 1`` stands for "to the end
        of the trace"), or ``None`` when the windows are not constant offsets (non-uniform time).

    Example:
        >>> sample_window(np.arange(10) * 0.1, 0.2, 0.5, past=False)
        (2, 5)
        >>> sample_window(np.array([0.0, 1.0, 3.0, 4.0]), 0.0, 1.0, past=False) is None
        True
    """
    time = np.asarray(time, dtype=np.float64)
    n = time.shape[0]
    if n < 2:
        return None
    eps = time_tolerance(time)
    dt = (float(time[-1]) - float(time[0])) / (n - 1)
    ka = _clip_int((a - eps) / dt, 0, n, math.ceil)
    kb = n - 1 if math.isinf(b) else _clip_int((b + eps) / dt, -1, n - 1, math.floor)
    low, high = _targets(time, a, b, past, eps)
    ok = _check_side(time, low, kb if past else ka, past, lower=True)
    ok = ok and _check_side(time, high, ka if past else kb, past, lower=False)
    return (ka, kb) if ok else None


def grid_period(time: np.ndarray) -> float | None:
    """``dt`` if ``time`` is exactly ``np.arange(T) * dt`` (as a uniform trace read from a file
    usually is), else ``None``; then :func:`uniform_window` applies to it. One O(T) pass.

    Example:
        >>> grid_period(np.arange(4) * 0.5), grid_period(np.array([0.0, 1.0, 3.0]))
        (0.5, None)
    """
    n = time.shape[0]
    if n < 2 or time[0] != 0.0:
        return None
    step = float(time[-1]) / (n - 1)
    return step if np.array_equal(time, np.arange(n, dtype=np.float64) * step) else None


def uniform_window(n: int, dt: float, a: float, b: float, past: bool) -> tuple[int, int] | None:
    """:func:`sample_window` for the time stamps ``np.arange(n) * dt``, usually in O(1).

    With ``time[i] = fl(i * dt)`` the decision ``time[j] >= (time[i] + a) - eps`` (and the three
    others of ``docs/semantics.md``) is the sign of the real number ``(j - i) * dt - a + eps`` up
    to a few roundings of numbers no larger than ``M = n * dt + |a| + |b|``, whatever ``i``. When
    that number is farther from zero than a bound on those roundings at the two offsets that
    decide each side, every sample's window has the offsets of the guess; otherwise (a window
    edge within round-off of a sample) this falls back to :func:`sample_window`'s O(T) check.
    The answer is always the one :func:`sample_window` gives.

    Example:
        >>> uniform_window(10, 0.1, 0.2, 0.5, past=False)
        (2, 5)
        >>> uniform_window(10, 0.1, 0.2, 0.5, past=True) == sample_window(np.arange(10) * 0.1, 0.2, 0.5, True)
        True
    """
    if n < 2:
        return None
    t_last = float((n - 1) * dt)
    eps = _RTOL * t_last  # time_tolerance of arange(n) * dt
    # fl((n - 1) * dt) may differ from the stamps' own estimate of dt by round-off: same guess
    # as sample_window, from the same float operations.
    step = t_last / (n - 1)
    ka = _clip_int((a - eps) / step, 0, n, math.ceil)
    kb = n - 1 if math.isinf(b) else _clip_int((b + eps) / step, -1, n - 1, math.floor)
    finite_b = 0.0 if math.isinf(b) else abs(b)
    margin = 16 * 2.0**-53 * (t_last + dt + abs(a) + finite_b + eps) + 4 * 2.0**-1074

    def sign_ok(value: float, positive: bool) -> bool:
        return value > margin if positive else value < -margin

    # Future lower / past upper side: j = i +- d is inside iff d * dt - a + eps >= 0, for d >= ka.
    # Future upper / past lower side: inside iff b + eps - d * dt >= 0, for d <= kb.
    ok = True
    if ka <= n - 1:
        ok = sign_ok(ka * dt - a + eps, True)
    if ok and 1 <= ka <= n:
        ok = sign_ok((ka - 1) * dt - a + eps, False)
    if ok and not math.isinf(b):
        if 0 <= kb <= n - 1:
            ok = sign_ok(b + eps - kb * dt, True)
        if ok and kb + 1 <= n - 1:
            ok = sign_ok(b + eps - (kb + 1) * dt, False)
    if ok:
        return ka, kb
    return sample_window(np.arange(n, dtype=np.float64) * dt, a, b, past)


def _clip_int(value: float, lo: int, hi: int, rounding) -> int:
    """``rounding(value)`` clipped to ``[lo, hi]``; clipped first, so that a ratio that
    overflowed to ``inf`` (a window far longer than the trace) is just "the whole trace"."""
    return int(rounding(min(max(value, lo), hi)))


def _check_side(time, target, k: int, past: bool, lower: bool) -> bool:
    """True if offset ``k`` is exactly where ``time[j]`` crosses ``target[i]`` for every ``i``.

    Lower side: ``time[j] >= target[i]`` iff ``j >= i + k`` (future) / ``j >= i - k`` (past).
    Upper side: ``time[j] <= target[i]`` iff ``j <= i + k`` (future) / ``j <= i - k`` (past).
    Only pairs inside the trace are compared; the ``j >= i`` (``j <= i``) clamp of the window makes
    the other side of sample ``i`` irrelevant, which is why ``k = 0`` needs one check only.
    """
    n = time.shape[0]
    if target is None:
        # Unbounded side: lo = 0 (past) or hi = T - 1 (future), which k encodes as a full offset.
        return k >= n - 1
    # Pairs (j, i) with j - i == d, written as slices: time[j] for j = i + d.
    def pairs(d: int):
        if d >= 0:
            return time[d:], target[: n - d] if d < n else target[:0]
        return time[: n + d], target[-d:]

    if lower:
        d_in, d_out = (-k, -k - 1) if past else (k, k - 1)
        tj, ti = pairs(d_in)
        if not np.all(tj >= ti):
            return False
        if not past and d_out < 0:  # the window is clamped at j >= i anyway
            return True
        tj, ti = pairs(d_out)
        return bool(np.all(tj < ti))
    d_in, d_out = (-k, -k + 1) if past else (k, k + 1)
    tj, ti = pairs(d_in)
    if not np.all(tj <= ti):
        return False
    if past and d_out > 0:  # clamped at j <= i
        return True
    tj, ti = pairs(d_out)
    return bool(np.all(tj > ti))


# ---------------------------------------------------------------------------------------------
# Kernels
# ---------------------------------------------------------------------------------------------


def sliding_min(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``out[..., i] = min(x[..., lo[i] : hi[i] + 1])``, ``+inf`` for an empty window.

    Args:
        x: values, shape ``[..., T]`` (float).
        lo, hi: inclusive window bounds, integer arrays of shape ``[T]`` (as from
            :func:`window_bounds`: non-decreasing, ``0 <= lo <= T``, ``-1 <= hi <= T - 1``).

    Returns:
        windowed minimum, shape ``[..., T]``, the dtype of ``x``.

    Example:
        >>> sliding_min(np.array([3.0, 1.0, 2.0]), np.array([0, 1, 3]), np.array([1, 2, 2])).tolist()
        [1.0, 1.0, inf]
    """
    return _sliding(np.asarray(x), lo, hi, np.minimum, math.inf)


def sliding_max(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``out[..., i] = max(x[..., lo[i] : hi[i] + 1])``, ``-inf`` for an empty window.

    Same arguments and shapes as :func:`sliding_min`.

    Example:
        >>> sliding_max(np.array([3.0, 1.0, 2.0]), np.array([0, 1, 3]), np.array([1, 2, 2])).tolist()
        [3.0, 2.0, -inf]
    """
    return _sliding(np.asarray(x), lo, hi, np.maximum, -math.inf)


def sliding_offsets(x: np.ndarray, c: int, e: int, op, fill: float) -> np.ndarray:
    """``out[..., i] = op-reduce(x[..., i + c : i + e + 1])`` clipped to the trace, O(T).

    The constant-offset case of :func:`sliding_min` (``op = np.minimum``, ``fill = inf``) and
    :func:`sliding_max` (``np.maximum``, ``-inf``); ``fill`` is the value of an empty window.
    A future window ``(ka, kb)`` of :func:`sample_window` is ``c, e = ka, kb``, a past one is
    ``c, e = -kb, -ka``.

    Example:
        >>> sliding_offsets(np.array([1.0, 5.0, 2.0, 0.0]), 0, 1, np.maximum, -np.inf).tolist()
        [5.0, 5.0, 2.0, 0.0]
    """
    x = np.asarray(x)
    n = x.shape[-1]
    # Offsets beyond the trace change nothing: clamp them so that widths stay <= 2T.
    c = min(max(c, -(n - 1)), n)
    e = min(max(e, -n), n - 1)
    w = e - c + 1
    if w <= 0 or n == 0:
        return np.full(x.shape, fill, dtype=x.dtype)
    if w == 1:
        return _shift(x, c, fill)
    if c >= 0 and e == n - 1:  # to the end of the trace: a suffix scan
        return _shift(np.flip(op.accumulate(np.flip(x, -1), axis=-1), -1), c, fill)
    if e <= 0 and c == -(n - 1):  # from the start of the trace: a prefix scan
        return _shift(op.accumulate(x, axis=-1), e, fill)
    if w.bit_length() - 1 <= _DOUBLING_MAX_LEVELS:
        return _doubling(x, c, e, op, fill)
    return _van_herk(x, c, w, op, fill)


# Up to 2**16-sample windows, log2(w) vectorised passes of `op` beat van Herk's two sequential
# `accumulate` scans (measured: 5 ms against 14 ms at w = 21 on 1e6 samples, 13 ms against
# 14 ms at w = 1e5); beyond, van Herk's constant cost wins.
_DOUBLING_MAX_LEVELS = 16
_CHUNK = 1 << 14


def _doubling(x: np.ndarray, c: int, e: int, op, fill: float) -> np.ndarray:
    """Fixed-width sliding reduce by doubling, without padding.

    Level ``k`` holds ``op`` over every run of ``2**k`` consecutive samples (each level one
    vectorised pass, written into one of two reused buffers). A window of ``w`` samples with
    ``2**k <= w < 2**(k+1)`` is ``op`` of the two (overlapping) level-``k`` runs that start and end
    with it; ``min``/``max`` are idempotent, so the overlap is harmless. Only windows inside the
    trace go through the levels; those clipped by its start (end) are read off one prefix
    (suffix) scan of the few samples they cover. The trace is cut into chunks that stay in
    the cache through all levels (2.5x faster than whole-trace passes at 1e6 samples).
    """
    n = x.shape[-1]
    w = e - c + 1
    out = np.empty(x.shape, dtype=x.dtype)
    i0, i1 = max(0, -c), min(n - 1, n - 1 - e)  # windows i0 .. i1 lie inside the trace
    if i0 <= i1:
        k = w.bit_length() - 1
        span = 1 << k
        rows = math.prod(x.shape[:-1])
        # Chunks of about _CHUNK elements keep every level in the cache: each chunk of `size`
        # windows reads size + w - 1 samples, so chunks are at least 2w wide.
        size = min(i1 - i0 + 1, max(2 * w, _CHUNK // max(rows, 1)))
        bufs = [np.empty(x.shape[:-1] + (size + w - 1,), dtype=x.dtype) for _ in range(min(k, 2))]
        for q in range(i0, i1 + 1, size):
            cnt = min(size, i1 + 1 - q)
            cur = x[..., q + c : q + c + cnt + w - 1]
            m = cur.shape[-1]
            for j in range(k):
                h = 1 << j
                nxt = bufs[j & 1]
                op(cur[..., : m - h], cur[..., h:m], out=nxt[..., : m - h])
                cur, m = nxt, m - h
            op(cur[..., :cnt], cur[..., w - span : w - span + cnt], out=out[..., q : q + cnt])
    left = min(i0, n)  # windows 0 .. left-1 start before the trace: prefix scan
    if left > 0:
        ia = min(max(0, -e), left)  # ... and those before ia end before it too (empty)
        out[..., :ia] = fill
        if ia < left:
            prefix = op.accumulate(x[..., : min(left - 1 + e, n - 1) + 1], axis=-1)
            ib = max(ia, min(left, n - e))  # from ib on the window reaches the end as well
            out[..., ia:ib] = prefix[..., ia + e : ib + e]
            out[..., ib:left] = prefix[..., -1:]
    r = max(i1 + 1, i0)  # windows r .. n-1 run past the end of the trace: suffix scan
    if r < n:
        stop = max(r, min(n, n - c))  # from stop on the window starts after the trace (empty)
        if r < stop:
            tail = x[..., r + c :]
            suffix = np.flip(op.accumulate(np.flip(tail, -1), axis=-1), -1)
            out[..., r:stop] = suffix[..., : stop - r]
        out[..., stop:] = fill
    return out


def _shift(x: np.ndarray, c: int, fill: float) -> np.ndarray:
    """``out[..., i] = x[..., i + c]``, ``fill`` outside the trace."""
    n = x.shape[-1]
    out = np.full(x.shape, fill, dtype=x.dtype)
    if c >= 0:
        if c < n:
            out[..., : n - c] = x[..., c:]
    elif -c < n:
        out[..., -c:] = x[..., : n + c]
    return out


def _van_herk(x: np.ndarray, c: int, w: int, op, fill: float) -> np.ndarray:
    """Fixed-width sliding reduce (van Herk / Gil-Werman): two block scans and one combine.

    ``y[m] = x[m + c]`` (``fill`` outside the trace) is cut into blocks of ``w``; any ``w``
    consecutive samples ``y[i .. i + w - 1]`` span at most two blocks, so the answer is
    ``op(suffix-scan within block at i, prefix-scan within block at i + w - 1)``.
    """
    n = x.shape[-1]
    batch = x.shape[:-1]
    nb = -(-(n + w - 1) // w)
    y = np.full(batch + (nb * w,), fill, dtype=x.dtype)
    src0, dst0 = max(c, 0), max(-c, 0)
    m = min(n - src0, nb * w - dst0)
    if m > 0:
        y[..., dst0 : dst0 + m] = x[..., src0 : src0 + m]
    blocks = y.reshape(batch + (nb, w))
    # Scans write through `out=` views so that no reshape of a reversed view has to copy.
    suffix = np.empty_like(blocks)
    op.accumulate(blocks[..., ::-1], axis=-1, out=suffix[..., ::-1])
    op.accumulate(blocks, axis=-1, out=blocks)  # prefix scan, in place
    suffix, prefix = suffix.reshape(y.shape), y
    return op(suffix[..., :n], prefix[..., w - 1 : w - 1 + n])


def _offset_form(lo: np.ndarray, hi: np.ndarray, n: int) -> tuple[int, int] | None:
    """``(c, e)`` if ``lo = clip(i + c, 0, T)`` and ``hi = clip(i + e, -1, T - 1)``, else None."""
    if n == 0:
        return None
    idx = np.arange(n, dtype=np.int64)
    c = int(lo[0]) if lo[0] > 0 else int(lo[-1]) - (n - 1)
    e = int(hi[-1]) - (n - 1) if hi[-1] < n - 1 else int(hi[0])
    if not np.array_equal(lo, np.clip(idx + c, 0, n)):
        return None
    if not np.array_equal(hi, np.clip(idx + e, -1, n - 1)):
        return None
    return c, e


def _sliding(x: np.ndarray, lo, hi, op, fill: float) -> np.ndarray:
    if not np.issubdtype(x.dtype, np.floating):
        x = x.astype(np.float64)
    n = x.shape[-1]
    lo = np.asarray(lo, dtype=np.int64)
    hi = np.asarray(hi, dtype=np.int64)
    if lo.shape != (n,) or hi.shape != (n,):
        raise ValueError(f"lo and hi must have shape [{n}], got {lo.shape} and {hi.shape}")
    form = _offset_form(lo, hi, n)
    if form is not None:
        return sliding_offsets(x, form[0], form[1], op, fill)
    if np.all(hi == n - 1):
        suffix = np.flip(op.accumulate(np.flip(x, -1), axis=-1), -1)
        return _gather(suffix, lo, lo <= hi, fill)
    if np.all(lo == 0):
        return _gather(op.accumulate(x, axis=-1), hi, lo <= hi, fill)
    return _sparse_table(x, lo, hi, op, fill)


def _gather(values: np.ndarray, idx: np.ndarray, valid: np.ndarray, fill: float) -> np.ndarray:
    """``values[..., idx]`` where ``valid``, ``fill`` elsewhere (``idx`` may be out of range there)."""
    n = values.shape[-1]
    out = values[..., np.clip(idx, 0, max(n - 1, 0))]
    if not np.all(valid):
        out[..., ~valid] = fill
    return out


def range_reduce(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, op, fill: float) -> np.ndarray:
    """``out[..., i] = op-reduce(x[..., lo[i] : hi[i] + 1])`` for any number of ranges.

    Unlike :func:`sliding_min`, the ranges need not be monotone nor one per element of ``x``
    (the dense-time backends ask for the ranges of arbitrary query times). Sparse-table doubling,
    O((M + Q) log w).

    Args:
        x: values ``[..., M]`` (float).
        lo, hi: inclusive bounds ``[Q]`` (``0 <= lo``, ``hi <= M - 1``; empty where ``lo > hi``).
        op: ``np.minimum`` or ``np.maximum``.
        fill: the value of an empty range.

    Example:
        >>> range_reduce(np.array([3.0, 1.0, 2.0]), np.array([0, 2, 1]), np.array([2, 2, 0]),
        ...              np.minimum, math.inf).tolist()
        [1.0, 2.0, inf]
    """
    x = np.asarray(x, dtype=np.float64)
    lo, hi = np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)
    m, q = x.shape[-1], lo.shape[0]
    if q > m:  # one result per element: pad the values (never read) ...
        x = np.concatenate([x, np.full(x.shape[:-1] + (q - m,), fill)], axis=-1)
    elif q < m:  # ... or the ranges (empty ones)
        lo = np.concatenate([lo, np.ones(m - q, dtype=np.int64)])
        hi = np.concatenate([hi, np.zeros(m - q, dtype=np.int64)])
    return _sparse_table(x, lo, hi, op, fill)[..., :q]


def _sparse_table(x: np.ndarray, lo, hi, op, fill: float) -> np.ndarray:
    """Arbitrary windows by doubling: level ``k`` holds reductions over ``2**k`` samples.

    A window of length ``L`` with ``2**k <= L < 2**(k+1)`` is the reduction of the two (possibly
    overlapping) level-``k`` runs starting at ``lo`` and ending at ``hi``. Only one level is kept
    in memory; each window is answered when its level is reached. O(T log w) time, O(T) memory.
    """
    n = x.shape[-1]
    length = hi - lo + 1
    out = np.full(x.shape, fill, dtype=x.dtype)
    valid = length > 0
    if not np.any(valid):
        return out
    level = np.zeros(n, dtype=np.int64)
    # floor(log2 L), exactly: frexp gives L = m * 2**e with 0.5 <= m < 1.
    level[valid] = np.frexp(length[valid].astype(np.float64))[1] - 1
    table = x
    for k in range(int(level[valid].max()) + 1):
        if k:
            half = 1 << (k - 1)
            table = table.copy() if k == 1 else table
            table[..., : n - half] = op(table[..., : n - half], table[..., half:])
        sel = np.flatnonzero(valid & (level == k))
        if sel.size:
            span = 1 << k
            out[..., sel] = op(table[..., lo[sel]], table[..., hi[sel] - span + 1])
    return out


# ---------------------------------------------------------------------------------------------
# Unbounded until / since: a scan of clamp maps
# ---------------------------------------------------------------------------------------------


def until_unbounded(phi: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Unbounded inclusive until on the trace: ``u[i] = max_{j >= i} min(psi[j], min phi[i..j])``.

    Computed from the recursion ``u[i] = min(phi[i], max(psi[i], u[i + 1]))``, ``u[T] = -inf``.
    Each step applies the clamp map ``v -> min(phi[i], max(psi[i], v))``; clamp maps are closed
    under composition, so the recursion is an associative scan, done in blocks of about
    ``sqrt(T)`` samples (each Python step works on a whole column of blocks).

    Args:
        phi, psi: robustness of the two operands, broadcastable shapes ``[..., T]``.

    Returns:
        ``u`` of the broadcast shape ``[..., T]``.

    Example:
        >>> until_unbounded(np.array([2.0, 1.0, 3.0]), np.array([-1.0, 0.0, 5.0])).tolist()
        [1.0, 1.0, 3.0]
    """
    phi, psi = np.broadcast_arrays(np.asarray(phi, np.float64), np.asarray(psi, np.float64))
    return _clamp_scan(phi, psi)


def since_unbounded(phi: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Unbounded inclusive since: ``s[i] = max_{j <= i} min(psi[j], min phi[j..i])``.

    The mirror image of :func:`until_unbounded` (``s[i] = min(phi[i], max(psi[i], s[i - 1]))``).

    Example:
        >>> since_unbounded(np.array([3.0, 1.0, 2.0]), np.array([5.0, 0.0, -1.0])).tolist()
        [3.0, 1.0, 1.0]
    """
    phi, psi = np.broadcast_arrays(np.asarray(phi, np.float64), np.asarray(psi, np.float64))
    return np.flip(_clamp_scan(np.flip(phi, -1), np.flip(psi, -1)), -1)


def _clamp_scan(phi: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Backward recursion ``u[i] = clamp(u[i+1], low[i], phi[i])`` with ``low = min(phi, psi)``.

    ``min(p, max(q, v)) == min(p, max(min(p, q), v))``: the map is the clamp to ``[low, high]``
    with ``low = min(p, q) <= high = p``. Composing clamps gives a clamp:
    ``clamp1(clamp2(v)) = clamp(v, clamp1(low2), clamp1(high2))``. Within each block the maps are
    composed right to left; then one pass over the blocks carries the value in from the right.
    """
    n = phi.shape[-1]
    batch = phi.shape[:-1]
    if n == 0:
        return np.empty(phi.shape)
    bsz = max(16, math.isqrt(n))
    nb = -(-n // bsz)
    pad = nb * bsz - n
    high = np.concatenate([phi, np.full(batch + (pad,), math.inf)], axis=-1)
    low = np.concatenate([np.minimum(phi, psi), np.full(batch + (pad,), -math.inf)], axis=-1)
    # Layout [bsz, ..., nb]: step t of every block is one contiguous row.
    low = np.ascontiguousarray(np.moveaxis(low.reshape(batch + (nb, bsz)), -1, 0))
    high = np.ascontiguousarray(np.moveaxis(high.reshape(batch + (nb, bsz)), -1, 0))
    new_high = np.empty(low.shape[1:])
    new_low = np.empty(low.shape[1:])
    for t in range(bsz - 2, -1, -1):
        # Compose map t with the composition of maps t+1 .. end-of-block: both new bounds need
        # the old high[t], so they go through temporaries.
        np.maximum(low[t], high[t + 1], out=new_high)
        np.minimum(high[t], new_high, out=new_high)
        np.maximum(low[t], low[t + 1], out=new_low)
        np.minimum(high[t], new_low, out=low[t])
        high[t] = new_high
    # Value entering each block from the right, from the last block backwards.
    carry = np.empty(batch + (nb,))
    v = np.full(batch, -math.inf)
    for k in range(nb - 1, -1, -1):
        carry[..., k] = v
        v = np.minimum(high[0][..., k], np.maximum(low[0][..., k], v))
    out = np.minimum(high, np.maximum(low, carry))
    out = np.moveaxis(out, 0, -1).reshape(batch + (nb * bsz,))
    return np.ascontiguousarray(out[..., :n])
