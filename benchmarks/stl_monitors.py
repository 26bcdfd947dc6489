"""Offline monitoring speed: this library's NumPy backend against rtamt and stlrom.

Every monitor computes the same thing: the robustness at every sample of a seeded trace at
``dt = 1`` (offline, the whole signal). What is timed:

* **ours**: ``formula.robustness(signals, dt=1.0)`` (NumPy backend), best of 3;
* **rtamt**: ``spec.evaluate(data)`` of a parsed ``StlDiscreteTimeSpecification`` (pure Python,
  lists in, ``[[t, rho], ...]`` out), once; the until is spelt ``l until[0,30] (l and r)``,
  which is our inclusive until (see ``docs/peers.md``);
* **stlrom**: ``eval_rob(0, tN)`` over the whole horizon plus reading its robustness signal at
  every sample (C++; PREVIOUS interpolation), once. Loading the samples (``add_sample`` row by
  row from Python) is reported apart, as ``load_s`` in ``--json``.

Peers too slow for the full trace run on a prefix: sizes grow tenfold from 10,000 while the
previous run predicts under ``--budget`` seconds; the table says the length used. samples/s
is always length / time of that run. ``ours / peer`` is the ratio of samples per second.

Then a window sweep (``G[0,w]`` for w = 10 ... 10,000: our time should not grow with w, the
peers' at two widths), and ``stl check`` end to end on a CSV, a Parquet and a Feather file of
the full length (a subprocess: start-up, reading, monitoring, table; bytecode cached as for an
installed package; best of 3 after one warm-up run, wall and CPU seconds, CPU counting every
thread (pyarrow's CSV reader uses several); Parquet and Feather need pyarrow).

Usage::

    python benchmarks/stl_monitors.py [--quick] [--samples N] [--budget S] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(Path(__file__).resolve().parent)]

from _traces import FORMULAS, monitoring_trace, write_csv, write_table  # noqa: E402

from stl import parse  # noqa: E402
from tests.stl import _peers as P  # noqa: E402

SWEEP = [10, 100, 1000, 10000]
CHECK_FORMATS = ["csv", "parquet", "feather"]
PEER_SWEEP = [10, 1000]


def _best(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _ours(phi, signals) -> dict:
    n = len(signals["x"])
    phi.robustness({k: v[:64] for k, v in signals.items()}, dt=1.0)  # warm up imports
    seconds = _best(lambda: phi.robustness(signals, dt=1.0), 3)
    return {"n": n, "seconds": seconds, "rate": n / seconds}


def _rtamt_once(phi, signals, time_, n) -> dict:
    sig = {k: v[:n] for k, v in signals.items()}
    spec, data = P.rtamt_prepare(phi, sig, time_[:n])
    t0 = time.perf_counter()
    out = spec.evaluate(data)
    seconds = time.perf_counter() - t0
    peer = np.array([v for _, v in out], dtype=float)
    agrees = _agrees(phi.robustness(sig, dt=1.0), peer, np.ones(n, dtype=bool))
    return {"n": n, "seconds": seconds, "rate": n / seconds, "agrees": agrees}


def _stlrom_once(phi, signals, time_, n) -> dict:
    sig = {k: v[:n] for k, v in signals.items()}
    t0 = time.perf_counter()
    monitor, t = P.stlrom_prepare(phi, sig, time_[:n])
    load = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = P.stlrom_evaluate(monitor, t)
    seconds = time.perf_counter() - t0
    # stlrom differs where a window reaches the trace end (docs/peers.md): compare inside.
    mask = P.interior_mask(phi, t, open_end=True) & ~np.isnan(out)
    agrees = _agrees(phi.robustness(sig, dt=1.0), out, mask)
    return {"n": n, "seconds": seconds, "rate": n / seconds, "load_s": load, "agrees": agrees}


def _agrees(ours: np.ndarray, peer: np.ndarray, mask: np.ndarray) -> bool:
    """Whether the peer computed the same robustness as ours (where it is comparable)."""
    return bool(np.allclose(ours[mask], peer[mask], rtol=1e-9, atol=1e-9))


def _grow(run, n_max: int, budget: float, start: int = 10_000) -> dict:
    """Run on prefixes 1e4, 1e5, ... up to ``n_max`` while the next run fits the budget."""
    n = min(start, n_max)
    result = run(n)
    while n < n_max:
        nxt = min(n * 10, n_max)
        if result["seconds"] * nxt / n > budget:  # both peers are at least linear in n
            break
        n = nxt
        result = run(n)
    return result


def _peer(name: str, phi, signals, time_, n_max: int, budget: float) -> dict:
    missing = P.peer_missing(name)
    if missing:
        return {"error": missing}
    run = _rtamt_once if name == "rtamt" else _stlrom_once
    try:
        return _grow(lambda n: run(phi, signals, time_, n), n_max, budget)
    except P.PeerUnsupported as exc:
        return {"error": str(exc)}


def _check_cli(signals, time_, formula: str, fmt: str = "csv") -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / f"trace.{fmt}"
        if fmt == "csv":
            write_csv(csv, signals, time_)
        else:
            try:
                write_table(csv, signals, time_, fmt)
            except ImportError:
                return {"error": "pyarrow is not installed"}
        cmd = [sys.executable, "-m", "stl.cli", "check", formula, str(csv)]
        # Bytecode cached (in the temporary folder), as for an installed package (pip compiles
        # it): with PYTHONDONTWRITEBYTECODE every start would compile stl's sources again.
        env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
                   PYTHONPYCACHEPREFIX=str(Path(tmp) / "pycache"))
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        subprocess.run(cmd, capture_output=True, cwd=ROOT, env=env)  # writes the bytecode
        seconds = cpu = math.inf
        for _ in range(3):
            r0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
            r1, t1 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
            seconds = min(seconds, t1 - t0)
            # CPU time (user + system) tells more than wall time on a shared machine.
            cpu = min(cpu, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime))
        if proc.returncode not in (0, 1):
            return {"error": (proc.stderr or proc.stdout).strip().splitlines()[-1:]}
        n = len(time_)
        return {"n": n, "seconds": seconds, "cpu_s": cpu, "rate": n / seconds,
                "status": proc.returncode, "mb": os.path.getsize(csv) / 1e6, "format": fmt}


def _rate(r: dict) -> str:
    if "error" in r:
        return "n/a"
    prefix = "" if r.get("full", True) else f" (n={r['n']:,})"
    return f"{r['rate']:.3g}{prefix}"


def _secs(seconds: float) -> str:
    return f"{seconds * 1e3:.1f} ms" if seconds < 1 else f"{seconds:.2f} s"


def _ratio(ours: dict, peer: dict) -> str:
    return "n/a" if "error" in peer else f"{ours['rate'] / peer['rate']:.0f}x"


def _mark_full(result: dict, n: int) -> dict:
    if "n" in result:
        result["full"] = result["n"] == n
    return result


def run(n: int, budget: float) -> dict:
    """Every measurement, as one JSON-able dict."""
    signals, time_ = monitoring_trace(n, seed=0)
    report: dict = {
        "samples": n,
        "versions": {k: P.peer_version(k) for k in ("rtamt", "stlrom", "numpy")},
        "python": sys.version.split()[0],
        "formulas": [],
        "sweep": [],
    }
    for text in FORMULAS:
        phi = parse(text)
        row = {"formula": text, "ours": _mark_full(_ours(phi, signals), n)}
        for name in ("rtamt", "stlrom"):
            row[name] = _mark_full(_peer(name, phi, signals, time_, n, budget), n)
        report["formulas"].append(row)
    for w in SWEEP:
        phi = parse(f"G[0,{w}](x <= 3 & x >= -3)")
        row = {"window": w, "ours": _mark_full(_ours(phi, signals), n)}
        if w in PEER_SWEEP:
            for name in ("rtamt", "stlrom"):
                row[name] = _mark_full(_peer(name, phi, signals, time_, n, budget), n)
        report["sweep"].append(row)
    report["stl_check"] = [_check_cli(signals, time_, FORMULAS[0], fmt) for fmt in CHECK_FORMATS]
    return report


def _table(report: dict) -> str:
    n = report["samples"]
    lines = [
        f"Offline robustness at every sample, {n:,}-sample trace (dt = 1), samples/s "
        f"(a peer's '(n=...)' = the prefix length it ran on)",
        f"versions: {report['versions']}",
        "",
        f"{'formula':<30} {'ours':>10} {'rtamt':>18} {'stlrom':>18} {'ours/rtamt':>11} {'ours/stlrom':>12}",
    ]
    for row in report["formulas"]:
        lines.append(
            f"{row['formula']:<30} {_rate(row['ours']):>10} {_rate(row['rtamt']):>18} "
            f"{_rate(row['stlrom']):>18} {_ratio(row['ours'], row['rtamt']):>11} "
            f"{_ratio(row['ours'], row['stlrom']):>12}"
        )
    lines += ["", "Window sweep, G[0,w](x <= 3 & x >= -3): seconds (samples/s)"]
    lines.append(f"{'w':>6} {'ours':>22} {'rtamt':>30} {'stlrom':>30}")
    for row in report["sweep"]:
        cells = []
        for name in ("ours", "rtamt", "stlrom"):
            r = row.get(name)
            if r is None or "error" in r:
                cells.append("-")
            else:
                size = "" if r.get("full", True) else f", n={r['n']:,}"
                cells.append(f"{_secs(r['seconds'])} ({r['rate']:.3g}{size})")
        lines.append(f"{row['window']:>6} {cells[0]:>22} {cells[1]:>30} {cells[2]:>30}")
    lines.append("")
    for fmt, c in zip(CHECK_FORMATS, report["stl_check"]):
        if "error" in c:
            lines.append(f"stl check ({fmt}): failed: {c['error']}")
        else:
            lines.append(
                f"stl check '{FORMULAS[0]}' on a {c['n']:,}-row {fmt} file ({c['mb']:.0f} MB), "
                f"end to end: {c['seconds']:.2f} s, {c['cpu_s']:.2f} CPU s ({c['rate']:.3g} rows/s, "
                f"exit status {c['status']})"
            )
    errors = {f"{row.get('formula', row.get('window'))} / {k}": row[k]["error"]
              for row in report["formulas"] + report["sweep"]
              for k in ("rtamt", "stlrom") if k in row and "error" in row[k]}
    lines += [f"note: {k}: {v}" for k, v in errors.items()]
    wrong = [f"{row.get('formula', row.get('window'))} / {k}"
             for row in report["formulas"] + report["sweep"]
             for k in ("rtamt", "stlrom") if k in row and row[k].get("agrees") is False]
    lines.append("WARNING: results differ from ours: " + ", ".join(wrong) if wrong else
                 "every peer result above equals ours (stlrom: where no window reaches the trace end)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print a table (or JSON). Returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000, help="trace length (default 1e6)")
    ap.add_argument("--quick", action="store_true", help="smoke test: 20,000 samples, 2 s budget")
    ap.add_argument("--budget", type=float, default=20.0,
                    help="seconds a peer's run may be predicted to take before it stops growing")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    n, budget = (20_000, 2.0) if args.quick else (args.samples, args.budget)
    report = run(n, budget)
    print(json.dumps(report, indent=2) if args.json else _table(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
