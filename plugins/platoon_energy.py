"""Two-car platoon with electric powertrains (paper, Sec. 4.2): safety and energy.

Both cars are :class:`stl_adversarial_plugins._vehicle.ElectricCar`: each player commands a motor torque
``T_m`` within the speed-dependent limit ``[-T_max(omega_m), T_max(omega_m)]`` and a friction-brake
torque ``T_b`` in ``[0, 2000]`` Nm. The follower (the defender) must keep ``2 <= d <= 10`` m behind
the leader (the attacker) and spend little electric energy (``specs/platoon-energy.stl``).
Powertrain tables: :mod:`stl_adversarial_plugins._powertrain`. Documentation, with the certification proof and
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

Actions, both players ``(T_m, T_b)`` [Nm]. The box depends on the state
(:meth:`PlatoonEnergy.action_bounds`: ``|T_m| <= T_max`` at the player's own motor speed); the
declared :class:`ActionSpace` ``[-180, 180] x [0, 2000]`` is its envelope. The networks squash
into the state's box; :meth:`PlatoonEnergy.step` clamps again.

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

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from adversarial import profiles
from adversarial.errors import ConfigError
from adversarial.pid import PID
from adversarial.plotting import Panel, plot_runs, spec_thresholds
from adversarial.system import ActionSpace, Controller, Environment, Signal, System, Verdict

from . import spec_file
from ._vehicle import ElectricCar, clamp_leak_field, lag_certificate, run_open_loop
from .platoon import GAP_MAX, GAP_MIN, GapFollowing, Platoon

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "LEADERS", "AccelerationToTorque", "EnergyAwarePID", "PlatoonEnergy", "PlatoonEnergyParams",
    "TorqueLagFollower", "energy_summary", "leader_profiles",
]

#: The spec shipped with the plugin (package data; the source tree's file in an editable install).
SPEC_PATH = spec_file("platoon-energy.stl")

_CERT_TOL = 1e-6
# Open-loop pedal prefixes tried before lag matching (docs/platoon-energy.md, "Viable states").
_PREFIX = ((0.0, 0),) + tuple((u, n) for u in (-1.0, 0.0, 1.0) for n in (1, 3))


@dataclass(frozen=True)
class PlatoonEnergyParams:
    """Vehicle constants of both cars (the paper's, Sec. 4.2; see :class:`ElectricCar`).

    Set them with ``advtrain --system mass=1000``, a ``[system]`` table in the TOML config, or
    ``PlatoonEnergy(params={"mass": 1000})``.

    Raises:
        ValueError: a value outside its range.
    """

    mass: float = field(default=800.0, metadata={"doc": "vehicle mass", "unit": "kg"})
    rho: float = field(default=1.22, metadata={"doc": "air density", "unit": "kg/m^3"})
    drag: float = field(default=0.4, metadata={"doc": "aerodynamic drag coefficient C_a", "unit": "1"})
    area: float = field(default=2.0, metadata={"doc": "frontal area S", "unit": "m^2"})
    rolling: float = field(default=8e-3, metadata={"doc": "rolling-resistance coefficient C_r", "unit": "1"})
    g: float = field(default=9.81, metadata={"doc": "gravity", "unit": "m/s^2"})
    gear: float = field(default=10.0, metadata={"doc": "gear ratio r_g (motor / wheel speed)", "unit": "1"})
    wheel: float = field(default=0.3, metadata={"doc": "effective wheel radius R_e", "unit": "m"})
    brake_max: float = field(default=2000.0, metadata={"doc": "largest friction-brake torque", "unit": "Nm"})
    clamp_leak: float = clamp_leak_field()

    def __post_init__(self) -> None:
        for key in ("mass", "gear", "wheel", "brake_max", "g"):
            if not 0 < getattr(self, key) < 1e6:  # NaN fails every comparison, so it lands here too
                raise ValueError(f"{key} = {getattr(self, key)!r}: expected a number in (0, 1e6)")
        for key in ("rho", "drag", "area", "rolling"):
            if not 0 <= getattr(self, key) < 1e6:
                raise ValueError(f"{key} = {getattr(self, key)!r}: expected a number in [0, 1e6)")
        if not 0 <= self.clamp_leak <= 1:
            raise ValueError(f"clamp_leak = {self.clamp_leak!r}: expected a number in [0, 1]")


class PlatoonEnergy(GapFollowing, System):
    """Two electric cars; the follower keeps ``2 <= x_l - x_f <= 10`` m and saves energy.

    Args:
        params: the vehicle constants, :class:`PlatoonEnergyParams` (or a mapping of its fields).
        dt: step length [s] (default 0.05, the paper's).

    Raises:
        ConfigError: an unknown parameter, a value out of range, a non-positive ``dt``, or a
            ``dt`` so large that the speed step is no longer monotone in the speed (the
            certification's premise, :meth:`ElectricCar.monotone`).
    """

    name = "platoon-energy"
    description = ("two electric cars: torque-commanding leader and follower, 2 <= d <= 10 m "
                   "and an energy budget (paper Sec. 4.2)")
    state_names = ("x_l", "v_l", "x_f", "v_f", "T_m", "T_b", "p", "e")
    signals = (
        *GapFollowing.signals,
        Signal("T_m", "Nm", "follower motor torque (last step; < 0: regeneration)"),
        Signal("T_b", "Nm", "follower friction-brake torque (last step)"),
        Signal("p", "W", "follower electric power (last step; < 0: regeneration)"),
        Signal("e", "J", "follower electric energy consumed since the start, net of regeneration"),
    )
    # rest: a zero output coasts with the brake off, and "brake off" is reachable exactly (the
    # squash's off side, see docs/platoon-energy.md). For the defender it ended the motor-
    # against-brake fight. The attacker must be able to play the certificate's witness, full
    # throttle, exactly: with the centred squash its brake never went below a few Nm, and with
    # the plain tanh its motor torque stopped at 0.9999 T_max; either cost lost states that full
    # throttle breaks by a hair. reach makes the box's edges exact outputs.
    defender_action = ActionSpace(("T_m", "T_b"), (-180.0, 0.0), (180.0, 2000.0), ("Nm", "Nm"),
                                  rest=(0.0, 0.0))
    attacker_action = ActionSpace(("T_m", "T_b"), (-180.0, 0.0), (180.0, 2000.0), ("Nm", "Nm"),
                                  rest=(0.0, 0.0), reach=1.001)
    noise_dim = 2
    default_spec = SPEC_PATH
    dt = 0.05
    Params = PlatoonEnergyParams
    # The networks see (v_l, v_f, d) and command torques whatever the constants.
    evaluation_params = ("mass", "rho", "drag", "area", "rolling", "g", "brake_max")
    # The platoon's recipe (docs/platoon.md): horizon curriculum 40 -> 100 steps, the defender
    # trained against the worst of the attacker population and the worst-case scripted leaders;
    # a quarter of its batch drives behind the calm leaders instead, where the energy is its
    # own choice (docs/platoon-energy.md, "Default hyperparameters").
    default_hparams = {**Platoon.default_hparams, "scripted_mix": 0.25,
                       "scripted_mix_envs": ("constant", "pulse", "random", "stop_and_go")}

    def __init__(self, params: Any = None, *, dt: float | None = None) -> None:
        super().__init__(params, dt=dt)
        p = self.params
        self._car = ElectricCar(mass=p.mass, rho=p.rho, drag=p.drag, area=p.area, rolling=p.rolling,
                                g=p.g, gear=p.gear, wheel=p.wheel, brake_max=p.brake_max,
                                leak=p.clamp_leak)
        if not self._car.monotone(self.dt):
            raise ConfigError(f"dt = {self.dt} ({self.name}): too large, the speed step must be "
                              "monotone in the speed (see ElectricCar.monotone)")

    @property
    def car(self) -> ElectricCar:
        """Both cars' physics (identical cars)."""
        return self._car

    def action_bounds(self, state: torch.Tensor, player: str) -> tuple[torch.Tensor, torch.Tensor]:
        """The box at ``state [B, 8]``: ``(low, high)``, each ``[B, 2]``.

        ``T_m`` in ``[-T_max(omega), T_max(omega)]`` at the player's own motor speed (``v_f`` for
        the defender, ``v_l`` for the attacker), ``T_b`` in ``[0, brake_max]``: inside the
        declared box (its envelope). Not differentiable in the state (a limit, not a lever).

        Example:
            >>> s = torch.tensor([[5.0, 30.0, 0.0, 10.0, 0, 0, 0, 0]], dtype=torch.float64)
            >>> [[round(x, 2) for x in b[0].tolist()] for b in PlatoonEnergy().action_bounds(s, "attacker")]
            [[-99.77, 0.0], [99.77, 2000.0]]
        """
        self.action_space(player)  # validates the name
        v = state[..., 3] if player == "defender" else state[..., 1]
        bound = self._car.torque_bound(v.detach())
        zero = torch.zeros_like(bound)
        return torch.stack((-bound, zero), -1), torch.stack((bound, zero + self._car.brake_max), -1)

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

    def signal_values(self, trajectory: torch.Tensor) -> dict[str, torch.Tensor]:
        """Every signal of :attr:`signals` from a trajectory ``[..., T, 8]``, each ``[..., T]``."""
        return {**super().signal_values(trajectory), "T_m": trajectory[..., 4],
                "T_b": trajectory[..., 5], "p": trajectory[..., 6], "e": trajectory[..., 7]}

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
        d0, v_l, v_f = self.initial_gap_speeds(n, generator, split, dtype)
        zero = torch.zeros_like(d0)
        return torch.stack((d0, v_l, zero, v_f, zero, zero, zero, zero), dim=-1)

    # --- baselines and scripted environments ----------------------------------------------

    def baselines(self) -> dict[str, Controller]:
        """``pid_energy`` (energy-aware PID), ``pid`` and ``cth`` (the platoon's, on torques).

        All three run :class:`adversarial.pid.PID` on the gap (exact rate ``v_l - v_f``) for an
        acceleration command, mapped onto torques (:class:`AccelerationToTorque`,
        :class:`EnergyAwarePID`). Gains: docs/platoon-energy.md, "Baselines" (a grid search on
        certified-viable train states).
        """
        return {
            "pid_energy": EnergyAwarePID(self, kp=2.0, ki=0.05, kd=12.0, brake_on=7.0, brake_full=6.0),
            "pid": AccelerationToTorque(self, kp=4.0, ki=0.05, kd=12.0),
            "cth": AccelerationToTorque(self, setpoint=5.0, setpoint_gain={"v_f": 0.1}, kp=2.0, kd=12.0),
        }

    def scripted_environments(self) -> dict[str, Environment]:
        """Leaders that ignore the follower, one per profile of :func:`leader_profiles`."""
        return {name: profiles.Scripted(self, "attacker", torques)
                for name, torques in leader_profiles(self.car).items()}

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

    def certified_requirements(self, spec: Any) -> tuple[str, ...] | None:
        """The certificate is about the gap band only: ``("distance",)`` where the spec has that
        requirement (all of them otherwise).

        The energy budget cannot be: behind a leader at full motor torque every follower that
        keeps the gap spends more than ``e_max``, so "lost on energy" holds almost everywhere
        and would make every lost state "falsified" and every score 0 (docs/platoon-energy.md).

        Example:
            >>> from pathlib import Path
            >>> from stl import parse_spec
            >>> spec = parse_spec(Path("specs/platoon-energy.stl").read_text())
            >>> spec.names, PlatoonEnergy().certified_requirements(spec)
            (('distance', 'energy'), ('distance',))
        """
        return ("distance",) if "distance" in spec.names else None

    def certificate_controller(self, initial: torch.Tensor, steps: int) -> TorqueLagFollower:
        """The follower strategy behind the VIABLE certificates for the batch ``initial [N, 8]``."""
        _, (pedal, prefix) = self._certify(initial, steps)
        return TorqueLagFollower(self.car, self.dt, pedal, prefix)

    def _certify(self, initial: torch.Tensor, steps: int) -> tuple[np.ndarray, tuple]:
        s = initial.detach().to("cpu", torch.float64).numpy().reshape(-1, len(self.state_names))
        car, dt = self.car, self.dt
        codes = np.full(s.shape[0], Verdict.UNDETERMINED, dtype=np.int64)
        gap0 = s[:, 0] - s[:, 2]
        x_ft, v_ft = run_open_loop(s[:, 0], s[:, 1], np.ones(steps), car, dt)
        x_fb, v_fb = run_open_loop(s[:, 0], s[:, 1], -np.ones(steps), car, dt)
        pedal, prefix = (np.asarray(c) for c in zip(*_PREFIX))
        offset = np.zeros(len(_PREFIX))  # lag matching without offset: the lemma needs it here
        viable, choice = lag_certificate(s, (x_ft, v_ft), (x_fb, v_fb), (pedal, prefix, offset), car,
                                         dt, (GAP_MIN, GAP_MAX), _CERT_TOL)
        codes[viable] = Verdict.VIABLE
        # LOST: monotone tests (no follower is ahead of the full-throttle one, nor behind the
        # full-braking one, at any sample).
        x_f_ft, _ = run_open_loop(s[:, 2], s[:, 3], np.ones(steps), car, dt)
        x_f_fb, _ = run_open_loop(s[:, 2], s[:, 3], -np.ones(steps), car, dt)
        lost = (gap0 < GAP_MIN - _CERT_TOL) | (gap0 > GAP_MAX + _CERT_TOL)
        lost |= ((x_ft - x_f_ft) > GAP_MAX + _CERT_TOL).any(axis=1)
        lost |= ((x_fb - x_f_fb) < GAP_MIN - _CERT_TOL).any(axis=1)
        codes[lost & ~viable] = Verdict.LOST
        return codes, (pedal[choice], prefix[choice])

    # --- presentation ---------------------------------------------------------------------

    def plot_trajectory(self, figure: Figure, time: Any, runs: Mapping[str, Mapping[str, Any]],
                        spec: Any = None) -> None:
        """The paper's Fig. 3 layout: gap (the spec's band shaded), speeds, the follower's torques
        and electric power (:func:`adversarial.plotting.plot_runs`)."""
        panels = [Panel(("d",), "distance d", "m"),
                  Panel(("v_f", "v_l"), "speed", "m/s", legend=("follower", "leader")),
                  Panel(("T_m",), "motor torque", "Nm", (-180.0, 180.0)),
                  Panel(("T_b",), "brake torque", "Nm"),
                  Panel(("p",), "electric power", "W")]
        thresholds = [t for t in spec_thresholds(spec) if t.signal == "d"] if spec is not None else ()
        plot_runs(figure, time, runs, panels, self, thresholds=thresholds)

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


class _AccelerationView:
    """The follower as a PID sees it: one acceleration output in the car's envelope [m/s^2]."""

    def __init__(self, system: PlatoonEnergy) -> None:
        car = system.car
        self.name, self.dt, self.defender_obs = system.name, system.dt, system.defender_obs
        self.space = ActionSpace(("a",), (float(car.full_brake(0.0)),), (float(car.top_acceleration(0.0)),),
                                 ("m/s^2",))

    def action_space(self, player: str) -> ActionSpace:
        return self.space

    def action_bounds(self, state: torch.Tensor, player: str) -> tuple[torch.Tensor, torch.Tensor]:
        return self.space.bounds(state)


class AccelerationToTorque(Controller):
    """A gap PID (or constant-time-headway PD) of the two-car platoon, mapped onto torques.

    :class:`adversarial.pid.PID` on ``d`` (set point ``setpoint + setpoint_gain . obs``, rate
    ``v_l - v_f``) commands an acceleration ``a``; the target speed ``v_f + a dt`` is realised by
    :meth:`ElectricCar.torques_for_speed`: regeneration first, the friction brake only for what
    the motor cannot absorb, rolling and air resistance compensated exactly (so no friction
    feed-forward is needed).

    Args:
        system: the plugin (dt, observations, the car).
        setpoint, setpoint_gain, kp, ki, kd, i_max: as :class:`adversarial.pid.PID`.

    Example:
        >>> c = AccelerationToTorque(PlatoonEnergy(), kp=1.0, ki=0.0, kd=1.0)
        >>> s = torch.tensor([[8.0, 20.0, 0.0, 20.0, 0, 0, 0, 0]], dtype=torch.float64)
        >>> [round(x, 3) for x in c.act(s, PlatoonEnergy().observe_defender(s), 0, c.reset(s))[0][0].tolist()]
        [55.74, 0.0]
    """

    def __init__(self, system: PlatoonEnergy, *, setpoint: float = 6.0,
                 setpoint_gain: Mapping[str, float] | None = None, kp: float, ki: float = 0.0,
                 kd: float = 0.0, i_max: float = 50.0) -> None:
        self.car, self.dt = system.car, system.dt
        self.pid = PID(_AccelerationView(system), measure="d", rate={"v_l": 1.0, "v_f": -1.0},
                       setpoint=setpoint, setpoint_gain=setpoint_gain, kp=kp, ki=ki, kd=kd, i_max=i_max)

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        return self.pid.reset(state, generator)

    def _torques(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any):
        accel, memory = self.pid.act(state, obs, step, memory)
        v_f = state[..., 3]
        torque, brake = self.car.torques_for_speed(v_f, v_f + accel[..., 0] * self.dt, self.dt)
        return torque, brake, memory

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any):
        torque, brake, memory = self._torques(state, obs, step, memory)
        return torch.stack((torque, brake), -1), memory


class EnergyAwarePID(AccelerationToTorque):
    """The reference's energy-aware PID: the motor tracks the gap, the brake only saves it.

    The gap PID's acceleration (as :class:`AccelerationToTorque`) is realised by the motor as
    far as it can (torque and regeneration within ``T_max``). The friction brake supplies the
    rest only when the gap error is large and closing, ramped in: ``T_b = ramp(d) * deficit``
    while ``v_l < v_f``, ``ramp(d) = clip((brake_on - d) / (brake_on - brake_full), 0, 1)``,
    ``deficit`` the brake torque :meth:`ElectricCar.torques_for_speed` would apply.

    Example:
        >>> c = EnergyAwarePID(PlatoonEnergy(), kp=1.0, kd=2.0, brake_on=3.5, brake_full=2.5)
        >>> s = torch.tensor([[3.0, 18.0, 0.0, 20.0, 0, 0, 0, 0]], dtype=torch.float64)
        >>> [round(x, 3) for x in c.act(s, PlatoonEnergy().observe_defender(s), 0, c.reset(s))[0][0].tolist()]
        [-149.786, 52.374]
    """

    def __init__(self, system: PlatoonEnergy, *, kp: float, ki: float = 0.0, kd: float = 0.0,
                 brake_on: float, brake_full: float, setpoint: float = 6.0, i_max: float = 50.0) -> None:
        if not brake_on > brake_full:
            raise ValueError(f"EnergyAwarePID: brake_on ({brake_on}) must exceed brake_full ({brake_full})")
        super().__init__(system, setpoint=setpoint, kp=kp, ki=ki, kd=kd, i_max=i_max)
        self.brake_on, self.brake_full = brake_on, brake_full

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any):
        torque, deficit, memory = self._torques(state, obs, step, memory)
        v_l, v_f, d = obs.unbind(-1)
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


def leader_profiles(car: ElectricCar) -> dict[str, dict[str, profiles.Profile]]:
    """The scripted leaders' torques (:mod:`adversarial.profiles`), by name: ``{"T_m": .., "T_b": ..}``.

    Levels ``"high"``/``"low"`` follow the speed-dependent box (full motor torque is
    ``T_max(omega)``); numbers are torques [Nm]. ``cruise`` is the motor torque that holds
    18.5 m/s (the middle of the initial speeds) against rolling and air resistance, and an
    acceleration ``a`` [m/s^2] is the torque ``a m R_e / r_g`` on top of it.

    ================= ==========================================================================
    profile           leader torques
    ================= ==========================================================================
    ``constant``      ``cruise`` (keeps about 18.5 m/s), no brake
    ``pulse``         period 4 s: cruise 1 s, +3 m/s^2 for 1 s, -5 m/s^2 (regeneration) for 1 s,
                      cruise 1 s (the platoon's pulse)
    ``random``        ``cruise`` plus 3 sinusoids, amplitudes 1-3 m/s^2, 0.05-0.5 Hz, random
                      phase (drawn per rollout), motor only
    ``full_throttle`` ``T_max(omega)``, no brake
    ``full_brake``    ``-T_max(omega)`` and 2000 Nm of brake
    ``bang_bang``     full throttle 1 s, full brake 1 s, repeating
    ``stop_and_go``   urban cycle, period 12 s: -3.5 m/s^2 by regeneration for 6 s (stops from
                      up to 21 m/s, then stands), +2.5 m/s^2 for 4 s, cruise 2 s
    ================= ==========================================================================

    Example:
        >>> p = leader_profiles(ElectricCar())["pulse"]["T_m"]
        >>> [round(x, 2) for x in p.sequence(80, 0.05, -180.0, 180.0)[[0, 30, 50, 70]].tolist()]
        [6.89, 78.89, -113.11, 6.89]
    """
    per_accel = car.mass * car.wheel / car.gear  # Nm per m/s^2
    cruise = float(car.resistance(18.5)) * per_accel
    none = profiles.constant(0.0)
    return {
        "constant": {"T_m": profiles.constant(cruise), "T_b": none},
        "pulse": {"T_m": profiles.schedule([(1.0, cruise), (1.0, cruise + 3 * per_accel),
                                   (1.0, cruise - 5 * per_accel), (1.0, cruise)]), "T_b": none},
        "random": {"T_m": profiles.smooth_random(3, amplitude=(per_accel, 3 * per_accel), frequency=(0.05, 0.5),
                                        offset=cruise), "T_b": none},
        "full_throttle": {"T_m": profiles.full_high(), "T_b": none},
        "full_brake": {"T_m": profiles.full_low(), "T_b": profiles.full_high()},
        "bang_bang": {"T_m": profiles.bang_bang(1.0), "T_b": profiles.bang_bang(1.0, first="low")},
        "stop_and_go": {"T_m": profiles.schedule([(6.0, cruise - 3.5 * per_accel), (4.0, cruise + 2.5 * per_accel),
                                         (2.0, cruise)]), "T_b": none},
    }


#: Names of the scripted leaders, in report order.
LEADERS = tuple(leader_profiles(ElectricCar()))
