"""TensorBoard logging of a training run (``advtrain --tensorboard DIR``).

A :class:`~adversarial.training.Callback` writing every number of each iteration's metrics
record (``J_attacker``, ``J_defender``, ``satisfied``, ``H``, ``temperature``, ``seconds``) as a
scalar ``train/<name>`` at step = iteration, with torch's ``SummaryWriter``. It needs the
``tensorboard`` package (the ``tensorboard`` extra), imported only when asked for.

Example:
    >>> log = TensorBoardLog("runs/tb")  # doctest: +SKIP
    >>> trainer.train(callbacks=[log])  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from adversarial.errors import ConfigError
from adversarial.training import Callback, Trainer

__all__ = ["TensorBoardLog"]


class TensorBoardLog(Callback):
    """Scalars of every iteration into a TensorBoard log directory.

    Raises:
        ConfigError: the ``tensorboard`` package is not installed.
    """

    def __init__(self, log_dir: str | Path) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            raise ConfigError("--tensorboard needs the tensorboard package: pip install "
                              "'stl-adversarial[tensorboard]'") from None
        self.log_dir = Path(log_dir)
        self.writer = SummaryWriter(log_dir=str(self.log_dir))

    def on_iteration_end(self, trainer: Trainer, record: dict[str, Any]) -> None:
        step = int(record["iteration"])
        for key, value in record.items():
            if key != "iteration" and isinstance(value, (int, float)) and not isinstance(value, bool):
                self.writer.add_scalar(f"train/{key}", value, step)

    def on_train_end(self, trainer: Trainer) -> None:
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()
