"""Plots for ``stl check --plot``: the signals a spec uses and each robustness signal.

Private to the command line; imported only when a plot is asked for, because importing
matplotlib takes longer than the whole check of a small trace.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stl import syntax as S
from stl._output import atomic_write, short
from stl.errors import STLError

if TYPE_CHECKING:  # pragma: no cover
    from stl.traces import Trace

__all__ = ["check_options", "plot_check"]

_OK = "#2a9d5c"
_BAD = "#d62728"
_LINE = "#1f4e79"
_LIMIT = "#7f7f7f"


def _format(path: str) -> str:
    """The file format a plot path asks for (its suffix; ``png`` without one)."""
    return Path(path).suffix[1:].lower() or "png"


def check_options(path: str, units: Mapping[str, str]) -> None:
    """Refuse, before any work, a plot format matplotlib cannot write and unit labels it
    cannot draw (a ``$...$`` that is not valid mathtext).

    Raises:
        STLError: naming the option and what would be accepted.

    Example:
        >>> check_options("p.xyz", {})
        Traceback (most recent call last):
          ...
        stl.errors.STLError: --plot p.xyz: matplotlib cannot write '.xyz' files; use one of .eps, .pdf, .png, .ps, .svg (or another matplotlib format)
        >>> check_options("p.png", {"d": "$m^$"})
        Traceback (most recent call last):
          ...
        stl.errors.STLError: --unit d: cannot draw the label '$m^$' (not valid mathtext: Expected ...)
    """
    from matplotlib import cbook
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.mathtext import MathTextParser

    fmt = _format(path)
    supported = FigureCanvasAgg(Figure()).get_supported_filetypes()
    if fmt not in supported:
        common = ", ".join(f".{f}" for f in ("eps", "pdf", "png", "ps", "svg"))
        raise STLError(
            f"--plot {path}: matplotlib cannot write '.{fmt}' files; use one of {common} "
            "(or another matplotlib format)"
        )
    parser = MathTextParser("path")
    for name, unit in units.items():
        if not cbook.is_math_text(unit):
            continue
        try:
            parser.parse(unit)
        except ValueError as err:
            # The last line says what was expected; keep it short, the label is in the message.
            reason = str(err).strip().splitlines()[-1] if str(err).strip() else "parse error"
            reason = reason.split("Exception: ", 1)[-1]
            reason = reason if len(reason) <= 80 else reason[:77] + "..."
            raise STLError(
                f"--unit {name}: cannot draw the label {unit!r} (not valid mathtext: {reason}; "
                "write a literal dollar sign as \\$)"
            ) from None


def plot_check(
    path: str,
    trace: Trace,
    results: Sequence[tuple[str, S.Formula, np.ndarray]],
    *,
    units: Mapping[str, str] | None = None,
    time_label: str = "time",
    inputs: Sequence[str] = (),
) -> None:
    """Draw the signals the requirements use and each robustness signal; save atomically.

    One panel per signal (in the trace's column order), with the constant thresholds it is
    compared against drawn as dashed lines; then one panel per requirement with its robustness
    ``[T]``, negative parts shaded red. For a requirement ``G[a,b](body)`` the signal panels
    also shade the samples where ``body`` fails, which is where to look in the signals.

    Args:
        path: output file; the format follows its suffix (``.png``, ``.pdf``, ``.svg``).
        trace: the trace checked (time ``[T]``).
        results: ``(name, formula, robustness [T])`` for each requirement.
        units: optional unit per signal name (and for ``"time"``), shown in the axis labels.
        time_label: the name of the time axis.
        inputs: files the plot must not overwrite (see :func:`stl._output.atomic_write`).

    Example:
        >>> import os, tempfile
        >>> from stl.parser import parse
        >>> from stl.traces import trace_from_arrays
        >>> tr = trace_from_arrays({"x": [0.0, 2.0, 4.0]}, dt=1.0)
        >>> phi = parse("x <= 3")
        >>> out = os.path.join(tempfile.mkdtemp(), "p.png")
        >>> plot_check(out, tr, [("phi", phi, 3.0 - tr.signals["x"])], units={"x": "m"})
        >>> os.path.getsize(out) > 0
        True
    """
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo"):
        matplotlib.use("Agg")  # never open a window from a command-line tool
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    units = dict(units or {})
    time = np.asarray(trace.time)
    used = {name for _, formula, _ in results for name in formula.signals}
    signals = [name for name in trace.names if name in used]
    body_fails = _body_failures(trace, results)

    npanels = max(1, len(signals) + len(results))
    fig, axes = plt.subplots(
        npanels, 1, sharex=True, squeeze=False, figsize=(10.0, 0.8 + 1.9 * npanels),
        layout="constrained",
    )
    axes = axes[:, 0]
    for ax, name in zip(axes, signals):
        ax.plot(*_envelope(time, trace.signals[name]), color=_LINE, lw=1.4)
        limits = _thresholds(name, [f for _, f, _ in results])
        for value in limits:
            ax.axhline(value, color=_LIMIT, lw=1.0, ls="--")
        lo, hi = ax.get_ylim()
        for value in limits:
            # Label each threshold inside the panel: under the line when it runs near the top.
            below = value > hi - 0.12 * (hi - lo)
            ax.annotate(_num(value), (1.0, value), xycoords=("axes fraction", "data"),
                        xytext=(-3, -2 if below else 2), textcoords="offset points", ha="right",
                        va="top" if below else "bottom", fontsize=8, color=_LIMIT)
        fails = [mask for req_name, mask in body_fails if name in _signals_of(results, req_name)]
        if fails:
            _shade(ax, time, np.logical_or.reduce(fails), alpha=0.18)
        ax.set_ylabel(_label(name, units.get(name)))
        ax.set_title(f"signal {name}", loc="left", fontsize=10)
    if body_fails and any(m.any() for _, m in body_fails) and signals:
        axes[0].legend(handles=[Patch(color=_BAD, alpha=0.3, label="the body of a G[a,b](...) requirement fails")],
                       loc="best", fontsize=8, framealpha=0.9)
    for ax, (name, formula, rho) in zip(axes[len(signals):], results):
        rho = np.asarray(rho, dtype=np.float64)
        _plot_robustness(ax, time, rho)
        rho0 = float(rho[0])
        ok = rho0 >= 0
        verdict = "satisfied" if ok else "VIOLATED"
        ax.set_title(f"{name}: {_shorten(str(formula))}    ρ = {_num(rho0)} at t = {_num(time[0])}: "
                     f"{verdict}", loc="left", fontsize=10, color=_OK if ok else _BAD)
        ax.set_ylabel(f"robustness\n{name}")
        if (rho < 0).any():
            ax.legend(handles=[Patch(color=_BAD, alpha=0.35, label="robustness < 0")],
                      loc="best", fontsize=8, framealpha=0.9)
    for ax in axes:
        ax.grid(True, alpha=0.3, lw=0.6)
        ax.margins(x=0)
    # Names from the trace are plain text; only a unit given with --unit may be mathtext.
    axes[-1].set_xlabel(_label(time_label.replace("$", r"\$"), units.get("time")))
    fig.suptitle(f"stl check  {trace.source}  ({len(trace)} samples)", x=0.01, ha="left", parse_math=False,
                 fontsize=11, fontweight="bold")

    fmt = _format(path)
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=110), inputs=inputs,
                     what="--plot")
    finally:
        plt.close(fig)


def _signals_of(results: Sequence[tuple[str, S.Formula, np.ndarray]], name: str) -> tuple[str, ...]:
    return next(f.signals for n, f, _ in results if n == name)


def _body_failures(
    trace: Trace, results: Sequence[tuple[str, S.Formula, np.ndarray]]
) -> list[tuple[str, np.ndarray]]:
    """``(requirement, mask [T])`` of the samples where the body of a top-level G fails."""
    out = []
    for name, formula, _ in results:
        if isinstance(formula, S.Always):
            body = np.asarray(formula.arg.robustness(trace.signals, trace.time))
            out.append((name, body < 0))
    return out


def _thresholds(signal: str, formulas: Sequence[S.Formula]) -> list[float]:
    """Constants that ``signal`` is compared with directly (``d >= 2``, ``10 > d``)."""
    values: set[float] = set()
    for formula in formulas:
        for node in formula.walk():
            if isinstance(node, S.Compare):
                for a, b in ((node.left, node.right), (node.right, node.left)):
                    if isinstance(a, S.Var) and a.name == signal and isinstance(b, S.Const):
                        if math.isfinite(b.value):
                            values.add(float(b.value))
    return sorted(values)


def _plot_robustness(ax, time: np.ndarray, rho: np.ndarray) -> None:
    # +-inf (an empty window) cannot be drawn: leave a gap there.
    t, shown = _envelope(time, np.where(np.isfinite(rho), rho, np.nan))
    ax.axhline(0.0, color="black", lw=0.8, ls="--")
    ax.plot(t, shown, color=_LINE, lw=1.4)
    ax.fill_between(t, shown, 0.0, where=shown >= 0, color=_OK, alpha=0.15, lw=0, interpolate=True)
    ax.fill_between(t, shown, 0.0, where=shown < 0, color=_BAD, alpha=0.35, lw=0, interpolate=True)
    _shade(ax, time, rho < 0, alpha=0.10)


_MAX_BUCKETS = 2000


def _envelope(time: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """At most ``2 * _MAX_BUCKETS`` points that keep every bucket's min and max.

    A million-sample line takes matplotlib many seconds to draw and is no clearer than its
    min/max envelope at screen resolution.
    """
    n = time.size
    if n <= 2 * _MAX_BUCKETS:
        return time, values
    starts = np.arange(0, n, -(-n // _MAX_BUCKETS))
    with np.errstate(invalid="ignore"):
        lo = np.fmin.reduceat(values, starts)
        hi = np.fmax.reduceat(values, starts)
    return np.repeat(time[starts], 2), np.column_stack([lo, hi]).ravel()


def _shade(ax, time: np.ndarray, mask: np.ndarray, *, alpha: float) -> None:
    """Shade, across the whole panel height, the runs of samples where ``mask`` holds.

    Each sample stands for the interval up to the next one, so that a single failing sample
    is still visible.
    """
    if not mask.any():
        return
    if mask.size > 2 * _MAX_BUCKETS:  # shade whole buckets that hold a failing sample
        starts = np.arange(0, mask.size, -(-mask.size // _MAX_BUCKETS))
        bucket = np.logical_or.reduceat(mask, starts)
        mask = np.repeat(bucket, np.diff(np.append(starts, mask.size)))
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)  # one past each run's last sample
    ends = np.append(time, time[-1])[stops]
    ranges = [(float(time[s]), float(e - time[s])) for s, e in zip(starts, ends)]
    # The bars span the axes height (axes coordinates), but matplotlib would still stretch
    # the data limits to [0, 1]: keep the limits the data asked for.
    ylim = ax.get_ylim()
    ax.broken_barh(ranges, (0, 1), transform=ax.get_xaxis_transform(), color=_BAD, alpha=alpha, lw=0)
    ax.set_ylim(ylim)


def _label(name: str, unit: str | None) -> str:
    return f"{name} [{unit}]" if unit else name


def _shorten(text: str, limit: int = 70) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _num(value: float) -> str:
    return short(value, 4, infinity="∞")
