"""The run's report: ``report.json``, ``report.md``, ``plots/*.png`` and ``scenarios/*.csv``.

Every file is written atomically (a temporary file in the same folder, then ``os.replace``), so
a reader never sees half a report. Plots use matplotlib's Agg backend.

``report.json``::

    {"plugin": str, "train_seconds": float, "iterations": int,
     "evaluation": [{"controller", "environment", "test_set", "requirement",
                     "satisfied_fraction", "robustness_mean", "robustness_min"}, ...],
     "certification": {"viable": int, "lost": int, "undetermined": int},
     "falsification": [{"controller", "environment", "lost_states", "requirements",
                        "falsified_fraction"}, ...],
     "attacker_strength": [{"controller", "states", "attacker", "network", "own",
                            "best_scripted", "scripted", "at_least_as_strong"}, ...],
     "scenarios": [{"controller", "rank", "state_index", "robustness", "violated",
                    "requirements": {name: robustness}, "why", "best_other",
                    "best_other_robustness", "file"}, ...],
     "scenario_spec": "scenarios/spec.stl" (or null without scenarios),
     "plots": [relative paths]}

Scenario CSVs have a ``time`` column, one column per signal, and one per action component
(``ua_<name>``, ``ue_<name>``); actions are held between samples, so the last row repeats the
final action. ``scenarios/spec.stl`` is the spec as the report evaluated it (each requirement
under ``G`` over the whole trace, parameters substituted), so ``stl check scenarios/spec.stl
scenarios/FILE.csv`` prints each scenario's verdict and per-requirement robustness exactly as
``report.json`` lists them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from adversarial.evaluation import ATTACKER, DEFENDER, Evaluation
from adversarial.system import System, Verdict
from adversarial.training import collapsed
from stl._output import atomic_write, atomic_write_text

__all__ = ["REPORT_JSON", "REPORT_MD", "SCENARIO_SPEC", "evaluated_spec", "satisfaction_tables",
           "worst_case_tables", "write_report"]

REPORT_JSON, REPORT_MD, SCENARIO_SPEC = "report.json", "report.md", "scenarios/spec.stl"


def evaluated_spec(spec: Any) -> str:
    """The text of the spec as evaluation scores it: ``G(requirement)`` over the whole trace, at
    time 0, each requirement with its weight and the parameters substituted.

    Example:
        >>> from stl import parse_spec
        >>> text = evaluated_spec(parse_spec("param m = 2\\nrequire gap: G[0, 1](d >= m) weight 3"))
        >>> text.splitlines()[-1]
        'require gap: G(G[0, 1](d >= 2)) weight 3.0'
    """
    lines = ["# The spec as the report evaluated it: each requirement over the whole trace (G at",
             "# time 0, parameters substituted). `stl check scenarios/spec.stl scenarios/FILE.csv`",
             "# prints the verdict and robustness report.json gives for that scenario."]
    lines += [f"require {req.name}: G({req.formula}) weight {float(req.weight)!r}"
              for req in spec.requirements]
    return "\n".join(lines) + "\n"


def _atomic_savefig(figure: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: figure.savefig(tmp, format=path.suffix.lstrip("."), dpi=110,
                                                  bbox_inches="tight"))


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return "inf" if value > 0 else ("-inf" if value < 0 else "nan")
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def _figure(**kw: Any) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure(**kw)


def _run_arrays(system: System, states: Any, u_a: Any, u_e: Any) -> dict[str, np.ndarray]:
    signals = system.signal_values(states.unsqueeze(0))
    out = {k: v[0].detach().cpu().numpy() for k, v in signals.items()}
    out["u_a"] = u_a.detach().cpu().numpy()
    out["u_e"] = u_e.detach().cpu().numpy()
    return out


def _scenario_csv(system: System, time: np.ndarray, run: Mapping[str, np.ndarray]) -> str:
    names = list(system.signal_names())
    ua = np.vstack([run["u_a"], run["u_a"][-1:]]) if len(run["u_a"]) else np.zeros((len(time), 0))
    ue = np.vstack([run["u_e"], run["u_e"][-1:]]) if len(run["u_e"]) else np.zeros((len(time), 0))
    header = ["time", *names, *(f"ua_{n}" for n in system.defender_action.names),
              *(f"ue_{n}" for n in system.attacker_action.names)]
    cols = np.column_stack([time, *(run[n] for n in names), ua, ue])
    lines = [",".join(header)] + [",".join(f"{x:.17g}" for x in row) for row in cols]
    return "\n".join(lines) + "\n"


def _plot_state(ev: Evaluation) -> int:
    viable = np.flatnonzero(ev.codes == Verdict.VIABLE)
    return int(viable[0]) if len(viable) else 0


def _trajectory_plot(system: System, ev: Evaluation, path: Path) -> None:
    idx = _plot_state(ev)
    runs = {}
    for ctrl in ev.controllers:
        r = ev.pairs[ctrl, ATTACKER].rollout
        runs[ctrl] = _run_arrays(system, r.states[idx], r.u_a[idx], r.u_e[idx])
    n_panels = len(system.signals) + system.defender_action.dim + system.attacker_action.dim
    fig = _figure(figsize=(8, 1.8 * n_panels + 1))
    system.plot_trajectory(fig, ev.time, runs, ev.spec)
    fig.set_size_inches(8, 1.8 * max(len(fig.axes), 1) + 1)  # the plugin chose the panels
    fig.suptitle(f"{system.name}: controllers against the trained attacker, test state {idx}")
    _atomic_savefig(fig, path)


_CERT_COLOURS = {Verdict.VIABLE: ("viable", "tab:green"), Verdict.LOST: ("lost", "tab:red"),
                 Verdict.UNDETERMINED: ("undetermined", "tab:gray")}


def _scatter_plots(ev: Evaluation, plots: Path) -> list[Path]:
    out = []
    baselines = [c for c in ev.controllers if c != DEFENDER]
    if not baselines:
        return out
    for req in ev.pairs[DEFENDER, ATTACKER].robustness:
        fig = _figure(figsize=(4.5 * len(baselines), 4.5))
        # One y quantity (the defender's robustness) in every panel: shared, labelled once.
        axes = fig.subplots(1, len(baselines), squeeze=False, sharey=True)[0]
        y = ev.pairs[DEFENDER, ATTACKER].robustness[req]
        for ax, base in zip(axes, baselines):
            x = ev.pairs[base, ATTACKER].robustness[req]
            for code, (label, colour) in _CERT_COLOURS.items():
                mask = ev.codes == code
                if mask.any():
                    ax.scatter(x[mask], y[mask], s=6, c=colour, label=f"{label} ({mask.sum()})")
            finite = np.concatenate([x[np.isfinite(x)], y[np.isfinite(y)]])
            if finite.size:
                lo, hi = finite.min(), finite.max()
                ax.plot([lo, hi], [lo, hi], "k:", lw=0.8)
            ax.axhline(0, color="k", lw=0.5)
            ax.axvline(0, color="k", lw=0.5)
            ax.set_xlabel(f"{base} robustness")
            if ax is axes[0]:
                ax.set_ylabel("defender robustness")
            ax.set_title(f"{req}, against the attacker")
            ax.legend(loc="best", fontsize=7)
        path = plots / f"scatter_{req}.png"
        _atomic_savefig(fig, path)
        out.append(path)
    return out


def _training_plot(metrics: Sequence[Mapping[str, Any]], path: Path) -> None:
    fig = _figure(figsize=(8, 4))
    ax = fig.subplots()
    it = [m["iteration"] for m in metrics]
    att = [(m["iteration"], m["J_attacker"]) for m in metrics if m.get("J_attacker") is not None]
    if att:
        ax.plot(*zip(*att), label="J (attacker phase)")
    ax.plot(it, [m["J_defender"] for m in metrics], label="J (defender phase)")
    ax.set_xlabel("iteration")
    ax.set_ylabel("J")
    twin = ax.twinx()
    twin.plot(it, [m["satisfied"] for m in metrics], color="tab:green", alpha=0.6, label="satisfied")
    twin.set_ylabel("satisfied fraction")
    twin.set_ylim(-0.02, 1.02)
    lines = ax.get_legend_handles_labels()
    more = twin.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], loc="best")
    _atomic_savefig(fig, path)


def _set_size(counts: Mapping[str, int], test_set: str) -> int | None:
    """How many test states ``test_set`` holds, from the certification counts."""
    if test_set == "not lost" and counts:
        return counts.get("viable", 0) + counts.get("undetermined", 0)
    return counts.get(test_set)


def worst_case_tables(report: Mapping[str, Any]) -> list[tuple[str, list[str], list[list[str]]]]:
    """Per test set, controllers x requirements -> the *worst* satisfied fraction over every
    environment, as ``(title, header, body)``; the plugin's reported requirements (e.g. one per
    gap of a platoon) included. ``report.md`` leads with them, the terminal prints them.

    Example:
        >>> rows = [{"controller": "pid", "environment": e, "test_set": "all", "requirement": "p",
        ...          "satisfied_fraction": f} for e, f in (("push", 0.5), ("pull", 0.25))]
        >>> worst_case_tables({"evaluation": rows, "certification": {}})
        [("worst satisfied fraction over the environments, test set 'all'", ['controller', 'p'], [['pid', '0.250']])]
    """
    rows = report["evaluation"]
    reqs = list(dict.fromkeys(r["requirement"] for r in rows))
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    worst: dict[tuple, float] = {}
    for r in rows:
        key = (r["test_set"], r["controller"], r["requirement"])
        worst[key] = min(worst.get(key, 1.0), r["satisfied_fraction"])
    counts = report.get("certification") or {}
    tables = []
    for test_set in dict.fromkeys(r["test_set"] for r in rows):
        n = _set_size(counts, test_set)
        title = (f"worst satisfied fraction over the environments, test set '{test_set}'"
                 + (f" ({n} states)" if n else ""))
        body = [[c] + ["-" if (test_set, c, q) not in worst else f"{worst[test_set, c, q]:.3f}"
                       for q in reqs] for c in ctrls]
        tables.append((title, ["controller", *reqs], body))
    return tables


def satisfaction_tables(report: Mapping[str, Any]) -> list[tuple[str, list[str], list[list[str]]]]:
    """The per-environment tables: per (requirement, test set), controllers x environments ->
    satisfied fraction, as ``(title, header, body)``, for the spec's requirements (the plugin's
    reported ones are in :func:`worst_case_tables` and in the full rows).

    Example:
        >>> rows = [{"controller": "pid", "environment": "push", "test_set": "all",
        ...          "requirement": "p", "satisfied_fraction": 0.5}]
        >>> satisfaction_tables({"evaluation": rows, "certification": {}})
        [("p: satisfied fraction, test set 'all'", ['controller', 'push'], [['pid', '0.500']])]
    """
    rows = report["evaluation"]
    envs = list(dict.fromkeys(r["environment"] for r in rows))
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    cell = {(r["requirement"], r["test_set"], r["controller"], r["environment"]):
            r["satisfied_fraction"] for r in rows}
    counts = report.get("certification") or {}
    tables = []
    reported = set(report.get("reported_requirements") or ())
    for req, test_set in dict.fromkeys((r["requirement"], r["test_set"]) for r in rows):
        if req in reported:
            continue
        n = _set_size(counts, test_set)
        title = f"{req}: satisfied fraction, test set '{test_set}'" + (f" ({n} states)" if n else "")
        body = [[c] + ["-" if cell.get((req, test_set, c, e)) is None
                       else f"{cell[req, test_set, c, e]:.3f}" for e in envs] for c in ctrls]
        tables.append((title, ["controller", *envs], body))
    return tables


def _markdown(report: Mapping[str, Any]) -> str:
    out = [f"# Report: {report['plugin']}", "",
           f"- iterations: {report['iterations']}",
           f"- training time: {report['train_seconds']:.1f} s",
           *(f"- **warning**: {w}" for w in report.get("training_warnings", ())), ""]
    cert = report["certification"]
    out += ["## Certification of the test states", "",
            "| viable | lost | undetermined |", "|---:|---:|---:|",
            f"| {cert['viable']} | {cert['lost']} | {cert['undetermined']} |", ""]
    out += ["## Satisfied fraction", "",
            "Share of the test states in which G(requirement) holds over the whole trajectory "
            "(robustness >= 0, as `stl check`). First the worst case over every environment, per "
            "controller (rows) and requirement (columns)"
            + (f"; {', '.join(report['reported_requirements'])} are reported by the plugin "
               "(never trained on)" if report.get("reported_requirements") else "")
            + "; then per environment (columns).", ""]
    out += _markdown_tables(worst_case_tables(report) + satisfaction_tables(report))
    out += ["## Evaluation (every row)", "",
            "Robustness of G(requirement) over each whole test trajectory; satisfied means >= 0 "
            "(as `stl check`).", "",
            "| controller | environment | test set | requirement | satisfied | mean | min |",
            "|---|---|---|---|---:|---:|---:|"]
    for r in report["evaluation"]:
        out.append(f"| {r['controller']} | {r['environment']} | {r['test_set']} | {r['requirement']} "
                   f"| {r['satisfied_fraction']:.3f} | {_fmt(r['robustness_mean'])} "
                   f"| {_fmt(r['robustness_min'])} |")
    if report.get("attacker_strength"):
        strength = report["attacker_strength"]
        refined = any(r.get("network") is not None for r in strength)
        out += ["", "## Attacker strength", "",
                "Share of all test states in which the attacker makes the controller violate a "
                "requirement the certificate covers, beside the best scripted environment's: a "
                "weaker attacker is a weak test generator."
                + (" The attacker is its members, then a local search from their most violating "
                   "scenario of every state they did not falsify (*own search*), and, where the "
                   "run asks for it, from every scripted environment's (`eval_refine_steps`, "
                   "`eval_refine_from_scripted`); *members* is the share before any search. The "
                   "verdict compares the own search with the scripts: a search seeded with them "
                   "would beat them by construction." if refined else ""), "",
                "| controller | attacker |" + (" own search | members |" if refined else "")
                + " best scripted | verdict |",
                "|---|---:|" + ("---:|---:|" if refined else "") + "---|---|"]
        for r in strength:
            scripted = "-" if r["best_scripted"] is None else f"{r['best_scripted']} {r['scripted']:.3f}"
            verdict = "at least as strong" if r["at_least_as_strong"] else "**weaker**"
            stages = "" if not refined else "".join(
                " - |" if r.get(k) is None else f" {r[k]:.3f} |" for k in ("own", "network"))
            out.append(f"| {r['controller']} | {r['attacker']:.3f} |{stages} {scripted} | {verdict} |")
    if report.get("paired"):
        out += _paired_markdown(report["paired"])
    if report["falsification"]:
        out += ["", "## Falsification on lost states", "",
                "Share of the lost test states in which the environment violates a requirement "
                "the certificate covers"
                + _covered(report["falsification"][0].get("requirements")) + ".", "",
                "| controller | environment | lost states | falsified |", "|---|---|---:|---:|"]
        for r in report["falsification"]:
            out.append(f"| {r['controller']} | {r['environment']} | {r['lost_states']} "
                       f"| {r['falsified_fraction']:.3f} |")
    if report["scenarios"]:
        out += ["", "## Scenarios that tell the controllers apart (against the attacker)", "",
                "Per controller, first the test states it violates while another controller "
                "satisfies them (largest margin of the best other controller first), then the "
                "states where it falls furthest behind the best other controller (with no other "
                "controller: its most violating states). Robustness: the "
                "weighted mean over the requirements. Re-check a trace with "
                f"`stl check {report.get('scenario_spec') or 'SPEC'} FILE.csv`: the same verdict "
                "and per-requirement robustness.", "",
                "| controller | rank | test state | robustness | violated | why | best other (robustness) "
                "| trace |",
                "|---|---:|---:|---:|---|---|---|---|"]
        for s in report["scenarios"]:
            other = "-" if s.get("best_other") is None else \
                f"{s['best_other']} ({_fmt(s['best_other_robustness'])})"
            out.append(f"| {s['controller']} | {s['rank']} | {s['state_index']} | "
                       f"{_fmt(s['robustness'])} | {', '.join(s['violated']) or '-'} | "
                       f"{s.get('why', '')} | {other} | {s['file']} |")
    out += ["", "## Plots", ""] + [f"![{p}]({p})" for p in report["plots"]]
    return "\n".join(out) + "\n"


def split_cell(row: Mapping[str, Any]) -> str:
    """One paired row as ``+a -b``, with `` *`` where its McNemar p-value is below 0.05.

    Example:
        >>> split_cell({"defender_only": 9, "baseline_only": 0, "p_value": 0.004})
        '+9 -0 *'
    """
    return f"+{row['defender_only']} -{row['baseline_only']}" + (" *" if row["p_value"] < 0.05 else "")


def paired_tables(report: Mapping[str, Any]) -> list[tuple[str, list[str], list[list[str]]]]:
    """Per (requirement, test set), baselines x environments -> ``+a -b`` (states only the
    defender keeps, states only the baseline keeps), ``*`` where the exact McNemar p-value is
    below 0.05, as ``(title, header, body)``.

    Example:
        >>> rows = [{"baseline": "pid", "environment": "push", "test_set": "all",
        ...          "requirement": "p", "defender_only": 4, "baseline_only": 1, "p_value": 0.375}]
        >>> paired_tables({"paired": rows})
        [("p: states only the defender keeps / only the baseline keeps, test set 'all'", ['baseline', 'push'], [['pid', '+4 -1']])]
    """
    rows = report.get("paired") or []
    envs = list(dict.fromkeys(r["environment"] for r in rows))
    bases = list(dict.fromkeys(r["baseline"] for r in rows))
    cell = {(r["requirement"], r["test_set"], r["baseline"], r["environment"]): r for r in rows}
    tables = []
    for req, test_set in dict.fromkeys((r["requirement"], r["test_set"]) for r in rows):
        title = f"{req}: states only the defender keeps / only the baseline keeps, test set '{test_set}'"
        body = []
        for b in bases:
            line = [b]
            for e in envs:
                r = cell.get((req, test_set, b, e))
                line.append("-" if r is None else split_cell(r))
            body.append(line)
        tables.append((title, ["baseline", *envs], body))
    return tables


def _paired_markdown(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    out = ["", "## The defender against each baseline, state by state", "",
           "Per environment and requirement: `+a` states the defender satisfies and the baseline "
           "violates, `-b` the reverse; `*` where the exact two-sided McNemar test finds the split "
           "unlikely for a fair coin (p < 0.05). Satisfied fractions differ by `(a - b) / N`; a few "
           "states either way with no `*` is a difference the test set cannot tell from chance. "
           "Against the attacker each controller meets its own adapted attacker.", ""]
    return (out + _markdown_tables(paired_tables({"paired": rows})))[:-1]


def _markdown_tables(tables: Sequence[tuple[str, list[str], list[list[str]]]]) -> list[str]:
    """``(title, header, body)`` tables as markdown lines, each followed by a blank line."""
    out: list[str] = []
    for title, header, body in tables:
        out += [f"**{title}**", "", "| " + " | ".join(header) + " |",
                "|---|" + "---:|" * (len(header) - 1)]
        out += ["| " + " | ".join(row) + " |" for row in body] + [""]
    return out


def _covered(names: Any) -> str:
    return f" ({', '.join(f'`{n}`' for n in names)})" if names else ""


def _fmt(x: Any) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def write_report(
    run_dir: str | Path,
    system: System,
    evaluation: Evaluation,
    *,
    train_seconds: float,
    iterations: int,
    metrics: Sequence[Mapping[str, Any]] = (),
    plots: bool = True,
) -> dict[str, Any]:
    """Write the report files into ``run_dir`` and return the report (the JSON content).

    Args:
        run_dir: the run directory (created if missing).
        system: the plugin instance (signals, plotting).
        evaluation: from :func:`adversarial.evaluation.evaluate`.
        train_seconds, iterations: from training.
        metrics: the ``metrics.jsonl`` records (for the training curves).
        plots: draw the PNG plots (tests may turn them off for speed).

    Returns:
        the report dict, as written to ``report.json``.
    """
    run_dir = Path(run_dir)
    ev = evaluation
    scenarios = []
    for s in ev.scenarios:
        r = ev.pairs[s["controller"], ATTACKER].rollout
        i = s["state_index"]
        name = f"scenarios/{s['controller']}-{s['rank']}.csv"
        run = _run_arrays(system, r.states[i], r.u_a[i], r.u_e[i])
        atomic_write_text(run_dir / name, _scenario_csv(system, ev.time, run))
        scenarios.append({**s, "file": name})
    if scenarios and ev.spec is not None:
        atomic_write_text(run_dir / SCENARIO_SPEC, evaluated_spec(ev.spec))
    plot_files: list[Path] = []
    if plots:
        pdir = run_dir / "plots"
        _trajectory_plot(system, ev, pdir / "trajectory.png")
        plot_files.append(pdir / "trajectory.png")
        plot_files += _scatter_plots(ev, pdir)
        if metrics:
            _training_plot(metrics, pdir / "training.png")
            plot_files.append(pdir / "training.png")
    report = {
        "plugin": system.name,
        "train_seconds": float(train_seconds),
        "iterations": int(iterations),
        "evaluation": ev.rows,
        "certification": ev.certification,
        "reported_requirements": list(ev.reported),
        "falsification": ev.falsification,
        "attacker_strength": ev.attacker_strength(),
        "paired": ev.paired(),
        "scenarios": scenarios,
        "scenario_spec": SCENARIO_SPEC if scenarios and ev.spec is not None else None,
        "plots": [str(p.relative_to(run_dir)) for p in plot_files],
        "training_warnings": [w for w in (collapsed(metrics),) if w],
    }
    report = _json_safe(report)
    atomic_write_text(run_dir / REPORT_JSON, json.dumps(report, indent=2) + "\n")
    atomic_write_text(run_dir / REPORT_MD, _markdown(report))
    return report
