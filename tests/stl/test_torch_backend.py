"""The torch backend: exact values against NumPy, gradients, smooth semantics, shapes, dtypes."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stl import syntax as S
from stl.backends import numpy as nb
from stl.backends import torch as tb
from stl.errors import STLError, TraceError, UnknownNameError
from stl.parser import parse
from tests.stl import reference
from tests.stl.cases import CASES
from tests.stl.strategies import formulas, traces


def expected(phi, signals, time):
    return nb.robustness(phi, signals, time)


SMOOTH = ("smooth", "lse", "softmax")
_settings = settings(deadline=None, suppress_health_check=list(HealthCheck), max_examples=150)


def _t(signals, **kw):
    return {k: torch.tensor(v, dtype=torch.float64, **kw) for k, v in signals.items()}


def x_le(c: float) -> S.Compare:
    return S.Compare("<=", S.Var("x"), S.Const(c))


def x_gt(c: float) -> S.Compare:
    return S.Compare(">", S.Var("x"), S.Const(c))


# ---------------------------------------------------------------------------------------------
# Exact semantics
# ---------------------------------------------------------------------------------------------


@_settings
@given(formulas(), traces())
def test_exact_equals_numpy(phi, trace):
    signals, time = trace
    want = expected(phi, signals, time)
    got = tb.robustness(phi, _t(signals), time).numpy()
    assert np.array_equal(np.isinf(got), np.isinf(want)), str(phi)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=str(phi))


@settings(deadline=None, suppress_health_check=list(HealthCheck), max_examples=40)
@given(formulas(max_leaves=4), traces(max_len=12))
def test_exact_equals_reference(phi, trace):
    signals, time = trace
    want = np.asarray(reference.robustness(phi, signals, time), dtype=np.float64)
    got = tb.robustness(phi, _t(signals), time).numpy()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=str(phi))


@settings(deadline=None, suppress_health_check=list(HealthCheck), max_examples=60)
@given(formulas(max_leaves=5, extended=True), traces(max_len=12))
def test_extended_operators_exact_and_sound_smooth(phi, trace):
    """xor, prev, next, rise, fall and functions: exact = reference, smooth a lower bound."""
    signals, time = trace
    want = np.asarray(reference.robustness(phi, signals, time), dtype=np.float64)
    got = tb.robustness(phi, _t(signals), time).numpy()
    assert np.array_equal(np.isinf(got), np.isinf(want)), str(phi)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9, err_msg=str(phi))
    smooth = tb.robustness(phi, _t(signals), time, semantics="smooth").numpy()
    assert not np.isnan(smooth).any() and (smooth <= want + 1e-9).all(), str(phi)


@settings(deadline=None, suppress_health_check=list(HealthCheck), max_examples=40)
@given(formulas(max_leaves=5, until=False, extended=True, value_steps=True), traces(max_len=12))
def test_value_steps_exact_equals_reference(phi, trace):
    """prev/next of values inside expressions; NaN where the reference has NaN (no until: see
    the NumPy test)."""
    signals, time = trace
    want = np.asarray(reference.robustness(phi, signals, time), dtype=np.float64)
    got = tb.robustness(phi, _t(signals), time).numpy()
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want), err_msg=str(phi))
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9, err_msg=str(phi))


def test_value_step_gradient():
    x = torch.tensor([3.0, 1.0, 4.0], dtype=torch.float64, requires_grad=True)
    rho = tb.robustness(parse("x - prev(x) <= 5"), {"x": x})  # [inf, 7, 2]
    rho[1:].sum().backward()
    assert rho.tolist() == [math.inf, 7.0, 2.0] and x.grad.tolist() == [1.0, 0.0, -1.0]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_case(case):
    """The hand-worked cases of tests/stl/cases.py, in float64."""
    phi = parse(case.formula, case.params or None)
    signals = {k: torch.tensor(v, dtype=torch.float64) for k, v in case.signals.items()}
    got = tb.robustness(phi, signals, case.time, dt=case.dt).numpy()
    np.testing.assert_array_equal(got, np.array(case.expected, dtype=np.float64))


def test_function_domain_error_and_gradient():
    x = torch.tensor([4.0, -1.0], dtype=torch.float64)
    with pytest.raises(STLError, match=r"sqrt\(-1\) is undefined at sample 1"):
        tb.robustness(S.Compare(">", S.Func("sqrt", S.Var("x")), S.Const(0.0)), {"x": x})
    with pytest.raises(STLError, match=r"pow\(-1, 0.5\) is undefined at sample 1: a negative base"):
        tb.robustness(parse("x ** 0.5 > 0"), {"x": x})
    x = torch.tensor([4.0, 9.0], dtype=torch.float64, requires_grad=True)
    phi = S.Compare(">", S.Func2("max", S.Func("sqrt", S.Var("x")), S.Const(2.5)), S.Const(0.0))
    tb.robustness(phi, {"x": x}).sum().backward()
    assert x.grad.tolist() == [0.0, 1 / 6]


@pytest.mark.parametrize("interval", [S.Interval(0, 3), S.Interval(2, 40), S.Interval(1, math.inf)])
@pytest.mark.parametrize("op", [S.Always, S.Eventually, S.Historically, S.Once])
def test_long_and_unbounded_windows_match_numpy(op, interval):
    # Short and long windows, bounded and not, through the doubling table.
    rng = np.random.default_rng(1)
    x = rng.normal(size=(3, 300))
    phi = op(x_le(0.2), interval)
    want = expected(phi, {"x": x}, None)
    np.testing.assert_allclose(tb.robustness(phi, _t({"x": x})).numpy(), want, atol=1e-12)
    time = np.cumsum(rng.uniform(0.1, 1.0, size=300))  # non-uniform time: gathered windows
    want = expected(phi, {"x": x}, time)
    np.testing.assert_allclose(tb.robustness(phi, _t({"x": x}), time).numpy(), want, atol=1e-12)


@pytest.mark.parametrize("cls", [S.Until, S.Since])
@pytest.mark.parametrize("interval", [S.Interval(0, 5), S.Interval(3, 200), S.Interval(0, math.inf)])
def test_long_until_since_match_numpy(cls, interval):
    rng = np.random.default_rng(2)
    x, y = rng.normal(size=(2, 400))
    phi = cls(x_gt(-1.0), S.Compare(">", S.Var("y"), S.Const(1.0)), interval)
    want = expected(phi, {"x": x, "y": y}, None)
    got = tb.robustness(phi, _t({"x": x, "y": y}))
    np.testing.assert_allclose(got.numpy(), want, atol=1e-12)


def test_empty_windows_and_constants_are_infinite():
    x = torch.tensor([1.0, 2.0, 3.0], requires_grad=True)
    g = tb.robustness(S.Always(x_le(0.0), S.Interval(5, 6)), {"x": x})
    f = tb.robustness(S.Eventually(x_le(0.0), S.Interval(5, 6)), {"x": x})
    assert g.tolist() == [math.inf] * 3 and f.tolist() == [-math.inf] * 3
    phi = S.And(S.TrueF(), S.Or(S.FalseF(), S.Always(x_le(2.5), S.Interval(0, 1))))
    for sem in ("exact", *SMOOTH):
        rho = tb.robustness(phi, {"x": x}, semantics=sem)
        assert torch.isfinite(rho).all()
        rho.sum().backward()
        assert torch.isfinite(x.grad).all()
        x.grad = None


def test_exact_gradient_splits_ties_evenly():
    x = torch.tensor([1.0, 0.0, 0.0, 2.0, 0.0], dtype=torch.float64, requires_grad=True)
    for interval in (S.Interval(0, 4), S.Interval(0, 300)):
        rho = tb.robustness(S.Always(S.Compare(">=", S.Var("x"), S.Const(0.0)), interval), {"x": x})
        rho[0].backward()
        np.testing.assert_allclose(x.grad.numpy(), [0, 1 / 3, 1 / 3, 0, 1 / 3])
        x.grad = None
    # The doubling table (non-uniform time) splits evenly as well.
    time = np.array([0.0, 1.0, 1.5, 3.0, 3.2])
    rho = tb.robustness(S.Always(S.Compare(">=", S.Var("x"), S.Const(0.0))), {"x": x}, time)
    rho[0].backward()
    np.testing.assert_allclose(x.grad.numpy(), [0, 1 / 3, 1 / 3, 0, 1 / 3])


def _naive_window_min_grad(x: np.ndarray, lo, hi, g: np.ndarray) -> np.ndarray:
    """Each window's gradient split evenly among the window's samples equal to its min."""
    out = np.zeros_like(x)
    for idx in np.ndindex(x.shape[:-1]):
        for i in range(x.shape[-1]):
            if lo[i] > hi[i]:
                continue
            seg = x[idx][lo[i] : hi[i] + 1]
            tied = np.flatnonzero(seg == seg.min()) + lo[i]
            out[idx][tied] += g[idx][i] / len(tied)
    return out


def _window_min_input(data: str, rng: np.random.Generator, n: int) -> np.ndarray:
    if data == "ties":  # many ties, infinite ones too
        x = rng.integers(-2, 3, size=(2, 3, n)).astype(np.float64)
        x[0, 0, 5:9] = math.inf  # infinite ties share like finite ones
        return x
    # Distinct values: the backward's tie-free path (no counts), and where one tie appears
    # only between far samples (a high table level) or only at an infinite end, its switch
    # to counts at that level.
    x = rng.permutation(2 * 3 * n).reshape(2, 3, n).astype(np.float64)
    if data == "far tie":
        x[:, :, 30] = x[:, :, 3]
    elif data == "inf end":
        x[0, :, -1] = math.inf
        x[1, :, 0] = math.inf
    return x


@pytest.mark.parametrize("data", ["ties", "distinct", "far tie", "inf end"])
@pytest.mark.parametrize("chunk", [None, 1])  # the backward's row chunks: default, one row each
@pytest.mark.parametrize("uniform", [True, False])
@pytest.mark.parametrize("a, b", [(0, 2), (0, 37), (3, 9), (0, math.inf), (40, 50)])
def test_window_min_backward_splits_ties_like_the_definition(uniform, a, b, chunk, data, monkeypatch):
    """The custom backward against a per-window loop, with and without ties."""
    from stl.backends import _torch_windows as TW

    if chunk is not None:
        monkeypatch.setattr(TW, "_CHUNK_ELEMENTS", chunk)

    rng = np.random.default_rng(7)
    n = 45
    time = np.arange(n) * 1.0 if uniform else np.cumsum(rng.choice([0.5, 1.0, 1.5], n))
    x = _window_min_input(data, rng, n)
    g = rng.normal(size=x.shape)
    for past in (False, True):
        win = TW.time_window(time, a, b, past)
        assert (win.offsets is not None) or not uniform
        xt = torch.tensor(x, requires_grad=True)
        out = TW._WindowMin.apply(xt, win)
        lo, hi = TW.window_bounds(time, a, b, past)
        want = np.array([[[x[p, q, lo[i] : hi[i] + 1].min() if lo[i] <= hi[i] else math.inf
                           for i in range(n)] for q in range(3)] for p in range(2)])
        np.testing.assert_array_equal(out.detach().numpy(), want)
        out.backward(torch.tensor(g))
        np.testing.assert_allclose(xt.grad.numpy(), _naive_window_min_grad(x, lo, hi, g), atol=1e-12)


def test_window_min_gradcheck():
    from stl.backends import _torch_windows as TW

    x = torch.randn(2, 30, dtype=torch.float64, requires_grad=True)
    for win in (TW.uniform_window(30, 1.0, 0.0, 20.0, False),
                TW.time_window(np.cumsum(np.linspace(0.5, 1.5, 30)), 0.0, 9.0, True)):
        assert torch.autograd.gradcheck(lambda v, w=win: TW._WindowMin.apply(v, w), (x,))


@settings(deadline=None, suppress_health_check=list(HealthCheck), max_examples=40)
@given(formulas(max_leaves=4, constants=False), st.integers(0, 2**32 - 1), st.booleans())
def test_exact_gradient_matches_finite_differences(phi, seed, uniform):
    # Continuous random values: no ties, so the exact robustness is differentiable a.e.
    if not phi.signals:
        return
    rng = np.random.default_rng(seed)
    n = 8
    signals = {k: rng.normal(size=n) for k in ("x", "y", "z")}
    time = None if uniform else np.cumsum(rng.uniform(0.3, 1.0, size=n))
    ts = _t(signals, requires_grad=True)
    rho = tb.robustness(phi, ts, time)
    weights = torch.tensor(rng.normal(size=n))
    finite = torch.isfinite(rho)
    if not rho.requires_grad:  # every window empty: nothing depends on the signals
        return
    (torch.where(finite, rho, 0.0) * weights).sum().backward()
    h = 1e-6
    for name in phi.signals:
        for j in range(n):
            up, dn = dict(signals), dict(signals)
            up[name] = signals[name].copy()
            dn[name] = signals[name].copy()
            up[name][j] += h
            dn[name][j] -= h
            r_up = expected(phi, up, time)
            r_dn = expected(phi, dn, time)
            fin = np.isfinite(r_up) & np.isfinite(r_dn)
            num = ((r_up[fin] - r_dn[fin]) / (2 * h) * weights.numpy()[fin]).sum()
            grad = ts[name].grad
            got = 0.0 if grad is None else grad[j].item()
            assert got == pytest.approx(num, abs=1e-5), (str(phi), name, j)


# ---------------------------------------------------------------------------------------------
# Smooth semantics
# ---------------------------------------------------------------------------------------------


@_settings
@given(formulas(), traces(), st.sampled_from([0.3, 2.0, 10.0, 100.0]))
def test_sound_smooth_is_a_lower_bound(phi, trace, temperature):
    signals, time = trace
    want = expected(phi, signals, time)
    got = tb.robustness(phi, _t(signals), time, semantics="smooth", temperature=temperature)
    got = got.numpy()
    assert not np.isnan(got).any()
    assert np.array_equal(np.isinf(got), np.isinf(want))
    assert (got[np.isinf(want)] == want[np.isinf(want)]).all()
    assert (got <= want + 1e-9).all(), str(phi)


@_settings
@given(formulas(), traces(), st.sampled_from(SMOOTH))
def test_smooth_infinities_exact_and_gradients_finite(phi, trace, semantics):
    signals, time = trace
    want = expected(phi, signals, time)
    ts = _t(signals, requires_grad=True)
    rho = tb.robustness(phi, ts, time, semantics=semantics, temperature=3.0)
    got = rho.detach().numpy()
    assert np.array_equal(np.isinf(got), np.isinf(want)) and not np.isnan(got).any()
    assert (got[np.isinf(want)] == want[np.isinf(want)]).all()
    if rho.requires_grad:
        rho.sum().backward()
        for t in ts.values():
            assert t.grad is None or torch.isfinite(t.grad).all(), str(phi)


@settings(deadline=None, suppress_health_check=list(HealthCheck), max_examples=60)
@given(formulas(max_leaves=5), traces(max_len=15), st.sampled_from(SMOOTH))
def test_smooth_converges_to_exact(phi, trace, semantics):
    signals, time = trace
    want = expected(phi, signals, time)
    errors = []
    for temperature in (1e2, 1e4):
        got = tb.robustness(phi, _t(signals), time, semantics=semantics, temperature=temperature)
        diff = np.where(np.isinf(want), 0.0, got.numpy() - np.where(np.isinf(want), 0.0, want))
        errors.append(np.abs(diff).max())
    assert errors[1] <= 2e-2 and errors[1] <= errors[0] + 1e-9, (str(phi), errors)


@pytest.mark.parametrize("temperature", [0.5, 5.0, 50.0])
def test_lse_window_within_log_n_bound(temperature):
    rng = np.random.default_rng(3)
    x = rng.normal(size=(4, 60))
    for op, interval in [(S.Always, S.Interval(0, 7)), (S.Eventually, S.Interval(2, 20))]:
        phi = op(x_le(0.0), interval)
        exact = expected(phi, {"x": x}, None)
        n = np.minimum(np.arange(60) + interval.hi, 59) - (np.arange(60) + interval.lo) + 1
        bound = np.log(np.maximum(n, 1)) / temperature
        lse = tb.robustness(phi, _t({"x": x}), semantics="lse", temperature=temperature).numpy()
        err = np.abs(lse[..., n > 0] - exact[..., n > 0])
        assert (err <= bound[n > 0] + 1e-12).all()
        soft = tb.robustness(phi, _t({"x": x}), semantics="softmax", temperature=temperature)
        lo = expected(S.Always(x_le(0.0), interval), {"x": x}, None)  # min of the window
        hi = expected(S.Eventually(x_le(0.0), interval), {"x": x}, None)  # max
        valid = n > 0
        assert ((soft.numpy() >= lo - 1e-12) & (soft.numpy() <= hi + 1e-12))[..., valid].all()


@pytest.mark.parametrize("semantics", SMOOTH)
@settings(deadline=None, suppress_health_check=list(HealthCheck), max_examples=15)
@given(phi=formulas(max_leaves=4, constants=False), seed=st.integers(0, 2**32 - 1))
def test_gradcheck_smooth(semantics, phi, seed):
    rng = np.random.default_rng(seed)
    names = phi.signals
    if not names:
        return
    x0 = torch.tensor(rng.normal(size=(len(names), 6)), requires_grad=True)

    def fn(x):
        rho = tb.robustness(phi, dict(zip(names, x)), dt=0.5, semantics=semantics, temperature=2.0)
        return torch.where(torch.isfinite(rho), rho, 0.0)

    assert torch.autograd.gradcheck(fn, (x0,), eps=1e-6, atol=1e-5)


# ---------------------------------------------------------------------------------------------
# Shapes, dtypes, devices
# ---------------------------------------------------------------------------------------------

PHI = S.Until(x_gt(0.0), S.Always(S.Compare("<", S.Var("y"), S.Const(0.5)), S.Interval(0, 2)), S.Interval(1, 3))


@pytest.mark.parametrize("semantics", ("exact", *SMOOTH))
def test_batch_broadcast(semantics):
    rng = np.random.default_rng(4)
    x = torch.tensor(rng.normal(size=(2, 3, 9)))
    y = torch.tensor(rng.normal(size=(3, 9)))
    rho = tb.robustness(PHI, {"x": x, "y": y}, semantics=semantics)
    assert rho.shape == (2, 3, 9)
    for i in range(2):
        for j in range(3):
            one = tb.robustness(PHI, {"x": x[i, j], "y": y[j]}, semantics=semantics)
            torch.testing.assert_close(rho[i, j], one)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("semantics", ("exact", *SMOOTH))
def test_dtype_preserved(dtype, semantics):
    x = torch.randn(2, 10, dtype=dtype)
    y = torch.randn(10, dtype=dtype)
    rho = tb.robustness(PHI, {"x": x, "y": y}, semantics=semantics)
    assert rho.dtype == dtype and rho.shape == (2, 10)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("semantics", ("exact", *SMOOTH))
def test_device_preserved_cuda(semantics):
    x = torch.randn(4, 50, device="cuda", requires_grad=True)
    y = torch.randn(4, 50, device="cuda")
    rho = tb.robustness(PHI, {"x": x, "y": y}, semantics=semantics)
    assert rho.device == x.device
    rho.sum().backward()
    cpu = tb.robustness(PHI, {"x": x.detach().cpu(), "y": y.cpu()}, semantics=semantics)
    torch.testing.assert_close(rho.detach().cpu(), cpu)


def test_time_tensor_and_non_tensor_signals():
    x = torch.tensor([0.0, 1.0, -1.0, 2.0])
    time = torch.tensor([0.0, 0.5, 1.5, 2.0])
    phi = S.Eventually(S.Compare(">", S.BinOp("+", S.Var("x"), S.Var("y")), S.Const(0.5)), S.Interval(0, 1))
    rho = tb.robustness(phi, {"x": x, "y": [0.0, 0.0, 0.0, 0.0]}, time)
    want = expected(phi, {"x": x.numpy(), "y": np.zeros(4)}, time.numpy())
    np.testing.assert_allclose(rho.numpy(), want)
    assert rho.dtype == torch.float32


def test_importing_the_backend_leaves_the_compiler_unloaded():
    # torch._dynamo costs 2 s of a process's start; it loads only when something compiles.
    code = ("import sys, stl.backends.torch, adversarial.cli; "
            "print('torch._dynamo' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.slow
def test_torch_compile():
    x = torch.randn(3, 40)
    phi = S.Always(S.Eventually(x_gt(0.0), S.Interval(0, 3)), S.Interval(0, 5))

    def fn(x):
        return tb.robustness(phi, {"x": x}, dt=1.0, semantics="smooth")

    torch.testing.assert_close(torch.compile(fn)(x), fn(x))


@pytest.mark.slow
def test_long_trace_and_big_batch_run():
    x = torch.randn(100_000, requires_grad=True)
    phi = S.Always(S.Eventually(x_gt(0.5), S.Interval(0, 20)), S.Interval(0, 50))
    for sem in ("exact", "smooth"):
        tb.robustness(phi, {"x": x}, semantics=sem).sum().backward()
    x = torch.randn(1024, 1000)
    rho = tb.robustness(S.Until(x_gt(0.0), x_gt(1.0), S.Interval(0, 30)), {"x": x})
    assert rho.shape == (1024, 1000)


# ---------------------------------------------------------------------------------------------
# sliding_robustness
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("semantics", ("exact", *SMOOTH))
@settings(deadline=None, suppress_health_check=list(HealthCheck), max_examples=20)
@given(phi=formulas(max_leaves=5), trace=traces(min_len=4, max_len=14, uniform=True), w=st.integers(1, 4))
def test_sliding_equals_loop(semantics, phi, trace, w):
    signals, _ = trace
    ts = _t(signals)
    got = tb.sliding_robustness(phi, ts, w, dt=0.5, semantics=semantics)
    n = len(signals["x"])
    assert got.shape == (n - w + 1,)
    for t in range(n - w + 1):
        sub = {k: v[t : t + w] for k, v in ts.items()}
        one = tb.robustness(phi, sub, dt=0.5, semantics=semantics)[0]
        torch.testing.assert_close(got[t], one, rtol=1e-12, atol=1e-12, equal_nan=False)


def test_sliding_batched_shape_and_gradient():
    x = torch.randn(5, 40, requires_grad=True)
    phi = S.Always(S.And(x_le(3.0), S.Compare(">=", S.Var("x"), S.Const(-3.0))), S.Interval(0, 0.5))
    J = tb.sliding_robustness(phi, {"x": x}, 10, dt=0.05, semantics="smooth")
    assert J.shape == (5, 31)
    J.sum().backward()
    assert torch.isfinite(x.grad).all()


# ---------------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, error",
    [
        (dict(signals={"y": torch.zeros(3)}), UnknownNameError),
        (dict(signals={"x": torch.tensor(1.0)}), TraceError),
        (dict(signals={"x": torch.zeros(3), "y": torch.zeros(4)}, phi=PHI), TraceError),
        (dict(signals={"x": torch.zeros(2, 3), "y": torch.zeros(4, 3)}, phi=PHI), TraceError),
        (dict(time=[0.0, 1.0, 1.0]), TraceError),
        (dict(time=[0.0, 1.0]), TraceError),
        (dict(time=[0.0, 1.0, 2.0], dt=1.0), TraceError),
        (dict(dt=0.0), TraceError),
        (dict(semantics="smoth"), STLError),
        (dict(semantics="smooth", temperature=-1.0), STLError),
    ],
)
def test_bad_input(kwargs, error):
    phi = kwargs.pop("phi", x_le(0.0))
    signals = kwargs.pop("signals", {"x": torch.zeros(3)})
    with pytest.raises(error):
        tb.robustness(phi, signals, **kwargs)


def test_bad_sliding_window():
    with pytest.raises(TraceError):
        tb.sliding_robustness(x_le(0.0), {"x": torch.zeros(3)}, 4, dt=1.0)
    with pytest.raises(TraceError):
        tb.sliding_robustness(x_le(0.0), {"x": torch.zeros(3)}, 0, dt=1.0)
