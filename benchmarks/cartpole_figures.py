"""The cart-pole figures of docs/cartpole.md and docs/results.md, from a trained run.

* ``fixed_env.png`` (the paper's Fig. 5): the defender and the ``lqr_smc`` baseline from one test
  state against the same fixed environment (default: the scripted ``reversals``), the first test
  state where the defender meets both requirements and the baseline does not (state 0 if none).
* ``defender_fails.png``: a test state where the defender fails against that environment (the
  one with the lowest weighted robustness), with the baseline beside it; skipped if none.
* ``worst_scenario.png``: the scenario the trained attacker found worst against the defender
  (``scenarios/defender-1.csv`` of the run's report), with what the baseline does from that
  state against the same attacker actions replayed open loop.
* ``baseline_attacked.png``: the same the other way round: the attacker's first scenario against
  the baseline (``scenarios/lqr_smc-1.csv``), the defender replayed on its actions;
  ``lqr_pos_attacked.png`` the same against ``lqr_pos``, the baseline that ignores the target's
  velocity.

It also evaluates the run (as ``adveval``: the attacker adapted to each controller) and prints
the markdown tables of docs/results.md: the satisfied fraction per requirement and of both
together, controller x environment, on the test states not certified lost, and per controller
the share of states the attacker falsifies beside the best scripted environment's.

Usage::

    python benchmarks/cartpole_figures.py RUN_DIR [--env reversals] [--out docs/figures/cartpole]
        [--tables-only | --no-tables] [--adapt-steps N]

The Fig. 4 equivalents (robustness scatter, defender vs each baseline, per requirement) are the
run's own ``plots/scatter_<requirement>.png``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adversarial.evaluation import _requirement_scores  # noqa: E402
from adversarial.objective import combine  # noqa: E402
from adversarial.policies import DefenderController  # noqa: E402
from adversarial.refinement import OpenLoop  # noqa: E402
from adversarial.rollout import Rollout, rollout  # noqa: E402
from adversarial.runs import open_run  # noqa: E402
from adversarial.system import Verdict  # noqa: E402

BASELINE = "lqr_smc"


def _arrays(system, run, i: int) -> dict[str, np.ndarray]:
    sig = system.signal_values(run.states[i:i + 1])
    out = {k: v[0].numpy() for k, v in sig.items()}
    out["u_a"], out["u_e"] = run.u_a[i].numpy(), run.u_e[i].numpy()
    return out


def _save(system, spec, time, runs, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 12))
    system.plot_trajectory(fig, time, runs, spec)
    fig.suptitle(title)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    print(f"wrote {path}")


def tables(trainer, adapt_steps: int | None = None) -> None:
    """Evaluate the run (as ``adveval`` does) and print, as markdown, the satisfied fraction per
    requirement and of both together, controller x environment, and per controller the share of
    test states the adapted attacker falsifies (some requirement violated) beside the best
    scripted environment's. ``adapt_steps`` overrides the run's ``eval_attacker_steps``."""
    from adversarial.evaluation import evaluate

    cfg = trainer.config if adapt_steps is None else trainer.config.replace(eval_attacker_steps=adapt_steps)
    ev = evaluate(trainer.system, trainer.spec, trainer.defender, trainer.attacker, cfg)
    keep = ev.codes != Verdict.LOST
    print(f"certified: {ev.certification}; rows: the {int(keep.sum())} states not certified lost; "
          f"attacker adapted {cfg.eval_attacker_steps} steps to each controller")
    ok = {pair: np.stack([r >= 0 for r in res.robustness.values()]) for pair, res in ev.pairs.items()}
    names = list(trainer.spec.requirements)
    for i, label in [*((i, r.name) for i, r in enumerate(names)), (None, "both requirements")]:
        print(f"\n{label}: satisfied fraction\n")
        print("| controller | " + " | ".join(ev.environments) + " |")
        print("|---|" + "---:|" * len(ev.environments))
        for c in ev.controllers:
            cells = []
            for e in ev.environments:
                flags = ok[c, e].all(axis=0) if i is None else ok[c, e][i]
                cells.append(f"{flags[keep].mean():.3f}")
            print(f"| {c} | " + " | ".join(cells) + " |")
    print("\nfalsified (some requirement violated): attacker vs the best scripted environment\n")
    for c in ev.controllers:
        rate = {e: 1 - ok[c, e].all(axis=0)[keep].mean() for e in ev.environments}
        best = max((v, e) for e, v in rate.items() if e != "attacker")
        verdict = "at least as strong" if rate["attacker"] >= best[0] else "WEAKER"
        print(f"- {c}: attacker {rate['attacker']:.3f}, best scripted {best[1]} {best[0]:.3f} ({verdict})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--env", default="reversals")
    ap.add_argument("--out", type=Path, default=Path("docs/figures/cartpole"))
    ap.add_argument("--tables-only", action="store_true")
    ap.add_argument("--no-tables", action="store_true", help="figures only (skip the evaluation)")
    ap.add_argument("--adapt-steps", type=int, default=None,
                    help="attacker adaptation steps per controller (default: the run's)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    trainer, _ = open_run(args.run_dir)
    if not args.no_tables:
        tables(trainer, args.adapt_steps)
    if args.tables_only:
        return
    system, spec, cfg = trainer.system, trainer.spec, trainer.config
    args.out.mkdir(parents=True, exist_ok=True)
    initial = system.sample_initial(cfg.n_test, torch.Generator().manual_seed(cfg.test_seed), "test", torch.float64)
    defender = DefenderController(trainer.defender.to(torch.float64))
    baseline = system.baselines()[BASELINE]
    env = system.scripted_environments()[args.env]
    runs, scores = {}, {}
    with torch.no_grad():
        for name, ctrl in (("defender", defender), (BASELINE, baseline)):
            runs[name] = rollout(system, ctrl, env, initial, cfg.H_test, generator=torch.Generator().manual_seed(1))
            scores[name] = {k: v.numpy() for k, v in _requirement_scores(system, spec, runs[name].states).items()}
    ok = {n: np.all([s > 0 for s in sc.values()], axis=0) for n, sc in scores.items()}
    time = runs["defender"].time.numpy()
    print(f"against {args.env}: defender satisfies {ok['defender'].mean():.3f}, {BASELINE} {ok[BASELINE].mean():.3f}")
    better = np.flatnonzero(ok["defender"] & ~ok[BASELINE])
    idx = int(better[0]) if len(better) else 0
    _save(system, spec, time, {n: _arrays(system, r, idx) for n, r in runs.items()},
          f"defender and {BASELINE} against '{args.env}', test state {idx}", args.out / "fixed_env.png")
    if (~ok["defender"]).any():
        combined = combine(spec, scores["defender"])
        worst = int(np.argmin(combined))
        _save(system, spec, time, {n: _arrays(system, r, worst) for n, r in runs.items()},
              f"where the defender fails: '{args.env}', test state {worst}", args.out / "defender_fails.png")
    _scenario_figure(system, spec, args.run_dir, "defender", BASELINE, baseline,
                     args.out / "worst_scenario.png")
    _scenario_figure(system, spec, args.run_dir, BASELINE, "defender", defender,
                     args.out / "baseline_attacked.png")
    _scenario_figure(system, spec, args.run_dir, "lqr_pos", "defender", defender,
                     args.out / "lqr_pos_attacked.png")


def _scenario_figure(system, spec, run_dir: Path, name: str, other: str, controller, path: Path) -> None:
    """The attacker's first scenario against ``name`` (``scenarios/<name>-1.csv`` of the run's
    report: where it fails and another controller does not, if anywhere), beside what
    ``controller`` (``other``) does from that state against the same attacker actions."""
    scenario = run_dir / "scenarios" / f"{name}-1.csv"
    if not scenario.exists():
        return
    with scenario.open() as fh:
        rows = list(csv.DictReader(fh))
    cols = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    states = torch.tensor(np.column_stack([cols[n] for n in system.state_names]))[None]
    ue = np.column_stack([cols[f"ue_{n}"] for n in system.attacker_action.names])[:-1]
    # Replayed in box coordinates, so the actions stay admissible where the box moves with the state.
    recorded_run = Rollout(states, torch.empty(1, len(ue), 0), torch.tensor(ue)[None], torch.tensor(cols["time"]))
    with torch.no_grad():
        replayed = rollout(system, controller, OpenLoop(system, OpenLoop.coordinates(system, recorded_run)),
                           states[:, 0], len(ue))
    recorded = {k: cols[k] for k in system.signal_names()}
    recorded["u_a"] = np.column_stack([cols[f"ua_{n}"] for n in system.defender_action.names])[:-1]
    recorded["u_e"] = ue
    _save(system, spec, cols["time"], {f"{name} (attacker's worst)": recorded,
                                      f"{other} (same actions replayed)": _arrays(system, replayed, 0)},
          f"the attacker's worst scenario against {name}", path)

if __name__ == "__main__":
    main()
