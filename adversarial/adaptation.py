"""Adapting the trained attacker to one frozen controller before it is evaluated.

The trained attacker has only ever played against the trained defender. Scored as it is against
a classical baseline, it attacks a controller it has never seen, which flatters the baseline and
understates the attacker as a test generator. :func:`adapted_attacker` gives it ``steps`` more
Adam steps against the controller under test (the controller frozen), twice, from the trained
weights each time:

* the *training copy* (:func:`adapt_attacker` with ``objective="J"``): exactly the attacker phase
  of training, same objective J, train-split states, horizon, batch size and learning rate;
* the *falsifier copy* (``objective="falsify"``): the same steps minimising
  :func:`~adversarial.objective.falsification` (per rollout, the lowest robustness over the
  requirements and the whole rollout, a falsified rollout's shrunk) on fresh states of the
  *test* distribution (never the test states themselves: another seed). The requirements are
  those evaluation counts as falsified (:func:`~adversarial.system.certified_names`): an
  uncovered one that nearly every rollout violates (``platoon-energy``'s energy budget) would
  leave the falsifier with every rollout "falsified" already and nothing to learn about the gap.

Both copies roll out :func:`adaptation_horizon` steps: the final training horizon unless
``eval_attacker_horizon`` says otherwise (a test rollout may be longer than every training one),
at the attacker's learning rate unless ``eval_attacker_lr`` says otherwise, on batches of
``batch_size`` states unless ``eval_attacker_batch`` says otherwise.

With ``eval_falsifier_per_requirement`` and two or more certified requirements, one more
falsifier copy per certified requirement minimises that requirement's falsification alone. The
joint falsifier's gradient, per rollout, is that of whichever requirement is lowest there, so it
learns the attack that works on most states; against cart-pole's ``lqr_smc`` it played
reversals and broke 42 test states where the scripted target running away with full friction
broke 44 (distance-margin states); with the copies for the angle and the distance added it broke
53 (docs/training.md, "Adapting the attacker").

The evaluated attacker is all copies together (``2 K`` members, or ``(2 + R) K``; evaluation
keeps per test state the most violating member, a violating one first), so it is at least as
strong as any one of them. Why
both: J is the right objective for training, not for counting falsified states. Against the
cart-pole defender the training copy settled on frictionless reversals that lower J on every
state but falsified 23 test states of 1,000, where a scripted target running away with full
friction falsified 26; the falsifier copy, on the test distribution, falsified 26
(docs/training.md, "Adapting the attacker"). Evaluation does this for every controller, the
defender included, so each one meets an attacker that has studied it.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import torch

from adversarial.config import TrainConfig
from adversarial.game import Game, attacker_phase
from adversarial.policies import AttackerPopulation
from adversarial.system import Controller, System, certified_names

__all__ = ["OBJECTIVES", "adapt_attacker", "adaptation_horizon", "adapted_attacker"]

#: The adaptation objectives and the split their initial states come from.
OBJECTIVES = {"J": "train", "falsify": "test"}


def adaptation_horizon(config: TrainConfig) -> int:
    """The rollout horizon (steps) of the adaptation: ``config.eval_attacker_horizon``, or the
    final training horizon when it is ``None`` (the behaviour before the knob existed).

    Example:
        >>> adaptation_horizon(TrainConfig(H=40, H_max=100, iterations=10))
        100
        >>> adaptation_horizon(TrainConfig(H=40, H_max=100, iterations=10, eval_attacker_horizon=200))
        200
    """
    if config.eval_attacker_horizon is not None:
        return config.eval_attacker_horizon
    return config.horizon_at(config.iterations - 1)


def adapt_attacker(
    system: System,
    spec: Any,
    controller: Controller,
    attacker: AttackerPopulation,
    config: TrainConfig,
    steps: int,
    *,
    seed: int,
    name: str = "",
    objective: str = "J",
    requirements: Sequence[str] | None = None,
) -> AttackerPopulation:
    """A copy of ``attacker`` trained ``steps`` more Adam steps against ``controller``.

    ``objective="J"``: :func:`adversarial.game.attacker_phase`, the attacker phase of training,
    minimising J, with a fresh batch of train-split initial states per step.
    ``objective="falsify"``: the same steps minimising
    :func:`~adversarial.objective.falsification` over ``requirements`` (by default the certified
    ones, :func:`~adversarial.system.certified_names`), on fresh test-split states.

    Args:
        system: the plugin instance.
        spec: the parsed spec used in training.
        controller: the frozen controller to attack (the defender or a baseline).
        attacker: the trained population (left untouched).
        config: supplies the batch size (``eval_attacker_batch``, by default ``batch_size``), the horizon (``eval_attacker_horizon``, by default the
            final training horizon), the window ``h``, the learning rate (``eval_attacker_lr``,
            by default the attacker's), the semantics and the gradient clipping.
        steps: number of Adam steps (0 returns an unchanged copy).
        seed: seeds the initial states and the noise; the same seed for every controller, so
            that every controller is attacked from the same batches.
        name: the controller's name, for error messages.
        objective: ``"J"`` or ``"falsify"`` (:data:`OBJECTIVES`).
        requirements: the spec's requirement names the falsifier breaks (``None``: the
            certified ones); only with ``objective="falsify"``.

    Returns:
        the adapted copy, in the dtype and on the device of ``attacker``, frozen.

    Raises:
        ValueError: an unknown ``objective``; ``requirements`` empty, naming no requirement of
            ``spec``, or given with ``objective="J"``.
        TrainingError: the adaptation diverged (a non-finite objective or gradient).
        NonFiniteError: the plugin produced NaN or infinity.
        PluginError: the plugin's ``certified_requirements`` is malformed.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"adapt_attacker: objective must be one of {sorted(OBJECTIVES)}, got {objective!r}")
    if requirements is None:
        broken = certified_names(system, spec)
    elif objective != "falsify":
        raise ValueError("adapt_attacker: requirements are for objective='falsify'; J weighs every requirement")
    else:
        broken = list(requirements)
        unknown = [r for r in broken if r not in spec.names]
        if not broken or unknown:
            raise ValueError(f"adapt_attacker: requirements must be a non-empty list of the spec's "
                             f"({', '.join(spec.names)}), got {broken!r}")
    adapted = copy.deepcopy(attacker)
    if steps <= 0:
        return adapted.requires_grad_(False)
    adapted.requires_grad_(True)
    param = next(adapted.parameters())
    dtype, device = param.dtype, param.device
    state_gen = torch.Generator().manual_seed(seed)
    noise_gen = torch.Generator(device=device).manual_seed(seed + 1)
    last = config.iterations - 1
    lr = config.lr_attacker if config.eval_attacker_lr is None else config.eval_attacker_lr
    opt = torch.optim.Adam(adapted.parameters(), lr=lr)
    split = OBJECTIVES[objective]
    batch = config.batch_size if config.eval_attacker_batch is None else config.eval_attacker_batch
    batches = (system.sample_initial(batch, state_gen, split, dtype).to(device)
               for _ in range(steps))
    with torch.enable_grad():
        attacker_phase(Game(system, spec, config.h, config.semantics, config.violation_weight), controller, adapted, opt,
                       batches, adaptation_horizon(config), generator=noise_gen,
                       temperature=config.temperature_at(last), clip=config.grad_clip,
                       where=f"adapting the attacker to {name or 'a controller'} before evaluation",
                       falsify=objective == "falsify",
                       falsify_requirements=broken)
    return adapted.requires_grad_(False)


def adapted_attacker(system: System, spec: Any, controller: Controller, attacker: AttackerPopulation,
                     config: TrainConfig, steps: int, **kw: Any) -> AttackerPopulation:
    """The attacker evaluation plays against ``controller``: the training copy and the falsifier
    copy of ``attacker`` (:func:`adapt_attacker` with each of :data:`OBJECTIVES`), ``2 K``
    members, frozen; with ``config.eval_falsifier_per_requirement`` and ``R >= 2`` certified
    requirements, then one falsifier copy per certified requirement, ``(2 + R) K`` members.
    With ``steps <= 0``, an unchanged copy of ``attacker`` (``K`` members).

    Arguments (``seed``, ``name`` as keywords) and errors as :func:`adapt_attacker`.
    """
    if steps <= 0:
        return adapt_attacker(system, spec, controller, attacker, config, 0, **kw)
    copies = [adapt_attacker(system, spec, controller, attacker, config, steps, objective=objective, **kw)
              for objective in OBJECTIVES]
    certified = certified_names(system, spec)
    if config.eval_falsifier_per_requirement and len(certified) > 1:
        copies += [adapt_attacker(system, spec, controller, attacker, config, steps, objective="falsify",
                                  requirements=[name], **kw) for name in certified]
    return AttackerPopulation.joined(*copies)
