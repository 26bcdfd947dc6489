"""The conformance checker: the toy and every registered plugin pass; broken plugins fail."""

from __future__ import annotations

import pytest
import torch

from adversarial.checks import check_system
from adversarial.errors import SystemCheckError
from adversarial.registry import available_plugins, load_plugin, make_system
from adversarial.system import ActionSpace
from tests.adversarial.toy import Constant, DoubleIntegrator


def test_toy_conforms(toy):
    check_system(toy)


# Every entry point, broken ones included: a plugin that fails to import fails here, never skips.
@pytest.mark.parametrize("name", available_plugins())
def test_every_registered_plugin_conforms(name):
    check_system(make_system(load_plugin(name)))


class _OutOfBox(DoubleIntegrator):
    def scripted_environments(self):
        return {"too_strong": Constant(2.0)}


class _WrongShape(DoubleIntegrator):
    def step(self, state, u_a, u_e, t):
        return super().step(state, u_a, u_e, t)[:, :1]


class _Unseeded(DoubleIntegrator):
    def sample_initial(self, n, generator, split="train", dtype=torch.float32):
        return torch.rand((n, 2), dtype=dtype)


class _MissingSignal(DoubleIntegrator):
    def signal_values(self, trajectory):
        return {"x": trajectory[..., 0]}


class _NoBaseline(DoubleIntegrator):
    def baselines(self):
        return {}


class _BadBox(DoubleIntegrator):
    defender_action = ActionSpace(("a", "b"), (-1.0, -1.0), (1.0, 1.0))


class _FlatPrior(DoubleIntegrator):
    def defender_prior(self, obs):
        return -obs[:, 0]  # [B], not [B, 1]: a residual would broadcast to [B, B]


class _FailingPrior(DoubleIntegrator):
    def defender_prior(self, obs):
        return obs @ torch.ones(3, 1, dtype=obs.dtype)


@pytest.mark.parametrize("cls, match", [
    (_FlatPrior, r"defender_prior \(dtype torch.float32\) has shape \[8\], expected \[8, 1\]"),
    (_FailingPrior, r"defender_prior raised RuntimeError"),
    (_OutOfBox, r"'too_strong' leaves its action box"),
    (_WrongShape, r"step has shape \[8, 1\], expected \[8, 2\]"),
    (_Unseeded, r"differs for the same generator seed"),
    (_MissingSignal, r"signal_values lacks \['v'\]"),
    (_NoBaseline, r"at least one classical controller"),
    # The second action component is declared but never used by step: caught before the baseline.
    (_BadBox, r"gradient of step with respect to u_a\[:, 1\] \('b'\) is zero for all 8 probe"),
])
def test_breaches_are_reported(cls, match):
    with pytest.raises(SystemCheckError, match=match):
        check_system(cls())
