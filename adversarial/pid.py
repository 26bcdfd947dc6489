"""A PID (or PD) controller on a system's named observations, clipped into the action box.

The controlled quantity, its set point and the rate the D term uses are linear combinations of
named observation components (``system.defender_obs``), so one class serves a platoon's gap
keeping (``measure = "d"``, set point 6 m, rate ``v_l - v_f``), a constant-time-headway policy
(set point ``4 + 0.1 v_f``) or a thermostat (``measure = "temp"``)::

    e   = measure - setpoint                      setpoint = setpoint_offset + sum(c_i obs_i)
    I  <- clamp(I + e dt, -i_max, i_max)          (anti-windup)
    u   = kp e + ki I + kd rate + feedforward     rate: given combination, or (e - e_prev) / dt
    u  <- clip(u, action_bounds(state))

Positive gains push the output up when the measured quantity is above its set point. The
output drives one action component; the others (if any) hold ``hold`` (default: the middle of
their box).

Example:
    >>> import torch
    >>> from adversarial.system import ActionSpace
    >>> class Room:  # the part of a System that PID uses
    ...     dt = 1.0
    ...     defender_obs = ("temp",)
    ...     space = ActionSpace(("valve",), (0.0,), (1.0,))
    ...     def action_space(self, player): return self.space
    ...     def action_bounds(self, state, player): return self.space.bounds(state)
    >>> pid = PID(Room(), measure="temp", setpoint=21.0, kp=-0.5)
    >>> s = torch.tensor([[20.0], [25.0]])
    >>> pid.act(s, s, 0, pid.reset(s))[0].tolist()  # too cold: open; too warm: closed
    [[0.5], [0.0]]
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import torch

from adversarial.system import Controller, System, clip_into

__all__ = ["PID"]

Combination = str | Mapping[str, float]
"""An observation name, or ``{name: coefficient}``: ``sum(coefficient * obs[name])``."""


def _terms(system: System, what: str, combination: Combination) -> list[tuple[int, float]]:
    terms = {combination: 1.0} if isinstance(combination, str) else dict(combination)
    names = list(system.defender_obs)
    out = []
    for name, coef in terms.items():
        if name not in names:
            raise ValueError(f"PID {what}: {name!r} is not an observation of {getattr(system, 'name', 'the system')}"
                             f" (observations: {', '.join(names)})")
        out.append((names.index(name), float(coef)))
    return out


def _combine(obs: torch.Tensor, terms: list[tuple[int, float]], start: Any = None) -> Any:
    total = start
    for i, c in terms:
        # A coefficient of +-1 adds or subtracts the observation itself (exact in floating point).
        x = obs[..., i]
        if total is None:
            total = x if c == 1.0 else (-x if c == -1.0 else c * x)
        elif c == 1.0:
            total = total + x
        elif c == -1.0:
            total = total - x
        else:
            total = total + c * x
    return total


class PID(Controller):
    """PID on named observations (see the module docstring for the law).

    Args:
        system: supplies ``dt``, ``defender_obs`` and the box (:meth:`System.action_bounds`).
        measure: the controlled quantity (an observation name or a combination).
        setpoint: constant part of the set point.
        setpoint_gain: observation-dependent part of the set point (a combination, or ``None``).
        kp, ki, kd: gains (``ki = 0``: a PD controller).
        rate: the signal the D term multiplies (a combination, typically the exact derivative of
            ``measure`` from the observations); ``None``: the finite difference of the error
            (zero at the first step).
        feedforward: added to the output (e.g. the force that holds a steady state).
        i_max: anti-windup bound on the integral.
        output: the action component driven (default: the player's only component).
        hold: values of the other components, by name (default: the middle of their box).
        player: ``"defender"`` (default) or ``"attacker"`` (a closed-loop scripted environment
            observing ``attacker_obs``).

    Raises:
        ValueError: a name that is not an observation or an action component.
    """

    def __init__(
        self,
        system: System,
        *,
        measure: Combination,
        setpoint: float = 0.0,
        setpoint_gain: Combination | None = None,
        kp: float,
        ki: float = 0.0,
        kd: float = 0.0,
        rate: Combination | None = None,
        feedforward: float = 0.0,
        i_max: float = math.inf,
        output: str | None = None,
        hold: Mapping[str, float] | None = None,
        player: str = "defender",
    ) -> None:
        names = system.action_space(player).names
        if output is None:
            if len(names) != 1:
                raise ValueError(f"PID: name the output component, one of {list(names)}")
            output = names[0]
        if output not in names:
            raise ValueError(f"PID: output {output!r} is not an action component ({', '.join(names)})")
        hold = dict(hold or {})
        unknown = sorted(set(hold) - set(names) - {output})
        if unknown:
            raise ValueError(f"PID: hold names unknown components {unknown} ({', '.join(names)})")
        obs_system = system if player == "defender" else _AttackerView(system)
        self.system, self.player = system, player
        self.measure = _terms(obs_system, "measure", measure)
        self.setpoint_gain = _terms(obs_system, "setpoint_gain", setpoint_gain) if setpoint_gain else []
        self.rate = _terms(obs_system, "rate", rate) if rate is not None else None
        self.setpoint, self.kp, self.ki, self.kd = float(setpoint), kp, ki, kd
        self.feedforward, self.i_max = feedforward, i_max
        self.output = names.index(output)
        self.hold = {names.index(k): float(v) for k, v in hold.items()}

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        zeros = state.new_zeros(state.shape[0])
        return zeros, None  # integral, previous error (none before the first step)

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any
            ) -> tuple[torch.Tensor, Any]:
        integral, previous = memory
        setpoint = _combine(obs, self.setpoint_gain, self.setpoint) if self.setpoint_gain else self.setpoint
        err = _combine(obs, self.measure) - setpoint
        dt = self.system.dt
        integral = (integral + err * dt).clamp(-self.i_max, self.i_max)
        if self.rate is not None:
            rate = _combine(obs, self.rate)
        elif previous is None:
            rate = torch.zeros_like(err)
        else:
            rate = (err - previous) / dt
        u = self.kp * err
        if self.ki:  # a PD controller adds no term at all (its integral may grow without bound)
            u = u + self.ki * integral
        if self.kd:
            u = u + self.kd * rate
        u = u + self.feedforward
        low, high = (b.expand(state.shape[0], -1) for b in self.system.action_bounds(state, self.player))
        columns = [u if i == self.output else state.new_full((state.shape[0],), self.hold[i])
                   if i in self.hold else (low[:, i] + high[:, i]) / 2 for i in range(low.shape[1])]
        return clip_into(torch.stack(columns, dim=-1), low, high), (integral, err)


class _AttackerView:
    """The attacker's observation names under the name the PID reads."""

    def __init__(self, system: System) -> None:
        self.name = getattr(system, "name", "the system")
        self.defender_obs = system.attacker_obs
