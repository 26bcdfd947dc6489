"""One number per run: the defender's worst satisfied fraction where the game is winnable.

A sweep ranks configurations by this score; ``advtrain`` writes it to ``score.json``.

* **States.** The test states that :meth:`System.certify` does not certify *lost* (viable and
  undetermined ones; all of them for a plugin that certifies nothing). On a lost state some
  environment beats every controller, so scoring there can only reward luck or an attacker
  that forgot an attack: a sweep must not win by exploiting them.
* **Satisfied.** A rollout satisfies the spec when every requirement holds over the whole test
  trajectory (``G(requirement)`` at time 0 is ``>= 0`` for each of them:
  :func:`~adversarial.evaluation.satisfied`, the verdict of the report and of ``stl check``).
  "Every requirement" is every one the certificate speaks about
  (:meth:`System.certified_requirements`, all by default): where the certificate covers part of
  the spec, "not lost" says nothing about the rest, which may be lost everywhere (an energy
  budget behind a leader at full throttle); the rest still weighs in the tie-break.
* **Worst.** The defender's satisfied fraction on those states against every environment of the
  evaluation (the trained attacker, adapted to the defender when ``eval_attacker_steps > 0``
  and its scenarios refined when ``eval_refine_steps > 0``, and every scripted environment);
  the score is the minimum over the environments.
* **Ties** are broken by the mean weighted robustness on the same states, again the minimum over
  the environments (it is on the spec's normalised scale).
* **The attacker is checked.** A run trains its own attacker, so a configuration that trains a
  weak one would face a weak adapted attacker and look better. The score therefore records the
  attacker's falsification rate against the defender on *all* test states (lost ones included,
  where an attack is known to exist) next to the best scripted environment's; an attacker below
  that rate is *weak* (:attr:`Score.weak_attacker`), and a sweep ranks such runs after every run
  whose attacker is not (``docs/sweeps.md``).

Example:
    >>> s = Score(0.95, 0.12, "full_brake", 175)
    >>> s.key() > Score(0.95, 0.10, "attacker", 175).key()
    True
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from adversarial.evaluation import ATTACKER, DEFENDER, Evaluation
from adversarial.system import Verdict

__all__ = ["SCORE_JSON", "Score", "progress_score", "read_score", "score_evaluation"]

SCORE_JSON = "score.json"


@dataclass(frozen=True)
class Score:
    """The sweep score of one evaluation.

    Attributes:
        value: the defender's worst satisfied fraction over the environments, on the states not
            certified lost (``nan`` if every test state is lost).
        tiebreak: the worst mean weighted robustness over the environments, on the same states.
        environment: the environment that gave ``value`` (the first one on a tie).
        states: how many test states were scored.
        attacker_rate: the trained (adapted) attacker's falsification rate against the
            defender, on every test state (``nan``: not measured).
        scripted_rate: the highest falsification rate of a scripted environment against the
            defender, on every test state (``nan``: the plugin has none).
        scripted_best: the scripted environment with that rate.
    """

    value: float
    tiebreak: float
    environment: str
    states: int
    attacker_rate: float = math.nan
    scripted_rate: float = math.nan
    scripted_best: str = ""

    @property
    def weak_attacker(self) -> bool:
        """The attacker falsified fewer test states than the best scripted environment.

        Example:
            >>> Score(0.9, 0.1, "attacker", 10, attacker_rate=0.2, scripted_rate=0.3).weak_attacker
            True
        """
        return self.attacker_rate < self.scripted_rate  # False when either is nan

    def key(self) -> tuple[float, float]:
        """Sort key, larger is better; ``nan`` sorts below every number."""
        def finite(x: float) -> float:
            return -math.inf if math.isnan(x) else x

        return finite(self.value), finite(self.tiebreak)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (``nan`` becomes ``None``)."""
        return {k: None if isinstance(v, float) and math.isnan(v) else v
                for k, v in asdict(self).items()}


def score_evaluation(evaluation: Evaluation) -> Score:
    """The :class:`Score` of an :func:`~adversarial.evaluation.evaluate` result.

    Example:
        >>> import numpy as np
        >>> from adversarial.evaluation import PairResult
        >>> from adversarial.system import Verdict as V
        >>> pair = lambda env, rho: PairResult("defender", env, {"r": np.array(rho)}, np.array(rho))
        >>> ev = Evaluation(rows=[], certification={}, codes=np.array([V.VIABLE, V.VIABLE, V.LOST]),
        ...                 falsification=[], scenarios=[], time=np.zeros(1), initial=None,
        ...                 pairs={("defender", "attacker"): pair("attacker", [0.5, -0.1, -1.0]),
        ...                        ("defender", "brake"): pair("brake", [0.2, 0.3, -1.0])},
        ...                 controllers=["defender"], environments=["attacker", "brake"])
        >>> s = score_evaluation(ev)
        >>> s.value, s.tiebreak, s.environment, s.states
        (0.5, 0.2, 'attacker', 2)
        >>> round(s.attacker_rate, 3), round(s.scripted_rate, 3), s.scripted_best, s.weak_attacker
        (0.667, 0.333, 'brake', False)
    """
    keep = np.asarray(evaluation.codes) != Verdict.LOST
    n = int(keep.sum())
    worst, tiebreak, where = math.inf, math.inf, ""
    rates = {}
    for env in evaluation.environments:
        pair = evaluation.pairs[DEFENDER, env]
        ok_all = ~evaluation.falsified(DEFENDER, env)
        rates[env] = float(1.0 - ok_all.mean())
        if n == 0:
            continue
        fraction = float(ok_all[keep].mean())
        if fraction < worst:
            worst, where = fraction, env
        tiebreak = min(tiebreak, float(np.asarray(pair.combined)[keep].mean()))
    scripted = {k: v for k, v in rates.items() if k != ATTACKER}
    best = max(scripted, key=scripted.__getitem__, default="")
    checks = {"attacker_rate": rates.get(ATTACKER, math.nan),
              "scripted_rate": scripted.get(best, math.nan), "scripted_best": best}
    if n == 0:
        return Score(math.nan, math.nan, evaluation.environments[0], 0, **checks)
    return Score(worst, tiebreak, where, n, **checks)


def read_score(run_dir: str | Path) -> Score | None:
    """The score a run directory holds (``score.json``), or ``None`` if it has none yet."""
    path = Path(run_dir) / SCORE_JSON
    if not path.is_file():
        return None
    data = json.loads(path.read_text())

    def number(x: Any) -> float:
        return math.nan if x is None else float(x)

    return Score(number(data["value"]), number(data["tiebreak"]), str(data["environment"]),
                 int(data["states"]), number(data.get("attacker_rate")),
                 number(data.get("scripted_rate")), str(data.get("scripted_best", "")))


def progress_score(system: Any, spec: Any, defender: Any, attacker: Any, config: Any,
                   states: int) -> Score:
    """A cheap :class:`Score` during training: ``states`` test states, the attacker not adapted
    and its scenarios not refined.

    It runs :func:`~adversarial.evaluation.evaluate` with ``n_test = states``,
    ``eval_attacker_steps = 0`` and ``eval_refine_steps = 0``, and leaves every random generator
    as it found it, so training that is interrupted by progress scores computes the same numbers
    as training that is not.
    """
    import random

    import torch

    from adversarial.evaluation import evaluate

    saved = torch.get_rng_state(), np.random.get_state(), random.getstate()
    try:
        cfg = config.replace(n_test=states, eval_attacker_steps=0, eval_refine_steps=0, n_scenarios=0)
        return score_evaluation(evaluate(system, spec, defender, attacker, cfg))
    finally:
        torch.set_rng_state(saved[0])
        np.random.set_state(saved[1])
        random.setstate(saved[2])
