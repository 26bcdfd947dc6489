"""The n-car platoon study: a trained defender on several platoon sizes, per gap, and string stability.

Usage::

    python benchmarks/platoon_n_study.py RUN_DIR [--cars 4 8 16] [--stability-cars 8]
                                         [--n-test 1000] [--out docs/figures] [--json FILE]
                                         [--reports DIR]

``RUN_DIR`` is a run of ``advtrain --plugin platoon-n``. For every size in ``--cars`` the
trained networks are loaded into a platoon of that size (they fit every size: the defender is
shared by the followers, the attacker sees five numbers) and evaluated as ``adveval`` does
(every controller against the attacker adapted to it and every scripted leader, on the test
set split by certification, with the plugin's per-gap requirements ``gap1 .. gap{n-1}``), on
``--n-test`` states; the tables give the worst satisfied fraction over the environments, per
gap and for the whole platoon (``distance``), on every test set. With ``--reports DIR`` each
size's full report (``report.md``, ``report.json``, scenarios) goes to ``DIR/cars-N``. Then
the string-stability experiment of ``string_stability`` on ``--stability-cars`` cars, for the
defender and every baseline, with a plot of peak speed deviation and peak gap error per car.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adversarial.config import resolve_config  # noqa: E402
from adversarial.evaluation import evaluate  # noqa: E402
from adversarial.policies import AttackerPopulation, Defender, DefenderController  # noqa: E402
from adversarial.registry import load_plugin, make_system  # noqa: E402
from adversarial.report import write_report  # noqa: E402
from stl.spec import load_spec  # noqa: E402


def _load(run_dir: Path, cars: int):
    record = json.loads((run_dir / "config.json").read_text())
    cls = load_plugin(record["plugin"])
    params = {**record.get("system", {}).get("params", {}), "cars": cars}
    system = make_system(cls, params)
    cfg = resolve_config(recorded=dict(record["config"]))
    state = torch.load(run_dir / "checkpoint.pt", map_location="cpu", weights_only=True)
    defender = Defender(system, cfg.defender_hidden, dtype=torch.float64)
    defender.load_state_dict(state["defender"])
    attacker = AttackerPopulation(system, cfg.attackers, cfg.attacker_hidden, cfg.noise_dim,
                                  dtype=torch.float64, bias_spread=cfg.attacker_bias_spread)
    attacker.load_state_dict(state["attacker"])
    return system, cfg, defender.float(), attacker.float()


def per_gap_table(run_dir: Path, sizes: list[int], n_test: int, reports: Path | None = None
                  ) -> list[dict]:
    rows = []
    for cars in sizes:
        system, cfg, defender, attacker = _load(run_dir, cars)
        spec = load_spec(run_dir / "spec.stl")
        spec.check_signals(system.signal_names())
        start = time.process_time()
        ev = evaluate(system, spec, defender, attacker, cfg.replace(n_test=n_test))
        rows += [{"cars": cars, **r, "states": ev.certification} for r in ev.rows]
        print(f"{cars} cars: certified {ev.certification} "
              f"(evaluation {time.process_time() - start:.0f} s CPU)", flush=True)
        if reports is not None:
            write_report(reports / f"cars-{cars}", system, ev, train_seconds=0.0,
                         iterations=cfg.iterations, plots=False)
    return rows


def _print_table(rows: list[dict]) -> None:
    for cars in dict.fromkeys(r["cars"] for r in rows):
        print(f"\n## {cars} cars: worst satisfied fraction over the adapted attacker and every "
              f"scripted leader")
        sub = [r for r in rows if r["cars"] == cars]
        reqs = list(dict.fromkeys(r["requirement"] for r in sub))
        sets = list(dict.fromkeys(r["test_set"] for r in sub))
        ctrls = list(dict.fromkeys(r["controller"] for r in sub))
        print("| controller | test set | " + " | ".join(reqs) + " |")
        print("|---|---|" + "---|" * len(reqs))
        for c in ctrls:
            for t in sets:
                cells = []
                for q in reqs:
                    vals = [r["satisfied_fraction"] for r in sub
                            if r["controller"] == c and r["test_set"] == t and r["requirement"] == q]
                    cells.append(f"{min(vals):.3f}" if vals else "-")
                print(f"| {c} | {t} | " + " | ".join(cells) + " |")


def stability(run_dir: Path, cars: int, out: Path | None) -> dict[str, dict]:
    from stl_adversarial_plugins.platoon_n import string_stability

    system, _, defender, _ = _load(run_dir, cars)
    controllers = {"defender": DefenderController(defender.double()), **system.baselines()}
    results = {name: string_stability(system, c) for name, c in controllers.items()}
    print(f"\n## String stability, {cars} cars (leader: 2 m/s speed dip)")
    print("| controller | amplification per car | peak speed deviation, car 1 .. n-1 [m/s] "
          "| peak gap error, car 1 .. n-1 [m] |")
    print("|---|---|---|---|")
    for name, r in results.items():
        print(f"| {name} | {r['amplification']:.3f} | "
              f"{' '.join(f'{x:.2f}' for x in r['speed_deviation'])} | "
              f"{' '.join(f'{x:.2f}' for x in r['gap_error'])} |")
    if out is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (ax_v, ax_d) = plt.subplots(1, 2, figsize=(10, 3.8))
        idx = np.arange(1, cars)
        for name, r in results.items():
            label = f"{name} (x{r['amplification']:.2f}/car)"
            ax_v.plot(idx, r["speed_deviation"], marker="o", label=label)
            ax_d.plot(idx, r["gap_error"], marker="o", label=label)
        ax_v.set_ylabel("peak speed deviation [m/s]")
        ax_d.set_ylabel("peak gap error [m]")
        for ax in (ax_v, ax_d):
            ax.set_xlabel("follower index")
            ax.set_yscale("log")
            ax.grid(alpha=0.3)
        ax_v.legend(fontsize="small")
        fig.suptitle(f"{cars}-car platoon, leader speed dip of 2 m/s: growth along the platoon")
        fig.tight_layout()
        out.mkdir(parents=True, exist_ok=True)
        fig.savefig(out / "platoon-n-string-stability.png", dpi=120)
        print(f"plot: {out / 'platoon-n-string-stability.png'}")
    return results


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--cars", type=int, nargs="*", default=[4, 8, 16])
    p.add_argument("--stability-cars", type=int, default=8)
    p.add_argument("--n-test", type=int, default=1000)
    p.add_argument("--out", type=Path, default=Path("docs/figures"))
    p.add_argument("--json", type=Path)
    p.add_argument("--reports", type=Path, help="write each size's report into DIR/cars-N")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    rows = per_gap_table(args.run_dir, args.cars, args.n_test, args.reports) if args.cars else []
    if rows:
        _print_table(rows)
    stab = stability(args.run_dir, args.stability_cars, args.out)
    if args.json:
        args.json.write_text(json.dumps({
            "rows": rows,
            "stability": {k: {"amplification": v["amplification"],
                              "speed_deviation": v["speed_deviation"].tolist(),
                              "gap_error": v["gap_error"].tolist()} for k, v in stab.items()},
        }, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
