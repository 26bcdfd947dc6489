"""Issue 13's operators in every evaluation mode: what each supports, and that they agree.

Offline, sampled time (NumPy, torch, the reference): every operator (``test_numpy_backend``,
``test_torch_backend``, ``test_parser``, ``test_peers`` cover them there). Online
(``stl.online``): every operator too, checked here against the offline backend.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from stl import STLError, parse
from stl.online import Monitor
from tests.stl.strategies import formulas, traces
from tests.stl.test_online import SETTINGS, bounded, run_online


@SETTINGS
@given(formulas(max_leaves=6, extended=True), traces(max_len=25))
def test_online_extended_operators_equal_offline(phi, trace):
    phi = bounded(phi)
    signals, time = trace
    stamps, online = run_online(phi, signals, time, [3, 1, 4])
    np.testing.assert_array_equal(stamps, time)
    np.testing.assert_allclose(online, phi.robustness(signals, time), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("text", ["prev(x > 0)", "G[0,1](rise(x > 0))", "next(x > 0) & x > 1"])
def test_online_steps(text):
    phi = parse(text)
    x = np.array([1.0, -1.0, 2.0, 3.0, -2.0, 0.5])
    stamps, online = run_online(phi, {"x": x}, np.arange(6.0), [2, 1, 3])
    np.testing.assert_array_equal(online, phi.robustness({"x": x}))


def test_online_domain_error():
    mon = Monitor(parse("sqrt(x) > 1"))
    with pytest.raises(STLError, match=r"sqrt\(-1\) is undefined"):
        mon.update([0.0, 1.0], {"x": [4.0, -1.0]})


@pytest.mark.parametrize("text", ["prev(x > 0)", "next(x > 0)", "G[0,1](rise(x > 0))", "fall(x > 0)"])
def test_dense_time_refuses_sample_operators(text):
    x, t = np.array([1.0, -1.0, 2.0]), np.array([0.0, 1.0, 3.0])
    with pytest.raises(STLError, match="counts samples: it has no meaning in dense time"):
        parse(text).robustness({"x": x}, t, interpolation="previous")


def test_dense_time_xor_and_functions():
    x, t = np.array([1.0, -1.0, 2.0, 4.0]), np.array([0.0, 1.0, 3.0, 4.0])
    phi = parse("F[0,1](sqrt(abs(x)) > 1 xor x > 3)")
    assert phi.robustness({"x": x}, t, interpolation="previous").tolist() == [0.0, 0.0, 2**0.5 - 1, -1.0]


def test_online_refuses_value_steps_in_one_line():
    with pytest.raises(STLError, match=r"cannot evaluate 'prev\(x\)' \(prev/next of a value\)"):
        Monitor(parse("x - prev(x) <= 0.5"))


def test_dense_time_refuses_value_steps():
    x, t = np.array([1.0, -1.0, 2.0]), np.array([0.0, 1.0, 3.0])
    with pytest.raises(STLError, match="'next\\(x\\)' counts samples"):
        parse("next(x) > x").robustness({"x": x}, t, interpolation="previous")
