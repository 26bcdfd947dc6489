"""Multi-seed studies: one configuration over K seeds, summarised.

For every row of the runs' evaluation (controller, environment, test set, requirement), the
satisfied fraction's mean, minimum and 95% confidence interval over the seeds (Student's t:
``mean +- t(0.975, K-1) * sd / sqrt(K)``, with the sample standard deviation, clipped to
the quantity's range; no interval for K = 1), and the same for the sweep score and the
training time. Seeds whose run failed are counted and listed, never averaged in. The
attacker's strength (its falsified share beside the best scripted environment's, per
controller) is listed seed by seed, not averaged: it is a check each seed must pass.

Example:
    >>> s = summarise_values([0.9, 1.0, 0.95])
    >>> round(s["mean"], 3), s["min"], round(s["ci_low"], 3), round(s["ci_high"], 3)
    (0.95, 0.9, 0.826, 1.074)
    >>> round(summarise_values([0.9, 1.0, 0.95], bounds=(0, 1))["ci_high"], 3)
    1.0
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from adversarial.score import read_score

__all__ = ["STUDY_CSV", "STUDY_JSON", "STUDY_MD", "strength_table", "study", "summarise_values",
           "write_study"]

STUDY_CSV, STUDY_JSON, STUDY_MD = "study.csv", "study.json", "study.md"
_KEY = ("controller", "environment", "test_set", "requirement")


def summarise_values(values: Sequence[float], bounds: tuple[float, float] | None = None
                     ) -> dict[str, float]:
    """``n``, ``mean``, ``min``, ``max``, ``sd`` and the 95% interval ``ci_low``, ``ci_high``.

    ``bounds`` clip the interval to the quantity's range (a fraction cannot leave [0, 1]).
    """
    import numpy as np
    from scipy import stats

    x = np.asarray([v for v in values if not math.isnan(v)], dtype=float)
    n = len(x)
    if n == 0:
        nan = math.nan
        return {"n": 0, "mean": nan, "min": nan, "max": nan, "sd": nan, "ci_low": nan, "ci_high": nan}
    mean = float(x.mean())
    sd = float(x.std(ddof=1)) if n > 1 else math.nan
    half = float(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n)) if n > 1 else math.nan
    low, high = mean - half, mean + half
    if bounds is not None and n > 1:
        low, high = max(low, float(bounds[0])), min(high, float(bounds[1]))
    return {"n": n, "mean": mean, "min": float(x.min()), "max": float(x.max()), "sd": sd,
            "ci_low": low, "ci_high": high}


def study(run_dirs: Iterable[Path]) -> dict[str, Any]:
    """Summarise the run directories of one configuration's seeds.

    Returns:
        ``{"seeds": [...], "failed": [{"run_dir", "error"}], "rows": [...], "score": {...},
        "train_seconds": {...}, "strength": [...]}``; each row is the evaluation key plus the
        statistics of its satisfied fraction; ``strength`` holds each seed's report rows
        ``attacker_strength`` with a ``seed`` key (none from a report written before them).
    """
    from adversarial.sweep.trial import read_error

    seeds, failed = [], []
    per_key: dict[tuple, list[float]] = {}
    scores, seconds, strength = [], [], []
    for run_dir in run_dirs:
        report_path = run_dir / "report.json"
        score = read_score(run_dir)
        if not report_path.is_file() or score is None:
            failed.append({"run_dir": str(run_dir), "error": read_error(run_dir) or "no report"})
            continue
        report = json.loads(report_path.read_text())
        config = json.loads((run_dir / "config.json").read_text())
        seeds.append(config["seed"])
        for row in report["evaluation"]:
            per_key.setdefault(tuple(row[k] for k in _KEY), []).append(row["satisfied_fraction"])
        strength += [{"seed": config["seed"], **r} for r in report.get("attacker_strength", [])]
        scores.append(score.value)
        seconds.append(float(report["train_seconds"]))
    unit = (0.0, 1.0)
    rows = [{**dict(zip(_KEY, key)), **summarise_values(v, unit)} for key, v in per_key.items()]
    return {"seeds": seeds, "failed": failed, "rows": rows, "score": summarise_values(scores, unit),
            "train_seconds": summarise_values(seconds, (0.0, math.inf)), "strength": strength}


def strength_table(result: dict[str, Any]) -> list[str]:
    """Markdown lines: per controller (rows) and seed (columns), the attacker's falsified share
    of all test states beside the best scripted environment's (``**weaker**`` where it is
    below), where the run refined (``eval_refine_steps``) with the share after the search from
    the members' own sequences (what the verdict compares) and the members' share before any
    search; no lines when the runs' reports have no such rows.

    Example:
        >>> r = {"strength": [{"seed": 0, "controller": "pd", "attacker": 0.05, "best_scripted": "runaway",
        ...                    "scripted": 0.04, "at_least_as_strong": True}]}
        >>> strength_table(r)[-1]
        '| pd | 0.050 vs runaway 0.040 |'
        >>> r["strength"][0]["network"] = 0.03
        >>> strength_table(r)[-1]
        '| pd | 0.050 (own search 0.050, members 0.030) vs runaway 0.040 |'
    """
    entries = result.get("strength") or []
    if not entries:
        return []
    seeds = list(dict.fromkeys(e["seed"] for e in entries))
    by = {(e["controller"], e["seed"]): e for e in entries}
    out = ["| controller | " + " | ".join(f"seed {s}" for s in seeds) + " |",
           "|---|" + "---:|" * len(seeds)]
    for c in dict.fromkeys(e["controller"] for e in entries):
        cells = []
        for s in seeds:
            e = by.get((c, s))
            if e is None:
                cells.append("-")
                continue
            text = (f"{e['attacker']:.3f}"
                    + ("" if e.get("network") is None else
                       f" (own search {e.get('own', e['attacker']):.3f}, members {e['network']:.3f})")
                    + ("" if e["best_scripted"] is None else f" vs {e['best_scripted']} {e['scripted']:.3f}"))
            cells.append(text if e["at_least_as_strong"] else f"**weaker**: {text}")
        out.append(f"| {c} | " + " | ".join(cells) + " |")
    return out


def _fmt(x: float, digits: int = 3) -> str:
    return "-" if isinstance(x, float) and math.isnan(x) else f"{x:.{digits}f}"


def cell(s: dict[str, float], digits: int = 3) -> str:
    """``mean [ci_low, ci_high] (min)`` of a summary; the value alone when every seed gave it.

    Example:
        >>> cell({"n": 3, "mean": 0.9, "min": 0.8, "max": 1.0, "ci_low": 0.65, "ci_high": 1.0})
        '0.900 [0.650, 1.000] (min 0.800)'
        >>> cell({"n": 3, "mean": 1.0, "min": 1.0, "max": 1.0, "ci_low": 1.0, "ci_high": 1.0})
        '1.000'
    """
    if s["n"] == 0:
        return "-"
    if s["n"] > 1 and s["min"] == s["max"]:
        return _fmt(s["mean"], digits)
    ci = f" [{_fmt(s['ci_low'], digits)}, {_fmt(s['ci_high'], digits)}]" if s["n"] > 1 else ""
    return f"{_fmt(s['mean'], digits)}{ci} (min {_fmt(s['min'], digits)})"


def markdown(result: dict[str, Any], title: str, level: int = 1) -> str:
    """The study as markdown: one controller x environment table per (requirement, test set).

    ``level`` is the heading level of the title (the tables' headings are one deeper).
    """
    k = len(result["seeds"])
    out = [f"{'#' * level} {title}", "",
           f"Over {k} seed{'s' if k != 1 else ''} ({', '.join(map(str, result['seeds']))}); "
           "each cell: mean [95% confidence interval] (minimum) of the satisfied fraction, or one "
           "number where every seed gave it.", "",
           f"- score (worst satisfied fraction on the states not certified lost): "
           f"{cell(result['score'])}",
           f"- training time (s): {cell(result['train_seconds'], 1)}", ""]
    if result["failed"]:
        out += ["Failed seeds:", ""] + [f"- {f['run_dir']}: {f['error']}" for f in result["failed"]]
        out.append("")
    rows = result["rows"]
    envs = list(dict.fromkeys(r["environment"] for r in rows))
    groups = list(dict.fromkeys((r["requirement"], r["test_set"]) for r in rows))
    by = {(r["requirement"], r["test_set"], r["controller"], r["environment"]): r for r in rows}
    for req, test_set in groups:
        ctrls = list(dict.fromkeys(r["controller"] for r in rows
                                   if (r["requirement"], r["test_set"]) == (req, test_set)))
        out += [f"{'#' * (level + 1)} {req}, test set '{test_set}'", "",
                "| controller | " + " | ".join(envs) + " |",
                "|---|" + "---:|" * len(envs)]
        for c in ctrls:
            cells = [cell(by[req, test_set, c, e]) if (req, test_set, c, e) in by else "-"
                     for e in envs]
            out.append(f"| {c} | " + " | ".join(cells) + " |")
        out.append("")
    table = strength_table(result)
    if table:
        out += [f"{'#' * (level + 1)} attacker strength", "",
                "Share of all test states the attacker falsifies (a certified requirement "
                "violated) beside the best scripted environment's, seed by seed.", "", *table, ""]
    return "\n".join(out)


def write_study(result: dict[str, Any], out: Path, title: str) -> None:
    """``study.json``, ``study.csv`` (one line per row, plus ``score`` and ``train_seconds``) and
    ``study.md`` in ``out``, each written atomically."""
    from stl._output import atomic_write_text

    atomic_write_text(out / STUDY_JSON, json.dumps(_safe(result), indent=2) + "\n")
    stats = ["n", "mean", "min", "max", "sd", "ci_low", "ci_high"]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["metric", *_KEY, *stats])
    for name in ("score", "train_seconds"):
        writer.writerow([name, "", "", "", "", *(result[name][s] for s in stats)])
    for r in result["rows"]:
        writer.writerow(["satisfied_fraction", *(r[k] for k in _KEY), *(r[s] for s in stats)])
    atomic_write_text(out / STUDY_CSV, buf.getvalue())
    atomic_write_text(out / STUDY_MD, markdown(result, title) + "\n")


def _safe(x: Any) -> Any:
    if isinstance(x, float) and math.isnan(x):
        return None
    if isinstance(x, dict):
        return {k: _safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_safe(v) for v in x]
    return x
