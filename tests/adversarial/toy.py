"""A tiny system plugin for the tests: a 1-D double integrator pushed by a bounded disturbance.

=========  =======  ==============  =====================================
name       unit     bounds          meaning
=========  =======  ==============  =====================================
x          m        (signal)        position (state 0)
v          m/s      (signal)        velocity (state 1)
a          m/s^2    [-1, 1]         defender: commanded acceleration
w          m/s^2    [-0.5, 0.5]     attacker: disturbance acceleration
=========  =======  ==============  =====================================

Dynamics: ``v' = v + (a + w) dt``, ``x' = x + v dt + (a + w) dt^2 / 2``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from adversarial.system import ActionSpace, Controller, Environment, Signal, System, Verdict


class PD(Controller):
    """``a = clip(-kp x - kd v)``."""

    def __init__(self, kp: float = 2.0, kd: float = 2.0) -> None:
        self.kp, self.kd = kp, kd

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        return None

    def act(self, state, obs, step, memory):
        u = -self.kp * obs[:, :1] - self.kd * obs[:, 1:2]
        return DoubleIntegrator.defender_action.clip(u), memory


class Constant(Environment):
    """A constant disturbance ``w``."""

    def __init__(self, w: float) -> None:
        self.w = w

    def reset(self, state, generator=None):
        return None

    def act(self, state, obs, step, memory):
        return torch.full((state.shape[0], 1), self.w, dtype=state.dtype, device=state.device), memory


class RandomLevel(Environment):
    """A random constant level per rollout, drawn at reset from the generator."""

    def reset(self, state, generator=None):
        u = torch.rand((state.shape[0], 1), generator=generator, dtype=state.dtype, device=state.device)
        return u - 0.5

    def act(self, state, obs, step, memory):
        return memory, memory


class DoubleIntegrator(System):
    """A 1-D double integrator kept near the origin against a disturbance (test plugin)."""

    name = "toy"
    description = "1-D double integrator with a bounded disturbance (test plugin)"
    state_names = ("x", "v")
    signals = (Signal("x", "m", "position"), Signal("v", "m/s", "velocity"))
    defender_action = ActionSpace(("a",), (-1.0,), (1.0,), ("m/s^2",))
    attacker_action = ActionSpace(("w",), (-0.5,), (0.5,), ("m/s^2",))
    defender_obs = ("x", "v")
    attacker_obs = ("x", "v")
    noise_dim = 1
    default_spec = Path(__file__).with_name("toy.stl")
    default_hparams = {"H": 20, "h": 5, "iterations": 20, "batch_size": 32, "n_test": 64,
                       "H_test": 40, "checkpoint_every": 5}

    def step(self, state, u_a, u_e, t):
        acc = u_a[:, 0] + u_e[:, 0]
        x, v = state[:, 0], state[:, 1]
        return torch.stack([x + v * self.dt + 0.5 * acc * self.dt**2, v + acc * self.dt], dim=1)

    def observe_defender(self, state):
        return state

    def observe_attacker(self, state):
        return state

    def signal_values(self, trajectory):
        return {"x": trajectory[..., 0], "v": trajectory[..., 1]}

    def sample_initial(self, n, generator, split="train", dtype=torch.float32):
        r = torch.rand((n, 2), generator=generator, dtype=dtype)
        half = torch.tensor([0.5 if split == "train" else 1.1, 0.5], dtype=dtype)
        return (2 * r - 1) * half

    def baselines(self):
        return {"pd": PD()}

    def scripted_environments(self):
        return {"zero": Constant(0.0), "push": Constant(0.5), "random": RandomLevel()}

    def certify(self, initial, steps):
        x, v = initial[:, 0].abs(), initial[:, 1]
        codes = torch.full((initial.shape[0],), Verdict.UNDETERMINED, dtype=torch.int64)
        # Net braking of at least 1 - 0.5 m/s^2 against any disturbance: stopping distance v^2.
        codes[x + v**2 < 0.95] = Verdict.VIABLE
        codes[x > 1.0] = Verdict.LOST
        return codes
