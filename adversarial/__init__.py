"""Adversarial training of controllers against STL specs (Bortolussi et al., IFAC 2021).

A system plugin (:class:`System`) declares its dynamics, observations, bounded actions, signals,
baselines and scripted environments; :class:`Trainer` plays the minmax game between a defender
network and an attacker population on the spec's windowed robustness; :func:`evaluate` and
:func:`write_report` score every controller against every environment on a test set.

Example:
    >>> from adversarial import TrainConfig
    >>> TrainConfig().H, TrainConfig().h
    (40, 10)
"""

from adversarial.checks import check_system
from adversarial.config import TrainConfig, resolve_config
from adversarial.errors import (
    AdversarialError,
    ConfigError,
    PluginError,
    SystemCheckError,
    TrainingError,
)
from adversarial.evaluation import Evaluation, evaluate
from adversarial.objective import objective
from adversarial.policies import AttackerPopulation, Defender
from adversarial.registry import list_plugins, load_plugin, make_system, register
from adversarial.report import write_report
from adversarial.rollout import Rollout, rollout
from adversarial.system import ActionSpace, Controller, Environment, Signal, System, Verdict
from adversarial.training import Trainer

__all__ = [
    "ActionSpace",
    "AdversarialError",
    "AttackerPopulation",
    "ConfigError",
    "Controller",
    "Defender",
    "Environment",
    "Evaluation",
    "PluginError",
    "Rollout",
    "Signal",
    "System",
    "SystemCheckError",
    "TrainConfig",
    "Trainer",
    "TrainingError",
    "Verdict",
    "check_system",
    "evaluate",
    "list_plugins",
    "load_plugin",
    "make_system",
    "objective",
    "register",
    "resolve_config",
    "rollout",
    "write_report",
]
