"""Dense time with linear interpolation against held and sampled time, NumPy backend.

Times the exact robustness of three formulas (the ones of ``benchmarks/stl_monitors.py``) on one
trace of ``--samples`` samples with non-uniform time stamps (steps uniform in ``[0.5, 1.5]``),
with ``interpolation="samples"``, ``"previous"`` and ``"linear"``, best of three runs, and the
number of breakpoints of the linear robustness signal per sample. Usage::

    python benchmarks/stl_dense_linear.py [--samples T]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from stl import parse  # noqa: E402
from stl.backends import dense_linear  # noqa: E402

FORMULAS = ["G[0,100](x <= 3 & x >= -3)", "G[0,50](F[0,20](x > 0.5))", "(x > 0) U[0,30] (y > 0)"]
MODES = ("samples", "previous", "linear")


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> int:
    """Print one line per formula. Returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    args = ap.parse_args(argv)
    n = args.samples
    rng = np.random.default_rng(0)
    stamps = np.cumsum(rng.uniform(0.5, 1.5, n))
    signals = {"x": np.cumsum(rng.normal(size=n)) * 0.1, "y": rng.normal(size=n)}
    print(f"{n} samples, non-uniform time, ms (best of 3)")
    for text in FORMULAS:
        phi = parse(text)
        ms = {m: 1e3 * _best(lambda m=m, phi=phi: phi.robustness(signals, stamps, interpolation=m))
              for m in MODES}
        b, _ = dense_linear.robustness(phi, signals, stamps, breakpoints=True)
        cells = "  ".join(f"{m} {ms[m]:7.0f}" for m in MODES)
        print(f"{text:<28} {cells}  breakpoints/sample {len(b) / n:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
