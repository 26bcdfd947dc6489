"""The cart-pole plugin: dynamics, bounds, target, baselines, certification, training."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from adversarial.adaptation import adaptation_horizon
from adversarial.checks import check_system
from adversarial.config import resolve_config
from adversarial.errors import ConfigError
from adversarial.evaluation import evaluate
from adversarial.policies import Defender
from adversarial.rollout import rollout
from adversarial.system import Controller, Environment, Verdict
from adversarial.training import Trainer
from stl.spec import load_spec
from stl_adversarial_plugins.cartpole import (
    SMC_TUNED,
    SPEC_PATH,
    TRAIN_OFFSET,
    TRAIN_WIDEN,
    CartPole,
    CartPoleParams,
    LQRSlidingMode,
    LQRTracking,
    PositionLQR,
    Runaway,
    _constants,
    _step,
    dare_gain,
    linearise,
    target_profiles,
)

F64 = torch.float64


@pytest.fixture(scope="module")
def system() -> CartPole:
    return CartPole()


def _state(x=0.0, v=0.0, theta=0.0, omega=0.0, target=0.0) -> torch.Tensor:
    return torch.tensor([[x, v, theta, omega, target, 0.0, 0.0, 0.0]], dtype=F64)


def _act(force: float, mu: float = 0.0, v_target: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.tensor([[force]], dtype=F64), torch.tensor([[mu, v_target]], dtype=F64)


class _Force(Controller):
    """A fixed force, or a seeded random bang-bang force (``value=None``)."""

    def __init__(self, value: float | None, seed: int = 0, system: CartPole | None = None) -> None:
        self.value, self.seed, self.system = value, seed, system

    def reset(self, state, generator=None):
        return torch.Generator().manual_seed(self.seed)

    def act(self, state, obs, step, memory):
        if self.value is not None:
            return state.new_full((state.shape[0], 1), self.value), memory
        fmax = self.system.params.force_max
        u = (2 * torch.rand(state.shape[0], 1, generator=memory, dtype=state.dtype) - 1) * fmax
        return u, memory


class _Constant(Environment):
    def __init__(self, mu: float, v_target: float) -> None:
        self.u = (mu, v_target)

    def reset(self, state, generator=None):
        return None

    def act(self, state, obs, step, memory):
        return state.new_tensor(self.u).expand(state.shape[0], 2).clone(), None


def _satisfied(system: CartPole, run) -> torch.Tensor:
    sig = system.signal_values(run.states)
    return ((sig["theta"].abs() < 0.2) & (sig["dist"].abs() < 2.0)).all(dim=1)


# --- protocol and parameters ----------------------------------------------------------------


@pytest.mark.parametrize("params", [{}, {"integrator": "rk4"}, {"target_speed": 5.0}])
def test_conforms_to_the_protocol(params) -> None:
    check_system(CartPole(params))


def test_parameters_are_validated() -> None:
    with pytest.raises(ConfigError, match="mass"):
        CartPole({"mass": 2.0})
    with pytest.raises(ConfigError, match="integrator"):
        CartPole({"integrator": "leapfrog"})
    with pytest.raises(ConfigError, match="target_speed"):
        CartPole({"target_speed": -1.0})
    with pytest.raises(ConfigError, match="dt"):
        CartPole(dt=0.0)
    assert CartPole({"target_speed": "2.5"}).params.target_speed == 2.5
    assert CartPole(CartPoleParams(target_speed=5.0)).attacker_action.high == (1.0, 5.0)


def test_default_spec_names_the_plugins_signals(system: CartPole) -> None:
    spec = load_spec(SPEC_PATH)
    spec.check_signals(system.signal_names())
    assert [r.name for r in spec.requirements] == ["angle", "distance"]
    assert [r.weight for r in spec.requirements] == pytest.approx([0.6, 0.4])


def test_sampling_is_seeded_and_in_range(system: CartPole) -> None:
    a = system.sample_initial(2000, torch.Generator().manual_seed(3), "test", F64)
    b = system.sample_initial(2000, torch.Generator().manual_seed(3), "test", F64)
    assert torch.equal(a, b)
    half = torch.tensor([1.0, 1.0, 0.1, 1.0])
    assert (a[:, :4].abs() <= half).all() and (a[:, :4].abs() > 0.9 * half).any(dim=0).all()
    offset = a[:, 4] - a[:, 0]
    assert offset.abs().max() <= 0.5 and offset.abs().max() > 0.45
    assert (a[:, 5:] == 0).all()
    # Train: half the paper's box widened by TRAIN_WIDEN in (v, theta, omega), half mid-chase
    # (the target moving, the cart near its speed).
    t = system.sample_initial(4000, torch.Generator().manual_seed(3), "train", F64)
    chase = t[:, 5] != 0
    assert 0.45 < chase.double().mean() < 0.55
    paper = t[~chase]
    wv, wth, wom = TRAIN_WIDEN
    assert (paper[:, 1].abs() <= wv).all() and (paper[:, 1].abs() > 0.95 * wv).any()
    assert ((paper[:, 4] - paper[:, 0]).abs() <= 0.5).all()
    assert (t[:, 5].abs() <= system.params.target_speed).all()
    assert ((t[chase, 1] - t[chase, 5]).abs() <= wv).all()
    assert ((t[:, 4] - t[:, 0]).abs() <= TRAIN_OFFSET).all() and (t[:, 4] - t[:, 0]).abs().max() > 1.4
    assert (t[:, 2].abs() <= 0.1 * wth).all() and (t[:, 2].abs() > 0.095 * wth).any()
    assert (t[:, 3].abs() <= wom).all() and (t[:, 3].abs() > 0.95 * wom).any() and (t[:, 6:] == 0).all()
    with pytest.raises(ValueError, match="split"):
        system.sample_initial(3, torch.Generator(), "validation")


# --- dynamics --------------------------------------------------------------------------------


def test_one_euler_step_by_hand(system: CartPole) -> None:
    theta, omega, v, force, mu = 0.1, 0.3, 0.4, 2.0, 0.7
    s = _state(x=1.0, v=v, theta=theta, omega=omega, target=0.5)
    u_a, u_e = _act(force, mu, -0.8)
    out = system.step(s, u_a, u_e, 0.0)[0].tolist()
    # The paper's equations, written out once more here.
    mc, mp, half, g, dt = 1.0, 0.1, 0.5, 9.81, 0.05
    acc = (force - mu * v + mp * half * omega**2 * math.sin(theta) - mp * g * math.cos(theta) * math.sin(theta)) / (
        mc + mp * math.sin(theta) ** 2)
    alpha = (g * math.sin(theta) - math.cos(theta) * acc) / half
    v1, om1 = v + dt * acc, omega + dt * alpha
    expected = [1.0 + dt * v1, v1, theta + dt * om1, om1, 0.5 - 0.8 * dt, -0.8, mu, force]
    assert out == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_actions_are_clamped_into_their_boxes(system: CartPole) -> None:
    s = _state()
    out = system.step(s, *_act(100.0, 3.0, -9.0), 0.0)[0]
    assert out[7] == 30.0 and out[6] == 1.0 and out[5] == -1.0


def _energy_and_momentum(p: CartPoleParams, s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    v, th, om = s[..., 1], s[..., 2], s[..., 3]
    m = p.m_cart + p.m_pole
    energy = (0.5 * m * v**2 + p.m_pole * p.length * v * om * torch.cos(th)
              + 0.5 * p.m_pole * p.length**2 * om**2 + p.m_pole * p.g * p.length * torch.cos(th))
    return energy, m * v + p.m_pole * p.length * om * torch.cos(th)


def test_rk4_conserves_energy_and_momentum_without_force_and_friction() -> None:
    sys = CartPole({"integrator": "rk4"}, dt=0.005)
    state = torch.cat([_state(v=0.3, theta=0.05, omega=0.4), _state(v=-0.2, theta=-0.1, omega=-0.5)])
    e0, p0 = _energy_and_momentum(sys.params, state)
    zero_a, zero_e = torch.zeros(2, 1, dtype=F64), torch.zeros(2, 2, dtype=F64)
    for i in range(80):  # 0.4 s: the pole falls far, but stays above the track
        state = sys.step(state, zero_a, zero_e, i * sys.dt)
    e1, p1 = _energy_and_momentum(sys.params, state)
    assert (state[:, 2].abs() > 0.3).all() and (state[:, 2].abs() < 1.5).all()
    assert torch.allclose(e1, e0, atol=1e-9, rtol=0) and torch.allclose(p1, p0, atol=1e-9, rtol=0)


def test_friction_dissipates_energy() -> None:
    sys = CartPole({"integrator": "rk4"}, dt=0.005)
    state = _state(v=1.0)
    e0, _ = _energy_and_momentum(sys.params, state)
    for i in range(40):
        state = sys.step(state, *_act(0.0, 1.0, 0.0), i * sys.dt)
    e1, _ = _energy_and_momentum(sys.params, state)
    assert e1 < e0 - 0.05


def test_euler_converges_to_rk4() -> None:
    """Both schemes integrate the same equations: halving dt halves Euler's gap to a fine RK4."""
    s0 = torch.cat([_state(v=0.5, theta=0.08, omega=0.6)] * 1)

    def run(integrator: str, dt: float) -> torch.Tensor:
        sys, state = CartPole({"integrator": integrator}, dt=dt), s0
        for i in range(round(0.5 / dt)):
            state = sys.step(state, *_act(3.0, 0.5, 0.0), i * dt)
        return state[0, :4]

    fine = run("rk4", 0.001)
    errors = [float((run("euler", dt) - fine).abs().max()) for dt in (0.01, 0.005, 0.0025)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.2)
    assert float((run("rk4", 0.05) - fine).abs().max()) < errors[2]


def test_speed_limit_is_an_impulse_the_pole_feels(system: CartPole) -> None:
    s = _state(v=9.9, theta=0.0)
    out = system.step(s, *_act(30.0), 0.0)[0]
    assert out[1] == 10.0
    # The pole saw the acceleration the cart really had, (10 - 9.9) / dt, not the commanded one.
    assert out[3].item() == pytest.approx(-0.05 * (0.1 / 0.05) / 0.5, rel=1e-9)


def test_end_stop_halts_the_cart_and_the_target_stays_on_the_track(system: CartPole) -> None:
    s = torch.tensor([[29.99, 2.0, 0.0, 0.0, 29.99, 0.0, 0.0, 0.0]], dtype=F64)
    out = system.step(s, *_act(0.0, 0.0, 1.0), 0.0)[0]
    assert out[0] == 30.0 and out[1] == 0.0 and out[4] == 30.0
    assert out[3] > 3.0  # the sudden stop throws the pole forwards


def test_a_fallen_pole_stays_fallen_and_violates(system: CartPole) -> None:
    state = _state(theta=1.4, omega=3.0)
    for i in range(30):
        state = system.step(state, *_act(-30.0 if i % 2 else 30.0, 0.0, 0.0), i * system.dt)
        if i >= 2:
            assert state[0, 2] == 1.5 and state[0, 3] == 0.0
    spec = load_spec(SPEC_PATH)
    traj = torch.cat([_state(theta=1.4, omega=3.0), state])[None]
    signals = {k: v.numpy() for k, v in system.signal_values(traj).items()}
    angle = next(r for r in spec.requirements if r.name == "angle")
    assert angle.formula.robustness(signals, dt=system.dt)[0, -1] < 0


def test_a_row_at_an_end_or_fallen_leaves_the_others_alone(system: CartPole) -> None:
    # The end-stop and fallen-pole updates run only when some row needs them: each row of a
    # mixed batch steps as it does alone.
    rows = [_state(x=29.99, v=2.0, target=29.99), _state(theta=1.45, omega=3.0),
            _state(v=0.3, theta=0.05, omega=-0.2, target=0.4), _state(v=0.5, target=-29.99)]
    u_a = torch.tensor([[10.0], [-30.0], [5.0], [5.0]], dtype=F64)
    u_e = torch.tensor([[0.2, 1.0]] * 3 + [[0.2, -1.0]], dtype=F64)
    together = system.step(torch.cat(rows), u_a, u_e, 0.0)
    for i, row in enumerate(rows):
        assert torch.equal(together[i], system.step(row, u_a[i:i + 1], u_e[i:i + 1], 0.0)[0])
    assert together[0, 0] == 30.0 and together[1, 2] == 1.5 and abs(together[2, 2]) < 0.1
    # Only the target at its end: it stops there, the cart (far from its stops) moves on.
    assert together[3, 4] == -30.0 and together[3, 1] > 0.5


def test_observations_and_their_scales(system: CartPole) -> None:
    s = torch.tensor([[1.5, -0.4, 0.12, 0.8, -0.25, 0.9, 0.3, 12.0]], dtype=F64)
    dist, v, theta, omega, v_target, mu = 1.75, -0.4, 0.12, 0.8, 0.9, 0.3
    assert system.observe_defender(s)[0].tolist() == [dist, v, theta, omega, v_target]
    assert system.observe_attacker(s)[0].tolist() == [dist, v, theta, omega, v_target, mu]
    assert system.observe_defender(s[None]).shape == (1, 1, 5)  # any leading dimensions
    expected = [dist / 2.0, v / 2.0, theta / 0.2, omega / 2.0, v_target / 1.0, (mu - 0.5) / 0.5]
    assert system.normalise_attacker_obs(system.observe_attacker(s))[0].tolist() == pytest.approx(
        expected, rel=1e-12)
    assert system.normalise_defender_obs(system.observe_defender(s))[0].tolist() == pytest.approx(
        expected[:5], rel=1e-12)


def test_the_target_integrates_its_own_velocity(system: CartPole) -> None:
    initial = system.sample_initial(20, torch.Generator().manual_seed(1), "test", F64)
    run = rollout(system, _Force(30.0), _Constant(0.3, -0.7), initial, 40)
    expected = initial[:, 4:5] - 0.7 * 0.05 * torch.arange(41, dtype=F64)
    assert torch.allclose(run.states[:, :, 4], expected, atol=1e-12)
    # The cart ran off at full force; the target did not follow it.
    assert (system.signal_values(run.states)["dist"][:, -1] > 2).all()


def test_gradients_reach_both_players_actions(system: CartPole) -> None:
    s = system.sample_initial(5, torch.Generator().manual_seed(2), "train", F64)
    u_a = torch.zeros(5, 1, dtype=F64, requires_grad=True)
    u_e = torch.tensor([[0.5, 0.2]] * 5, dtype=F64, requires_grad=True)
    state = s
    for i in range(5):
        state = system.step(state, u_a, u_e, i * 0.05)
    sig = system.signal_values(state[:, None])
    (sig["dist"].sum() + sig["theta"].sum()).backward()
    assert (u_a.grad.abs() > 0).all() and (u_e.grad.abs() > 0).all()


def _mixed_rows(n: int, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """States and actions that visit every branch of the step: end stops (the cart's, the
    target's), the speed limit, falling and fallen poles, actions outside their boxes."""
    g = torch.Generator().manual_seed(7)
    s = torch.zeros(n, 8, dtype=dtype)
    for i, scale in enumerate((10.0, 4.0, 0.6, 3.0)):
        s[:, i] = torch.randn(n, generator=g, dtype=dtype) * scale
    s[:, 4] = s[:, 0] + torch.randn(n, generator=g, dtype=dtype)
    s[:6, 0] = torch.tensor([29.99, -29.99, 29.9, 30.0, -30.0, 5.0], dtype=dtype)
    s[:6, 1] = torch.tensor([9.9, -9.9, 5.0, 1.0, -1.0, 9.99], dtype=dtype)
    s[6:10, 2] = torch.tensor([1.49, -1.5, 1.6, 1.45], dtype=dtype)
    s[10:12, 4] = torch.tensor([29.99, -29.98], dtype=dtype)
    u_a = torch.randn(n, 1, generator=g, dtype=dtype) * 20  # beyond +-30 N in a few rows
    u_e = torch.stack((torch.rand(n, generator=g, dtype=dtype), torch.randn(n, generator=g, dtype=dtype)), -1)
    return s, u_a, u_e


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_the_steps_gradient_is_autograds_through_the_same_step(integrator: str) -> None:
    # The Euler step is one autograd node with a hand-written adjoint (plugins/cartpole.py,
    # _EulerStep); its gradient must be autograd's through the plain-op step, on every branch.
    system = CartPole(CartPoleParams(integrator=integrator))
    k = _constants(system.params, system.dt, F64, torch.device("cpu"))
    inputs = [t.requires_grad_() for t in _mixed_rows(64, F64)]
    weights = torch.randn(64, 8, generator=torch.Generator().manual_seed(8), dtype=F64)
    fused = system.step(*inputs, 0.0)
    plain = _step(system.params, k, system.dt, *inputs)[0]
    assert torch.equal(fused, plain)
    for a, b in zip(torch.autograd.grad((fused * weights).sum(), inputs),
                    torch.autograd.grad((plain * weights).sum(), inputs)):
        assert torch.allclose(a, b, rtol=1e-12, atol=1e-12)
    with torch.no_grad():  # without autograd the clamps are plain: the same values up to rounding
        assert torch.allclose(system.step(*inputs, 0.0), plain, rtol=1e-14, atol=1e-13)


def test_the_euler_adjoint_passes_gradcheck_and_a_long_chain(system: CartPole) -> None:
    # Away from every kink (clamps, end stops, a lying pole), where finite differences hold.
    s = system.sample_initial(4, torch.Generator().manual_seed(9), "train", F64)
    smooth = [s, torch.tensor([[12.0], [-3.0], [25.0], [0.5]], dtype=F64),
              torch.tensor([[0.2, 0.5], [0.9, -0.9], [0.05, 0.1], [0.5, 0.0]], dtype=F64)]
    smooth = [t.requires_grad_() for t in smooth]
    assert torch.autograd.gradcheck(lambda *x: system.step(*x, 0.0), smooth)
    # Through 30 steps of a float32 batch: the same gradient as autograd, to float32 accuracy.
    k = _constants(system.params, system.dt, torch.float32, torch.device("cpu"))
    start, u_a, u_e = (t.float().requires_grad_() for t in _mixed_rows(64, F64))
    grads = []
    for step in (lambda x: system.step(x, u_a, u_e, 0.0), lambda x: _step(system.params, k, system.dt, x, u_a, u_e)[0]):
        x = start
        for _ in range(30):
            x = step(x)
        grads.append(torch.autograd.grad(system.signal_values(x)["theta"].sum() + x[:, 0].sum(),
                                         (start, u_a, u_e)))
    for a, b in zip(*grads):
        assert torch.allclose(a, b, rtol=1e-4, atol=1e-4 * float(b.abs().max()))


# --- baselines and scripted environments ---------------------------------------------------


def test_lqr_gain_is_the_riccati_fixed_point_and_stabilises(system: CartPole) -> None:
    A, B = linearise(system.params, system.dt, 0.5)
    Q, R = np.diag([1.0, 3.0, 1000.0, 1.0]), np.array([[0.1]])
    K = dare_gain(A, B, Q, R)
    # Check K against the Riccati equation solved independently (iterate the closed loop cost).
    A_cl = A - B @ K
    assert max(abs(np.linalg.eigvals(A_cl))) < 1
    P = Q + K.T @ R @ K
    for _ in range(5000):
        P = Q + K.T @ R @ K + A_cl.T @ P @ A_cl
    K_again = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    assert np.allclose(K, K_again, rtol=1e-6)
    with pytest.raises(ValueError):
        dare_gain(np.array([[2.0]]), np.array([[0.0]]), np.eye(1), np.eye(1))


@pytest.mark.parametrize("name", ["lqr", "lqr_smc", "lqr_pos"])
def test_baselines_balance_and_track_a_still_target(system: CartPole, test_states, name) -> None:
    run = rollout(system, system.baselines()[name], system.scripted_environments()["still"], test_states, 200)
    assert _satisfied(system, run).double().mean() > 0.97
    end = run.states[:, -1]
    assert end[:, 2].abs().max() < 0.01 and (end[:, 0] - end[:, 4]).abs().max() < 0.05


def test_baselines_are_the_documented_controllers(system: CartPole) -> None:
    base = system.baselines()
    assert isinstance(base["lqr"], LQRTracking) and isinstance(base["lqr_smc"], LQRSlidingMode)
    assert isinstance(base["lqr_pos"], PositionLQR)
    # lqr_pos ignores the target's velocity: flipping it changes nothing.
    s = torch.tensor([[0.3, 0.5, 0.05, -0.2, 0.0, 1.0, 0.4, 0.0]], dtype=F64)
    flipped = s.clone()
    flipped[:, 5] = -1.0
    forces = [base["lqr_pos"].act(x, system.observe_defender(x), 0, None)[0] for x in (s, flipped)]
    assert forces[0].item() == forces[1].item() != 0.0


def test_the_residual_defenders_prior_is_lqr_pos(system: CartPole, test_states) -> None:
    """Untrained, a ``defender_residual`` defender plays lqr_pos's law, saturated by a tanh."""
    defender = Defender(system, (8,), generator=torch.Generator().manual_seed(0), dtype=F64, residual=True)
    obs = system.observe_defender(test_states)
    lqr_pos = system.baselines()["lqr_pos"].act(test_states, obs, 0, None)[0]
    with torch.no_grad():
        u = defender(obs)
    small = lqr_pos.abs() < 3.0  # where tanh is nearly linear: within 0.4 %
    assert small.sum() > 10
    torch.testing.assert_close(u[small], lqr_pos[small], rtol=4e-3, atol=1e-9)
    assert torch.equal(torch.sign(u), torch.sign(lqr_pos)) and u.abs().max() < system.params.force_max


def test_the_target_velocity_filter_smooths_flips_and_keeps_a_steady_target(system: CartPole, test_states) -> None:
    plain = LQRSlidingMode(system, **SMC_TUNED)
    filtered = LQRSlidingMode(system, **{**SMC_TUNED, "v_filter": 0.15})
    flips = _RandomBang(system, 3)
    spread = {}
    for name, ctrl in (("plain", plain), ("filtered", filtered)):
        run = rollout(system, ctrl, flips, test_states[:64], 60)
        spread[name] = run.u_a.diff(dim=1).abs().mean()
    assert spread["filtered"] < 0.8 * spread["plain"]
    # A steady target: the filter has settled, both laws act alike.
    still = system.scripted_environments()["still"]
    a, b = (rollout(system, c, still, test_states[:64], 100).states for c in (plain, filtered))
    torch.testing.assert_close(a, b)
    with pytest.raises(ValueError, match="v_filter >= 0"):
        LQRSlidingMode(system, v_filter=-0.1)


@pytest.mark.parametrize("name", [*target_profiles(CartPole()), "runaway"])
def test_scripted_environments_stay_in_their_box_and_are_seeded(system: CartPole, test_states, name) -> None:
    env = system.scripted_environments()[name]
    runs = [rollout(system, system.baselines()["lqr"], env, test_states, 100,
                    generator=torch.Generator().manual_seed(5)) for _ in range(2)]
    assert torch.equal(runs[0].u_e, runs[1].u_e)
    low, high = system.attacker_action.bounds(runs[0].u_e)
    assert ((runs[0].u_e >= low) & (runs[0].u_e <= high)).all()


def test_scripted_profiles_do_what_they_say(system: CartPole) -> None:
    s = system.sample_initial(4, torch.Generator().manual_seed(0), "test", F64)
    envs = system.scripted_environments()
    reversals = envs["reversals"]
    mem = reversals.reset(s)
    u = [reversals.act(s, None, k, mem)[0][0].tolist() for k in (0, 39, 40, 79, 80)]
    assert u == [[1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [1.0, -1.0], [1.0, 1.0]]
    runaway = envs["runaway"]
    assert isinstance(runaway, Runaway)
    u, _ = runaway.act(s, None, 0, runaway.reset(s))
    heading = torch.sign(s[:, 1] + 0.5 * s[:, 3])
    assert torch.equal(u[:, 1], -heading) and (u[:, 0] == 1.0).all()
    still = envs["still"]
    assert (still.act(s, None, 7, still.reset(s))[0] == 0).all()
    pulse = envs["pulse"]
    u, _ = pulse.act(s, None, 15, pulse.reset(s))  # t = 0.75 s
    assert u[0].tolist() == pytest.approx([0.5 * (1 + math.sin(math.pi / 2)), math.sin(2 * math.pi * 0.75 / 4)])


def test_the_target_speed_matters(test_states) -> None:
    """At the paper's 5 m/s the reversals defeat the tuned baseline from every state; at 1 m/s not."""
    fast, slow = CartPole({"target_speed": 5.0}), CartPole()
    for sys, bound in ((fast, 0.05), (slow, 0.8)):
        run = rollout(sys, sys.baselines()["lqr_smc"], sys.scripted_environments()["reversals"], test_states, 200)
        share = _satisfied(sys, run).double().mean().item()
        assert share < bound if sys is fast else share > bound


# --- certification ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fast() -> CartPole:
    """Twice the default target speed: many states are provably lost."""
    return CartPole({"target_speed": 2.0})


def test_certify_obvious_cases(system: CartPole, fast: CartPole) -> None:
    s = torch.cat([_state(), _state(x=0.0, v=1.0, theta=0.1, omega=1.0, target=-0.5),
                   _state(x=0.0, v=-1.0, theta=-0.1, omega=-1.0, target=0.5)])
    assert fast.certify(s, 200).tolist() == [0, Verdict.LOST, Verdict.LOST]
    assert (system.certify(s, 200) == 0).all()  # at 1 m/s even these can be followed, for all we know
    assert (CartPole({"target_speed": 2.0, "integrator": "rk4"}).certify(s, 200) == 0).all()
    assert (CartPole({"target_speed": 5.0}).certify(s, 200) == Verdict.LOST).all()  # even the cart at rest
    assert fast.certify(s[:0], 200).shape == (0,)


def test_the_pole_mass_lemma_holds_along_trajectories(system: CartPole) -> None:
    """p = v + l omega moves by at most B dt, and q = x + l theta by dt p[k+1], while |theta| < 0.2."""
    initial = system.sample_initial(200, torch.Generator().manual_seed(4), "train", F64)
    bound = torch.as_tensor(system.pole_mass_bound(initial[:, 3].numpy()))
    envs = list(system.scripted_environments().values())
    controllers = [*system.baselines().values(), _Force(None, 1, system), _Force(30.0)]
    half, dt = system.params.length, system.dt
    for ctrl in controllers:
        for env in envs:
            run = rollout(system, ctrl, env, initial, 60, generator=torch.Generator().manual_seed(6))
            x, v, th, om = run.states[..., 0], run.states[..., 1], run.states[..., 2], run.states[..., 3]
            p, q = v + half * om, x + half * th
            up = (th.abs() < 0.2).cumprod(dim=1).bool()       # the pole has stayed up so far
            ok = up[:, :-1] & up[:, 1:]
            dp = (p[:, 1:] - p[:, :-1]).abs()
            assert (dp[ok] <= bound[:, None].expand_as(dp)[ok] * dt * (1 + 1e-9)).all()
            assert torch.allclose((q[:, 1:] - q[:, :-1])[ok], (dt * p[:, 1:])[ok], atol=1e-12)


@pytest.mark.parametrize("speed", [2.0, 5.0])
def test_lost_states_defeat_every_controller_we_have(speed: float) -> None:
    system = CartPole({"target_speed": speed})
    initial = system.sample_initial(1000, torch.Generator().manual_seed(8), "test", F64)
    lost = system.certify(initial, 200) == Verdict.LOST
    assert lost.any()
    states = initial[lost]
    controllers = [*system.baselines().values(), _Force(None, 2, system), _Force(0.0),
                   LQRTracking(system, q=(100.0, 10.0, 100.0, 1.0), r=0.01),
                   LQRSlidingMode(system, q=(10.0, 10.0, 1000.0, 1.0), r=0.1, clip_dist=2.0, clip_speed=2.0)]
    for ctrl in controllers:
        both = [_satisfied(system, rollout(system, ctrl, _Constant(0.0, u), states, 200)) for u in (speed, -speed)]
        assert not (both[0] & both[1]).any()  # the proof's target (one of the two) defeats it


class _RandomBang(Environment):
    """Friction and target velocity at a random corner of the attacker's box, redrawn every step."""

    def __init__(self, system: CartPole, seed: int) -> None:
        self.system, self.seed = system, seed

    def reset(self, state, generator=None):
        return torch.Generator().manual_seed(self.seed)

    def act(self, state, obs, step, memory):
        p = self.system.params
        corner = torch.randint(0, 2, (state.shape[0], 2), generator=memory).to(state.dtype)
        return torch.stack((corner[:, 0] * p.mu_max, (2 * corner[:, 1] - 1) * p.target_speed), dim=-1), memory


@pytest.mark.parametrize("speed", [0.5, 0.75])
def test_viable_states_are_kept_by_the_witness_against_everything(speed: float) -> None:
    system = CartPole({"target_speed": speed})
    initial = system.sample_initial(1000, torch.Generator().manual_seed(8), "test", F64)
    codes = system.certify(initial, 200)
    viable = codes == Verdict.VIABLE
    assert viable.sum() > 500  # the proof is not vacuous at these speeds
    states = initial[viable][:200]
    witness = PositionLQR(system)
    envs = [*system.scripted_environments().values(), _RandomBang(system, 1), _RandomBang(system, 2),
            *(_Constant(mu, u) for mu in (0.0, system.params.mu_max) for u in (speed, -speed))]
    for env in envs:
        run = rollout(system, witness, env, states, 200, generator=torch.Generator().manual_seed(3))
        assert _satisfied(system, run).all()
        assert (run.u_a.abs() < system.params.force_max).all()  # the proof's "no saturation"
    assert (system.certify(initial, 200) == Verdict.VIABLE).sum() == viable.sum()  # deterministic


def test_viable_needs_the_euler_scheme_and_shrinks_with_the_horizon() -> None:
    system = CartPole({"target_speed": 0.5})
    initial = system.sample_initial(300, torch.Generator().manual_seed(9), "test", F64)
    short, long = (system.certify(initial, n) == Verdict.VIABLE for n in (20, 200))
    assert (long <= short).all()
    assert not (CartPole({"target_speed": 0.5, "integrator": "rk4"}).certify(initial, 200) == Verdict.VIABLE).any()


def test_short_horizons_certify_fewer_lost_states(fast: CartPole, test_states) -> None:
    short, long = (fast.certify(test_states, n) == Verdict.LOST for n in (5, 200))
    assert (short <= long).all() and short.sum() < long.sum()


# --- training and evaluation -----------------------------------------------------------------


def test_the_attacker_is_adapted_on_the_test_horizon(system: CartPole) -> None:
    """A falsifier adapted on the training horizon never plays the end of a test rollout."""
    cfg = resolve_config(plugin_defaults=system.default_hparams)
    assert adaptation_horizon(cfg) == cfg.H_test > cfg.horizon_at(cfg.iterations - 1)


@pytest.mark.slow
def test_a_tiny_training_run_and_its_evaluation(system: CartPole) -> None:
    spec = load_spec(SPEC_PATH)
    cfg = resolve_config(plugin_defaults=system.default_hparams,
                         overrides=["iterations=3", "batch_size=16", "H=12", "n_test=24", "H_test=30",
                                    "eval_attacker_steps=1", "eval_attacker_horizon=30",
                                    "eval_attacker_batch=16"])
    trainer = Trainer(system, spec, cfg)
    result = trainer.train()
    assert result.iterations == 3
    ev = evaluate(system, spec, trainer.defender, trainer.attacker, cfg)
    names = {(r["controller"], r["environment"]) for r in ev.rows}
    assert ("defender", "attacker") in names and ("lqr_smc", "reversals") in names
    assert all(0.0 <= r["satisfied_fraction"] <= 1.0 for r in ev.rows)


def test_the_residual_prior_does_not_move_with_the_evaluation_friction(system: CartPole) -> None:
    obs = torch.tensor([[0.3, -0.2, 0.05, 0.1, 0.4]], dtype=F64)
    wider = CartPole({"mu_max": 2.0})
    assert wider.defender_prior(obs).item() == system.defender_prior(obs).item()
    assert wider.lqr_gain()[2] != system.lqr_gain()[2]  # where the baselines are re-designed
