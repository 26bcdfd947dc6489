"""The objective J equals a naive loop over windows, evaluated with the NumPy backend."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from adversarial.objective import combine, objective, window_robustness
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
