"""Two-car platoon (paper, Sec. 4.2): an adversarial leader and a defended follower.

The leader (the attacker) and the follower (the defender) each command an acceleration; the
follower must keep the gap ``d = x_l - x_f`` within ``[2, 10]`` m (``specs/platoon.stl``). Car
physics: :mod:`stl_adversarial_plugins._vehicle` (rolling friction ``nu g``, speeds clamped to ``[0, 37]`` m/s,
trapezoidal position update). Full documentation, with the certification proof: ``docs/platoon.md``.

State ``[B, 4]``:

======= ======== =========== ===================================
name    unit     bounds      meaning
======= ======== =========== ===================================
``x_l`` m        --          leader position
``v_l`` m/s      [0, 37]     leader speed
``x_f`` m        --          follower position
``v_f`` m/s      [0, 37]     follower speed
======= ======== =========== ===================================

Actions (squashed into their box by the trainer, clamped again by :meth:`Platoon.step`):

=========== ======== ========== ======================================
player      name     unit       bounds
=========== ======== ========== ======================================
defender    ``a_f``  m/s^2      [-5, 5]   follower acceleration command
attacker    ``a_l``  m/s^2      [-5, 5]   leader acceleration command
=========== ======== ========== ======================================

Observations (both players): ``(v_l, v_f, d)``. Signals: ``d`` [m], ``v_l``, ``v_f`` [m/s] and
``dv = v_l - v_f`` [m/s] (positive: the gap is opening).

Example:
    >>> import torch
    >>> sys = Platoon()
    >>> s0 = sys.sample_initial(3, torch.Generator().manual_seed(0), "test", torch.float64)
    >>> s1 = sys.step(s0, torch.zeros(3, 1, dtype=torch.float64), torch.zeros(3, 1, dtype=torch.float64), 0.0)
    >>> s1.shape, sorted(sys.signal_values(s1[:, None])) == sorted(sys.signal_names())
    (torch.Size([3, 4]), True)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from adversarial import profiles
from adversarial.pid import PID
from adversarial.plotting import Panel, plot_runs, spec_thresholds
from adversarial.system import ActionSpace, Controller, Environment, Signal, System, Verdict

from . import spec_file
from ._vehicle import (
    CarModel,
    clamp_leak_field,
    follower_can_keep_gap,
    lag_certificate,
    run_accelerations,
)

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["CERT_TOL", "GapFollowing", "LEADERS", "LOST_LEADERS", "LagFollower", "Platoon", "PlatoonParams",
           "leader_profiles"]

#: The spec shipped with the plugin: specs/platoon.stl, package data once installed.
SPEC_PATH = spec_file("platoon.stl")

GAP_MIN, GAP_MAX = 2.0, 10.0
#: Slack of the certificates [m]: a state is LOST only if every follower leaves the band by more
#: than this, VIABLE only if the strategy stays inside with this margin (absorbs round-off).
CERT_TOL = 1e-6
# Open-loop prefixes tried before lag matching (see docs/platoon.md, "Viable states"): none, or
# full brake, friction compensation or full throttle for 1 or 3 steps.
_PREFIX_STEPS = (1, 3)
_OFFSET_FRACTIONS = (0.0, -1.0, -0.8, -0.6, -0.4, -0.2, -0.1, 0.25, 0.5)  # of beta (< 0) or alpha (> 0)


@dataclass(frozen=True)
class PlatoonParams:
    """Physical constants of the platoon (both cars are identical; see :class:`CarModel`).

    Set them with ``advtrain --system nu=0.02``, a ``[system]`` table in the TOML config, or
    ``Platoon(params={"nu": 0.02})``.

    Raises:
        ValueError: a value outside its range (the CLIs show it as one line, exit 2).
    """

    nu: float = field(default=0.01, metadata={"doc": "rolling-friction coefficient", "unit": "1"})
    g: float = field(default=9.81, metadata={"doc": "gravity", "unit": "m/s^2"})
    v_max: float = field(default=37.0, metadata={"doc": "top speed of both cars", "unit": "m/s"})
    clamp_leak: float = clamp_leak_field()

    def __post_init__(self) -> None:
        checks = (("nu", 0 <= self.nu < 1, "in [0, 1)"), ("g", 0 < self.g < 1e3, "in (0, 1000)"),
                  ("v_max", 0 < self.v_max < 1e3, "in (0, 1000) m/s"),
                  ("clamp_leak", 0 <= self.clamp_leak <= 1, "in [0, 1]"))
        for key, ok, what in checks:
            if not ok:  # NaN fails every comparison, so it lands here too
                raise ValueError(f"{key} = {getattr(self, key)!r}: expected a number {what}")


class GapFollowing:
    """What the two-car platoons share: the gap, the observations, the initial states.

    A state that starts ``(x_l, v_l, x_f, v_f)``; the signals ``d = x_l - x_f``, ``v_l``, ``v_f``
    and ``dv = v_l - v_f``; both players observe ``(v_l, v_f, d)``; the paper's initial
    distributions (Appendix B). :class:`Platoon` and
    :class:`stl_adversarial_plugins.platoon_energy.PlatoonEnergy` derive from it (before
    :class:`adversarial.system.System`) and extend the state and the signals.

    Example:
        >>> s = torch.tensor([[5.0, 20.0, 0.0, 18.0]])
        >>> Platoon().observe_defender(s).tolist(), Platoon().signal_values(s)["dv"].tolist()
        ([[20.0, 18.0, 5.0]], [2.0])
    """

    signals: tuple[Signal, ...] = (
        Signal("d", "m", "gap x_l - x_f"),
        Signal("v_l", "m/s", "leader speed"),
        Signal("v_f", "m/s", "follower speed"),
        Signal("dv", "m/s", "relative speed v_l - v_f (positive: gap opening)"),
    )
    defender_obs = ("v_l", "v_f", "d")
    attacker_obs = ("v_l", "v_f", "d")
    # The paper's ranges of (d0 [m], v_l [m/s], v_f [m/s]); in the test set the leader is never
    # slower, so the gap starts opening.
    _INITIAL = {"train": ((2.0, 6.0), (15.0, 20.0), (15.0, 20.0)),
                "test": ((2.0, 6.0), (17.0, 20.0), (15.0, 17.0))}

    def observe_defender(self, state: torch.Tensor) -> torch.Tensor:
        """``(v_l, v_f, d)`` ``[B, 3]`` in physical units."""
        return torch.stack((state[..., 1], state[..., 3], state[..., 0] - state[..., 2]), dim=-1)

    def observe_attacker(self, state: torch.Tensor) -> torch.Tensor:
        """``(v_l, v_f, d)`` ``[B, 3]`` in physical units (the same as the defender's)."""
        return self.observe_defender(state)

    def normalise_defender_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Speeds as ``(v - 18.5) / 10`` (the centre of the 15-20 m/s initial speeds, so a 2 m/s
        speed difference is 0.2), the gap from ``[2, 10]`` to ``[-1, 1]``."""
        mid_d, half_d = (GAP_MIN + GAP_MAX) / 2, (GAP_MAX - GAP_MIN) / 2
        return torch.stack(((obs[..., 0] - 18.5) / 10.0, (obs[..., 1] - 18.5) / 10.0,
                            (obs[..., 2] - mid_d) / half_d), dim=-1)

    def normalise_attacker_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """The same scaling as :meth:`normalise_defender_obs`."""
        return self.normalise_defender_obs(obs)

    def signal_values(self, trajectory: torch.Tensor) -> dict[str, torch.Tensor]:
        """``d, v_l, v_f, dv`` of a trajectory ``[..., T, S]``, each ``[..., T]``."""
        v_l, v_f = trajectory[..., 1], trajectory[..., 3]
        return {"d": trajectory[..., 0] - trajectory[..., 2], "v_l": v_l, "v_f": v_f, "dv": v_l - v_f}

    def initial_gap_speeds(
        self, n: int, generator: torch.Generator, split: str, dtype: torch.dtype
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(d0, v_l, v_f)``, each ``[n]``: ``"train"``: ``d0 ~ U(2, 6)`` m, ``v_l, v_f ~ U(15, 20)``
        m/s; ``"test"``: ``d0 ~ U(2, 6)``, ``v_l ~ U(17, 20)``, ``v_f ~ U(15, 17)``.

        Raises:
            ValueError: ``split`` is not ``"train"`` or ``"test"``, or ``n < 0``.
        """
        where = f"{type(self).__name__}.sample_initial"
        if split not in self._INITIAL:
            raise ValueError(f"{where}: split must be 'train' or 'test', got {split!r}")
        if n < 0:
            raise ValueError(f"{where}: n must be >= 0, got {n}")
        u = torch.rand(n, 3, generator=generator, dtype=dtype, device=generator.device)
        low = torch.tensor([r[0] for r in self._INITIAL[split]], dtype=dtype, device=u.device)
        high = torch.tensor([r[1] for r in self._INITIAL[split]], dtype=dtype, device=u.device)
        d0, v_l, v_f = (low + (high - low) * u).unbind(-1)
        return d0, v_l, v_f


class Platoon(GapFollowing, System):
    """Two cars on a line; the follower keeps ``2 <= x_l - x_f <= 10`` m against its leader.

    Args:
        params: the physical constants, :class:`PlatoonParams` (or a mapping of its fields).
        dt: step length [s] (default 0.05, the paper's).

    Raises:
        ConfigError: an unknown parameter, a value out of range, or a non-positive ``dt``.
    """

    name = "platoon"
    description = "two-car platoon: adversarial leader, follower keeps 2 <= d <= 10 m (paper Sec. 4.2)"
    state_names = ("x_l", "v_l", "x_f", "v_f")
    defender_action = ActionSpace(("a_f",), (-5.0,), (5.0,), ("m/s^2",))
    attacker_action = ActionSpace(("a_l",), (-5.0,), (5.0,), ("m/s^2",))
    noise_dim = 2
    default_spec = SPEC_PATH
    dt = 0.05
    Params = PlatoonParams
    # The networks see (v_l, v_f, d) and act in m/s^2 whatever the constants: a defender trained
    # with one friction or top speed can be evaluated under another.
    evaluation_params = ("nu", "g", "v_max")
    # The paper's recipe (Appendix B); see docs/platoon.md for what else helps.
    # The paper's settings (dt, h, step ratio, network sizes, noise) with the recipe that makes the
    # attacker strong and the defender robust on this system (docs/training.md, "platoon"):
    # a horizon curriculum 40 -> 100 steps (full throttle needs ~4 s to show), and a defender
    # trained against the worst of the attacker and the three worst-case scripted leaders.
    default_hparams = {
        "H": 40, "H_max": 100, "curriculum_fraction": 0.5, "h": 10,
        "iterations": 120, "attacker_steps": 1, "defender_steps": 2, "batch_size": 256,
        "attacker_hidden": (10,), "defender_hidden": (32, 32), "noise_dim": 2,
        "lr_attacker": 5e-3, "lr_defender": 5e-3, "grad_clip": None, "H_test": 200,
        "scripted_worst": True, "scripted_envs": ("full_throttle", "full_brake", "bang_bang"),
        "attackers": 4, "attacker_bias_spread": 2.0, "eval_attacker_steps": 50,
    }

    @property
    def car(self) -> CarModel:
        """Both cars' limits and friction (they are identical cars)."""
        low, high = self.defender_action.low[0], self.defender_action.high[0]
        p = self.params
        return CarModel(a_min=low, a_max=high, v_max=p.v_max, nu=p.nu, g=p.g, leak=p.clamp_leak)

    # --- dynamics -------------------------------------------------------------------------

    def step(self, state: torch.Tensor, u_a: torch.Tensor, u_e: torch.Tensor, t: float) -> torch.Tensor:
        """Next state ``[B, 4]`` from ``state [B, 4]``, follower ``u_a [B, 1]``, leader ``u_e [B, 1]``.

        Example:
            >>> s = torch.tensor([[5.0, 20.0, 0.0, 20.0]], dtype=torch.float64)
            >>> u = torch.tensor([[5.0]], dtype=torch.float64)
            >>> [round(x, 6) for x in Platoon().step(s, u, -u, 0.0)[0].tolist()]
            [5.993627, 19.745095, 1.006127, 20.245095]
        """
        car = self.car
        x_l, v_l = car.advance(state[..., 0], state[..., 1], u_e[..., 0], self.dt)
        x_f, v_f = car.advance(state[..., 2], state[..., 3], u_a[..., 0], self.dt)
        return torch.stack((x_l, v_l, x_f, v_f), dim=-1)

    # --- initial states -------------------------------------------------------------------

    def sample_initial(
        self, n: int, generator: torch.Generator, split: str = "train", dtype: torch.dtype = torch.float32
    ) -> torch.Tensor:
        """``n`` initial states ``[n, 4]`` with ``x_f = 0``, ``x_l = d0``; the paper's
        distributions (:meth:`GapFollowing.initial_gap_speeds`).

        Raises:
            ValueError: ``split`` is not ``"train"`` or ``"test"``, or ``n < 0``.
        """
        d0, v_l, v_f = self.initial_gap_speeds(n, generator, split, dtype)
        return torch.stack((d0, v_l, torch.zeros_like(d0), v_f), dim=-1)

    # --- baselines and scripted environments ----------------------------------------------

    def baselines(self) -> dict[str, Controller]:
        """``pid`` and ``cth`` (tuned, see docs/platoon.md) and ``pid_paper`` (the paper's gains).

        All three are :class:`adversarial.pid.PID` on the observations: the gap error ``d - d*``
        with the exact rate ``v_l - v_f``, clipped to the follower's box; ``pid`` and ``cth``
        feed forward the rolling friction. ``cth`` is a PD on the speed-dependent set point
        ``d* = 4 + 0.1 v_f`` (constant time headway).
        """
        ff = self.car.friction
        gap = dict(measure="d", rate={"v_l": 1.0, "v_f": -1.0})
        return {
            "pid": PID(self, **gap, setpoint=6.0, kp=2.0, ki=0.05, kd=8.0, feedforward=ff, i_max=50.0),
            "pid_paper": PID(self, **gap, setpoint=6.0, kp=0.2, ki=0.00002, kd=0.2, i_max=50.0),
            "cth": PID(self, **gap, setpoint=4.0, setpoint_gain={"v_f": 0.1}, kp=2.0, kd=8.0,
                       feedforward=ff),
        }

    def scripted_environments(self) -> dict[str, Environment]:
        """Leaders that ignore the follower, one per profile of :func:`leader_profiles`."""
        return {name: profiles.Scripted(self, "attacker", {"a_l": profile})
                for name, profile in leader_profiles(self.car).items()}

    # --- honest evaluation ----------------------------------------------------------------

    def certify(self, initial: torch.Tensor, steps: int) -> torch.Tensor:
        """VIABLE / LOST / UNDETERMINED per initial state ``[N, 4]`` over samples ``0..steps``.

        VIABLE: the lag-matching follower (:class:`LagFollower`, with an open-loop prefix found
        per state) keeps ``2 < d < 10`` against every admissible leader; the proof is a
        comparison theorem (the gap under that follower is monotone in the leader's speeds, so
        full throttle and full brake bound it). LOST: against full throttle, full brake or a
        bang-bang leader, no follower keeps ``2 <= d <= 10`` (exact reachable polygons). See
        docs/platoon.md.

        Returns:
            int64 ``[N]`` codes on ``initial``'s device.

        Example:
            >>> s = torch.tensor([[4.0, 18.0, 0.0, 18.0], [3.0, 20.0, 0.0, 15.0]], dtype=torch.float64)
            >>> Platoon().certify(s, 200).tolist()  # matched speeds: viable; 5 m/s behind: lost
            [1, 2]
        """
        codes, _ = self._certify(initial, steps)
        return torch.as_tensor(codes, dtype=torch.int64, device=initial.device)

    def certificate_controller(self, initial: torch.Tensor, steps: int) -> LagFollower:
        """The follower strategy behind the VIABLE certificates for ``initial [N, 4]``.

        For a state certified VIABLE it keeps ``2 < d < 10`` over ``steps`` against any leader;
        for the other states it is plain lag matching (no guarantee). Use it with exactly the
        batch ``initial`` (the prefix is chosen per row).
        """
        _, (accel, prefix, offset) = self._certify(initial, steps, lost=False)
        return LagFollower(self.car, self.dt, accel, prefix, offset)

    def _certify(self, initial: torch.Tensor, steps: int, lost: bool = True) -> tuple[np.ndarray, tuple]:
        s = initial.detach().to("cpu", torch.float64).numpy().reshape(-1, 4)
        car, dt = self.car, self.dt
        codes = np.full(s.shape[0], Verdict.UNDETERMINED, dtype=np.int64)
        # Viable: some open-loop prefix, then lag matching, is safe against both extreme leaders.
        x_ft, v_ft = run_accelerations(s[:, 0], s[:, 1], np.full(steps, car.a_max), car, dt)
        x_fb, v_fb = run_accelerations(s[:, 0], s[:, 1], np.full(steps, car.a_min), car, dt)
        alpha, beta = car.rate_limits(dt)
        prefixes = ((0.0, 0),) + tuple((a, n) for a in (car.a_min, car.friction, car.a_max)
                                       for n in _PREFIX_STEPS)
        grid = [(a, n, f * (beta if f < 0 else alpha)) for f in _OFFSET_FRACTIONS for a, n in prefixes]
        accel, prefix, offset = (np.asarray(c) for c in zip(*grid))
        viable, choice = lag_certificate(s, (x_ft, v_ft), (x_fb, v_fb), (accel, prefix, offset), car,
                                         dt, (GAP_MIN, GAP_MAX), CERT_TOL)
        codes[viable] = Verdict.VIABLE
        if lost:
            codes[self._lost(s, steps, ~viable)] = Verdict.LOST
        return codes, (accel[choice], prefix[choice], offset[choice])

    def _lost(self, s: np.ndarray, steps: int, candidates: np.ndarray) -> np.ndarray:
        """Which states (among ``candidates``) some fixed leader defeats whatever the follower does."""
        car, dt = self.car, self.dt
        gap0 = s[:, 0] - s[:, 2]
        lost = candidates & ((gap0 < GAP_MIN - CERT_TOL) | (gap0 > GAP_MAX + CERT_TOL))
        # Fast monotone tests: against full throttle no follower is further ahead than one at full
        # throttle; against full brake none is further behind than one at full brake.
        for a in (car.a_max, car.a_min):
            x_l, _ = run_accelerations(s[:, 0], s[:, 1], np.full(steps, a), car, dt)
            x_f, _ = run_accelerations(s[:, 2], s[:, 3], np.full(steps, a), car, dt)
            gap = x_l - x_f
            lost |= candidates & ((gap > GAP_MAX + CERT_TOL) if a > 0 else (gap < GAP_MIN - CERT_TOL)).any(1)
        # Exact test (both bounds at once) against a few fixed leaders, for the rest.
        rest = np.flatnonzero(candidates & ~lost)
        if rest.size:
            leaders = [run_accelerations(s[rest, 0], s[rest, 1],
                                         p.sequence(steps, dt, car.a_min, car.a_max), car, dt)[0]
                       for p in LOST_LEADERS]
            for j, i in enumerate(rest):
                lost[i] = any(
                    not follower_can_keep_gap(x_l[j], s[i, 2], s[i, 3], car, dt, GAP_MIN, GAP_MAX, CERT_TOL)
                    for x_l in leaders
                )
        return lost

    # --- presentation ---------------------------------------------------------------------

    def plot_trajectory(self, figure: Figure, time: Any, runs: Mapping[str, Mapping[str, Any]],
                        spec: Any = None) -> None:
        """Gap (the spec's band shaded), speeds and accelerations of each run, follower solid and
        leader dashed (:func:`adversarial.plotting.plot_runs`)."""
        box = (self.defender_action.low[0], self.defender_action.high[0])
        panels = [Panel(("d",), "distance d", "m"),
                  Panel(("v_f", "v_l"), "speed", "m/s", legend=("follower", "leader")),
                  Panel(("ua_a_f", "ue_a_l"), "acceleration", "m/s²", box, legend=("follower", "leader"))]
        plot_runs(figure, time, runs, panels, self,
                  thresholds=spec_thresholds(spec) if spec is not None else ())


# --- classical controllers ----------------------------------------------------------------


class LagFollower(Controller):
    """The certificate strategy: an open-loop prefix, then match the leader's speed (plus an offset).

    Row ``i`` drives at ``accel[i]`` for ``prefix[i]`` steps, then commands the acceleration that
    brings its next speed to ``clip(clip(v_l + offset[i], 0, v_max), lo(v_f), hi(v_f))``: the
    leader's current speed, as closely as one step allows (see docs/platoon.md). A negative
    offset anticipates the leader's braking, a positive one its throttle.

    Args:
        car: the follower's limits; dt: step length [s].
        accel, prefix, offset: per row, the prefix acceleration [m/s^2], its length [steps] and
            the speed offset [m/s] (arrays ``[N]``; ``offset`` defaults to 0).

    Example:
        >>> import numpy as np
        >>> c = LagFollower(CarModel(), 0.05, np.zeros(1), np.zeros(1, dtype=int))
        >>> s = torch.tensor([[5.0, 20.0, 0.0, 19.0]], dtype=torch.float64)
        >>> round(c.act(s, Platoon().observe_defender(s), 0, c.reset(s))[0].item(), 9)  # catch up
        5.0
    """

    def __init__(self, car: CarModel, dt: float, accel: np.ndarray, prefix: np.ndarray,
                 offset: np.ndarray | None = None) -> None:
        self.car, self.dt = car, dt
        self.accel, self.prefix = np.asarray(accel, dtype=np.float64), np.asarray(prefix)
        self.offset = np.zeros_like(self.accel) if offset is None else np.asarray(offset, dtype=np.float64)

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> tuple:
        if state.shape[0] != self.accel.shape[0]:
            raise ValueError(f"LagFollower: built for {self.accel.shape[0]} states, got {state.shape[0]}")
        like = dict(dtype=state.dtype, device=state.device)
        return (torch.as_tensor(self.accel, **like), torch.as_tensor(self.prefix, device=state.device),
                torch.as_tensor(self.offset, **like))

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: tuple):
        accel, prefix, offset = memory
        v_l, v_f = obs[..., 0], obs[..., 1]
        alpha, beta = self.car.rate_limits(self.dt)
        wanted = (v_l + offset).clamp(0.0, self.car.v_max)
        target = torch.minimum(torch.maximum(wanted, (v_f - beta).clamp(min=0.0)),
                               (v_f + alpha).clamp(max=self.car.v_max))
        matching = self.car.action_for_speed(v_f, target, self.dt)
        return torch.where(step < prefix, accel, matching)[:, None], memory


# --- scripted leaders ---------------------------------------------------------------------


def leader_profiles(car: CarModel) -> dict[str, profiles.Profile]:
    """The scripted leaders' accelerations (:mod:`adversarial.profiles`), by name.

    =================== ==========================================================================
    profile             leader acceleration
    =================== ==========================================================================
    ``constant``        ``nu g``: exactly compensates friction, keeps its speed
    ``pulse``           period 4 s, repeating: cruise 1 s, +3 m/s^2 for 1 s, full brake 1 s,
                        cruise 1 s
    ``random``          smooth random profile: ``nu g`` plus 3 sinusoids (amplitude 1-3 m/s^2,
                        0.05-0.5 Hz, random phase, drawn per rollout), clipped to the box
    ``full_throttle``   the top of the box (worst case for an opening gap)
    ``full_brake``      the bottom of the box (worst case for a closing gap)
    ``bang_bang``       full throttle for 1 s, full brake for 1 s, repeating
    =================== ==========================================================================

    Example:
        >>> leader_profiles(CarModel())["pulse"].sequence(80, 0.05, -5.0, 5.0)[[0, 30, 50, 70]].tolist()
        [0.0981, 3.0, -5.0, 0.0981]
    """
    f = car.friction
    return {
        "constant": profiles.constant(f),
        "pulse": profiles.schedule([(1.0, f), (1.0, 3.0), (1.0, "low"), (1.0, f)]),
        "random": profiles.smooth_random(3, amplitude=(1.0, 3.0), frequency=(0.05, 0.5), offset=f),
        "full_throttle": profiles.full_high(),
        "full_brake": profiles.full_low(),
        "bang_bang": profiles.bang_bang(1.0),
    }


#: Names of the scripted leaders, in report order.
LEADERS = tuple(leader_profiles(CarModel()))

#: Fixed leaders tried by the exact LOST tests (after the monotone tests): full throttle, full
#: brake, bang-bang starting either way, and full throttle for 3 s then full brake.
LOST_LEADERS = (profiles.full_high(), profiles.full_low(), profiles.bang_bang(1.0),
                profiles.bang_bang(1.0, first="low"),
                profiles.schedule([(3.0, "high"), (math.inf, "low")], repeat=False))
