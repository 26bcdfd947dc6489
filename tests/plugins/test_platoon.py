"""The two-car platoon plugin: physics, samplers, players, certification, plots."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from adversarial.errors import ConfigError
from adversarial.profiles import Scripted, constant
from adversarial.rollout import rollout
from adversarial.system import Controller, Verdict
from stl_adversarial_plugins._vehicle import (
    CarModel,
    follower_can_keep_gap,
    leaky_clamp,
    run_accelerations,
)
from stl_adversarial_plugins.platoon import LEADERS, SPEC_PATH, Platoon

F64 = torch.float64


@pytest.fixture(scope="module")
def system() -> Platoon:
    return Platoon()


@pytest.fixture(scope="module")
def codes(system: Platoon, test_states: torch.Tensor) -> torch.Tensor:
    return system.certify(test_states, 200)


def _gap_ok(system: Platoon, run) -> torch.Tensor:
    d = system.signal_values(run.states)["d"]
    return ((d > 2) & (d < 10)).all(dim=1)


def _constant(system: Platoon, accel: float) -> Scripted:
    """A follower that holds one acceleration (open loop)."""
    return Scripted(system, "defender", {"a_f": constant(accel)})


# --- protocol -------------------------------------------------------------------------------


def test_conforms_to_the_protocol(system: Platoon) -> None:
    from adversarial.checks import check_system

    check_system(system)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_shapes_and_dtypes(system: Platoon, dtype: torch.dtype) -> None:
    s = system.sample_initial(7, torch.Generator().manual_seed(1), "train", dtype)
    assert s.shape == (7, 4) and s.dtype == dtype
    u = torch.zeros(7, 1, dtype=dtype)
    nxt = system.step(s, u, u, 0.0)
    assert nxt.shape == (7, 4) and nxt.dtype == dtype
    for fn in (system.observe_defender, system.observe_attacker):
        obs = fn(s)
        assert obs.shape == (7, 3) and obs.dtype == dtype
        assert system.normalise_defender_obs(obs).abs().max() <= 1.0
    sig = system.signal_values(torch.stack([s, nxt], dim=1))
    assert set(sig) == set(system.signal_names()) == {"d", "v_l", "v_f", "dv"}
    assert all(v.shape == (7, 2) for v in sig.values())
    torch.testing.assert_close(sig["d"][:, 0], s[:, 0] - s[:, 2])


def test_sampling_is_seeded_and_in_range(system: Platoon) -> None:
    a = system.sample_initial(500, torch.Generator().manual_seed(3), "test", F64)
    b = system.sample_initial(500, torch.Generator().manual_seed(3), "test", F64)
    c = system.sample_initial(500, torch.Generator().manual_seed(4), "test", F64)
    assert torch.equal(a, b) and not torch.equal(a, c)
    d0, v_l, x_f, v_f = (a[:, 0] - a[:, 2]), a[:, 1], a[:, 2], a[:, 3]
    assert (x_f == 0).all() and d0.min() >= 2 and d0.max() <= 6
    assert v_l.min() >= 17 and v_l.max() <= 20 and v_f.min() >= 15 and v_f.max() <= 17
    train = system.sample_initial(500, torch.Generator().manual_seed(3), "train", F64)
    assert train[:, [1, 3]].min() >= 15 and train[:, [1, 3]].max() <= 20
    assert (train[:, 3] > train[:, 1]).any()  # the train set also has closing gaps


def test_bad_arguments_are_reported(system: Platoon) -> None:
    with pytest.raises(ValueError, match="split"):
        system.sample_initial(2, torch.Generator(), "valid")
    with pytest.raises(ConfigError, match=r"unknown platoon system parameter 'mu'; "
                                          r"known: nu, g, v_max, clamp_leak$"):
        Platoon(params={"mu": 0.1})
    with pytest.raises(ConfigError, match=r"v_max = -1.0: expected a number in \(0, 1000\)"):
        Platoon(params={"v_max": "-1"})
    with pytest.raises(ConfigError, match=r"dt = 0 \(platoon\): expected a positive number"):
        Platoon(dt=0)


def test_default_spec_is_found_and_parses(system: Platoon) -> None:
    from stl.spec import load_spec

    assert SPEC_PATH.is_file() and system.default_spec == SPEC_PATH
    spec = load_spec(system.default_spec)
    spec.check_signals(system.signal_names())
    assert [r.name for r in spec.requirements] == ["distance"]
    d = torch.tensor([[5.0] * 10, [5.0] * 9 + [10.5]], dtype=F64)
    rho = spec.requirements[0].formula.robustness({"d": d}, dt=0.05)
    assert rho[0, 0].item() == pytest.approx(0.3) and rho[1, 0].item() == pytest.approx(-0.05)


# --- physics --------------------------------------------------------------------------------


def test_speeds_stay_in_bounds_and_actions_are_clamped(system: Platoon) -> None:
    gen = torch.Generator().manual_seed(0)
    s = system.sample_initial(64, gen, "train", F64)
    for i in range(400):
        u_a = 20 * torch.randn(64, 1, generator=gen, dtype=F64)  # far outside the box
        u_e = 20 * torch.randn(64, 1, generator=gen, dtype=F64)
        prev, s = s, system.step(s, u_a, u_e, i * system.dt)
        assert s[:, [1, 3]].min() >= 0 and s[:, [1, 3]].max() <= 37
        dv = s[:, [1, 3]] - prev[:, [1, 3]]  # |a| <= 5 after clamping, friction on top
        assert dv.max() <= (5 - 0.0981) * system.dt + 1e-12
        assert dv.min() >= -(5 + 0.0981) * system.dt - 1e-12


def test_friction_and_constant_speed(system: Platoon) -> None:
    s = torch.tensor([[10.0, 20.0, 0.0, 20.0]], dtype=F64)
    zero = torch.zeros(1, 1, dtype=F64)
    nxt = system.step(s, zero, torch.full((1, 1), 0.0981, dtype=F64), 0.0)
    assert nxt[0, 3].item() == pytest.approx(20.0 - 0.0981 * 0.05)  # coasting follower slows
    assert nxt[0, 1].item() == pytest.approx(20.0)  # leader compensating friction keeps speed
    assert nxt[0, 0].item() == pytest.approx(11.0)
    stopped = torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=F64)
    creep = torch.full((1, 1), 0.05, dtype=F64)  # below nu g: static friction wins
    assert torch.equal(system.step(stopped, creep, creep, 0.0), stopped)


def test_trapezoid_is_exact_for_constant_acceleration(system: Platoon) -> None:
    s = torch.tensor([[0.0, 10.0, 0.0, 10.0]], dtype=F64)
    a = torch.full((1, 1), 2.0, dtype=F64)
    for i in range(20):
        s = system.step(s, a, a, i * 0.05)
    t, acc = 1.0, 2.0 - 0.0981
    assert s[0, 0].item() == pytest.approx(10 * t + acc * t**2 / 2, abs=1e-12)


@pytest.mark.parametrize("v, a", [(0.0, -5.0), (0.1, -5.0), (37.0, 5.0), (36.9, 5.0), (18.0, 1.0)])
def test_gradients_are_finite_and_alive_at_the_clamps(system: Platoon, v: float, a: float) -> None:
    s = torch.tensor([[10.0, v, 0.0, v]], dtype=F64, requires_grad=True)
    u = torch.full((1, 1), a, dtype=F64, requires_grad=True)
    out = s
    for i in range(5):
        out = system.step(out, u, u, i * system.dt)
    out[:, 3].sum().backward()  # follower speed after 5 steps
    assert torch.isfinite(s.grad).all() and torch.isfinite(u.grad).all()
    assert u.grad.abs().item() > 0  # straight-through: the clamp does not cut the gradient


def test_leaky_clamp_values_and_gradients() -> None:
    x = torch.tensor([-2.0, 0.0, 0.5, 1.0, 3.0], requires_grad=True)
    for leak in (0.0, 0.3, 1.0):
        y = leaky_clamp(x, 0.0, 1.0, leak)
        (g,) = torch.autograd.grad(y.sum(), x)
        assert y.tolist() == [0.0, 0.0, 0.5, 1.0, 1.0]
        assert g.tolist() == pytest.approx([leak, 1.0, 1.0, 1.0, leak])


def test_numpy_simulation_matches_step(system: Platoon) -> None:
    gen = torch.Generator().manual_seed(2)
    s = system.sample_initial(16, gen, "train", F64)
    accel = 6 * torch.rand(16, 50, generator=gen, dtype=F64) - 3
    x, v = run_accelerations(s[:, 0].numpy(), s[:, 1].numpy(), accel.numpy(), system.car, system.dt)
    cur = s
    for k in range(50):
        cur = system.step(cur, accel[:, k : k + 1], accel[:, k : k + 1], 0.0)
    np.testing.assert_allclose(x[:, -1], cur[:, 0].numpy(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(v[:, -1], cur[:, 1].numpy(), rtol=0, atol=1e-12)


# --- baselines and scripted leaders -----------------------------------------------------------


@pytest.mark.parametrize("name", ["pid", "cth"])
def test_baselines_keep_the_gap_behind_a_constant_leader(system: Platoon, test_states, name) -> None:
    run = rollout(system, system.baselines()[name], system.scripted_environments()["constant"],
                  test_states, 200)
    assert _gap_ok(system, run).all()
    sig = {k: v[:, -1] for k, v in system.signal_values(run.states).items()}
    reference = 6.0 if name == "pid" else 4.0 + 0.1 * sig["v_f"]  # cth: d* = 4 + 0.1 v_f
    assert (sig["d"] - reference).abs().max() < 0.5  # and they settle near their reference


def test_paper_pid_is_the_weak_baseline_it_was(system: Platoon, test_states) -> None:
    run = rollout(system, system.baselines()["pid_paper"], system.scripted_environments()["full_brake"],
                  test_states, 200)
    assert _gap_ok(system, run).float().mean() < 0.1


@pytest.mark.parametrize("name", LEADERS)
def test_scripted_leaders_respect_the_box_and_are_seeded(system: Platoon, test_states, name) -> None:
    env = system.scripted_environments()[name]
    runs = [rollout(system, _constant(system, 0.0), env, test_states[:20], 120,
                    generator=torch.Generator().manual_seed(5)) for _ in range(2)]
    u = runs[0].u_e
    assert u.shape == (20, 120, 1) and u.min() >= -5 and u.max() <= 5
    assert torch.equal(u, runs[1].u_e)


def test_scripted_profiles_do_what_they_say(system: Platoon) -> None:
    s = torch.tensor([[5.0, 18.0, 0.0, 18.0]], dtype=F64)
    envs = system.scripted_environments()

    def accel(name: str, steps: int = 160) -> np.ndarray:
        return rollout(system, _constant(system, 0.0), envs[name], s, steps).u_e[0, :, 0].numpy()

    assert (accel("full_throttle") == 5).all() and (accel("full_brake") == -5).all()
    assert np.allclose(accel("constant"), system.car.friction)
    bang = accel("bang_bang")
    assert (bang[:20] == 5).all() and (bang[20:40] == -5).all() and (bang[40:60] == 5).all()
    pulse = accel("pulse")
    assert (pulse[20:40] == 3).all() and (pulse[40:60] == -5).all()
    rand = accel("random", 200)
    assert np.abs(np.diff(rand)).max() < 1.0 and rand.std() > 0.1  # smooth, not constant


# --- certification ----------------------------------------------------------------------------


def test_certify_obvious_cases(system: Platoon) -> None:
    s = torch.tensor([[6.0, 18.0, 0.0, 18.0],     # matched speeds, mid gap: viable
                      [3.0, 20.0, 0.0, 15.0],     # 5 m/s behind: full throttle wins
                      [2.5, 0.0, 0.0, 20.0],      # closing at 20 m/s on 2.5 m: crash
                      [11.0, 18.0, 0.0, 18.0]],   # already outside the band
                     dtype=F64)
    assert system.certify(s, 200).tolist() == [Verdict.VIABLE, Verdict.LOST, Verdict.LOST, Verdict.LOST]
    assert system.certify(s, 200).dtype == torch.int64


def test_short_horizons_certify_more(system: Platoon) -> None:
    s = torch.tensor([[3.0, 20.0, 0.0, 15.0]], dtype=F64)  # lost in 10 s, but not within 0.5 s
    assert system.certify(s, 10).item() == Verdict.VIABLE


def test_lost_states_defeat_every_follower_we_have(system: Platoon, test_states, codes) -> None:
    lost = codes == Verdict.LOST
    assert lost.float().mean() > 0.6
    followers = dict(system.baselines())
    followers["full_throttle"] = _constant(system, 5.0)  # the best response to a full-throttle leader
    followers["lag"] = system.certificate_controller(test_states, 200)
    for follower in followers.values():
        survives = torch.ones(len(test_states), dtype=torch.bool)
        for leader in ("full_throttle", "full_brake"):
            run = rollout(system, follower, system.scripted_environments()[leader], test_states, 200)
            survives &= _gap_ok(system, run)
        assert not survives[lost].any()


def test_viable_states_survive_the_certificate_strategy(system: Platoon, test_states, codes) -> None:
    viable = codes == Verdict.VIABLE
    assert viable.sum() >= 20
    ctrl = system.certificate_controller(test_states, 200)
    for env in system.scripted_environments().values():
        run = rollout(system, ctrl, env, test_states, 200, generator=torch.Generator().manual_seed(9))
        assert _gap_ok(system, run)[viable].all()


class _RandomBangBang(Controller):
    """A leader that switches between +5 and -5 (or coasts) at random times."""

    def __init__(self, seed: int) -> None:
        self.gen = torch.Generator().manual_seed(seed)

    def reset(self, state, generator=None):
        return None

    def act(self, state, obs, step, memory):
        choice = torch.randint(0, 3, (state.shape[0], 1), generator=self.gen)
        return (torch.tensor([-5.0, 0.0981, 5.0], dtype=state.dtype)[choice]), None


def test_viable_states_survive_random_switching_leaders(system: Platoon, test_states, codes) -> None:
    viable = codes == Verdict.VIABLE
    states = test_states[viable].repeat(8, 1)
    ctrl = system.certificate_controller(states, 200)
    run = rollout(system, ctrl, _RandomBangBang(0), states, 200)
    assert _gap_ok(system, run).all()


def test_exact_test_agrees_with_the_monotone_one(system: Platoon) -> None:
    car, dt = system.car, system.dt
    rng = np.random.default_rng(0)
    for _ in range(20):
        d0, v_l, v_f = rng.uniform(2, 6), rng.uniform(15, 20), rng.uniform(15, 20)
        x_l, _ = run_accelerations(np.array([d0]), np.array([v_l]), np.full(120, 5.0), car, dt)
        x_f, _ = run_accelerations(np.zeros(1), np.array([v_f]), np.full(120, 5.0), car, dt)
        if ((x_l - x_f) > 10).any():  # even the best response drifts away: nothing can keep up
            assert not follower_can_keep_gap(x_l[0], 0.0, v_f, car, dt, 2.0, 10.0)
        elif ((x_l - x_f) >= 2).all():  # the best response itself is a witness
            assert follower_can_keep_gap(x_l[0], 0.0, v_f, car, dt, 2.0, 10.0)


def test_undetermined_is_a_small_minority(codes) -> None:
    assert (codes == Verdict.UNDETERMINED).float().mean() < 0.05


@pytest.mark.slow
def test_certification_fractions_on_the_paper_test_set(system: Platoon) -> None:
    s = system.sample_initial(1000, torch.Generator().manual_seed(0), "test", F64)
    counts = torch.bincount(system.certify(s, 200), minlength=3).tolist()
    # UNDETERMINED, VIABLE, LOST as measured when this was written (docs/platoon.md).
    assert counts == [14, 169, 817]


# --- presentation -----------------------------------------------------------------------------


def test_plot_trajectory_draws_three_panels(system: Platoon, test_states, tmp_path) -> None:
    from matplotlib.figure import Figure

    runs = {}
    for name, ctrl in system.baselines().items():
        run = rollout(system, ctrl, system.scripted_environments()["pulse"], test_states[:1], 60)
        sig = {k: v[0].numpy() for k, v in system.signal_values(run.states).items()}
        runs[name] = {**sig, "u_a": run.u_a[0].numpy(), "u_e": run.u_e[0].numpy()}
    fig = Figure(figsize=(6, 6))
    system.plot_trajectory(fig, run.time.numpy(), runs)
    assert len(fig.axes) == 3
    fig.savefig(tmp_path / "platoon.png")
    assert (tmp_path / "platoon.png").stat().st_size > 0


def test_car_model_rate_limits() -> None:
    alpha, beta = CarModel().rate_limits(0.05)
    assert alpha == pytest.approx((5 - 0.0981) * 0.05) and beta == pytest.approx((5 + 0.0981) * 0.05)
