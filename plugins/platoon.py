"""Two-car platoon (paper, Sec. 4.2): an adversarial leader and a defended follower.

The leader (the attacker) and the follower (the defender) each command an acceleration; the
follower must keep the gap ``d = x_l - x_f`` within ``[2, 10]`` m (``specs/platoon.stl``). Car
physics: :mod:`plugins._vehicle` (rolling friction ``nu g``, speeds clamped to ``[0, 37]`` m/s,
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
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from adversarial.system import (
    LOST,
    UNDETERMINED,
    VIABLE,
    ActionSpace,
    Controller,
    Environment,
    Signal,
    System,
)
from plugins._vehicle import (
    CarModel,
    follower_can_keep_gap,
    lag_follower_gap_range,
    run_accelerations,
)

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "ConstantTimeHeadway", "LagFollower", "PID", "Platoon", "ScriptedLeader",
]

#: The spec shipped with the plugin (found from the source tree, so editable installs work).
SPEC_PATH = Path(__file__).resolve().parent.parent / "specs" / "platoon.stl"

GAP_MIN, GAP_MAX = 2.0, 10.0
_DEFAULT_PARAMS = {"nu": 0.01, "g": 9.81, "v_max": 37.0, "clamp_leak": 1.0}
# Slack of the certificates [m]: a state is LOST only if every follower leaves the band by more
# than this, VIABLE only if the strategy stays inside with this margin (absorbs round-off).
_CERT_TOL = 1e-6
# Open-loop prefixes tried before lag matching (see docs/platoon.md, "Viable states").
_PREFIX = ((0.0, 0),) + tuple((a, n) for a in (-5.0, 0.0981, 5.0) for n in (1, 3))
_OFFSET_FRACTIONS = (0.0, -1.0, -0.8, -0.6, -0.4, -0.2, -0.1, 0.25, 0.5)  # of beta (< 0) or alpha (> 0)


@dataclass
class Platoon(System):
    """Two cars on a line; the follower keeps ``2 <= x_l - x_f <= 10`` m against its leader.

    Args:
        dt: step length [s] (paper: 0.05).
        params: physical constants, any of ``nu`` (rolling friction, 0.01), ``g`` (9.81 m/s^2),
            ``v_max`` (37 m/s) and ``clamp_leak`` (gradient factor of the clamps outside their
            bounds, 1 = straight-through; see :func:`plugins._vehicle.leaky_clamp`).

    Raises:
        ValueError: an unknown parameter name or a non-positive ``dt``.
    """

    name = "platoon"
    description = "two-car platoon: adversarial leader, follower keeps 2 <= d <= 10 m (paper Sec. 4.2)"
    state_names = ("x_l", "v_l", "x_f", "v_f")
    signals = (
        Signal("d", "m", "gap x_l - x_f"),
        Signal("v_l", "m/s", "leader speed"),
        Signal("v_f", "m/s", "follower speed"),
        Signal("dv", "m/s", "relative speed v_l - v_f (positive: gap opening)"),
    )
    defender_action = ActionSpace(("a_f",), (-5.0,), (5.0,), ("m/s^2",))
    attacker_action = ActionSpace(("a_l",), (-5.0,), (5.0,), ("m/s^2",))
    defender_obs = ("v_l", "v_f", "d")
    attacker_obs = ("v_l", "v_f", "d")
    noise_dim = 2
    default_spec = SPEC_PATH
    # The paper's recipe (Appendix B); see docs/platoon.md for what else helps.
    # The paper's settings (dt, h, step ratio, network sizes, noise) with the recipe that makes the
    # attacker strong and the defender robust on this system (docs/training.md, "platoon"):
    # a horizon curriculum 40 -> 100 steps (full throttle needs ~4 s to show), and a defender
    # trained against the worst of the attacker and the three worst-case scripted leaders.
    default_hparams = {
        "dt": 0.05, "H": 40, "H_max": 100, "curriculum_fraction": 0.5, "h": 10,
        "iterations": 120, "attacker_steps": 1, "defender_steps": 2, "batch_size": 256,
        "attacker_hidden": (10,), "defender_hidden": (32, 32), "noise_dim": 2,
        "lr_attacker": 5e-3, "lr_defender": 5e-3, "grad_clip": None, "H_test": 200,
        "scripted_worst": True, "scripted_envs": ("full_throttle", "full_brake", "bang_bang"),
        "attackers": 4, "attacker_bias_spread": 2.0, "eval_attacker_steps": 50,
    }

    def __post_init__(self) -> None:
        unknown = sorted(set(self.params) - set(_DEFAULT_PARAMS))
        if unknown:
            raise ValueError(f"Platoon: unknown parameter(s) {unknown}; known: {sorted(_DEFAULT_PARAMS)}")
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ValueError(f"Platoon: dt must be a positive number, got {self.dt!r}")
        self.params = {**_DEFAULT_PARAMS, **{k: float(v) for k, v in self.params.items()}}

    @property
    def car(self) -> CarModel:
        """Both cars' limits and friction (they are identical cars)."""
        low, high = self.defender_action.low[0], self.defender_action.high[0]
        return CarModel(a_min=low, a_max=high, v_max=self.params["v_max"], nu=self.params["nu"],
                        g=self.params["g"], leak=self.params["clamp_leak"])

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
        """``d, v_l, v_f, dv`` of a trajectory ``[..., T, 4]``, each ``[..., T]``."""
        v_l, v_f = trajectory[..., 1], trajectory[..., 3]
        return {"d": trajectory[..., 0] - trajectory[..., 2], "v_l": v_l, "v_f": v_f, "dv": v_l - v_f}

    # --- initial states -------------------------------------------------------------------

    def sample_initial(
        self, n: int, generator: torch.Generator, split: str = "train", dtype: torch.dtype = torch.float32
    ) -> torch.Tensor:
        """``n`` initial states ``[n, 4]`` with ``x_f = 0``, ``x_l = d0``.

        ``"train"``: ``d0 ~ U(2, 6)`` m, ``v_l, v_f ~ U(15, 20)`` m/s (paper, Appendix B).
        ``"test"``: ``d0 ~ U(2, 6)``, ``v_l ~ U(17, 20)``, ``v_f ~ U(15, 17)`` (the paper's test
        set: the leader is never slower, so the gap starts opening).

        Raises:
            ValueError: ``split`` is not ``"train"`` or ``"test"``, or ``n < 0``.
        """
        ranges = {"train": ((2.0, 6.0), (15.0, 20.0), (15.0, 20.0)),
                  "test": ((2.0, 6.0), (17.0, 20.0), (15.0, 17.0))}
        if split not in ranges:
            raise ValueError(f"Platoon.sample_initial: split must be 'train' or 'test', got {split!r}")
        if n < 0:
            raise ValueError(f"Platoon.sample_initial: n must be >= 0, got {n}")
        u = torch.rand(n, 3, generator=generator, dtype=dtype, device=generator.device)
        low = torch.tensor([r[0] for r in ranges[split]], dtype=dtype, device=u.device)
        high = torch.tensor([r[1] for r in ranges[split]], dtype=dtype, device=u.device)
        d0, v_l, v_f = (low + (high - low) * u).unbind(-1)
        return torch.stack((d0, v_l, torch.zeros_like(d0), v_f), dim=-1)

    # --- baselines and scripted environments ----------------------------------------------

    def baselines(self) -> dict[str, Controller]:
        """``pid`` and ``cth`` (tuned, see docs/platoon.md) and ``pid_paper`` (the paper's gains)."""
        ff = self.car.friction
        return {
            "pid": PID(self.dt, kp=2.0, ki=0.05, kd=8.0, feedforward=ff),
            "pid_paper": PID(self.dt, kp=0.2, ki=0.00002, kd=0.2, feedforward=0.0),
            "cth": ConstantTimeHeadway(self.dt, gap0=4.0, headway=0.1, kp=2.0, kd=8.0, feedforward=ff),
        }

    def scripted_environments(self) -> dict[str, Environment]:
        """Leaders that ignore the follower (see :class:`ScriptedLeader` for each profile)."""
        return {name: ScriptedLeader(name, self.dt, self.car.friction) for name in ScriptedLeader.PROFILES}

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
        codes = np.full(s.shape[0], UNDETERMINED, dtype=np.int64)
        ok_now = (s[:, 0] - s[:, 2] > GAP_MIN) & (s[:, 0] - s[:, 2] < GAP_MAX)
        # Viable: some open-loop prefix, then lag matching, is safe against both extreme leaders.
        x_ft, v_ft = run_accelerations(s[:, 0], s[:, 1], np.full(steps, car.a_max), car, dt)
        x_fb, v_fb = run_accelerations(s[:, 0], s[:, 1], np.full(steps, car.a_min), car, dt)
        alpha, beta = car.rate_limits(dt)
        grid = [(a, n, f * (beta if f < 0 else alpha)) for f in _OFFSET_FRACTIONS for a, n in _PREFIX]
        accel, prefix, offset = (np.asarray(c) for c in zip(*grid))
        lo_fb, _ = lag_follower_gap_range(x_fb, v_fb, s[:, 2], s[:, 3], accel, prefix, offset, car, dt)
        _, hi_ft = lag_follower_gap_range(x_ft, v_ft, s[:, 2], s[:, 3], accel, prefix, offset, car, dt)
        safe = (lo_fb > GAP_MIN + _CERT_TOL) & (hi_ft < GAP_MAX - _CERT_TOL) & ok_now[:, None]
        viable = safe.any(axis=1)
        choice = np.where(viable, safe.argmax(axis=1), 0)
        codes[viable] = VIABLE
        if lost:
            codes[self._lost(s, steps, ~viable)] = LOST
        return codes, (accel[choice], prefix[choice], offset[choice])

    def _lost(self, s: np.ndarray, steps: int, candidates: np.ndarray) -> np.ndarray:
        """Which states (among ``candidates``) some fixed leader defeats whatever the follower does."""
        car, dt = self.car, self.dt
        gap0 = s[:, 0] - s[:, 2]
        lost = candidates & ((gap0 < GAP_MIN - _CERT_TOL) | (gap0 > GAP_MAX + _CERT_TOL))
        # Fast monotone tests: against full throttle no follower is further ahead than one at full
        # throttle; against full brake none is further behind than one at full brake.
        for a in (car.a_max, car.a_min):
            x_l, _ = run_accelerations(s[:, 0], s[:, 1], np.full(steps, a), car, dt)
            x_f, _ = run_accelerations(s[:, 2], s[:, 3], np.full(steps, a), car, dt)
            gap = x_l - x_f
            lost |= candidates & ((gap > GAP_MAX + _CERT_TOL) if a > 0 else (gap < GAP_MIN - _CERT_TOL)).any(1)
        # Exact test (both bounds at once) against a few fixed leaders, for the rest.
        rest = np.flatnonzero(candidates & ~lost)
        if rest.size:
            leaders = [run_accelerations(s[rest, 0], s[rest, 1], _leader_profile(p, steps, dt), car, dt)[0]
                       for p in _LOST_PROFILES]
            for j, i in enumerate(rest):
                lost[i] = any(
                    not follower_can_keep_gap(x_l[j], s[i, 2], s[i, 3], car, dt, GAP_MIN, GAP_MAX, _CERT_TOL)
                    for x_l in leaders
                )
        return lost

    # --- presentation ---------------------------------------------------------------------

    def plot_trajectory(self, figure: Figure, time: Any, runs: Mapping[str, Mapping[str, Any]]) -> None:
        """Gap (with the ``[2, 10]`` m band shaded), speeds and accelerations of each run."""
        ax_d, ax_v, ax_a = figure.subplots(3, 1, sharex=True)
        ax_d.axhspan(GAP_MIN, GAP_MAX, color="tab:green", alpha=0.12, label="allowed gap")
        for i, (label, run) in enumerate(runs.items()):
            colour = f"C{i}"
            ax_d.plot(time, run["d"], color=colour, label=label)
            ax_v.plot(time, run["v_f"], color=colour, label=f"{label}: follower")
            ax_v.plot(time, run["v_l"], color=colour, linestyle="--", alpha=0.7, label=f"{label}: leader")
            u_a, u_e = np.asarray(run["u_a"]), np.asarray(run["u_e"])
            ax_a.step(time[:-1], u_a[:, 0], where="post", color=colour, label=f"{label}: follower")
            ax_a.step(time[:-1], u_e[:, 0], where="post", color=colour, linestyle="--", alpha=0.7,
                      label=f"{label}: leader")
        from matplotlib.lines import Line2D

        ax_d.set_ylabel("distance d [m]")
        ax_v.set_ylabel("speed [m/s]")
        ax_a.set_ylabel("acceleration [m/s²]")
        ax_a.set_ylim(-5.5, 5.5)
        ax_a.set_xlabel("time [s]")
        ax_d.legend(loc="best", fontsize="small")
        styles = [Line2D([], [], color="grey", label="follower"),
                  Line2D([], [], color="grey", linestyle="--", label="leader")]
        for ax in (ax_v, ax_a):
            ax.legend(handles=styles, loc="best", fontsize="small")
        for ax in (ax_d, ax_v, ax_a):
            ax.grid(alpha=0.3)


# --- classical controllers ----------------------------------------------------------------


class PID(Controller):
    """PID on the gap error ``e = 6 - d`` (the middle of ``[2, 10]``), output clamped to ``[-limit, limit]``.

    ``a_f = -(kp e + ki sum(e dt) + kd de/dt) + feedforward`` with ``de/dt = -(v_l - v_f)``, the
    exact derivative of the measurement (so derivative-on-error and derivative-on-measurement
    coincide and there is no finite-difference noise). The integral is clamped to
    ``|I| <= i_max`` (anti-windup). ``feedforward`` compensates rolling friction.

    Example:
        >>> c = PID(0.05, kp=1.0, ki=0.0, kd=1.0)
        >>> s = torch.tensor([[8.0, 20.0, 0.0, 19.0]])
        >>> c.act(s, Platoon().observe_defender(s), 0, c.reset(s))[0].tolist()  # too far, slower
        [[3.0]]
    """

    def __init__(self, dt: float, kp: float, ki: float, kd: float, feedforward: float = 0.0,
                 reference: float = 6.0, i_max: float = 50.0, limit: float = 5.0) -> None:
        self.dt, self.kp, self.ki, self.kd = dt, kp, ki, kd
        self.feedforward, self.reference, self.i_max, self.limit = feedforward, reference, i_max, limit

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        return state.new_zeros(state.shape[0])

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: torch.Tensor):
        v_l, v_f, d = obs.unbind(-1)
        err = d - self.reference  # = -e: positive when the follower is too far back
        integral = (memory + err * self.dt).clamp(-self.i_max, self.i_max)
        u = self.kp * err + self.ki * integral + self.kd * (v_l - v_f) + self.feedforward
        return u.clamp(-self.limit, self.limit)[:, None], integral


class ConstantTimeHeadway(Controller):
    """Constant-time-headway PD: ``a_f = kp (d - d*) + kd (v_l - v_f) + feedforward``, clamped.

    The desired gap grows with the follower's speed: ``d* = gap0 + headway * v_f``.

    Example:
        >>> c = ConstantTimeHeadway(0.05, gap0=5.0, headway=0.05, kp=1.0, kd=1.0)
        >>> s = torch.tensor([[6.0, 20.0, 0.0, 20.0]])
        >>> c.act(s, Platoon().observe_defender(s), 0, None)[0].tolist()  # d* = 6: hold
        [[0.0]]
    """

    def __init__(self, dt: float, gap0: float, headway: float, kp: float, kd: float,
                 feedforward: float = 0.0, limit: float = 5.0) -> None:
        self.dt, self.gap0, self.headway, self.kp, self.kd = dt, gap0, headway, kp, kd
        self.feedforward, self.limit = feedforward, limit

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> None:
        return None

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: None):
        v_l, v_f, d = obs.unbind(-1)
        desired = self.gap0 + self.headway * v_f
        u = self.kp * (d - desired) + self.kd * (v_l - v_f) + self.feedforward
        return u.clamp(-self.limit, self.limit)[:, None], None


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


def _leader_profile(name: str, steps: int, dt: float, friction: float = 0.0981) -> np.ndarray:
    """Acceleration ``[steps]`` of the deterministic scripted leader ``name`` (m/s^2)."""
    t = np.arange(steps) * dt
    if name == "constant":
        return np.full(steps, friction)
    if name == "full_throttle":
        return np.full(steps, 5.0)
    if name == "full_brake":
        return np.full(steps, -5.0)
    if name == "pulse":  # period 4 s: cruise 1 s, +3 for 1 s, -5 for 1 s, cruise 1 s
        phase = np.floor(t + 1e-9) % 4
        return np.select([phase == 1, phase == 2], [3.0, -5.0], friction)
    if name.startswith("bang_bang"):  # "bang_bang[:HALF_PERIOD[:-]]": +5 / -5 every HALF_PERIOD s
        parts = name.split(":")
        half = float(parts[1]) if len(parts) > 1 else 1.0
        first = -5.0 if len(parts) > 2 and parts[2] == "-" else 5.0
        return np.where(np.floor(t / half + 1e-9) % 2 == 0, first, -first)
    if name.startswith("throttle_brake:"):  # full throttle for T s, then full brake
        return np.where(t < float(name.split(":")[1]) - 1e-9, 5.0, -5.0)
    raise ValueError(f"unknown leader profile {name!r}")


# Fixed leaders tried by the exact LOST test (after the monotone tests).
_LOST_PROFILES = ("full_throttle", "full_brake", "bang_bang:1", "bang_bang:1:-", "throttle_brake:3")


class ScriptedLeader(Environment):
    """A leader that ignores the follower: one of :attr:`PROFILES`.

    =================== ==========================================================================
    profile             leader acceleration
    =================== ==========================================================================
    ``constant``        ``nu g``: exactly compensates friction, keeps its speed
    ``pulse``           period 4 s, repeating: cruise 1 s, +3 m/s^2 for 1 s, -5 for 1 s, cruise 1 s
    ``random``          smooth random profile: sum of 3 sinusoids (0.05-0.5 Hz, random amplitude
                        and phase, drawn per rollout from the generator at reset), clipped to box
    ``full_throttle``   +5 m/s^2 (worst case for an opening gap)
    ``full_brake``      -5 m/s^2 (worst case for a closing gap)
    ``bang_bang``       +5 for 1 s, -5 for 1 s, repeating
    =================== ==========================================================================

    Example:
        >>> env = ScriptedLeader("pulse", 0.05)
        >>> s = torch.zeros(2, 4)
        >>> env.act(s, s[:, :3], 30, env.reset(s))[0].tolist()  # t = 1.5 s: accelerating
        [[3.0], [3.0]]
    """

    PROFILES = ("constant", "pulse", "random", "full_throttle", "full_brake", "bang_bang")

    def __init__(self, profile: str, dt: float, friction: float = 0.0981) -> None:
        if profile not in self.PROFILES:
            raise ValueError(f"ScriptedLeader: unknown profile {profile!r}; known: {', '.join(self.PROFILES)}")
        self.profile, self.dt, self.friction = profile, dt, friction

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        if self.profile != "random":
            return None
        gen = generator if generator is not None else torch.Generator().manual_seed(0)
        draw = torch.rand(state.shape[0], 3, 3, generator=gen, dtype=torch.float64, device=gen.device)
        amplitude = 1.0 + 2.0 * draw[..., 0]            # 1..3 m/s^2 each, up to 9 together
        frequency = 0.05 + 0.45 * draw[..., 1]          # Hz
        phase = 2 * math.pi * draw[..., 2]
        like = dict(dtype=state.dtype, device=state.device)
        return amplitude.to(**like), frequency.to(**like), phase.to(**like)

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any):
        batch = state.shape[0]
        if self.profile == "random":
            amplitude, frequency, phase = memory
            t = step * self.dt
            a = (amplitude * torch.sin(2 * math.pi * frequency * t + phase)).sum(-1) + self.friction
            return a.clamp(-5.0, 5.0)[:, None], memory
        value = float(_leader_profile(self.profile, step + 1, self.dt, self.friction)[step])
        return state.new_full((batch, 1), value), memory
