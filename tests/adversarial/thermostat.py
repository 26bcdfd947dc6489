"""A third-party-style plugin written from docs/plugins.md alone: a heated room (test plugin).

Time is in minutes (``dt = 1``). The defender commands a radiator valve; the attacker is the
weather: the outdoor temperature and an open window. The spec (``thermostat.stl``) keeps the room
between 19 and 23 degC over every 10-minute window: ``G[0,9](temp >= 19 & temp <= 23)``.

=========  =====  ===========  ==================================================
name       unit   bounds       meaning
=========  =====  ===========  ==================================================
temp       degC   (signal)     room air temperature (state 0)
wall       degC   (signal)     wall temperature (state 1)
valve      1      [0, 1]       valve opening, lagging its command (state 2, signal)
cmd        1      [0, 1]       defender: valve command
outdoor    degC   [-10, 15]    attacker: outdoor temperature
window     1      [0, 1]       attacker: window opening
=========  =====  ===========  ==================================================

Per minute: ``valve' = valve + (cmd - valve) dt / tau``; the room gains ``power * valve``, loses
``k_wall (temp - wall)`` to the walls and ``(k_out + k_window window) (temp - outdoor)`` outside;
the walls gain from the room and lose ``k_wall_out (wall - outdoor)`` outside.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch

from adversarial.system import ActionSpace, Controller, Environment, Signal, System


@dataclass(frozen=True)
class ThermostatParams:
    """Physical constants of the room, per minute."""

    power: float = field(default=1.5, metadata={"doc": "heating rate at a fully open valve",
                                                 "unit": "degC/min"})
    tau: float = field(default=3.0, metadata={"doc": "valve time constant", "unit": "min"})
    k_wall: float = field(default=0.05, metadata={"doc": "room-wall exchange", "unit": "1/min"})
    k_out: float = field(default=0.02, metadata={"doc": "room losses outside", "unit": "1/min"})
    k_window: float = field(default=0.05, metadata={"doc": "extra losses of an open window",
                                                    "unit": "1/min"})
    k_wall_out: float = field(default=0.01, metadata={"doc": "wall losses outside", "unit": "1/min"})

    def __post_init__(self) -> None:
        for name in ("power", "tau", "k_wall", "k_out", "k_window", "k_wall_out"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} = {getattr(self, name)!r}: expected a positive number")


class Proportional(Controller):
    """``cmd = clip(0.5 + gain (21 - temp))``: the classical baseline."""

    def __init__(self, space: ActionSpace, gain: float = 0.5) -> None:
        self.space, self.gain = space, gain

    def reset(self, state, generator=None):
        return None

    def act(self, state, obs, step, memory):
        return self.space.clip(0.5 + self.gain * (21.0 - obs[:, :1])), memory


class Weather(Environment):
    """A fixed outdoor temperature and window opening."""

    def __init__(self, outdoor: float, window: float) -> None:
        self.outdoor, self.window = outdoor, window

    def reset(self, state, generator=None):
        return None

    def act(self, state, obs, step, memory):
        u = torch.tensor([self.outdoor, self.window], dtype=state.dtype, device=state.device)
        return u.expand(state.shape[0], 2).clone(), memory


class Thermostat(System):
    """A room heated through a radiator valve, against the weather (time in minutes)."""

    name = "thermostat"
    description = "heated room: valve vs outdoor temperature and an open window (test plugin)"
    state_names = ("temp", "wall", "valve")
    signals = (Signal("temp", "degC", "room temperature"), Signal("wall", "degC", "wall temperature"),
               Signal("valve", "", "valve opening"))
    defender_action = ActionSpace(("cmd",), (0.0,), (1.0,), ("",))
    attacker_action = ActionSpace(("outdoor", "window"), (-10.0, 0.0), (15.0, 1.0), ("degC", ""))
    defender_obs = ("temp", "wall")
    attacker_obs = ("temp", "wall")
    noise_dim = 1
    default_spec = Path(__file__).with_name("thermostat.stl")
    dt = 1.0
    Params = ThermostatParams
    evaluation_params = ("power", "k_window")
    default_hparams = {"H": 30, "h": 10, "iterations": 20, "batch_size": 32, "H_test": 60}

    def step(self, state, u_a, u_e, t):
        p, dt = self.params, self.dt
        temp, wall, valve = state[:, 0], state[:, 1], state[:, 2]
        outdoor, window = u_e[:, 0], u_e[:, 1]
        valve_next = valve + (u_a[:, 0] - valve) * dt / p.tau
        heat = p.power * valve - p.k_wall * (temp - wall) - (p.k_out + p.k_window * window) * (temp - outdoor)
        wall_next = wall + dt * (p.k_wall * (temp - wall) - p.k_wall_out * (wall - outdoor))
        return torch.stack([temp + dt * heat, wall_next, valve_next], dim=1)

    def observe_defender(self, state):
        return state[:, :2]

    def observe_attacker(self, state):
        return state[:, :2]

    def normalise_defender_obs(self, obs):
        return (obs - 21.0) / 2.0

    def normalise_attacker_obs(self, obs):
        return (obs - 21.0) / 2.0

    def signal_values(self, trajectory):
        return {"temp": trajectory[..., 0], "wall": trajectory[..., 1], "valve": trajectory[..., 2]}

    def sample_initial(self, n, generator, split="train", dtype=torch.float32):
        r = torch.rand((n, 3), generator=generator, dtype=dtype)
        low = torch.tensor([20.0, 18.0, 0.0], dtype=dtype)
        high = torch.tensor([22.0, 21.0, 1.0], dtype=dtype)
        return low + (high - low) * r

    def baselines(self):
        return {"proportional": Proportional(self.defender_action)}

    def scripted_environments(self):
        return {"mild": Weather(10.0, 0.0), "cold_open": Weather(-10.0, 1.0), "warm": Weather(15.0, 0.0)}
