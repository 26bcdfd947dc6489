"""Fixtures shared by the plugin tests: each test module defines its own ``system`` fixture."""

from __future__ import annotations

import pytest
import torch


@pytest.fixture(scope="module")
def test_states(system) -> torch.Tensor:
    """300 test-split initial states of the module's ``system`` (seed 0, float64)."""
    return system.sample_initial(300, torch.Generator().manual_seed(0), "test", torch.float64)
