"""Online monitoring speed and memory: ``stl.Monitor`` against rtamt's and stlrom's online modes.

Every monitor is fed the same seeded trace (``dt = 1``) sample by sample, as a live stream, and
returns the robustness values as they become final. What is timed, per formula:

* **ours, 1 sample**: ``Monitor.update(t, {"x": x, "y": y})`` once per sample, Python floats in;
* **ours, blocks of 1000**: ``Monitor.update(time[k:k+1000], {...})`` with NumPy slices;
* **rtamt**: a ``StlDiscreteTimeSpecification`` made online by ``pastify()`` (rtamt's way to
  monitor bounded future formulas: the output at step ``k`` is the robustness at ``k - horizon``),
  ``spec.update(k, [("x", x), ("y", y)])`` once per sample; the until is spelt
  ``l until[0,30] (l and r)``, our inclusive until (``docs/peers.md``);
* **stlrom**: ``add_sample([t, x, y])`` then ``get_online_rob("phi", t - horizon - 1)`` (the
  value that has just become final, with its RoSI bounds: stlrom counts the sample at
  ``t0 + horizon`` once the next one has arrived, as we do) once per sample (C++; PREVIOUS
  interpolation).

Every result is checked: ours against the offline NumPy backend (exactly equal), rtamt's values
against ours, stlrom's against ours on windows without their right end (stlrom's point
evaluations read ``[t+a, t+b)``, its whole-signal evaluation ``[t+a, t+b]``: ``docs/online.md``). Samples per second are length / time;
``ours / peer`` is the ratio of samples per second at one sample per call.

``--memory N`` streams N samples (default 10,000,000) of ``G[0,100](x <= 3 & x >= -3)`` (or
``--formula``) through one monitor in blocks of 10,000, generated on the fly, and reports the resident set size
(``VmRSS``) along the way: flat means memory bounded by the window, not by the stream.

Usage::

    python benchmarks/stl_online.py [--samples N] [--peer-samples N] [--json]
    python benchmarks/stl_online.py --memory [N] [--formula F]
    python benchmarks/stl_online.py --intervals
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(Path(__file__).resolve().parent)]

from _traces import FORMULAS, monitoring_trace  # noqa: E402

from stl import Monitor, parse  # noqa: E402
from stl import syntax as S  # noqa: E402
from tests.stl import _peers as P  # noqa: E402


def _ours_single(phi, signals, n: int) -> dict:
    xs, ys = signals["x"][:n].tolist(), signals["y"][:n].tolist()
    mon = Monitor(phi)
    out: list[float] = []
    update = mon.update
    t0 = time.perf_counter()
    for k in range(n):
        for _, v in update(float(k), {"x": xs[k], "y": ys[k]}):
            out.append(v)
    out += [v for _, v in mon.finish()]
    seconds = time.perf_counter() - t0
    offline = phi.robustness({k: v[:n] for k, v in signals.items()}, dt=1.0)
    return {"n": n, "seconds": seconds, "rate": n / seconds,
            "agrees": bool(np.array_equal(np.array(out), offline))}


def _ours_blocks(phi, signals, n: int, block: int = 1000) -> dict:
    t = np.arange(n, dtype=float)
    mon = Monitor(phi)
    out: list[np.ndarray] = []
    t0 = time.perf_counter()
    for k in range(0, n, block):
        out.append(mon.update(t[k:k + block], {"x": signals["x"][k:k + block],
                                                 "y": signals["y"][k:k + block]}).robustness)
    out.append(mon.finish().robustness)
    seconds = time.perf_counter() - t0
    offline = phi.robustness({k: v[:n] for k, v in signals.items()}, dt=1.0)
    return {"n": n, "seconds": seconds, "rate": n / seconds,
            "agrees": bool(np.array_equal(np.concatenate(out), offline))}


def _rtamt(phi, signals, n: int) -> dict:
    missing = P.peer_missing("rtamt")
    if missing:
        return {"error": missing}
    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    for name in ("x", "y"):
        spec.declare_var(name, "float")
    spec.declare_var("out", "float")
    spec.spec = "out = " + P.to_rtamt(phi, dt=1.0)
    spec.parse()
    spec.pastify()
    xs, ys = signals["x"][:n].tolist(), signals["y"][:n].tolist()
    out = []
    t0 = time.perf_counter()
    for k in range(n):
        out.append(spec.update(k, [("x", xs[k]), ("y", ys[k])]))
    seconds = time.perf_counter() - t0
    h = int(phi.horizon)
    ours = phi.robustness({k: v[:n] for k, v in signals.items()}, dt=1.0)
    peer = np.array(out[h:], dtype=float)  # step k answers for sample k - h
    agrees = bool(np.allclose(peer, ours[: n - h], rtol=1e-9, atol=1e-9))
    return {"n": n, "seconds": seconds, "rate": n / seconds, "agrees": agrees}


def _stlrom(phi, signals, n: int) -> dict:
    missing = P.peer_missing("stlrom")
    if missing:
        return {"error": missing}
    import stlrom

    driver = stlrom.STLDriver()
    text = P.to_stlrom(phi, span=float(n))
    if not driver.parse_string(f"signal x, y\nphi := {text}\n"):
        return {"error": f"stlrom could not parse {text!r}"}
    driver.set_interpol("PREVIOUS")
    rows = np.column_stack([np.arange(n, dtype=float), signals["x"][:n], signals["y"][:n]]).tolist()
    h = phi.horizon
    out = []
    t0 = time.perf_counter()
    for row in rows:
        driver.add_sample(row)
        if row[0] > h:  # the sample at t0 + h counts only once the next one has arrived
            out.append(driver.get_online_rob("phi", row[0] - h - 1.0))
    seconds = time.perf_counter() - t0
    rob = np.array([r[0] for r in out])
    # stlrom's point evaluations (get_online_rob, eval_rob(t)) read a window [t+a, t+b) without
    # its right end; on this dt = 1 grid that is our [a, b - 0.5].
    half_open = _shrink(phi, 0.5).robustness({k: v[:n] for k, v in signals.items()}, dt=1.0)
    agrees = bool(np.allclose(rob, half_open[: len(rob)], rtol=1e-9, atol=1e-9))
    return {"n": n, "seconds": seconds, "rate": n / seconds, "agrees": agrees}


def _shrink(node, by: float):
    """``node`` with the upper bound of its outermost future operators lowered by ``by``.

    Only the outermost: inside, stlrom evaluates sub-formulas as continuous-time signals
    (PREVIOUS interpolation), whose value just before ``t + b`` already covers the sample there.
    """
    if isinstance(node, (S.Always, S.Eventually, S.Until)):
        return dataclasses.replace(node, interval=S.Interval(node.interval.lo, node.interval.hi - by))
    changes = {f.name: _shrink(getattr(node, f.name), by) for f in dataclasses.fields(node)
               if isinstance(getattr(node, f.name), S.Node)}
    return dataclasses.replace(node, **changes) if changes else node


def run(n: int, n_peer: int) -> dict:
    signals, _ = monitoring_trace(max(n * 10, n_peer), seed=0)
    report: dict = {
        "samples_single": n, "samples_blocks": n * 10, "samples_peers": n_peer,
        "versions": {k: P.peer_version(k) for k in ("rtamt", "stlrom", "numpy")},
        "python": sys.version.split()[0], "formulas": [],
    }
    for text in FORMULAS:
        phi = parse(text)
        report["formulas"].append({
            "formula": text,
            "single": _ours_single(phi, signals, n),
            "blocks": _ours_blocks(phi, signals, n * 10),
            "rtamt": _rtamt(phi, signals, n_peer),
            "stlrom": _stlrom(phi, signals, n_peer),
        })
    return report


def _rate(r: dict) -> str:
    return "n/a" if "error" in r else f"{r['rate']:.3g}"


def _ratio(a: dict, b: dict) -> str:
    return "n/a" if "error" in b else f"{a['rate'] / b['rate']:.1f}x"


def _table(report: dict) -> str:
    lines = [
        f"Online monitoring, samples/s (ours: {report['samples_single']:,} samples one per call, "
        f"{report['samples_blocks']:,} in blocks of 1000; peers: {report['samples_peers']:,} "
        "one per call)",
        f"versions: {report['versions']}, python {report['python']}",
        "",
        f"{'formula':<30} {'ours, 1':>9} {'ours, 1000':>11} {'rtamt':>9} {'stlrom':>9} "
        f"{'1/rtamt':>8} {'1/stlrom':>9}",
    ]
    for row in report["formulas"]:
        lines.append(
            f"{row['formula']:<30} {_rate(row['single']):>9} {_rate(row['blocks']):>11} "
            f"{_rate(row['rtamt']):>9} {_rate(row['stlrom']):>9} "
            f"{_ratio(row['single'], row['rtamt']):>8} {_ratio(row['single'], row['stlrom']):>9}"
        )
    bad = [f"{row['formula']} / {k}" for row in report["formulas"]
           for k in ("single", "blocks", "rtamt", "stlrom") if row[k].get("agrees") is False]
    errors = [f"{row['formula']} / {k}: {row[k]['error']}" for row in report["formulas"]
              for k in ("rtamt", "stlrom") if "error" in row[k]]
    lines += [f"note: {e}" for e in errors]
    lines.append("results that differ from ours (see docs/online.md): " + ", ".join(bad) if bad else
                 "every result above was checked: ours equal to offline, the peers equal to ours")
    return "\n".join(lines)


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return math.nan


def memory(n: int, block: int = 10_000, text: str = FORMULAS[0]) -> dict:
    """Stream ``n`` samples through ``text`` (of ``x``); RSS every 10%."""
    phi = parse(text)
    mon = Monitor(phi)
    rng = np.random.default_rng(0)
    marks, emitted, violations = [], 0, 0
    step = max(n // 10, block)
    t0 = time.perf_counter()
    for k in range(0, n, block):
        m = min(block, n - k)
        t = np.arange(k, k + m, dtype=float)
        x = 3.0 * np.sin(2 * np.pi * t / 997.0) + 0.3 * rng.standard_normal(m)
        chunk = mon.update(t, {"x": x})
        emitted += len(chunk)
        violations += int(np.count_nonzero(chunk.robustness < 0))
        if (k + m) % step == 0 or k + m == n:
            marks.append({"samples": k + m, "rss_mb": round(_rss_mb(), 1),
                          "seconds": round(time.perf_counter() - t0, 1)})
    emitted += len(mon.finish())
    return {"formula": text, "samples": n, "emitted": emitted,
            "negative": violations, "seconds": time.perf_counter() - t0, "rss": marks}


def intervals_cost(n: int = 3000, width: int = 1000) -> list[str]:
    """Time one ``Monitor.intervals()`` call after ``n`` samples, windows of ``width``."""
    x = np.random.default_rng(0).normal(size=n)
    lines = []
    for text in (f"G[0,{width}](x <= 3 & x >= -3)", f"(x > 0) U[0,{width}] (x > 2)"):
        mon = Monitor(parse(text))
        mon.update(np.arange(n, dtype=float), {"x": x})
        t0 = time.perf_counter()
        pending = len(mon.intervals())
        lines.append(f"{text}: {pending} pending, intervals() {1e3 * (time.perf_counter() - t0):.1f} ms")
    return lines


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print a table (or JSON). Returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20_000,
                    help="samples fed one per call to our monitor (10x that in blocks)")
    ap.add_argument("--peer-samples", type=int, default=5_000,
                    help="samples fed to each peer's online monitor")
    ap.add_argument("--memory", type=int, nargs="?", const=10_000_000, metavar="N",
                    help="instead: stream N samples (default 1e7) and report resident memory")
    ap.add_argument("--formula", default=FORMULAS[0],
                    help="with --memory: the formula streamed (of x; default (a))")
    ap.add_argument("--intervals", action="store_true",
                    help="instead: the cost of one Monitor.intervals() call (RoSI)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    if args.intervals:
        print("\n".join(intervals_cost()))
        return 0
    if args.memory:
        report = memory(args.memory, text=args.formula)
        if args.json:
            print(json.dumps(report, indent=2))
        else:
            print(f"{report['formula']}: {report['samples']:,} samples in blocks of 10,000, "
                  f"{report['seconds']:.0f} s ({report['samples'] / report['seconds']:.3g} samples/s), "
                  f"{report['emitted']:,} values returned")
            for m in report["rss"]:
                print(f"  after {m['samples']:>11,} samples: RSS {m['rss_mb']:7.1f} MB  ({m['seconds']} s)")
        return 0 if report["emitted"] == report["samples"] else 1
    report = run(args.samples, args.peer_samples)
    print(json.dumps(report, indent=2) if args.json else _table(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
