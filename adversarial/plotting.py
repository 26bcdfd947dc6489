"""Trajectory plots for plugins: panels of signals and actions, the spec's thresholds, units.

:meth:`adversarial.system.System.plot_trajectory` draws :func:`default_panels` (one panel per
signal, one per action component) with :func:`plot_runs`; a plugin groups its own panels
(a follower's and a leader's speed on one axis) and calls the same function. Either way the
plot shows what the report needs to be read: every run in its own colour, the thresholds the
spec puts on each signal (:func:`spec_thresholds`, the allowed band shaded), the action boxes,
and the declared units, time included (``System.time_unit``).

Example:
    >>> from stl import parse_spec
    >>> [(t.signal, t.value, t.allowed) for t in spec_thresholds(parse_spec(
    ...     "require r: G(abs(theta) <= 0.2 & x / 2 >= 1)"))]
    [('theta', -0.2, 'above'), ('theta', 0.2, 'below'), ('x', 2.0, 'above')]
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from stl.syntax import Abs, BinOp, Compare, Const, Expr, Neg, Node, Var

__all__ = ["Panel", "Threshold", "default_panels", "plot_runs", "spec_thresholds"]

_STYLES = ("-", "--", ":", "-.")


@dataclass(frozen=True)
class Panel:
    """One axis of a trajectory plot.

    Attributes:
        keys: what to draw: signal names, or action components as ``"ua_<name>"`` (defender) and
            ``"ue_<name>"`` (attacker), the column names of the scenario CSVs. Several keys
            share the axis, told apart by line style (solid, dashed, dotted, dash-dot).
        label: the y label (the unit is appended).
        unit: the unit shown in the label (``""``: none).
        box: ``(low, high)`` drawn as dotted limits (an action box), or ``None``.
        legend: names of the keys' line styles, shown in a legend of the axis (``()``: the
            keys themselves, when there are several).
    """

    keys: tuple[str, ...]
    label: str
    unit: str = ""
    box: tuple[float, float] | None = None
    legend: tuple[str, ...] = ()


@dataclass(frozen=True)
class Threshold:
    """A constant bound the spec puts on one signal: the spec allows values on side ``allowed``
    (``"above"`` or ``"below"``) of ``value``, in ``requirement``."""

    signal: str
    value: float
    allowed: str
    requirement: str


def default_panels(system: Any) -> list[Panel]:
    """One :class:`Panel` per declared signal and per action component of ``system``."""
    panels = [Panel((s.name,), s.name, s.unit) for s in system.signals]
    for prefix, who, space in (("ua", "defender", system.defender_action),
                               ("ue", "attacker", system.attacker_action)):
        units = tuple(space.units) + ("",) * space.dim
        for i, name in enumerate(space.names):
            panels.append(Panel((f"{prefix}_{name}",), f"{name} ({who})", units[i],
                                (space.low[i], space.high[i])))
    return panels


# --- thresholds of a spec -----------------------------------------------------------------


def _nodes(node: Node) -> Iterator[Node]:
    yield node
    for f in dataclasses.fields(node):
        child = getattr(node, f.name)
        if isinstance(child, Node):
            yield from _nodes(child)


def _affine(e: Expr) -> tuple[dict[str, float], float] | None:
    """``e`` as ``(coefficients, constant)`` if it is affine in its signals, else ``None``."""
    if isinstance(e, Const):
        return {}, float(e.value)
    if isinstance(e, Var):
        return {e.name: 1.0}, 0.0
    if isinstance(e, Neg):
        inner = _affine(e.arg)
        return None if inner is None else ({k: -c for k, c in inner[0].items()}, -inner[1])
    if not isinstance(e, BinOp):
        return None
    left, right = _affine(e.left), _affine(e.right)
    if left is None or right is None:
        return None
    if e.op in ("+", "-"):
        sign = 1.0 if e.op == "+" else -1.0
        coef = dict(left[0])
        for k, c in right[0].items():
            coef[k] = coef.get(k, 0.0) + sign * c
        return coef, left[1] + sign * right[1]
    if e.op == "*" and not (left[0] and right[0]):
        (coef, b), k = (left, right[1]) if not right[0] else (right, left[1])
        return {n: c * k for n, c in coef.items()}, b * k
    if e.op == "/" and not right[0] and right[1] != 0:
        return {n: c / right[1] for n, c in left[0].items()}, left[1] / right[1]
    return None


def _one_signal(a: tuple[dict[str, float], float] | None) -> tuple[str, float, float] | None:
    if a is None:
        return None
    coef = {k: c for k, c in a[0].items() if c != 0}
    if len(coef) != 1:
        return None
    (name, c), = coef.items()
    return name, c, a[1]


def _abs_form(e: Expr) -> tuple[float, Expr, float] | None:
    """``e`` as ``(k, inner, c)`` with ``e = k * abs(inner) + c`` (``k != 0``), else ``None``.

    Covers an absolute value scaled, shifted or negated by constants: ``abs(theta) / 1.5``,
    ``2 - 3 * abs(x - 1)``.
    """
    if isinstance(e, Abs):
        return 1.0, e.arg, 0.0
    if isinstance(e, Neg):
        inner = _abs_form(e.arg)
        return None if inner is None else (-inner[0], inner[1], -inner[2])
    if not isinstance(e, BinOp):
        return None
    left, right = _affine(e.left), _affine(e.right)
    const_left = left is not None and not left[0]
    const_right = right is not None and not right[0]
    if e.op in ("+", "-") and (const_left or const_right):
        if const_right:
            form = _abs_form(e.left)
            sign = 1.0 if e.op == "+" else -1.0
            return None if form is None else (form[0], form[1], form[2] + sign * right[1])
        form = _abs_form(e.right)
        sign = 1.0 if e.op == "+" else -1.0
        return None if form is None else (sign * form[0], form[1], left[1] + sign * form[2])
    if e.op == "*" and (const_left or const_right):
        k, form = (right[1], _abs_form(e.left)) if const_right else (left[1], _abs_form(e.right))
        return None if form is None or k == 0 else (k * form[0], form[1], k * form[2])
    if e.op == "/" and const_right and right[1] != 0:
        form = _abs_form(e.left)
        return None if form is None else (form[0] / right[1], form[1], form[2] / right[1])
    return None


def _from_compare(node: Compare, requirement: str) -> list[Threshold]:
    op, left, right = node.op, node.left, node.right
    if op in (">", ">="):  # as "<=": small <= large
        left, right, op = right, left, "<=" if op == ">=" else "<"
    if op not in ("<", "<="):
        return []
    form = _abs_form(BinOp("-", left, right))
    if form is not None:
        k, inner, c = form  # k abs(a x + b) + c <= 0
        one = _one_signal(_affine(inner))
        if one is None:
            return []
        name, a, b = one
        bound = -c / k
        roots = sorted(((-bound - b) / a, (bound - b) / a))
        # abs(.) <= bound (k > 0) allows the band between the roots; abs(.) >= bound the outside.
        sides = ("above", "below") if k > 0 else ("below", "above")
        return [Threshold(name, r, side, requirement) for r, side in zip(roots, sides)]
    one = _one_signal(_affine(BinOp("-", left, right)))
    if one is None:
        return []
    name, a, b = one  # a x + b <= 0
    return [Threshold(name, -b / a, "below" if a > 0 else "above", requirement)]


def spec_thresholds(spec: Any) -> list[Threshold]:
    """Every constant bound the spec's comparisons put on a single signal, in spec order.

    A comparison counts when it is affine in one signal (``d / 10 >= 0.2``, ``2 * x - 1 < y0``
    with ``y0`` a parameter) or bounds the absolute value of one (``abs(theta) <= 0.2``);
    comparisons between signals are skipped. What surrounds the comparison (``G``, ``&``,
    ``->``) is ignored: a threshold is drawn, not a verdict.
    """
    out: list[Threshold] = []
    for req in spec.requirements:
        for node in _nodes(req.formula):
            if isinstance(node, Compare):
                for t in _from_compare(node, req.name):
                    if t not in out:
                        out.append(t)
    return out


# --- drawing ------------------------------------------------------------------------------


def _series(system: Any, run: Mapping[str, Any], key: str) -> tuple[str, np.ndarray] | None:
    """``("signal" | "action", values)`` for ``key`` in ``run``, or ``None`` if it has none."""
    for prefix, field_, space in (("ua_", "u_a", system.defender_action),
                                  ("ue_", "u_e", system.attacker_action)):
        if key.startswith(prefix) and key[len(prefix):] in space.names and field_ in run:
            return "action", np.asarray(run[field_])[:, space.names.index(key[len(prefix):])]
    if key in run:
        return "signal", np.asarray(run[key])
    return None


def plot_runs(
    figure: Any,
    time: Any,
    runs: Mapping[str, Mapping[str, Any]],
    panels: Sequence[Panel],
    system: Any,
    *,
    thresholds: Sequence[Threshold] = (),
    time_unit: str | None = None,
) -> list[Any]:
    """Draw ``runs`` on ``figure``, one axis per panel, and return the axes.

    Args:
        figure: an empty matplotlib figure.
        time: ``[T]`` time stamps; actions (``[T-1, dim]``) are drawn as steps held over each
            sample interval.
        runs: label -> arrays by name, as :meth:`System.plot_trajectory` receives them.
        panels: what each axis shows (see :class:`Panel`, :func:`default_panels`).
        system: supplies the action names (for ``ua_``/``ue_`` keys) and ``time_unit``.
        thresholds: drawn on the panels of their signal (see :func:`spec_thresholds`): a
            dotted line each, the allowed band shaded where a lower and an upper bound meet.
        time_unit: the x label's unit (default: ``system.time_unit``, else seconds).

    Example:
        >>> import torch
        >>> from matplotlib.figure import Figure
        >>> from adversarial.system import ActionSpace, Signal
        >>> class Sys:
        ...     signals = (Signal("x", "m"),)
        ...     defender_action = ActionSpace(("a",), (-1.0,), (1.0,), ("N",))
        ...     attacker_action = ActionSpace(("w",), (0.0,), (1.0,))
        ...     time_unit = "min"
        >>> runs = {"pd": {"x": np.zeros(3), "u_a": np.zeros((2, 1)), "u_e": np.ones((2, 1))}}
        >>> axes = plot_runs(Figure(), np.arange(3.0), runs, default_panels(Sys()), Sys())
        >>> [ax.get_ylabel() for ax in axes], axes[-1].get_xlabel()
        (['x [m]', 'a (defender) [N]', 'w (attacker)'], 'time [min]')
    """
    time = np.asarray(time)
    from matplotlib.lines import Line2D

    unit = time_unit if time_unit is not None else getattr(system, "time_unit", "s")
    axes = figure.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, panel in zip(axes, panels):
        for i, (label, run) in enumerate(runs.items()):
            for j, key in enumerate(panel.keys):
                found = _series(system, run, key)
                if found is None:
                    continue
                kind, y = found
                style = dict(color=f"C{i}", linestyle=_STYLES[j % len(_STYLES)], label=label)
                if kind == "action":
                    ax.step(time[: len(y)], y, where="post", **style)
                else:
                    ax.plot(time[: len(y)], y, **style)
        _draw_thresholds(ax, [t for t in thresholds if t.signal in panel.keys])
        if panel.box is not None:
            lo, hi = panel.box
            for v in panel.box:
                ax.axhline(v, color="grey", linestyle=":", linewidth=0.8)
            margin = 0.1 * (hi - lo)
            ax.set_ylim(lo - margin, hi + margin)
        ax.set_ylabel(f"{panel.label} [{panel.unit}]" if panel.unit else panel.label)
        ax.grid(alpha=0.3)
        if len(panel.keys) > 1:
            names = panel.legend or panel.keys
            ax.legend(handles=[Line2D([], [], color="grey", linestyle=_STYLES[j % len(_STYLES)], label=n)
                               for j, n in enumerate(names)], loc="best", fontsize="small")
    if len(axes):
        # One entry per run (not per line: a panel of several keys draws each run several
        # times), beside the first panel's legend of line styles if it has one.
        styles = axes[0].get_legend()
        if styles is not None:
            axes[0].add_artist(styles)
        axes[0].legend(handles=[Line2D([], [], color=f"C{i}", label=label) for i, label in enumerate(runs)],
                       loc="upper left" if styles is not None else "best", fontsize="small")
        axes[-1].set_xlabel(f"time [{unit}]")
    return list(axes)


def _draw_thresholds(ax: Any, thresholds: Sequence[Threshold]) -> None:
    for t in thresholds:
        ax.axhline(t.value, color="tab:red", linestyle=":", linewidth=1.0)
    lows = [t.value for t in thresholds if t.allowed == "above"]
    highs = [t.value for t in thresholds if t.allowed == "below"]
    if lows and highs and max(lows) < min(highs):
        ax.axhspan(max(lows), min(highs), color="tab:green", alpha=0.12, label="allowed by the spec")
