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
from adversarial.objective import combine, window_robustness
from adversarial.policies import AttackerEnvironment, AttackerPopulation
from adversarial.rollout import rollout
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
) -> AttackerPopulation:
    """A copy of ``attacker`` trained ``steps`` more Adam steps to minimise J against ``controller``.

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

    Returns:
        the adapted copy, in the dtype and on the device of ``attacker``.
    """
    adapted = copy.deepcopy(attacker)
    if steps <= 0:
        return adapted
    param = next(adapted.parameters())
    dtype, device = param.dtype, param.device
    state_gen = torch.Generator().manual_seed(seed)
    noise_gen = torch.Generator(device=device).manual_seed(seed + 1)
    horizon = config.horizon_at(config.iterations - 1)
    temperature = config.temperature_at(config.iterations - 1)
    opt = torch.optim.Adam(adapted.parameters(), lr=config.lr_attacker)
    clip = config.grad_clip if config.grad_clip is not None else float("inf")
    env = AttackerEnvironment(adapted)
    K = adapted.members
    with torch.enable_grad():
        for _ in range(steps):
            initial = system.sample_initial(config.batch_size, state_gen, "train", dtype).to(device)
            run = rollout(system, controller, env, initial.repeat(K, 1), horizon, generator=noise_gen)
            per_req = window_robustness(spec, system.signal_values(run.states), config.h,
                                        dt=system.dt, semantics=config.semantics,
                                        temperature=temperature)
            J = combine(spec, per_req).sum(dim=-1).reshape(K, -1)
            loss = J.mean(dim=1).sum()
            if not torch.isfinite(loss):  # keep the last finite weights rather than diverge
                break
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(adapted.parameters(), clip)
            opt.step()
    adapted.requires_grad_(False)
    return adapted
