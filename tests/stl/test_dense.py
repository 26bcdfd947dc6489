"""Dense time (signals held between samples): the NumPy backend against a fine-grid reference."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings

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
    with pytest.raises(STLError, match="'linear' is not implemented"):
        phi.robustness({"x": x}, t, interpolation="linear")
    csv = tmp_path / "t.csv"
    csv.write_text("time,x\n0,1\n5,-1\n10,3\n15,-2\n")
    assert main(["check", "F[1,2](x > 0)", str(csv)]) == 1
    assert main(["check", "F[1,2](x > 0)", str(csv), "--interpolation", "previous"]) == 0
    capsys.readouterr()


def test_torch_tensors_are_refused():
    torch = pytest.importorskip("torch")
    with pytest.raises(STLError, match="NumPy arrays only"):
        parse("G[0,1](x > 0)").robustness({"x": torch.zeros(3)}, interpolation="previous")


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
