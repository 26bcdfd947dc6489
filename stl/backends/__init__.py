"""Backends: functions that compute the robustness of a formula tree.

* :mod:`stl.backends.numpy` — exact semantics on NumPy arrays (offline monitoring);
* :mod:`stl.backends.torch` — exact and smooth semantics on torch tensors (training).

:func:`evaluate` picks the backend from the type of the signals without importing torch unless
a tensor arrives, so ``import stl`` and ``stl check`` stay torch-free.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from stl.syntax import Formula

__all__ = ["evaluate", "is_tensor"]


def is_tensor(value: Any) -> bool:
    """True if ``value`` is a torch tensor; never imports torch."""
    return any(c.__module__.startswith("torch") and c.__name__ == "Tensor" for c in type(value).__mro__)


def evaluate(
    formula: Formula,
    signals: Mapping[str, Any],
    time: Any = None,
    *,
    dt: float | None = None,
    semantics: str = "exact",
    temperature: float | None = None,
) -> Any:
    """Robustness of ``formula`` on ``signals`` (see :meth:`stl.syntax.Formula.robustness`)."""
    if any(is_tensor(v) for v in signals.values()):
        from stl.backends import torch as backend
    else:
        from stl.backends import numpy as backend  # type: ignore[no-redef]
    return backend.robustness(
        formula, signals, time, dt=dt, semantics=semantics, temperature=temperature
    )
