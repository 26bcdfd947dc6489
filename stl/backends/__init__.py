"""Backends: functions that compute the robustness of a formula tree.

* :mod:`stl.backends.numpy` — exact semantics on NumPy arrays (offline monitoring);
* :mod:`stl.backends.torch` — exact and smooth semantics on torch tensors (training);
* :mod:`stl.backends.dense` — dense time, signals held between samples
  (``interpolation="previous"``): the geometry, with the values of either backend;
* :mod:`stl.backends.dense_linear` — dense time, signals interpolated linearly
  (``interpolation="linear"``): NumPy, exact.

:func:`evaluate` picks the backend from the type of the signals without importing torch unless
a tensor arrives, so ``import stl`` and ``stl check`` stay torch-free.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from stl.errors import STLError

if TYPE_CHECKING:  # pragma: no cover
    from stl.syntax import Formula

__all__ = ["INTERPOLATIONS", "evaluate", "is_tensor"]

INTERPOLATIONS = ("samples", "previous", "linear")
"""How signals are read between samples: not at all (``samples``), held (``previous``),
linearly interpolated (``linear``)."""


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
    interpolation: str = "samples",
) -> Any:
    """Robustness of ``formula`` on ``signals`` (see :meth:`stl.syntax.Formula.robustness`)."""
    if interpolation not in INTERPOLATIONS:
        raise STLError(
            f"interpolation must be one of {', '.join(map(repr, INTERPOLATIONS))}, got "
            f"{interpolation!r}"
        )
    if any(is_tensor(v) for v in signals.values()):
        if interpolation == "linear":
            raise STLError(
                "interpolation='linear' is exact in the NumPy backend only: pass NumPy arrays "
                "(torch tensors support 'samples' and 'previous')"
            )
        from stl.backends import torch as backend

        return backend.robustness(
            formula, signals, time, dt=dt, semantics=semantics, temperature=temperature,
            interpolation=interpolation,
        )
    if interpolation != "samples":
        if semantics != "exact":
            raise STLError(
                f"semantics {semantics!r} needs torch tensors: NumPy arrays give only 'exact' "
                "robustness (pass torch tensors to use smooth semantics)"
            )
        if interpolation == "linear":
            from stl.backends import dense_linear

            return dense_linear.robustness(formula, signals, time, dt=dt)
        from stl.backends import dense

        return dense.robustness(formula, signals, time, dt=dt)
    from stl.backends import numpy as backend  # type: ignore[no-redef]

    return backend.robustness(
        formula, signals, time, dt=dt, semantics=semantics, temperature=temperature
    )
