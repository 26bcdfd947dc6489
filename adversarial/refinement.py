"""Falsification by local search: the attacker's best scenario of each test state, refined.

The adapted attacker (:mod:`adversarial.adaptation`) is a feedback policy: one network for every
state, so a state whose attack needs a corner of the action space the network did not learn is
missed by a few centimetres (cart-pole, seed 0: the target running away with full friction broke
one test state by 1 cm where the adapted attacker's best member missed it by 2.4 cm;
docs/training.md, "Refining the attacker"). A falsifier does not need a policy for that state;
it needs one violating trajectory from it. :func:`refine` takes, per test state the attacker did
not falsify, the action sequence of its most violating member and improves it by projected Adam
on the exact robustness of the evaluation itself: ``G(phi)`` over the whole test rollout, the
lowest over the requirements that count as falsified, for the controller under test (frozen),
with the evaluation's noise seed. Each state keeps the most violating sequence seen.

The result is an :class:`OpenLoop` environment, one action sequence per test state, that the
evaluation rolls out like any other and merges with the attacker's members by the members' own
rule (a violating rollout first, then the lowest weighted robustness), so refining never makes
the attacker weaker, and every falsification it adds is an ordinary, replayable scenario.

Where the search starts is the caller's: the evaluation starts it from the members' sequences
and, with ``eval_refine_from_scripted``, from every scripted environment's too (a local search
ends where its start leads it). The attacker's strength is judged on the members' start alone
(:meth:`~adversarial.evaluation.Evaluation.attacker_strength`): a search seeded with the
scripted sequences would beat them by construction.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from adversarial.game import checked_signals
from adversarial.objective import FALSIFIED_SHRINK, falsification
from adversarial.rollout import Rollout, rollout
from adversarial.system import Controller, Environment, System
from stl.backends.torch import robustness

__all__ = ["SPREAD", "OpenLoop", "refine"]

#: The softmin's temperature, as a share of a row's robustness spread over time (see
#: :func:`_falsification`): samples this far above the minimum weigh ``1/e`` of it.
SPREAD = 0.1


class OpenLoop(Environment):
    """Fixed action sequences, one per rollout row, in the coordinates of the action box.

    ``w [B, T, E]`` in ``[-1, 1]`` maps to ``low + (high - low) (w + 1) / 2`` with ``(low,
    high)`` the box of :meth:`System.action_bounds` at the state of that step, so a sequence
    stays admissible where the box moves with the state (an electric motor's torque limit);
    ``-1`` and ``1`` are the box's edges.

    Example:
        >>> import torch
        >>> from adversarial.system import ActionSpace
        >>> class Box:
        ...     def action_bounds(self, state, player):
        ...         return ActionSpace(("mu",), (0.0,), (2.0,)).bounds(state)
        >>> env = OpenLoop(Box(), torch.tensor([[[-1.0], [0.5]]]))
        >>> env.act(torch.zeros(1, 3), None, 1, env.reset(torch.zeros(1, 3)))[0].tolist()
        [[1.5]]
    """

    def __init__(self, system: System, w: torch.Tensor) -> None:
        self.system = system
        self.w = w

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        return None

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any) -> tuple[torch.Tensor, Any]:
        low, high = self.system.action_bounds(state, "attacker")
        return torch.addcmul(low, high - low, (self.w[:, step] + 1) / 2).to(state.dtype), memory

    @staticmethod
    def coordinates(system: System, run: Rollout) -> torch.Tensor:
        """``w [B, T, E]`` that replays ``run``'s attacker actions (clipped into ``[-1, 1]``)."""
        steps = run.u_e.shape[1]
        flat = run.states[:, :steps].reshape(-1, run.states.shape[-1])
        low, high = (b.expand(flat.shape[0], run.u_e.shape[-1]).reshape(run.u_e.shape)
                     for b in system.action_bounds(flat, "attacker"))
        return (2 * (run.u_e - low) / (high - low) - 1).clamp(-1, 1)


def refine(
    system: System,
    spec: Any,
    controller: Controller,
    initial: torch.Tensor,
    run: Rollout,
    steps: int,
    lr: float,
    *,
    seed: int,
    requirements: Sequence[str],
    rows: torch.Tensor | None = None,
    where: str = "",
) -> OpenLoop:
    """The action sequences of ``run`` improved for ``steps`` projected Adam steps.

    Args:
        system: the plugin instance.
        spec: the parsed spec.
        controller: the frozen controller under test.
        initial: the test states ``[N, S]``.
        run: the attacker's most violating rollout of each test state (``[N, T + 1, S]``).
        steps: Adam steps (0: ``run``'s sequences unchanged).
        lr: Adam's learning rate, in box coordinates (the box is 2 wide).
        seed: the evaluation's noise seed (every step rolls out with it, as the evaluation does).
        requirements: the requirements whose violation counts (the certified ones).
        rows: ``[N]`` bool, the states to refine (``None``: all); the others keep ``run``'s.
        where: appended to the guards' messages.

    Returns:
        an :class:`OpenLoop` with a sequence for every test state: per refined state the one with
        the lowest :func:`~adversarial.objective.falsification` value seen, ``run``'s included.

    Example:
        >>> import torch
        >>> from adversarial.registry import load_plugin
        >>> from adversarial.rollout import rollout
        >>> from stl.spec import load_spec
        >>> system = load_plugin("cartpole")()
        >>> spec = load_spec(system.default_spec)
        >>> initial = system.sample_initial(4, torch.Generator().manual_seed(0), "test", torch.float64)
        >>> still, lqr = system.scripted_environments()["still"], system.baselines()["lqr"]
        >>> run = rollout(system, lqr, still, initial, 40)
        >>> env = refine(system, spec, lqr, initial, run, 3, 0.1, seed=1, requirements=["distance"])
        >>> env.w.shape
        torch.Size([4, 40, 2])
    """
    w0 = OpenLoop.coordinates(system, run).detach()
    pick = torch.arange(initial.shape[0], device=initial.device) if rows is None else rows.nonzero()[:, 0]
    if steps <= 0 or pick.numel() == 0:
        return OpenLoop(system, w0)
    start = initial[pick]
    w = w0[pick].clone().requires_grad_(True)
    best_w, best = w.detach().clone(), None
    opt = torch.optim.Adam([w], lr=lr)
    H = w0.shape[1]
    for k in range(steps + 1):
        value, surrogate = _falsification(system, spec, controller, start, OpenLoop(system, w), H, seed,
                                          requirements, f"{where} (refinement step {k})")
        with torch.no_grad():
            better = torch.ones_like(value, dtype=torch.bool) if best is None else value < best
            value = value.detach()
            best = value.clone() if best is None else torch.where(better, value, best)
            best_w[better] = w.detach()[better]
        if k == steps or bool((best < 0).all()):
            break
        # A sum, so that each state's gradient is its own whatever else the batch holds.
        (grad,) = torch.autograd.grad(surrogate.sum(), [w])
        w.grad = grad
        opt.step()
        with torch.no_grad():
            w.clamp_(-1, 1)
    out = w0.clone()
    out[pick] = best_w
    return OpenLoop(system, out)


def _falsification(system: System, spec: Any, controller: Controller, initial: torch.Tensor,
                   environment: OpenLoop, H: int, seed: int, requirements: Sequence[str],
                   where: str) -> tuple[torch.Tensor, torch.Tensor]:
    """``(value, surrogate)``, each ``[B]``: the evaluation's own score (exact ``G(phi)`` over
    the whole rollout, the lowest requirement, violations shrunk as the falsifier's) and what
    the search descends.

    The exact minimum over time has its gradient at one sample; where that is the initial state
    (the pole starts at its largest angle and the search must make a later one larger) it is
    zero, and the search never moves. The surrogate averages the lowest requirement's
    robustness over the samples with softmin weights on the scale of the row's own spread
    (:data:`SPREAD`), held fixed for the gradient: the same value where one sample dominates,
    and a gradient through every sample near the minimum.
    """
    gen = torch.Generator(device=initial.device).manual_seed(seed)
    run = rollout(system, controller, environment, initial, H, generator=gen, where=where)
    signals = checked_signals(system, run.states, where)
    by_name = {req.name: req for req in spec.requirements}
    # G(phi) at 0 over the whole rollout is the minimum over time of phi's robustness signal.
    signal = torch.stack([robustness(by_name[name].formula, signals, dt=system.dt) for name in requirements])
    low = signal.amin(dim=-1)                                     # [R, B]
    value = falsification({name: low[i, :, None] for i, name in enumerate(requirements)})
    with torch.no_grad():
        spread = (signal.amax(dim=-1) - low).clamp_min(torch.finfo(signal.dtype).tiny)
        weights = torch.softmax(-(signal - low[..., None]) / (SPREAD * spread[..., None]), dim=-1)
    soft = (weights * signal).sum(dim=-1)                         # [R, B]
    lowest = low.detach().argmin(dim=0)
    surrogate = soft.gather(0, lowest[None]).squeeze(0)
    return value, torch.where(value < 0, FALSIFIED_SHRINK * surrogate, surrogate)
