"""A sweep's outputs: the leaderboard, the best configuration, the influence plot.

The leaderboard ranks finished trials by :class:`~adversarial.score.Score` (score, then
tie-break), those whose attacker is weaker than the best scripted environment
(:attr:`~adversarial.score.Score.weak_attacker`: their score is an upper bound) after all the
others; trials stopped early by ASHA follow (their last progress score is shown, but they
never rank above a finished trial), then failed ones with their one-line error.
``best.toml`` is the best trial's resolved hyperparameters as a ``[train]`` table that
``advtrain --config`` reads unchanged (its seed is left out: pass ``--seed``).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from adversarial.score import read_score
from adversarial.sweep.space import WEIGHT, Dimension, setting_text
from adversarial.sweep.trial import read_error
from stl._output import atomic_write, atomic_write_text

__all__ = ["DONE", "ERROR", "STOPPED", "Row", "best_toml", "influence", "leaderboard_rows",
           "plot_influence", "print_leaderboard", "write_leaderboard"]

DONE, STOPPED, ERROR, UNFINISHED = "done", "stopped early", "error", "unfinished"
LEADERBOARD_CSV, BEST_TOML, BEST_SPEC = "leaderboard.csv", "best.toml", "best.stl"
_DROP = ("seed", "device")  # not part of a configuration: the command line chooses them


@dataclass
class Row:
    """One trial on the leaderboard."""

    trial: str
    status: str
    score: float
    tiebreak: float
    environment: str
    iterations: int
    train_seconds: float
    params: dict[str, Any]
    run_dir: Path
    error: str | None = None
    base: bool = False
    rank: int | None = field(default=None)
    weak_attacker: bool = False

    @property
    def attacker(self) -> str:
        """``weak`` when the run's attacker falsified fewer test states than a scripted one."""
        if self.status != DONE:
            return ""
        return "weak" if self.weak_attacker else "ok"


def _order(row: Row) -> tuple:
    tier = {DONE: 0, STOPPED: 2, UNFINISHED: 3, ERROR: 4}[row.status] + row.weak_attacker
    score = -math.inf if math.isnan(row.score) else row.score
    tie = -math.inf if math.isnan(row.tiebreak) else row.tiebreak
    return (tier, -score, -tie, row.trial)


def leaderboard_rows(results: Any, trials_dir: Path, base: Mapping[str, Any] | None = None,
                     interrupted: bool = False) -> list[Row]:
    """Leaderboard rows of a Tune ``ResultGrid``, ranked.

    ``base`` is the base configuration's sampled values: the trial with exactly those is marked.
    """
    rows = []
    for result in results:
        trial = Path(result.path).name
        run_dir = trials_dir / trial
        metrics = result.metrics or {}
        params = {k: v for k, v in (result.config or {}).items()}
        score = read_score(run_dir) if metrics.get("final") else None
        error = read_error(run_dir) if result.error is not None else None
        if result.error is not None:
            status = ERROR
            error = error or " ".join(str(result.error).split())[-300:]
        elif score is not None:
            status = DONE
        else:
            status = UNFINISHED if interrupted else STOPPED
        value = score.value if score else float(metrics.get("score", math.nan))
        rows.append(Row(
            trial=trial, status=status, score=value,
            tiebreak=score.tiebreak if score else float(metrics.get("tiebreak", math.nan)),
            environment=score.environment if score else str(metrics.get("worst_environment", "")),
            iterations=int(metrics.get("iteration", 0)),
            train_seconds=float(metrics.get("train_seconds", math.nan)),
            params=params, run_dir=run_dir, error=error,
            weak_attacker=bool(score and score.weak_attacker),
            base=base is not None and bool(params) and all(
                setting_text(params.get(k)) == setting_text(v) for k, v in base.items()),
        ))
    rows.sort(key=_order)
    for i, row in enumerate(r for r in rows if r.status == DONE):
        row.rank = i + 1
    return rows


def _cell(x: Any) -> str:
    if isinstance(x, float):
        return "" if math.isnan(x) else f"{x:.4g}"
    return setting_text(x) if x is not None else ""


def _table(rows: Sequence[Row], keys: Sequence[str]) -> tuple[list[str], list[list[str]]]:
    header = ["rank", "trial", "status", "score", "tiebreak", "worst_environment", "attacker",
              "iterations", "train_seconds", *keys, "error"]
    body = []
    for r in rows:
        trial = r.trial + (" (base)" if r.base else "")
        body.append([_cell(r.rank), trial, r.status, _cell(r.score), _cell(r.tiebreak),
                     r.environment, r.attacker, str(r.iterations), _cell(r.train_seconds),
                     *(_cell(r.params.get(k)) for k in keys), r.error or ""])
    return header, body


def write_leaderboard(rows: Sequence[Row], keys: Sequence[str], out: Path) -> Path:
    """``leaderboard.csv`` (written atomically); returns its path."""
    header, body = _table(rows, keys)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([*header, "run_dir"])
    for row, r in zip(body, rows):
        writer.writerow([*row, str(r.run_dir)])
    path = out / LEADERBOARD_CSV
    atomic_write_text(path, buf.getvalue())
    return path


def print_leaderboard(rows: Sequence[Row], keys: Sequence[str], limit: int = 20) -> None:
    """The leaderboard in the terminal (rich if available, else plain columns)."""
    header, body = _table(rows[:limit], keys)
    header = [h for h in header if h != "error"] + ["error"]
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # pragma: no cover - rich is in the train extra
        widths = [max(len(x) for x in col) for col in zip(header, *body)]
        for row in (header, *body):
            print("  ".join(x.ljust(w) for x, w in zip(row, widths)))
        return
    console = Console()
    if not console.is_terminal:
        console = Console(width=200)
    table = Table(title="leaderboard (score: the defender's worst satisfied fraction on the "
                        "states not certified lost)", title_justify="left")
    for h in header:
        table.add_column(h, justify="right" if h in ("rank", "score", "tiebreak", "iterations",
                                                     "train_seconds") else "left",
                         overflow="fold")
    for row in body:
        table.add_row(*row)
    console.print(table)
    if len(rows) > limit:
        print(f"... and {len(rows) - limit} more in {LEADERBOARD_CSV}")


def _toml_value(value: Any) -> str:
    if value is None:
        return '"none"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return json.dumps(str(value))


def best_toml(row: Row, keys: Sequence[str], out: Path) -> Path:
    """Write ``best.toml`` (and ``best.stl`` when weights were searched) for ``row``."""
    config = json.loads((row.run_dir / "config.json").read_text())
    hparams = config["config"]
    lines = [f"# Best configuration of the sweep in {out}: trial {row.trial}, score {row.score:.4f}"
             f" (tie-break {row.tiebreak:.4g}, worst against {row.environment}).",
             f"# Searched: {', '.join(keys) or 'nothing'}. Train it with:",
             f"#   advtrain --plugin {config['plugin']} --config {BEST_TOML}"
             + (f" --spec {BEST_SPEC}" if any(k.startswith(WEIGHT) for k in keys) else "")
             + " --seed S", ""]
    system = (config.get("system") or {}).get("params") or {}
    if isinstance(system, Mapping) and system:
        lines += ["[system]", *(f"{k} = {_toml_value(v)}" for k, v in system.items()), ""]
    lines.append("[train]")
    lines += [f"{k} = {_toml_value(v)}" for k, v in hparams.items() if k not in _DROP]
    path = out / BEST_TOML
    atomic_write_text(path, "\n".join(lines) + "\n")
    if any(k.startswith(WEIGHT) for k in keys):
        atomic_write_text(out / BEST_SPEC, (row.run_dir / "spec.stl").read_text())
    return path


def _measured(rows: Sequence[Row]) -> tuple[list[Row], list[float], str]:
    """The finished trials, the number the influence is about, and its name.

    The score, unless it saturates (half of the finished trials or more share one score, e.g.
    1.000): a saturated score says little about the hyperparameters, so then the number is the
    trial's place in the leaderboard's order (score, then tie-break), as a fraction from 0
    (last) to 1 (first).
    """
    done = [r for r in rows if r.status == DONE and not math.isnan(r.score)]
    scores = [r.score for r in done]
    if len(done) < 2 or max(scores.count(v) for v in scores) * 2 < len(done):
        return done, scores, "score"
    order = sorted(range(len(done)), key=lambda i: (done[i].score, _finite(done[i].tiebreak)))
    place = [0.0] * len(done)
    for k, i in enumerate(order):
        place[i] = k / (len(done) - 1)
    return done, place, "place (score, then tie-break)"


def _finite(x: float) -> float:
    return -math.inf if math.isnan(x) else x


def influence(rows: Sequence[Row], dims: Sequence[Dimension]) -> list[tuple[Dimension, float]]:
    """Each searched dimension's influence on the score of the finished trials, largest first
    (on the leaderboard place when the score saturates).

    Ranges: the absolute Spearman rank correlation with the score; choices and grids: the
    correlation ratio (the share of the score's spread explained by the choice, square-rooted).
    Dimensions with fewer than two distinct values or trials are left out.
    """
    import numpy as np
    import pandas as pd

    done, measured, _ = _measured(rows)
    out = []
    for dim in dims:
        values = [r.params.get(dim.key) for r in done]
        scores = pd.Series(measured, dtype=float)
        if len(done) < 2 or len({setting_text(v) for v in values}) < 2 or scores.std() == 0:
            continue
        if dim.kind in ("range", "log_range"):
            rho = pd.Series(values, dtype=float).corr(scores, method="spearman")
            strength = abs(float(rho)) if not math.isnan(rho) else 0.0
        else:
            labels = pd.Series([setting_text(v) for v in values])
            means = scores.groupby(labels).transform("mean")
            total = float(((scores - scores.mean()) ** 2).sum())
            strength = float(np.sqrt(((means - scores.mean()) ** 2).sum() / total))
        out.append((dim, strength))
    return sorted(out, key=lambda x: -x[1])


def plot_influence(rows: Sequence[Row], ranked: Sequence[tuple[Dimension, float]], path: Path,
                   top: int = 3) -> Path | None:
    """Score against the ``top`` most influential hyperparameters (one panel each)."""
    if not ranked:
        return None
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    done, measured, name = _measured(rows)
    chosen = ranked[:top]
    fig = Figure(figsize=(4.2 * len(chosen), 3.8))
    axes = fig.subplots(1, len(chosen), squeeze=False)[0]
    for ax, (dim, strength) in zip(axes, chosen):
        values = [r.params.get(dim.key) for r in done]
        scores = measured
        if dim.kind in ("range", "log_range"):
            ax.scatter(values, scores, s=18)
            if dim.kind == "log_range":
                ax.set_xscale("log")
        else:
            labels = list(dim.values)
            xs = [labels.index(setting_text(v)) if setting_text(v) in labels else -1 for v in values]
            ax.scatter(xs, scores, s=18)
            ax.set_xticks(range(len(labels)), labels, rotation=30, fontsize=8)
        ax.set_xlabel(dim.key)
        ax.set_title(f"influence {strength:.2f}", fontsize=9)
        ax.set_ylabel(name)
    fig.suptitle(f"sweep {name} against the most influential hyperparameters")
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: fig.savefig(tmp, format=path.suffix.lstrip("."), dpi=110,
                                               bbox_inches="tight"))
    return path
