"""The paper's objective J: cumulative windowed robustness of a spec over a rollout.

For a rollout with ``T`` samples and windows of ``h`` samples, window ``t`` (``t = 0 .. T-h``)
is ``xi[t : t+h]``. Each requirement ``phi_i`` is scored on each window by its robustness at the
window's first sample with the signals clipped to the window (``R_phi_i(xi[t : t+h])``); the
requirements are combined with the spec's weights ``alpha_i``::

    R_Phi(window) = sum_i alpha_i * R_phi_i(window) / sum_i alpha_i
    J(s_0)        = sum over windows t of R_Phi(xi[t : t+h])

and the training objective is ``J`` averaged over the batch. The windowed robustness comes from
``stl.backends.torch.sliding_robustness`` (one tensor op for every window at once).

Example:
    >>> import torch
    >>> from stl import parse_spec
    >>> spec = parse_spec("require r: x >= 0 weight 2")
    >>> objective(spec, {"x": torch.tensor([[1.0, 2.0, 3.0]])}, h=2, dt=1.0).item()
    3.0
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch

from stl.backends.torch import sliding_robustness

__all__ = ["FALSIFIED_SHRINK", "combine", "falsification", "objective", "weigh_violations", "window_robustness"]

#: How much a falsified rollout's (negative) robustness still counts in :func:`falsification`.
FALSIFIED_SHRINK = 0.01


def window_robustness(
    spec: Any,
    signals: Mapping[str, torch.Tensor],
    h: int,
    *,
    dt: float,
    semantics: str = "exact",
    temperature: float | None = None,
) -> dict[str, torch.Tensor]:
    """Robustness of every requirement on every window of ``h`` samples.

    Args:
        spec: a parsed spec (``spec.requirements``: ``name``, ``formula``, ``weight``).
        signals: name -> ``[B, T]`` tensors.
        h: window length in samples (``1 <= h <= T``).
        dt: sampling period.
        semantics, temperature: passed to the torch backend.

    Returns:
        requirement name -> ``[B, T - h + 1]``.
    """
    return {
        req.name: sliding_robustness(req.formula, signals, h, dt=dt, semantics=semantics,
                                      temperature=temperature)
        for req in spec.requirements
    }


def weigh_violations(values: Mapping[str, torch.Tensor], weight: float,
                     margins: Mapping[str, float] | None = None,
                     weights: Mapping[str, float] | None = None) -> dict[str, torch.Tensor]:
    """Robustness with every value below its margin moved ``weight`` times as far below it.

    The paper's J rewards margin and penalises violation at the same rate, so a policy can buy
    a large margin on most windows with a violation on a few: with robustness normalised by the
    state bounds, leaning the pole past 0.2 rad for three windows costs less J than the margin a
    gentle controller gains elsewhere. ``weight > 1`` makes a violated window cost that many
    times more than the same margin is worth; the map is continuous and piecewise linear, so
    the satisfied windows keep their gradient.

    ``margins``: requirement -> ``m >= 0`` (default 0): that requirement's windows count as
    violated below ``m``, ``v -> m + weight * (v - m)``, so that the optimum keeps ``m`` of room
    instead of settling on the bound.

    ``weights``: requirement -> its own weight instead of ``weight`` (a requirement whose
    violations the defender should avoid more, or less, than the others').

    Example:
        >>> weigh_violations({"r": torch.tensor([0.5, -0.5])}, 10.0)["r"].tolist()
        [0.5, -5.0]
        >>> weigh_violations({"r": torch.tensor([1.0, 0.0])}, 10.0, {"r": 0.5})["r"].tolist()
        [1.0, -4.5]
        >>> weigh_violations({"r": torch.tensor([-1.0]), "q": torch.tensor([-1.0])}, 10.0,
        ...                  weights={"q": 20.0})
        {'r': tensor([-10.]), 'q': tensor([-20.])}
    """
    margins, weights = margins or {}, weights or {}
    if weight == 1 and all(w == 1 for w in weights.values()):
        return dict(values)
    return {name: torch.where(v < (m := margins.get(name, 0.0)), m + weights.get(name, weight) * (v - m), v)
            for name, v in values.items()}


def falsification(values: Mapping[str, torch.Tensor], shrink: float = FALSIFIED_SHRINK) -> torch.Tensor:
    """What a falsifier minimises per rollout: the lowest robustness over requirements and windows.

    ``values``: requirement -> window robustness ``[B, W]`` (:func:`window_robustness`). The
    minimum over the windows is the requirement held over the whole rollout (``G``), the
    minimum over the requirements the spec's verdict: negative exactly when the rollout
    violates some requirement somewhere, which is what evaluation counts. Negative values are
    multiplied by ``shrink``: a rollout already falsified still pulls a little (so that it stays
    falsified), but the batch mean is then driven by the rollouts not yet falsified, instead of
    by making the falsified ones worse. J is a different measure: it sums margins over windows
    and requirements, so an attacker minimising its batch mean may trade a few falsifications
    for a lower J on the other states (docs/training.md, "Adapting the attacker").

    Example:
        >>> falsification({"a": torch.tensor([[0.5, 0.2], [0.3, -1.0]]), "b": torch.tensor([[0.1, 0.4], [2.0, 2.0]])}).tolist()
        [0.10000000149011612, -0.009999999776482582]
    """
    rho = torch.stack([v.amin(dim=-1) for v in values.values()]).amin(dim=0)
    return torch.where(rho < 0, shrink * rho, rho)


def combine(spec: Any, values: Mapping[str, torch.Tensor],
            weights: Mapping[str, float] | None = None) -> torch.Tensor:
    """Weighted mean ``sum_i alpha_i * values[phi_i] / sum_i alpha_i`` over the spec's requirements.

    Args:
        spec: supplies the requirements' names and weights.
        values: requirement name -> tensors of one common shape.
        weights: requirement name -> a weight replacing the spec's ``alpha_i`` (a training
            objective that weighs a requirement differently). The sum is still divided by the
            spec's total weight, so every other requirement counts exactly as it does without
            ``weights``.

    Returns:
        a tensor of that shape.

    Example:
        >>> from stl import parse_spec
        >>> spec = parse_spec("require a: x >= 0 weight 3\\nrequire b: x >= 1 weight 1")
        >>> values = {"a": torch.tensor(1.0), "b": torch.tensor(-1.0)}
        >>> combine(spec, values).item(), combine(spec, values, {"b": 3.0}).item()
        (0.5, 0.0)
    """
    total = sum(float(req.weight) for req in spec.requirements)
    used = [float((weights or {}).get(req.name, req.weight)) for req in spec.requirements]
    return sum(w * values[req.name] for w, req in zip(used, spec.requirements)) / total


def objective(
    spec: Any,
    signals: Mapping[str, torch.Tensor],
    h: int,
    *,
    dt: float,
    semantics: str = "exact",
    temperature: float | None = None,
    per_sample: bool = False,
    weights: Mapping[str, float] | None = None,
) -> torch.Tensor:
    """The training objective J: the sum over windows of ``R_Phi``, averaged over the batch.

    Args:
        spec, signals, h, dt, semantics, temperature: as :func:`window_robustness`.
        per_sample: return ``J(s_0)`` of every rollout, ``[B]``, instead of their mean.
        weights: requirement weights replacing the spec's (as :func:`combine`).

    Returns:
        a scalar tensor (``[B]`` with ``per_sample``).
    """
    per_req = window_robustness(spec, signals, h, dt=dt, semantics=semantics, temperature=temperature)
    J = combine(spec, per_req, weights).sum(dim=-1)
    return J if per_sample else J.mean()
