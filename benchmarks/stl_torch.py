"""Timings of the torch backend against stlcg++ (``stlcgpp``), forward and forward+backward.

Cases (dt = 1): a batch of 1024 traces of 1,000 samples and one trace of 100,000 samples, on

* ``G[0,100](x <= 3 & x >= -3)``
* ``G[0,50](F[0,20](x > 0.5))``
* ``(x > 0) U[0,30] (y > 0)``

each in exact and smooth semantics (ours: ``exact`` and the sound ``smooth``; stlcg++: ``true`` and
``logsumexp``), float32 on the CPU (or CUDA with ``--device cuda``). stlcg++ builds ``T x T`` masks per
trace, so it is run over the batch in chunks with ``torch.vmap`` and skipped (``n/a``) where its masks
would not fit the memory budget; where only some chunks run in the time budget its time is
extrapolated (marked ``~``).

Usage::

    python benchmarks/stl_torch.py            # the full table
    python benchmarks/stl_torch.py --quick    # a fast smoke run (small sizes)
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stl import syntax as S  # noqa: E402
from stl.backends import torch as backend  # noqa: E402

FORMULAS = {
    "G[0,100](x <= 3 & x >= -3)": S.Always(
        S.And(S.Compare("<=", S.Var("x"), S.Const(3.0)), S.Compare(">=", S.Var("x"), S.Const(-3.0))),
        S.Interval(0.0, 100.0),
    ),
    "G[0,50](F[0,20](x > 0.5))": S.Always(
        S.Eventually(S.Compare(">", S.Var("x"), S.Const(0.5)), S.Interval(0.0, 20.0)),
        S.Interval(0.0, 50.0),
    ),
    "(x > 0) U[0,30] (y > 0)": S.Until(
        S.Compare(">", S.Var("x"), S.Const(0.0)),
        S.Compare(">", S.Var("y"), S.Const(0.0)),
        S.Interval(0.0, 30.0),
    ),
}


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def _time(fn, reps: int, device: torch.device) -> float:
    """Best wall time of ``reps`` runs (after one warm-up), in seconds."""
    fn()
    best = math.inf
    for _ in range(reps):
        _sync(device)
        t0 = time.perf_counter()
        fn()
        _sync(device)
        best = min(best, time.perf_counter() - t0)
    return best


def _ours(phi, x, y, semantics: str, backward: bool):
    def run():
        xs = x.detach().requires_grad_(backward)
        ys = y.detach().requires_grad_(backward)
        rho = backend.robustness(phi, {"x": xs, "y": ys}, dt=1.0, semantics=semantics)
        if backward:
            rho.sum().backward()

    return run


def _stlcgpp_formula(name: str):
    import stlcgpp.formula as F

    px = F.Predicate("x", lambda s: s[..., 0])
    py = F.Predicate("y", lambda s: s[..., 1])
    if name.startswith("G[0,100]"):
        return F.Always(F.And(F.LessThan(px, 3.0), F.GreaterThan(px, -3.0)), interval=[0, 100])
    if name.startswith("G[0,50]"):
        return F.Always(F.Eventually(F.GreaterThan(px, 0.5), interval=[0, 20]), interval=[0, 50])
    return F.Until(F.GreaterThan(px, 0.0), F.GreaterThan(py, 0.0), interval=[0, 30])


def _stlcgpp(name, x, y, semantics, backward, mem_budget, time_budget, reps, device):
    """Seconds for the whole batch (or an extrapolation, or the reason it cannot run)."""
    try:
        formula = _stlcgpp_formula(name)
    except ImportError:
        return "n/a (stlcgpp not installed)"
    B, T = x.shape
    # Each temporal operator builds a few [T + w, T] float32 matrices per trace (until: more).
    per_trace = 8 * 4 * T * (T + 101) * (3 if "U" in name else 1)
    if per_trace > mem_budget:
        return f"n/a (T x T masks: ~{per_trace / 2**30:.0f} GiB per trace)"
    chunk = max(1, min(B, int(mem_budget // per_trace)))
    method = "true" if semantics == "exact" else "logsumexp"
    signal = torch.stack([x, y], -1)  # [B, T, 2]
    fn = torch.vmap(lambda s: formula(s, approx_method=method, temperature=backend.DEFAULT_TEMPERATURE))

    def run_chunk(lo: int):
        s = signal[lo : lo + chunk].detach().requires_grad_(backward)
        rho = fn(s)
        if backward:
            rho.sum().backward()

    try:
        first = _time(lambda: run_chunk(0), reps if chunk == B else 1, device)
    except (RuntimeError, MemoryError) as err:  # out of memory, or an API it cannot run
        return f"n/a ({type(err).__name__}: {str(err).splitlines()[0][:40]})"
    n_chunks = math.ceil(B / chunk)
    if n_chunks == 1:
        return first
    if first * n_chunks > time_budget:
        return ("~", first * n_chunks)
    t0 = time.perf_counter()
    for lo in range(chunk, B, chunk):
        run_chunk(lo)
    _sync(device)
    return first + time.perf_counter() - t0


def _fmt(value) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, tuple):
        return f"~{value[1] * 1e3:.0f} ms"
    return f"{value * 1e3:.1f} ms"


def _seconds(value) -> float | None:
    if isinstance(value, tuple):
        return value[1]
    return None if isinstance(value, str) else value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, one repetition")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--threads", type=int, default=0, help="torch intra-op threads (0: default)")
    parser.add_argument("--no-stlcgpp", action="store_true", help="time only this backend")
    parser.add_argument("--mem-gib", type=float, default=2.0, help="memory budget for stlcg++")
    parser.add_argument("--time-budget", type=float, default=60.0, help="seconds per stlcg++ cell")
    args = parser.parse_args(argv)
    device = torch.device(args.device)
    if args.threads:
        torch.set_num_threads(args.threads)
    sizes = [(64, 200), (1, 5000)] if args.quick else [(1024, 1000), (1, 100_000)]
    reps = 1 if args.quick else args.reps
    gen = torch.Generator().manual_seed(0)
    print(f"torch {torch.__version__}, device {device}, threads {torch.get_num_threads()}, float32")
    header = f"{'formula':28} {'B x T':>12} {'sem':>6} {'pass':>8} {'ours':>10} {'stlcg++':>34} {'ratio':>8}"
    print(header)
    print("-" * len(header))
    for B, T in sizes:
        x = (torch.randn(B, T, generator=gen) * 2).to(device)
        y = torch.randn(B, T, generator=gen).to(device)
        for name, phi in FORMULAS.items():
            for semantics in ("exact", "smooth"):
                for backward in (False, True):
                    ours = _time(_ours(phi, x, y, semantics, backward), reps, device)
                    if args.no_stlcgpp:
                        theirs = "n/a (--no-stlcgpp)"
                    else:
                        theirs = _stlcgpp(
                            name, x, y, semantics, backward, args.mem_gib * 2**30,
                            args.time_budget, reps, device,
                        )
                    t = _seconds(theirs)
                    ratio = f"{t / ours:.1f}x" if t is not None else "-"
                    print(
                        f"{name:28} {f'{B} x {T}':>12} {semantics:>6} "
                        f"{'fwd+bwd' if backward else 'fwd':>8} {_fmt(ours):>10} "
                        f"{_fmt(theirs):>34} {ratio:>8}",
                        flush=True,
                    )
    print("ratio = stlcg++ time / our time (higher: we are faster); ~ = extrapolated from one chunk")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
