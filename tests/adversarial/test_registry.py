"""Plugin discovery: entry points, in-process registration, broken and unknown plugins."""

from __future__ import annotations

import warnings
from importlib import metadata

import pytest

from adversarial import registry
from adversarial.errors import PluginError
from adversarial.registry import (
    PluginWarning,
    available_plugins,
    list_plugins,
    load_plugin,
    make_system,
    register,
)
from tests.adversarial.toy import DoubleIntegrator


@pytest.fixture
def fake_entry_points(monkeypatch):
    """Replace the installed entry points by a working one and a broken one."""
    eps = [
        metadata.EntryPoint("toy_ep", "tests.adversarial.toy:DoubleIntegrator", registry.GROUP),
        metadata.EntryPoint("broken", "tests.adversarial.no_such_module:Thing", registry.GROUP),
    ]
    monkeypatch.setattr(registry.metadata, "entry_points", lambda group: [e for e in eps if e.group == group])
    monkeypatch.setattr(registry, "_loaded", {})
    return eps


def test_entry_point_loads_lazily(fake_entry_points):
    assert available_plugins() == ["broken", "toy_ep"]
    assert load_plugin("toy_ep") is DoubleIntegrator


def test_broken_plugin_is_skipped_with_one_warning(fake_entry_points):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plugins = list_plugins()
    assert list(plugins) == ["toy_ep"]
    [w] = [w for w in caught if issubclass(w.category, PluginWarning)]
    text = str(w.message)
    assert "'broken'" in text and "ModuleNotFoundError" in text and "\n" not in text


def test_loading_a_broken_plugin_names_the_exception(fake_entry_points):
    with pytest.raises(PluginError, match=r"plugin 'broken' .* failed to load: ModuleNotFoundError"):
        load_plugin("broken")


def test_unknown_plugin_lists_the_available_ones(fake_entry_points):
    # Only plugins that load are offered; the broken one is named as broken.
    with pytest.raises(PluginError, match=r"unknown plugin 'toy_e' \(did you mean 'toy_ep'\?\); "
                                          r"available: toy_ep; broken, failing to import: "
                                          r"broken \(ModuleNotFoundError\)$"):
        load_plugin("toy_e")


def test_register_overrides_and_rejects_non_systems(fake_entry_points, registered_toy):
    assert load_plugin("toy") is DoubleIntegrator
    with pytest.warns(PluginWarning):
        assert "toy" in list_plugins()
    with pytest.raises(TypeError, match="System subclass"):
        register("bad", object)  # type: ignore[arg-type]


def test_make_system_sets_dt():
    assert make_system(DoubleIntegrator, dt=0.1).dt == 0.1
    assert make_system(DoubleIntegrator).dt == 0.05
