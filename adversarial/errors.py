"""The errors of the ``adversarial`` package, all under :class:`stl.STLError`.

::

    STLError                     (stl.errors) every error raised on bad input
    └── AdversarialError         every error of this package
        ├── ConfigError          an unknown hyperparameter or a value of the wrong type
        ├── PluginError          an unknown plugin, or one that failed to import
        │   └── NonFiniteError   a plugin produced a NaN/inf state, observation, signal or action
        ├── SystemCheckError     a plugin that breaks the protocol (see adversarial.checks)
        └── TrainingError        training diverged (NaN/inf) or a run directory is unusable

The CLIs print ``str(err)`` (one line) and exit with status 2 (bad input) or 1 (training failed).
"""

from __future__ import annotations

from stl.errors import STLError

__all__ = ["AdversarialError", "ConfigError", "NonFiniteError", "PluginError", "SystemCheckError",
           "TrainingError"]


class AdversarialError(STLError):
    """Root of the errors of the ``adversarial`` package."""


class ConfigError(AdversarialError):
    """An unknown hyperparameter name, or a value that does not fit its type or range."""


class PluginError(AdversarialError):
    """An unknown plugin name, or a plugin whose entry point failed to import."""


class NonFiniteError(PluginError):
    """A plugin's step, observation, signals or scripted player produced NaN or infinity from
    finite inputs (a plugin's fault: exit status 2). A trained network's non-finite output is a
    :class:`TrainingError` instead (training diverged: exit status 1)."""


class SystemCheckError(AdversarialError):
    """A plugin that does not conform to :class:`adversarial.system.System`."""


class TrainingError(AdversarialError):
    """Training cannot go on: a non-finite objective or gradient, or a bad run directory."""
