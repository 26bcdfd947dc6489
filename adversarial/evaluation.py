"""Evaluation: every controller against every environment on one seeded test set.

Test set: ``n_test`` initial states from the plugin's ``"test"`` split (seeded by
``config.test_seed``), simulated for ``H_test`` steps in float64. Controllers: the trained
defender and each baseline; environments: the trained attacker and each scripted environment.
For every pair there is one batched rollout over all test states.

Per requirement ``phi`` a rollout scores ``rho = G(phi)`` at time 0: the minimum over the whole
trajectory of the requirement's robustness signal, exact semantics. It is *satisfied* if
``rho >= 0``, the verdict of ``stl check`` (:func:`satisfied`): the report's scenario files
re-check to the same verdict and robustness with ``stl check scenarios/spec.stl FILE.csv``.
Rows report, per test set, the satisfied fraction, the mean and the minimum of rho.

The attacker with a population of ``K`` members: every state is rolled out against every member
and the *per-state most violating member* is kept: a member whose rollout violates the spec (a
requirement the certificate covers, :meth:`System.certified_requirements`) if there is one, and among those (or if none does) the one with the lowest weighted robustness (the
spec's weights). This is what a test generator does (keep the worst scenario found), and it is stronger than
any single member; with ``K = 1`` it is the paper's attacker.

Test sets: ``"all"``; if :meth:`System.certify` certifies any state, also ``"viable"`` and
``"lost"`` (each only when non-empty), and ``"not lost"`` (viable and undetermined: every state
some defender might save) when there are both lost and undetermined states. On lost states the
*falsification rate* of an environment against a controller is the share of them where some
requirement is violated. On all test states, :meth:`Evaluation.attacker_strength` sets the
attacker's falsified share beside the best scripted environment's, per controller.

Rows also cover the plugin's :meth:`System.report_requirements` (e.g. one per part of the
system), scored on the same rollouts; they are reported only: the worst attacker member, the
scenarios and the falsification rates are those of the spec's requirements.

With ``eval_attacker_steps > 0`` the attacker is first adapted to each controller (see
:mod:`adversarial.adaptation`): the defender and every baseline each face two copies of the trained
attacker that were trained further against them (one on J, one as a falsifier; ``2 K`` members,
more with ``eval_falsifier_per_requirement``),
so that a baseline is not scored against an attacker that never saw it. With
``eval_refine_steps > 0`` the attacker then searches further, per test state its members did not
falsify: their most violating action sequence improved by local search against the controller
under test (:mod:`adversarial.refinement`), kept where it is more violating by the members' rule;
:attr:`Evaluation.network_falsified` records what the members found alone.

Every rollout of a pair uses the same noise seed, so the defender and a baseline face the same
noise sequence.

Scenarios (the traces the report saves, ``n_scenarios`` per controller) are ranked so that they
tell controllers apart: for controller ``c``, first the test states where ``c`` violates the
spec against the attacker and another controller satisfies it, by the margin of the best other
controller over ``c`` (largest first: "fails where X succeeds"); then, to fill up, the states
with ``c``'s lowest combined robustness ("most violating"). Hopeless states, which every
controller fails, come only after every state that some other controller saves.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from adversarial.adaptation import adapted_attacker
from adversarial.config import TrainConfig
from adversarial.errors import PluginError
from adversarial.game import checked_signals, per_member, repeat_members
from adversarial.objective import combine
from adversarial.policies import (
    AttackerEnvironment,
    AttackerPopulation,
    Defender,
    DefenderController,
)
from adversarial.refinement import refine
from adversarial.rollout import Rollout, rollout
from adversarial.system import Controller, Environment, System, Verdict, certified_names

__all__ = ["ATTACKER", "DEFENDER", "EVERY_REQUIREMENT", "Evaluation", "PairResult", "evaluate", "mcnemar_p", "satisfied"]

DEFENDER, ATTACKER = "defender", "attacker"
# The requirement name of :meth:`Evaluation.paired`'s joint rows (a spec name cannot hold spaces).
EVERY_REQUIREMENT = "every requirement"


@dataclass(frozen=True)
class PairResult:
    """One (controller, environment) pair over the test set.

    Attributes:
        robustness: requirement -> ``[N]`` float64, ``G(phi)`` at time 0 of each rollout.
        combined: ``[N]`` weighted mean over requirements (the spec's weights).
        rollout: the float64 CPU rollout ``[N, H_test + 1, S]`` (kept for the attacker only).
    """

    controller: str
    environment: str
    robustness: dict[str, np.ndarray]
    combined: np.ndarray
    rollout: Rollout | None = None


@dataclass
class Evaluation:
    """Everything the report needs.

    Attributes:
        rows: ``{"controller", "environment", "test_set", "requirement", "satisfied_fraction",
            "robustness_mean", "robustness_min"}`` dicts.
        certification: counts ``{"viable", "lost", "undetermined"}``.
        codes: ``[N]`` certification code of each test state.
        falsification: ``{"controller", "environment", "lost_states", "requirements",
            "falsified_fraction"}``: the share of the lost states where the environment violates
            one of ``requirements`` (the certified ones).
        scenarios: per controller, the test states against the attacker that tell it apart
            from the other controllers (see :func:`evaluate`): ``{"controller", "rank",
            "state_index", "robustness", "violated", "requirements", "why", "best_other",
            "best_other_robustness"}``.
        pairs: ``(controller, environment)`` -> :class:`PairResult`.
        time: ``[H_test + 1]`` seconds.
        initial: ``[N, S]`` float64 test states.
        controllers, environments: names, in report order.
        spec: the spec evaluated (thresholds for the plots).
        reported: names of the plugin's :meth:`System.report_requirements` (rows only).
        certified: names of the spec's requirements the certificate speaks about
            (:meth:`System.certified_requirements`; empty: all of them); falsification counts
            their violations, and so does the sweep score.
        network_falsified: per controller, ``[N]`` bool: the test states the attacker's
            members falsified before the refinement (``eval_refine_steps > 0``; empty without
            it), so that the report tells what the network found from what the search added.
        own_falsified: per controller, ``[N]`` bool: those falsified by the members and the
            search from their own sequences, before any search from a scripted environment's
            (``eval_refine_from_scripted``); what :meth:`attacker_strength` compares with the
            scripted environments, which a search seeded with them would beat by construction.
    """

    rows: list[dict[str, Any]]
    certification: dict[str, int]
    codes: np.ndarray
    falsification: list[dict[str, Any]]
    scenarios: list[dict[str, Any]]
    pairs: dict[tuple[str, str], PairResult]
    time: np.ndarray
    initial: torch.Tensor
    controllers: list[str] = field(default_factory=list)
    environments: list[str] = field(default_factory=list)
    spec: Any = None
    reported: list[str] = field(default_factory=list)
    certified: list[str] = field(default_factory=list)
    network_falsified: dict[str, np.ndarray] = field(default_factory=dict)
    own_falsified: dict[str, np.ndarray] = field(default_factory=dict)

    def certified_scores(self, pair: PairResult) -> dict[str, np.ndarray]:
        """``pair``'s robustness per requirement, restricted to :attr:`certified`."""
        return {k: v for k, v in pair.robustness.items() if not self.certified or k in self.certified}

    def falsified(self, controller: str, environment: str) -> np.ndarray:
        """``[N]`` bool: the test states where ``environment`` makes ``controller`` violate some
        requirement of :attr:`certified` (what the score and the attacker's strength count)."""
        scores = self.certified_scores(self.pairs[controller, environment])
        return ~np.stack([satisfied(r) for r in scores.values()]).all(axis=0)

    def attacker_strength(self) -> list[dict[str, Any]]:
        """Per controller, the share of all test states (lost ones included) the attacker
        falsifies beside the best scripted environment's: a weaker attacker is a weak test
        generator, and a controller that looks good against it may only face a weak attacker.

        Returns:
            ``{"controller", "states", "attacker", "best_scripted", "scripted",
            "at_least_as_strong"}`` dicts (``best_scripted`` ``None`` without scripted
            environments); empty without an attacker.

        Example:
            >>> ok, bad = np.array([0.1, 0.2]), np.array([-0.1, 0.2])
            >>> ev = Evaluation(rows=[], certification={}, codes=np.zeros(2), falsification=[],
            ...                 scenarios=[], time=np.zeros(1), initial=None, controllers=["pd"],
            ...                 environments=["attacker", "brake"],
            ...                 pairs={("pd", "attacker"): PairResult("pd", "attacker", {"r": bad}, bad),
            ...                        ("pd", "brake"): PairResult("pd", "brake", {"r": ok}, ok)})
            >>> ev.attacker_strength()[0]["attacker"], ev.attacker_strength()[0]["at_least_as_strong"]
            (0.5, True)
        """
        if ATTACKER not in self.environments:
            return []
        out = []
        for c in self.controllers:
            rates = {e: float(self.falsified(c, e).mean()) for e in self.environments}
            scripted = {e: v for e, v in rates.items() if e != ATTACKER}
            best = max(scripted, key=scripted.__getitem__, default=None)
            network, own = self.network_falsified.get(c), self.own_falsified.get(c)
            own_rate = rates[ATTACKER] if own is None else float(own.mean())
            out.append({"controller": c, "states": int(len(self.codes)), "attacker": rates[ATTACKER],
                        "network": None if network is None else float(network.mean()),
                        "own": None if own is None else own_rate,
                        "best_scripted": best, "scripted": scripted.get(best, 0.0),
                        "at_least_as_strong": own_rate >= scripted.get(best, 0.0)})
        return out

    def paired(self) -> list[dict[str, Any]]:
        """The defender against each baseline, state by state, per environment and requirement.

        A satisfied fraction tells how many states each controller keeps, not whether they
        keep the same ones: a difference of a few states out of a thousand may be a few
        states each loses that the other keeps. Per (baseline, environment, requirement) and
        test set (``"all"`` and, where the rows have it, ``"not lost"``): how many
        states only the defender satisfies (``defender_only``), how many only the baseline
        (``baseline_only``), and the exact two-sided McNemar p-value of that split
        (:func:`mcnemar_p`): small when the difference is more than a coin would give on
        those discordant states. Against the attacker each controller faces its own adapted
        attacker, so that row compares the worst case found per controller. The requirement
        :data:`EVERY_REQUIREMENT` is the joint verdict (no certified requirement violated, as
        :meth:`falsified` counts), where a baseline that keeps one requirement by losing the
        other counts as losing the state (only with two requirements or more).

        Example:
            >>> keep, lose = np.array([0.1, 0.1, 0.1]), np.array([-0.1, 0.1, 0.1])
            >>> ev = Evaluation(rows=[], certification={}, codes=np.zeros(3), falsification=[],
            ...                 scenarios=[], time=np.zeros(1), initial=None,
            ...                 controllers=["defender", "pd"], environments=["brake"],
            ...                 pairs={("defender", "brake"): PairResult("defender", "brake", {"r": keep}, keep),
            ...                        ("pd", "brake"): PairResult("pd", "brake", {"r": lose}, lose)})
            >>> row = ev.paired()[0]
            >>> row["defender_only"], row["baseline_only"], row["p_value"]
            (1, 0, 1.0)
        """
        if DEFENDER not in self.controllers:
            return []
        sets = {k: v for k, v in _test_sets(np.asarray(self.codes)).items() if k in ("all", "not lost")}
        out = []
        for base in (c for c in self.controllers if c != DEFENDER):
            for env in self.environments:
                ours, theirs = self.pairs[DEFENDER, env], self.pairs[base, env]
                kept = {req: (satisfied(rho), satisfied(theirs.robustness[req]))
                        for req, rho in ours.robustness.items()}
                if len(kept) > 1:
                    # A baseline may keep one requirement by giving up another: the joint verdict.
                    kept[EVERY_REQUIREMENT] = (~self.falsified(DEFENDER, env), ~self.falsified(base, env))
                for req, (mine, other) in kept.items():
                    for test_set, mask in sets.items():
                        a = int((mine & ~other & mask).sum())
                        b = int((other & ~mine & mask).sum())
                        out.append({"baseline": base, "environment": env, "test_set": test_set,
                                    "requirement": req, "defender_only": a, "baseline_only": b,
                                    "p_value": mcnemar_p(a, b)})
        return out


def mcnemar_p(a: int, b: int) -> float:
    """Exact two-sided McNemar p-value of ``a`` against ``b`` discordant pairs (a binomial test
    of ``min(a, b)`` successes in ``a + b`` fair coin flips); 1 without discordant pairs.

    Example:
        >>> mcnemar_p(0, 3), mcnemar_p(1, 1), round(mcnemar_p(0, 10), 4)
        (0.25, 1.0, 0.002)
    """
    n = a + b
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(a, b) + 1)) / 2.0**n
    return min(1.0, 2 * tail)


def satisfied(rho: np.ndarray) -> np.ndarray:
    """The verdict of a robustness value: ``rho >= 0``, the convention of ``stl check`` (a signal
    touching a non-strict bound, robustness 0, satisfies it)."""
    return np.asarray(rho) >= 0


def _requirement_scores(system: System, spec: Any, states: torch.Tensor, where: str = ""
                        ) -> dict[str, torch.Tensor]:
    from stl.syntax import Always

    # The NumPy backend is the reference exact monitor (float64, O(T) windows).
    signals = {k: v.detach().cpu().double().numpy()
               for k, v in checked_signals(system, states, where).items()}
    return {req.name: torch.from_numpy(Always(req.formula).robustness(signals, dt=system.dt)[..., 0])
            .to(states.device) for req in spec.requirements}


def _run_pair(system: System, spec: Any, controller: Controller, environment: Environment,
              initial: torch.Tensor, steps: int, seed: int, members: int, where: str,
              certified: list[str]) -> tuple[dict, Rollout]:
    gen = torch.Generator(device=initial.device).manual_seed(seed)
    n = initial.shape[0]
    with torch.no_grad():
        run = rollout(system, controller, environment, repeat_members(initial, members), steps,
                      generator=gen, where=where)
    scores = _requirement_scores(system, spec, run.states, where)
    return _most_violating(spec, scores, run, members, n, certified)


def _most_violating(spec: Any, scores: dict[str, torch.Tensor], run: Rollout, members: int, n: int,
                    certified: list[str]) -> tuple[dict[str, torch.Tensor], Rollout]:
    """Per state, of ``members`` candidate rollouts (member-major rows), the one a test generator
    keeps: a rollout that violates the spec if there is one, and among those (or if none does)
    the one with the lowest weighted robustness, whatever its weighted robustness. "Violates"
    counts the certified requirements: one the certificate does not cover may be violated by
    every member."""
    if members == 1:
        return scores, run
    combined = per_member(combine(spec, scores), members)
    violated = per_member(_violated(scores, certified), members)
    shift = (combined.max() - combined.min() + 1).clamp_min(1)
    rows = (torch.where(violated, combined - shift, combined).argmin(dim=0) * n
            + torch.arange(n, device=combined.device))
    scores = {k: v[rows] for k, v in scores.items()}
    return scores, Rollout(run.states[rows], run.u_a[rows], run.u_e[rows], run.time)


def _refined(system: System, spec: Any, controller: Controller, initial: torch.Tensor,
             scores: dict[str, torch.Tensor], run: Rollout, config: TrainConfig, where: str,
             certified: list[str], scripted: dict[str, Environment]
             ) -> tuple[dict[str, torch.Tensor], Rollout, torch.Tensor]:
    """The attacker's most violating rollouts with every state not yet falsified refined by
    local search (:func:`~adversarial.refinement.refine`), the more violating kept per state.

    The search starts from the members' sequences, then (``eval_refine_from_scripted``) from
    each scripted environment's, each time on the states nothing has falsified yet. Returns the
    scores, the rollouts and the ``[N]`` falsified flags after the members' own start alone.
    """
    n = initial.shape[0]
    seed = config.test_seed + 1
    starts: list[tuple[str, Environment | None]] = [(ATTACKER, None)]
    if config.eval_refine_from_scripted:
        starts += list(scripted.items())
    own = None
    for label, environment in starts:
        start = run if environment is None else _run_pair(
            system, spec, controller, environment, initial, config.H_test, seed, 1, f"{where} (from {label})",
            certified)[1]
        searched = refine(system, spec, controller, initial, start, config.eval_refine_steps,
                          config.eval_refine_lr, seed=seed, requirements=certified,
                          rows=~_violated(scores, certified), where=f"{where} (from {label})")
        refined, run_r = _run_pair(system, spec, controller, searched, initial, config.H_test, seed, 1,
                                   f"{where} (refined from {label})", certified)
        both = {k: torch.cat([scores[k], refined[k]]) for k in scores}
        runs = Rollout(torch.cat([run.states, run_r.states]), torch.cat([run.u_a, run_r.u_a]),
                       torch.cat([run.u_e, run_r.u_e]), run.time)
        scores, run = _most_violating(spec, both, runs, 2, n, certified)
        if own is None:
            own = _violated(scores, certified)
    return scores, run, own


def _rank_scenarios(pairs: dict[tuple[str, str], PairResult], controllers: list[str], n: int
                    ) -> list[dict[str, Any]]:
    """The ``n`` scenarios per controller that tell it apart from the others (see :func:`evaluate`).

    Against the attacker, for controller ``c`` and test state ``i``: ``margin = rho_c(i) -
    max over the other controllers of rho(i)`` (combined robustness). First the states that ``c``
    violates and another controller satisfies, most negative margin first ("fails where X
    succeeds"); then, to fill ``n``, the remaining states by margin ("weaker than X": where ``c``
    falls furthest behind the best other controller, both failing or both succeeding), ties by
    ``c``'s own robustness. Without another controller: by robustness ("most violating").
    """
    out = []
    combined = {c: pairs[c, ATTACKER].combined for c in controllers}
    for c in controllers:
        pair, others = pairs[c, ATTACKER], [o for o in controllers if o != c]
        own = combined[c]
        if others:
            stack = np.stack([combined[o] for o in others])
            best = stack.max(axis=0)
            best_name = [others[j] for j in stack.argmax(axis=0)]
            telling = ~satisfied(own) & satisfied(best)
        else:
            best, best_name, telling = np.full_like(own, np.nan), [None] * len(own), np.zeros(len(own), bool)
        first = np.flatnonzero(telling)
        first = first[np.argsort((own - best)[first], kind="stable")]
        rest = np.flatnonzero(~telling)
        if others:
            rest = rest[np.lexsort((own[rest], (own - best)[rest]))]
        else:
            rest = rest[np.argsort(own[rest], kind="stable")]
        for rank, idx in enumerate(np.concatenate([first, rest])[:n]):
            why = (f"fails where {best_name[idx]} succeeds" if telling[idx]
                   else f"weaker than {best_name[idx]}" if others else "most violating")
            out.append({
                "controller": c, "rank": rank + 1, "state_index": int(idx),
                "robustness": float(own[idx]),
                "violated": [k for k, v in pair.robustness.items() if not satisfied(v[idx])],
                "requirements": {k: float(v[idx]) for k, v in pair.robustness.items()},
                "why": why,
                "best_other": best_name[idx],
                "best_other_robustness": None if best_name[idx] is None else float(best[idx]),
            })
    return out


def _test_sets(codes: np.ndarray) -> dict[str, np.ndarray]:
    """The test sets of the module docstring, as masks over the certification ``codes``."""
    sets = {"all": np.ones(len(codes), dtype=bool)}
    if (codes != Verdict.UNDETERMINED).any():
        for name, code in (("viable", Verdict.VIABLE), ("lost", Verdict.LOST)):
            if (codes == code).any():
                sets[name] = codes == code
        if (codes == Verdict.LOST).any() and (codes == Verdict.UNDETERMINED).any():
            sets["not lost"] = codes != Verdict.LOST
    return sets


def _float64(module: torch.nn.Module) -> Any:
    return copy.deepcopy(module).to(torch.float64)


def _rows(ctrl: str, env: str, scores: dict[str, np.ndarray], sets: dict[str, np.ndarray]) -> list[dict]:
    rows = []
    for test_set, mask in sets.items():
        for req, rho in scores.items():
            sub = rho[mask]
            rows.append({
                "controller": ctrl, "environment": env, "test_set": test_set, "requirement": req,
                "satisfied_fraction": float(satisfied(sub).mean()),
                "robustness_mean": float(sub.mean()),
                "robustness_min": float(sub.min()),
            })
    return rows


def evaluate(
    system: System,
    spec: Any,
    defender: Defender,
    attacker: AttackerPopulation,
    config: TrainConfig,
) -> Evaluation:
    """Evaluate the trained players and the plugin's baselines and scripted environments.

    Args:
        system: the plugin instance.
        spec: the parsed spec (as used in training).
        defender, attacker: the trained networks (copied to float64; the originals are untouched).
        config: supplies ``n_test``, ``H_test``, ``test_seed``, ``device``, ``n_scenarios``.

    Returns:
        the :class:`Evaluation`.
    """
    device = torch.device(config.device)
    gen = torch.Generator().manual_seed(config.test_seed)
    initial = system.sample_initial(config.n_test, gen, "test", torch.float64).to(device)
    with torch.no_grad():
        codes = system.certify(initial, config.H_test).cpu().numpy()
    sets = _test_sets(codes)
    certification = {"viable": int((codes == Verdict.VIABLE).sum()), "lost": int((codes == Verdict.LOST).sum()),
                     "undetermined": int((codes == Verdict.UNDETERMINED).sum())}

    controllers: dict[str, Controller] = {DEFENDER: DefenderController(_float64(defender))}
    controllers.update(system.baselines())
    environments: dict[str, tuple[Environment, int]] = {
        ATTACKER: (AttackerEnvironment(_float64(attacker)), attacker.members)
    }
    environments.update({k: (v, 1) for k, v in system.scripted_environments().items()})
    adapted: dict[str, tuple[Environment, int]] = {}
    if config.eval_attacker_steps > 0:
        frozen = copy.deepcopy(defender).requires_grad_(False)
        for cname, controller in controllers.items():
            target = DefenderController(frozen) if cname == DEFENDER else controller
            population = adapted_attacker(system, spec, target, attacker, config, config.eval_attacker_steps,
                                          seed=config.test_seed + 7, name=cname)
            adapted[cname] = (AttackerEnvironment(_float64(population)), population.members)

    certified = certified_names(system, spec)
    reported = system.report_requirements(spec)
    if reported is not None:
        clash = sorted(set(reported.names) & set(spec.names))
        if clash:
            raise PluginError(f"plugin '{system.name}': report_requirements() repeats the spec's "
                              f"requirement name(s) {', '.join(clash)}")
        reported.check_signals(system.signal_names())
    rows: list[dict[str, Any]] = []
    falsification: list[dict[str, Any]] = []
    pairs: dict[tuple[str, str], PairResult] = {}
    network: dict[str, np.ndarray] = {}
    own: dict[str, np.ndarray] = {}
    scripted = {k: env for k, (env, _) in environments.items() if k != ATTACKER}
    lost = codes == Verdict.LOST
    for cname, controller in controllers.items():
        for ename, (environment, members) in environments.items():
            if ename == ATTACKER:
                environment, members = adapted.get(cname, (environment, members))
            where = f"in evaluation ({cname} against {ename})"
            scores_t, run = _run_pair(system, spec, controller, environment, initial,
                                      config.H_test, config.test_seed + 1, members, where, certified)
            if ename == ATTACKER and config.eval_refine_steps > 0:
                network[cname] = _violated(scores_t, certified).cpu().numpy()
                scores_t, run, own_flags = _refined(system, spec, controller, initial, scores_t, run, config,
                                                    where, certified, scripted)
                own[cname] = own_flags.cpu().numpy()
            scores = {k: v.cpu().numpy() for k, v in scores_t.items()}
            combined = combine(spec, scores)
            keep = None
            if ename == ATTACKER:
                keep = Rollout(run.states.cpu(), run.u_a.cpu(), run.u_e.cpu(), run.time.cpu())
            pairs[cname, ename] = PairResult(cname, ename, scores, combined, keep)
            extra = {}
            if reported is not None:
                extra = {k: v.cpu().numpy() for k, v in _requirement_scores(
                    system, reported, run.states, where).items()}
            rows += _rows(cname, ename, {**scores, **extra}, sets)
            if lost.any():
                violated = np.stack([~satisfied(scores[k]) for k in certified]).any(axis=0)
                falsification.append({"controller": cname, "environment": ename,
                                      "lost_states": int(lost.sum()), "requirements": certified,
                                      "falsified_fraction": float(violated[lost].mean())})

    scenarios = _rank_scenarios(pairs, list(controllers), config.n_scenarios)
    time = (torch.arange(config.H_test + 1, dtype=torch.float64) * system.dt).numpy()
    return Evaluation(rows, certification, codes, falsification, scenarios, pairs, time,
                      initial.cpu(), list(controllers), list(environments), spec,
                      list(reported.names) if reported is not None else [],
                      [] if certified == list(spec.names) else certified, network, own)


def _violated(scores: dict[str, torch.Tensor], certified: list[str]) -> torch.Tensor:
    return torch.stack([scores[k] < 0 for k in certified]).any(dim=0)

