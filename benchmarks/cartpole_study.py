"""Cart-pole studies behind docs/cartpole.md: baseline tuning and the target-speed bound.

``tune``: grid search of the LQR weights (and of the sliding-mode and position-correction gains)
on train states against the worst-case scripted environments at one target speed; prints the
best tunings by their mean satisfied fraction (both requirements over 10 s).

``speed``: for target speeds ``V`` and reversal half periods ``P/2``, the satisfied fraction of
the best of the tuned controllers against a square-wave target ``+-V`` (with friction 0 and
``mu_max``), on the test states: the table that fixes the default ``target_speed``.

Usage::

    python benchmarks/cartpole_study.py tune  [--speed 1.0] [--states 100]
    python benchmarks/cartpole_study.py speed [--states 100]
    python benchmarks/cartpole_study.py robust [--states 100] [--steps 100] [--filters 0,0.1,0.15]
        [--weights "10,1,1000,10,0.1;3,1,1000,10,0.1"]
    python benchmarks/cartpole_study.py witness [--states 1000]
    python benchmarks/cartpole_study.py keepable --env pulse[,reversals_free:angle] --state 511 [--iterations 1500]

``robust``: the tuned ``lqr_smc`` with a low-pass on the target velocity it observes (time
constants ``--filters``) and LQRs on the distance and the cart's own velocity, which ignore the
target's (``--weights``): the score of ``tune`` on the same states beside the share of them the
evaluation's local search (docs/training.md, "Refining the attacker"; from every scripted
environment's actions, ``--steps`` Adam steps) falsifies.

``witness``: for a grid of linear witnesses (LQR tunings, and how much of the target's velocity
they use), how many test states ``CartPole.viable`` proves VIABLE at 0.5, 0.75 and 1 m/s.

``keepable``: can any force sequence keep both requirements from one test state (the
evaluation's 1,000, test seed 2021) against one scripted environment? Adam on a correction of
the force, step by step, on top of ``lqr_pos``'s law (``CartPole.defender_prior``; open loop on
an unstable pole diverges, a correction on a feedback law does not), maximising the smooth
minimum of both normalised robustnesses; prints the exact peaks of ``|theta|`` and
``|x - target|`` of the best sequence. A sequence that keeps both is a witness that the state
is not lost against that script (it knows the script's future, which a policy does not). With
several environments, one controller against each: the correction is shared while their
actions so far agree (the states then agree, so a causal controller acts alike), and a witness
keeps both requirements against all of them (``NAME:angle`` or ``NAME:distance``: only that
one against ``NAME``).

Every number uses the plugin's own step (semi-implicit Euler, dt = 0.05 s), float64, 200 steps.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adversarial.config import resolve_config  # noqa: E402
from adversarial.evaluation import _refined, _run_pair, _violated  # noqa: E402
from adversarial.rollout import rollout  # noqa: E402
from adversarial.runs import load_checked_spec  # noqa: E402
from adversarial.system import Controller, Environment, certified_names  # noqa: E402
from stl_adversarial_plugins.cartpole import (  # noqa: E402
    DIST_REQ,
    SMC_TUNED,
    THETA_REQ,
    CartPole,
    LQRSlidingMode,
    PositionLQR,
)

STEPS = 200


class GainBank(Controller):
    """LQR + sliding mode + position correction with per-row gains (one tuning per block of rows)."""

    def __init__(self, system: CartPole, rows: list[dict], block: int) -> None:
        self.system = system
        cache: dict = {}
        gains = [cache.setdefault((r["q"], r["r"]), system.lqr_gain(r["q"], r["r"]).tolist()) for r in rows]
        rep = lambda vals: torch.tensor(vals, dtype=torch.float64).repeat_interleave(block, 0)  # noqa: E731
        self.K = rep(gains)
        self.cd = rep([r.get("clip_dist", math.inf) for r in rows])
        self.cv = rep([r.get("clip_speed", math.inf) for r in rows])
        self.smc = rep([r.get("smc_gain", 0.0) for r in rows])
        self.dead = rep([r.get("dead_zone", 0.1) for r in rows])
        self.ramp = rep([r.get("ramp", 0.6) for r in rows])
        self.kp = rep([r.get("kp", 0.0) for r in rows])
        self.kv = rep([r.get("kv", 0.0) for r in rows])

    def reset(self, state, generator=None):
        return None

    def act(self, state, obs, step, memory):
        dist, v, theta, omega, v_target = obs.unbind(-1)
        z = torch.stack((torch.maximum(torch.minimum(dist, self.cd), -self.cd),
                         torch.maximum(torch.minimum(v - v_target, self.cv), -self.cv), theta, omega), dim=-1)
        sigma = theta + omega
        level = ((sigma.abs() - self.dead) / (self.ramp - self.dead)).clamp(0.0, 1.0)
        u = -(z * self.K).sum(-1) + self.smc * torch.sign(sigma) * level + self.kp * dist + self.kv * (v - v_target)
        return self.system.defender_action.clip(u[:, None]), None


class Square(Environment):
    """Square-wave target velocity ``sign * V`` reversing every ``half`` s, constant friction (per row)."""

    def __init__(self, system: CartPole, half: torch.Tensor, mu: torch.Tensor, sign: torch.Tensor) -> None:
        self.system, self.half, self.mu, self.sign = system, half, mu, sign

    def reset(self, state, generator=None):
        return None

    def act(self, state, obs, step, memory):
        t = step * self.system.dt
        phase = torch.floor(t / self.half + 1e-9) % 2
        vt = self.sign * self.system.params.target_speed * (1 - 2 * phase)
        return torch.stack((self.mu, vt), dim=-1), None


def satisfied(system: CartPole, states: torch.Tensor) -> torch.Tensor:
    """Both requirements at every sample (robustness > 0 of G over the trajectory)."""
    sig = system.signal_values(states)
    return ((sig["theta"].abs() < THETA_REQ) & (sig["dist"].abs() < DIST_REQ)).all(dim=1)


def case_satisfied(system: CartPole, controller: Controller, initial: torch.Tensor, cases) -> torch.Tensor:
    """``[len(initial), len(cases)]``: both requirements kept per state and case, one batched
    rollout per case."""
    n = initial.shape[0]
    out = []
    for _, half, mu, sign in cases:
        env = Square(system, *(torch.full((n,), v, dtype=torch.float64) for v in (min(half, 1e9), mu, sign)))
        with torch.no_grad():
            out.append(satisfied(system, rollout(system, controller, env, initial, STEPS).states))
    return torch.stack(out, dim=1)


def score(system: CartPole, rows: list[dict], initial: torch.Tensor, cases) -> torch.Tensor:
    """``[len(rows), len(cases)]`` satisfied fractions (every tuning in one batch per case)."""
    n, m = initial.shape[0], len(rows)
    flags = case_satisfied(system, GainBank(system, rows, n), initial.repeat(m, 1), cases)
    return flags.double().reshape(m, n, len(cases)).mean(1)


def lqr_grid() -> list[dict]:
    """648 LQR tunings: weights, and saturations of the two tracking errors (inf: plain LQR)."""
    rows = []
    for qx, qv, qt, r, cd, cv in itertools.product((0.3, 1, 3, 10), (1, 3, 10), (10, 100, 1000), (0.1, 1.0),
                                                   (math.inf, 0.5, 1.0), (math.inf, 0.5, 1.0)):
        rows.append({"q": (qx, qv, qt, 1.0), "r": r, "clip_dist": cd, "clip_speed": cv})
    return rows


def study_grid() -> list[dict]:
    """The controllers of the speed study: the tuned ones of ``tune`` at 1 m/s and neighbours."""
    rows = [{"q": q, "r": 0.1} for q in ((1, 3, 1000, 1.0), (1, 1, 1000, 1.0), (3, 3, 1000, 1.0))]
    for q, cd, cv in itertools.product(((10, 10, 1000, 1.0), (3, 10, 1000, 1.0)), (0.5, 1.0), (0.5, 1.0, 2.0)):
        rows.append({"q": q, "r": 0.1, "clip_dist": cd, "clip_speed": cv})
    return rows


#: The best saturated LQR of ``lqr_grid`` at 1 m/s and two neighbours: the bases of ``smc_grid``.
SMC_BASES = ({"q": (10, 10, 1000, 1.0), "r": 0.1, "clip_dist": 0.5, "clip_speed": 1.0},
             {"q": (3, 10, 1000, 1.0), "r": 0.1, "clip_dist": 0.5, "clip_speed": 1.0},
             {"q": (10, 10, 1000, 1.0), "r": 0.1, "clip_dist": 0.5, "clip_speed": 0.5})


def smc_grid() -> list[dict]:
    """Sliding-mode gain, dead zone, ramp end and position correction on each base (gain 0: none)."""
    rows = []
    for base in SMC_BASES:
        for gain, dead, ramp, kp, kv in itertools.product((0.0, 5.0, 15.0, 30.0), (0.05, 0.1), (0.3, 0.6),
                                                          (0.0, 1.0, 3.0), (0.0, 1.0)):
            if gain == 0 and (dead, ramp) != (0.1, 0.6):
                continue  # without the term its shape does not matter
            rows.append({**base, "smc_gain": gain, "dead_zone": dead, "ramp": ramp, "kp": kp, "kv": kv})
    return rows


def tune_cases() -> list[tuple[str, float, float, float]]:
    """The 16 worst cases of the tuning: reversals every 1, 2, 3 s or never, both ways, mu 0 or 1."""
    return [(f"P/2={h:g} mu={mu:g} {'+' if s > 0 else '-'}", h, mu, s)
            for h in (1.0, 2.0, 3.0, math.inf) for mu in (0.0, 1.0) for s in (1.0, -1.0)]


def _report(label: str, grid: list[dict], res: torch.Tensor, top: int, keep=None) -> None:
    mean, worst = res.mean(1), res.min(1).values
    idx = torch.arange(len(grid)) if keep is None else torch.tensor([i for i, g in enumerate(grid) if keep(g)])
    order = idx[torch.argsort((mean + worst)[idx], descending=True)[:top]]
    print(f"## {label}: {len(idx)} tunings (score: mean + worst over the cases)")
    for i in order.tolist():
        print(f"{grid[i]}  mean {mean[i]:.3f}  worst {worst[i]:.3f}")


def robust_study(initial: torch.Tensor, controllers: dict[str, Controller], steps: int) -> None:
    """Per controller: the 16-case score of ``tune`` and the states the search falsifies from
    every scripted start (from ``still``'s first), as the evaluation's search does."""
    system = CartPole()
    spec = load_checked_spec(Path(system.default_spec), system)
    cfg = resolve_config(plugin_defaults=system.default_hparams,
                         overrides=[f"eval_refine_steps={steps}", "eval_refine_from_scripted=true"])
    certified = certified_names(system, spec)
    scripted = system.scripted_environments()
    seed, n = cfg.test_seed + 1, initial.shape[0]
    print(f"| controller | 16 cases: mean | worst | scripted: falsified states | searched: falsified (angle / distance) of {n} |")
    print("|---|---:|---:|---|---:|")
    for label, controller in controllers.items():
        cases_t = case_satisfied(system, controller, initial, tune_cases()).double().mean(0)
        broken = {}
        for name, env in scripted.items():
            scores, run = _run_pair(system, spec, controller, env, initial, cfg.H_test, seed, 1, name, certified)
            broken[name] = int(_violated(scores, certified).sum())
            if name == "still":
                start = scores, run
        searched, _, _ = _refined(system, spec, controller, initial, *start, cfg, label, certified, scripted)
        per = [int((searched[r] < 0).sum()) for r in certified]
        print(f"| {label} | {cases_t.mean():.3f} | {cases_t.min():.3f} | "
              + (", ".join(f"{k} {v}" for k, v in broken.items() if v) or "none")
              + f" | {int(_violated(searched, certified).sum())} ({' / '.join(map(str, per))}) |", flush=True)


def robust_controllers(system: CartPole, filters: list[float], weights: list[str]) -> dict[str, Controller]:
    """The tuned ``lqr_smc`` with each target-velocity filter, and position-only LQRs
    (:class:`PositionLQR`) with each ``q_x,q_v,q_theta,q_omega,r``."""
    out: dict[str, Controller] = {
        f"`lqr_smc`, `v_filter={tau:g}`": LQRSlidingMode(system, **{**SMC_TUNED, "v_filter": tau}) for tau in filters}
    for w in weights:
        try:
            *q, r = (float(x) for x in w.split(","))
        except ValueError:
            q, r = [], 0.0
        if len(q) != 4 or not r > 0:
            print(f"cartpole_study.py: --weights {w!r}: expected q_x,q_v,q_theta,q_omega,r (r > 0)", file=sys.stderr)
            raise SystemExit(2)
        out[f"position-only LQR, `Q = diag({', '.join(f'{x:g}' for x in q)})`, `R = {r:g}`"] = (
            PositionLQR(system, tuple(q), r))
    return out


def witness_study(states: int, top: int) -> None:
    """VIABLE test states per linear witness (LQR tunings x uses of v_target) at several speeds."""
    speeds = (0.5, 0.75, 1.0)
    systems = [CartPole({"target_speed": V}) for V in speeds]
    initial = systems[0].sample_initial(states, torch.Generator().manual_seed(2021), "test",
                                        torch.float64).numpy()
    rows = []
    for q in itertools.product((1, 3, 10, 30), (1, 3, 10, 30), (10, 100, 1000), (0.1, 1, 10)):
        for r in (0.1, 1.0):
            K = systems[0].lqr_gain(q, r)
            for beta in (0.0, 0.5, 1.0):  # f = -K (dist, v - beta v_target, theta, omega)
                k5 = np.append(K, -beta * K[1])
                rows.append((q, r, beta, [int(sys_.viable(initial, STEPS, k5).sum()) for sys_ in systems]))
    print(f"## linear witnesses: {len(rows)}; VIABLE test states of {states} at " + ", ".join(f"{v:g}" for v in speeds) + " m/s")
    for q, r, beta, counts in sorted(rows, key=lambda t: (-t[3][0] - t[3][1], -t[3][2]))[:top]:
        print(f"q={q} r={r} beta={beta}: {counts}")
    print(f"most at 1 m/s: {max(t[3][2] for t in rows)}")


def keepable(envs: list[str], index: int, iterations: int, seed: int = 2021) -> None:
    """``envs``: ``NAME`` (both requirements against it) or ``NAME:angle`` / ``NAME:distance``."""
    env_names = [e.partition(":")[0] for e in envs]
    keep = [e.partition(":")[2] or "both" for e in envs]
    if not set(keep) <= {"both", "angle", "distance"}:
        raise SystemExit(f"keepable: a requirement is 'angle' or 'distance', got {envs}")
    system = CartPole()
    initial = system.sample_initial(1000, torch.Generator().manual_seed(seed), "test", torch.float64)[index:index + 1]
    # Scripted environments ignore the state: one rollout gives each one's sequence [E, T, 2].
    u_e = torch.cat([rollout(system, system.baselines()["lqr_pos"], system.scripted_environments()[name],
                             initial, STEPS, generator=torch.Generator().manual_seed(seed + 1)).u_e.detach()
                     for name in env_names])
    E = len(env_names)
    # One controller against all of them: while the environments' actions so far agree, the
    # states agree, so a causal controller acts alike; the correction of those steps is shared.
    same = torch.tensor([bool((u_e[:, :t] == u_e[:1, :t]).all()) for t in range(STEPS)])
    force_max = system.params.force_max
    correction = torch.zeros(E, STEPS, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([correction], lr=0.05)
    best = (-math.inf, None, None)
    for it in range(iterations + 1):
        played = torch.where(same, correction[:1].expand(E, -1), correction)
        state, theta, dist = initial.expand(E, -1), [], []
        for t in range(STEPS):
            raw = system.defender_prior(system.observe_defender(state)) + played[:, t:t + 1]
            state = system.step(state, force_max * torch.tanh(raw), u_e[:, t], t * system.dt)
            theta.append(state[:, 2])
            dist.append(state[:, 0] - state[:, 4])
        theta, dist = torch.stack(theta, 1).abs(), torch.stack(dist, 1).abs()
        r_theta, r_dist = (THETA_REQ - theta) / THETA_REQ, (DIST_REQ - dist) / DIST_REQ
        rob = torch.stack([torch.minimum(a, d) if k == "both" else (a if k == "angle" else d)
                           for a, d, k in zip(r_theta, r_dist, keep)])
        hard = rob.min().item()
        if hard > best[0]:
            best = (hard, theta.amax(1).tolist(), dist.amax(1).tolist())
        if it == iterations:
            break
        opt.zero_grad()
        (torch.logsumexp(-200 * rob.reshape(1, -1), 1) / 200).sum().backward()  # minus the smooth minimum
        opt.step()
    verdict = "keeps both" if best[0] > 0 else "found no sequence that keeps both"
    verdict = verdict.replace("both", "what is asked") if set(keep) != {"both"} else verdict
    print(f"state {index} against {' and '.join(envs)} ({int(same.sum())} shared steps): {verdict}; "
          f"normalised robustness {best[0]:.4f}")
    for name, th, d in zip(env_names, best[1], best[2]):
        print(f"  {name}: peak |theta| {th:.4f} rad, peak |x - target| {d:.4f} m")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("tune", "speed", "witness", "robust", "keepable"))
    ap.add_argument("--env", default="pulse",
                    help="keepable: the scripted environment(s), comma-separated: one controller against each")
    ap.add_argument("--state", type=int, default=511, help="keepable: the test state's index")
    ap.add_argument("--iterations", type=int, default=1500, help="keepable: Adam steps")
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--states", type=int, default=100)
    ap.add_argument("--top", type=int, default=5)
    ap.add_argument("--steps", type=int, default=100, help="robust: the search's Adam steps per start")
    ap.add_argument("--filters", default="0,0.1,0.15,0.2", help="robust: lqr_smc's target-velocity filters [s]")
    ap.add_argument("--weights", default="10,1,1000,10,0.1",
                    help="robust: position-only LQRs, 'q_x,q_v,q_theta,q_omega,r' separated by ';'")
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.what == "tune":
        system = CartPole({"target_speed": args.speed})
        # The paper's distribution (the "test" split's; the train split adds mid-chase states).
        initial = system.sample_initial(args.states, torch.Generator().manual_seed(1), "test", torch.float64)
        cases = tune_cases()
        grid = lqr_grid()
        res = score(system, grid, initial, cases)
        _report("plain LQR", grid, res, args.top, lambda g: math.isinf(g["clip_dist"]) and math.isinf(g["clip_speed"]))
        _report("LQR, saturated errors allowed", grid, res, args.top)
        grid = smc_grid()
        res = score(system, grid, initial, cases)
        _report("LQR + sliding mode + position correction", grid, res, args.top)
        _report("... with an active sliding-mode term", grid, res, args.top, lambda g: g["smc_gain"] > 0)
    elif args.what == "robust":
        system = CartPole()
        initial = system.sample_initial(args.states, torch.Generator().manual_seed(1), "test", torch.float64)
        filters = [float(f) for f in args.filters.split(",")] if args.filters else []
        robust_study(initial, robust_controllers(system, filters, args.weights.split(";") if args.weights else []),
                     args.steps)
    elif args.what == "witness":
        witness_study(args.states, args.top)
    elif args.what == "keepable":
        keepable(args.env.split(","), args.state, args.iterations)
    else:
        halves = (0.5, 1.0, 1.5, 2.0, 3.0, 5.0)
        print("| V [m/s] | mu | " + " | ".join(f"P/2 = {h:g} s" for h in halves) + " | runaway |")
        print("|---|---|" + "---|" * (len(halves) + 1))
        for V in (0.5, 1.0, 1.5, 2.0, 3.0, 5.0):  # best of the 15 tunings of study_grid, per cell
            system = CartPole({"target_speed": V})
            initial = system.sample_initial(args.states, torch.Generator().manual_seed(2), "test", torch.float64)
            grid = study_grid()
            for mu in (0.0, 1.0):
                cases = [(f"{h}", h, mu, s) for h in (*halves, math.inf) for s in (1.0, -1.0)]
                res = score(system, grid, initial, cases)            # [tunings, cases]
                per = res.reshape(len(grid), -1, 2).min(-1).values   # worse of the two first signs
                best = per.max(0).values                             # best tuning per case
                print(f"| {V:g} | {mu:g} | " + " | ".join(f"{b:.2f}" for b in best.tolist()) + " |")


if __name__ == "__main__":
    main()
