"""The example spaces in sweeps/: one per built-in plugin, valid, containing the defaults."""

from __future__ import annotations

from pathlib import Path

import pytest

from adversarial.registry import available_plugins, load_plugin, make_system
from adversarial.sweep.cli import _base_point
from adversarial.sweep.space import load_space
from stl.spec import load_spec

SWEEPS = Path(__file__).resolve().parents[2] / "sweeps"


def test_every_builtin_plugin_has_an_example_space():
    shipped = {p.stem for p in SWEEPS.glob("*.toml")}
    assert {"platoon", "platoon-n", "cartpole", "platoon-energy"} <= shipped
    assert shipped <= set(available_plugins())


@pytest.mark.parametrize("path", sorted(SWEEPS.glob("*.toml")), ids=lambda p: p.stem)
def test_example_space_is_valid_and_contains_the_defaults(path):
    from adversarial.config import resolve_config

    space = load_space(path)
    system = make_system(load_plugin(path.stem))
    spec = load_spec(system.default_spec)
    space.check_weights(spec.names, str(path))
    cfg = resolve_config(plugin_defaults=system.default_hparams)
    # The shipped recipe is the sweep's first trial, so every sweep measures the defaults too.
    assert _base_point(space, cfg, spec) is not None
    assert space.settings["trials"] >= 8
