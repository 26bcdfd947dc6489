"""The objective J equals a naive loop over windows, evaluated with the NumPy backend."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from adversarial.objective import combine, objective, weigh_violations, window_robustness
from stl.spec import parse_spec

SPEC = """
param xmax = 1
require position: G[0, 0.2](abs(x) <= xmax) weight 0.7
require reach:    F[0, 0.1](v > 0) weight 0.3
"""


def _naive(spec, signals, h, dt):
    """sum over t of sum_i alpha_i R_i(xi[t:t+h]) / sum alpha, per sample, one window at a time."""
    B, T = next(iter(signals.values())).shape
    total = sum(r.weight for r in spec.requirements)
    out = np.zeros(B)
    for b in range(B):
        for t in range(T - h + 1):
            window = {k: v[b, t:t + h].numpy().astype(np.float64) for k, v in signals.items()}
            out[b] += sum(r.weight * r.formula.robustness(window, dt=dt)[0]
                          for r in spec.requirements) / total
    return out


@pytest.mark.parametrize("h", [1, 4, 10])
def test_objective_equals_naive_loop(h):
    spec = parse_spec(SPEC)
    gen = torch.Generator().manual_seed(0)
    signals = {"x": torch.randn(3, 12, generator=gen, dtype=torch.float64),
               "v": torch.randn(3, 12, generator=gen, dtype=torch.float64)}
    per_sample = objective(spec, signals, h, dt=0.05, per_sample=True)
    np.testing.assert_allclose(per_sample.numpy(), _naive(spec, signals, h, 0.05), rtol=1e-12)
    assert objective(spec, signals, h, dt=0.05).item() == pytest.approx(per_sample.mean().item())
    assert combine(spec, window_robustness(spec, signals, h, dt=0.05)).shape == (3, 12 - h + 1)


def test_smooth_semantics_is_differentiable():
    spec = parse_spec(SPEC)
    x = torch.randn(2, 8, dtype=torch.float64, requires_grad=True)
    v = torch.randn(2, 8, dtype=torch.float64, requires_grad=True)
    J = objective(spec, {"x": x, "v": v}, 4, dt=0.05, semantics="smooth", temperature=10.0)
    J.backward()
    assert torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0


def _random_windows(seed: int):
    """The spec, random signals ``[4, 12]`` and their window robustness (h = 4)."""
    spec = parse_spec(SPEC)
    gen = torch.Generator().manual_seed(seed)
    signals = {"x": torch.randn(4, 12, generator=gen, dtype=torch.float64),
               "v": torch.randn(4, 12, generator=gen, dtype=torch.float64)}
    return spec, signals, window_robustness(spec, signals, 4, dt=0.05)


def test_violation_weight_scales_only_the_violated_windows():
    spec, signals, per = _random_windows(1)
    weighted = weigh_violations(per, 7.0)
    for name, rho in per.items():
        assert (rho < 0).any() and (rho > 0).any()
        torch.testing.assert_close(weighted[name], torch.where(rho < 0, 7 * rho, rho), rtol=0, atol=0)
    assert weigh_violations(per, 1.0) == per
    # J of the weighted robustness = the naive J minus 6 times the violated windows' robustness
    J = combine(spec, weighted).sum(dim=-1)
    negative = combine(spec, {k: v.clamp(max=0) for k, v in per.items()}).sum(dim=-1)
    np.testing.assert_allclose(J.numpy(), _naive(spec, signals, 4, 0.05) + 6 * negative.numpy(), rtol=1e-12)


def test_violation_margins_move_the_kink_and_keep_the_map_continuous():
    _, _, per = _random_windows(2)
    name, other = list(per)
    m = float(per[name].abs().median())
    weighted = weigh_violations(per, 7.0, {name: m})
    rho = per[name]
    assert ((rho > 0) & (rho < m)).any()  # some satisfied windows are inside the margin
    torch.testing.assert_close(weighted[name], torch.where(rho < m, m + 7 * (rho - m), rho), rtol=0, atol=0)
    torch.testing.assert_close(weighted[other], weigh_violations(per, 7.0)[other], rtol=0, atol=0)
    # continuous at the margin, and the slope below it is the weight's
    at = torch.tensor([m - 1e-9, m, m + 1e-9], dtype=torch.float64)
    out = weigh_violations({name: at}, 7.0, {name: m})[name]
    np.testing.assert_allclose(out.numpy(), [m - 7e-9, m, m + 1e-9], rtol=0, atol=1e-15)
    assert weigh_violations(per, 1.0, {name: m}) == per  # weight 1: no kink to move


def test_violation_weights_set_one_requirements_weight():
    _, _, per = _random_windows(2)
    name, other = list(per)
    weighted = weigh_violations(per, 7.0, weights={name: 3.0})
    rho = per[name]
    assert (rho < 0).any()
    torch.testing.assert_close(weighted[name], torch.where(rho < 0, 3 * rho, rho), rtol=0, atol=0)
    torch.testing.assert_close(weighted[other], weigh_violations(per, 7.0)[other], rtol=0, atol=0)
    # weight 1 elsewhere still weighs the one named
    assert not torch.equal(weigh_violations(per, 1.0, weights={name: 3.0})[name], per[name])
