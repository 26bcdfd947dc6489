"""Energy study of a trained ``platoon-energy`` run: safety and energy per controller and leader.

Usage::

    python examples/platoon_energy_study.py RUN_DIR [--out DIR] [--attacker]

On the run's test states (the evaluation's: ``n_test`` states of seed ``test_seed``, the same
certification and noise seed), per controller and scripted leader, and with ``--attacker`` also
against the attacker adapted to each controller exactly as ``adveval`` does (slow: it re-runs the
whole evaluation), on the test states certified VIABLE: the distance requirement's satisfied fraction, the follower's energy per distance
(kWh/100 km, net of regeneration, summed over the states then divided by the distance summed),
the energy recovered by regeneration (kJ per rollout, mean), the share of the braking energy
the friction brake dissipated (summed over the states), and where the net energy goes (change of
kinetic energy, resistances, motor losses, friction brake; kJ per rollout, mean). Writes ``energy.md``, ``energy.json``,
``fig3.png`` (one viable test state, the defender and the energy-aware PID against the same
leader) and ``fig8.png`` (the follower's operating points over the efficiency map) to ``--out``
(default ``RUN_DIR/energy``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from adversarial.evaluation import ATTACKER, DEFENDER, evaluate
from adversarial.policies import DefenderController
from adversarial.rollout import rollout
from adversarial.runs import open_run
from adversarial.system import Verdict
from stl_adversarial_plugins.platoon_energy import energy_summary


def _summary(system, states: np.ndarray, mask: np.ndarray) -> dict:
    s = torch.as_tensor(states)[torch.as_tensor(mask)]
    e = energy_summary(system, s)
    d = system.signal_values(s)["d"]
    braking = e["brake"].sum() + e["motor_braking"].sum()
    peak = s[:, :, 7].amax(1).numpy() / 1e3  # the largest energy consumed so far, per rollout
    # Where the net energy goes (exact: the motor's work is the change of kinetic energy plus the
    # resistances' and the friction brake's work, and the electric energy is that work plus the
    # motor's losses).
    car = system.car
    dx = s[:, 1:, 2] - s[:, :-1, 2]
    electric, work, _ = car.energy(dx, s[:, 1:, 4], s[:, 1:, 5], system.dt)
    kinetic = 0.5 * car.mass * (s[:, -1, 3] ** 2 - s[:, 0, 3] ** 2)
    return {
        "peak_kj": float(peak.max()), "peak_p95_kj": float(np.percentile(peak, 95)),
        "satisfied": float(((d > 2) & (d < 10)).all(1).double().mean()),
        "kwh_per_100km": float(e["consumed"].sum() / e["distance"].sum() * 1e5 / 3.6e6),
        "regenerated_kj": float(e["regenerated"].mean() / 1e3),
        "brake_share": float(e["brake"].sum() / braking) if braking > 0 else float("nan"),
        "distance_m": float(e["distance"].mean()),
        "net_kj": float(e["consumed"].mean() / 1e3),
        "kinetic_kj": float(kinetic.mean() / 1e3),
        "resistance_kj": float((work.sum(1) - kinetic - torch.as_tensor(e["brake"])).mean() / 1e3),
        "losses_kj": float((electric - work).sum(1).mean() / 1e3),
        "brake_kj": float(e["brake"].mean() / 1e3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--attacker", action="store_true", help="also the adapted attacker (slow)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    out = args.out or args.run_dir / "energy"
    out.mkdir(parents=True, exist_ok=True)

    trainer, _ = open_run(args.run_dir)
    system, cfg = trainer.system, trainer.config
    ev = evaluate(system, trainer.spec, trainer.defender, trainer.attacker, cfg) if args.attacker else None
    initial = system.sample_initial(cfg.n_test, torch.Generator().manual_seed(cfg.test_seed), "test",
                                    torch.float64)
    codes = system.certify(initial, cfg.H_test).numpy()
    viable = codes == Verdict.VIABLE
    certification = {k: int((codes == c).sum()) for k, c in (("viable", Verdict.VIABLE), ("lost", Verdict.LOST))}
    controllers = {DEFENDER: DefenderController(trainer.defender.to(torch.float64))}
    controllers.update(system.baselines())
    # The careful driver of the e_max choice (docs/platoon-energy.md): the certificate strategy.
    controllers["certificate"] = system.certificate_controller(initial, cfg.H_test)
    envs = system.scripted_environments()
    table: dict[str, dict[str, dict]] = {}
    runs: dict[tuple[str, str], np.ndarray] = {}
    for cname, ctrl in controllers.items():
        table[cname] = {}
        if ev is not None and cname in ev.controllers:
            states = ev.pairs[cname, ATTACKER].rollout.states.numpy()
            runs[cname, ATTACKER] = states
            table[cname][ATTACKER] = _summary(system, states, viable)
        for ename, env in envs.items():
            gen = torch.Generator().manual_seed(cfg.test_seed + 1)  # the evaluation's noise seed
            with torch.no_grad():
                states = rollout(system, ctrl, env, initial, cfg.H_test, generator=gen).states.numpy()
            runs[cname, ename] = states
            table[cname][ename] = _summary(system, states, viable)

    record = {"certification": certification, "energy": table}
    if ev is not None:
        record.update(falsification=ev.falsification, rows=[r for r in ev.rows if r["test_set"] == "viable"])
    (out / "energy.json").write_text(json.dumps(record, indent=1))
    names = ([ATTACKER] if ev is not None else []) + list(envs)
    lines = [f"certification: {certification}", "",
             "satisfied fraction of `distance` / kWh per 100 km / regenerated kJ / friction-brake share "
             f"of braking energy, on the {int(viable.sum())} viable test states", "",
             "| controller | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for cname, row in table.items():
        cells = [f"{r['satisfied']:.3f} / {r['kwh_per_100km']:.1f} / {r['regenerated_kj']:.0f} / "
                 f"{r['brake_share']:.2f}" if n in row else "" for r, n in ((row.get(n), n) for n in names)]
        lines.append(f"| {cname} | " + " | ".join(cells) + " |")
    lines += ["", "largest energy consumed within the rollout (for e_max), kJ: max / 95th percentile over "
              "the viable states", "", "| controller | " + " | ".join(names) + " |",
              "|---" * (len(names) + 1) + "|"]
    for cname, row in table.items():
        cells = [f"{row[n]['peak_kj']:.0f} / {row[n]['peak_p95_kj']:.0f}" if n in row else "" for n in names]
        lines.append(f"| {cname} | " + " | ".join(cells) + " |")
    lines += ["", "where the net energy goes, kJ per rollout (mean over the viable states): net = change of "
              "kinetic energy + air and rolling resistance + motor losses + friction brake", "",
              "| controller | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for cname, row in table.items():
        cells = [f"{r['net_kj']:.1f} = {r['kinetic_kj']:.1f} + "
                 f"{r['resistance_kj']:.1f} + {r['losses_kj']:.1f} + {r['brake_kj']:.1f}"
                 if (r := row.get(n)) else "" for n in names]
        lines.append(f"| {cname} | " + " | ".join(cells) + " |")
    if ev is not None:
        lines += ["", "falsified fraction of the lost states:", ""]
        lines += [f"- {f['controller']} vs {f['environment']}: {f['falsified_fraction']:.3f}"
                  for f in ev.falsification]
    (out / "energy.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))

    from matplotlib.figure import Figure

    # Fig. 3: the viable test state closest to the paper's (d 2.9356 m, v_l 17.31, v_f 16.35 m/s).
    paper = np.array([2.9356, 17.3107, 16.3543])
    keys = initial[:, [0, 1, 3]].numpy()
    dist = np.where(viable, np.linalg.norm(keys - paper, axis=1), np.inf)
    i = int(np.argmin(dist))
    fig = Figure(figsize=(8, 10))
    sel = {}
    for cname in (DEFENDER, "pid_energy"):
        s = torch.as_tensor(runs[cname, "pulse"][i : i + 1])
        sig = {k: v[0].numpy() for k, v in system.signal_values(s).items()}
        sel[cname] = sig
    system.plot_trajectory(fig, np.arange(cfg.H_test + 1) * system.dt, sel, spec=trainer.spec)
    fig.suptitle(f"pulse leader, test state {i}: d0 {keys[i, 0]:.2f} m, v_l {keys[i, 1]:.2f}, "
                 f"v_f {keys[i, 2]:.2f} m/s")
    fig.savefig(out / "fig3.png", dpi=110)
    # Fig. 8: operating points against the random leader, all viable states.
    fig = Figure(figsize=(11, 4.5))
    points = {}
    for cname in (DEFENDER, "pid_energy"):
        s = runs[cname, "random"][viable]
        points[cname] = {"v_f": s[:, :-1, 3].ravel(), "T_m": s[:, 1:, 4].ravel()}
    system.plot_operating_points(fig, points)
    fig.savefig(out / "fig8.png", dpi=110)


if __name__ == "__main__":
    main()
