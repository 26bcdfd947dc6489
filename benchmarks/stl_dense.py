"""Dense time (``interpolation="previous"``) against sampled time, torch backend, CPU.

Times the forward and backward pass of the exact robustness of two formulas on a batch of
64 traces of 1000 samples (float64, one thread), on uniform time stamps ``0, 1, 2...`` and on
jittered ones (each shifted by up to 0.5), with ``interpolation="samples"`` and ``"previous"``;
best of three runs. Usage::

    python benchmarks/stl_dense.py [--batch B] [--samples T]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from stl import parse  # noqa: E402

FORMULAS = ["G[0,100](x <= 3 & x >= -3)", "G[0,50](F[0,20](x > 0.5))"]


def _best(phi, x: torch.Tensor, stamps: np.ndarray, interpolation: str, repeat: int = 3) -> float:
    """Seconds of the fastest of ``repeat`` forward + backward passes."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        phi.robustness({"x": x}, stamps, interpolation=interpolation).sum().backward()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> int:
    """Print one line per formula and time base. Returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--samples", type=int, default=1000)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    n = args.samples
    bases = {"uniform": np.arange(n, dtype=float),
             "jittered": np.arange(n, dtype=float) + np.random.default_rng(0).uniform(0, 0.5, n)}
    print(f"{args.batch} x {n}, float64, forward + backward, ms (best of 3)")
    for text in FORMULAS:
        phi = parse(text)
        for label, stamps in bases.items():
            x = torch.randn(args.batch, n, dtype=torch.float64, requires_grad=True)
            ms = {i: 1e3 * _best(phi, x, stamps, i) for i in ("samples", "previous")}
            print(f"{text:<30} {label:<9} samples {ms['samples']:7.0f}  previous {ms['previous']:7.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
