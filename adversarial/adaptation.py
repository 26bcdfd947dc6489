"""Adapting the trained attacker to one frozen controller before it is evaluated.

The trained attacker has only ever played against the trained defender. Scored as it is against
a classical baseline, it attacks a controller it has never seen, which flatters the baseline and
understates the attacker as a test generator. :func:`adapt_attacker` gives it ``steps`` more Adam
steps against the controller under test (the controller frozen), exactly as in the attacker phase
of training: same objective, horizon, batch size and learning rate. Evaluation does this for every
controller, the defender included, so each one meets an attacker that has studied it.
"""

from __future__ import annotations

import copy
from typing import Any

import torch

from adversarial.config import TrainConfig
from adversarial.game import Game, attacker_phase
from adversarial.policies import AttackerPopulation
from adversarial.system import Controller, System

__all__ = ["adapt_attacker"]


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
) -> AttackerPopulation:
    """A copy of ``attacker`` trained ``steps`` more Adam steps to minimise J against ``controller``.

    This is :func:`adversarial.game.attacker_phase`, the attacker phase of training, with a
    fresh batch of train-split initial states per step.

    Args:
        system: the plugin instance.
        spec: the parsed spec used in training.
        controller: the frozen controller to attack (the defender or a baseline).
        attacker: the trained population (left untouched).
        config: supplies the batch size, the final training horizon, the window ``h``, the
            attacker's learning rate, the semantics and the gradient clipping.
        steps: number of Adam steps (0 returns an unchanged copy).
        seed: seeds the initial states (train split) and the noise; the same seed for every
            controller, so that every controller is attacked from the same batches.
        name: the controller's name, for error messages.

    Returns:
        the adapted copy, in the dtype and on the device of ``attacker``, frozen.

    Raises:
        TrainingError: the adaptation diverged (a non-finite objective or gradient).
        NonFiniteError: the plugin produced NaN or infinity.
    """
    adapted = copy.deepcopy(attacker)
    if steps <= 0:
        return adapted.requires_grad_(False)
    adapted.requires_grad_(True)
    param = next(adapted.parameters())
    dtype, device = param.dtype, param.device
    state_gen = torch.Generator().manual_seed(seed)
    noise_gen = torch.Generator(device=device).manual_seed(seed + 1)
    last = config.iterations - 1
    opt = torch.optim.Adam(adapted.parameters(), lr=config.lr_attacker)
    batches = (system.sample_initial(config.batch_size, state_gen, "train", dtype).to(device)
               for _ in range(steps))
    with torch.enable_grad():
        attacker_phase(Game(system, spec, config.h, config.semantics, config.violation_weight), controller, adapted, opt,
                       batches, config.horizon_at(last), generator=noise_gen,
                       temperature=config.temperature_at(last), clip=config.grad_clip,
                       where=f"adapting the attacker to {name or 'a controller'} before evaluation")
    return adapted.requires_grad_(False)
