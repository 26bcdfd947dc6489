"""Dense time (signals held between samples): both backends against a fine-grid reference,
rtamt and each other."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stl import parse
from stl import syntax as S
from stl.backends import dense
from stl.errors import STLError
from tests.stl import _peers as P
from tests.stl import reference
from tests.stl.strategies import formulas, traces

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(formulas(max_leaves=5, equality=True), traces(max_len=9, uniform=False))
def test_matches_fine_grid_reference(phi, trace):
    # Time stamps are multiples of 0.25 and bounds of 0.5: a grid of 0.125 makes the reference
    # exact (tests/stl/reference.py, dense_robustness).
    signals, time = trace
    got = dense.robustness(phi, signals, time)
    expected = reference.dense_robustness(phi, signals, time, step=0.125)
    np.testing.assert_array_equal(got, expected, err_msg=str(phi))


@SETTINGS
@given(formulas(max_leaves=5), traces(max_len=12, uniform=True))
def test_uniform_grid_and_bounds_on_it_change_nothing(phi, trace):
    """With every bound a multiple of dt, holding between samples changes no window."""
    signals, time = trace  # dt = 0.5, bounds multiples of 0.5
    np.testing.assert_array_equal(dense.robustness(phi, signals, time), phi.robustness(signals, time))


def test_worked_example():
    # docs/semantics.md, "Dense time": F[1,2] on samples at 0, 5, 10, 15.
    phi = parse("F[1,2](x > 0)")
    x = np.array([1.0, -1.0, 3.0, -2.0])
    t = np.array([0.0, 5.0, 10.0, 15.0])
    assert phi.robustness({"x": x}, t).tolist() == [-math.inf] * 4
    assert dense.robustness(phi, {"x": x}, t).tolist() == [1.0, -1.0, 3.0, -math.inf]


def test_breakpoints_between_samples():
    phi = parse("G[0,1](x > 0) & F[0.5,0.5](y > 0)")
    t, rho = dense.robustness(phi, {"x": [1.0, 2.0, -1.0], "y": [3.0, -3.0, 3.0]}, [0.0, 1.5, 2.0],
                              breakpoints=True)
    assert t.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert rho.tolist() == [1.0, 1.0, -3.0, -1.0, -math.inf]


def test_batched():
    phi = parse("G[0,0.7](x > 0)")
    x = np.array([[1.0, 2.0, 0.5, 3.0], [0.0, -1.0, 1.0, 1.0]])
    t = np.array([0.0, 0.5, 1.0, 2.0])
    got = dense.robustness(phi, {"x": x}, t)
    assert got.shape == (2, 4)
    for row in range(2):
        np.testing.assert_array_equal(got[row], reference.dense_robustness(phi, {"x": x[row]}, t, 0.05))


def test_sample_operators_are_refused():
    with pytest.raises(STLError, match="counts samples"):
        dense.robustness(parse("next(x > 0)"), {"x": [1.0, 2.0]}, [0.0, 1.0])


def test_entry_points(tmp_path, capsys):
    from stl import parse_spec
    from stl.cli import main

    phi = parse("F[1,2](x > 0)")
    x, t = [1.0, -1.0, 3.0, -2.0], [0.0, 5.0, 10.0, 15.0]
    assert phi.robustness({"x": x}, t, interpolation="previous").tolist() == [1.0, -1.0, 3.0, -math.inf]
    spec = parse_spec("require r: F[1,2](x > 0)")
    assert spec.robustness({"x": x}, t, interpolation="previous")["r"].tolist()[0] == 1.0
    with pytest.raises(STLError, match="must be one of 'samples', 'previous', 'linear'"):
        phi.robustness({"x": x}, t, interpolation="cubic")
    csv = tmp_path / "t.csv"
    csv.write_text("time,x\n0,1\n5,-1\n10,3\n15,-2\n")
    assert main(["check", "F[1,2](x > 0)", str(csv)]) == 1
    assert main(["check", "F[1,2](x > 0)", str(csv), "--interpolation", "previous"]) == 0
    capsys.readouterr()


# ---------------------------------------------------------------------------------------------
# The torch backend: the same geometry, its own values and rules
# ---------------------------------------------------------------------------------------------


def _tensors(signals, **kw):
    import torch

    return {k: torch.tensor(v, dtype=torch.float64, **kw) for k, v in signals.items()}


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas(max_leaves=5, equality=True), traces(max_len=9, uniform=False))
def test_torch_exact_equals_numpy_dense(phi, trace):
    signals, time = trace
    got = phi.robustness(_tensors(signals), time, interpolation="previous")
    np.testing.assert_array_equal(got.numpy(), dense.robustness(phi, signals, time), err_msg=str(phi))


@SETTINGS
@given(formulas(max_leaves=5), traces(max_len=9, uniform=False),
       st.sampled_from(["smooth", "lse", "softmax"]))
def test_torch_smooth_dense_is_finite_and_sound(phi, trace, semantics):
    """Infinite values are exact, gradients finite, and ``smooth`` a lower bound, as sampled."""
    import torch

    signals, time = trace
    want = dense.robustness(phi, signals, time)
    ts = _tensors(signals, requires_grad=True)
    rho = phi.robustness(ts, time, semantics=semantics, temperature=3.0, interpolation="previous")
    got = rho.detach().numpy()
    assert np.array_equal(np.isinf(got), np.isinf(want)) and not np.isnan(got).any()
    assert (got[np.isinf(want)] == want[np.isinf(want)]).all()
    if semantics == "smooth":
        assert (got <= want + 1e-9).all(), str(phi)
    if rho.requires_grad:
        rho.sum().backward()
        assert all(t.grad is None or torch.isfinite(t.grad).all() for t in ts.values())


@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck))
@given(formulas(max_leaves=4, constants=False), st.integers(0, 2**32 - 1),
       st.sampled_from(["exact", "smooth", "lse", "softmax"]))
def test_torch_dense_gradcheck(phi, seed, semantics):
    # Continuous random values (no ties) on non-uniform time: the windows hold pieces that start
    # before them, which the sampled semantics would not read.
    import torch

    names = phi.signals
    if not names:
        return
    rng = np.random.default_rng(seed)
    time = np.cumsum(rng.uniform(0.3, 1.2, size=7))
    x0 = torch.tensor(rng.normal(size=(len(names), 7)), requires_grad=True)

    def fn(x):
        rho = phi.robustness(dict(zip(names, x)), time, semantics=semantics, temperature=2.0,
                             interpolation="previous")
        return torch.where(torch.isfinite(rho), rho, 0.0)

    assert torch.autograd.gradcheck(fn, (x0,), eps=1e-6, atol=1e-5)


def test_torch_dense_batched_and_held_pieces_get_the_gradient():
    import torch

    phi = parse("F[1,2](x > 0)")
    x = torch.tensor([[1.0, -1.0, 3.0, -2.0], [0.0, 2.0, -1.0, 0.5]], requires_grad=True)
    t = [0.0, 5.0, 10.0, 15.0]
    rho = phi.robustness({"x": x}, t, interpolation="previous")
    assert rho.tolist() == [[1.0, -1.0, 3.0, -math.inf], [0.0, 2.0, -1.0, -math.inf]]
    rho[0, 0].backward()  # the window [1, 2] lies in the piece held from sample 0
    assert x.grad.tolist() == [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]
    with pytest.raises(STLError, match="counts samples"):
        parse("next(x > 0)").robustness({"x": x}, t, interpolation="previous")


@settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
@given(formulas(max_leaves=4), traces(min_len=4, max_len=10, uniform=True), st.integers(1, 4))
def test_torch_dense_sliding_equals_each_sub_trace(phi, trace, w):
    from stl.backends import torch as tb

    signals, _ = trace
    n = len(signals["x"])
    w = min(w, n)
    got = tb.sliding_robustness(phi, _tensors(signals), w, dt=0.5, interpolation="previous")
    want = [dense.robustness(phi, {k: v[s : s + w] for k, v in signals.items()}, dt=0.5)[0]
            for s in range(n - w + 1)]
    np.testing.assert_array_equal(got.numpy(), np.array(want), err_msg=str(phi))


def _scaled(node, k: float):
    """``node`` with every interval bound multiplied by ``k``."""
    changes = {f.name: _scaled(getattr(node, f.name), k) for f in dataclasses.fields(node)
               if isinstance(getattr(node, f.name), S.Node)}
    if isinstance(getattr(node, "interval", None), S.Interval):
        changes["interval"] = S.Interval(node.interval.lo * k, node.interval.hi * k)
    return dataclasses.replace(node, **changes) if changes else node


def _past_depth(node) -> float:
    """How far back a formula's past windows reach (their lower bound where unbounded)."""
    kids = [_past_depth(k) for k in node.children() if isinstance(k, S.Formula)]
    own = 0.0
    if isinstance(node, (S.Historically, S.Once, S.Since)):
        own = node.interval.lo if node.interval.is_unbounded else node.interval.hi
    return own + max(kids, default=0.0)


@pytest.mark.skipif(P.peer_missing("rtamt") is not None, reason=str(P.peer_missing("rtamt")))
@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas(max_leaves=4, constants=False), traces(min_len=3, max_len=10, uniform=False))
def test_rtamt_dense_time_matches(phi, trace):
    """rtamt's dense-time monitor (piecewise constant) against ours, where windows are inside.

    Conventions that differ (docs/peers.md): rtamt's output signal stops where the horizon
    reaches past the trace, and its past operators read something before the first sample where
    ours see an empty window, so only samples whose windows lie inside the trace are compared
    (t + horizon < t_last, t - past depth >= t_0); its until is
    spelt ``l until (l and r)`` as in discrete time. Bounds here are multiples of 0.5, which
    rtamt's syntax takes as integers: time and bounds are scaled by 2 (robustness does not
    change).
    """
    import rtamt

    assume(math.isfinite(phi.horizon))
    signals, time = trace
    text = P.to_rtamt(_scaled(phi, 2.0), dt=1.0)
    spec = rtamt.StlDenseTimeSpecification()
    for name in ("x", "y", "z"):
        spec.declare_var(name, "float")
    spec.declare_var("out", "float")
    spec.spec = f"out = {text}"
    spec.parse()
    pieces = spec.evaluate(*[[n, [[2 * t, v] for t, v in zip(time.tolist(), signals[n].tolist())]]
                             for n in ("x", "y", "z")])
    starts = np.array([p[0] for p in pieces], dtype=float)
    values = np.array([p[1] for p in pieces], dtype=float)
    ours = dense.robustness(phi, signals, time)
    inside = (time + phi.horizon < time[-1]) & (time - _past_depth(phi) >= time[0])
    k = np.searchsorted(starts, 2 * time[inside], side="right") - 1
    np.testing.assert_allclose(values[k], ours[inside], rtol=1e-12, atol=1e-12, err_msg=text)
