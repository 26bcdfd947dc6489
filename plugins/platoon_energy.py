"""Two-car platoon with electric powertrains (paper, Sec. 4.2): safety and energy.

Both cars are :class:`plugins._vehicle.ElectricCar`: each player commands a motor torque
``T_m`` within the speed-dependent limit ``[-T_max(omega_m), T_max(omega_m)]`` and a friction-brake
torque ``T_b`` in ``[0, 2000]`` Nm. The follower (the defender) must keep ``2 <= d <= 10`` m behind
the leader (the attacker) and spend little electric energy (``specs/platoon-energy.stl``).
Powertrain tables: :mod:`plugins._powertrain`. Documentation, with the certification proof and
the choice of ``e_max``: ``docs/platoon-energy.md``.

State ``[B, 8]`` (the follower's torques, power and energy are state so that STL sees them):

========= ====== ============= ===================================================
name      unit   bounds        meaning
========= ====== ============= ===================================================
``x_l``   m      --            leader position
``v_l``   m/s    [0, 34.2]     leader speed (34.2 m/s: the motor's 1140 rad/s)
``x_f``   m      --            follower position
``v_f``   m/s    [0, 34.2]     follower speed
``T_m``   Nm     [-180, 180]   follower motor torque applied in the last step
``T_b``   Nm     [0, 2000]     follower brake torque applied in the last step
``p``     W      --            follower electric power in the last step (< 0: regeneration)
``e``     J      --            follower electric energy consumed since the start (net of regeneration)
========= ====== ============= ===================================================

Actions, both players ``(T_m, T_b)`` [Nm]: the declared box is ``[-180, 180] x [0, 2000]``, the
envelope of the speed-dependent motor box; :meth:`PlatoonEnergy.action_box` gives the box at a
state, and :meth:`PlatoonEnergy.step` clamps the motor torque into it.

Observations (both players): ``(v_l, v_f, d)``, as in the paper.

Example:
    >>> import torch
    >>> sys = PlatoonEnergy()
    >>> s0 = sys.sample_initial(3, torch.Generator().manual_seed(0), "test", torch.float64)
    >>> u = torch.tensor([[50.0, 0.0]], dtype=torch.float64).expand(3, 2)
    >>> s1 = sys.step(s0, u, u, 0.0)
    >>> s1.shape, bool((s1[:, 6] > 0).all()), bool((s1[:, 7] > 0).all())  # motoring costs energy
    (torch.Size([3, 8]), True, True)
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

from ._vehicle import ElectricCar, lag_follower_gap_range, run_open_loop
from .platoon import GAP_MAX, GAP_MIN, PID, ConstantTimeHeadway

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "AccelerationToTorque", "EnergyAwarePID", "PlatoonEnergy", "TorqueLagFollower", "TorqueLeader",
    "energy_summary",
]

SPEC_PATH = Path(__file__).resolve().parent.parent / "specs" / "platoon-energy.stl"

_DEFAULT_PARAMS = {
    "mass": 800.0, "rho": 1.22, "drag": 0.4, "area": 2.0, "rolling": 8e-3, "g": 9.81,
    "gear": 10.0, "wheel": 0.3, "brake_max": 2000.0, "clamp_leak": 1.0,
}
_CERT_TOL = 1e-6
# Open-loop pedal prefixes tried before lag matching (docs/platoon-energy.md, "Viable states").
_PREFIX = ((0.0, 0),) + tuple((u, n) for u in (-1.0, 0.0, 1.0) for n in (1, 3))


@dataclass
class PlatoonEnergy(System):
    """Two electric cars; the follower keeps ``2 <= x_l - x_f <= 10`` m and saves energy.

    Args:
        dt: step length [s] (paper: 0.05).
        params: vehicle constants (the paper's, both cars): ``mass`` 800 kg, ``rho`` 1.22 kg/m^3,
            ``drag`` 0.4, ``area`` 2 m^2, ``rolling`` 8e-3, ``g`` 9.81 m/s^2, ``gear`` 10,
            ``wheel`` 0.3 m, ``brake_max`` 2000 Nm, ``clamp_leak`` 1 (gradient factor of the
            clamps outside their bounds, :func:`plugins._vehicle.leaky_clamp`).

    Raises:
        ValueError: an unknown parameter, a non-positive ``dt``, or a ``dt`` so large that the
            step is no longer monotone in the speed (the certification's premise).
    """

    name = "platoon-energy"
    description = ("two electric cars: torque-commanding leader and follower, 2 <= d <= 10 m "
                   "and an energy budget (paper Sec. 4.2)")
    state_names = ("x_l", "v_l", "x_f", "v_f", "T_m", "T_b", "p", "e")
    signals = (
        Signal("d", "m", "gap x_l - x_f"),
        Signal("v_l", "m/s", "leader speed"),
        Signal("v_f", "m/s", "follower speed"),
        Signal("dv", "m/s", "relative speed v_l - v_f (positive: gap opening)"),
        Signal("T_m", "Nm", "follower motor torque (last step; < 0: regeneration)"),
        Signal("T_b", "Nm", "follower friction-brake torque (last step)"),
        Signal("p", "W", "follower electric power (last step; < 0: regeneration)"),
        Signal("e", "J", "follower electric energy consumed since the start, net of regeneration"),
    )
    defender_action = ActionSpace(("T_m", "T_b"), (-180.0, 0.0), (180.0, 2000.0), ("Nm", "Nm"))
    attacker_action = ActionSpace(("T_m", "T_b"), (-180.0, 0.0), (180.0, 2000.0), ("Nm", "Nm"))
    defender_obs = ("v_l", "v_f", "d")
    attacker_obs = ("v_l", "v_f", "d")
    noise_dim = 2
    default_spec = SPEC_PATH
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
            raise ValueError(f"PlatoonEnergy: unknown parameter(s) {unknown}; known: {sorted(_DEFAULT_PARAMS)}")
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ValueError(f"PlatoonEnergy: dt must be a positive number, got {self.dt!r}")
        self.params = {**_DEFAULT_PARAMS, **{k: float(v) for k, v in self.params.items()}}
        if not self.car.monotone(self.dt):
            raise ValueError(f"PlatoonEnergy: dt = {self.dt} is too large: the speed step must be "
                             "monotone in the speed (see ElectricCar.monotone)")

    @property
    def car(self) -> ElectricCar:
        """Both cars' physics (identical cars)."""
        p = self.params
        return ElectricCar(mass=p["mass"], rho=p["rho"], drag=p["drag"], area=p["area"],
                           rolling=p["rolling"], g=p["g"], gear=p["gear"], wheel=p["wheel"],
                           brake_max=p["brake_max"], leak=p["clamp_leak"])

    def action_box(self, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The follower's action box at ``state [B, 8]``: ``(low, high)``, each ``[B, 2]``.

        ``T_m`` in ``[-T_max(omega(v_f)), T_max(omega(v_f))]``, ``T_b`` in ``[0, brake_max]``.
        The leader's box is the same with ``v_l``: :meth:`leader_box`.
        """
        return self._box(state[..., 3])

    def leader_box(self, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The leader's action box at ``state [B, 8]`` (see :meth:`action_box`)."""
        return self._box(state[..., 1])

    def _box(self, v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        bound = self.car.torque_bound(v)
        zero = torch.zeros_like(bound)
        return (torch.stack((-bound, zero), -1),
                torch.stack((bound, zero + self.params["brake_max"]), -1))

    # --- dynamics -------------------------------------------------------------------------

    def step(self, state: torch.Tensor, u_a: torch.Tensor, u_e: torch.Tensor, t: float) -> torch.Tensor:
        """Next state ``[B, 8]`` from ``state``, follower torques ``u_a [B, 2]``, leader ``u_e [B, 2]``.

        Example:
            >>> s = torch.tensor([[5.0, 20.0, 0.0, 20.0, 0, 0, 0, 0]], dtype=torch.float64)
            >>> brake = torch.tensor([[0.0, 500.0]], dtype=torch.float64)
            >>> out = PlatoonEnergy().step(s, brake, brake, 0.0)[0]
            >>> round(out[3].item(), 6), out[5].item(), out[6].item()  # braking: no electric energy
            (19.879709, 500.0, 0.0)
        """
        car, dt = self.car, self.dt
        x_l, v_l, _, _ = car.advance(state[..., 0], state[..., 1], u_e[..., 0], u_e[..., 1], dt)
        x_f, v_f, torque, brake = car.advance(state[..., 2], state[..., 3], u_a[..., 0], u_a[..., 1], dt)
        electric, _, _ = car.energy(x_f - state[..., 2], torque, brake, dt)
        return torch.stack((x_l, v_l, x_f, v_f, torque, brake, electric / dt, state[..., 7] + electric), -1)

    def observe_defender(self, state: torch.Tensor) -> torch.Tensor:
        """``(v_l, v_f, d)`` ``[B, 3]`` in physical units."""
        return torch.stack((state[..., 1], state[..., 3], state[..., 0] - state[..., 2]), dim=-1)

    def observe_attacker(self, state: torch.Tensor) -> torch.Tensor:
        """``(v_l, v_f, d)`` ``[B, 3]`` (the same as the defender's)."""
        return self.observe_defender(state)

    def normalise_defender_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Speeds as ``(v - 18.5) / 10``, the gap from ``[2, 10]`` to ``[-1, 1]`` (as the platoon)."""
        mid_d, half_d = (GAP_MIN + GAP_MAX) / 2, (GAP_MAX - GAP_MIN) / 2
        return torch.stack(((obs[..., 0] - 18.5) / 10.0, (obs[..., 1] - 18.5) / 10.0,
                            (obs[..., 2] - mid_d) / half_d), dim=-1)

    def normalise_attacker_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """The same scaling as :meth:`normalise_defender_obs`."""
        return self.normalise_defender_obs(obs)

    def signal_values(self, trajectory: torch.Tensor) -> dict[str, torch.Tensor]:
        """Every signal of :attr:`signals` from a trajectory ``[..., T, 8]``, each ``[..., T]``."""
        v_l, v_f = trajectory[..., 1], trajectory[..., 3]
        return {"d": trajectory[..., 0] - trajectory[..., 2], "v_l": v_l, "v_f": v_f, "dv": v_l - v_f,
                "T_m": trajectory[..., 4], "T_b": trajectory[..., 5], "p": trajectory[..., 6],
                "e": trajectory[..., 7]}

    # --- initial states -------------------------------------------------------------------

    def sample_initial(
        self, n: int, generator: torch.Generator, split: str = "train", dtype: torch.dtype = torch.float32
    ) -> torch.Tensor:
        """``n`` initial states ``[n, 8]``: the platoon's distributions, torques and energy zero.

        ``"train"``: ``d0 ~ U(2, 6)`` m, ``v_l, v_f ~ U(15, 20)`` m/s (paper, Appendix B);
        ``"test"``: ``d0 ~ U(2, 6)``, ``v_l ~ U(17, 20)``, ``v_f ~ U(15, 17)``.

        Raises:
            ValueError: ``split`` is not ``"train"`` or ``"test"``, or ``n < 0``.
        """
        ranges = {"train": ((2.0, 6.0), (15.0, 20.0), (15.0, 20.0)),
                  "test": ((2.0, 6.0), (17.0, 20.0), (15.0, 17.0))}
        if split not in ranges:
            raise ValueError(f"PlatoonEnergy.sample_initial: split must be 'train' or 'test', got {split!r}")
        if n < 0:
            raise ValueError(f"PlatoonEnergy.sample_initial: n must be >= 0, got {n}")
        u = torch.rand(n, 3, generator=generator, dtype=dtype, device=generator.device)
        low = torch.tensor([r[0] for r in ranges[split]], dtype=dtype, device=u.device)
        high = torch.tensor([r[1] for r in ranges[split]], dtype=dtype, device=u.device)
        d0, v_l, v_f = (low + (high - low) * u).unbind(-1)
        zero = torch.zeros_like(d0)
        return torch.stack((d0, v_l, zero, v_f, zero, zero, zero, zero), dim=-1)

    # --- baselines and scripted environments ----------------------------------------------

    def baselines(self) -> dict[str, Controller]:
        """``pid_energy`` (energy-aware PID), ``pid`` and ``cth`` (the platoon's, mapped onto torques).

        Gains: docs/platoon-energy.md, "Baselines" (tuned on certified-viable train states).
        """
        car, dt = self.car, self.dt
        return {
            "pid_energy": EnergyAwarePID(car, dt, kp=1.0, ki=0.05, kd=4.0, brake_on=3.5, brake_full=2.5),
            "pid": AccelerationToTorque(PID(dt, kp=2.0, ki=0.05, kd=8.0, limit=math.inf), car, dt),
            "cth": AccelerationToTorque(
                ConstantTimeHeadway(dt, gap0=4.0, headway=0.1, kp=2.0, kd=8.0, limit=math.inf), car, dt),
        }

    def scripted_environments(self) -> dict[str, Environment]:
        """Leaders that ignore the follower, in torques (see :class:`TorqueLeader`)."""
        return {name: TorqueLeader(name, self.car, self.dt) for name in TorqueLeader.PROFILES}

    # --- honest evaluation ----------------------------------------------------------------

    def certify(self, initial: torch.Tensor, steps: int) -> torch.Tensor:
        """VIABLE / LOST / UNDETERMINED per initial state ``[N, 8]`` over samples ``0..steps``.

        VIABLE: the torque lag follower (:class:`TorqueLagFollower`, after an open-loop pedal
        prefix found per state) keeps ``2 < d < 10`` against every admissible leader (comparison
        theorem: full motor torque and full braking bound the gap). LOST: against full motor
        torque no follower stays within 10 m, or against full braking none stays beyond 2 m
        (monotone tests). See docs/platoon-energy.md.

        Example:
            >>> s = torch.tensor([[4.0, 18.0, 0.0, 18.0, 0, 0, 0, 0],
            ...                   [3.0, 20.0, 0.0, 15.0, 0, 0, 0, 0]], dtype=torch.float64)
            >>> PlatoonEnergy().certify(s, 200).tolist()
            [1, 2]
        """
        codes, _ = self._certify(initial, steps)
        return torch.as_tensor(codes, dtype=torch.int64, device=initial.device)

    def certificate_controller(self, initial: torch.Tensor, steps: int) -> TorqueLagFollower:
        """The follower strategy behind the VIABLE certificates for the batch ``initial [N, 8]``."""
        _, (pedal, prefix) = self._certify(initial, steps)
        return TorqueLagFollower(self.car, self.dt, pedal, prefix)

    def _certify(self, initial: torch.Tensor, steps: int) -> tuple[np.ndarray, tuple]:
        s = initial.detach().to("cpu", torch.float64).numpy().reshape(-1, len(self.state_names))
        car, dt = self.car, self.dt
        codes = np.full(s.shape[0], UNDETERMINED, dtype=np.int64)
        gap0 = s[:, 0] - s[:, 2]
        ok_now = (gap0 > GAP_MIN) & (gap0 < GAP_MAX)
        x_ft, v_ft = run_open_loop(s[:, 0], s[:, 1], np.ones(steps), car, dt)
        x_fb, v_fb = run_open_loop(s[:, 0], s[:, 1], -np.ones(steps), car, dt)
        pedal, prefix = (np.asarray(c) for c in zip(*_PREFIX))
        offset = np.zeros(len(_PREFIX))  # lag matching without offset: the lemma needs it here
        lo_fb, _ = lag_follower_gap_range(x_fb, v_fb, s[:, 2], s[:, 3], pedal, prefix, offset, car, dt)
        _, hi_ft = lag_follower_gap_range(x_ft, v_ft, s[:, 2], s[:, 3], pedal, prefix, offset, car, dt)
        safe = (lo_fb > GAP_MIN + _CERT_TOL) & (hi_ft < GAP_MAX - _CERT_TOL) & ok_now[:, None]
        viable = safe.any(axis=1)
        choice = np.where(viable, safe.argmax(axis=1), 0)
        codes[viable] = VIABLE
        # LOST: monotone tests (no follower is ahead of the full-throttle one, nor behind the
        # full-braking one, at any sample).
        x_f_ft, _ = run_open_loop(s[:, 2], s[:, 3], np.ones(steps), car, dt)
        x_f_fb, _ = run_open_loop(s[:, 2], s[:, 3], -np.ones(steps), car, dt)
        lost = (gap0 < GAP_MIN - _CERT_TOL) | (gap0 > GAP_MAX + _CERT_TOL)
        lost |= ((x_ft - x_f_ft) > GAP_MAX + _CERT_TOL).any(axis=1)
        lost |= ((x_fb - x_f_fb) < GAP_MIN - _CERT_TOL).any(axis=1)
        codes[lost & ~viable] = LOST
        return codes, (pedal[choice], prefix[choice])

    # --- presentation ---------------------------------------------------------------------

    def plot_trajectory(self, figure: Figure, time: Any, runs: Mapping[str, Mapping[str, Any]]) -> None:
        """The paper's Fig. 3 layout: gap with the ``[2, 10]`` m band, speeds, torques, power."""
        axes = figure.subplots(4, 1, sharex=True)
        ax_d, ax_v, ax_t, ax_p = axes
        ax_d.axhspan(GAP_MIN, GAP_MAX, color="tab:green", alpha=0.12, label="allowed gap")
        for i, (label, run) in enumerate(runs.items()):
            c = f"C{i}"
            ax_d.plot(time, run["d"], color=c, label=label)
            ax_v.plot(time, run["v_f"], color=c, label=f"{label}: follower")
            ax_v.plot(time, run["v_l"], color=c, linestyle="--", alpha=0.6, label=f"{label}: leader")
            ax_t.plot(time, run["T_m"], color=c, label=f"{label}: motor")
            ax_t.plot(time, -np.asarray(run["T_b"]) / 10.0, color=c, linestyle=":",
                      label=f"{label}: -brake / 10")
            ax_p.plot(time, np.asarray(run["p"]) / 1e3, color=c, label=label)
        ax_d.set_ylabel("distance d [m]")
        ax_v.set_ylabel("speed [m/s]")
        ax_t.set_ylabel("torque [Nm]")
        ax_p.set_ylabel("electric power [kW]")
        ax_p.set_xlabel("time [s]")
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.legend(loc="best", fontsize="x-small")

    def plot_operating_points(self, figure: Figure, runs: Mapping[str, Mapping[str, Any]]) -> None:
        """The paper's Fig. 8: each run's follower operating points over the efficiency map.

        ``runs``: label -> ``{"v_f": [T], "T_m": [T]}`` (arrays, any number of rollouts
        concatenated); one panel per run, side by side, the motor-torque limit drawn on top.
        """
        pt = self.car.powertrain
        omega = np.asarray(pt.omega_map)
        torque = np.asarray(pt.torque_map)
        eta = np.asarray(pt.eta_map)
        axes = figure.subplots(1, len(runs), sharey=True, squeeze=False)[0]
        for ax, (label, run) in zip(axes, runs.items()):
            grid_t = np.concatenate((-torque[:0:-1], torque))
            grid_eta = np.concatenate((eta[:, :0:-1], eta), axis=1)
            filled = ax.contourf(omega, grid_t, grid_eta.T, levels=np.linspace(0.5, 0.9, 9), cmap="viridis")
            ax.plot(pt.omega_limit, pt.torque_max, color="k", lw=1)
            ax.plot(pt.omega_limit, -np.asarray(pt.torque_max), color="k", lw=1)
            w = self.car.omega(np.asarray(run["v_f"]))
            ax.scatter(w, run["T_m"], s=2, color="tab:red", alpha=0.3)
            ax.set_title(label)
            ax.set_xlabel("motor speed ω [rad/s]")
        axes[0].set_ylabel("motor torque T_m [Nm]")
        figure.colorbar(filled, ax=list(axes), label="efficiency η")


# --- energy accounting ----------------------------------------------------------------------


def energy_summary(system: PlatoonEnergy, states: torch.Tensor) -> dict[str, np.ndarray]:
    """Per rollout of ``states [N, T, 8]``: the follower's energy flows, each ``[N]`` float64.

    Keys: ``distance`` [m], ``consumed`` (net electric energy, J), ``drawn`` (drawn from the
    battery, J), ``regenerated`` (returned to the battery, J), ``brake`` (dissipated by the
    friction brake, J), ``motor_braking`` (mechanical energy absorbed by the motor, J),
    ``kwh_per_100km`` (``consumed`` per distance), ``brake_share`` (``brake / (brake +
    motor_braking)``, NaN where the follower never braked).

    Example:
        >>> sys = PlatoonEnergy()
        >>> s = sys.sample_initial(2, torch.Generator().manual_seed(0), "test", torch.float64)
        >>> u = torch.tensor([[40.0, 0.0]], dtype=torch.float64).expand(2, 2)
        >>> run = torch.stack([s, sys.step(s, u, u, 0.0)], dim=1)
        >>> out = energy_summary(sys, run)
        >>> bool((out["kwh_per_100km"] > 0).all()), out["regenerated"].tolist()
        (True, [0.0, 0.0])
    """
    s = states.detach().to("cpu", torch.float64)
    car, dt = system.car, system.dt
    dx = s[:, 1:, 2] - s[:, :-1, 2]
    electric, work, brake = car.energy(dx, s[:, 1:, 4], s[:, 1:, 5], dt)
    distance = (s[:, -1, 2] - s[:, 0, 2]).numpy()
    consumed = electric.sum(1).numpy()
    braking = (-work).clamp(min=0).sum(1).numpy()
    brake_j = brake.sum(1).numpy()
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(brake_j + braking > 0, brake_j / (brake_j + braking), np.nan)
        per_100km = np.where(distance > 0, consumed / distance * 1e5 / 3.6e6, np.nan)
    return {
        "distance": distance, "consumed": consumed, "drawn": electric.clamp(min=0).sum(1).numpy(),
        "regenerated": (-electric).clamp(min=0).sum(1).numpy(), "brake": brake_j,
        "motor_braking": braking, "kwh_per_100km": per_100km, "brake_share": share,
    }


# --- controllers ----------------------------------------------------------------------------


class AccelerationToTorque(Controller):
    """An acceleration controller of the two-car platoon, mapped onto torques.

    The inner controller's acceleration command ``a`` becomes the target speed ``v_f + a dt``;
    :meth:`ElectricCar.torques_for_speed` realises it, regenerating first and braking only for
    what the motor cannot absorb (rolling and air resistance are compensated exactly, so the
    inner controller needs no friction feed-forward).

    Example:
        >>> c = AccelerationToTorque(PID(0.05, kp=1.0, ki=0.0, kd=1.0), ElectricCar(), 0.05)
        >>> s = torch.tensor([[8.0, 20.0, 0.0, 20.0, 0, 0, 0, 0]], dtype=torch.float64)
        >>> [round(x, 3) for x in c.act(s, PlatoonEnergy().observe_defender(s), 0, c.reset(s))[0][0].tolist()]
        [55.74, 0.0]
    """

    def __init__(self, inner: Controller, car: ElectricCar, dt: float) -> None:
        self.inner, self.car, self.dt = inner, car, dt

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        return self.inner.reset(state, generator)

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any):
        accel, memory = self.inner.act(state, obs, step, memory)
        v_f = state[..., 3]
        torque, brake = self.car.torques_for_speed(v_f, v_f + accel[..., 0] * self.dt, self.dt)
        return torch.stack((torque, brake), -1), memory


class EnergyAwarePID(Controller):
    """The reference's energy-aware PID: the motor tracks the gap, the brake only saves it.

    The PID on ``d - 6`` (as :class:`plugins.platoon.PID`, with anti-windup) commands an
    acceleration. The motor realises it as far as it can (torque and regeneration within
    ``T_max``; rolling and air resistance compensated); the friction brake supplies the rest
    (what :meth:`ElectricCar.torques_for_speed` would brake) only when the gap error is large and
    closing, ramped in: ``T_b = ramp(d) * deficit`` while ``v_l < v_f``, with
    ``ramp(d) = clip((brake_on - d) / (brake_on - brake_full), 0, 1)``.

    Example:
        >>> c = EnergyAwarePID(ElectricCar(), 0.05, kp=1.0, ki=0.0, kd=2.0, brake_on=3.5, brake_full=2.5)
        >>> s = torch.tensor([[3.0, 18.0, 0.0, 20.0, 0, 0, 0, 0]], dtype=torch.float64)
        >>> [round(x, 3) for x in c.act(s, PlatoonEnergy().observe_defender(s), 0, c.reset(s))[0][0].tolist()]
        [-149.786, 52.374]
    """

    def __init__(self, car: ElectricCar, dt: float, kp: float, ki: float, kd: float,
                 brake_on: float, brake_full: float, reference: float = 6.0, i_max: float = 50.0) -> None:
        if not brake_on > brake_full:
            raise ValueError(f"EnergyAwarePID: brake_on ({brake_on}) must exceed brake_full ({brake_full})")
        self.car, self.dt = car, dt
        self.pid = PID(dt, kp=kp, ki=ki, kd=kd, reference=reference, i_max=i_max, limit=math.inf)
        self.brake_on, self.brake_full = brake_on, brake_full

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        return self.pid.reset(state, generator)

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any):
        accel, memory = self.pid.act(state, obs, step, memory)
        v_l, v_f, d = obs.unbind(-1)
        torque, deficit = self.car.torques_for_speed(v_f, v_f + accel[..., 0] * self.dt, self.dt)
        ramp = ((self.brake_on - d) / (self.brake_on - self.brake_full)).clamp(0.0, 1.0)
        brake = torch.where(v_l < v_f, ramp * deficit, torch.zeros_like(ramp))
        return torch.stack((torque, brake), -1), memory


class TorqueLagFollower(Controller):
    """The certificate strategy: an open-loop pedal prefix, then match the leader's speed.

    Row ``i`` holds the pedal ``pedal[i]`` (:meth:`ElectricCar.open_loop_speed`: 1 full motor
    torque, -1 full regeneration and brake, 0 coasting) for ``prefix[i]`` steps, then commands
    the torques that bring its next speed to ``clip(v_l, lo(v_f), hi(v_f))``.

    Example:
        >>> c = TorqueLagFollower(ElectricCar(), 0.05, np.zeros(1), np.zeros(1, dtype=int))
        >>> s = torch.tensor([[5.0, 20.0, 0.0, 19.0, 0, 0, 0, 0]], dtype=torch.float64)
        >>> [round(x, 4) for x in c.act(s, PlatoonEnergy().observe_defender(s), 0, c.reset(s))[0][0].tolist()]
        [155.0433, 0.0]
    """

    def __init__(self, car: ElectricCar, dt: float, pedal: np.ndarray, prefix: np.ndarray) -> None:
        self.car, self.dt = car, dt
        self.pedal, self.prefix = np.asarray(pedal, dtype=np.float64), np.asarray(prefix)

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> tuple:
        if state.shape[0] != self.pedal.shape[0]:
            raise ValueError(f"TorqueLagFollower: built for {self.pedal.shape[0]} states, got {state.shape[0]}")
        return (torch.as_tensor(self.pedal, dtype=state.dtype, device=state.device),
                torch.as_tensor(self.prefix, device=state.device))

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: tuple):
        pedal, prefix = memory
        v_l, v_f = obs[..., 0], obs[..., 1]
        lo, hi = self.car.speed_bounds(v_f, self.dt)
        target = torch.minimum(torch.maximum(v_l, lo), hi)
        torque, brake = self.car.torques_for_speed(v_f, target, self.dt)
        bound = self.car.torque_bound(v_f)
        open_torque = pedal * bound
        open_brake = (-pedal).clamp(min=0) * self.car.brake_max
        out = torch.where((step < prefix)[:, None], torch.stack((open_torque, open_brake), -1),
                          torch.stack((torque, brake), -1))
        return out, memory


# --- scripted leaders -----------------------------------------------------------------------


def _urban_acceleration(t: np.ndarray) -> np.ndarray:
    """Stop-and-go cycle [m/s^2], period 12 s: -3.5 for 6 s (from up to 20 m/s: stops, then
    stands braked), +2.5 for 4 s, cruise 2 s."""
    phase = np.mod(t + 1e-9, 12.0)
    return np.select([phase < 6.0, phase < 10.0], [-3.5, 2.5], 0.0)


class TorqueLeader(Environment):
    """A leader that ignores the follower, commanding torques: one of :attr:`PROFILES`.

    ================ =============================================================================
    profile          leader command
    ================ =============================================================================
    ``constant``     the torque that keeps its speed (compensates rolling and air resistance)
    ``pulse``        period 4 s: cruise 1 s, +3 m/s^2 for 1 s, -5 m/s^2 for 1 s, cruise 1 s
    ``random``       smooth random acceleration, sum of 3 sinusoids (amplitudes U(1, 3) m/s^2,
                     0.05-0.5 Hz, random phase, drawn per rollout at reset)
    ``full_throttle`` full motor torque ``T_max(omega)`` (speed dependent), no brake
    ``full_brake``   full regeneration ``-T_max(omega)`` and full brake 2000 Nm
    ``bang_bang``    full throttle for 1 s, full brake for 1 s, repeating
    ``stop_and_go``  urban cycle, period 12 s: -3.5 m/s^2 for 6 s (stops, then stands),
                     +2.5 m/s^2 for 4 s, cruise 2 s
    ================ =============================================================================

    Accelerations are realised by :meth:`ElectricCar.torques_for_speed` (regeneration first),
    clamped into the box.

    Example:
        >>> env = TorqueLeader("full_throttle", ElectricCar(), 0.05)
        >>> s = torch.tensor([[5.0, 20.0, 0.0, 20.0, 0, 0, 0, 0]], dtype=torch.float64)
        >>> [round(x, 4) for x in env.act(s, s[:, :3], 0, env.reset(s))[0][0].tolist()]
        [149.7856, 0.0]
    """

    PROFILES = ("constant", "pulse", "random", "full_throttle", "full_brake", "bang_bang", "stop_and_go")

    def __init__(self, profile: str, car: ElectricCar, dt: float) -> None:
        if profile not in self.PROFILES:
            raise ValueError(f"TorqueLeader: unknown profile {profile!r}; known: {', '.join(self.PROFILES)}")
        self.profile, self.car, self.dt = profile, car, dt

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        if self.profile != "random":
            return None
        gen = generator if generator is not None else torch.Generator().manual_seed(0)
        draw = torch.rand(state.shape[0], 3, 3, generator=gen, dtype=torch.float64, device=gen.device)
        like = dict(dtype=state.dtype, device=state.device)
        return ((1.0 + 2.0 * draw[..., 0]).to(**like), (0.05 + 0.45 * draw[..., 1]).to(**like),
                (2 * math.pi * draw[..., 2]).to(**like))

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any):
        v = state[..., 1]
        t = step * self.dt
        bound = self.car.torque_bound(v)
        full = self.car.brake_max + torch.zeros_like(v)
        if self.profile == "full_throttle" or (self.profile == "bang_bang" and math.floor(t + 1e-9) % 2 == 0):
            return torch.stack((bound, torch.zeros_like(v)), -1), memory
        if self.profile in ("full_brake", "bang_bang"):
            return torch.stack((-bound, full), -1), memory
        if self.profile == "random":
            amplitude, frequency, phase = memory
            accel = (amplitude * torch.sin(2 * math.pi * frequency * t + phase)).sum(-1)
        elif self.profile == "pulse":
            phase_ = math.floor(t + 1e-9) % 4
            accel = torch.full_like(v, {1: 3.0, 2: -5.0}.get(phase_, 0.0))
        elif self.profile == "stop_and_go":
            accel = torch.full_like(v, float(_urban_acceleration(np.asarray(t))))
        else:  # constant
            accel = torch.zeros_like(v)
        torque, brake = self.car.torques_for_speed(v, v + accel * self.dt, self.dt)
        return torch.stack((torque, brake), -1), memory
