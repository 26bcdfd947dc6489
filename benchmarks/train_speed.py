"""Training throughput: rollouts per second of forward + backward training steps.

One training step = a batched rollout of ``H`` steps (defender network, attacker network with
fresh noise, the plugin's dynamics), the objective J (windowed robustness of the spec), the
backward pass through the whole rollout and an Adam step: what each of the paper's
``attacker_steps + defender_steps`` per iteration costs. Printed per batch size: seconds per
step, rollouts per second (batch / step time) and simulated steps per second (batch * H / step
time). Batch 1 shows what batching buys (the paper's code rolled out one state at a time).

Usage::

    python benchmarks/train_speed.py [--plugin platoon] [--device cpu] [--batches 1 256 1024]
                                     [--H 40] [--repeats 20] [--threads 1] [--json]
                                     [--vary NAME=V1,V2,...]

``--vary`` repeats the measurement for each value of one integer system parameter, e.g.
``--plugin platoon-n --batches 128 --vary cars=2,4,8,16,32,50`` (cost against platoon size);
the last column then compares each row with the first.

The plugin defaults to ``platoon`` when it imports, else the toy of the tests.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adversarial.game import Game, adam_step  # noqa: E402
from adversarial.policies import (  # noqa: E402
    AttackerEnvironment,
    AttackerPopulation,
    Defender,
    DefenderController,
)
from adversarial.registry import make_system  # noqa: E402
from stl.spec import load_spec  # noqa: E402


def _plugin(name: str | None):
    if name in (None, "platoon"):
        from stl_adversarial_plugins.platoon import Platoon

        return Platoon
    if name == "toy":
        from tests.adversarial.toy import DoubleIntegrator

        return DoubleIntegrator
    from adversarial.registry import load_plugin

    return load_plugin(name)


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def measure(system, spec, batch: int, H: int, h: int, repeats: int, device: torch.device) -> float:
    """Median seconds of one forward + backward + Adam step at ``batch``."""
    gen = torch.Generator().manual_seed(0)
    defender = Defender(system, generator=gen).to(device)
    attacker = AttackerPopulation(system, generator=gen).to(device)
    opt = torch.optim.Adam(defender.parameters(), lr=1e-3)
    noise = torch.Generator(device=device).manual_seed(0)
    initial = system.sample_initial(batch, gen, "train", torch.float32).to(device)
    game, controller, environment = Game(system, spec, h), DefenderController(defender), AttackerEnvironment(attacker)
    times = []
    for i in range(repeats + 3):  # three warm-up steps
        _sync(device)
        start = time.perf_counter()
        # The training's own step: the shared game's rollout and J, then the defender's Adam step.
        J, _ = game.play(initial, controller, environment, H, generator=noise)
        adam_step(-J.mean(), defender, opt, None, "in the benchmark")
        _sync(device)
        if i >= 3:
            times.append(time.perf_counter() - start)
    times.sort()
    return times[len(times) // 2]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--plugin")
    p.add_argument("--device", default="cpu")
    p.add_argument("--batches", type=int, nargs="+", default=[1, 256, 1024])
    p.add_argument("--H", type=int, default=40)
    p.add_argument("--h", type=int, default=10)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", action="store_true")
    p.add_argument("--vary", metavar="NAME=V1,V2,...",
                   help="one integer system parameter and its values (one row each)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    cls = _plugin(args.plugin)
    name, values = (None, [None])
    if args.vary:
        name, _, text = args.vary.partition("=")
        values = [int(v) for v in text.split(",")]
    device = torch.device(args.device)
    rows = []
    for value in values:
        system = make_system(cls) if name is None else make_system(cls, {name: value})
        spec = load_spec(system.default_spec)
        for batch in args.batches:
            sec = measure(system, spec, batch, args.H, args.h, args.repeats, device)
            rows.append({"plugin": cls.name, "device": str(device), "threads": args.threads,
                         **({name: value} if name else {}),
                         "batch": batch, "H": args.H, "seconds_per_step": sec,
                         "rollouts_per_second": batch / sec, "steps_per_second": batch * args.H / sec})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{cls.name} on {device} ({args.threads} thread(s)), H = {args.H}, forward + backward + Adam")
    key = f"{name:>6} " if name else ""
    print(f"{key}{'batch':>6} {'s/step':>10} {'rollouts/s':>12} {'steps/s':>12} "
          f"{'vs row 1' if name else 'vs batch 1':>11}")
    base = rows[0]["seconds_per_step"]
    for r in rows:
        ratio = r["seconds_per_step"] / base if name else base / r["seconds_per_step"] * r["batch"]
        lead = f"{r[name]:>6} " if name else ""
        print(f"{lead}{r['batch']:>6} {r['seconds_per_step']:>10.4f} {r['rollouts_per_second']:>12.0f} "
              f"{r['steps_per_second']:>12.0f} {ratio:>10.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
