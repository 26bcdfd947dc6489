"""Seeded synthetic traces shared by the benchmarks.

Example:
    >>> signals, time = monitoring_trace(5, seed=0)
    >>> sorted(signals), signals["x"].shape, time.tolist()
    (['x', 'y'], (5,), [0.0, 1.0, 2.0, 3.0, 4.0])
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["FORMULAS", "monitoring_trace", "write_csv", "write_table"]

#: The formulas the monitoring benchmarks (offline and online) time on :func:`monitoring_trace`:
#: a window, nested windows, an until.
FORMULAS = (
    "G[0,100](x <= 3 & x >= -3)",
    "G[0,50](F[0,20](x > 0.5))",
    "(x > 0) U[0,30] (y > 0)",
)


def monitoring_trace(n: int, *, seed: int = 0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Two signals ``x, y`` of ``n`` samples at ``dt = 1``: slow oscillations plus noise.

    ``x`` swings through about ``[-3.5, 3.5]`` (so ``G[0,100](x <= 3 & x >= -3)`` is sometimes
    violated) and both cross zero often (so ``F`` and ``U`` windows are not trivially decided).

    Args:
        n: number of samples.
        seed: seed of the NumPy generator.

    Returns:
        ``({"x": [n], "y": [n]}, time [n])``, float64.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    x = 3.0 * np.sin(2 * np.pi * t / 997.0) + 0.3 * rng.standard_normal(n)
    y = np.sin(2 * np.pi * t / 61.0 + 1.0) + 0.5 * rng.standard_normal(n)
    return {"x": x, "y": y}, t


def write_csv(path: Path, signals: dict[str, np.ndarray], time: np.ndarray) -> None:
    """Write ``time`` and the signals as a CSV with a header row (``%.17g`` round-trips)."""
    names = list(signals)
    data = np.column_stack([time, *(signals[k] for k in names)])
    np.savetxt(path, data, delimiter=",", header=",".join(["time", *names]), comments="", fmt="%.17g")


def write_table(path: Path, signals: dict[str, np.ndarray], time: np.ndarray, fmt: str) -> None:
    """Write ``time`` and the signals as a Parquet or Feather file (needs pyarrow)."""
    import pyarrow as pa

    table = pa.table({"time": time, **signals})
    if fmt == "parquet":
        import pyarrow.parquet as pq

        pq.write_table(table, path)
    else:
        import pyarrow.feather as pf

        pf.write_feather(table, path)
