"""Fixtures of the adversarial tests: the toy plugin, a small config, its spec."""

from __future__ import annotations

import pytest

from adversarial.config import resolve_config
from adversarial.registry import register, unregister
from stl.spec import load_spec
from tests.adversarial.toy import DoubleIntegrator

# Small enough that a whole training run takes well under a second.
FAST = ["iterations=4", "batch_size=8", "H=10", "h=5", "n_test=24", "H_test=20",
        "checkpoint_every=2", "n_scenarios=2"]


@pytest.fixture
def toy() -> DoubleIntegrator:
    return DoubleIntegrator(dt=0.05)


@pytest.fixture
def toy_spec():
    return load_spec(DoubleIntegrator.default_spec)


@pytest.fixture
def fast_config():
    def make(*extra: str):
        return resolve_config(plugin_defaults=DoubleIntegrator.default_hparams,
                              overrides=[*FAST, *extra])
    return make


@pytest.fixture
def registered_toy():
    register("toy", DoubleIntegrator)
    yield DoubleIntegrator
    unregister("toy")


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Small tensors run fastest on one thread (and a busy CI machine makes threads spin)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
