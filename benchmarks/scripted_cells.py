"""The scripted environments' cells of ``adveval``'s table, for trained runs, in seconds.

A recipe screen: the full evaluation spends nearly all its time adapting and refining the
attacker (about 27 minutes per cart-pole run on this machine), the scripted environments take
seconds. This runs the evaluation itself (``adversarial.evaluation.evaluate``) with the
attacker's adaptation and search switched off, so every scripted cell is the one ``adveval``
reports for that run (same test states, seed and monitor), and prints them: one row per run and
controller, one column per scripted environment and requirement, the worst per requirement
last. The attacker's column is left out: unadapted, it is not the evaluation's attacker.

Usage::

    advtrain --plugin cartpole --spec specs/cartpole.stl --seed 0 --no-eval --out runs/s0 \\
        --set batch_size=256
    python benchmarks/scripted_cells.py runs/s0 runs/s1 runs/s2 [--baselines] [--json out.json]

docs/cartpole.md ("A screen of recipes on the scripted cells") was measured this way.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adversarial.errors import AdversarialError  # noqa: E402
from adversarial.evaluation import ATTACKER, DEFENDER, evaluate  # noqa: E402
from adversarial.runs import open_run  # noqa: E402


def scripted_cells(run_dir: str | Path, baselines: bool = False) -> list[dict]:
    """The satisfied fractions of ``adveval``'s scripted rows (test set "all") for one run.

    Returns rows ``{"controller", "environment", "requirement", "satisfied_fraction"}``, the
    defender's only unless ``baselines``.
    """
    trainer, _ = open_run(run_dir)
    config = dataclasses.replace(trainer.config, eval_attacker_steps=0, eval_refine_steps=0)
    ev = evaluate(trainer.system, trainer.spec, trainer.defender, trainer.attacker, config)
    return [{k: r[k] for k in ("controller", "environment", "requirement", "satisfied_fraction")}
            for r in ev.rows
            if r["test_set"] == "all" and r["environment"] != ATTACKER
            and (baselines or r["controller"] == DEFENDER) and r["requirement"] in trainer.spec.names]


def table(runs: dict[str, list[dict]]) -> str:
    """A markdown table of :func:`scripted_cells` rows per run."""
    first = next(iter(runs.values()))
    envs = list(dict.fromkeys(r["environment"] for r in first))
    reqs = list(dict.fromkeys(r["requirement"] for r in first))
    head = [f"{e} {q}" for q in reqs for e in envs] + [f"worst {q}" for q in reqs]
    lines = ["| run | controller | " + " | ".join(head) + " |", "|---|---|" + "---:|" * len(head)]
    for run, rows in runs.items():
        for ctrl in dict.fromkeys(r["controller"] for r in rows):
            cell = {(r["environment"], r["requirement"]): r["satisfied_fraction"]
                    for r in rows if r["controller"] == ctrl}
            vals = [cell[e, q] for q in reqs for e in envs]
            vals += [min(cell[e, q] for e in envs) for q in reqs]
            lines.append(f"| {run} | {ctrl} | " + " | ".join(f"{v:.3f}" for v in vals) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", help="run directories written by advtrain")
    ap.add_argument("--baselines", action="store_true", help="the plugin's baselines too")
    ap.add_argument("--json", type=Path, help="also write the rows here")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    try:
        runs = {run: scripted_cells(run, args.baselines) for run in args.runs}
    except AdversarialError as exc:
        print(f"scripted_cells: error: {exc}", file=sys.stderr)
        return 2
    print(table(runs))
    if args.json:
        args.json.write_text(json.dumps(runs, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
