"""Hyperparameter resolution: layer order, parsing, and one clear error per bad input."""

from __future__ import annotations

import pytest

from adversarial.config import TrainConfig, parse_override, resolve_config
from adversarial.errors import ConfigError


def test_defaults_are_the_papers():
    cfg = TrainConfig()
    assert (cfg.H, cfg.h, cfg.attacker_steps, cfg.defender_steps) == (40, 10, 1, 2)
    assert cfg.dt is None  # the plugin's sampling period (the platoon's is the paper's 0.05)
    assert cfg.attacker_hidden == (10,) and cfg.defender_hidden == (10, 10)
    assert (cfg.H_test, cfg.n_test, cfg.dtype, cfg.semantics) == (200, 1000, "float32", "exact")


def test_layers_resolve_in_order(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text("H = 50\nbatch_size = 64\n[train]\nlr_defender = 0.01\n")
    cfg = resolve_config(
        plugin_defaults={"H": 60, "batch_size": 32, "iterations": 7, "seed": 3},
        config_file=toml,
        overrides=["batch_size=16"],
        seed=9,
    )
    assert cfg.H == 50  # file beats plugin
    assert cfg.batch_size == 16  # --set beats file
    assert cfg.iterations == 7  # plugin beats library
    assert cfg.lr_defender == 0.01  # [train] table is read
    assert cfg.seed == 9  # explicit flags win


@pytest.mark.parametrize("text, key, value", [
    ("defender_hidden=16,16", "defender_hidden", (16, 16)),
    ("defender_hidden=[8, 4]", "defender_hidden", (8, 4)),
    ("grad_clip=none", "grad_clip", None),
    ("temperature=2.5", "temperature", 2.5),
    ("scripted_envs=push,zero", "scripted_envs", ("push", "zero")),
    ("H_max=80", "H_max", 80),
    ("eval_attacker_horizon=200", "eval_attacker_horizon", 200),
    ("eval_attacker_horizon=none", "eval_attacker_horizon", None),
])
def test_overrides_parse(text, key, value):
    assert parse_override(text) == (key, value)


@pytest.mark.parametrize("kwargs, match", [
    ({"overrides": ["itertions=3"]}, r"unknown hyperparameter 'itertions'.*did you mean 'iterations'"),
    ({"overrides": ["batch_size=big"]}, r"batch_size = 'big' \(--set\): expected int"),
    ({"overrides": ["batch_size"]}, r"expected KEY=VALUE"),
    ({"overrides": ["batch_size=0"]}, r"batch_size = 0: expected an integer >= 1"),
    ({"overrides": ["semantics=fuzzy"]}, r"semantics = 'fuzzy': expected one of exact"),
    ({"overrides": ["h=100"]}, r"h = 100: expected a window of at most H \+ 1"),
    ({"overrides": ["scripted_mix=1.5"]}, r"scripted_mix"),
    ({"overrides": ["violation_weight=0.5"]}, r"violation_weight = 0.5: expected a finite number >= 1"),
    ({"overrides": ["eval_attacker_lr=0"]}, r"eval_attacker_lr = 0.0: expected None \(lr_attacker\) or a positive"),
    ({"overrides": ["eval_attacker_batch=0"]}, r"eval_attacker_batch = 0: expected None \(batch_size\)"),
    ({"overrides": ["eval_attacker_horizon=3"]}, r"eval_attacker_horizon = 3: expected None .* >= max\(1, h - 1\) = 9"),
    ({"plugin_defaults": {"hiden": 3}}, r"'hiden' \(plugin default_hparams\)"),
    ({"plugin_defaults": {"H": "forty"}}, r"H = 'forty'"),
    ({"config_file": "/no/such/file.toml"}, r"config file not found"),
])
def test_bad_input_is_one_clear_error(kwargs, match):
    with pytest.raises(ConfigError, match=match) as info:
        resolve_config(**kwargs)
    assert "\n" not in str(info.value)


def test_bad_toml(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("H = = 3\n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        resolve_config(config_file=bad)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("lr_atacker = 0.1\n")
    with pytest.raises(ConfigError, match=r"did you mean 'lr_attacker'"):
        resolve_config(config_file=unknown)


def test_schedules():
    cfg = resolve_config(overrides=["iterations=11", "H=20", "H_max=40", "curriculum_fraction=1",
                                    "temperature=1", "temperature_final=100"])
    assert [cfg.horizon_at(i) for i in (0, 5, 10)] == [20, 30, 40]
    assert cfg.temperature_at(0) == pytest.approx(1.0)
    assert cfg.temperature_at(5) == pytest.approx(10.0)
    assert cfg.temperature_at(10) == pytest.approx(100.0)
    assert TrainConfig().horizon_at(123) == 40 and TrainConfig().temperature_at(3) is None


def test_to_dict_round_trips():
    cfg = resolve_config(overrides=["defender_hidden=4,4", "scripted_envs=a"])
    assert resolve_config(recorded=cfg.to_dict()) == cfg
    assert cfg.replace(H=12).H == 12
    with pytest.raises(ConfigError, match="did you mean 'H'"):
        cfg.replace(HH=1)
