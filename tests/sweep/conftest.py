"""Fixtures of the sweep tests: tiny toy budgets, and one local Ray for the whole module."""

from __future__ import annotations

import pytest

from tests.adversarial.conftest import FAST, _one_torch_thread, registered_toy  # noqa: F401

# A trial of the toy plugin in well under a second of training.
TINY = [*FAST, "n_scenarios=1"]
SETS = [a for s in TINY for a in ("--set", s)]


@pytest.fixture(scope="session")
def local_ray():
    """A local Ray on the loopback interface, shared by the tests that need one (startup is slow).

    Yields its address, so that a test can also join it from another process (``--address``).
    """
    import os

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="warning",
             _node_ip_address="127.0.0.1", object_store_memory=128 * 1024**2)
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()
