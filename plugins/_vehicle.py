"""Longitudinal car physics shared by the platoon plugins: one car is a rate-limited integrator.

A car has position ``x`` [m] and speed ``v`` [m/s]. Its commanded acceleration ``a`` is clamped to
``[a_min, a_max]``; rolling friction ``nu * g`` opposes the motion; the speed is clamped to
``[0, v_max]``. One step of length ``dt``::

    v' = clamp(v + (clamp(a, a_min, a_max) - nu * g) * dt, 0, v_max)
    x' = x + dt * (v + v') / 2

Because the speed never goes negative, "friction opposes the motion" is exactly "subtract
``nu g`` then clamp at 0": a stopped car stays stopped unless it pushes harder than ``nu g``.
The position update is the trapezoid rule, exact for a constant acceleration whenever no speed
bound is reached inside the step (when one is, it averages the two end speeds).

Two facts of this discrete model carry the certification of the platoon plugins:

* the speeds reachable in one step form the interval ``[lo(v), hi(v)]`` with
  ``lo(v) = max(0, v - beta)``, ``hi(v) = min(v_max, v + alpha)``, ``alpha = (a_max - nu g) dt``,
  ``beta = (nu g - a_min) dt`` (every value in between is reached by some ``a``);
* ``x'`` is a function of ``(x, v, v')``, increasing in each: choosing the next speed is the same
  as choosing the action, and a car that is faster at every sample is further ahead at every sample.

The clamps are hard in the forward pass (so simulation and certification agree exactly) and
"leaky" in the backward pass: outside the box the gradient is multiplied by ``leak`` instead of
being cut to zero (``leak = 1``: straight-through; ``leak = 0``: the hard clamp's gradient). A
hard clamp would give a stopped car, or one at top speed, no gradient at all with respect to
its own action, so a defender stuck at standstill could never learn to pull away.

Example:
    >>> import torch
    >>> car = CarModel()
    >>> x, v = car.advance(torch.tensor([0.0]), torch.tensor([10.0]), torch.tensor([0.0981]), 0.05)
    >>> round(float(v), 6), round(float(x), 6)
    (10.0, 0.5)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ._powertrain import Powertrain

__all__ = [
    "CarModel", "ElectricCar", "clamp_leak_field", "follower_can_keep_gap", "lag_certificate",
    "lag_follower_gap_range", "leaky_clamp", "run_accelerations", "run_open_loop",
]


def leaky_clamp(x: torch.Tensor, low: float | torch.Tensor, high: float | torch.Tensor,
                leak: float = 1.0) -> torch.Tensor:
    """``clamp(x, low, high)`` in value; gradient 1 inside, ``leak`` outside the bounds.

    Args:
        x: any tensor.
        low, high: the bounds (``low <= high``), numbers or tensors broadcastable to ``x``
            (state-dependent bounds: their gradient is not propagated through the clamp).
        leak: gradient factor where ``x`` is clamped (1: straight-through, 0: hard clamp).

    Returns:
        a tensor of ``x``'s shape, dtype and device.

    Example:
        >>> x = torch.tensor([-1.0, 0.5, 2.0], requires_grad=True)
        >>> y = leaky_clamp(x, 0.0, 1.0, leak=0.5)
        >>> y.sum().backward()
        >>> y.tolist(), x.grad.tolist()
        ([0.0, 0.5, 1.0], [0.5, 1.0, 0.5])
    """
    # The gradient is built here, never taken from torch's clamp: what clamp passes back at
    # exactly x == low or x == high changed between torch versions (2.13 -> 2.14).
    hard = x.detach().clamp(low, high)
    if leak == 1.0:  # straight-through: the same value and gradient, a shorter autograd graph
        return x + (hard - x.detach())
    inside = (x >= low) & (x <= high)
    # Inside (bounds included): x itself. Outside: the clamped value, with gradient leak * dx.
    return torch.where(inside, x, hard + leak * (x - x.detach()))


def clamp_leak_field() -> Any:
    """The ``clamp_leak`` field of a car plugin's ``Params`` (default 1), the ``leak`` of
    :func:`leaky_clamp`.

    Example:
        >>> from dataclasses import make_dataclass
        >>> make_dataclass("P", [("clamp_leak", float, clamp_leak_field())])().clamp_leak
        1.0
    """
    return field(default=1.0, metadata={
        "doc": "gradient factor of the clamps outside their bounds (1: straight-through, 0: hard; "
               "see stl_adversarial_plugins._vehicle.leaky_clamp)"})


@dataclass(frozen=True)
class CarModel:
    """Limits and friction of one car (the paper's platoon: ``[-5, 5]`` m/s^2, ``[0, 37]`` m/s).

    Attributes:
        a_min, a_max: bounds of the commanded acceleration [m/s^2].
        v_max: top speed [m/s] (the bottom speed is 0: cars do not reverse).
        nu: rolling-friction coefficient (dimensionless), ``g``: gravity [m/s^2].
        leak: gradient factor of the clamps outside their bounds (see :func:`leaky_clamp`).
    """

    a_min: float = -5.0
    a_max: float = 5.0
    v_max: float = 37.0
    nu: float = 0.01
    g: float = 9.81
    leak: float = 1.0

    @property
    def friction(self) -> float:
        """The friction deceleration ``nu * g`` [m/s^2]."""
        return self.nu * self.g

    def rate_limits(self, dt: float) -> tuple[float, float]:
        """``(alpha, beta)``: the most a speed can rise / fall in one step of ``dt`` [m/s]."""
        return (self.a_max - self.friction) * dt, (self.friction - self.a_min) * dt

    def advance(
        self, x: torch.Tensor, v: torch.Tensor, a: torch.Tensor, dt: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One step: ``(x', v')`` from positions ``x``, speeds ``v`` and accelerations ``a``.

        Args:
            x, v, a: tensors of one shape ``[...]`` (``a`` is clamped into ``[a_min, a_max]``).
            dt: step length [s].

        Returns:
            ``(x', v')`` of the same shape; differentiable in all three inputs.
        """
        a = leaky_clamp(a, self.a_min, self.a_max, self.leak)
        v_next = leaky_clamp(v + (a - self.friction) * dt, 0.0, self.v_max, self.leak)
        return x + dt * (v + v_next) / 2, v_next

    def next_speed_bounds(self, v: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(lo(v), hi(v))``: the interval of speeds reachable in one step from ``v`` (NumPy)."""
        alpha, beta = self.rate_limits(dt)
        return np.maximum(0.0, v - beta), np.minimum(self.v_max, v + alpha)

    def open_loop_speed(self, v: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """The next speed under the acceleration command ``u`` (NumPy, broadcast)."""
        a = np.clip(u, self.a_min, self.a_max)
        return np.clip(v + (a - self.friction) * dt, 0.0, self.v_max)

    def action_for_speed(self, v: torch.Tensor, target: torch.Tensor, dt: float) -> torch.Tensor:
        """The acceleration that brings speed ``v`` as close to ``target`` as one step allows.

        Inverting the step: ``a = (target - v) / dt + nu g``, clamped into the action box; for a
        target in ``[lo(v), hi(v)]`` the next speed is ``target`` (up to round-off).
        """
        a = (target - v) / dt + self.friction
        return a.clamp(self.a_min, self.a_max)


@dataclass(frozen=True)
class ElectricCar:
    """A car driven by motor torque ``T_m`` and friction-brake torque ``T_b`` (the energy platoon).

    Per step of ``dt``, with ``omega = r_g v / R_e`` the motor speed [rad/s] at the step's start::

        T_m <- clamp(T_m, -T_max(omega), T_max(omega))          Nm  (motor and regeneration)
        T_b <- clamp(T_b, 0, T_b_max)                           Nm  (friction brake)
        a   =  (T_m r_g - T_b) / (R_e m) - C_r g - k v^2        m/s^2, k = rho C_a S / (2 m)
        v'  =  clamp(v + a dt, 0, v_max)
        x'  =  x + dt (v + v') / 2

    The paper's ``m x'' = T_w / R_e - C_r m g - rho C_a S x'^2 / 2`` with ``T_w = T_m r_g - T_b``:
    the brake torque opposes the motion (the reference writes ``+ T_b`` with the brake's sign
    folded in). The rolling term is a force, not multiplied by the speed (the public code's
    bug). Speeds never go negative: a brake (or a regenerating motor) that would reverse the car
    within a step stops it instead, so a brake cannot push a stopped car backwards, and a
    stopped car stays stopped unless its motor beats rolling resistance. ``v_max`` is the motor's
    top speed, ``omega_max R_e / r_g`` (34.2 m/s for the paper's tables); a car commanded past it
    is held there, and the motor torque it reports (and is charged for) is the torque that holds
    it, not the command.

    The same two facts as :class:`CarModel` hold, with speed-dependent limits:

    * the speeds reachable in one step from ``v`` are exactly ``[lo(v), hi(v)]``, ``lo`` from
      full regeneration plus full brake, ``hi`` from full motor torque (the step is continuous
      and monotone in the torques), and ``x'`` depends on the torques only through ``v'``;
    * ``lo`` and ``hi`` are nondecreasing in ``v`` when ``dt (c L + 2 k v_max) < 1``, ``L`` the
      torque limit's steepest slope and ``c = r_g^2 / (R_e^2 m)`` (0.018 for the paper's car at
      ``dt = 0.05``): see :meth:`monotone`.

    Example:
        >>> car = ElectricCar()
        >>> [round(float(x), 4) for x in (car.v_max, car.top_acceleration(20.0), car.full_brake(20.0))]
        [34.2, 5.9186, -14.8969]
    """

    mass: float = 800.0
    rho: float = 1.22
    drag: float = 0.4
    area: float = 2.0
    rolling: float = 8e-3
    g: float = 9.81
    gear: float = 10.0
    wheel: float = 0.3
    brake_max: float = 2000.0
    leak: float = 1.0
    powertrain: Powertrain = field(default_factory=Powertrain.default)

    @property
    def v_max(self) -> float:
        """Top speed [m/s]: the motor's top speed ``omega_max`` at the wheel."""
        return self.powertrain.omega_max * self.wheel / self.gear

    @property
    def k(self) -> float:
        """Aerodynamic deceleration per speed squared ``rho C_a S / (2 m)`` [1/m]."""
        return 0.5 * self.rho * self.drag * self.area / self.mass

    def omega(self, v):
        """Motor speed [rad/s] at car speed ``v`` [m/s] (tensor or array)."""
        return self.gear * v / self.wheel

    def resistance(self, v):
        """Rolling plus aerodynamic deceleration ``C_r g + k v^2`` [m/s^2] (tensor or array)."""
        return self.rolling * self.g + self.k * v * v

    def monotone(self, dt: float) -> bool:
        """Whether ``lo`` and ``hi`` are nondecreasing for this ``dt`` (the certification needs it)."""
        c = self.gear**2 / (self.wheel**2 * self.mass)
        return dt * (c * self.powertrain.max_limit_slope() + 2 * self.k * self.v_max) < 1.0

    # --- torch ----------------------------------------------------------------------------

    def torque_bound(self, v: torch.Tensor) -> torch.Tensor:
        """``T_max(omega(v))`` [Nm]: the motor torque box is ``[-T_max, T_max]``; ``v``'s shape."""
        return self.powertrain.torque_limit(self.omega(v))

    def advance(self, x: torch.Tensor, v: torch.Tensor, torque: torch.Tensor, brake: torch.Tensor,
                dt: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """One step: ``(x', v', T_m, T_b)``, the torques as applied (clamped into their boxes, the
        motor's reduced to what holds ``v_max`` at top speed).

        Args:
            x, v, torque, brake: tensors of one shape ``[...]`` (m, m/s, Nm, Nm).
            dt: step length [s].

        Example:
            >>> car = ElectricCar()
            >>> one = torch.ones(1, dtype=torch.float64)
            >>> x, v, tm, tb = car.advance(0 * one, 20 * one, 500 * one, -1 * one, 0.05)
            >>> round(tm.item(), 4), tb.item(), round(v.item(), 6)  # clamped to T_max(667 rad/s)
            (149.7856, 0.0, 20.295929)
        """
        bound = self.torque_bound(v.detach())
        torque = leaky_clamp(torque, -bound, bound, self.leak)
        brake = leaky_clamp(brake, 0.0, self.brake_max, self.leak)
        a = (torque * self.gear - brake) / (self.wheel * self.mass) - self.resistance(v)
        v_raw = v + a * dt
        v_next = leaky_clamp(v_raw, 0.0, self.v_max, self.leak)
        # At the motor's top speed the motor delivers only the torque that holds it there: the
        # applied torque (and so the energy drawn) is what reaches exactly v_max.
        over = v_raw - self.v_max
        torque = torch.where(over > 0, torque - over * self.wheel * self.mass / (self.gear * dt), torque)
        return x + dt * (v + v_next) / 2, v_next, torque, brake

    def energy(self, dx: torch.Tensor, torque: torch.Tensor, brake: torch.Tensor, dt: float
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Energies of one step [J]: ``(electric, motor work, brake work)``.

        ``dx`` is the distance covered in the step and ``torque``, ``brake`` the applied torques.
        The wheel forces act over ``dx``, so the motor's mechanical work is ``T_m r_g dx / R_e``
        (negative when regenerating) and the brake dissipates ``T_b dx / R_e >= 0``; with the
        trapezoidal position update these works and the resistances add up to the change of
        kinetic energy exactly (while no speed bound is reached). The electric energy is the
        paper's power ``T_m omega eta^(-sign T_m)`` at the step's mean motor speed
        ``omega = r_g dx / (R_e dt)``, times ``dt``.
        """
        work = torque * self.gear * dx / self.wheel
        omega = self.gear * dx / (self.wheel * dt)
        electric = self.powertrain.power(omega, torque) * dt
        return electric, work, brake * dx / self.wheel

    def torques_for_speed(self, v: torch.Tensor, target: torch.Tensor, dt: float
                          ) -> tuple[torch.Tensor, torch.Tensor]:
        """The torques ``(T_m, T_b)`` that bring speed ``v`` as close to ``target`` as one step allows.

        Regeneration first, the friction brake only for what the motor cannot absorb: the wheel
        torque needed is ``W = R_e m ((target - v) / dt + C_r g + k v^2)``; ``T_m = clamp(W / r_g,
        -T_max, T_max)`` and ``T_b = clamp(T_m r_g - W, 0, T_b_max)``. For a target in
        ``[lo(v), hi(v)]`` the next speed is ``target`` (up to round-off).
        """
        wheel_torque = self.wheel * self.mass * ((target - v) / dt + self.resistance(v))
        bound = self.torque_bound(v)
        torque = torch.minimum(torch.maximum(wheel_torque / self.gear, -bound), bound)
        brake = (torque * self.gear - wheel_torque).clamp(0.0, self.brake_max)
        return torque, brake

    def speed_bounds(self, v: torch.Tensor, dt: float) -> tuple[torch.Tensor, torch.Tensor]:
        """``(lo(v), hi(v))`` in torch (the same arithmetic as :meth:`next_speed_bounds`)."""
        bound = self.torque_bound(v)
        up = bound * self.gear / (self.wheel * self.mass)
        down = (bound * self.gear + self.brake_max) / (self.wheel * self.mass)
        drag = self.resistance(v)
        return ((v - (down + drag) * dt).clamp(0.0, self.v_max),
                (v + (up - drag) * dt).clamp(0.0, self.v_max))

    # --- NumPy (certification) ------------------------------------------------------------

    def top_acceleration(self, v):
        """Net acceleration at full motor torque [m/s^2] at speed ``v`` (before the speed clamp)."""
        bound = self.powertrain.torque_limit_np(self.omega(v))
        return bound * self.gear / (self.wheel * self.mass) - self.resistance(v)

    def full_brake(self, v):
        """Net acceleration at full regeneration and full brake [m/s^2] (before the speed clamp)."""
        bound = self.powertrain.torque_limit_np(self.omega(v))
        return -(bound * self.gear + self.brake_max) / (self.wheel * self.mass) - self.resistance(v)

    def next_speed_bounds(self, v: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(lo(v), hi(v))``: the interval of speeds reachable in one step from ``v`` (NumPy)."""
        return (np.clip(v + self.full_brake(v) * dt, 0.0, self.v_max),
                np.clip(v + self.top_acceleration(v) * dt, 0.0, self.v_max))

    def open_loop_speed(self, v: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """The next speed under the pedal ``u`` in ``[-1, 1]`` (NumPy, broadcast).

        ``u >= 0``: motor torque ``u T_max``, no brake; ``u < 0``: regeneration ``u T_max`` and
        brake ``-u T_b_max``. Pedal 1 is full throttle (``hi``), -1 full braking (``lo``), 0 coasting.
        """
        u = np.clip(u, -1.0, 1.0)
        bound = self.powertrain.torque_limit_np(self.omega(v))
        wheel = u * bound * self.gear + np.minimum(u, 0.0) * self.brake_max
        return np.clip(v + (wheel / (self.wheel * self.mass) - self.resistance(v)) * dt,
                       0.0, self.v_max)


# --- reachability of a follower behind a leader (NumPy, float64) ------------------------------
#
# The certification of the platoon plugins works on the exact discrete model above, in float64,
# with the next speed as each car's decision variable (see the module docstring).


def run_accelerations(
    x0: np.ndarray, v0: np.ndarray, accel: np.ndarray, car: CarModel, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and speeds ``[N, K + 1]`` of cars driven open loop by ``accel [N, K]`` (or ``[K]``).

    The same arithmetic as :meth:`CarModel.advance` (without gradients), in NumPy.

    Example:
        >>> x, v = run_accelerations(np.zeros(1), np.full(1, 10.0), np.full(2, 5.0), CarModel(), 0.1)
        >>> np.round(v, 4).tolist()
        [[10.0, 10.4902, 10.9804]]
    """
    return run_open_loop(x0, v0, accel, car, dt)


def run_open_loop(
    x0: np.ndarray, v0: np.ndarray, commands: np.ndarray, car: CarModel | ElectricCar, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and speeds ``[N, K + 1]`` of cars driven open loop by ``commands [N, K]`` (or ``[K]``).

    A command is whatever ``car.open_loop_speed`` takes: an acceleration for :class:`CarModel`,
    a pedal in ``[-1, 1]`` for :class:`ElectricCar` (1: full motor torque at every speed).

    Example:
        >>> x, v = run_open_loop(np.zeros(1), np.full(1, 20.0), np.ones(2), ElectricCar(), 0.05)
        >>> np.round(v, 4).tolist()
        [[20.0, 20.2959, 20.5889]]
    """
    x0, v0 = np.asarray(x0, dtype=np.float64), np.asarray(v0, dtype=np.float64)
    commands = np.asarray(commands, dtype=np.float64)
    commands = np.broadcast_to(commands, (x0.shape[0], np.shape(commands)[-1]))
    xs, vs = [x0], [v0]
    x, v = x0, v0
    for k in range(commands.shape[1]):
        v_next = car.open_loop_speed(v, commands[:, k], dt)
        x, v = x + dt * (v + v_next) / 2, v_next
        xs.append(x)
        vs.append(v)
    return np.stack(xs, axis=1), np.stack(vs, axis=1)


def lag_follower_gap_range(
    x_l: np.ndarray,
    v_l: np.ndarray,
    x_f0: np.ndarray,
    v_f0: np.ndarray,
    prefix_accel: np.ndarray,
    prefix_steps: np.ndarray,
    offset: np.ndarray,
    car: CarModel | ElectricCar,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest gap ``[N, M]`` of the lag-matching follower behind a given leader.

    The follower drives open loop at ``prefix_accel[m]`` for ``prefix_steps[m]`` steps (a
    command of ``car.open_loop_speed``: an acceleration, or an :class:`ElectricCar` pedal), then
    matches the leader's current speed plus ``offset[m]`` as closely as one step allows:
    ``v_f[k+1] = clip(clip(v_l[k] + offset, 0, v_max), lo(v_f[k]), hi(v_f[k]))``. Each of the
    ``M`` strategies is run against each of the ``N`` leader trajectories ``x_l, v_l [N, K + 1]``;
    the gap is taken over samples ``0..K``.

    Returns:
        ``(gap_min, gap_max)``, each ``[N, M]``.
    """
    u = np.asarray(prefix_accel, dtype=np.float64)[None, :]
    n = np.asarray(prefix_steps)[None, :]
    theta = np.asarray(offset, dtype=np.float64)[None, :]
    x_f = np.repeat(np.asarray(x_f0, dtype=np.float64)[:, None], u.shape[1], axis=1)
    v_f = np.repeat(np.asarray(v_f0, dtype=np.float64)[:, None], u.shape[1], axis=1)
    gap = x_l[:, :1] - x_f
    lo_gap, hi_gap = gap.copy(), gap.copy()
    for k in range(x_l.shape[1] - 1):
        open_loop = car.open_loop_speed(v_f, u, dt)
        target = np.clip(v_l[:, k : k + 1] + theta, 0.0, car.v_max)
        matching = np.clip(target, *car.next_speed_bounds(v_f, dt))
        v_next = np.where(k < n, open_loop, matching)
        x_f, v_f = x_f + dt * (v_f + v_next) / 2, v_next
        gap = x_l[:, k + 1 : k + 2] - x_f
        np.minimum(lo_gap, gap, out=lo_gap)
        np.maximum(hi_gap, gap, out=hi_gap)
    return lo_gap, hi_gap


def lag_certificate(
    state: np.ndarray,
    full_throttle: tuple[np.ndarray, np.ndarray],
    full_brake: tuple[np.ndarray, np.ndarray],
    strategies: tuple[np.ndarray, np.ndarray, np.ndarray],
    car: CarModel | ElectricCar,
    dt: float,
    band: tuple[float, float],
    tol: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The two-car platoons' VIABLE test: some lag-matching strategy keeps the gap in ``band``.

    Whatever the leader does, the follower's gap lies between its gap behind the full-braking
    leader and its gap behind the full-throttle one (the monotonicity lemma of docs/platoon.md),
    so a strategy whose smallest gap behind the first exceeds ``band[0] + tol`` and whose largest
    gap behind the second stays below ``band[1] - tol`` keeps the gap for every leader.

    Args:
        state: initial states ``[N, >= 4]`` starting ``(x_l, v_l, x_f, v_f)``.
        full_throttle, full_brake: the leader's ``(x, v)``, each ``[N, K + 1]``, under each.
        strategies: ``(command, prefix_steps, offset)``, each ``[M]`` (see
            :func:`lag_follower_gap_range`).
        car, dt: the follower's car and the step.
        band: the gap's bounds ``(low, high)``.
        tol: the certificate's slack (absorbs round-off).

    Returns:
        ``(viable [N], choice [N])``: whether some strategy is safe, and the first safe one
        (0 where none is).
    """
    gap0 = state[:, 0] - state[:, 2]
    ok_now = (gap0 > band[0]) & (gap0 < band[1])
    lo, _ = lag_follower_gap_range(*full_brake, state[:, 2], state[:, 3], *strategies, car, dt)
    _, hi = lag_follower_gap_range(*full_throttle, state[:, 2], state[:, 3], *strategies, car, dt)
    safe = (lo > band[0] + tol) & (hi < band[1] - tol) & ok_now[:, None]
    viable = safe.any(axis=1)
    return viable, np.where(viable, safe.argmax(axis=1), 0)


def follower_can_keep_gap(
    x_l: np.ndarray, x_f0: float, v_f0: float, car: CarModel, dt: float,
    gap_min: float, gap_max: float, tol: float = 0.0,
) -> bool:
    """Whether some follower keeps ``gap_min - tol <= x_l[k] - x_f[k] <= gap_max + tol`` at every sample.

    Exact for the discrete model (up to float round-off, which ``tol`` absorbs): the set of
    follower states ``(x_f, v_f)`` consistent with the constraints so far is a convex polygon,
    propagated step by step. One step maps a state ``(x, v)`` onto the segment
    ``{(x + dt (v + w) / 2, w) : lo(v) <= w <= hi(v)}``; ``lo`` is convex and ``hi`` concave and
    piecewise linear in ``v``, so the image of a convex polygon is the convex hull of the images
    of its vertices and of its crossings of the kinks ``v = beta`` and ``v = v_max - alpha``.
    The polygon is then clipped to the strip allowed at the next sample.

    Args:
        x_l: the leader's positions ``[K + 1]`` (a fixed leader behaviour).
        x_f0, v_f0: the follower's initial position and speed.
        car: the follower's limits; dt: step length [s].
        gap_min, gap_max: the allowed gap; tol: slack added on both sides (>= 0).

    Returns:
        ``False`` iff every follower leaves the (slackened) band at some sample ``0..K``.
    """
    alpha, beta = car.rate_limits(dt)
    kinks = (beta, car.v_max - alpha)
    lo_x, hi_x = x_l[0] - gap_max - tol, x_l[0] - gap_min + tol
    if not lo_x <= x_f0 <= hi_x:
        return False
    poly = [(float(x_f0), float(v_f0))]
    for k in range(1, len(x_l)):
        image = []
        for x, v in _with_crossings(poly, kinks):
            lo, hi = max(0.0, v - beta), min(car.v_max, v + alpha)
            image.append((x + dt * (v + lo) / 2, lo))
            image.append((x + dt * (v + hi) / 2, hi))
        poly = _convex_hull(image)
        poly = _clip_x(poly, float(x_l[k]) - gap_max - tol, float(x_l[k]) - gap_min + tol)
        if not poly:
            return False
    return True


def _with_crossings(poly: list[tuple[float, float]], levels: tuple[float, ...]) -> list:
    """The vertices of ``poly`` plus the points where its edges cross ``v = level``."""
    points = list(poly)
    m = len(poly)
    if m < 2:
        return points
    for i in range(m):
        (x0, v0), (x1, v1) = poly[i], poly[(i + 1) % m]
        for c in levels:
            if (v0 - c) * (v1 - c) < 0:
                s = (c - v0) / (v1 - v0)
                points.append((x0 + s * (x1 - x0), c))
    return points


def _convex_hull(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Andrew's monotone chain, counter-clockwise; collinear points dropped."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts

    def turn(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and turn(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and turn(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _clip_x(poly: list[tuple[float, float]], lo: float, hi: float) -> list[tuple[float, float]]:
    """``poly`` intersected with the strip ``lo <= x <= hi`` (Sutherland-Hodgman, twice)."""
    for sign, bound in ((1.0, lo), (-1.0, hi)):
        out = []
        m = len(poly)
        for i in range(m):
            p, q = poly[i], poly[(i + 1) % m]
            fp, fq = sign * (p[0] - bound), sign * (q[0] - bound)
            if fp >= 0:
                out.append(p)
            if fp * fq < 0:
                s = fp / (fp - fq)
                out.append((p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1])))
        poly = out
        if not poly:
            return []
    return poly
