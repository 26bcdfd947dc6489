"""Reachability of a chain of followers behind a fixed leader: a linear program with a safe bound.

A platoon's followers ``1 .. m`` (car ``i`` behind car ``i - 1``, car 0 the leader) are cars of
:class:`stl_adversarial_plugins._vehicle.CarModel`. Take the leader's trajectory as *fixed* (an
open-loop acceleration profile) and let the followers cooperate with full knowledge of it. Is
there a joint follower behaviour that keeps every gap ``x_{i-1}[k] - x_i[k]`` in
``[gap_min, gap_max]`` at every sample ``k = 1 .. K``?

With each follower's next speed as its decision variable (``_vehicle``'s module docstring: the
speeds reachable in one step are exactly ``[max(0, v - beta), min(v_max, v + alpha)]``, and every
value in between is reached by some admissible acceleration), the discrete model is *linear*::

    0 <= v_i[k] <= v_max,   v_i[k-1] - beta <= v_i[k] <= v_i[k-1] + alpha,
    x_i[k] = x_i[k-1] + dt (v_i[k-1] + v_i[k]) / 2,

because ``max(0, v - beta) <= w`` is ``w >= 0 and w >= v - beta`` (and the same for the upper
bound). So the smallest achievable worst band violation::

    t* = min over follower trajectories of max over (i, k) of
         max(gap_min - d_i[k], d_i[k] - gap_max, 0)

is the optimum of one linear program (minimise ``t`` subject to the model and
``gap_min - t <= d_i[k] <= gap_max + t``), solved by HiGHS (``scipy.optimize.linprog``).

A solver's "infeasible" or its optimum is a floating-point claim, so it is never trusted as such:
:func:`chain_violation` returns a *rigorous* lower bound on ``t*`` from the solver's dual
values by weak duality with bounded variables (Neumaier and Shcherbina, "Safe bounds in linear and
mixed-integer linear programming", Math. Program. 99, 2004): for the problem
``min c.x`` s.t. ``A_ub x <= b_ub``, ``A_eq x = b_eq``, ``l <= x <= u`` and *any* ``lam >= 0``
and ``mu``, every feasible ``x`` has::

    c.x >= c.x + lam.(A_ub x - b_ub) + mu.(A_eq x - b_eq) = r.x - lam.b_ub - mu.b_eq
        >= sum_j min(r_j l_j, r_j u_j) - lam.b_ub - mu.b_eq,     r = c + A_ub' lam + A_eq' mu

whatever ``lam`` and ``mu`` are (the solver's duals only make the bound tight). The bound is
evaluated in float64 with an explicit allowance for its own round-off (:data:`_ROUNDOFF`). If it
is above ``tol``, *every* joint follower behaviour leaves the band by more than ``tol`` against
that leader: the state is lost, even for followers that know the leader's whole future.

Example:
    >>> import numpy as np
    >>> from stl_adversarial_plugins._vehicle import CarModel, run_accelerations
    >>> car, dt, K = CarModel(), 0.05, 200
    >>> x0, _ = run_accelerations(np.array([8.0]), np.array([20.0]), np.full(K, 5.0), car, dt)
    >>> far, _ = chain_violation(x0[0], np.array([4.0, 0.0]), np.array([15.0, 15.0]), car, dt, 2, 10)
    >>> near, speeds = chain_violation(x0[0], np.array([4.0, 0.0]), np.array([20.0, 20.0]), car, dt, 2, 10)
    >>> bool(far > 1.0), near, speeds.shape  # 5 m/s slower behind full throttle: lost; matched: not
    (True, 0.0, (2, 200))
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import csr_matrix

from ._vehicle import CarModel

__all__ = ["chain_violation"]

# Relative allowance for the round-off of the bound itself: every term of the safe bound is a
# product or a short sum (at most 4 nonzeros per column of A), each rounded to within a few
# machine epsilons of its exact value; 1e-12 of the magnitudes involved is a wide margin.
_ROUNDOFF = 1e-12


@lru_cache(maxsize=16)
def _matrices(m: int, steps: int, dt: float, alpha: float, beta: float):
    """The constraint matrices for ``m`` followers and ``steps`` steps (they do not depend on the
    state or the leader; only the right-hand sides do).

    Variables, in order: ``v[i, k]`` (``m * steps``, ``k = 1 .. steps``), ``x[i, k]`` (same),
    ``t``. Rows of ``A_ub``: speed rises ``v[i,k] - v[i,k-1] <= alpha``, speed falls
    ``v[i,k-1] - v[i,k] <= beta``, gap tops ``x[i-1,k] - x[i,k] - t <= gap_max`` and gap bottoms
    ``x[i,k] - x[i-1,k] - t <= -gap_min`` (for ``i = 1`` the leader's ``x[0, k]`` moves to the right
    side; for ``k = 1`` the initial speed does). Rows of ``A_eq``: the trapezoid position update.
    """
    n = m * steps
    t = 2 * n

    def v(i, k):  # follower i in 0..m-1, sample k in 1..steps
        return i * steps + (k - 1)

    def x(i, k):
        return n + i * steps + (k - 1)

    rows, cols, vals = [], [], []
    r = 0

    def add(entries):
        nonlocal r
        for c, a in entries:
            rows.append(r)
            cols.append(c)
            vals.append(a)
        r += 1

    for sign in (1.0, -1.0):  # rises, then falls
        for i in range(m):
            for k in range(1, steps + 1):
                add([(v(i, k), sign)] + ([(v(i, k - 1), -sign)] if k > 1 else []))
    for sign in (1.0, -1.0):  # tops (d - t <= gap_max), then bottoms (-d - t <= -gap_min)
        for i in range(m):
            for k in range(1, steps + 1):
                add([(x(i, k), -sign), (t, -1.0)] + ([(x(i - 1, k), sign)] if i > 0 else []))
    a_ub = csr_matrix((vals, (rows, cols)), shape=(r, t + 1))
    rows, cols, vals = [], [], []
    r = 0
    for i in range(m):
        for k in range(1, steps + 1):
            # x[i,k] - x[i,k-1] - dt/2 (v[i,k-1] + v[i,k]) = 0 (known k - 1 = 0 terms move right)
            add([(x(i, k), 1.0), (v(i, k), -dt / 2)]
                + ([(x(i, k - 1), -1.0), (v(i, k - 1), -dt / 2)] if k > 1 else []))
    a_eq = csr_matrix((vals, (rows, cols)), shape=(r, t + 1))
    return a_ub, a_eq


def chain_violation(
    x_leader: np.ndarray,
    x0: np.ndarray,
    v0: np.ndarray,
    car: CarModel,
    dt: float,
    gap_min: float,
    gap_max: float,
) -> tuple[float, np.ndarray | None]:
    """A rigorous lower bound on the smallest worst gap violation ``t*`` that any joint behaviour
    of ``m`` followers achieves behind a fixed leader (module docstring), and the solver's best
    follower speeds.

    Args:
        x_leader: the leader's positions ``[K + 1]`` (sample 0 included), e.g. from
            :func:`stl_adversarial_plugins._vehicle.run_accelerations`.
        x0, v0: the followers' initial positions and speeds ``[m]``, car 1 first.
        car: every follower's limits; dt: step length [s].
        gap_min, gap_max: the band every gap must stay in at samples ``1 .. K`` (sample 0 is the
            caller's to check).

    Returns:
        ``(bound, speeds)``: ``bound <= t*`` (0.0 when the solver finds that the band can be kept,
        or fails), which above a tolerance proves that every joint follower behaviour leaves the
        band by more than it; ``speeds [m, K]``, the followers' speeds at samples ``1 .. K`` of the
        solver's optimum (``None`` if it failed): replayed through the car model they achieve
        about ``t*``, which the tests use to check that the program is the simulator.
    """
    x_leader = np.asarray(x_leader, dtype=np.float64)
    x0, v0 = np.asarray(x0, dtype=np.float64), np.asarray(v0, dtype=np.float64)
    m, steps = x0.shape[0], x_leader.shape[0] - 1
    alpha, beta = car.rate_limits(dt)
    a_ub, a_eq = _matrices(m, steps, float(dt), float(alpha), float(beta))
    n = m * steps
    first = np.arange(m) * steps  # the k = 1 entries of each follower
    b_rise, b_fall = np.full(n, alpha), np.full(n, beta)
    b_rise[first] += v0
    b_fall[first] -= v0
    b_top, b_bottom = np.full(n, float(gap_max)), np.full(n, -float(gap_min))
    b_top[:steps] -= x_leader[1:]
    b_bottom[:steps] += x_leader[1:]
    b_ub = np.concatenate((b_rise, b_fall, b_top, b_bottom))
    b_eq = np.zeros(n)
    b_eq[first] = x0 + dt / 2 * v0
    # Bounds of every variable (finite, for the safe bound): speeds in [0, v_max], positions
    # between standing still and top speed throughout, t in [0, the largest possible violation].
    k = np.tile(np.arange(1, steps + 1), m)
    x_start = np.repeat(x0, steps)
    reach = np.repeat(x0, steps) + car.v_max * dt * k
    t_max = float(np.max(np.abs(x_leader)) + np.max(np.abs(x0)) + car.v_max * dt * steps
                  + abs(gap_min) + abs(gap_max))
    lower = np.concatenate((np.zeros(n), x_start, [0.0]))
    upper = np.concatenate((np.full(n, car.v_max), reach, [t_max]))
    c = np.zeros(2 * n + 1)
    c[-1] = 1.0
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq,
                  bounds=np.stack((lower, upper), axis=1), method="highs")
    if res.status != 0 or res.ineqlin is None or res.eqlin is None:
        return 0.0, None
    lam = np.maximum(-np.asarray(res.ineqlin.marginals), 0.0)
    mu = -np.asarray(res.eqlin.marginals)
    r = c + a_ub.T @ lam + a_eq.T @ mu
    terms = np.minimum(r * lower, r * upper)
    bound = float(np.sum(terms) - lam @ b_ub - mu @ b_eq)
    size = (np.abs(a_ub).T @ lam + np.abs(a_eq).T @ np.abs(mu) + np.abs(c)) @ np.maximum(
        np.abs(lower), np.abs(upper)) + np.abs(lam) @ np.abs(b_ub) + np.abs(mu) @ np.abs(b_eq)
    return max(0.0, bound - _ROUNDOFF * float(size)), res.x[:n].reshape(m, steps)
