"""The shared plugin pieces: scripted profiles, PID, trajectory plots, state-dependent boxes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from adversarial import profiles
from adversarial.checks import check_system
from adversarial.errors import SystemCheckError
from adversarial.pid import PID
from adversarial.plotting import Panel, default_panels, plot_runs, spec_thresholds
from adversarial.policies import (
    AttackerEnvironment,
    AttackerPopulation,
    Defender,
    DefenderController,
)
from adversarial.rollout import rollout
from adversarial.system import ActionSpace
from stl import parse_spec
from tests.adversarial.toy import DoubleIntegrator

F64 = torch.float64


class TwoOutputs(DoubleIntegrator):
    """The toy with a two-component attacker, ``w`` and a gain ``g`` in [0, 2]."""

    attacker_action = ActionSpace(("w", "g"), (-0.5, 0.0), (0.5, 2.0))

    def step(self, state, u_a, u_e, t):
        return super().step(state, u_a, u_e[:, :1] * u_e[:, 1:], t)


class SpeedLimited(DoubleIntegrator):
    """The toy whose defender may push only ``1 / (1 + |v|)``: a state-dependent box."""

    def action_bounds(self, state, player):
        if player == "attacker":
            return super().action_bounds(state, player)
        limit = 1.0 / (1.0 + state[:, 1:2].abs())
        return -limit, limit

    def baselines(self):  # the toy's PD clips to the declared box: it would leave this one
        return {"pd": PID(self, measure="x", kp=-2.0, kd=-2.0, rate="v")}


def _actions(system, env, steps=40, batch=3, seed=0):
    s = torch.zeros(batch, 2, dtype=F64)
    gen = torch.Generator().manual_seed(seed)
    return rollout(system, PID(system, measure="x", kp=-1.0), env, s, steps, generator=gen).u_e


def test_profiles_compose_per_component():
    system = TwoOutputs(dt=0.25)
    env = profiles.Scripted(system, "attacker", {"g": profiles.schedule([(1.0, "high"), (1.0, 0.5)]), "w": profiles.bang_bang(0.5)})
    u = _actions(system, env, steps=8)[0].numpy()
    np.testing.assert_array_equal(u[:, 0], [0.5, 0.5, -0.5, -0.5] * 2)
    np.testing.assert_array_equal(u[:, 1], [2.0] * 4 + [0.5] * 4)


def test_levels_and_clipping():
    system = TwoOutputs(dt=0.1)
    env = profiles.Scripted(system, "attacker", {"w": profiles.constant(7.0), "g": profiles.full_low()})
    u = _actions(system, env, steps=3)
    assert (u[..., 0] == 0.5).all() and (u[..., 1] == 0.0).all()  # 7 is clipped to the box
    env = profiles.Scripted(system, "attacker", {"w": profiles.sine(2.0, 1.0, offset="mid"), "g": profiles.constant("mid")})
    u = _actions(system, env, steps=20)
    assert u[..., 0].max() == 0.5 and u[..., 0].min() == -0.5 and (u[..., 1] == 1.0).all()


def test_smooth_random_is_seeded_smooth_and_varied():
    system = TwoOutputs(dt=0.05)
    env = profiles.Scripted(system, "attacker", {"w": profiles.smooth_random(amplitude=(0.1, 0.3)), "g": profiles.full_high()})
    a, b, c = (_actions(system, env, 200, batch=4, seed=s)[..., 0] for s in (1, 1, 2))
    assert torch.equal(a, b) and not torch.equal(a, c)
    # smooth: a step changes it by at most sum(2 pi f A dt) = 2 pi 0.5 0.9 0.05 ~ 0.14
    assert a.diff(dim=1).abs().max() < 0.15 and a.std(dim=1).min() > 0.01
    with pytest.raises(TypeError, match="no fixed sequence"):
        profiles.smooth_random().sequence(3, 0.1, -1.0, 1.0)


def test_sequence_matches_the_rollout():
    system = TwoOutputs(dt=0.05)
    profile = profiles.schedule([(0.3, "low"), (math.inf, 0.25)], repeat=False)
    env = profiles.Scripted(system, "attacker", {"w": profile, "g": profiles.full_high()})
    np.testing.assert_array_equal(_actions(system, env, 30)[0, :, 0].numpy(),
                                  profile.sequence(30, 0.05, -0.5, 0.5))


class TwoOutputsPerRow(TwoOutputs):
    """The same box as :class:`TwoOutputs`, given per row: the general (state-dependent) path."""

    def action_bounds(self, state, player):
        low, high = super().action_bounds(state, player)
        return low.expand(state.shape[0], -1), high.expand(state.shape[0], -1)


@pytest.mark.parametrize("make", [
    lambda: {"w": profiles.bang_bang(0.5), "g": profiles.schedule([(0.5, "high"), (0.5, 0.3)])},
    lambda: {"w": profiles.sine(0.7, 1.3, offset="mid", phase=0.4), "g": profiles.constant("mid")},
    lambda: {"w": profiles.smooth_random(), "g": profiles.full_low()},
    lambda: {"w": profiles.constant(0.1), "g": profiles.constant(9.0)},
])
def test_a_fixed_box_gives_the_actions_of_the_per_row_box_bit_for_bit(make):
    fixed, per_row = TwoOutputs(dt=0.1), TwoOutputsPerRow(dt=0.1)
    a = _actions(fixed, profiles.Scripted(fixed, "attacker", make()), steps=30, batch=4, seed=3)
    b = _actions(per_row, profiles.Scripted(per_row, "attacker", make()), steps=30, batch=4, seed=3)
    assert torch.equal(a, b)


def test_a_scripted_action_of_numbers_and_bounds_is_built_once_per_rollout():
    system = TwoOutputs(dt=0.25)
    env = profiles.Scripted(system, "attacker", {"w": profiles.bang_bang(0.5), "g": profiles.constant(0.5)})
    s = torch.zeros(3, 2, dtype=F64)
    memory = env.reset(s)
    first, second, third = (env.act(s, s, i, memory)[0] for i in (0, 2, 4))
    assert first.data_ptr() == third.data_ptr() != second.data_ptr()  # high, low, high again
    assert first.tolist() == [[0.5, 0.5]] * 3 and second.tolist() == [[-0.5, 0.5]] * 3
    assert len(memory.actions) == 2


def test_bad_profiles_are_reported():
    system = TwoOutputs()
    with pytest.raises(ValueError, match=r"missing \['g'\]"):
        profiles.Scripted(system, "attacker", {"w": profiles.constant(0.0)})
    with pytest.raises(ValueError, match=r"unknown \['z'\]"):
        profiles.Scripted(system, "attacker", {"w": profiles.constant(0.0), "g": profiles.full_low(), "z": profiles.full_low()})
    with pytest.raises(ValueError, match="level"):
        profiles.constant("top")
    with pytest.raises(ValueError, match="half_period"):
        profiles.bang_bang(0.0)
    with pytest.raises(ValueError, match="durations"):
        profiles.schedule([(0.0, 1.0)])


def test_pid_law_on_named_observations():
    system = DoubleIntegrator(dt=0.5)
    pid = PID(system, measure="x", setpoint=1.0, setpoint_gain={"v": 0.5}, kp=0.2, ki=0.1, kd=0.3,
              rate="v", feedforward=0.05, i_max=0.4)
    s = torch.tensor([[2.0, 1.0]], dtype=F64)
    memory = pid.reset(s)
    u, memory = pid.act(s, s, 0, memory)
    e = 2.0 - (1.0 + 0.5 * 1.0)
    assert u.item() == pytest.approx(0.2 * e + 0.1 * (e * 0.5) + 0.3 * 1.0 + 0.05)
    for _ in range(10):  # the integral saturates at i_max
        u, memory = pid.act(s, s, 1, memory)
    assert u.item() == pytest.approx(0.2 * e + 0.1 * 0.4 + 0.3 + 0.05)


def test_pid_without_rate_differences_the_error_and_clips():
    system = DoubleIntegrator(dt=0.5)
    pid = PID(system, measure={"x": 1.0, "v": -1.0}, kp=0.0, kd=1.0)
    s0, s1 = torch.tensor([[0.0, 0.0]]), torch.tensor([[0.1, 0.0]])
    u0, memory = pid.act(s0, s0, 0, pid.reset(s0))
    u1, _ = pid.act(s1, s1, 1, memory)
    assert u0.item() == 0.0 and u1.item() == pytest.approx(0.2)
    big = torch.tensor([[100.0, 0.0]])
    assert PID(system, measure="x", kp=1.0).act(big, big, 0, pid.reset(big))[0].item() == 1.0
    with pytest.raises(ValueError, match="not an observation"):
        PID(system, measure="gap", kp=1.0)
    with pytest.raises(ValueError, match="name the output"):
        PID(TwoOutputs(), measure="x", kp=1.0, player="attacker")


def test_state_dependent_box_is_honoured_by_every_player():
    system = SpeedLimited(dt=0.05)
    check_system(system)
    with pytest.raises(SystemCheckError, match="leaves its action box"):
        check_system(type("Clipless", (SpeedLimited,), {"baselines": DoubleIntegrator.baselines})())
    s = system.sample_initial(64, torch.Generator().manual_seed(0), "train", F64) * 4
    limit = 1.0 / (1.0 + s[:, 1:2].abs())
    defender = Defender(system, generator=torch.Generator().manual_seed(1)).double()
    with torch.no_grad():
        for p in defender.parameters():
            p.mul_(50)  # saturate the tanh
    u = DefenderController(defender).act(s, system.observe_defender(s), 0, None)[0]
    assert (u.abs() <= limit + 1e-12).all() and (u.abs() > 0.9 * limit).any()
    full = profiles.Scripted(system, "defender", {"a": profiles.full_high()})
    assert torch.equal(full.act(s, s, 0, full.reset(s))[0], limit)
    pid = PID(system, measure="x", kp=-100.0)
    assert (pid.act(s, s, 0, pid.reset(s))[0].abs() <= limit).all()


def test_check_rejects_a_box_outside_the_declaration():
    class Loose(DoubleIntegrator):
        def action_bounds(self, state, player):
            low, high = super().action_bounds(state, player)
            return low * 2, high * 2

    with pytest.raises(SystemCheckError, match="declared box"):
        check_system(Loose(dt=0.05))


def test_attacker_squashes_into_its_box_in_the_state():
    system = TwoOutputs(dt=0.05)
    pop = AttackerPopulation(system, 2, generator=torch.Generator().manual_seed(0))
    s = torch.randn(8, 2)
    u = AttackerEnvironment(pop).act(s, s, 0, torch.Generator().manual_seed(0))[0]
    assert u.shape == (8, 2) and (u[:, 1] >= 0).all() and (u[:, 1] <= 2).all()


def test_spec_thresholds():
    spec = parse_spec("param m = 0.2\nrequire a: G(abs(theta) <= m)\n"
                      "require b: G(x - 1 > 2 & 3 * y <= x & -v >= -4)\nrequire c: F(1 <= abs(z))")
    got = [(t.signal, round(t.value, 12), t.allowed, t.requirement) for t in spec_thresholds(spec)]
    assert got == [("theta", -0.2, "above", "a"), ("theta", 0.2, "below", "a"),
                   ("x", 3.0, "above", "b"), ("v", 4.0, "below", "b"),
                   ("z", -1.0, "below", "c"), ("z", 1.0, "above", "c")]


@pytest.mark.parametrize("text, expected", [
    ("G[0, 1](abs(theta) / 1.5 <= theta_max / 1.5)", [(-0.2, "above"), (0.2, "below")]),  # normalised
    ("abs(d - 1) / 30 <= 2 / 30", [(-1.0, "above"), (3.0, "below")]),
    ("2 - 3 * abs(theta) >= -1", [(-1.0, "above"), (1.0, "below")]),
    ("-abs(theta) >= -3", [(-3.0, "above"), (3.0, "below")]),
    ("1 <= abs(2 * theta) / 4", [(-2.0, "below"), (2.0, "above")]),  # outside a band
    ("abs(theta) + abs(d) <= 1", []),  # two signals: no threshold on one
])
def test_spec_thresholds_of_scaled_absolute_values(text, expected):
    spec = parse_spec(f"param theta_max = 0.2\nrequire r: {text}")
    assert [(round(t.value, 12), t.allowed) for t in spec_thresholds(spec)] == expected


def test_default_plot_draws_units_thresholds_and_time_unit():
    from matplotlib.figure import Figure

    class Minutes(DoubleIntegrator):
        time_unit = "min"

    system = Minutes(dt=1.0)
    run = rollout(system, PID(system, measure="x", kp=-1.0), profiles.Scripted(system, "attacker", {"w": profiles.full_high()}),
                  torch.full((1, 2), 0.5), 5)
    arrays = {k: v[0].numpy() for k, v in system.signal_values(run.states).items()}
    runs = {"pd": {**arrays, "u_a": run.u_a[0].numpy(), "u_e": run.u_e[0].numpy()}}
    fig = Figure()
    system.plot_trajectory(fig, run.time.numpy(), runs, parse_spec("require p: G(abs(x) <= 1)"))
    axes = fig.axes
    assert [ax.get_ylabel() for ax in axes] == ["x [m]", "v [m/s]", "a (defender) [m/s^2]",
                                                "w (attacker) [m/s^2]"]
    assert axes[-1].get_xlabel() == "time [min]"
    assert sorted(round(line.get_ydata()[0], 9) for line in axes[0].lines[1:]) == [-1.0, 1.0]
    assert len(axes[0].patches) == 1  # the allowed band


def test_panels_group_keys():
    from matplotlib.figure import Figure

    system = DoubleIntegrator()
    runs = {"a": {"x": np.zeros(3), "v": np.ones(3), "u_a": np.zeros((2, 1)), "u_e": np.zeros((2, 1))}}
    axes = plot_runs(Figure(), np.arange(3.0), runs, [Panel(("x", "v"), "state", legend=("x", "v"))], system)
    assert len(axes) == 1 and len(axes[0].lines) == 2
    assert len(default_panels(system)) == 4
    # Two legends on a first panel of several keys: the line styles, and each run once.
    runs["b"] = runs["a"]
    axes = plot_runs(Figure(), np.arange(3.0), runs, [Panel(("x", "v"), "state", legend=("x", "v"))], system)
    from matplotlib.legend import Legend

    legends = [a for a in axes[0].get_children() if isinstance(a, Legend)]
    assert sorted(tuple(t.get_text() for t in leg.get_texts()) for leg in legends) == [("a", "b"), ("x", "v")]
