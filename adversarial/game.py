"""The game, written once: J of a batch of rollouts, the attacker phase, the defender's objective.

Training (:mod:`adversarial.training`) plays both phases with these functions; the adaptation of
the attacker to each controller before evaluation (:mod:`adversarial.adaptation`) is the same
:func:`attacker_phase` against a frozen controller; evaluation (:mod:`adversarial.evaluation`)
rolls a population out with the same :func:`repeat_members` / :func:`per_member` layout.

* :meth:`Game.play`: one batched rollout, its signals (checked finite) and per rollout
  ``J(s_0)`` (:mod:`adversarial.objective`) and "every requirement satisfied on every window".
* :meth:`Game.against_population`: every initial state against every member of a population,
  ``J [K, B]``: row block ``k`` of the batch is member ``k``'s.
* :func:`attacker_phase`: Adam steps on the population, each member minimising its own batch
  mean of J (:func:`attacker_loss`), the opponent frozen (:func:`frozen`).
* :meth:`Game.defender_objective`: the J the defender maximises per initial state: the worst
  (or mean) over the members, optionally with scripted environments mixed in or taken into
  the worst case.
* :func:`adam_step`: one optimiser step; a non-finite objective or gradient is training
  divergence (:class:`~adversarial.errors.TrainingError`). A non-finite state, observation,
  signal or plugin action is caught earlier, by the rollout's guard, and blamed on the plugin
  (:class:`~adversarial.errors.NonFiniteError`).

Example:
    >>> import torch
    >>> from adversarial.registry import load_plugin, make_system
    >>> from stl.spec import load_spec
    >>> platoon = make_system(load_plugin("platoon"))
    >>> game = Game(platoon, load_spec(platoon.default_spec), h=10)
    >>> pop = AttackerPopulation(platoon, members=3, generator=torch.Generator().manual_seed(0))
    >>> initial = platoon.sample_initial(4, torch.Generator().manual_seed(1), "test")
    >>> J, ok = game.against_population(initial, platoon.baselines()["pid"], pop, 20,
    ...                                 generator=torch.Generator().manual_seed(2))
    >>> J.shape, ok.shape
    (torch.Size([3, 4]), torch.Size([3, 4]))
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import torch

from adversarial.errors import NonFiniteError, TrainingError
from adversarial.objective import combine, falsification, weigh_violations, window_robustness
from adversarial.policies import AttackerEnvironment, AttackerPopulation
from adversarial.rollout import StackedEnvironment, rollout
from adversarial.system import Controller, Environment, System

__all__ = ["Game", "adam_step", "attacker_loss", "attacker_phase", "checked_signals", "frozen",
           "per_member", "repeat_members"]


@contextmanager
def frozen(*modules: torch.nn.Module) -> Iterator[None]:
    """Turn off ``requires_grad`` of every parameter of ``modules``; restore each flag on exit,
    also when the body raises (a frozen player stays frozen only while its opponent trains)."""
    saved = [(p, p.requires_grad) for m in modules for p in m.parameters()]
    for p, _ in saved:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in saved:
            p.requires_grad_(flag)


def repeat_members(initial: torch.Tensor, members: int) -> torch.Tensor:
    """``initial [B, S]`` once per member, ``[members * B, S]``: block ``k`` is member ``k``'s."""
    return initial.repeat(members, 1)


def per_member(x: torch.Tensor, members: int) -> torch.Tensor:
    """A per-rollout ``[members * B, ...]`` tensor as ``[members, B, ...]`` (inverse layout of
    :func:`repeat_members`)."""
    return x.reshape(members, -1, *x.shape[1:])


def checked_signals(system: System, states: torch.Tensor, where: str = "") -> dict[str, torch.Tensor]:
    """``system.signal_values(states)``, every signal checked finite.

    Raises:
        NonFiniteError: naming the first non-finite signal (in declaration order) and sample.
    """
    signals = system.signal_values(states)
    for name in system.signal_names():
        values = signals.get(name)
        if values is None or bool(torch.isfinite(values.detach()).all()):
            continue  # a missing signal is the spec checker's business
        bad = ~torch.isfinite(values.detach())
        sample = int(bad.reshape(-1, bad.shape[-1]).any(dim=0).nonzero()[0, 0])
        value = values.detach().reshape(-1, bad.shape[-1])[:, sample]
        value = value[~torch.isfinite(value)][0].item()
        plugin = getattr(system, "name", type(system).__name__)
        raise NonFiniteError(f"plugin {plugin!r}: signal_values gave a non-finite signal {name} = "
                             f"{value} at sample {sample} of a finite trajectory"
                             f"{' ' + where if where else ''}")
    return signals


def attacker_loss(J: torch.Tensor) -> torch.Tensor:
    """The attackers' loss from ``J [K, B]``: each member's batch mean, summed over members (the
    sum keeps the members' gradients apart: member ``k``'s parameters see only its own mean)."""
    return J.mean(dim=1).sum()


def adam_step(loss: torch.Tensor, module: torch.nn.Module, optimiser: torch.optim.Optimizer,
              clip: float | None, where: str) -> None:
    """One optimiser step minimising ``loss`` over ``module``'s parameters.

    Gradients are clipped to a global norm of ``clip`` (``None``: no clipping).

    Raises:
        TrainingError: the loss or the gradient is not finite (nothing is updated).
    """
    optimiser.zero_grad(set_to_none=True)
    if not torch.isfinite(loss):
        raise TrainingError(f"non-finite objective ({loss.item()}) {where}")
    loss.backward()
    norm = torch.nn.utils.clip_grad_norm_(module.parameters(), math.inf if clip is None else clip)
    if not torch.isfinite(norm):
        raise TrainingError(f"non-finite gradient {where}")
    optimiser.step()


@dataclass(frozen=True)
class Game:
    """The minmax game of one system and spec, scored on windows of ``h`` samples.

    Args:
        system: the plugin instance.
        spec: the parsed spec (requirements and weights).
        h: window length in samples.
        semantics: the torch backend's semantics (``"exact"`` or a smooth variant).
        violation_weight: negative window robustness counts this many times in J
            (:func:`~adversarial.objective.weigh_violations`; 1: the paper's J).
        mixed_weights: requirement name -> weight in the J of the defender's ``scripted_mix``
            rows (:meth:`defender_objective`) instead of the spec's; every other J (the
            attackers', the worst case, evaluation) keeps the spec's weights.
        violation_margins: requirement name -> the robustness below which its windows count
            as violated in J (default 0; :func:`~adversarial.objective.weigh_violations`). The
            satisfied flags and falsification keep the spec's bounds.
        violation_weights: requirement name -> its own violation weight instead of
            ``violation_weight``.
    """

    system: System
    spec: Any
    h: int
    semantics: str = "exact"
    violation_weight: float = 1.0
    mixed_weights: Mapping[str, float] | None = None
    violation_margins: Mapping[str, float] | None = None
    violation_weights: Mapping[str, float] | None = None

    def windows(self, initial: torch.Tensor, controller: Controller, environment: Environment, H: int,
                *, generator: torch.Generator | None = None, temperature: float | None = None,
                where: str = "") -> dict[str, torch.Tensor]:
        """Per requirement, the robustness ``[N, H - h + 2]`` of every window of one rollout of
        ``H`` steps from ``initial [N, S]`` (signals checked finite; differentiable)."""
        run = rollout(self.system, controller, environment, initial, H, generator=generator,
                      where=where)
        signals = checked_signals(self.system, run.states, where)
        return window_robustness(self.spec, signals, self.h, dt=self.system.dt,
                                 semantics=self.semantics, temperature=temperature)

    def play(self, initial: torch.Tensor, controller: Controller, environment: Environment, H: int,
             *, generator: torch.Generator | None = None, temperature: float | None = None,
             where: str = "", split: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Per rollout ``J [N]`` (differentiable) and satisfied flags ``[N]`` of one rollout of
        ``H`` steps from ``initial [N, S]``.

        ``split``: the rows from ``split`` on are scored with :attr:`mixed_weights` (``None``:
        none are).
        """
        per_req = self.windows(initial, controller, environment, H, generator=generator,
                               temperature=temperature, where=where)
        per_req_j = weigh_violations(per_req, self.violation_weight, self.violation_margins,
                                     self.violation_weights)
        J = combine(self.spec, per_req_j).sum(dim=-1)
        if split is not None and self.mixed_weights:
            mixed = combine(self.spec, {k: v[split:] for k, v in per_req_j.items()}, self.mixed_weights)
            J = torch.cat([J[:split], mixed.sum(dim=-1)])
        ok = torch.stack([r.detach().amin(dim=-1) > 0 for r in per_req.values()]).all(dim=0)
        return J, ok

    def against_population(self, initial: torch.Tensor, controller: Controller,
                           population: AttackerPopulation, H: int, **kw: Any
                           ) -> tuple[torch.Tensor, torch.Tensor]:
        """``J [K, B]`` and satisfied ``[K, B]``: every state of ``initial [B, S]`` against every
        member (keywords as :meth:`play`)."""
        K = population.members
        J, ok = self.play(repeat_members(initial, K), controller, AttackerEnvironment(population), H, **kw)
        return per_member(J, K), per_member(ok, K)

    def falsification_against_population(self, initial: torch.Tensor, controller: Controller,
                                         population: AttackerPopulation, H: int, *,
                                         requirements: Sequence[str] | None = None, **kw: Any
                                         ) -> torch.Tensor:
        """``[K, B]``: :func:`~adversarial.objective.falsification` of every state of
        ``initial [B, S]`` against every member, over ``requirements`` (``None``: all of the
        spec's; other keywords as :meth:`play`)."""
        K = population.members
        per_req = self.windows(repeat_members(initial, K), controller, AttackerEnvironment(population), H, **kw)
        if requirements is not None:
            per_req = {name: per_req[name] for name in requirements}
        return per_member(falsification(per_req), K)

    def defender_objective(
        self,
        initial: torch.Tensor,
        controller: Controller,
        population: AttackerPopulation,
        scripted: Mapping[str, Environment],
        H: int,
        *,
        target: str = "worst",
        scripted_worst: bool = False,
        scripted_mix: float = 0.0,
        mixed: Mapping[str, Environment] | None = None,
        **kw: Any,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The J ``[N]`` the defender maximises, and satisfied flags ``[N]``.

        Args:
            initial: the batch ``[B, S]``.
            controller: the defender (as a controller).
            population: the attackers.
            scripted: scripted environments (used by ``scripted_worst``, and by ``scripted_mix``
                unless ``mixed`` is given).
            H: rollout length.
            target: per state, the ``"worst"`` member's J or the mean over members (``"all"``).
            scripted_worst: every state also meets every scripted environment, in the same
                rollout; its J is the worst (or mean, per ``target``) over members and scripted
                environments, and it counts as satisfied only if satisfied against all of them.
            scripted_mix: this share of the batch (the first rows, at most ``B - 1``) is split
                evenly between the ``mixed`` environments instead (each row's J its own, with
                :attr:`mixed_weights`); the other rows meet the attackers (and, with
                ``scripted_worst``, ``scripted``).
            mixed: the environments of the ``scripted_mix`` rows (``None``: ``scripted``).
            **kw: as :meth:`play`.

        With ``scripted_worst`` and ``scripted_mix`` together, the objective is the batch mean of
        a worst case over the threats and of plain rollouts behind the ``mixed`` environments
        (calm ones, say), so that what a controller does when it is not threatened counts too.
        """
        K = population.members
        mixed = scripted if mixed is None else mixed
        n_mixed = min(initial.shape[0] - 1, round(scripted_mix * initial.shape[0])) if mixed else 0
        rest = initial[n_mixed:]
        chunks = torch.tensor_split(initial[:n_mixed], len(mixed)) if n_mixed else ()
        mix_parts = [(env, chunk.shape[0]) for env, chunk in zip(mixed.values(), chunks) if chunk.shape[0]]
        if scripted_worst:
            # One rollout plays every state against every member and every scripted environment,
            # and the mixed rows against their own environments.
            m, n = K + len(scripted), rest.shape[0]
            parts = [(AttackerEnvironment(population), K * n)] + [(env, n) for env in scripted.values()]
            J, ok = self.play(torch.cat([repeat_members(rest, m), initial[:n_mixed]]), controller,
                              StackedEnvironment(parts + mix_parts), H, split=m * n, **kw)
            worst, worst_ok = per_member(J[:m * n], m), per_member(ok[:m * n], m)
            worst = worst.amin(dim=0) if target == "worst" else worst.mean(dim=0)
            return torch.cat([worst, J[m * n:]]), torch.cat([worst_ok.all(dim=0), ok[m * n:]])
        J, ok = self.against_population(rest, controller, population, H, **kw)
        J = J.amin(dim=0) if target == "worst" else J.mean(dim=0)
        parts, oks = [J], [ok.reshape(-1)]
        for (env, _), chunk in zip(mix_parts, (c for c in chunks if c.shape[0])):
            J_env, ok_env = self.play(chunk, controller, env, H, split=0, **kw)
            parts.append(J_env)
            oks.append(ok_env)
        return torch.cat(parts), torch.cat(oks)


def attacker_phase(
    game: Game,
    controller: Controller,
    population: AttackerPopulation,
    optimiser: torch.optim.Optimizer,
    batches: Iterable[torch.Tensor],
    H: int,
    *,
    generator: torch.Generator | None,
    temperature: float | None = None,
    clip: float | None = None,
    freeze: Iterable[torch.nn.Module] = (),
    where: str = "in the attacker phase",
    falsify: bool = False,
    falsify_requirements: Sequence[str] | None = None,
) -> torch.Tensor | None:
    """One Adam step on ``population`` per batch of initial states, minimising J against
    ``controller`` with ``freeze`` frozen (their ``requires_grad`` restored afterwards, also on
    error). With ``falsify``, each member minimises its batch mean of
    :func:`~adversarial.objective.falsification` over ``falsify_requirements`` (``None``: all)
    instead (the evaluation's falsifier).

    Returns:
        the last step's ``J [K, B]`` (the falsification values with ``falsify``; detached;
        ``None`` without a batch).

    Raises:
        TrainingError: a non-finite objective or gradient (see :func:`adam_step`).
        NonFiniteError: the plugin produced NaN or infinity (see :func:`rollout`).
    """
    J = None
    with frozen(*freeze):
        for k, initial in enumerate(batches):
            at = f"{where} (step {k + 1})"
            if falsify:
                J = game.falsification_against_population(initial, controller, population, H,
                                                          requirements=falsify_requirements,
                                                          generator=generator, temperature=temperature,
                                                          where=at)
            else:
                J, _ = game.against_population(initial, controller, population, H, generator=generator,
                                               temperature=temperature, where=at)
            adam_step(attacker_loss(J), population, optimiser, clip, at)
            J = J.detach()
    return J
