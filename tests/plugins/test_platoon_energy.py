"""The energy platoon: powertrain tables, torque-driven cars, energy accounting, certification."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from adversarial.errors import ConfigError
from adversarial.rollout import rollout
from adversarial.system import Environment, Verdict
from stl_adversarial_plugins._powertrain import Powertrain, electric_power, load_table
from stl_adversarial_plugins._vehicle import ElectricCar, run_open_loop
from stl_adversarial_plugins.platoon_energy import LEADERS, SPEC_PATH, PlatoonEnergy, energy_summary

F64 = torch.float64


@pytest.fixture(scope="module")
def system() -> PlatoonEnergy:
    return PlatoonEnergy()


@pytest.fixture(scope="module")
def pt() -> Powertrain:
    return Powertrain.default()


def t64(*values: float) -> torch.Tensor:
    return torch.tensor(values, dtype=F64)


# --- powertrain tables ----------------------------------------------------------------------


def test_tables_match_the_shared_csv_files(pt: Powertrain) -> None:
    omega, t_max, cols = load_table("torque_limit.csv")
    assert cols is None and omega.tolist()[:3] == [0.0, 95.0, 190.0] and t_max[4] == 174.76
    omega, eta, torques = load_table("efficiency_map.csv")
    assert eta.shape == (13, 17) and torques[1] == 11.25 and omega[-1] == 1140.0
    assert eta.max() == 0.89 and eta[5, 5] == 0.89  # peak at 475 rad/s, 56.25 Nm


def test_torque_limit_by_hand(pt: Powertrain) -> None:
    # Table rows, midpoints (linear), and clamping beyond the ends.
    got = pt.torque_limit(t64(0, 285, 380, 427.5, 855, 902.5, 1140, 1500, -5))
    want = [180, 180, 174.76, (174.76 + 170) / 2, 115.68, (115.68 + 105.68) / 2, 84.46, 84.46, 180]
    torch.testing.assert_close(got, t64(*want))
    # Not the public code's constant ~84 Nm cap: full torque at low speed is 180 Nm.
    assert pt.torque_limit(t64(100.0)).item() == 180.0


def test_efficiency_by_hand(pt: Powertrain) -> None:
    # Grid points.
    torch.testing.assert_close(pt.efficiency(t64(475, 0, 1140), t64(56.25, 90, 180)), t64(0.89, 0.50, 0.74))
    # Cell (190..285 rad/s) x (22.5..33.75 Nm): corners .80 .81 / .81 .85; centre is their mean.
    centre = pt.efficiency(t64(237.5), t64(28.125)).item()
    assert centre == pytest.approx((0.80 + 0.81 + 0.81 + 0.85) / 4)
    # A quarter into the cell in both directions.
    q = pt.efficiency(t64(190 + 95 / 4), t64(22.5 + 11.25 / 4)).item()
    top, bottom = 0.80 + 0.25 * (0.81 - 0.80), 0.81 + 0.25 * (0.85 - 0.81)
    assert q == pytest.approx(top + 0.25 * (bottom - top))


def test_efficiency_is_symmetric_in_torque_and_clamped(pt: Powertrain) -> None:
    omega = torch.linspace(0, 1140, 23, dtype=F64)
    torque = torch.linspace(-180, 180, 23, dtype=F64)
    torch.testing.assert_close(pt.efficiency(omega, torque), pt.efficiency(omega, -torque))
    torch.testing.assert_close(pt.efficiency(t64(2000), t64(-400)), t64(0.74))  # the 1140/180 corner


def test_lookups_are_differentiable(pt: Powertrain) -> None:
    # Interior points off the grid, away from the kinks (gradcheck uses finite differences).
    omega = t64(100.0, 333.0, 700.0, 1000.0).requires_grad_()
    torque = t64(5.0, -40.0, 120.0, -170.0).requires_grad_()
    assert torch.autograd.gradcheck(pt.efficiency, (omega, torque))
    assert torch.autograd.gradcheck(pt.torque_limit, (t64(300.0, 600.0, 1100.0).requires_grad_(),))
    assert torch.autograd.gradcheck(pt.power, (omega, torque))


def test_numpy_and_torch_limits_agree(pt: Powertrain) -> None:
    omega = np.linspace(-10, 1200, 501)
    np.testing.assert_allclose(pt.torque_limit_np(omega), pt.torque_limit(torch.from_numpy(omega)).numpy(),
                               rtol=0, atol=1e-12)


def test_electric_power_signs() -> None:
    eta = t64(0.8, 0.8)
    p = electric_power(t64(100, -100), t64(500, 500), eta)
    assert p[0].item() == pytest.approx(100 * 500 / 0.8)  # motoring draws more than it delivers
    assert p[1].item() == pytest.approx(-100 * 500 * 0.8)  # regeneration returns less


# --- car dynamics ---------------------------------------------------------------------------


def test_resistances_are_the_papers(system: PlatoonEnergy) -> None:
    car = system.car
    s = torch.tensor([[5.0, 20.0, 0.0, 10.0, 0, 0, 0, 0]], dtype=F64)
    out = system.step(s, torch.zeros(1, 2, dtype=F64), torch.zeros(1, 2, dtype=F64), 0.0)[0]
    k = 0.5 * 1.22 * 0.4 * 2 / 800
    # Rolling resistance C_r g is a constant force (not times the speed), plus drag k v^2.
    assert out[1].item() == pytest.approx(20 - 0.05 * (8e-3 * 9.81 + k * 400), abs=1e-12)
    assert out[3].item() == pytest.approx(10 - 0.05 * (8e-3 * 9.81 + k * 100), abs=1e-12)
    assert car.k == pytest.approx(k)


def test_full_torque_is_speed_dependent(system: PlatoonEnergy) -> None:
    car = system.car
    # omega = 10 v / 0.3: 166.7, 332.5 (mid-row) and 1000 rad/s (50/95 of the way from 950 to 1045).
    for v, t_max in ((5.0, 180.0), (9.975, (180 + 174.76) / 2), (30.0, 105.68 + 50 / 95 * (94.46 - 105.68))):
        s = torch.tensor([[5.0, v, 0.0, v, 0, 0, 0, 0]], dtype=F64)
        out = system.step(s, t64(1e4, 0.0)[None], t64(0.0, 0.0)[None], 0.0)[0]
        assert out[4].item() == pytest.approx(t_max)  # the applied torque, clamped to T_max
        a = t_max * 10 / (0.3 * 800) - car.resistance(v)
        assert out[3].item() == pytest.approx(v + 0.05 * a, abs=1e-12)


def test_brake_opposes_motion_and_never_reverses(system: PlatoonEnergy) -> None:
    brake = t64(0.0, 2000.0)[None]
    s = torch.tensor([[5.0, 0.2, 0.0, 0.2, 0, 0, 0, 0]], dtype=F64)
    out = system.step(s, brake, brake, 0.0)[0]
    assert out[3].item() == 0.0 and out[2].item() == pytest.approx(0.05 * 0.1)  # stops, no reverse
    stopped = torch.tensor([[5.0, 0.0, 0.0, 0.0, 0, 0, 0, 0]], dtype=F64)
    for u in (brake, t64(-180.0, 0.0)[None], t64(1.0, 0.0)[None]):  # brake, reverse torque, creep
        out = system.step(stopped, u, u, 0.0)[0]
        assert out[1].item() == 0.0 and out[3].item() == 0.0 and out[2].item() == 0.0
    # The brake cannot be negative (it would push): clamped to 0.
    out = system.step(s, t64(0.0, -2000.0)[None], brake, 0.0)[0]
    assert out[5].item() == 0.0


def test_state_bounds_under_random_commands(system: PlatoonEnergy) -> None:
    gen = torch.Generator().manual_seed(0)
    s = system.sample_initial(64, gen, "train", F64)
    for i in range(300):
        u_a = 3000 * torch.randn(64, 2, generator=gen, dtype=F64)
        u_e = 3000 * torch.randn(64, 2, generator=gen, dtype=F64)
        s = system.step(s, u_a, u_e, i * 0.05)
        assert s[:, [1, 3]].min() >= 0 and s[:, [1, 3]].max() <= 34.2 + 1e-12
        bound = system.car.torque_bound(s[:, 3])  # applied torque was within the box at the step's start
        assert (s[:, 4].abs() <= 180).all() and (s[:, 5] >= 0).all() and (s[:, 5] <= 2000).all()
        assert bound.min() >= 84.46 - 1e-9


def test_top_speed_charges_only_the_torque_that_holds_it(system: PlatoonEnergy) -> None:
    car = system.car
    v = torch.full((1,), car.v_max, dtype=F64)
    _, v2, tm, _ = car.advance(torch.zeros(1, dtype=F64), v, t64(180.0), t64(0.0), 0.05)
    assert v2.item() == car.v_max
    hold = float(car.resistance(car.v_max)) * car.mass * car.wheel / car.gear
    assert tm.item() == pytest.approx(hold)  # not T_max(1140) = 84.46 Nm


def test_energy_balance_is_exact(system: PlatoonEnergy) -> None:
    # Motor work - brake work - resistance work = change of kinetic energy, step by step.
    car = system.car
    gen = torch.Generator().manual_seed(2)
    x, v = torch.zeros(32, dtype=F64), 12 + 8 * torch.rand(32, generator=gen, dtype=F64)
    tm = 160 * (2 * torch.rand(32, generator=gen, dtype=F64) - 1)
    tb = 300 * torch.rand(32, generator=gen, dtype=F64)
    x2, v2, tm, tb = car.advance(x, v, tm, tb, 0.05)
    _, work, brake = car.energy(x2 - x, tm, tb, 0.05)
    resist = car.mass * car.resistance(v) * (x2 - x)
    torch.testing.assert_close(work - brake - resist, 0.5 * car.mass * (v2**2 - v**2))


def test_speed_bounds_are_monotone_and_reachable(system: PlatoonEnergy) -> None:
    car, dt = system.car, system.dt
    assert car.monotone(dt) and not car.monotone(5.0)
    v = np.linspace(0, car.v_max, 4001)
    lo, hi = car.next_speed_bounds(v, dt)
    assert (np.diff(lo) >= -1e-12).all() and (np.diff(hi) >= -1e-12).all()
    lo_t, hi_t = car.speed_bounds(torch.from_numpy(v), dt)
    np.testing.assert_allclose(lo_t.numpy(), lo, atol=1e-12)
    np.testing.assert_allclose(hi_t.numpy(), hi, atol=1e-12)
    # Every speed in [lo, hi] is reached by the torques of torques_for_speed.
    vt = torch.from_numpy(v)
    for w in (0.0, 0.3, 0.7, 1.0):
        target = lo_t + w * (hi_t - lo_t)
        tm, tb = car.torques_for_speed(vt, target, dt)
        _, nxt, _, _ = car.advance(torch.zeros_like(vt), vt, tm, tb, dt)
        torch.testing.assert_close(nxt, target, atol=1e-9, rtol=0)


def test_signals_and_energy_state(system: PlatoonEnergy) -> None:
    s = system.sample_initial(50, torch.Generator().manual_seed(3), "test", F64)
    env = system.scripted_environments()["random"]
    run = rollout(system, system.baselines()["pid"], env, s, 120, generator=torch.Generator().manual_seed(4))
    sig = system.signal_values(run.states)
    assert set(sig) == set(system.signal_names())
    summary = energy_summary(system, run.states)
    np.testing.assert_allclose(summary["consumed"], sig["e"][:, -1].numpy(), rtol=1e-10)
    np.testing.assert_allclose((sig["p"][:, 1:] * system.dt).sum(1).numpy(), summary["consumed"], rtol=1e-10)
    assert (summary["regenerated"] >= 0).all() and (summary["drawn"] >= summary["consumed"]).all()
    share = summary["brake_share"][~np.isnan(summary["brake_share"])]
    assert ((share >= 0) & (share <= 1)).all()


# --- protocol, spec ---------------------------------------------------------------------------


def test_conforms_to_the_protocol(system: PlatoonEnergy) -> None:
    from adversarial.checks import check_system

    check_system(system)


def test_untrained_players_coast_with_the_brake_off(system: PlatoonEnergy) -> None:
    # Both players' squashes rest at (0 Nm, 0 Nm), inside the state's box, and reach "brake
    # off" exactly: the attacker's full throttle is an output it can give.
    from adversarial.policies import AttackerPopulation, Defender

    s = system.sample_initial(64, torch.Generator().manual_seed(1), "test", F64)
    defender = Defender(system, (8,), dtype=F64)
    with torch.no_grad():
        for p in defender.parameters():
            p.zero_()
        u = defender(system.observe_defender(s), s)
    assert (u == 0).all()
    saturated = Defender(system, (8,), generator=torch.Generator().manual_seed(3), dtype=F64)
    with torch.no_grad():
        for p in saturated.parameters():
            p.mul_(1e3)
        u = saturated(system.observe_defender(s), s)
    low, high = system.action_bounds(s, "defender")
    assert ((u >= low) & (u <= high)).all()  # inside the state's box, so inside [0, 2000] Nm
    assert (u[:, 1] == 0).any() and (u[:, 1] > 1990).any()
    attacker = AttackerPopulation(system, 1, (4,), dtype=F64)
    with torch.no_grad():
        for p in attacker.parameters():
            p.zero_()
        u_e = attacker(system.observe_attacker(s), torch.zeros(64, 2, dtype=F64), s)
    assert (u_e == 0).all()
    # Full throttle: the largest motor torque with the brake exactly off.
    with torch.no_grad():
        attacker.net.biases[-1][0].copy_(torch.tensor([5.0, -5.0], dtype=F64))
        u_e = attacker(system.observe_attacker(s), torch.zeros(64, 2, dtype=F64), s)
    low, high = system.action_bounds(s, "attacker")
    assert (u_e[:, 1] == 0).all() and torch.equal(u_e[:, 0], high[:, 0])  # exactly: reach > 1


def test_default_spec(system: PlatoonEnergy) -> None:
    from stl.spec import load_spec

    spec = load_spec(SPEC_PATH)
    spec.check_signals(system.signal_names())
    assert [(r.name, r.weight) for r in spec.requirements] == [("distance", 0.98), ("energy", 0.02)]


def test_bad_arguments_are_reported() -> None:
    with pytest.raises(ConfigError, match="mu"):
        PlatoonEnergy(params={"mu": 0.1})
    with pytest.raises(ConfigError, match="mass"):
        PlatoonEnergy(params={"mass": -1.0})
    with pytest.raises(ConfigError, match="monotone"):
        PlatoonEnergy(dt=5.0)
    assert PlatoonEnergy(params={"mass": "1000"}).car.mass == 1000.0


def test_scripted_leaders(system: PlatoonEnergy) -> None:
    s = system.sample_initial(20, torch.Generator().manual_seed(5), "test", F64)
    ctrl = system.baselines()["pid_energy"]
    envs = system.scripted_environments()
    assert tuple(envs) == LEADERS
    run = rollout(system, ctrl, envs["stop_and_go"], s, 200)
    assert run.states[:, 120, 1].max() == 0.0 and (run.states[:, -1, 1] > 9).all()  # stops, restarts
    run = rollout(system, ctrl, envs["constant"], s, 100)  # holds 18.5 m/s, drifts towards it
    assert ((run.states[:, -1, 1] - 18.5).abs() <= (s[:, 1] - 18.5).abs() + 1e-9).all()
    assert ((run.states[:, -1, 1] - s[:, 1]).abs() < 0.2).all()
    run = rollout(system, ctrl, envs["full_throttle"], s, 200)
    torch.testing.assert_close(run.u_e[..., 0], system.car.torque_bound(run.states[:, :-1, 1]))


# --- certification ----------------------------------------------------------------------------


class _Switching(Environment):
    """A leader switching at random between full throttle, full braking and coasting."""

    def __init__(self, car: ElectricCar, seed: int) -> None:
        self.car, self.seed = car, seed

    def reset(self, state, generator=None):
        return torch.Generator().manual_seed(self.seed)

    def act(self, state, obs, step, memory):
        pedal = torch.randint(-1, 2, (state.shape[0],), generator=memory).to(state.dtype)
        bound = self.car.torque_bound(state[:, 1])
        return torch.stack((pedal * bound, (-pedal).clamp(min=0) * self.car.brake_max), -1), memory


def test_certificate_strategy_survives_every_leader(system: PlatoonEnergy) -> None:
    s = system.sample_initial(300, torch.Generator().manual_seed(0), "test", F64)
    codes = system.certify(s, 200)
    viable = s[codes == Verdict.VIABLE][:120]
    assert 0.2 < (codes == Verdict.VIABLE).double().mean() < 0.5  # 311 / 1000 on the test seed 0
    ctrl = system.certificate_controller(viable, 200)
    envs = list(system.scripted_environments().values())
    envs += [_Switching(system.car, seed) for seed in range(2)]
    for env in envs:
        run = rollout(system, ctrl, env, viable, 200, generator=torch.Generator().manual_seed(1))
        d = system.signal_values(run.states)["d"]
        assert ((d > 2) & (d < 10)).all(), env


def test_lost_states_are_lost_to_the_best_response(system: PlatoonEnergy) -> None:
    s = system.sample_initial(300, torch.Generator().manual_seed(0), "test", F64).numpy()
    codes = system.certify(torch.from_numpy(s), 200).numpy()
    lost = s[codes == Verdict.LOST]
    assert len(lost) > 100
    car, dt = system.car, system.dt
    # Against full throttle or full braking, the follower's best response (the same pedal) fails.
    gaps = []
    for pedal in (1.0, -1.0):
        x_l, _ = run_open_loop(lost[:, 0], lost[:, 1], np.full(200, pedal), car, dt)
        x_f, _ = run_open_loop(lost[:, 2], lost[:, 3], np.full(200, pedal), car, dt)
        gaps.append(x_l - x_f)
    assert (((gaps[0] > 10).any(1)) | ((gaps[1] < 2).any(1))).all()
