"""Before/after timings of the torch backend: checkouts alternated in one process, best of N rounds.

Each checkout's own ``benchmarks/stl_torch.py`` is loaded (its formulas, its backend), so two
versions of ``stl`` run side by side on the same inputs, one round each in turn: on a loaded
machine that compares them far better than two separate runs. Times are the CPU time of the
calling thread (one torch thread), which a busy machine inflates less than wall time.

Usage::

    git worktree add /tmp/before <commit>       # or: git archive <commit> | tar -x -C /tmp/before
    python benchmarks/stl_torch_ab.py /tmp/before,. --rounds 15
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
import time
from pathlib import Path

import torch


def _load(root: Path, tag: int):
    """The ``benchmarks/stl_torch.py`` of ``root``, importing that checkout's ``stl``."""
    for name in [m for m in sys.modules if m == "stl" or m.startswith("stl.")]:
        del sys.modules[name]
    spec = importlib.util.spec_from_file_location(f"_stl_torch_{tag}", root / "benchmarks" / "stl_torch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # puts root first on sys.path, then imports its stl
    sys.path.remove(str(root))
    if not Path(module.backend.__file__).resolve().is_relative_to(root):
        raise SystemExit(f"stl_torch_ab: error: {root} did not import its own stl")
    return module


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("roots", help="comma-separated checkouts, e.g. /tmp/before,.")
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--semantics", default="exact")
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--length", type=int, default=1000)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    roots = [Path(r).resolve() for r in args.roots.split(",")]
    modules = [_load(root, i) for i, root in enumerate(roots)]
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(args.batch, args.length, generator=gen) * 2
    y = torch.randn(args.batch, args.length, generator=gen)
    best: dict[tuple, float] = {}
    for rnd in range(args.rounds + 1):  # round 0 warms up
        for i, mod in enumerate(modules):
            for name, phi in mod.FORMULAS.items():
                for backward in (False, True):
                    run = mod._ours(phi, x, y, args.semantics, backward)
                    t0 = time.thread_time()
                    run()
                    t = time.thread_time() - t0
                    if rnd:
                        key = (i, name, backward)
                        best[key] = min(best.get(key, math.inf), t)
    print(f"torch {torch.__version__}, {args.batch} x {args.length}, {args.semantics}, one thread, "
          f"CPU ms, best of {args.rounds} alternated rounds")
    for name in modules[0].FORMULAS:
        for i, root in enumerate(roots):
            f, fb = best[(i, name, False)] * 1e3, best[(i, name, True)] * 1e3
            print(f"{name:28} {str(root):28} fwd {f:7.1f}  fwd+bwd {fb:7.1f}  backward/forward {(fb - f) / f:5.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
