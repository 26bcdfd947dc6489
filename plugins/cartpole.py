"""Cart-pole with adversarial friction and a moving target (paper, Sec. 4.1 and Appendix B).

The defender pushes the cart with a bounded force and must keep the pole up (``|theta| < 0.2``
rad) and the cart near a target (``|x - target| < 2`` m); the attacker sets the cart-track
friction coefficient ``mu`` and the target's velocity, two separate outputs. The target
integrates its own velocity (``target += v_target dt``) from an initial offset of the cart.
Full documentation (model, baselines and their tuning, the target-speed study, the proofs of the
certificates): ``docs/cartpole.md``.

State ``[B, 8]`` (the last three are the actions applied over the step that ended at this sample,
0 at ``s_0``, so that they can be STL signals):

============= ====== ============= ==============================================
name          unit   bounds        meaning
============= ====== ============= ==============================================
``x``         m      [-30, 30]     cart position (the track's end stops)
``v``         m/s    [-10, 10]     cart velocity (speed limit)
``theta``     rad    [-1.5, 1.5]   pole angle from upright, positive towards +x
``omega``     rad/s  --            pole angular velocity
``target``    m      [-30, 30]     target position
``v_target``  m/s    +-target_speed target velocity over the last step
``mu``        1      [0, 1]        friction coefficient over the last step
``force``     N      +-force_max   force on the cart over the last step
============= ====== ============= ==============================================

Actions: defender ``force`` in ``[-30, 30]`` N; attacker ``mu`` in ``[0, 1]`` and ``v_target``
in ``[-target_speed, target_speed]`` m/s (default 1 m/s, chosen by the study in
``docs/cartpole.md``; the paper used 5).

Example:
    >>> import torch
    >>> sys = CartPole()
    >>> s0 = sys.sample_initial(3, torch.Generator().manual_seed(0), "test", torch.float64)
    >>> u_a, u_e = torch.zeros(3, 1, dtype=torch.float64), torch.zeros(3, 2, dtype=torch.float64)
    >>> s1 = sys.step(s0, u_a, u_e, 0.0)
    >>> s1.shape, sorted(sys.signal_values(s1[:, None])) == sorted(sys.signal_names())
    (torch.Size([3, 8]), True)
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import torch

from adversarial.plotting import Panel, plot_runs, spec_thresholds
from adversarial.profiles import Profile, Scripted, bang_bang, constant, sine, smooth_random
from adversarial.system import ActionSpace, Controller, Environment, Signal, System, Verdict

from . import spec_file
from ._vehicle import leaky_clamp

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "CartPole", "CartPoleParams", "LQRSlidingMode", "LQRTracking", "PositionLQR", "Runaway", "dare_gain",
    "linearise", "target_profiles",
]

#: The spec shipped with the plugin (specs/cartpole.stl; package data in a wheel).
SPEC_PATH = spec_file("cartpole.stl")

THETA_REQ, DIST_REQ = 0.2, 2.0  # the requirements' bounds (specs/cartpole.stl)
#: Largest target offset [m] of the training split's mid-chase states (sample_initial).
TRAIN_OFFSET = 1.5
#: Widening of the test box's ``(v, theta, omega)`` ranges in the training split
#: (sample_initial): a defender's first push from a corner of the test box swings the pole to
#: ``|omega|`` near 2 rad/s, which training from the test box itself rarely visits.
TRAIN_WIDEN = (1.3, 1.3, 2.0)
# Relative slack of the VIABLE certificate's bounds (float64 rounding of 200 matrix powers).
_VIABLE_SLACK = 1e-9
# Slack of the LOST certificate [m]: every defender must leave the band by more than this.
_CERT_TOL = 1e-9


@dataclass(frozen=True)
class CartPoleParams:
    """Physical constants and bounds of the cart-pole (defaults: the paper and its reference).

    Set them with ``advtrain --system target_speed=5``, a ``[system]`` table in the TOML config,
    or ``CartPole(params={"integrator": "rk4"})``.

    Raises:
        ValueError: a non-positive mass, length, bound or speed, or an unknown integrator (the
            CLIs show it as one line, exit 2).
    """

    m_cart: float = field(default=1.0, metadata={"doc": "cart mass", "unit": "kg"})
    m_pole: float = field(default=0.1, metadata={"doc": "pole mass (a point mass at l)", "unit": "kg"})
    length: float = field(default=0.5, metadata={"doc": "half pole length l", "unit": "m"})
    g: float = field(default=9.81, metadata={"doc": "gravity", "unit": "m/s^2"})
    force_max: float = field(default=30.0, metadata={"doc": "bound of the force on the cart", "unit": "N"})
    target_speed: float = field(default=1.0, metadata={"doc": "bound of the target's speed", "unit": "m/s"})
    mu_max: float = field(default=1.0, metadata={"doc": "largest friction coefficient", "unit": "N s/m"})
    x_max: float = field(default=30.0, metadata={"doc": "track half length (end stops)", "unit": "m"})
    v_max: float = field(default=10.0, metadata={"doc": "cart speed limit", "unit": "m/s"})
    theta_max: float = field(default=1.5, metadata={"doc": "angle at which the pole lies on the track",
                                                    "unit": "rad"})
    offset: float = field(default=0.5, metadata={"doc": "initial target offset: U(-offset, offset)",
                                                 "unit": "m"})
    integrator: str = field(default="euler", metadata={"doc": "'euler' (semi-implicit) or 'rk4'"})

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "integrator":
                continue
            value = getattr(self, f.name)
            low_ok = value >= 0 if f.name in ("mu_max", "offset") else value > 0
            if not (isinstance(value, (int, float)) and math.isfinite(value) and low_ok):
                raise ValueError(f"{f.name} = {value!r}: expected a "
                                 f"{'non-negative' if f.name in ('mu_max', 'offset') else 'positive'} number")
        if self.integrator not in ("euler", "rk4"):
            raise ValueError(f"integrator = {self.integrator!r}: expected 'euler' or 'rk4'")
        if self.theta_max >= math.pi / 2:
            raise ValueError(f"theta_max = {self.theta_max!r}: expected < pi/2 "
                             "(the pole lies on the track before it is horizontal)")


# --- dynamics ----------------------------------------------------------------------------------


class _Constants(NamedTuple):
    """The step's numbers as 0-dim tensors of the state's dtype and device.

    An op with a Python number converts the number to a tensor first, forward and backward (on
    these batches as costly as the op); the cached tensors hold the same (rounded) values, so
    the arithmetic is bit for bit the same.
    """

    neg_m_pole_g: torch.Tensor  # -m_pole * g
    m_cart: torch.Tensor
    g: torch.Tensor
    length: torch.Tensor
    dt: torch.Tensor
    x_max: torch.Tensor
    theta_max: torch.Tensor
    force_low: torch.Tensor  # [1]: the defender's box, as the step clamps it
    force_high: torch.Tensor
    attack_low: torch.Tensor  # [2]: (mu, v_target)
    attack_high: torch.Tensor


@functools.lru_cache(maxsize=64)
def _constants(p: CartPoleParams, dt: float, dtype: torch.dtype, device: torch.device) -> _Constants:
    # Shared between calls: never written into.
    values = (-p.m_pole * p.g, p.m_cart, p.g, p.length, dt,
              p.x_max, p.theta_max, (-p.force_max,), (p.force_max,), (0.0, -p.target_speed),
              (p.mu_max, p.target_speed))
    return _Constants(*(torch.tensor(v, dtype=dtype, device=device) for v in values))


def _clamp(x: torch.Tensor, low: float | torch.Tensor, high: float | torch.Tensor) -> torch.Tensor:
    """``clamp(x, low, high)``; the gradient straight through (:func:`leaky_clamp`) where autograd
    records ``x``. (The same value up to rounding: ``leaky_clamp`` adds the clamp's change.)"""
    if x.requires_grad and torch.is_grad_enabled():
        return leaky_clamp(x, low, high)
    return x.clamp(low, high)


def _cart_accel_parts(p: CartPoleParams, k: _Constants, v, s, c, omega, force, mu):
    """``(x'', inner, den)``: x'' of the paper's equations (Sec. 4.1) from ``s = sin(theta)``,
    ``c = cos(theta)``, as ``(force - mu v + s inner) / den`` (the adjoint needs the parts)."""
    # inner = m_p l omega^2 - m_p g c, den = m_c + m_p s^2: fused multiply-adds (one op each
    # instead of three: the step's cost is its op count).
    inner = torch.addcmul(k.neg_m_pole_g * c, omega, omega, value=p.m_pole * p.length)
    den = torch.addcmul(k.m_cart, s, s, value=p.m_pole)
    return torch.addcmul(torch.addcmul(force, mu, v, value=-1), s, inner) / den, inner, den


def _pole_accel(k: _Constants, s, c, acc):
    """theta'' for a given cart acceleration (the pole's equation)."""
    return torch.addcmul(k.g * s, c, acc, value=-1) / k.length


def _derivatives(p: CartPoleParams, k: _Constants, v, theta, omega, force, mu):
    """``(x'', theta'')`` of the paper's equations (Sec. 4.1)."""
    s, c = torch.sin(theta), torch.cos(theta)
    acc = _cart_accel_parts(p, k, v, s, c, omega, force, mu)[0]
    return acc, _pole_accel(k, s, c, acc)


def _euler(p: CartPoleParams, k: _Constants, dt: float, x, v, theta, omega, force, mu):
    """The semi-implicit Euler step of :func:`_advance`: ``((x', v', theta', omega'), parts)``,
    ``parts = (sin, cos, inner, den, x'', a_eff)`` for the adjoint (:class:`_EulerStep`)."""
    s, c = torch.sin(theta), torch.cos(theta)
    acc, inner, den = _cart_accel_parts(p, k, v, s, c, omega, force, mu)
    v_new = _clamp(torch.add(v, acc, alpha=dt), -p.v_max, p.v_max)
    a_eff = (v_new - v) / k.dt
    omega_new = torch.add(omega, _pole_accel(k, s, c, a_eff), alpha=dt)
    return ((torch.add(x, v_new, alpha=dt), v_new, torch.add(theta, omega_new, alpha=dt), omega_new),
            (s, c, inner, den, acc, a_eff))


def _advance(p: CartPoleParams, k: _Constants, dt: float, x, v, theta, omega, force, mu):
    """One step of the mechanical state ``(x, v, theta, omega)`` with the speed limit.

    Semi-implicit Euler: ``v' = v + dt a``, ``omega' = omega + dt alpha``, ``x' = x + dt v'``,
    ``theta' = theta + dt omega'``. The speed limit clips ``v'``; the pole then feels the
    acceleration the cart really had (``alpha`` from ``a_eff = (v' - v) / dt``), so the clip is an
    impulse, not a hidden change of state. RK4 holds ``force`` and ``mu`` over the step and applies
    the speed limit after it, with the matching impulse ``-cos(theta) dv / l`` on ``omega``.
    ``k`` is ``_constants(p, dt, ...)`` in the state's dtype and device.
    """
    if p.integrator == "euler":
        return _euler(p, k, dt, x, v, theta, omega, force, mu)[0]

    def f(state):
        _, vv, th, om = state
        acc, alpha = _derivatives(p, k, vv, th, om, force, mu)
        return (vv, acc, om, alpha)

    y = (x, v, theta, omega)
    k1 = f(y)
    k2 = f(tuple(a + dt / 2 * b for a, b in zip(y, k1)))
    k3 = f(tuple(a + dt / 2 * b for a, b in zip(y, k2)))
    k4 = f(tuple(a + dt * b for a, b in zip(y, k3)))
    x_n, v_n, th_n, om_n = (a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
                            for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4))
    v_clip = _clamp(v_n, -p.v_max, p.v_max)
    return x_n, v_clip, th_n, om_n - torch.cos(th_n) * (v_clip - v_n) / p.length


class _StepParts(NamedTuple):
    """What :class:`_EulerStep`'s adjoint needs of a step's forward pass (:func:`_step`)."""

    force: torch.Tensor  # the clamped actions
    mu: torch.Tensor
    v: torch.Tensor  # the state's
    omega: torch.Tensor
    mechanics: tuple[torch.Tensor, ...] | None  # _euler's parts (None for RK4)
    # (at_end, |x'|, |target'|, theta', v') of the end stops, before their update (None: no row there)
    end: tuple[torch.Tensor, ...] | None
    fallen: torch.Tensor | None  # rows whose pole lies on the track (None: none)


def _step(p: CartPoleParams, k: _Constants, dt: float, state: torch.Tensor, u_a: torch.Tensor,
          u_e: torch.Tensor) -> tuple[torch.Tensor, _StepParts]:
    """:meth:`CartPole.step` in plain torch ops (differentiable by autograd) and its parts."""
    x, v, theta, omega, target = state[..., :5].unbind(-1)
    force = _clamp(u_a, k.force_low, k.force_high)[..., 0]
    mu, v_target = _clamp(u_e, k.attack_low, k.attack_high).unbind(-1)
    if p.integrator == "euler":
        (x_n, v_n, th_n, om_n), mechanics = _euler(p, k, dt, x, v, theta, omega, force, mu)
    else:
        (x_n, v_n, th_n, om_n), mechanics = _advance(p, k, dt, x, v, theta, omega, force, mu), None
    # The updates below (end stops, a fallen pole) concern few rows, and the step's cost is its
    # op count: they run only when some row needs them (one check for the end stops, one for the
    # pole; on a GPU a check waits for the step's kernels, which on these batches are done
    # before Python issues the next).
    target_n = torch.add(target, v_target, alpha=dt)
    cart_abs, end = x_n.abs(), None
    target_abs = target_n.abs()
    if bool((torch.maximum(cart_abs, target_abs) >= k.x_max).any()):  # the cart's or the target's
        at_end = cart_abs >= k.x_max
        end = (at_end, cart_abs, target_abs, th_n, v_n)
        # End stops: the cart stops inelastically, the pole takes the impulse -cos(theta) dv / l.
        om_n = torch.where(at_end, om_n + torch.cos(th_n) * v_n / p.length, om_n)
        v_n = torch.where(at_end, torch.zeros_like(v_n), v_n)
        x_n = x_n.clamp(-p.x_max, p.x_max)
        target_n = target_n.clamp(-p.x_max, p.x_max)
    # A pole that reaches theta_max lies on the track: it stays there (the largest force cannot
    # lift it: that needs x'' > g tan(theta_max)... >> force_max / m_c).
    fallen = torch.maximum(theta.abs(), th_n.abs()) >= k.theta_max  # was or is down
    if bool(fallen.any()):
        # It lies at +-theta_max on the side it fell to (the clamp of the angle it had or has),
        # a constant: built outside the graph.
        lying = torch.where(theta.abs() >= k.theta_max, theta, th_n).detach().clamp(-p.theta_max, p.theta_max)
        th_n = torch.where(fallen, lying, th_n)
        om_n = om_n.masked_fill(fallen, 0.0)
    else:
        fallen = None
    out = torch.stack((x_n, v_n, th_n, om_n, target_n, v_target, mu, force), dim=-1)
    return out, _StepParts(force, mu, v, omega, mechanics, end, fallen)


class _EulerStep(torch.autograd.Function):
    """The Euler step (:func:`_step`) as one autograd node, with its adjoint written out.

    Why: autograd records some forty nodes per step, each with a fixed cost far above its
    arithmetic on a training batch (a few hundred rows); the forward here is :func:`_step`
    itself, run without autograd (so its clamps are plain ones), and the backward a couple of
    dozen plain ops. The
    gradient is tested against autograd through :func:`_step` (``tests/plugins``). First
    derivatives only (nothing here takes second ones).
    """

    @staticmethod
    def forward(ctx: Any, state: torch.Tensor, u_a: torch.Tensor, u_e: torch.Tensor,
                p: CartPoleParams, k: _Constants, dt: float) -> torch.Tensor:
        out, parts = _step(p, k, dt, state, u_a, u_e)
        ctx.parts, ctx.p, ctx.k, ctx.dt = parts, p, k, dt
        ctx.shapes = tuple((t.shape, t.dtype) for t in (state, u_a, u_e))
        return out

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        p, k, dt, parts = ctx.p, ctx.k, ctx.dt, ctx.parts
        s, c, inner, den, acc, a_eff = parts.mechanics
        gx, gv, gth, gom, gtg, gvt, gmu, gF = grad.unbind(-1)
        if parts.fallen is not None:  # a lying pole's angle and rate are constants
            gth, gom = gth.masked_fill(parts.fallen, 0.0), gom.masked_fill(parts.fallen, 0.0)
        if parts.end is not None:
            at_end, cart_abs, target_abs, th_n, v_n = parts.end
            gx = gx.masked_fill(cart_abs > k.x_max, 0.0)  # the clamps
            gtg = gtg.masked_fill(target_abs > k.x_max, 0.0)
            kick = gom.masked_fill(~at_end, 0.0) / p.length  # omega' += cos(theta') v' / l there
            gth = torch.addcmul(gth, kick, torch.sin(th_n) * v_n, value=-1)
            gv = torch.addcmul(gv.masked_fill(at_end, 0.0), kick, torch.cos(th_n))
        # theta' = theta + dt omega', x' = x + dt v'
        g_omega_n, g_v_n = torch.add(gom, gth, alpha=dt), torch.add(gv, gx, alpha=dt)
        # omega' = omega + dt (g s - c a_eff) / l with a_eff = (v' - v) / dt, v' = v + dt x''
        # (the speed limit's clamp passes the gradient through); x'' = num / den
        g_num = torch.addcmul(g_v_n, g_omega_n, c, value=-1 / p.length) * k.dt / den
        g_v = torch.addcmul(g_v_n, g_num, parts.mu, value=-1)
        g_force = g_num + gF
        g_mu = torch.addcmul(gmu, g_num, parts.v, value=-1)
        g_v_target = torch.add(gvt, gtg, alpha=dt)  # target' = target + dt v_target
        # num = force - mu v + s inner, den = m_c + m_p s^2, inner = m_p l omega^2 - m_p g c
        g_inner = g_num * s
        g_omega = torch.addcmul(g_omega_n, g_inner, parts.omega, value=2 * p.m_pole * p.length)
        g_s = torch.add(g_num * torch.addcmul(inner, s, acc, value=-2 * p.m_pole), g_omega_n,
                        alpha=dt * p.g / p.length)
        g_c = torch.addcmul(g_inner * (-p.m_pole * p.g), g_omega_n, a_eff, value=-dt / p.length)
        g_theta = torch.addcmul(torch.addcmul(gth, g_s, c), g_c, s, value=-1)
        zero = torch.zeros_like(gx)
        grads = (torch.stack((gx, g_v, g_theta, g_omega, gtg, zero, zero, zero), dim=-1),
                 g_force.unsqueeze(-1), torch.stack((g_mu, g_v_target), dim=-1))
        return (*(_as_input(g, shape, dtype, needed) for g, (shape, dtype), needed
                  in zip(grads, ctx.shapes, ctx.needs_input_grad)), None, None, None)


def _as_input(grad: torch.Tensor, shape: torch.Size, dtype: torch.dtype, needed: bool) -> torch.Tensor | None:
    """An input's gradient in its shape (summed over broadcast dimensions) and dtype."""
    if not needed:
        return None
    if grad.shape != shape:
        grad = grad.sum_to_size(shape)
    return grad if grad.dtype == dtype else grad.to(dtype)


def linearise(params: CartPoleParams, dt: float, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A [4, 4], B [4, 1])``: the step's Jacobian at the upright rest, state ``(x, v, theta, omega)``.

    Taken by autograd through the plugin's own integrator (so the LQR is designed for the
    discrete system that is simulated), with friction ``mu`` held fixed.

    Example:
        >>> A, B = linearise(CartPoleParams(), 0.05, 0.0)
        >>> [round(float(b), 4) for b in B[:, 0]]  # force -> (x, v, theta, omega) after one step
        [0.0025, 0.05, -0.005, -0.1]
    """
    def step(z: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        k = _constants(params, dt, z.dtype, z.device)
        out = _advance(params, k, dt, z[0], z[1], z[2], z[3], u[0], torch.tensor(mu, dtype=z.dtype))
        return torch.stack(out)

    z0, u0 = torch.zeros(4, dtype=torch.float64), torch.zeros(1, dtype=torch.float64)
    A, B = torch.autograd.functional.jacobian(step, (z0, u0))
    return A.numpy(), B.numpy()


def dare_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, iterations: int = 20000,
              tol: float = 1e-12) -> np.ndarray:
    """Discrete LQR gain ``K [m, n]`` (``u = -K z``) by iterating the Riccati recursion to its fixed point.

    Raises:
        ValueError: the recursion did not converge (the pair is not stabilisable, or ``R`` is not
            positive definite).

    Example:
        >>> K = dare_gain(np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]]), np.eye(2), np.eye(1))
        >>> [round(float(k), 3) for k in K[0]]
        [0.917, 1.636]
    """
    P = Q.copy()
    with np.errstate(all="ignore"):  # a diverging recursion is reported below, not warned about
        for _ in range(iterations):
            K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
            P_next = Q + A.T @ P @ (A - B @ K)
            if not np.isfinite(P_next).all():
                break
            if np.max(np.abs(P_next - P)) <= tol * max(1.0, np.max(np.abs(P))):
                return np.linalg.solve(R + B.T @ P_next @ B, B.T @ P_next @ A)
            P = P_next
    raise ValueError("dare_gain: the Riccati recursion did not converge")


#: Observation columns as rows of the state ``(x, v, theta, omega, target, v_target, mu, force)``:
#: one matrix product gives the whole observation (``dist = x - target`` included).
_OBSERVATION_ROWS = (
    (1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0),  # dist
    (0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),   # v
    (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0),   # theta
    (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0),   # omega
    (0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0),   # v_target
    (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0),   # mu (the attacker's only)
)
#: ``(centre, scale)`` of each observation column for the networks.
_OBSERVATION_SCALES = ((0.0, DIST_REQ), (0.0, 2.0), (0.0, THETA_REQ), (0.0, 2.0), (0.0, 1.0), (0.5, 0.5))


@functools.lru_cache(maxsize=64)
def _observation_matrix(n: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``[8, n]``: ``state @ M`` is the first ``n`` observation columns."""
    # Cached with its arguments: the tuples are not rebuilt at every step.
    return torch.tensor(tuple(zip(*_OBSERVATION_ROWS[:n])), dtype=dtype, device=device)


@functools.lru_cache(maxsize=64)
def _normalisation(n: int, dtype: torch.dtype, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """``(shift, factor)`` ``[n]`` with ``(obs - centre) / scale == shift + factor * obs``."""
    scales = _OBSERVATION_SCALES[:n]
    return (torch.tensor(tuple(-c / s for c, s in scales), dtype=dtype, device=device),
            torch.tensor(tuple(1.0 / s for _, s in scales), dtype=dtype, device=device))


# --- the system --------------------------------------------------------------------------------


class CartPole(System):
    """Cart-pole that keeps ``|theta| < 0.2`` rad and ``|x - target| < 2`` m against friction and target.

    Dynamics (paper, Sec. 4.1), with ``s = sin(theta)``, ``c = cos(theta)``::

        x''     = (f - mu x' + m_p l theta'^2 s - m_p g c s) / (m_c + m_p s^2)
        theta'' = (g s - c x'') / l

    integrated by semi-implicit Euler (default) or RK4 (``integrator = "rk4"``); the target moves by
    ``v_target dt``. Bounds: the cart stops inelastically at the track's ends ``|x| = x_max``
    (the pole feels the impulse), its speed is limited to ``v_max`` (likewise), the target stays on
    the track, and a pole that reaches ``|theta| = theta_max`` lies on the track for good
    (``theta = +-theta_max``, ``omega = 0``): a fallen pole stays fallen and violates the angle
    requirement at every later sample.

    Args:
        params: a :class:`CartPoleParams`, a mapping of its fields, or ``None`` (defaults).
        dt: sampling period [s] (default 0.05, the paper's).

    Raises:
        ConfigError: an unknown parameter or a bad value.
    """

    name = "cartpole"
    description = ("cart-pole: keep |theta| < 0.2 rad and |x - target| < 2 m against adversarial "
                   "friction and a moving target (paper Sec. 4.1)")
    state_names = ("x", "v", "theta", "omega", "target", "v_target", "mu", "force")
    signals = (
        Signal("x", "m", "cart position"),
        Signal("v", "m/s", "cart velocity"),
        Signal("theta", "rad", "pole angle from upright"),
        Signal("omega", "rad/s", "pole angular velocity"),
        Signal("target", "m", "target position"),
        Signal("dist", "m", "x - target"),
        Signal("v_target", "m/s", "target velocity over the last step"),
        Signal("mu", "N s/m", "friction coefficient over the last step"),
        Signal("force", "N", "force on the cart over the last step"),
    )
    defender_obs = ("dist", "v", "theta", "omega", "v_target")
    attacker_obs = ("dist", "v", "theta", "omega", "v_target", "mu")
    noise_dim = 3
    default_spec = SPEC_PATH
    dt = 0.05
    Params = CartPoleParams
    # The networks see speeds and friction on fixed scales, so a defender trained at one target
    # speed or friction range can be evaluated at another (adveval --system target_speed=2).
    evaluation_params = ("target_speed", "mu_max", "integrator", "offset")
    # The defender meets three quarters of each batch against the worst of the attackers and the
    # scripted `still`, `reversals` and `runaway`; the last quarter against `still` and
    # `reversals_free` alone (calm rows: in a worst case, a state the runaway target takes away
    # teaches nothing about the frictionless initial transient, which seed 1 lost on 42 test
    # states against a still target; docs/cartpole.md, "Training").
    default_hparams: Mapping[str, Any] = {
        "H": 40, "H_max": 100, "curriculum_fraction": 0.5, "h": 10, "iterations": 200,
        "attacker_steps": 1, "defender_steps": 2, "batch_size": 256, "attacker_hidden": (10,),
        # A residual on lqr_pos's law (defender_prior): from scratch the defender stayed 1-4
        # states behind lqr_pos's distance or lqr_smc's frictionless angle whatever the recipe
        # (a dozen screened); on lqr_pos it keeps both on all but one state of one script
        # (batch 256; docs/cartpole.md, "A residual defender").
        "defender_residual": True,
        "defender_hidden": (32, 32), "noise_dim": 3, "lr_attacker": 5e-3, "lr_defender": 5e-3,
        "grad_clip": None, "H_test": 200, "scripted_worst": True,
        # reversals_free in the worst case too: as a calm row only, the defender kept the
        # angle from 0.991 of the states against it (lqr_smc: 1.000); docs/cartpole.md.
        "scripted_envs": ("still", "reversals", "reversals_free", "runaway"), "attackers": 2,
        "attacker_bias_spread": 2.0, "violation_weight": 100.0,
        # Windows count as violated 15 mrad short of 0.2 rad and 15 cm short of 2 m (0.01 and
        # 0.005 normalised): on the bounds themselves the defender lost 1-6 states to the
        # scripted reversals, each a few mrad past 0.2 rad in the first 0.2 s, where lqr_smc
        # kept 4-7 mrad of room; with 6 cm of distance room (0.002) the attacker's search broke
        # the seed-0 defender's distance on 130 states, with 15 cm on 16; docs/cartpole.md.
        "violation_margins": ("angle=0.01", "distance=0.005"),
        "scripted_mix": 0.25, "scripted_mix_envs": ("still", "reversals_free"),
        # The attacker's adaptation before evaluation: on the test horizon (a falsifier adapted
        # on 100 steps never played steps 100-200), at 4x the training rate and batch (a few
        # percent of the states are falsifiable: 128 states hold a handful); at the training
        # settings it falsified fewer states than the scripted runaway against lqr_smc.
        "eval_attacker_steps": 200, "eval_attacker_horizon": 200, "eval_attacker_lr": 0.02,
        "eval_attacker_batch": 512,
        # And a falsifier per requirement: the joint one learnt reversals that break the angle
        # and missed distance-margin states that a full-friction runaway breaks (lqr_smc, seed 2:
        # 42 states vs the scripted runaway's 44; with the angle and distance copies, 53).
        "eval_falsifier_per_requirement": True,
        # Then a local search per test state the members did not falsify, from their most
        # violating action sequence and from every scripted environment's: the members are a
        # policy and miss corners of the action space (seed 0: 22 states falsified against the
        # defender where the scripted runaway broke 23; searched from their sequences, 43; from
        # runaway's, 129; against lqr_smc, friction switched every step, 54 -> 968);
        # docs/training.md, "Refining the attacker".
        "eval_refine_steps": 100, "eval_refine_lr": 0.05, "eval_refine_from_scripted": True,
    }

    def __init__(self, params: Any = None, *, dt: float | None = None) -> None:
        super().__init__(params, dt=dt)
        p = self.params
        self._prior_gains: dict[tuple[torch.dtype, torch.device], torch.Tensor] = {}
        self.defender_action = ActionSpace(("force",), (-p.force_max,), (p.force_max,), ("N",))
        self.attacker_action = ActionSpace(("mu", "v_target"), (0.0, -p.target_speed),
                                           (p.mu_max, p.target_speed), ("N s/m", "m/s"))

    # --- dynamics -------------------------------------------------------------------------

    def step(self, state: torch.Tensor, u_a: torch.Tensor, u_e: torch.Tensor, t: float) -> torch.Tensor:
        """Next state ``[B, 8]`` from ``state [B, 8]``, force ``u_a [B, 1]``, ``(mu, v_target)`` ``u_e [B, 2]``.

        Example:
            >>> s = torch.tensor([[0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
            >>> u_a, u_e = torch.tensor([[0.0]], dtype=torch.float64), torch.tensor([[0.0, 1.0]], dtype=torch.float64)
            >>> [round(x, 6) for x in CartPole().step(s, u_a, u_e, 0.0)[0].tolist()]
            [-0.000243, -0.004868, 0.105381, 0.107623, 0.05, 1.0, 0.0, 0.0]
        """
        p, dt = self.params, self.dt
        k = _constants(p, dt, state.dtype, state.device)
        if p.integrator == "euler":
            return _EulerStep.apply(state, u_a, u_e, p, k, dt)
        return _step(p, k, dt, state, u_a, u_e)[0]

    def observe_defender(self, state: torch.Tensor) -> torch.Tensor:
        """``(x - target, v, theta, omega, v_target)`` ``[B, 5]`` (translation invariant)."""
        return state @ _observation_matrix(5, state.dtype, state.device)

    def observe_attacker(self, state: torch.Tensor) -> torch.Tensor:
        """The defender's observation plus the last friction coefficient, ``[B, 6]``."""
        return state @ _observation_matrix(6, state.dtype, state.device)

    def normalise_defender_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Fixed scales (independent of the parameters): distance by 2 m, cart speed by 2 m/s,
        angle by 0.2 rad, omega by 2 rad/s, target speed by 1 m/s."""
        shift, factor = _normalisation(5, obs.dtype, obs.device)
        return torch.addcmul(shift, obs, factor)

    def normalise_attacker_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """As the defender's, and ``mu`` as ``(mu - 0.5) / 0.5``."""
        shift, factor = _normalisation(6, obs.dtype, obs.device)
        return torch.addcmul(shift, obs, factor)

    def defender_prior(self, obs: torch.Tensor) -> torch.Tensor:
        """``lqr_pos``'s law in raw units, ``-k . obs / force_max`` ``[B, 1]`` (``defender_residual``).

        The squash ``force_max tanh(raw)`` makes it the baseline's force where that is small
        and saturates it smoothly towards the box's edges (the baseline clips). The gain is
        designed at the default friction range's middle (0.5 N s/m) whatever ``mu_max`` is, so
        a defender evaluated at another ``mu_max`` (an evaluation parameter) keeps the law it
        learnt its residual on.

        Example:
            >>> sys = CartPole()
            >>> obs = torch.tensor([[0.0, 0.0, 0.01, 0.0, 0.0]], dtype=torch.float64)
            >>> round(30 * sys.defender_prior(obs).item(), 3)  # lqr_pos: -k_theta * 0.01 N
            1.394
        """
        key = (obs.dtype, obs.device)
        if key not in self._prior_gains:  # a DARE solve once, a copy per dtype and device
            if not self._prior_gains:
                gain = np.append(self.lqr_gain(POS_Q, POS_R, mu=PRIOR_FRICTION), 0.0) / self.params.force_max
            else:
                gain = next(iter(self._prior_gains.values()))
            self._prior_gains[key] = torch.as_tensor(gain).to(obs)
        return -(obs @ self._prior_gains[key])[:, None]

    def signal_values(self, trajectory: torch.Tensor) -> dict[str, torch.Tensor]:
        """Every signal of :attr:`signals` of a trajectory ``[..., T, 8]``, each ``[..., T]``."""
        out = {name: trajectory[..., i] for i, name in enumerate(self.state_names)}
        out["dist"] = out["x"] - out["target"]
        return out

    # --- initial states -------------------------------------------------------------------

    def sample_initial(
        self, n: int, generator: torch.Generator, split: str = "train", dtype: torch.dtype = torch.float32
    ) -> torch.Tensor:
        """``n`` initial states ``[n, 8]``: the paper's distribution (App. B), and a wider one in training.

        Test (the paper's): ``x ~ U(-1, 1)`` m, ``v ~ U(-1, 1)`` m/s, ``theta ~ U(-0.1, 0.1)`` rad,
        ``omega ~ U(-1, 1)`` rad/s, ``target = x + U(-offset, offset)``; the last target
        velocity, friction and force 0.

        Train: the ranges of ``v``, ``theta`` and ``omega`` are widened by ``TRAIN_WIDEN``
        (1.3, 1.3, 2); then each state is as drawn with probability 1/2, otherwise mid-chase:
        the target already moving (last velocity ``U(-V, V)``, ``V = target_speed``), the cart
        at that velocity plus its own and up to ``TRAIN_OFFSET`` m off the target. Rollouts of
        2-5 s from the paper's states never reach the steady chase of a 10 s test, where a
        defender with a weak position gain settles outside the 2 m band; and the test box's
        corners (fast cart, falling pole) are where a defender trained inside the box alone
        leaned the pole a few mrad past 0.2 rad (docs/cartpole.md, "Training").

        Raises:
            ValueError: ``split`` is not ``"train"`` or ``"test"``, or ``n < 0``.
        """
        if split not in ("train", "test"):
            raise ValueError(f"CartPole.sample_initial: split must be 'train' or 'test', got {split!r}")
        if n < 0:
            raise ValueError(f"CartPole.sample_initial: n must be >= 0, got {n}")
        p = self.params
        u = 2 * torch.rand(n, 5, generator=generator, dtype=dtype, device=generator.device) - 1
        half = torch.tensor([1.0, 1.0, 0.1, 1.0, p.offset], dtype=dtype, device=u.device)
        x, v, theta, omega, off = (u * half).unbind(-1)
        v_target = torch.zeros_like(x)
        if split == "train":
            widen = torch.tensor(TRAIN_WIDEN, dtype=dtype, device=u.device)
            v, theta, omega = (torch.stack((v, theta, omega), dim=-1) * widen).unbind(-1)
            chase = 2 * torch.rand(n, 3, generator=generator, dtype=dtype, device=generator.device) - 1
            wide = chase[:, 0] > 0
            v_target = torch.where(wide, p.target_speed * chase[:, 1], v_target)
            v = torch.where(wide, v_target + v, v)
            off = torch.where(wide, TRAIN_OFFSET * chase[:, 2], off)
        zero = torch.zeros_like(x)
        return torch.stack((x, v, theta, omega, x + off, v_target, zero, zero), dim=-1)

    # --- baselines and scripted environments ----------------------------------------------

    def lqr_gain(self, q: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0), r: float = 1.0,
                 mu: float | None = None) -> np.ndarray:
        """LQR gain ``[4]`` on ``(x - target, v - v_target, theta, omega)`` for the discrete linearisation.

        The design model has the friction ``mu`` (default: the middle of its range, ``mu_max / 2``).

        Example:
            >>> [round(float(k), 2) for k in CartPole().lqr_gain()]
            [-0.77, -2.26, -26.33, -5.17]
        """
        A, B = linearise(self.params, self.dt, self.params.mu_max / 2 if mu is None else mu)
        return dare_gain(A, B, np.diag(q), np.array([[r]]))[0]

    def baselines(self) -> dict[str, Controller]:
        """``lqr`` (plain LQR tracking), ``lqr_smc`` (LQR + sliding mode + position correction)
        and ``lqr_pos`` (LQR on the distance and the cart's own velocity, :class:`PositionLQR`).

        Gains tuned for these bounds, see docs/cartpole.md ("Baselines").
        """
        return {
            "lqr": LQRTracking(self, q=LQR_Q, r=LQR_R),
            "lqr_smc": LQRSlidingMode(self, **SMC_TUNED),
            "lqr_pos": PositionLQR(self, q=POS_Q, r=POS_R),
        }

    def scripted_environments(self) -> dict[str, Environment]:
        """Frictions and targets that ignore the cart: :func:`target_profiles`, and :class:`Runaway`."""
        envs: dict[str, Environment] = {
            name: Scripted(self, "attacker", profiles) for name, profiles in target_profiles(self).items()}
        envs["runaway"] = Runaway(self)
        return envs

    # --- honest evaluation ----------------------------------------------------------------

    def certify(self, initial: torch.Tensor, steps: int) -> torch.Tensor:
        """VIABLE, LOST or UNDETERMINED per initial state ``[N, 8]`` over samples ``0..steps``.

        LOST: against a target that runs off at full speed (either way), every defender loses the
        pole or the target; the proof bounds the motion of ``q = x + l theta`` by a double
        integrator whenever ``|theta| < 0.2`` (docs/cartpole.md, "Certification").
        VIABLE: the linear witness controller :class:`PositionLQR` keeps both requirements
        against every friction and target sequence: a worst-case (peak-to-peak) bound of its
        closed loop, with the nonlinearity and the friction as bounded disturbances
        (:meth:`viable`). Both are proofs for the semi-implicit Euler scheme only (with ``rk4``
        nothing is certified); neither is claimed from failed attacks.

        Example:
            >>> s = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ...                   [0.0, 1.0, 0.1, 1.0, -0.5, 0.0, 0.0, 0.0]], dtype=torch.float64)
            >>> CartPole({"target_speed": 2.0}).certify(s, 200).tolist()  # at rest; racing away
            [0, 2]
            >>> CartPole().certify(s, 200).tolist()  # at 1 m/s neither is proven either way
            [0, 0]
            >>> CartPole({"target_speed": 0.5}).certify(s, 200).tolist()  # at rest: provably viable
            [1, 0]
        """
        codes = np.full(initial.shape[0], Verdict.UNDETERMINED, dtype=np.int64)
        if self.params.integrator == "euler" and initial.shape[0]:
            s = initial.detach().to("cpu", torch.float64).numpy().reshape(-1, len(self.state_names))
            codes[self.viable(s, steps)] = Verdict.VIABLE
            codes[self._lost(s, steps)] = Verdict.LOST
        return torch.as_tensor(codes, dtype=torch.int64, device=initial.device)

    def viable(self, s: np.ndarray, steps: int, gains: np.ndarray | None = None) -> np.ndarray:
        """Which states ``[N, 8]`` :class:`PositionLQR` provably keeps in both bands for ``steps`` steps.

        ``gains``: another linear witness ``k [5]``, ``f = -k . (x - target, v, theta, omega,
        v_target)`` (default :meth:`PositionLQR.gains`; the study that chose it passes others).

        The witness's closed loop on ``z = (x - target, v, theta, omega, v_target)``, linearised
        at the upright rest with friction ``mu_max / 2``, is ``z' = M z + G u + E1 d_a + E2 d_p``:
        ``u`` the attacker's new target velocity (``|u| <= V``), ``d_a`` what the cart's
        acceleration differs from the linear model's (friction ``(mu - mu_max / 2) v``, the
        pendulum's nonlinear terms), ``d_p`` the same for the pole's. While ``|theta| <= 0.2``,
        ``|v| <= V_b``, ``|omega| <= W_b`` and ``|f| <= F_b``, both are bounded (``d_a_max``,
        ``d_p_max``, docs/cartpole.md), and every output ``c z_k`` satisfies
        ``|c z_k| <= |c M^k z_0| + sum_{j<k} (|c M^j G| V + |c M^j E1| d_a_max + |c M^j E2| d_p_max)``
        (exact for the linear part: the worst sequence is bang-bang). If these bounds keep
        ``|x - target| <= 2``, ``|theta| <= 0.2`` and the assumed ``V_b``, ``W_b``, ``F_b`` at
        every sample, induction on ``k`` closes the argument; ``F_b <= force_max`` means the
        force never saturates, ``V_b < v_max`` no speed limit, and the end stops are checked
        from the target's largest excursion. Tried with each of :data:`WITNESS_ASSUMPTIONS`.
        """
        p, dt = self.params, self.dt
        if p.integrator != "euler" or not s.shape[0]:
            return np.zeros(s.shape[0], dtype=bool)
        mu0 = p.mu_max / 2
        A, B = linearise(p, dt, mu0)
        k5 = PositionLQR.gains(self) if gains is None else np.asarray(gains, dtype=np.float64)
        M = np.zeros((5, 5))
        M[:4, :4] = A
        M[:4, :] -= np.outer(B[:, 0], k5)
        G = np.array([-dt, 0.0, 0.0, 0.0, 1.0])           # the new target velocity
        E1 = np.append(B[:, 0] * p.m_cart, 0.0)          # per m/s^2 of the cart
        E2 = np.array([0.0, 0.0, dt * dt, dt, 0.0])      # per rad/s^2 of the pole
        C = np.vstack([np.eye(5)[:4], -k5])               # dist, v, theta, omega, force
        z0 = np.stack([s[:, 0] - s[:, 4], s[:, 1], s[:, 2], s[:, 3], s[:, 5]], axis=1)
        tb, sb = THETA_REQ, math.sin(THETA_REQ)
        mp, mc, g, half = p.m_pole, p.m_cart, p.g, p.length
        # The end stops stay out of reach: the target moves at most V steps dt from its start.
        far = np.abs(s[:, 4]) + p.target_speed * dt * steps + DIST_REQ < p.x_max
        ok_any = np.zeros(s.shape[0], dtype=bool)
        powers = [np.eye(5)]
        for _ in range(steps):
            powers.append(M @ powers[-1])
        CM = np.stack([C @ Mk for Mk in powers])                           # [steps+1, 5, 5]
        gain = np.abs(CM @ np.stack([G, E1, E2], axis=1))                 # [steps+1, 5, 3]
        # Disturbances act from step 0: the bound at sample k sums the gains of lags 0..k-1.
        summed = np.concatenate([np.zeros((1, 5, 3)), np.cumsum(gain[:-1], axis=0)])
        free = np.abs(np.einsum("koi,ni->nko", CM, z0))                   # [N, steps+1, 5]
        for v_b, w_b, f_b in WITNESS_ASSUMPTIONS:
            if f_b > p.force_max or v_b >= p.v_max:
                continue
            d_a = ((f_b + mu0 * v_b + mp * g * sb) * mp * sb**2 / mc**2
                   + ((p.mu_max - mu0) * v_b + mp * half * w_b**2 * sb) / mc
                   + mp * g * (2 * tb**3 / 3) / mc)
            acc_lin = (f_b + mu0 * v_b + mp * g * tb) / mc
            d_p = (g * tb**3 / 6 + (tb**2 / 2) * (acc_lin + d_a)) / half
            forced = summed @ np.array([p.target_speed, d_a, d_p])         # [steps+1, 5]
            limit = np.array([DIST_REQ, v_b, tb, w_b, f_b]) * (1 - _VIABLE_SLACK)
            ok_any |= ((free + forced[None]) <= limit).all(axis=(1, 2))
        return ok_any & far

    def pole_mass_bound(self, omega0: np.ndarray) -> np.ndarray:
        """``B [N]``: a bound on ``|p[k+1] - p[k]| / dt`` (``p = v + l omega``) while ``|theta| <= 0.2``.

        ``p[k+1] - p[k] = dt (g sin(theta) + (1 - cos(theta)) a_eff)`` for the Euler scheme, with
        ``|a_eff| <= (F + mu_max v_max + m_p l Omega^2 sin(0.2) + m_p g sin(0.2) cos(0.2)) / m_c`` and
        ``Omega = max(|omega0|, 2 * 0.2 / dt)`` (``omega[k+1] = (theta[k+1] - theta[k]) / dt``).
        """
        p, tb = self.params, THETA_REQ
        big_omega = np.maximum(np.abs(omega0), 2 * tb / self.dt)
        a_max = (p.force_max + p.mu_max * p.v_max + p.m_pole * p.length * big_omega**2 * math.sin(tb)
                 + p.m_pole * p.g * math.sin(tb) * math.cos(tb)) / p.m_cart
        return p.g * math.sin(tb) + (1 - math.cos(tb)) * a_max

    def _lost(self, s: np.ndarray, steps: int) -> np.ndarray:
        """Which states a target at constant full speed (either way) defeats whatever the defender does."""
        p, dt = self.params, self.dt
        bound = self.pole_mass_bound(s[:, 3])
        reach = DIST_REQ + p.length * THETA_REQ  # |x - target| < 2 and |theta| < 0.2 => |q - target| < reach
        lost = np.zeros(s.shape[0], dtype=bool)
        k = np.arange(steps + 1)
        for u in (p.target_speed, -p.target_speed):
            target = s[:, 4:5] + dt * u * k[None, :]
            # The argument needs no end stop and no target clamp: only samples well inside the track.
            inside = np.abs(target) <= p.x_max - reach - 1e-6
            inside = np.cumprod(inside, axis=1).astype(bool)
            r0 = s[:, 0] + p.length * s[:, 2] - s[:, 4]
            w0 = s[:, 1] + p.length * s[:, 3] - u
            # w[k] = w0 -+ k dt B; r[k] = r0 + dt sum_{j=1..k} w[j] (full "braking" both ways).
            tri = dt * dt * k * (k + 1) / 2
            r_low = r0[:, None] + dt * k[None, :] * w0[:, None] - tri[None, :] * bound[:, None]
            r_high = r0[:, None] + dt * k[None, :] * w0[:, None] + tri[None, :] * bound[:, None]
            out = (r_low > reach + _CERT_TOL) | (r_high < -reach - _CERT_TOL)
            lost |= (out & inside).any(axis=1)
        return lost

    # --- presentation ---------------------------------------------------------------------

    def plot_trajectory(self, figure: Figure, time: Any, runs: Mapping[str, Mapping[str, Any]],
                        spec: Any = None) -> None:
        """Cart and target, distance and angle (the spec's bands shaded), force, friction and
        target speed of each run (:func:`adversarial.plotting.plot_runs`)."""
        p = self.params
        panels = [Panel(("x", "target"), "position", "m", legend=("cart", "target")),
                  Panel(("dist",), "x - target", "m"),
                  Panel(("theta",), "pole angle", "rad"),
                  Panel(("ua_force",), "force", "N", (-p.force_max, p.force_max)),
                  Panel(("ue_mu",), "friction mu", "N s/m", (0.0, p.mu_max)),
                  Panel(("ue_v_target",), "target speed", "m/s", (-p.target_speed, p.target_speed))]
        plot_runs(figure, time, runs, panels, self,
                  thresholds=spec_thresholds(spec) if spec is not None else ())


# --- classical controllers -------------------------------------------------------------------

#: LQR weights on (x - target, v - v_target, theta, omega) and the force, chosen by the grid
#: search in benchmarks/cartpole_baselines.py (docs/cartpole.md, "Baselines").
LQR_Q: tuple[float, float, float, float] = (1.0, 3.0, 1000.0, 1.0)
LQR_R: float = 0.1
#: LQR + sliding mode + position correction, tuned the same way.
SMC_TUNED: dict[str, Any] = {"q": (10.0, 10.0, 1000.0, 1.0), "r": 0.1, "clip_dist": 0.5, "clip_speed": 1.0,
                             "smc_gain": 5.0, "dead_zone": 0.1, "ramp": 0.6, "kp": 0.0, "kv": 1.0}


class LQRTracking(Controller):
    """LQR tracking: ``f = -K (x - target, v - v_target, theta, omega)``, clipped to the force box.

    ``K`` is the discrete LQR gain of the step's linearisation (:meth:`CartPole.lqr_gain`);
    ``v_target`` is the target's velocity over the last step (observed). ``clip_dist`` and
    ``clip_speed`` saturate the two tracking errors before the gain (an outer loop that never
    asks for a large tilt: a linear LQR far from the target leans the pole past 0.2 rad to get
    there fast); infinite by default, which is the plain LQR.

    Example:
        >>> sys = CartPole()
        >>> c = LQRTracking(sys)
        >>> s = torch.tensor([[0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
        >>> round(c.act(s, sys.observe_defender(s), 0, c.reset(s))[0].item(), 3)  # pole leans +x: push +x
        1.316
    """

    def __init__(self, system: CartPole, q: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
                 r: float = 1.0, clip_dist: float = math.inf, clip_speed: float = math.inf) -> None:
        self.system, self.K = system, torch.as_tensor(system.lqr_gain(q, r))
        self.clip_dist, self.clip_speed = clip_dist, clip_speed

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> None:
        return None

    def feedback(self, obs: torch.Tensor) -> torch.Tensor:
        """``-K z`` ``[B]`` for observations ``[B, 5]`` (unclipped)."""
        dist, v, theta, omega, v_target = obs.unbind(-1)
        z = torch.stack((dist.clamp(-self.clip_dist, self.clip_dist),
                         (v - v_target).clamp(-self.clip_speed, self.clip_speed), theta, omega), dim=-1)
        return -(z @ self.K.to(obs))

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: None):
        return self.system.defender_action.clip(self.feedback(obs)[:, None]), None


class LQRSlidingMode(LQRTracking):
    """The reference's classical controller: LQR + a sliding-mode term + a position correction.

    ``f = -K z + F_s ramp(sigma) + kp (target - x) + kv (v_target - v)``, clipped to the box, with
    the sliding variable ``sigma = theta + omega`` and ``ramp(sigma) = sign(sigma) clip((|sigma| -
    dead_zone) / (ramp - dead_zone), 0, 1)``: nothing inside the dead zone, full ``F_s`` from
    ``|sigma| >= ramp``. The position correction's sign follows the LQR's position gain
    (non-minimum phase: the cart first moves away to tilt the pole towards the target).

    ``v_filter`` is the time constant in seconds of a first-order low-pass on the observed target
    velocity, which both terms then use (0: none, the reference's law). The attacker sets the
    target's velocity every sample; unfiltered, a velocity flipped every sample goes straight
    into the force through the high gains (docs/cartpole.md, "Baselines").

    Example:
        >>> sys = CartPole()
        >>> flips = torch.tensor([[0.0, 0.0, 0.0, 0.0, v] for v in (1.0, -1.0, 1.0, -1.0)], dtype=torch.float64)
        >>> def forces(c, mem=None):
        ...     out = []
        ...     for obs in flips:
        ...         u, mem = c.act(None, obs[None], 0, mem)
        ...         out.append(round(u.item(), 1))
        ...     return out
        >>> forces(LQRSlidingMode(sys, **SMC_TUNED, v_filter=0.0))
        [-11.6, 11.6, -11.6, 11.6]
        >>> forces(LQRSlidingMode(sys, **SMC_TUNED, v_filter=0.15))
        [-11.6, -5.8, -7.2, -2.5]
    """

    def __init__(self, system: CartPole, q: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
                 r: float = 1.0, clip_dist: float = math.inf, clip_speed: float = math.inf,
                 smc_gain: float = 30.0, dead_zone: float = 0.1, ramp: float = 0.6,
                 kp: float = 0.0, kv: float = 0.0, v_filter: float = 0.0) -> None:
        super().__init__(system, q, r, clip_dist, clip_speed)
        if not 0 <= dead_zone < ramp:
            raise ValueError(f"LQRSlidingMode: need 0 <= dead_zone < ramp, got {dead_zone}, {ramp}")
        if not v_filter >= 0:
            raise ValueError(f"LQRSlidingMode: need v_filter >= 0 (seconds), got {v_filter}")
        self.smc_gain, self.dead_zone, self.ramp, self.kp, self.kv = smc_gain, dead_zone, ramp, kp, kv
        # The discrete low-pass's weight on each new sample (1: no filter).
        self.blend = system.dt / (v_filter + system.dt)

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: torch.Tensor | None):
        # The memory is the filtered target velocity [B]; it starts at the first observation.
        v_target = obs[:, 4] if memory is None else torch.lerp(memory, obs[:, 4], self.blend)
        obs = torch.cat((obs[:, :4], v_target[:, None]), dim=-1)
        dist, v, theta, omega = obs[:, :4].unbind(-1)
        sigma = theta + omega
        level = ((sigma.abs() - self.dead_zone) / (self.ramp - self.dead_zone)).clamp(0.0, 1.0)
        u = (self.feedback(obs) + self.smc_gain * torch.sign(sigma) * level
             + self.kp * dist + self.kv * (v - v_target))
        return self.system.defender_action.clip(u[:, None]), v_target


#: ``lqr_pos``'s weights (a :class:`PositionLQR`): the best of a grid scored on the tuning's
#: 16 worst cases and on the states the evaluation's search falsifies (docs/cartpole.md).
POS_Q: tuple[float, float, float, float] = (10.0, 1.0, 1000.0, 1.0)
POS_R: float = 0.01
#: The friction [N s/m] the residual defender's prior is designed at (:meth:`CartPole.defender_prior`).
PRIOR_FRICTION = 0.5
#: Weights of the VIABLE certificate's witness (an LQR that ignores the target's velocity): the
#: best of a grid of LQR tunings at 0.5 and 0.75 m/s (docs/cartpole.md, "Certification").
WITNESS_Q: tuple[float, float, float, float] = (10.0, 1.0, 1000.0, 10.0)
WITNESS_R: float = 0.1
#: ``(V_b, W_b, F_b)``: bounds on ``|v|``, ``|omega|`` and ``|f|`` the certificate assumes and
#: then verifies; a state is VIABLE if one of them closes the induction.
WITNESS_ASSUMPTIONS: tuple[tuple[float, float, float], ...] = ((1.5, 1.5, 10.0), (2.0, 2.0, 15.0),
                                                                (2.5, 3.0, 30.0))


class PositionLQR(Controller):
    """LQR on the distance and the cart's own velocity: ``f = -K (x - target, v, theta, omega)``.

    It does not use the target's velocity, which an attacker can flip every step (a law that
    reacts to it chatters), and has no saturation; the force is clipped to the box. ``K`` is
    the LQR gain of the linearisation (friction ``mu_max / 2``) for ``Q = diag(q)``, ``R = r``.
    With the default weights (:data:`WITNESS_Q`, :data:`WITNESS_R`) it is the witness of the
    VIABLE certificate (:meth:`CartPole.viable` proves, per state, that its force stays inside
    the box); with :data:`POS_Q`, :data:`POS_R` the baseline ``lqr_pos``.

    Example:
        >>> sys = CartPole()
        >>> [round(float(k), 2) for k in PositionLQR.gains(sys)]
        [-4.75, -8.36, -74.17, -11.73, 0.0]
        >>> [round(float(k), 2) for k in PositionLQR.gains(sys, POS_Q, POS_R)]
        [-10.57, -17.22, -139.35, -17.27, 0.0]
    """

    def __init__(self, system: CartPole, q: tuple[float, float, float, float] = WITNESS_Q,
                 r: float = WITNESS_R) -> None:
        self.system, self.K = system, torch.as_tensor(self.gains(system, q, r))

    @staticmethod
    def gains(system: CartPole, q: tuple[float, float, float, float] = WITNESS_Q,
              r: float = WITNESS_R) -> np.ndarray:
        """``k [5]`` with ``f = -k . (x - target, v, theta, omega, v_target)`` (the last is 0)."""
        return np.append(system.lqr_gain(q, r), 0.0)

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> None:
        return None

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: None):
        return self.system.defender_action.clip(-(obs @ self.K.to(obs))[:, None]), None


# --- scripted environments ---------------------------------------------------------------------


#: Half period [s] of the scripted reversals: the study's worst for the tuned baselines
#: (docs/cartpole.md, "Target speed").
REVERSAL_HALF_PERIOD = 2.0


def target_profiles(system: CartPole) -> dict[str, dict[str, Profile]]:
    """The scripted environments' friction and target-velocity profiles, by name.

    With ``V = target_speed`` and ``M = mu_max``:

    ================== =======================================================================
    name               friction ``mu`` / target velocity
    ================== =======================================================================
    ``still``          0 / 0: a still target, no friction
    ``pulse``          ``M (1 + sin(2 pi t / 3)) / 2`` / ``V sin(2 pi t / 4)`` (the paper's pulse)
    ``random``         smooth random curves (3 sinusoids of 0.05-0.5 Hz each), drawn per rollout
    ``reversals``      ``M`` / ``+-V``, reversing every ``REVERSAL_HALF_PERIOD`` s
    ``reversals_free`` 0 / the same reversals
    ================== =======================================================================

    Example:
        >>> sys = CartPole()
        >>> target_profiles(sys)["reversals"]["v_target"].sequence(100, 0.05, -1.0, 1.0)[[0, 39, 40, 80]].tolist()
        [1.0, 1.0, -1.0, 1.0]
    """
    p = system.params
    V, M = p.target_speed, p.mu_max
    reversal = bang_bang(REVERSAL_HALF_PERIOD)
    return {
        "still": {"mu": constant(0.0), "v_target": constant(0.0)},
        "pulse": {"mu": sine(M / 2, 3.0), "v_target": sine(V, 4.0)},
        "random": {"mu": smooth_random(3, amplitude=(0.05 * M, 0.25 * M)),
                   "v_target": smooth_random(3, amplitude=(0.1 * V, 0.5 * V))},
        "reversals": {"mu": constant("high"), "v_target": reversal},
        "reversals_free": {"mu": constant(0.0), "v_target": reversal},
    }


class Runaway(Environment):
    """The target runs off at full speed, away from where the cart is heading, with full friction.

    The direction is chosen once, at ``reset``, from the initial state (``-sign(v + l omega)``,
    the pole's momentum: the harder way to follow), and held: like every scripted environment it
    is the same for every controller from a given initial state.

    Example:
        >>> sys = CartPole()
        >>> s = torch.tensor([[0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
        >>> env = Runaway(sys)
        >>> env.act(s, sys.observe_attacker(s), 0, env.reset(s))[0].tolist()
        [[1.0, -1.0]]
    """

    def __init__(self, system: CartPole) -> None:
        self.system = system

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """The action ``[B, 2]`` held over the rollout (the memory)."""
        p = self.system.params
        heading = torch.sign(state[:, 1] + p.length * state[:, 3])
        direction = torch.where(heading == 0, -torch.ones_like(heading), -heading)
        return torch.stack((torch.full_like(direction, p.mu_max), p.target_speed * direction), dim=-1)

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: torch.Tensor):
        return memory, memory
