"""Plugin variants: per-instance declarations, typed system parameters, the plugin's dt.

``Chain`` is the toy double integrator repeated ``n`` times: its state names, signals, defender
action box and observations depend on the parameter ``n``, and its disturbance box on ``w_max``
(which the trained networks still fit, so ``adveval --system w_max=...`` may change it).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import torch

from adversarial.cli import eval_main, train_main
from adversarial.errors import ConfigError, PluginError
from adversarial.registry import make_system, register, unregister
from adversarial.system import ActionSpace, Signal
from tests.adversarial.conftest import FAST
from tests.adversarial.toy import Constant, DoubleIntegrator

SETS = [a for s in FAST for a in ("--set", s)]


@dataclass(frozen=True)
class ChainParams:
    n: int = field(default=1, metadata={"doc": "number of masses"})
    w_max: float = field(default=0.5, metadata={"doc": "disturbance bound", "unit": "m/s^2"})

    def __post_init__(self) -> None:
        if not 1 <= self.n <= 8:
            raise ValueError(f"n = {self.n}: expected an integer in [1, 8]")
        if not 0 < self.w_max <= 1:
            raise ValueError(f"w_max = {self.w_max}: expected a number in (0, 1]")


class PDs(Constant):
    """``a_i = clip(-2 x_i - 2 v_i)`` for every mass."""

    def __init__(self, space: ActionSpace) -> None:
        self.space = space

    def act(self, state, obs, step, memory):
        n = state.shape[1] // 2
        return self.space.clip(-2 * obs[:, :n] - 2 * obs[:, n:]), memory


class Chain(DoubleIntegrator):
    """``n`` double integrators side by side, one common disturbance."""

    name = "chain"
    description = "n double integrators (test plugin with parameter-dependent declarations)"
    Params = ChainParams
    evaluation_params = ("w_max",)
    default_spec = Path(__file__).with_name("chain.stl")

    def __init__(self, params=None, *, dt=None):
        super().__init__(params, dt=dt)
        n, w = self.params.n, self.params.w_max
        self.state_names = tuple(f"x{i}" for i in range(n)) + tuple(f"v{i}" for i in range(n))
        self.signals = tuple(Signal(s, "m" if s[0] == "x" else "m/s") for s in self.state_names)
        self.defender_action = ActionSpace(tuple(f"a{i}" for i in range(n)), (-1.0,) * n, (1.0,) * n)
        self.attacker_action = ActionSpace(("w",), (-w,), (w,))
        self.defender_obs = self.attacker_obs = self.state_names

    def step(self, state, u_a, u_e, t):
        n = self.params.n
        acc = u_a + u_e
        x, v = state[:, :n], state[:, n:]
        return torch.cat([x + v * self.dt + 0.5 * acc * self.dt**2, v + acc * self.dt], dim=1)

    def signal_values(self, trajectory):
        return {name: trajectory[..., i] for i, name in enumerate(self.state_names)}

    def sample_initial(self, n, generator, split="train", dtype=torch.float32):
        r = torch.rand((n, len(self.state_names)), generator=generator, dtype=dtype)
        return r - 0.5

    def baselines(self):
        return {"pd": PDs(self.defender_action)}

    def scripted_environments(self):
        return {"zero": Constant(0.0), "push": Constant(self.params.w_max)}

    def certify(self, initial, steps):
        return super().certify(initial[:, :2], steps)[: initial.shape[0]] * 0


@pytest.fixture
def chain():
    register("chain", Chain)
    yield Chain
    unregister("chain")


def _err(capsys):
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err


def test_declarations_follow_the_parameters():
    three = make_system(Chain, {"n": "3", "w_max": 0.25})
    assert three.signal_names() == ("x0", "x1", "x2", "v0", "v1", "v2")
    assert three.defender_action.dim == 3 and three.attacker_action.high == (0.25,)
    assert Chain().signal_names() == ("x0", "v0")  # instances do not share declarations


def test_params_are_recorded_honoured_on_resume_and_checked(chain, tmp_path, capsys):
    toml = tmp_path / "c.toml"
    toml.write_text("iterations = 2\n[system]\nn = 2\nw_max = 0.5\n")
    spec = tmp_path / "third.stl"
    spec.write_text("require third: G[0, 0.2](abs(x2) <= 1)\n")
    out = tmp_path / "run"
    assert train_main(["--plugin", "chain", "--no-progress", "--no-eval", "--out", str(out),
                       *SETS, "--set", "iterations=2", "--config", str(toml), "--spec", str(spec),
                       "--system", "n=3"]) == 0  # the flag beats the [system] table
    record = json.loads((out / "config.json").read_text())
    assert record["system"] == {"dt": 0.05, "params": {"n": 3, "w_max": 0.5}}
    assert record["config"]["dt"] == 0.05
    # Resume rebuilds the n = 3 system (a 1-mass system would refuse the spec's x2).
    assert train_main(["--resume", str(out), "--iterations", "3", "--no-progress", "--no-eval"]) == 0
    assert train_main(["--resume", str(out), "--iterations", "2", "--no-progress"]) == 2
    assert "--iterations 2 is below the 3 iterations already done" in _err(capsys)
    assert train_main(["--resume", str(out), "--system", "n=2"]) == 2
    assert "only --iterations and --device may change" in _err(capsys)


def test_adveval_changes_only_what_the_plugin_allows(chain, tmp_path, capsys):
    out = tmp_path / "run"
    assert train_main(["--plugin", "chain", "--no-progress", "--no-eval", "--out", str(out),
                       *SETS, "--set", "iterations=1"]) == 0
    assert eval_main([str(out), "--system", "n=2"]) == 2
    assert "does not declare that its trained networks fit another n (evaluation_params: w_max)" \
        in _err(capsys)
    assert eval_main([str(out), "--system", "w_max=0.25"]) == 0
    changed = out / "eval-w_max=0.25"
    assert json.loads((changed / "evaluation.json").read_text())["system"]["params"] == \
        {"n": 1, "w_max": 0.25}
    assert (changed / "report.json").exists() and not (out / "report.json").exists()


@pytest.mark.parametrize("args, needle", [
    (["--system", "nn=3"], "unknown chain system parameter 'nn' (did you mean 'n'?); known: n, w_max"),
    (["--system", "n=9"], "n = 9: expected an integer in [1, 8]"),
    (["--system", "n=two"], "n = 'two': expected int"),
    (["--system", "n"], "--system 'n': expected KEY=VALUE"),
    (["--dt", "-1"], "dt = -1.0 (chain): expected a positive number"),
])
def test_bad_system_parameters_exit_2(chain, tmp_path, capsys, args, needle):
    assert train_main(["--plugin", "chain", "--no-progress", "--out", str(tmp_path / "r"), *SETS,
                       *args]) == 2
    err = _err(capsys)
    assert needle in err, err


def test_list_params(chain, capsys):
    assert train_main(["--plugin", "chain", "--list-params"]) == 0
    out = capsys.readouterr().out
    assert "n " in out and "number of masses" in out and "disturbance bound [m/s^2]" in out


class Minutes(DoubleIntegrator):
    """A plugin whose time unit is the minute."""

    dt = 1.0


def test_the_plugins_dt_is_the_default_and_a_flag_overrides_it(tmp_path):
    register("minutes", Minutes)
    try:
        for extra, expected in (([], 1.0), (["--dt", "0.5"], 0.5), (["--set", "dt=0.25"], 0.25)):
            out = tmp_path / f"run{expected}"
            assert train_main(["--plugin", "minutes", "--no-progress", "--no-eval", "--out", str(out),
                               *SETS, "--set", "iterations=1", *extra]) == 0
            record = json.loads((out / "config.json").read_text())
            assert record["system"]["dt"] == record["config"]["dt"] == expected
    finally:
        unregister("minutes")


def test_dt_is_not_a_default_hyperparameter():
    class Old(DoubleIntegrator):
        default_hparams = {"dt": 0.1}

    from adversarial.checks import check_system
    from adversarial.errors import SystemCheckError

    with pytest.raises(SystemCheckError, match="declare the plugin's sampling period as its class "
                                               "attribute dt"):
        check_system(Old())


def test_make_system_does_not_guess_constructors():
    class OwnInit(DoubleIntegrator):
        def __init__(self, gain: float = 1.0):
            super().__init__()

    class Raises(DoubleIntegrator):
        def __init__(self, params=None, *, dt=None):
            raise TypeError("inner bug")

    with pytest.raises(PluginError, match=r"OwnInit\(gain: 'float' = 1.0\) must accept the keyword "
                                          r"arguments params= and dt="):
        make_system(OwnInit)
    # A TypeError from inside a constructor is the plugin's bug, reported, never retried.
    with pytest.raises(PluginError, match="cannot be created: TypeError: inner bug"):
        make_system(Raises)
    with pytest.raises(ConfigError, match="has none"):
        make_system(DoubleIntegrator, {"gain": 2})
