"""Batched simulation of (system, controller, environment): one Python loop over time steps only.

A rollout of ``steps`` steps from ``initial [B, S]`` has ``steps + 1`` states ``s_0 .. s_steps``
(the initial state included) and ``steps`` actions per player: ``s[i+1] = step(s[i], u_a[i],
u_e[i], t[i])`` with ``t[i] = i * dt``. At each step the controller sees the defender observation
and the environment the attacker observation of ``s[i]``.

Example:
    >>> import torch
    >>> from adversarial.system import Controller
    >>> class Zero(Controller):
    ...     def reset(self, state, generator=None): return None
    ...     def act(self, state, obs, step, memory): return torch.zeros(state.shape[0], 1), None
    >>> class Sys:
    ...     dt = 0.1
    ...     def step(self, s, ua, ue, t): return s + 1
    ...     def observe_defender(self, s): return s
    ...     def observe_attacker(self, s): return s
    >>> run = rollout(Sys(), Zero(), Zero(), torch.zeros(4, 2), steps=3)
    >>> run.states.shape, run.u_a.shape, run.time.tolist()
    (torch.Size([4, 4, 2]), torch.Size([4, 3, 1]), [0.0, 0.1, 0.2, 0.30000000000000004])
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from adversarial.errors import NonFiniteError, PluginError, TrainingError
from adversarial.system import Controller, Environment, System

__all__ = ["Rollout", "StackedEnvironment", "check_boxes", "check_finite", "rollout"]


@dataclass(frozen=True)
class Rollout:
    """The result of :func:`rollout`.

    Attributes:
        states: ``[B, steps + 1, S]``, ``s_0`` first.
        u_a: defender actions ``[B, steps, A]``.
        u_e: environment actions ``[B, steps, E]``.
        time: ``[steps + 1]`` time stamps in seconds (``i * dt``), float64 on the states' device.
    """

    states: torch.Tensor
    u_a: torch.Tensor
    u_e: torch.Tensor
    time: torch.Tensor


def rollout(
    system: System,
    controller: Controller,
    environment: Environment,
    initial: torch.Tensor,
    steps: int,
    *,
    generator: torch.Generator | None = None,
    where: str = "",
) -> Rollout:
    """Simulate ``steps`` steps from ``initial [B, S]``, all ``B`` rollouts at once.

    Args:
        system: the plugin (dynamics and observations).
        controller: the defender side (trained defender or a baseline).
        environment: the attacker side (trained attacker or a scripted environment).
        initial: initial states ``[B, S]``; their dtype and device are the rollout's.
        steps: number of steps (>= 0).
        generator: passed to both players' ``reset`` (noise, random profiles).
        where: what the rollout is for (``"in the attacker phase at iteration 3"``), appended
            to the guard's message.

    Returns:
        a :class:`Rollout`; differentiable in every parameter the players and ``step`` use.

    Raises:
        NonFiniteError: a state, an observation or a plugin player's action became NaN or
            infinite (see :func:`check_finite`).
        PluginError: a player's action left its box (see :func:`check_boxes`).
        TrainingError: a trained network's action did (training diverged).
    """
    state = initial
    mem_a = controller.reset(initial, generator)
    mem_e = environment.reset(initial, generator)
    states, u_as, u_es = [state], [], []
    for i in range(steps):
        t = i * system.dt
        u_a, mem_a = controller.act(state, system.observe_defender(state), i, mem_a)
        u_e, mem_e = environment.act(state, system.observe_attacker(state), i, mem_e)
        state = system.step(state, u_a, u_e, t)
        states.append(state)
        u_as.append(u_a)
        u_es.append(u_e)
    batch = initial.shape[0]
    empty = initial.new_zeros((batch, 0, 0))
    time = torch.arange(steps + 1, dtype=torch.float64, device=initial.device) * system.dt
    run = Rollout(
        states=torch.stack(states, dim=1),
        u_a=torch.stack(u_as, dim=1) if u_as else empty,
        u_e=torch.stack(u_es, dim=1) if u_es else empty,
        time=time,
    )
    check_finite(system, run, controller, environment, where)
    check_boxes(system, run, controller, environment, where)
    return run


def check_boxes(system: System, run: Rollout, controller: Controller, environment: Environment,
                where: str = "") -> None:
    """Stop if a player's action left its box, ``System.action_bounds`` of the state it saw.

    One vectorised call of ``action_bounds`` on every state of the rollout; a slack of
    ``1e-6`` of the box's width absorbs round-off. (A trained network squashes into the box, so
    this catches a baseline or scripted environment that does not clip, or a box that
    changes between the squash and the check.)

    Raises:
        PluginError: naming the player, the action component, the sample and the box.
    """
    bounds = getattr(system, "action_bounds", None)
    steps = run.u_a.shape[1] if run.u_a.dim() == 3 else 0
    if bounds is None or steps == 0:
        return
    states = run.states[:, :steps].detach()
    flat = states.reshape(-1, states.shape[-1])
    for key, player, who in (("u_a", controller, "defender"), ("u_e", environment, "attacker")):
        u = getattr(run, key).detach()
        low, high = (b.detach().expand(flat.shape[0], u.shape[-1]).reshape(u.shape)
                     for b in bounds(flat, who))
        tol = 1e-6 * (high - low).abs()
        outside = (u < low - tol) | (u > high + tol)
        if not bool(outside.any()):
            continue
        row, step, comp = (int(i) for i in outside.nonzero()[0])
        if isinstance(player, StackedEnvironment):
            player = player.part_of(row)
        name = system.action_space(who).names[comp]
        raise PluginError(
            f"plugin {_plugin_name(system)!r}: {who} player {type(player).__name__} left its action "
            f"box: {name} = {u[row, step, comp].item():.6g} outside [{low[row, step, comp].item():.6g}, "
            f"{high[row, step, comp].item():.6g}] at sample {step} (rollout row {row})"
            f"{' ' + where if where else ''}")


def _first_bad(x: torch.Tensor) -> tuple[int, int, int] | None:
    """``(step, row, component)`` of the first non-finite entry of ``x [B, T, C]`` (step first)."""
    bad = ~torch.isfinite(x.detach())
    if not bad.any():
        return None
    steps = bad.any(dim=2).any(dim=0).nonzero()[0, 0].item()
    row = bad[:, steps].any(dim=1).nonzero()[0, 0].item()
    comp = bad[row, steps].nonzero()[0, 0].item()
    return int(steps), int(row), int(comp)


def _plugin_name(system: System) -> str:
    return getattr(system, "name", type(system).__name__)


def check_finite(system: System, run: Rollout, controller: Controller, environment: Environment,
                 where: str = "") -> None:
    """Stop at the first NaN or infinity of a rollout, naming its source in one line.

    One ``isfinite`` test per tensor when all is well. Otherwise, in time order (at step ``i``:
    the state, the observations, the defender's then the attacker's action), the first
    non-finite value is blamed on what produced it from finite inputs: the plugin's ``step``
    (a state), ``observe_*`` (an observation) or a plugin player (a baseline or scripted
    environment's action): :class:`NonFiniteError`. A trained network's action (a player with
    ``learned = True``) is training divergence: :class:`TrainingError`.
    """
    tensors = (run.states, run.u_a, run.u_e)
    if all(bool(torch.isfinite(t.detach()).all()) for t in tensors):
        return
    plugin, suffix = _plugin_name(system), f" {where}" if where else ""
    firsts = {name: _first_bad(t) for name, t in zip(("state", "u_a", "u_e"), tensors)}
    # Order of appearance at one step: the state, then the actions computed from it.
    order = {"state": 0, "u_a": 1, "u_e": 2}
    kind, (step, row, comp) = min(((k, v) for k, v in firsts.items() if v is not None),
                                  key=lambda kv: (kv[1][0], order[kv[0]]))
    if kind == "state":
        value = run.states[row, step, comp].item()
        raise NonFiniteError(
            f"plugin {plugin!r}: step produced a non-finite state {system.state_names[comp]} = "
            f"{value} at sample {step} (rollout row {row}; the state and actions of sample "
            f"{step - 1} were finite){suffix}")
    player, state = (controller, "defender") if kind == "u_a" else (environment, "attacker")
    observe = system.observe_defender if state == "defender" else system.observe_attacker
    obs = observe(run.states[row : row + 1, step]).detach()
    if not bool(torch.isfinite(obs).all()):
        names = system.defender_obs if state == "defender" else system.attacker_obs
        j = int((~torch.isfinite(obs[0])).nonzero()[0, 0])
        raise NonFiniteError(
            f"plugin {plugin!r}: observe_{state} gave a non-finite {names[j]} = {obs[0, j].item()} "
            f"from a finite state at step {step} (rollout row {row}){suffix}")
    if isinstance(player, StackedEnvironment):
        player = player.part_of(row)
    action = system.action_space(state).names[comp]
    value = (run.u_a if kind == "u_a" else run.u_e)[row, step, comp].item()
    if getattr(player, "learned", False):
        raise TrainingError(f"the trained {state} network's action {action} = {value} at step "
                            f"{step} (rollout row {row}) is non-finite: training diverged{suffix}")
    raise NonFiniteError(
        f"plugin {plugin!r}: {state} player {type(player).__name__} gave a non-finite action "
        f"{action} = {value} at step {step} (rollout row {row}){suffix}")


class StackedEnvironment(Environment):
    """Several environments side by side, each acting on its own contiguous slice of the batch.

    One rollout of ``sum(sizes)`` states then plays every environment at once: the defender and
    the dynamics run once per step instead of once per environment, which is most of the cost of
    small systems.

    Args:
        parts: ``(environment, rows)`` pairs, in batch order.

    Usage: ``rollout(system, controller, StackedEnvironment([(attacker, B), (brake, B)]),
    torch.cat([initial, initial]), H)`` plays ``initial`` against both environments at once.
    """

    def __init__(self, parts: list[tuple[Environment, int]]) -> None:
        self.parts = parts
        self.sizes = [n for _, n in parts]

    def part_of(self, row: int) -> Environment:
        """The environment that acts on batch row ``row``."""
        end = 0
        for env, n in self.parts:
            end += n
            if row < end:
                return env
        raise IndexError(f"row {row} is outside the {end} rows of the stacked environments")

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        chunks = torch.split(state, self.sizes)
        return [env.reset(chunk, generator) for (env, _), chunk in zip(self.parts, chunks)]

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any
            ) -> tuple[torch.Tensor, Any]:
        actions, memories = [], []
        for (env, _), s, o, m in zip(self.parts, torch.split(state, self.sizes),
                                     torch.split(obs, self.sizes), memory):
            u, m = env.act(s, o, step, m)
            actions.append(u)
            memories.append(m)
        return torch.cat(actions), memories
