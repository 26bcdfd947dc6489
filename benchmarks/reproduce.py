"""`make reproduce`: multi-seed studies of every built-in plugin, written into docs/results.md.

For each plugin this package ships (the ``adversarial.plugins`` entry points that live in this
repository), ``advsweep --plugin P --seeds K`` trains and evaluates the plugin's default recipe
over K seeds (in parallel, on a local Ray or ``--address``), then the block between the markers
``<!-- reproduce:begin -->`` and ``<!-- reproduce:end -->`` of ``docs/results.md`` is rewritten
from the studies: satisfied fractions (mean, 95% interval, minimum) of the defender and every
baseline against the adapted attacker and every scripted environment on every test set, the
score, training times next to the paper's code's, and each plugin's figures from seed S's run
(copied to ``figures/`` next to the results file). Everything outside the markers is left alone.

A study that is complete is reused (``--fresh`` reruns it); an interrupted one is resumed. A
plugin whose study is not in this run (not in ``--plugins``, or none in ``--out``) keeps its
section from the previous write (:class:`Previous`), so one plugin's study can be rerun alone.

    python benchmarks/reproduce.py [--seeds 3] [--plugins platoon,cartpole] [--out runs/reproduce]
        [--address auto] [--cpus-per-trial 1] [--set KEY=VALUE ...] [--fresh] [--write-only]
        [--reevaluate]

``--reevaluate`` evaluates the complete studies' runs again with this code (``adveval``, in
place, as many runs at once as the study ran trials) and rebuilds their tables: for a change of the evaluation that leaves training
bit-identical.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

from stl._output import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- reproduce:begin -->", "<!-- reproduce:end -->"

# The paper's public code, per training iteration (../shared/reference.md: 32 states one by one).
PAPER_SECONDS_PER_ITERATION = "8-17"
# The paper's iteration counts (Appendix B), where the plugin reproduces a case study.
PAPER_ITERATIONS = {"cartpole": 500, "platoon-energy": 1000}

# Scripts that draw a plugin's figures beyond its report's plots, run on the study's seed run:
# (script, its output folder under figures/). Each takes ``RUN_DIR --out DIR``.
FIGURE_SCRIPTS = {
    "cartpole": ("benchmarks/cartpole_figures.py", "cartpole"),
    "platoon-energy": ("examples/platoon_energy_study.py", "platoon-energy"),
}
# Extra arguments of a FIGURE_SCRIPTS script: the cart-pole script would otherwise evaluate the
# run once more (the attacker adapted to every controller, most of its cost) for tables whose
# output is discarded here.
FIGURE_ARGS = {"cartpole": ["--no-tables"]}

# Per plugin, a study that runs on every seed's run and whose JSON is summarised over the seeds:
# (script, its JSON under the run directory). The energy study's kWh per 100 km per controller
# and leader (examples/platoon_energy_study.py writes it; FIGURE_SCRIPTS draws the seed run's).
SEED_STUDIES = {"platoon-energy": ("examples/platoon_energy_study.py", "energy/energy.json")}

# The figures the README shows, per plugin (files this script writes under figures/).
README_FIGURES = {
    "platoon": ["platoon-trajectory.png"],
    "cartpole": ["cartpole/fixed_env.png"],
    "platoon-energy": ["platoon-energy/fig3.png", "platoon-energy/fig8.png"],
    "platoon-n": ["platoon-n-trajectory.png"],
}

# The paper's seven figures, in the order of its source (Figs. 2-8 of the published paper, whose
# Fig. 1 is the method's diagram), and their counterparts here: (paper label or caption, what it
# shows, our files under figures/, how ours differs).
PAPER_FIGURES = [
    ("fig:cartpole_atk_scatterplot", "cart-pole, robustness of defender vs classical controller "
     "against the attacker, per requirement, 1k test states",
     ["cartpole-scatter_distance.png", "cartpole-scatter_angle.png"],
     "one panel per baseline; points coloured by certificate"),
    ("fig:cartpole_pulse_evolution", "cart-pole, defender and classical controller from one state "
     "against the same fixed friction and target", ["cartpole/fixed_env.png"],
     "the scripted `reversals` environment instead of the paper's pulse"),
    ("fig:platooning_atk", "platoon, the defender follower against the attacker leader",
     ["platoon-trajectory.png"], "every controller against its adapted attacker, one test state"),
    ("fig:platooning_atk_scatter", "platoon, robustness of classic vs defender follower against "
     "the attacker, 1k test states", ["platoon-scatter_distance.png"], ""),
    ("fig:platooning_pulse_evolution", "platoon, two followers against the same leader",
     ["platoon-energy/fig3.png"], "the powertrain platoon, defender and energy-aware PID"),
    ("cart-pole classical controller against the attacker (appendix)", "the attacker's friction "
     "and target against the classical controller", ["cartpole/worst_scenario.png"],
     "the attacker's worst scenario for the defender, with the baseline replayed on it"),
    ("fig:eff_map", "the powertrain's efficiency map", ["platoon-energy/fig8.png"],
     "with the followers' operating points over it; speed in rad/s (docs/platoon-energy.md)"),
]


def builtin_plugins() -> list[str]:
    """The plugins this distribution declares (its own ``adversarial.plugins`` entry points)."""
    eps = metadata.distribution("stl-adversarial").entry_points
    return sorted({ep.name for ep in eps if ep.group == "adversarial.plugins"})


def _command(name: str) -> str:
    """This environment's console script ``name`` (``advsweep``, ``adveval``), else from PATH."""
    exe = Path(sys.executable).with_name(name)
    return str(exe) if exe.exists() else name


def run_study(plugin: str, out: Path, args: argparse.Namespace) -> float:
    """Run (or resume, or reuse) the plugin's study; its wall time in seconds (0 if reused)."""
    if (out / "study.json").is_file() and not args.fresh:
        print(f"{plugin}: reusing {out / 'study.json'}")
        saved = out / "reproduce.json"
        return json.loads(saved.read_text())["wall_seconds"] if saved.is_file() else 0.0
    if args.fresh and out.exists():
        shutil.rmtree(out)
    if (out / "sweep.json").is_file():
        cmd = [_command("advsweep"), "--resume", str(out)]
    else:
        cmd = [_command("advsweep"), "--plugin", plugin, "--seeds", str(args.seeds), "--seed", str(args.seed),
               "--cpus-per-trial", str(args.cpus_per_trial), "--out", str(out)]
        cmd += [a for kv in args.set for a in ("--set", kv)]
    if args.address:
        cmd += ["--address", args.address]
    print("$", " ".join(cmd), flush=True)
    start = time.perf_counter()
    status = subprocess.run(cmd, cwd=ROOT).returncode
    if status != 0:
        raise SystemExit(f"reproduce: {plugin}: advsweep exited with status {status}")
    wall = time.perf_counter() - start
    (out / "reproduce.json").write_text(json.dumps({"wall_seconds": wall}) + "\n")
    return wall


def reevaluate(plugin: str, out: Path, jobs: int) -> None:
    """Evaluate the study's runs again with this code (``adveval RUN``, in place, ``jobs`` at a
    time) and rebuild its tables: for a change of the evaluation that leaves training
    bit-identical (the runs' checkpoints are kept; their training times are the original ones)."""
    from adversarial.sweep.study import study, write_study

    runs = sorted(p.parent for p in out.glob("trials/*/config.json"))
    failed = []
    for start in range(0, len(runs), jobs):
        procs = []
        for run in runs[start:start + jobs]:
            cmd = [_command("adveval"), str(run)]
            print("$", " ".join(cmd), flush=True)
            procs.append((run, subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL)))
        failed += [run for run, proc in procs if proc.wait() not in (0, 1)]
    if failed:
        raise SystemExit(f"reproduce: {plugin}: adveval {failed[0]} failed")
    result = study(runs)
    write_study(result, out, f"{plugin}: {len(result['seeds'])} seeds")
    saved = out / "reproduce.json"
    record = json.loads(saved.read_text()) if saved.is_file() else {"wall_seconds": 0.0}
    record["reevaluated"] = time.strftime("%Y-%m-%d %H:%M")
    atomic_write_text(saved, json.dumps(record) + "\n")


def _seed_run(out: Path, seed: int) -> Path | None:
    for config in sorted(out.glob("trials/*/config.json")):
        if json.loads(config.read_text()).get("seed") == seed:
            return config.parent
    return None


def plugin_section(plugin: str, out: Path, wall: float, args: argparse.Namespace) -> list[str]:
    from adversarial.sweep.study import cell, markdown

    result = json.loads((out / "study.json").read_text())
    result = _nan(result)
    run = _seed_run(out, args.seed)
    config = json.loads((run / "config.json").read_text()) if run else {}
    iterations = config.get("config", {}).get("iterations")
    changed = [a for a in config.get("command", []) if "=" in a and a.split("=")[0] in
               {kv.split("=")[0] for kv in args.set}]
    title = f"{plugin}: default recipe over {len(result['seeds'])} seeds"
    if changed:
        title += f" (changed: {', '.join(changed)})"
    lines = [markdown(result, title, level=3), ""]
    lines += paired_section(out)
    per_it = result["train_seconds"]["mean"] / iterations if iterations else float("nan")
    paper = PAPER_ITERATIONS.get(plugin)
    lines += [f"Training: {iterations} iterations, {cell(result['train_seconds'], 1)} s per run "
              f"(about {per_it:.2f} s per iteration); the paper's public code took "
              f"{PAPER_SECONDS_PER_ITERATION} s per iteration"
              + (f" ({paper} iterations in the paper's Appendix B)" if paper else "") + "."
              + (f" Wall time of the study: {wall:.0f} s." if wall else "")
              + (f" Evaluated again on {_reevaluated(out)} by this code (`--reevaluate`: the "
                 "evaluation changed, training did not; the checkpoints are the study's)."
                 if _reevaluated(out) else ""), ""]
    if run is not None:
        figures = Path(args.results).parent / "figures"
        figures.mkdir(parents=True, exist_ok=True)
        report = json.loads((run / "report.json").read_text())
        for rel in report.get("plots", []):
            src = run / rel
            dst = figures / f"{plugin}-{Path(rel).name}"
            shutil.copyfile(src, dst)
            lines.append(f"![{plugin}: {Path(rel).stem} (seed {args.seed})](figures/{dst.name})")
        lines.append("")
        lines.append(f"Figures: the run with seed {args.seed}, "
                     f"`{' '.join(config.get('command', []))}` (from its config.json).")
        lines.append("")
        if plugin in FIGURE_SCRIPTS and not _drawn_after(figures / FIGURE_SCRIPTS[plugin][1],
                                                         run / "report.json"):
            script, folder = FIGURE_SCRIPTS[plugin]
            cmd = [sys.executable, str(ROOT / script), str(run), "--out", str(figures / folder),
                   *FIGURE_ARGS.get(plugin, [])]
            print("$", " ".join(cmd[1:]), flush=True)
            if subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL).returncode != 0:
                lines += [f"(`{script}` failed on this run; its figures are missing)", ""]
            else:
                atomic_write_text(figures / folder / SOURCE, _source(run / "report.json"))
    return lines


def paired_section(out: Path) -> list[str]:
    """Per requirement (and the joint verdict), environments x seeds: the defender against that
    cell's best baseline, state by state (each report's ``paired`` rows: ``+a -b``, ``*`` where
    the exact McNemar p < 0.05). The best baseline keeps the most states over the seeds: the
    largest mean ``b - a``, since the defender's own count is the same against every baseline.
    Empty where a report predates the paired rows."""
    from adversarial.report import split_cell

    reports = {}
    for config in sorted(out.glob("trials/*/config.json")):
        path = config.parent / "report.json"
        if not path.is_file():
            continue
        report = json.loads(path.read_text())
        if not report.get("paired"):
            return []
        reports[json.loads(config.read_text())["seed"]] = report
    if not reports:
        return []
    seeds = sorted(reports)
    sets = {r["test_set"] for r in reports[seeds[0]]["paired"]}
    test_set = "not lost" if "not lost" in sets else "all"
    margin: dict[tuple, int] = {}
    split: dict[tuple, str] = {}
    for seed, report in reports.items():
        for r in report["paired"]:
            if r["test_set"] != test_set:
                continue
            key = (r["requirement"], r["environment"], r["baseline"])
            margin[key] = margin.get(key, 0) + r["baseline_only"] - r["defender_only"]
            split[key + (seed,)] = split_cell(r)
    lines = [f"State by state (test set '{test_set}'): per environment, the defender against that "
             "cell's best baseline (the one keeping the most states over the seeds); `+a -b`: "
             "states only the defender keeps, states only the baseline keeps; `*`: the exact "
             "McNemar test puts the split below p = 0.05 (no `*`: a difference the test states "
             "cannot tell from chance). *every requirement*: the joint verdict, where a baseline "
             "that keeps one requirement by losing another loses the state.", ""]
    for req in dict.fromkeys(k[0] for k in margin):
        lines += [f"| {req} | best baseline | " + " | ".join(f"seed {k}" for k in seeds) + " |",
                  "|---|---|" + "---:|" * len(seeds)]
        for env in dict.fromkeys(k[1] for k in margin if k[0] == req):
            bases = {k[2]: v for k, v in margin.items() if k[:2] == (req, env)}
            best = max(bases, key=bases.__getitem__)
            lines.append(f"| {env} | {best} | "
                         + " | ".join(split.get((req, env, best, k), "-") for k in seeds) + " |")
        lines.append("")
    return lines


def seed_studies(plugin: str, out: Path) -> list[str]:
    """Run the plugin's :data:`SEED_STUDIES` script on every seed's run; its summary table."""
    if plugin not in SEED_STUDIES:
        return []
    script, rel = SEED_STUDIES[plugin]
    records = {}
    for config in sorted(out.glob("trials/*/config.json")):
        run = config.parent
        if not (run / "report.json").is_file():
            continue
        seed = json.loads(config.read_text()).get("seed")
        if not (run / rel).is_file():
            cmd = [sys.executable, str(ROOT / script), str(run), "--out", str(run / Path(rel).parent)]
            print("$", " ".join(cmd[1:]), flush=True)
            if subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL).returncode != 0:
                continue
        records[seed] = json.loads((run / rel).read_text())
    return energy_table(records)


def energy_table(records: dict[int, dict]) -> list[str]:
    """kWh per 100 km on the viable states, per controller and leader: the mean over the seeds'
    runs and their range (the defender differs per seed; the baselines do not, except through
    the test states, which are the same)."""
    if not records:
        return []
    seeds = sorted(records)
    first = records[seeds[0]]["energy"]
    leaders = list(next(iter(first.values())))
    lines = [f"Energy on the viable test states (`{SEED_STUDIES['platoon-energy'][0]} RUN` on each "
             f"seed's run, seeds {', '.join(map(str, seeds))}): kWh per 100 km, net of "
             "regeneration, mean over the seeds (range); the distance requirement's satisfied "
             "fraction in the same rollouts is in the study's tables above.", "",
             "| controller | " + " | ".join(leaders) + " |", "|---|" + "---:|" * len(leaders)]
    for ctrl in first:
        cells = []
        for leader in leaders:
            vals = [records[k]["energy"].get(ctrl, {}).get(leader, {}).get("kwh_per_100km")
                    for k in seeds]
            vals = [v for v in vals if v is not None and v == v]
            if not vals:
                cells.append("-")
            elif max(vals) - min(vals) < 0.05:
                cells.append(f"{sum(vals) / len(vals):.1f}")
            else:
                cells.append(f"{sum(vals) / len(vals):.1f} ({min(vals):.1f} to {max(vals):.1f})")
        lines.append(f"| {ctrl} | " + " | ".join(cells) + " |")
    return lines + [""]


def glance(plugin: str, out: Path) -> list[str]:
    """README rows: per requirement, the defender's worst mean satisfied fraction over the
    environments against the best baseline's, on the states not certified lost."""
    from adversarial.evaluation import DEFENDER

    result = json.loads((out / "study.json").read_text())
    rows = result["rows"]
    sets = {r["test_set"] for r in rows}
    test_set = "not lost" if "not lost" in sets else "all"
    worst: dict[tuple[str, str], float] = {}
    for r in rows:
        if r["test_set"] == test_set and r["mean"] is not None:
            key = (r["requirement"], r["controller"])
            worst[key] = min(worst.get(key, 1.0), r["mean"])
    weak = _weak_seeds(out)
    note = f"; attacker weak on seed {', '.join(map(str, weak))}: an upper bound" if weak else ""
    lines = []
    for req in dict.fromkeys(r for r, _ in worst):
        ours = worst.get((req, DEFENDER), float("nan"))
        others = {c: v for (q, c), v in worst.items() if q == req and c != DEFENDER}
        best = max(others, key=others.__getitem__, default="")
        theirs = others.get(best, float("nan"))
        verdict = ("tie" if abs(ours - theirs) < 0.005 else "better" if ours > theirs else "worse")
        lines.append(f"| {plugin} | {req} | {len(result['seeds'])} | {ours:.3f} | "
                     f"{theirs:.3f} ({best}) | {verdict}{note} |")
    return lines


def _weak_seeds(out: Path) -> list[int]:
    """Seeds whose adapted attacker falsified fewer states than a scripted environment
    (:attr:`adversarial.score.Score.weak_attacker`)."""
    from adversarial.score import read_score

    weak = []
    for config in sorted(out.glob("trials/*/config.json")):
        score = read_score(config.parent)
        if score is not None and score.weak_attacker:
            weak.append(json.loads(config.read_text())["seed"])
    return sorted(weak)


def write_readme(rows: list[str], plugins: list[str], path: Path, results: Path,
                 args: argparse.Namespace) -> None:
    """The README's generated block: the at-a-glance table and the figures this run wrote."""
    figures = results.parent / "figures"
    rel = os.path.relpath(figures, path.parent)
    lines = [BEGIN, "", f"Generated by `make reproduce` (`python benchmarks/reproduce.py --seeds "
             f"{args.seeds}`) on {time.strftime('%Y-%m-%d')}; every table and figure, with the "
             f"commands: [{os.path.relpath(results, path.parent)}]"
             f"({os.path.relpath(results, path.parent)}). Worst mean satisfied fraction over the "
             "adapted attacker and every scripted environment, on the test states not certified "
             "lost, per requirement: the defender against the best baseline.", "",
             "| plugin | requirement | seeds | defender | best baseline | |",
             "|---|---|---:|---:|---:|---|", *rows, ""]
    for plugin in plugins:
        for f in README_FIGURES.get(plugin, []):
            if (figures / f).is_file():
                lines.append(f"![{plugin}: {Path(f).stem}]({rel}/{f})")
    _replace_block(path, "\n".join(lines + ["", END]))


def _drawn_after(folder: Path, report: Path) -> bool:
    """Whether ``folder`` holds the figures of this very report (then they are reused)."""
    source = folder / SOURCE
    return source.is_file() and source.read_text() == _source(report)


def _source(report: Path) -> str:
    return f"{report.resolve()} {report.stat().st_mtime_ns}\n"


# Written next to a figure script's output: the report it was drawn from.
SOURCE = ".drawn-from"


def _reevaluated(out: Path) -> str:
    saved = out / "reproduce.json"
    return json.loads(saved.read_text()).get("reevaluated", "") if saved.is_file() else ""


def paper_figures(figures: Path) -> list[str]:
    """The table mapping the paper's figures to the files this run of the studies wrote."""
    lines = ["### The paper's figures and ours", "",
             "| paper figure | shows | ours | difference |", "|---|---|---|---|"]
    for label, shows, files, note in PAPER_FIGURES:
        ours = ", ".join(f"[{f}](figures/{f})" if (figures / f).is_file() else f"{f} (not drawn)"
                         for f in files)
        lines.append(f"| `{label}` | {shows} | {ours} | {note} |")
    return lines + [""]


def _nan(x):
    if x is None:
        return float("nan")
    if isinstance(x, dict):
        return {k: _nan(v) if k not in ("seeds", "failed") else v for k, v in x.items()}
    if isinstance(x, list):
        return [_nan(v) for v in x]
    return x


def write_results(sections: list[str], path: Path, args: argparse.Namespace) -> None:
    import torch

    header = [BEGIN, "",
              "## Multi-seed studies of every built-in plugin (generated by `make reproduce`)", "",
              f"Regenerated by `python benchmarks/reproduce.py --seeds {args.seeds}` on "
              f"{time.strftime('%Y-%m-%d')}: {os.cpu_count()} CPU cores, {platform.machine()}, "
              f"torch {torch.__version__}, Python {platform.python_version()}. Each table is over "
              "the seeds it names; a cell is the satisfied fraction's mean [95% confidence "
              "interval] (minimum). The score is the defender's worst satisfied fraction on the "
              "states not certified lost (`docs/sweeps.md`). Training times were measured on a "
              "machine that other jobs shared, so they are upper bounds.", ""]
    _replace_block(path, "\n".join(header + sections + [END]))


def _replace_block(path: Path, block: str) -> None:
    """``path`` with the text between the markers replaced by ``block`` (written atomically);
    a file without the markers gets the block after its title."""
    text = path.read_text() if path.exists() else "# Results\n"
    parts = _split_block(text)
    if parts is not None:
        before, _, after = parts
        text = before + block + after
    else:
        title, _, body = text.partition("\n")
        text = f"{title}\n\n{block}\n{body}"
    atomic_write_text(path, text)


class Previous:
    """The generated blocks as they are now, so that a plugin whose study is not in this run
    (not asked for with ``--plugins``, or not in ``--out``) keeps its section instead of losing it:
    rerunning one plugin's study must not erase the others'."""

    NOTE = "(Kept from the previous write of this block: "

    def __init__(self, results: Path, readme: Path) -> None:
        self.results = _block_lines(results)
        self.readme = _block_lines(readme)
        dates = (re.search(r"\bon (\d{4}-\d{2}-\d{2})", line) for line in self.results
                 if line.startswith("Regenerated by"))
        self.date = next((m.group(1) for m in dates if m), "")

    def carry(self, plugin: str, why: str, sections: list[str], rows: list[str], done: list[str]) -> None:
        """Append ``plugin``'s previous section, README rows and name to the three lists."""
        head = f"### {plugin}: "
        start = next((i for i, line in enumerate(self.results) if line.startswith(head)), None)
        if start is None:
            print(f"{plugin}: {why}, and no earlier section to keep; left out")
            return
        end = next((i for i in range(start + 1, len(self.results)) if self.results[i].startswith("### ")),
                   len(self.results))
        body = self.results[start + 1:end]
        if not (len(body) > 1 and body[1].startswith(self.NOTE)):  # kept before: its note stays
            written = f" on {self.date}" if self.date else ""
            body = ["", f"{self.NOTE}written{written}; {why} in this run of `benchmarks/reproduce.py`.)", *body]
        sections += [self.results[start], *body]
        rows += [line for line in self.readme if line.startswith(f"| {plugin} |")]
        done.append(plugin)
        print(f"{plugin}: {why}; kept its section from the previous write")


def _split_block(text: str) -> tuple[str, str, str] | None:
    """``text`` as (before ``BEGIN``, between the markers, after ``END``), or ``None``
    without both markers."""
    if BEGIN not in text or END not in text:
        return None
    before, rest = text.split(BEGIN, 1)
    inside, after = rest.split(END, 1)
    return before, inside, after


def _block_lines(path: Path) -> list[str]:
    parts = _split_block(path.read_text() if path.is_file() else "")
    return [] if parts is None else parts[1].splitlines()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.add_argument("--plugins", help="comma-separated (default: every built-in plugin)")
    p.add_argument("--out", default=str(ROOT / "runs" / "reproduce"))
    p.add_argument("--results", default=str(ROOT / "docs" / "results.md"))
    p.add_argument("--readme", default=str(ROOT / "README.md"),
                   help="the README whose generated block gets the summary and figures")
    p.add_argument("--address", help="a Ray cluster to run on (default: a local Ray)")
    p.add_argument("--cpus-per-trial", type=float, default=1.0)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a hyperparameter of every run (smoke tests; the tables say so)")
    p.add_argument("--fresh", action="store_true", help="rerun studies that are complete")
    p.add_argument("--write-only", action="store_true", help="only rewrite docs/results.md")
    p.add_argument("--reevaluate", action="store_true",
                   help="evaluate the complete studies' runs again with this code, then write")
    args = p.parse_args()
    plugins = args.plugins.split(",") if args.plugins else builtin_plugins()
    previous = Previous(Path(args.results), Path(args.readme))
    sections, rows, done = [], [], []
    for plugin in dict.fromkeys([*builtin_plugins(), *plugins]):
        out = Path(args.out) / plugin
        if plugin not in plugins:
            previous.carry(plugin, "not asked for", sections, rows, done)
            continue
        if args.reevaluate and (out / "study.json").is_file():
            # As many evaluations at once as the study ran trials (each run's threads are its own).
            reevaluate(plugin, out, max(1, int((os.cpu_count() or 1) / args.cpus_per_trial)))
        if args.write_only or args.reevaluate:
            saved = out / "reproduce.json"
            wall = json.loads(saved.read_text())["wall_seconds"] if saved.is_file() else 0.0
        else:
            wall = run_study(plugin, out, args)
        if not (out / "study.json").is_file():
            previous.carry(plugin, f"no study in {out}", sections, rows, done)
            continue
        sections += plugin_section(plugin, out, wall, args)
        sections += seed_studies(plugin, out)
        rows += glance(plugin, out)
        done.append(plugin)
    sections += paper_figures(Path(args.results).parent / "figures")
    write_results(sections, Path(args.results), args)
    write_readme(rows, done, Path(args.readme), Path(args.results), args)
    print(f"wrote {args.results} and {args.readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
