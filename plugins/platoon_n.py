"""n-car platoon (paper, Sec. 4.2, last paragraph): one adversarial leader, n - 1 defended followers.

Car 0 is the leader, driven by the attacker; car ``i`` (``1 <= i < n``) follows car ``i - 1``
and is driven by a copy of the *same* defender network, on its own observation (the speed of
the car in front, its own speed, its gap). The default spec (``specs/platoon-n.stl``) keeps every
gap ``d_i = x_{i-1} - x_i`` within ``[2, 10]`` m. Cars are those of the two-car platoon
(:mod:`stl_adversarial_plugins._vehicle`); the pair-wise certification reuses :class:`stl_adversarial_plugins.platoon.Platoon`.
Full documentation: ``docs/platoon-n.md``.

State ``[B, 2n]``, the cars in order, leader first:

=============== ======== =========== ===================================
name            unit     bounds      meaning
=============== ======== =========== ===================================
``x{i}``        m        --          position of car ``i``
``v{i}``        m/s      [0, 37]     speed of car ``i``
=============== ======== =========== ===================================

Actions: the attacker commands ``a0`` (the leader's acceleration, m/s^2, ``[-5, 5]``); the
defender commands ``a1 .. a{n-1}`` (each follower's, same box). The defender declares
``defender_copies = n - 1``: its observation is ``n - 1`` blocks ``(v{i-1}, v{i}, d{i})`` and one
network maps each block to that follower's action, so a defender trained on ``n`` cars runs on
any other number of cars.

Signals: ``d1 .. d{n-1}`` (gaps, m), ``d_min`` and ``d_max`` (smallest / largest gap at each
sample, m), ``v0 .. v{n-1}`` (speeds, m/s).

Example:
    >>> import torch
    >>> sys = PlatoonN({"cars": 3})
    >>> s0 = sys.sample_initial(2, torch.Generator().manual_seed(0), "test", torch.float64)
    >>> s1 = sys.step(s0, torch.zeros(2, 2, dtype=torch.float64), torch.zeros(2, 1, dtype=torch.float64), 0.0)
    >>> s1.shape, sys.signal_names()[:4]
    (torch.Size([2, 6]), ('d1', 'd2', 'd_min', 'd_max'))
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from adversarial.profiles import Scripted, schedule
from adversarial.rollout import rollout
from adversarial.system import ActionSpace, Controller, Environment, Signal, System, Verdict
from stl.spec import Spec, parse_spec

from . import spec_file
from ._chain import chain_violation
from ._vehicle import run_accelerations
from .platoon import (
    CERT_TOL,
    GAP_MAX,
    GAP_MIN,
    LOST_LEADERS,
    Platoon,
    PlatoonParams,
    leader_profiles,
)

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["MAX_CARS", "MIN_CARS", "PerFollower", "PlatoonN", "PlatoonNParams",
           "string_stability"]

SPEC_PATH = spec_file("platoon-n.stl")
MIN_CARS, MAX_CARS = 2, 50
_OBS_PER_CAR = ("v_front", "v_self", "gap")


def _declarations(n: int) -> dict[str, Any]:
    """State names, signals, action boxes and observations of an ``n``-car platoon."""
    followers = range(1, n)
    box = ActionSpace(tuple(f"a{i}" for i in followers), (-5.0,) * (n - 1), (5.0,) * (n - 1),
                      ("m/s^2",) * (n - 1))
    return {
        "state_names": tuple(f"{q}{i}" for i in range(n) for q in ("x", "v")),
        "signals": (
            *(Signal(f"d{i}", "m", f"gap x{i - 1} - x{i}") for i in followers),
            Signal("d_min", "m", "smallest gap"),
            Signal("d_max", "m", "largest gap"),
            *(Signal(f"v{i}", "m/s", "leader speed" if i == 0 else f"speed of follower {i}")
              for i in range(n)),
        ),
        "defender_action": box,
        "attacker_action": ActionSpace(("a0",), (-5.0,), (5.0,), ("m/s^2",)),
        "defender_obs": tuple(f"{name}{i}" for i in followers for name in _OBS_PER_CAR),
        "attacker_obs": ("v0", "v1", "d1", "d_min", "d_max"),
        "defender_copies": n - 1,
    }


@dataclass(frozen=True)
class PlatoonNParams(PlatoonParams):
    """The two-car platoon's car constants (:class:`stl_adversarial_plugins.platoon.PlatoonParams`) and the
    number of cars.

    ``advtrain --plugin platoon-n --system cars=8``, ``[system] cars = 8`` in a TOML config, or
    ``PlatoonN(params={"cars": 8})``.
    """

    cars: int = field(default=4, metadata={
        "doc": f"number of cars including the leader, {MIN_CARS} to {MAX_CARS}", "unit": "1"})
    # 20 m: far above the gap differences that matter, so the gradient of d_min is close to the
    # mean over the gaps (each follower learns from its own gap); docs/platoon-n.md, "Training".
    gap_softness: float = field(default=20.0, metadata={
        "doc": "temperature of the softmin/softmax that spreads the gradient of d_min and d_max "
               "over the gaps (their values stay exact; 0: the gradient of the hard min/max)",
        "unit": "m"})

    def __post_init__(self) -> None:
        super().__post_init__()
        if not MIN_CARS <= self.cars <= MAX_CARS:
            raise ValueError(f"cars = {self.cars!r}: expected an integer in [{MIN_CARS}, {MAX_CARS}]")
        if not 0 <= self.gap_softness < 1e3:
            raise ValueError(f"gap_softness = {self.gap_softness!r}: expected a number in [0, 1000) m")

    def car_params(self) -> PlatoonParams:
        """The constants of one car (everything but ``cars`` and ``gap_softness``)."""
        return PlatoonParams(**{f.name: getattr(self, f.name) for f in fields(PlatoonParams)})


class PlatoonN(System):
    """``cars`` cars on a line; every follower keeps ``2 <= d_i <= 10`` m behind its predecessor.

    Args:
        params: :class:`PlatoonNParams` (or a mapping of its fields): the number of cars and the
            car constants of the two-car platoon.
        dt: step length [s] (default 0.05, the paper's).

    Raises:
        ConfigError: ``cars`` out of ``[2, 50]``, or a bad car constant or ``dt``.
    """

    name = "platoon-n"
    description = "n-car platoon: adversarial leader, followers run copies of one defender (paper Sec. 4.2)"
    noise_dim = 2
    default_spec = SPEC_PATH
    dt = 0.05
    Params = PlatoonNParams
    # The shared defender maps one follower's (v_front, v_self, gap) to its acceleration and the
    # attacker sees five numbers whatever the size: the networks fit every number of cars, and
    # every car constant the two-car platoon lets change.
    evaluation_params = ("cars", "gap_softness", *Platoon.evaluation_params)
    # The two-car recipe (docs/training.md): the same horizon curriculum, worst-case scripted
    # leaders in the defender's objective and a diverse attacker population; twice the
    # iterations (each follower's gradient is a share of the mean over the gaps, docs/platoon-n.md).
    default_hparams = {**Platoon.default_hparams, "iterations": 240, "batch_size": 128}

    def __init__(self, params: Any = None, *, dt: float | None = None) -> None:
        super().__init__(params, dt=dt)
        self.cars = self.params.cars
        self._pair = Platoon(self.params.car_params(), dt=self.dt)
        for key, value in _declarations(self.cars).items():
            setattr(self, key, value)

    @property
    def car(self):
        """Every car's limits and friction (:class:`stl_adversarial_plugins._vehicle.CarModel`)."""
        return self._pair.car

    # --- dynamics -------------------------------------------------------------------------

    def step(self, state: torch.Tensor, u_a: torch.Tensor, u_e: torch.Tensor, t: float) -> torch.Tensor:
        """Next state ``[B, 2n]`` from ``state [B, 2n]``, followers ``u_a [B, n-1]``, leader ``u_e [B, 1]``.

        Every car advances in one tensor operation (no loop over cars).
        """
        x, v = state[..., 0::2], state[..., 1::2]
        a = torch.cat((u_e[..., :1], u_a), dim=-1)
        x, v = self.car.advance(x, v, a, self.dt)
        return torch.stack((x, v), dim=-1).flatten(-2)

    def _gaps(self, state: torch.Tensor) -> torch.Tensor:
        x = state[..., 0::2]
        return x[..., :-1] - x[..., 1:]

    def observe_defender(self, state: torch.Tensor) -> torch.Tensor:
        """``n - 1`` blocks ``(v{i-1}, v{i}, d{i})``: ``[B, 3 (n - 1)]``, physical units."""
        v = state[..., 1::2]
        return torch.stack((v[..., :-1], v[..., 1:], self._gaps(state)), dim=-1).flatten(-2)

    def observe_attacker(self, state: torch.Tensor) -> torch.Tensor:
        """``(v0, v1, d1, d_min, d_max)`` ``[B, 5]``: the first pair and the extreme gaps."""
        gaps = self._gaps(state)
        return torch.stack((state[..., 1], state[..., 3], gaps[..., 0],
                            gaps.amin(-1), gaps.amax(-1)), dim=-1)

    def normalise_defender_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Each block scaled as in the two-car platoon (speeds ``(v - 18.5) / 10``, gap to [-1, 1])."""
        blocks = obs.unflatten(-1, (-1, 3))
        return self._pair.normalise_defender_obs(blocks).flatten(-2)

    def normalise_attacker_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Speeds as ``(v - 18.5) / 10``, gaps from ``[2, 10]`` to ``[-1, 1]``."""
        mid, half = (GAP_MIN + GAP_MAX) / 2, (GAP_MAX - GAP_MIN) / 2
        speeds = (obs[..., :2] - 18.5) / 10.0
        return torch.cat((speeds, (obs[..., 2:] - mid) / half), dim=-1)

    def signal_values(self, trajectory: torch.Tensor) -> dict[str, torch.Tensor]:
        """Gaps, extreme gaps and speeds of a trajectory ``[..., T, 2n]``, each ``[..., T]``."""
        gaps = self._gaps(trajectory)
        out = {f"d{i + 1}": gaps[..., i] for i in range(self.cars - 1)}
        out["d_min"] = _spread_extreme(gaps, -1.0, self.params.gap_softness)
        out["d_max"] = _spread_extreme(gaps, 1.0, self.params.gap_softness)
        out.update({f"v{i}": trajectory[..., 2 * i + 1] for i in range(self.cars)})
        return out

    # --- initial states -------------------------------------------------------------------

    def sample_initial(
        self, n: int, generator: torch.Generator, split: str = "train", dtype: torch.dtype = torch.float32
    ) -> torch.Tensor:
        """``n`` initial states ``[n, 2 cars]``, the last car at ``x = 0``.

        Gaps ``d_i ~ U(2, 6)`` m for every pair. ``"train"``: every speed ``~ U(15, 20)`` m/s.
        ``"test"``: the leader ``~ U(17, 20)``, every follower ``~ U(15, 17)`` (the two-car test
        set's leader and follower, so the first gap starts opening as there).

        Raises:
            ValueError: ``split`` is not ``"train"`` or ``"test"``, or ``n < 0``.
        """
        if split not in ("train", "test"):
            raise ValueError(f"PlatoonN.sample_initial: split must be 'train' or 'test', got {split!r}")
        if n < 0:
            raise ValueError(f"PlatoonN.sample_initial: n must be >= 0, got {n}")
        k = self.cars
        u = torch.rand(n, 2 * k - 1, generator=generator, dtype=dtype, device=generator.device)
        gaps = 2.0 + 4.0 * u[:, : k - 1]
        if split == "train":
            v = 15.0 + 5.0 * u[:, k - 1:]
        else:
            v = torch.cat((17.0 + 3.0 * u[:, k - 1: k], 15.0 + 2.0 * u[:, k:]), dim=-1)
        # positions: the last car at 0, each car ahead of its follower by the gap
        x = torch.cat((gaps.flip(-1).cumsum(-1).flip(-1), gaps.new_zeros(n, 1)), dim=-1)
        return torch.stack((x, v), dim=-1).flatten(-2)

    # --- baselines and scripted environments ----------------------------------------------

    def baselines(self) -> dict[str, Controller]:
        """The two-car platoon's baselines (``pid``, ``pid_paper``, ``cth``), one copy per follower."""
        return {name: PerFollower(c, self.cars) for name, c in self._pair.baselines().items()}

    def scripted_environments(self) -> dict[str, Environment]:
        """The two-car platoon's scripted leaders (:func:`stl_adversarial_plugins.platoon.leader_profiles`),
        driving car 0; they ignore the followers."""
        return {name: Scripted(self, "attacker", {"a0": profile})
                for name, profile in leader_profiles(self.car).items()}

    # --- honest evaluation ----------------------------------------------------------------

    def pair_states(self, states: torch.Tensor) -> torch.Tensor:
        """Per state ``[N, 2n]``, its ``n - 1`` two-car states ``(x{i-1}, v{i-1}, x{i}, v{i})``:
        ``[N, n - 1, 4]``."""
        cars = states.unflatten(-1, (self.cars, 2))
        return torch.cat((cars[..., :-1, :], cars[..., 1:, :]), dim=-1)

    def certify_pairs(self, initial: torch.Tensor, steps: int) -> torch.Tensor:
        """The two-car certificate of every pair ``[N, n - 1]`` (each car in front an arbitrary
        admissible leader)."""
        pairs = self.pair_states(initial)
        codes = self._pair.certify(pairs.reshape(-1, 4), steps)
        return codes.reshape(pairs.shape[:-1])

    def certify(self, initial: torch.Tensor, steps: int) -> torch.Tensor:
        """VIABLE / LOST / UNDETERMINED for the whole platoon, per initial state ``[N, 2n]``.

        VIABLE: every pair is VIABLE for the two-car certificate, which holds against *every*
        admissible leader; a follower running its certificate strategy is such a leader for the
        car behind it, so all followers together keep every gap (docs/platoon-n.md). LOST: some
        gap starts outside ``[2, 10]``, or the first pair is LOST (a fixed leader behaviour
        defeats every first follower), or :meth:`chain_lost`: against one of the fixed leaders
        of :data:`stl_adversarial_plugins.platoon.LOST_LEADERS`, no joint behaviour of all the
        followers keeps every gap, even knowing the leader's future.

        Returns:
            int64 ``[N]`` codes on ``initial``'s device.
        """
        pairs = self.certify_pairs(initial, steps)
        codes = torch.full(pairs.shape[:1], Verdict.UNDETERMINED, dtype=torch.int64, device=initial.device)
        gaps = self._gaps(initial)
        outside = ((gaps < GAP_MIN) | (gaps > GAP_MAX)).any(-1)
        codes[(pairs == Verdict.VIABLE).all(-1)] = Verdict.VIABLE
        codes[(pairs[:, 0] == Verdict.LOST) | outside] = Verdict.LOST
        rest = torch.nonzero(codes == Verdict.UNDETERMINED).flatten()
        if rest.numel():
            lost = torch.as_tensor(self.chain_lost(initial[rest], steps) >= 0, device=initial.device)
            codes[rest[lost]] = Verdict.LOST
        return codes

    def chain_lost(self, initial: torch.Tensor, steps: int) -> np.ndarray:
        """Per initial state ``[N, 2n]`` (gaps inside the band at sample 0), the index into
        :data:`~stl_adversarial_plugins.platoon.LOST_LEADERS` of a fixed leader against which
        *every* joint behaviour of the followers leaves ``[2, 10]`` by more than the
        certificates' tolerance at some sample ``1 .. steps``, or -1 where none is found.

        The proof is a linear program per state and leader, with a rigorous dual bound
        (:func:`stl_adversarial_plugins._chain.chain_violation`; docs/platoon-n.md).

        Example:
            >>> sys = PlatoonN({"cars": 3})  # pair 1 viable; pair 2 lost if car 1 sped away
            >>> s = torch.tensor([[12.0, 19.0, 6.0, 18.0, 0.0, 16.0]], dtype=torch.float64)
            >>> sys.certify_pairs(s, 200).tolist(), sys.chain_lost(s, 200).tolist()
            ([[1, 2]], [0])
        """
        s = initial.detach().to("cpu", torch.float64).numpy().reshape(-1, 2 * self.cars)
        x, v = s[:, 0::2], s[:, 1::2]
        car, dt = self.car, self.dt
        found = np.full(s.shape[0], -1, dtype=np.int64)
        for j, profile in enumerate(LOST_LEADERS):
            todo = np.flatnonzero(found < 0)
            if not todo.size:
                break
            x_lead, _ = run_accelerations(x[todo, 0], v[todo, 0],
                                          profile.sequence(steps, dt, car.a_min, car.a_max), car, dt)
            for row, i in enumerate(todo):
                bound, _ = chain_violation(x_lead[row], x[i, 1:], v[i, 1:], car, dt, GAP_MIN, GAP_MAX)
                if bound > CERT_TOL:
                    found[i] = j
        return found

    def report_requirements(self, spec: Any) -> Spec:
        """One requirement per gap for the report, ``gap{i}: G(d{i} >= dmin & d{i} <= dmax)`` [m],
        with the band of ``spec`` (its parameters ``dmin`` and ``dmax``; 2 and 10 m if it does not
        declare them). With the default spec, ``distance`` holds exactly when every ``gap{i}``
        does: the report shows where along the platoon the gaps are lost.

        Example:
            >>> print(PlatoonN({"cars": 3}).report_requirements(parse_spec("require a: d1 > 0")))
            require gap1: G(d1 >= 2 & d1 <= 10)
            require gap2: G(d2 >= 2 & d2 <= 10)
        """
        low, high = spec.params.get("dmin", GAP_MIN), spec.params.get("dmax", GAP_MAX)
        return parse_spec("\n".join(f"require gap{i}: G(d{i} >= {low!r} & d{i} <= {high!r})"
                                    for i in range(1, self.cars)), source="platoon-n per-gap requirements")

    # --- presentation ---------------------------------------------------------------------

    def plot_trajectory(self, figure: Figure, time: Any, runs: Mapping[str, Mapping[str, Any]],
                        spec: Any = None) -> None:
        """Every gap (the ``[2, 10]`` m band shaded) and every speed, one column per run."""
        axes = figure.subplots(2, len(runs), sharex=True, sharey="row", squeeze=False)
        for j, (label, run) in enumerate(runs.items()):
            ax_d, ax_v = axes[0, j], axes[1, j]
            ax_d.axhspan(GAP_MIN, GAP_MAX, color="tab:green", alpha=0.12)
            for i in range(1, self.cars):
                ax_d.plot(time, run[f"d{i}"], color=_car_colour(i, self.cars), lw=1)
            for i in range(self.cars):
                ax_v.plot(time, run[f"v{i}"], color=_car_colour(i, self.cars), lw=1,
                          linestyle="--" if i == 0 else "-")
            ax_d.set_title(label, fontsize="small")
            ax_v.set_xlabel("time [s]")
            for ax in (ax_d, ax_v):
                ax.grid(alpha=0.3)
        axes[0, 0].set_ylabel("gaps d_i [m]")
        axes[1, 0].set_ylabel("speeds [m/s] (leader dashed)")


for _key, _value in _declarations(4).items():  # the class-level declarations: the default 4 cars
    setattr(PlatoonN, _key, _value)


def _spread_extreme(gaps: torch.Tensor, sign: float, softness: float) -> torch.Tensor:
    """``max`` (sign 1) or ``min`` (sign -1) over the last dimension, exact in value; with
    ``softness > 0`` its gradient is that of ``softness * logsumexp(sign * gaps / softness)``,
    spread over the gaps by a softmax (see docs/platoon-n.md, "Training")."""
    hard = gaps.amax(-1) if sign > 0 else gaps.amin(-1)
    if softness == 0 or not gaps.requires_grad:
        return hard
    soft = sign * softness * torch.logsumexp(sign * gaps / softness, dim=-1)
    return hard + (soft - soft.detach())


def _car_colour(i: int, n: int) -> Any:
    from matplotlib import colormaps

    return colormaps["viridis"](i / max(n - 1, 1))


class PerFollower(Controller):
    """A two-car follower controller run by every follower of a platoon, batched over cars.

    The platoon's ``[B, 3 (n - 1)]`` observation becomes ``[B (n - 1), 3]`` rows (one per
    follower) and its state ``[B, 2n]`` the matching two-car states ``[B (n - 1), 4]``; the inner
    controller's memory is kept for all rows at once.

    Example:
        >>> from adversarial.pid import PID
        >>> sys = PlatoonN({"cars": 3})
        >>> c = PerFollower(PID(Platoon(), measure="d", setpoint=6.0, kp=1.0), 3)
        >>> s = torch.tensor([[14.0, 20.0, 8.0, 20.0, 0.0, 20.0]])  # gaps 6 and 8
        >>> c.act(s, sys.observe_defender(s), 0, c.reset(s))[0].tolist()
        [[0.0, 2.0]]
    """

    def __init__(self, inner: Controller, cars: int) -> None:
        self.inner, self.cars = inner, cars

    def _rows(self, state: torch.Tensor) -> torch.Tensor:
        cars = state.unflatten(-1, (self.cars, 2))
        return torch.cat((cars[..., :-1, :], cars[..., 1:, :]), dim=-1).reshape(-1, 4)

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        return self.inner.reset(self._rows(state), generator)

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any) -> tuple[torch.Tensor, Any]:
        u, memory = self.inner.act(self._rows(state), obs.reshape(-1, 3), step, memory)
        return u.reshape(state.shape[0], self.cars - 1), memory


# --- string stability ---------------------------------------------------------------------


def string_stability(
    system: PlatoonN,
    controller: Controller,
    *,
    speed: float = 20.0,
    gap: float = 6.0,
    settle: float = 20.0,
    depth: float = 2.0,
    width: float = 1.0,
    after: float = 30.0,
) -> dict[str, Any]:
    """How a leader's speed pulse grows or decays along the platoon under ``controller``.

    Every car starts at ``speed`` m/s with every gap ``gap`` m; the leader cruises for ``settle``
    s (so that the followers reach their own equilibrium), then drives a :class:`SpeedPulse`
    (a dip of ``depth * width`` m/s), and the run goes on for ``after`` s. Deviations are taken
    from each follower's values at the start of the pulse.

    Returns:
        ``speed_deviation`` and ``gap_error``: per follower ``1 .. n-1`` (float64 ``[n - 1]``), the
        peak ``|v_i - v_i(start)|`` [m/s] and ``|d_i - d_i(start)|`` [m] after the pulse starts;
        ``amplification``: the mean growth of the peak speed deviation from one follower to the
        next, ``(dev[n-1] / dev[1]) ** (1 / (n - 2))`` (> 1: string unstable), or the single
        follower's ratio to the leader's dip for two cars; ``time``, ``speeds [T, n]`` and
        ``gaps [T, n - 1]`` of the run.
    """
    n = system.cars
    state = torch.tensor([[(n - 1 - i) * gap if q == 0 else speed for i in range(n) for q in (0, 1)]],
                         dtype=torch.float64)
    f = system.car.friction
    pulse = schedule([(settle, f), (width, f - depth), (width, f + depth), (after, f)], repeat=False)
    env = Scripted(system, "attacker", {"a0": pulse})
    steps = int(round((settle + after) / system.dt))
    with torch.no_grad():
        run = rollout(system, controller, env, state, steps)
    k0 = int(round(settle / system.dt))
    speeds = run.states[0, :, 1::2].numpy()
    gaps = (run.states[0, :, 0:-2:2] - run.states[0, :, 2::2]).numpy()
    speed_dev = np.abs(speeds[k0:, 1:] - speeds[k0, 1:]).max(axis=0)
    gap_err = np.abs(gaps[k0:] - gaps[k0]).max(axis=0)
    if n > 2:
        amplification = float((speed_dev[-1] / max(speed_dev[0], 1e-12)) ** (1.0 / (n - 2)))
    else:
        amplification = float(speed_dev[0] / (depth * width))
    return {"speed_deviation": speed_dev, "gap_error": gap_err, "amplification": amplification,
            "time": run.time.numpy(), "speeds": speeds, "gaps": gaps}
