"""Windowed reductions for the torch backend: window geometry and one log-depth engine.

Every temporal operator reduces an *associative* (not necessarily commutative) monoid over a
window of samples ``[lo_i, hi_i]``: exact min with an even split of the gradient on ties, log-sum-exp,
softmax-weighted mean, composition of clamp maps (exact until) and log-semiring 2x2 matrix products
(smooth until). :func:`reduce_window` evaluates any of them with a doubling table: level ``k`` holds the
reduction of every block of ``2**k`` samples, and a window of ``L`` samples is the ordered combination
of the disjoint blocks given by the binary digits of ``L``. Time and memory are
``O(B * T * log(window))``, never ``O(T**2)``, and every step is a tensor op (no host-device sync).

Window bounds come from :func:`stl.backends._windows.window_bounds` (shared with the NumPy backend);
they are host-side integer arrays. When they are the same offsets for every sample (uniform time),
the engine uses plain slices; otherwise it gathers with index tensors built once per window.
"""

from __future__ import annotations

import functools
import math
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from stl.backends._windows import window_bounds as _shared_window_bounds

Elem = tuple[Tensor, ...]
Combine = Callable[[Elem, Elem], Elem]



def window_bounds(time: np.ndarray, a: float, b: float, past: bool) -> tuple[np.ndarray, np.ndarray]:
    """Inclusive index bounds ``(lo, hi)`` of each sample's window (``lo > hi``: empty).

    The one definition shared with the NumPy backend (:mod:`stl.backends._windows`).
    """
    lo, hi = _shared_window_bounds(time, a, b, past)
    return np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Window:
    """The windows of a trace of ``T`` samples.

    Either uniform (``offsets = (s, e)``: window ``i`` is ``[i+s, i+e]`` clipped to the trace) or
    explicit (``lo``, ``length`` per sample). ``length`` is always the number of samples in each
    window (0 for an empty one), host-side.
    """

    T: int
    lo: np.ndarray
    length: np.ndarray
    offsets: tuple[int, int] | None

    @classmethod
    def from_bounds(cls, lo: np.ndarray, hi: np.ndarray) -> Window:
        T = len(lo)
        lo = np.clip(lo, 0, T)
        hi = np.clip(hi, -1, T - 1)
        length = np.maximum(hi - lo + 1, 0)
        lo = np.where(length > 0, lo, 0)
        return cls(T, lo, length, _uniform_offsets(lo, hi, length))

    def flipped(self) -> Window:
        """The same windows seen on the time-reversed trace (past windows become future ones)."""
        hi = self.lo + self.length - 1
        lo_r = (self.T - 1 - hi)[::-1]
        hi_r = (self.T - 1 - self.lo)[::-1]
        return Window.from_bounds(np.ascontiguousarray(lo_r), np.ascontiguousarray(hi_r))

    def shifted_prefix(self) -> Window:
        """Windows ``[i, lo_i - 1]`` (samples from ``i`` up to the start of window ``i``)."""
        i = np.arange(self.T)
        start = np.where(self.length > 0, self.lo, self.T)
        return Window.from_bounds(i, start - 1)

    @property
    def max_length(self) -> int:
        return int(self.length.max()) if self.T else 0

    def counts(self, like: Tensor) -> Tensor:
        """Number of samples per window as a ``[T]`` tensor of ``like``'s dtype and device."""
        if self.offsets is not None:  # computed on the device: no host-to-device copy
            s, e = self.offsets
            i = torch.arange(self.T, device=like.device, dtype=like.dtype)
            n = torch.clamp(i + e, max=self.T - 1) - torch.clamp(i + s, min=0) + 1
            return torch.clamp(n, min=0)
        return torch.as_tensor(self.length, dtype=like.dtype).to(like.device)


def _uniform_offsets(lo: np.ndarray, hi: np.ndarray, length: np.ndarray) -> tuple[int, int] | None:
    T = len(lo)
    nonempty = length > 0
    if not nonempty.any():
        return (T, T)  # every window is empty
    i = np.arange(T)
    inner_lo = nonempty & (lo > 0)
    s = int((lo - i)[inner_lo][0]) if inner_lo.any() else -(T - 1)
    inner_hi = nonempty & (hi < T - 1)
    e = int((hi - i)[inner_hi][0]) if inner_hi.any() else T - 1
    exp_lo = np.clip(i + s, 0, None)
    exp_hi = np.clip(i + e, None, T - 1)
    exp_len = np.maximum(exp_hi - exp_lo + 1, 0)
    if np.array_equal(exp_len, length) and np.array_equal(exp_lo[nonempty], lo[nonempty]):
        return (s, e)
    return None


@functools.lru_cache(maxsize=512)
def _uniform_window(T: int, dt: float, a: float, b: float, past: bool) -> Window:
    time = np.arange(T, dtype=np.float64) * dt
    return Window.from_bounds(*window_bounds(time, a, b, past))


def _eager_under_compile(fn: Callable) -> Callable:
    """``fn``, run eagerly (a graph break) where ``torch.compile`` traces a caller.

    Window geometry is host-side NumPy, not to be traced. ``torch.compiler.disable`` at import
    would load the compiler (``torch._dynamo``: 2 s of the start of every process that imports
    this backend), so it is applied on the first traced call instead.
    """
    @functools.wraps(fn)
    def call(*args):
        if torch.compiler.is_compiling():
            return torch.compiler.disable(fn)(*args)
        return fn(*args)

    return call


@_eager_under_compile
def uniform_window(T: int, dt: float, a: float, b: float, past: bool) -> Window:
    """The (cached) windows of a uniformly sampled trace of ``T`` samples with period ``dt``."""
    return _uniform_window(T, dt, a, b, past)


@_eager_under_compile
def time_window(time: np.ndarray, a: float, b: float, past: bool) -> Window:
    """The windows of a trace sampled at ``time`` (host-side float64 array)."""
    return Window.from_bounds(*window_bounds(time, a, b, past))


# ---------------------------------------------------------------------------------------------
# Engine
# ---------------------------------------------------------------------------------------------


def _slice(elem: Elem, start: int, stop: int) -> Elem:
    return tuple(t[..., start:stop] for t in elem)


def _full(like: Tensor, values: Sequence[float], n: int) -> Elem:
    shape = (*like.shape[:-1], n)
    return tuple(like.new_full(shape, v) for v in values)


def reduce_window(elem: Elem, combine: Combine, identity: Sequence[float], win: Window) -> Elem:
    """Reduce ``elem`` (a tuple of ``[..., T]`` tensors) over every window of ``win``, in order.

    Args:
        elem: the monoid element of every sample, each tensor of shape ``[..., T]``.
        combine: the associative operation, ``combine(earlier, later)``.
        identity: the identity element, one float per tensor of ``elem``.
        win: the windows.

    Returns:
        the reduction over each window, tensors of shape ``[..., T]`` (the identity for an empty
        window).
    """
    T = win.T
    like = elem[0]
    if win.offsets is not None:
        return _reduce_uniform(elem, combine, identity, win.offsets, T)
    levels = _levels(elem, combine, win.max_length)
    acc = _full(like, identity, T)
    pos = win.lo.copy()
    for k in range(len(levels) - 1, -1, -1):
        take = (win.length >> k) & 1 == 1
        if not take.any():
            continue
        size = levels[k][0].shape[-1]
        idx = torch.as_tensor(np.clip(np.where(take, pos, 0), 0, size - 1)).to(like.device)
        blk = tuple(t.index_select(-1, idx) for t in levels[k])
        new = combine(acc, blk)
        if take.all():
            acc = new
        else:
            mask = torch.as_tensor(take).to(like.device)
            acc = tuple(torch.where(mask, n, o) for n, o in zip(new, acc))
        pos = pos + (take.astype(np.int64) << k)
    return acc


def _levels(elem: Elem, combine: Combine, length: int) -> list[Elem]:
    levels = [elem]
    k = 0
    while (2 << k) <= length:
        prev = levels[-1]
        h = 1 << k
        levels.append(combine(_slice(prev, 0, prev[0].shape[-1] - h), _slice(prev, h, None)))
        k += 1
    return levels


def _reduce_uniform(
    elem: Elem, combine: Combine, identity: Sequence[float], offsets: tuple[int, int], T: int
) -> Elem:
    s, e = offsets
    s, e = max(s, -(T - 1)), min(e, T - 1)
    like = elem[0]
    if s > e or s > T - 1 or e < -(T - 1):
        return _full(like, identity, T)
    length = e - s + 1
    pad_l, pad_r = max(0, -s), max(0, e)
    # Trim the samples no window reaches, then pad with the identity so every window is in range.
    first, last = max(0, s), min(T - 1, T - 1 + e)
    parts = []
    if pad_l:
        parts.append(_full(like, identity, pad_l))
    parts.append(_slice(elem, first, last + 1))
    if pad_r:
        parts.append(_full(like, identity, pad_r))
    x = parts[0] if len(parts) == 1 else tuple(torch.cat(ts, -1) for ts in zip(*parts))
    levels = _levels(x, combine, length)
    acc: Elem | None = None
    off = s + pad_l - first  # position of window 0's first sample in x
    for k in range(len(levels) - 1, -1, -1):
        if (length >> k) & 1:
            blk = _slice(levels[k], off, off + T)
            acc = blk if acc is None else combine(acc, blk)
            off += 1 << k
    assert acc is not None
    return acc


# ---------------------------------------------------------------------------------------------
# Monoids
# ---------------------------------------------------------------------------------------------

_INF = math.inf

def big(dtype: torch.dtype) -> float:
    """A finite stand-in for infinity: sums of a few of them still do not overflow."""
    return torch.finfo(dtype).max / 8


def restore_inf(r: Tensor, b: float) -> Tensor:
    """Map values beyond ``+-b/2`` (sums of the stand-in) back to ``+-inf``."""
    return torch.where(r > b / 2, _INF, torch.where(r < -b / 2, -_INF, r))


def logaddexp(a: Tensor, b: Tensor) -> Tensor:
    """``log(exp(a) + exp(b))`` with exact infinities and no NaN in value or gradient."""
    m = big(a.dtype)
    return restore_inf(torch.logaddexp(a.clamp(-m, m), b.clamp(-m, m)), m)


def exact_window_min(x: Tensor, win: Window) -> Tensor:
    """Exact windowed min (+inf on an empty window); ties share the gradient evenly.

    Example:
        >>> x = torch.tensor([1.0, 0.0, 0.0, 2.0], requires_grad=True)
        >>> y = exact_window_min(x, uniform_window(4, 1.0, 0.0, 2.0, False))
        >>> y.tolist()
        [0.0, 0.0, 0.0, 2.0]
        >>> y[0].backward(); x.grad.tolist()
        [0.0, 0.5, 0.5, 0.0]
    """
    # Measured at 1024 x 1000: faster than unfold + amin at every width from 2 samples, forward
    # (12 against 17 ms at w = 5, 16 against 132 ms at w = 51) and backward alike.
    return _WindowMin.apply(x, win)


class _Plan:
    """How every window of ``win`` is cut into disjoint blocks of a doubling table.

    The table is built on ``x`` padded with ``pad_l`` / ``pad_r`` copies of ``+inf`` after
    trimming it to ``x[first : last + 1]``; level ``k`` holds the min of every run of ``2**k``
    padded samples. Each ``(k, where)`` of ``blocks`` is one binary digit of the window lengths:
    ``where`` is an offset (window ``i`` takes the level-``k`` run starting at ``offset + i``:
    uniform windows) or ``(index, take)`` tensors (run ``index[i]``, taken where ``take[i]``).
    """

    def __init__(self, x: Tensor, win: Window) -> None:
        T = win.T
        self.first, self.last, self.pad_l, self.pad_r = 0, T - 1, 0, 0
        self.blocks: list[tuple[int, object]] = []
        self.empty_windows = bool((win.length == 0).any())
        if win.offsets is not None:
            s, e = win.offsets
            s, e = max(s, -(T - 1)), min(e, T - 1)
            if s > e or s > T - 1 or e < -(T - 1):
                self.depth = 0
                return  # every window empty
            length = e - s + 1
            self.pad_l, self.pad_r = max(0, -s), max(0, e)
            self.first, self.last = max(0, s), min(T - 1, T - 1 + e)
            off = s + self.pad_l - self.first
            for k in range(length.bit_length() - 1, -1, -1):
                if (length >> k) & 1:
                    self.blocks.append((k, off))
                    off += 1 << k
            self.depth = length.bit_length()
            return
        self.depth = max(win.max_length, 1).bit_length()
        pos = win.lo.copy()
        for k in range(self.depth - 1, -1, -1):
            take = (win.length >> k) & 1 == 1
            if not take.any():
                continue
            idx = torch.as_tensor(np.clip(np.where(take, pos, 0), 0, T - (1 << k))).to(x.device)
            mask = None if take.all() else torch.as_tensor(take).to(x.device)
            self.blocks.append((k, (idx, mask)))
            pos = pos + (take.astype(np.int64) << k)

    def padded(self, x: Tensor) -> Tensor:
        core = x[..., self.first : self.last + 1]
        if not (self.pad_l or self.pad_r):
            return core
        return torch.nn.functional.pad(core, (self.pad_l, self.pad_r), value=_INF)

    def block(self, level: Tensor, where, T: int) -> Tensor:
        if isinstance(where, int):
            return level[..., where : where + T]
        return level.index_select(-1, where[0])


class _WindowMin(torch.autograd.Function):
    """Windowed min with a hand-written backward through the doubling table.

    Forward: the table of plain mins, no counts, no autograd graph. Backward: each window's
    gradient ``g[i]`` is shared by the ``count[i]`` samples of the window equal to its min, so
    every tied sample receives ``g[i] / count[i]`` (the even split of ``docs/semantics.md``).
    A block of the table can only be reached by windows whose min equals the block's min, so a
    single weight per block carries it down: a run passes its weight to each half whose min is
    its own. Counts go up the same table, from the first level with a tie (below it every
    count is 1). Time and memory O(B T log w), like the forward.
    """

    @staticmethod
    def forward(ctx, x: Tensor, win: Window) -> Tensor:  # noqa: D102
        plan = _Plan(x, win)
        T = win.T
        out = x.new_full(x.shape, _INF)
        levels = [plan.padded(x)] if plan.blocks else []
        for k in range(1, plan.depth):
            prev, h = levels[-1], 1 << (k - 1)
            levels.append(torch.minimum(prev[..., :-h], prev[..., h:]))
        for k, where in plan.blocks:
            blk = plan.block(levels[k], where, T)
            new = torch.minimum(out, blk)
            if isinstance(where, int) or where[1] is None:
                out = new
            else:
                out = torch.where(where[1], new, out)
        ctx.plan, ctx.T, ctx.x_shape = plan, T, x.shape
        ctx.save_for_backward(out, *levels)
        return out

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad: Tensor):  # noqa: D102
        out, *levels = ctx.saved_tensors
        plan, T = ctx.plan, ctx.T
        if not plan.blocks:
            return grad.new_zeros(ctx.x_shape), None
        # Samples outside x[first : last + 1] are in no window: only they need zeros.
        whole = plan.first == 0 and plan.last == T - 1
        grad_x = grad.new_empty(ctx.x_shape) if whole else grad.new_zeros(ctx.x_shape)
        out2, grad2, dest = _rows(out), _rows(grad), _rows(grad_x)  # dest: a view of grad_x
        levels2 = [_rows(t) for t in levels]
        rows = out2.shape[0]
        # Up to six passes per table level: on a CPU, rows in cache-sized chunks keep them (and
        # the buffers, reused from chunk to chunk) in cache instead of streaming every level
        # through memory six times. A GPU takes the batch whole.
        width = max(levels2[0].shape[-1], 1)
        step = max(1, _CHUNK_ELEMENTS // width) if grad.device.type == "cpu" else rows
        work = _min_backward(levels2, plan, T, min(step, rows))
        for r in range(0, rows, step):
            sl = slice(r, r + step)
            work.run(out2[sl], grad2[sl], [t[sl] for t in levels2], dest[sl, plan.first : plan.last + 1])
        return grad_x, None


# Elements per chunk of the windowed-min backward: its working set (the chunk's table and a few
# buffers per level) stays in a core's cache. Measured at 1024 x 1000 on this machine's CPU:
# 2**16-2**17 are best; smaller chunks pay torch's per-call overhead (about 45 calls a chunk).
_CHUNK_ELEMENTS = 1 << 16


# The backward's buffers (about 5 MB at 1024 x 1000) are kept per thread for the last few
# window shapes: a fresh set per call costs more in page faults than the passes that use it
# (measured: about 1,000-1,300 minor faults per windowed min at 1024 x 1000). CPU only, uniform
# windows, at most 4 sets of 2**22 elements (16 MB in float32) per thread.
_WORKSPACES = threading.local()
_WORKSPACE_SLOTS = 4
_WORKSPACE_MAX_ELEMENTS = 1 << 22


def _min_backward(levels: list[Tensor], plan: _Plan, T: int, rows: int) -> _MinBackward:
    """A :class:`_MinBackward` for these windows, reused from an earlier call when possible."""
    like = levels[0]
    size = rows * like.shape[-1] * (2 * len(levels) + 8)
    uniform = all(isinstance(where, int) for _, where in plan.blocks)
    if like.device.type != "cpu" or not uniform or size > _WORKSPACE_MAX_ELEMENTS:
        return _MinBackward(levels, plan, T, rows)
    # The geometry (padding, trimming, blocks) fixes every buffer's contents outside the
    # columns a chunk writes, so equal keys may share the buffers.
    key = (plan.first, plan.last, plan.pad_l, plan.pad_r, tuple(plan.blocks), plan.empty_windows,
           T, rows, tuple(t.shape[-1] for t in levels), like.dtype)
    cache = getattr(_WORKSPACES, "cache", None)
    if cache is None:
        cache = _WORKSPACES.cache = OrderedDict()
    work = cache.pop(key, None)
    if work is None:
        work = _MinBackward(levels, plan, T, rows)
        while len(cache) >= _WORKSPACE_SLOTS:
            cache.popitem(last=False)
    cache[key] = work
    return work


def _rows(t: Tensor) -> Tensor:
    """``t`` as ``[rows, T]``: a view when the layout allows (always for a contiguous ``t``)."""
    return t.reshape(-1, t.shape[-1])


class _MinBackward:
    """Gradient of the windowed min for chunks of rows (see :class:`_WindowMin`).

    A chunk's masks, counts and weights live in flat buffers of ``n * S`` elements (``n`` rows,
    ``S`` the padded trace length): every table level keeps the row stride ``S``, so a run and
    its halves are one shift apart in a contiguous buffer and each pass is a single 1-D
    operation (faster than strided 2-D ones, and no fills at the row ends). Columns past a
    level's width hold junk that never reaches a valid column: masks are 0 there (never
    written), counts and weights finite. Buffers are zeroed once per backward and reused by
    every chunk. Counts are small integers and every weight is the same sum in the same order
    as in one whole-batch pass, so chunking changes no bit of the result.
    """

    def __init__(self, levels: list[Tensor], plan: _Plan, T: int, rows: int) -> None:
        self.plan, self.T = plan, T
        self.widths = [t.shape[-1] for t in levels]
        self.S = S = self.widths[0]
        n_core = plan.last - plan.first + 1
        self.core = slice(plan.pad_l, plan.pad_l + n_core)

        def zeros(width: int = S) -> Tensor:
            return torch.zeros(rows, width, dtype=levels[0].dtype, device=levels[0].device)

        # Level 0 counts: 1 per sample of x, 0 per padding sample; the same for every chunk.
        self.ones = zeros()
        self.ones[:, self.core] = 1.0
        # Masks of the table, as floats (comparisons written into float tensors: bool tensors
        # are several times slower on a CPU): whether each half of a run holds the run's min
        # (both do on a tie).
        self.left = [None] + [zeros() for _ in levels[1:]]
        self.right = [None] + [zeros() for _ in levels[1:]]
        self.counts = (zeros(), zeros())
        # Weights: two buffers for the levels in turn, and the top level's own, which is zero
        # outside the windows' blocks for good.
        self.weights = (zeros(), zeros(), zeros())
        self.digits = {k: where for k, where in plan.blocks}
        self.hits = {k: zeros(T) for k in self.digits}
        self.share = zeros(T)
        # Columns of each level whose run holds a sample of x (the others are all padding:
        # count 0, masks 0); with no tie below a level, a run's count is 1 there and 0 elsewhere.
        self.cols = [
            (max(0, plan.pad_l - (1 << k) + 1), min(w, plan.pad_l + n_core))
            for k, w in enumerate(self.widths)
        ]
        self.real = {}
        for k, where in self.digits.items():
            if isinstance(where, int):
                p = torch.arange(where, where + T, device=levels[0].device)
                lo, hi = self.cols[k]
                self.real[k] = ((p >= lo) & (p < hi)).to(levels[0].dtype)
        # The test for ties (one dot product per level) reads the masks back on the host: on a
        # CPU only, where that is no sync.
        self.find_ties = levels[0].device.type == "cpu"
        self._by_rows: dict[int, dict] = {}

    def _grid(self, buf: Tensor, n: int) -> Tensor:
        return buf.view(-1)[: n * self.S].view(n, self.S)

    def _block(self, grid: Tensor, k: int) -> Tensor:
        """The level-``k`` runs of the windows, from a ``[n, S]`` grid of a level's buffer."""
        where = self.digits[k]
        if isinstance(where, int):
            return grid[:, where : where + self.T]
        return grid.index_select(-1, where[0])

    def _views(self, n: int) -> dict:
        """The views of the buffers that a chunk of ``n`` rows uses (built once per ``n``)."""
        views = self._by_rows.get(n)
        if views is not None:
            return views
        N, K = n * self.S, len(self.widths)

        def flat(buf: Tensor) -> Tensor:
            return buf.view(-1)[:N]

        ones, counts, weights = flat(self.ones), [flat(b) for b in self.counts], [flat(b) for b in self.weights]
        left = [None] + [flat(b) for b in self.left[1:]]
        right = [None] + [flat(b) for b in self.right[1:]]
        up, down = {}, {}
        for k in range(1, K):
            h, (lo, hi) = 1 << (k - 1), self.cols[k]
            c_in = ones if k == 1 else counts[k % 2]
            up[k] = (
                self._grid(left[k], n)[:, lo:hi], self._grid(right[k], n)[:, lo:hi],
                left[k], right[k], left[k][: N - h], right[k][: N - h],
                c_in, c_in[: N - h], c_in[h:], counts[(k + 1) % 2], counts[(k + 1) % 2][: N - h],
            )
        # Weights: the top level in its own buffer, the others in turn in two.
        w_buf = {K - 1: weights[2]}
        for k in range(K - 2, -1, -1):
            w_buf[k] = weights[k % 2]
            h = 1 << k
            down[k] = (w_buf[k + 1], w_buf[k + 1][: N - h], left[k + 1], right[k + 1][: N - h],
                       w_buf[k], w_buf[k][h:])
        grids = {k: self._grid(w_buf[k], n) for k in range(K)}
        views = {
            "ones": ones, "up": up, "down": down, "hits": {k: b[:n] for k, b in self.hits.items()},
            "share": self.share[:n], "weights": grids, "final": grids[0][:, self.core],
            "count": {k: self._grid(up[k][9] if k else ones, n) for k in self.digits},
        }
        self._by_rows[n] = views
        return views

    def run(self, out: Tensor, grad: Tensor, levels: list[Tensor], dest: Tensor) -> None:
        """Write the gradient of the chunk's rows of x (``dest``: x's trimmed samples)."""
        n, plan, T, digits = out.shape[0], self.plan, self.T, self.digits
        v = self._views(n)
        total = None
        # Counts of the samples equal to each run's min go up the table; each window adds those
        # of its blocks that hold its min. While no level has a tie (random data, often), every
        # count is 1 or 0 and is not computed: ``c`` is None.
        c = None if self.find_ties else v["ones"]
        for k in range(len(levels)):
            if k:
                h, (lo, hi) = 1 << (k - 1), self.cols[k]
                left_out, right_out, left, right, left_lo, right_lo, c_in, c_lo, c_hi, up, up_lo = v["up"][k]
                a, b = levels[k - 1][:, lo:hi], levels[k - 1][:, lo + h : hi + h]
                torch.le(a, b, out=left_out)
                torch.le(b, a, out=right_out)
                if c is None and torch.dot(left, right).item() > 0:
                    # The first tie: level k - 1's counts, 1 on its runs with a sample of x.
                    if k > 1:
                        torch.add(v["up"][k - 1][2], v["up"][k - 1][3], out=c_in)
                    c = c_in
                if c is not None:
                    torch.mul(c_lo, left_lo, out=up_lo)
                    up_lo.addcmul_(c_hi, right_lo)
                    c = up
            if k in digits:
                where = digits[k]
                hit = torch.eq(plan.block(levels[k], where, T), out, out=v["hits"][k])
                if not isinstance(where, int) and where[1] is not None:
                    hit *= where[1]
                if c is not None:
                    count = self._block(v["count"][k], k)
                elif k in self.real:
                    count = self.real[k]
                else:  # no padding (non-uniform windows): every run holds samples of x
                    count = torch.ones_like(hit[:1])
                if total is None:
                    total = torch.mul(hit, count, out=v["share"])
                else:
                    total.addcmul_(hit, count)
        assert total is not None
        if plan.empty_windows:  # their total is 0 (and their gradient too)
            total.clamp_(min=1.0)
        share = torch.div(grad, total, out=total)
        # Weights from the top level down: a level's weights are its parents' (through the
        # masks) plus the windows' own blocks at that level.
        top = len(levels) - 1
        self._scatter(v["weights"][top], top, share, v["hits"][top], first=True)
        for k in range(top - 1, -1, -1):
            w, w_lo, left, right_lo, below, below_hi = v["down"][k]
            # Past the parent level's width, w is finite and the left mask 0: below's tail
            # (no left parent) gets exact zeros before its right parents are added.
            torch.mul(w, left, out=below)
            below_hi.addcmul_(w_lo, right_lo)
            if k in digits:
                self._scatter(v["weights"][k], k, share, v["hits"][k], first=False)
        dest.copy_(v["final"])

    def _scatter(self, grid: Tensor, k: int, share: Tensor, hit: Tensor, first: bool) -> None:
        """Add each window's share to its level-``k`` block (``first``: ``grid`` is 0 there)."""
        where = self.digits[k]
        if not isinstance(where, int):
            if first:
                grid.zero_()
            grid.index_add_(-1, where[0], share * hit)
        elif first:
            torch.mul(share, hit, out=grid[:, where : where + self.T])
        else:
            grid[:, where : where + self.T].addcmul_(share, hit)


def window_lse(x: Tensor, win: Window) -> Tensor:
    """``log(sum(exp(x)))`` over each window (-inf on an empty window)."""
    m = big(x.dtype)
    r = reduce_window(
        (x.clamp(-m, m),), lambda p, q: (torch.logaddexp(p[0], q[0]),), (-m,), win
    )[0]
    return restore_inf(r, m)


def softmean_combine(x: Elem, y: Elem) -> Elem:
    """Streaming softmax-weighted mean: ``(log of the total weight, weighted mean)``."""
    l1, m1 = x
    l2, m2 = y
    lz = torch.logaddexp(l1, l2)
    return lz, torch.exp(l1 - lz) * m1 + torch.exp(l2 - lz) * m2


def softmean_elem(x: Tensor, logits: Tensor) -> Elem:
    """Element of :func:`softmean_combine`; non-finite ``x`` get zero weight (callers fix them)."""
    finite = torch.isfinite(x)
    m = big(x.dtype)
    return (
        torch.where(finite, logits.clamp(-m, m), -m),
        torch.where(finite, x, torch.zeros_like(x)),
    )


def window_softmean(x: Tensor, logits: Tensor, win: Window) -> Tensor:
    m = big(x.dtype)
    return reduce_window(softmean_elem(x, logits), softmean_combine, (-m, 0.0), win)[1]


def clamp_combine(f: Elem, g: Elem) -> Elem:
    """Composition ``f o g`` of clamp maps ``x -> min(a, max(b, x))``."""
    a1, b1 = f
    a2, b2 = g
    return torch.minimum(a1, torch.maximum(b1, a2)), torch.maximum(b1, b2)


def exact_until_core(phi: Tensor, psi: Tensor, win: Window) -> Tensor:
    """``max_{j in W_i} min(psi_j, min_{k in [lo_i, j]} phi_k)`` for each window ``W_i``, exactly."""
    a, b = reduce_window((phi, psi), clamp_combine, (_INF, -_INF), win)
    return torch.minimum(a, b)


def _mobius_combine(floor: float) -> Combine:
    def combine(f: Elem, g: Elem) -> Elem:
        """2x2 matrix product in the log semiring, renormalised (the maps are projective)."""
        f00, f01, f10, f11 = f
        g00, g01, g10, g11 = g
        c00 = torch.logaddexp(f00 + g00, f01 + g10)
        c01 = torch.logaddexp(f00 + g01, f01 + g11)
        c10 = torch.logaddexp(f10 + g00, f11 + g10)
        c11 = torch.logaddexp(f10 + g01, f11 + g11)
        shift = torch.maximum(torch.maximum(c00, c01), torch.maximum(c10, c11)).detach()
        # Entries that fall below the floor are exp(-huge) = 0 for every purpose.
        return tuple((c - shift).clamp(min=floor) for c in (c00, c01, c10, c11))

    return combine


def smooth_until_core(phi: Tensor, psi: Tensor, win: Window, temperature: float) -> Tensor:
    """The log-sum-exp analogue of :func:`exact_until_core`.

    ``x -> smin(phi, smax(psi, x))`` with log-sum-exp soft min/max is a Moebius map of ``exp(T x)``,
    so the recursion composes 2x2 matrices, here in the log semiring; its tropical limit is the
    clamp-map composition of the exact core. Each log entry is within ``W log(3) / T`` of its
    tropical value (at most ``3**W`` monomials), so the result is within ``W log(3) / T`` of the
    exact core. Infinite operands are clamped to a large finite value here; callers restore the
    exact infinities.
    """
    t = temperature
    finite_abs = torch.where(torch.isfinite(phi), phi.abs(), torch.zeros_like(phi)).amax()
    finite_abs = torch.maximum(
        finite_abs, torch.where(torch.isfinite(psi), psi.abs(), torch.zeros_like(psi)).amax()
    )
    lim = (2.0 * finite_abs + 100.0 / t + 1.0).detach()
    phi_c = torch.minimum(torch.maximum(phi, -lim), lim)
    psi_c = torch.minimum(torch.maximum(psi, -lim), lim)
    elem = (
        torch.zeros_like(phi_c),
        t * psi_c,
        -t * phi_c,
        torch.nn.functional.softplus(t * (psi_c - phi_c)),
    )
    floor = -big(phi.dtype)
    _, m01, _, m11 = reduce_window(elem, _mobius_combine(floor), (0.0, floor, floor, 0.0), win)
    return (m01 - m11) / t
