"""How much the evaluation's local search adds to the adapted attacker, step by step.

For a trained run and some of its controllers: the attacker adapted to the controller as the
evaluation adapts it (``adversarial.adaptation``), its members' falsified test states, then the
count after ``adversarial.refinement.refine`` with each number of steps, beside the best
scripted environment's (docs/training.md, "Refining the attacker", has the table for the
cart-pole seed-0 run).

    python benchmarks/refinement.py RUN_DIR [--controllers defender,lqr_smc]
        [--steps 10,30,60,100,200] [--lr 0.05] [--from-scripted]
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adversarial.adaptation import adapted_attacker  # noqa: E402
from adversarial.evaluation import DEFENDER, _float64, _refined, _run_pair, _violated  # noqa: E402
from adversarial.policies import AttackerEnvironment, DefenderController  # noqa: E402
from adversarial.runs import open_run  # noqa: E402
from adversarial.system import certified_names  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir")
    p.add_argument("--controllers", default=DEFENDER)
    p.add_argument("--steps", default="10,30,60,100,200")
    p.add_argument("--lr", type=float, default=0.05)
    p.add_argument("--from-scripted", action="store_true",
                   help="also search from every scripted environment's sequences")
    args = p.parse_args()
    torch.set_num_threads(1)
    trainer, _ = open_run(args.run_dir)
    system, spec, cfg = trainer.system, trainer.spec, trainer.config
    initial = system.sample_initial(cfg.n_test, torch.Generator().manual_seed(cfg.test_seed), "test",
                                    torch.float64)
    certified = certified_names(system, spec)
    seed = cfg.test_seed + 1
    print(f"| against | members | {' | '.join(f'+ {s}' for s in args.steps.split(','))} | best scripted |")
    print("|---|---:|" + "---:|" * len(args.steps.split(",")) + "---|")
    for name in args.controllers.split(","):
        if name == DEFENDER:
            controller = DefenderController(_float64(trainer.defender))
            target = DefenderController(copy.deepcopy(trainer.defender).requires_grad_(False))
        else:
            controller = target = system.baselines()[name]
        t0 = time.perf_counter()
        population = adapted_attacker(system, spec, target, trainer.attacker, cfg, cfg.eval_attacker_steps,
                                      seed=cfg.test_seed + 7, name=name)
        scores, run = _run_pair(system, spec, controller, AttackerEnvironment(_float64(population)), initial,
                                cfg.H_test, seed, population.members, name, certified)
        cells = [str(int(_violated(scores, certified).sum()))]
        print(f"{name}: adapted in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        for steps in (int(s) for s in args.steps.split(",")):
            t0 = time.perf_counter()
            refined, _, _ = _refined(system, spec, controller, initial, scores, run,
                                     cfg.replace(eval_refine_steps=steps, eval_refine_lr=args.lr,
                                                 eval_refine_from_scripted=args.from_scripted),
                                     name, certified, system.scripted_environments())
            cells.append(str(int(_violated(refined, certified).sum())))
            print(f"{name}: {steps} steps in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        scripted = {e: int(_violated(_run_pair(system, spec, controller, env, initial, cfg.H_test, seed, 1, e,
                                               certified)[0], certified).sum())
                    for e, env in system.scripted_environments().items()}
        best = max(scripted, key=scripted.__getitem__)
        print(f"| {name} | {' | '.join(cells)} | {best} {scripted[best]} |", flush=True)


if __name__ == "__main__":
    main()
