"""The n-car platoon plugin: per-instance declarations, batched physics, shared defender,
pair-wise certification, string stability."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from adversarial.checks import check_system
from adversarial.errors import ConfigError
from adversarial.pid import PID
from adversarial.policies import Defender, DefenderController
from adversarial.profiles import Scripted
from adversarial.rollout import rollout
from adversarial.system import Verdict
from stl_adversarial_plugins._chain import chain_violation
from stl_adversarial_plugins._vehicle import CarModel, follower_can_keep_gap, run_accelerations
from stl_adversarial_plugins.platoon import LOST_LEADERS, Platoon
from stl_adversarial_plugins.platoon_n import PerFollower, PlatoonN, string_stability

F64 = torch.float64


@pytest.mark.parametrize("cars", [2, 3, 8])
def test_conforms_to_the_protocol(cars: int) -> None:
    check_system(PlatoonN({"cars": cars}))


def test_declarations_depend_on_the_number_of_cars() -> None:
    sys3, sys5 = PlatoonN({"cars": 3}), PlatoonN({"cars": 5})
    assert sys3.signal_names()[:4] == ("d1", "d2", "d_min", "d_max")
    assert len(sys5.state_names) == 10 and sys5.defender_action.dim == 4
    assert len(sys5.defender_obs) == 12 and sys5.defender_copies == 4
    assert PlatoonN.defender_copies == 3  # the class-level declarations are the default 4 cars


@pytest.mark.parametrize("cars", [0, 1, 51, 2.5, True, "four"])
def test_bad_number_of_cars_is_a_clear_error(cars) -> None:
    with pytest.raises(ConfigError, match="cars"):
        PlatoonN({"cars": cars})


def test_every_pair_moves_as_the_two_car_platoon() -> None:
    sys, pair = PlatoonN({"cars": 5}), Platoon()
    s = sys.sample_initial(6, torch.Generator().manual_seed(0), "train", F64)
    gen = torch.Generator().manual_seed(1)
    u_a = 10 * torch.rand(6, 4, generator=gen, dtype=F64) - 5
    u_e = 12 * torch.rand(6, 1, generator=gen, dtype=F64) - 6  # also outside the box: clamped
    nxt = sys.step(s, u_a, u_e, 0.0)
    accel = torch.cat((u_e, u_a), dim=1)
    for i in range(1, 5):
        two = pair.step(sys.pair_states(s)[:, i - 1], accel[:, i : i + 1], accel[:, i - 1 : i], 0.0)
        torch.testing.assert_close(sys.pair_states(nxt)[:, i - 1], two, rtol=0, atol=1e-12)


def test_observations_and_signals() -> None:
    sys = PlatoonN({"cars": 3})
    s = torch.tensor([[14.0, 21.0, 8.0, 20.0, 0.0, 19.0]], dtype=F64)
    assert sys.observe_defender(s).tolist() == [[21.0, 20.0, 6.0, 20.0, 19.0, 8.0]]
    assert sys.observe_attacker(s).tolist() == [[21.0, 20.0, 6.0, 6.0, 8.0]]
    sig = sys.signal_values(s[:, None])
    assert {k: v.item() for k, v in sig.items()} == {
        "d1": 6.0, "d2": 8.0, "d_min": 6.0, "d_max": 8.0, "v0": 21.0, "v1": 20.0, "v2": 19.0}


def test_initial_states_follow_the_two_car_distributions() -> None:
    sys = PlatoonN({"cars": 6})
    s = sys.sample_initial(2000, torch.Generator().manual_seed(3), "test", F64)
    gaps = sys.observe_defender(s).unflatten(-1, (-1, 3))[..., 2]
    v = s[:, 1::2]
    assert s[:, -2].eq(0).all()  # the last car at x = 0
    assert gaps.min() >= 2 and gaps.max() <= 6 and gaps.std() > 1
    assert v[:, 0].min() >= 17 and v[:, 0].max() <= 20
    assert v[:, 1:].min() >= 15 and v[:, 1:].max() <= 17


def test_shared_defender_acts_on_every_follower_alike() -> None:
    """One network: the same observation block gives the same action, whatever the car index,
    and weights trained on 2 cars load unchanged into an 8-car defender."""
    two = Defender(PlatoonN({"cars": 2}), (8,), generator=torch.Generator().manual_seed(0), dtype=F64)
    eight = Defender(PlatoonN({"cars": 8}), (8,), dtype=F64)
    eight.load_state_dict(two.state_dict())
    block = torch.tensor([[20.0, 19.0, 5.0]], dtype=F64)
    obs8 = block.repeat(1, 7)
    obs8[0, 3:6] = torch.tensor([18.0, 18.5, 7.0])
    out2, out8 = two(block), eight(obs8)
    assert out8.shape == (1, 7)
    torch.testing.assert_close(out8[:, [0, 2, 3, 4, 5, 6]], out2.expand(1, 6))
    torch.testing.assert_close(out8[:, 1:2], two(obs8[:, 3:6]))


def test_per_follower_baseline_matches_the_two_car_baseline() -> None:
    sys = PlatoonN({"cars": 4})
    pid = PID(Platoon(), measure="d", rate={"v_l": 1.0, "v_f": -1.0}, setpoint=6.0, kp=2.0,
              ki=0.05, kd=8.0)
    s = sys.sample_initial(5, torch.Generator().manual_seed(2), "train", F64)
    run_n = rollout(sys, PerFollower(pid, 4), sys.scripted_environments()["pulse"], s, 20)
    pair_states = sys.pair_states(run_n.states)  # [B, T, 3, 4]
    # follower 2 behind the recorded follower 1: the two-car PID gives the same actions
    obs = Platoon().observe_defender(pair_states[:, :-1, 1].reshape(-1, 4)).reshape(5, 20, 3)
    mem = pid.reset(s)
    for k in range(20):
        u, mem = pid.act(pair_states[:, k, 1], obs[:, k], k, mem)
        torch.testing.assert_close(u[:, 0], run_n.u_a[:, k, 1])


# --- certification --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def certified():
    sys = PlatoonN({"cars": 4})
    s = sys.sample_initial(200, torch.Generator().manual_seed(0), "test", F64)
    return sys, s, sys.certify(s, 200), sys.certify_pairs(s, 200)


def test_certificates_compose_pair_by_pair(certified) -> None:
    sys, s, codes, pairs = certified
    assert set(codes.unique().tolist()) <= {Verdict.UNDETERMINED, Verdict.VIABLE, Verdict.LOST}
    assert ((codes == Verdict.VIABLE) == (pairs == Verdict.VIABLE).all(1)).all()
    assert ((pairs[:, 0] == Verdict.LOST) <= (codes == Verdict.LOST)).all()
    assert (codes == Verdict.VIABLE).sum() > 0 and (codes == Verdict.LOST).sum() > 0


@pytest.mark.parametrize("leader", ["full_throttle", "full_brake", "bang_bang", "random", "pulse"])
def test_viable_states_are_kept_by_the_certificate_followers(certified, leader: str) -> None:
    """Every follower running its two-car certificate strategy keeps every gap, against any leader."""
    sys, s, codes, _ = certified
    viable = s[codes == Verdict.VIABLE]
    pair_rows = sys.pair_states(viable).reshape(-1, 4)
    witness = PerFollower(Platoon().certificate_controller(pair_rows, 200), 4)
    run = rollout(sys, witness, sys.scripted_environments()[leader], viable, 200,
                  generator=torch.Generator().manual_seed(5))
    sig = sys.signal_values(run.states)
    assert (sig["d_min"] > 2).all() and (sig["d_max"] < 10).all()


def test_certificates_of_the_whole_chain(certified) -> None:
    """LOST covers the first pair's certificate and adds chain-lost states; VIABLE is unchanged."""
    sys, s, codes, pairs = certified
    chain = (codes == Verdict.LOST) & (pairs[:, 0] != Verdict.LOST)
    assert chain.sum() > 0  # the chain program certifies states the first pair alone does not
    assert ((codes == Verdict.VIABLE) == (pairs == Verdict.VIABLE).all(1)).all()
    viable = s[codes == Verdict.VIABLE][:4]
    assert (sys.chain_lost(viable, 200) == -1).all()  # a proof of both would be a contradiction


def _controllers(sys: PlatoonN, states: torch.Tensor) -> dict:
    pair_rows = sys.pair_states(states).reshape(-1, 4)
    witness = PerFollower(Platoon().certificate_controller(pair_rows, 200), sys.cars)
    net = Defender(sys, (16,), generator=torch.Generator().manual_seed(3), dtype=F64)
    return {**sys.baselines(), "certificate": witness, "network": DefenderController(net)}


def test_chain_lost_states_are_falsified_by_their_leader_against_every_controller(certified) -> None:
    sys, s, codes, pairs = certified
    lost = s[(codes == Verdict.LOST) & (pairs[:, 0] != Verdict.LOST)]
    which = sys.chain_lost(lost, 200)
    assert (which >= 0).all()
    for name, controller in _controllers(sys, lost).items():
        for j in np.unique(which):
            rows = torch.as_tensor(which == j)
            env = Scripted(sys, "attacker", {"a0": LOST_LEADERS[j]})
            run = rollout(sys, controller, env, lost[rows], 200)
            sig = sys.signal_values(run.states)
            kept = (sig["d_min"] >= 2).all(-1) & (sig["d_max"] <= 10).all(-1)
            assert not kept.any(), (name, j)


def _violation(gaps: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(2.0 - gaps, gaps - 10.0), 0.0).max(axis=(-1, -2))


def test_chain_program_is_exact_for_one_follower() -> None:
    """For one follower the bound is the exact two-car reachability (the polygons of
    ``follower_can_keep_gap``, an independent algorithm): below it the band cannot be kept,
    just above it it can."""
    car, dt = CarModel(), 0.05
    s = Platoon().sample_initial(24, torch.Generator().manual_seed(4), "test", F64).numpy()
    seen = 0
    for profile in LOST_LEADERS[:3]:
        x_l, _ = run_accelerations(s[:, 0], s[:, 1], profile.sequence(200, dt, -5.0, 5.0), car, dt)
        for i in range(len(s)):
            bound, _ = chain_violation(x_l[i], s[i, 2:3], s[i, 3:4], car, dt, 2.0, 10.0)
            assert follower_can_keep_gap(x_l[i], s[i, 2], s[i, 3], car, dt, 2.0, 10.0, bound + 1e-5)
            if bound > 1e-6:
                seen += 1
                assert not follower_can_keep_gap(x_l[i], s[i, 2], s[i, 3], car, dt, 2.0, 10.0,
                                                 bound - 1e-6)
    assert seen > 5


def test_chain_program_against_brute_force_on_small_chains() -> None:
    """Three cars, four long steps: the bound never exceeds the violation of any follower
    behaviour (all 3^8 bang-coast-bang sequences tried), and the program's own follower speeds,
    replayed through the car model, achieve the bound (the program is the simulator)."""
    car, dt, steps = CarModel(), 0.5, 4
    gen = np.random.default_rng(7)
    grid = torch.tensor([car.a_min, car.friction, car.a_max], dtype=F64)
    combos = torch.cartesian_prod(*[torch.arange(3)] * (2 * steps)).reshape(-1, steps, 2)
    positive = 0
    for trial in range(16):
        gaps, v = gen.uniform(2.2, 9.8, 2), gen.uniform(10.0, 25.0, 3)
        x = np.array([gaps.sum(), gaps[1], 0.0])
        leader = LOST_LEADERS[trial % 2].sequence(steps, dt, car.a_min, car.a_max)
        x_l, _ = run_accelerations(x[:1], v[:1], leader, car, dt)
        bound, speeds = chain_violation(x_l[0], x[1:], v[1:], car, dt, 2.0, 10.0)
        # brute force: every sequence of grid accelerations for both followers
        xs = torch.tensor(x[1:], dtype=F64).expand(len(combos), 2)
        vs = torch.tensor(v[1:], dtype=F64).expand(len(combos), 2)
        gaps_bf = []
        for k in range(steps):
            xs, vs = car.advance(xs, vs, grid[combos[:, k]], dt)
            front = torch.cat((torch.full_like(xs[:, :1], float(x_l[0, k + 1])), xs[:, :1]), dim=1)
            gaps_bf.append((front - xs).numpy())
        brute = _violation(np.stack(gaps_bf, axis=1)).min()
        # the program's witness, replayed with the actions that reach its speeds
        xw, vw = torch.tensor(x[1:], dtype=F64), torch.tensor(v[1:], dtype=F64)
        gaps_w = []
        for k in range(steps):
            target = torch.as_tensor(speeds[:, k], dtype=F64)
            xw, vw = car.advance(xw, vw, car.action_for_speed(vw, target, dt), dt)
            gaps_w.append((torch.cat((torch.tensor([x_l[0, k + 1]], dtype=F64), xw[:1])) - xw).numpy())
        witness = _violation(np.stack(gaps_w)[None])
        assert bound <= witness + 1e-9 and bound <= brute + 1e-9
        assert witness - bound < 1e-6
        positive += bound > 1e-3
    assert 3 <= positive <= 13  # both lost and keepable chains were tried


def test_lost_states_lose_the_first_gap_against_full_throttle_or_brake(certified) -> None:
    """A LOST platoon's first follower fails even with the best two-car response (full throttle
    behind a full-throttle leader is the best a follower can do against an opening gap)."""
    sys, s, codes, pairs = certified
    lost_first = s[(codes == Verdict.LOST) & (pairs[:, 0] == Verdict.LOST)]
    assert len(lost_first) > 0
    np.testing.assert_array_equal(
        Platoon().certify(sys.pair_states(lost_first)[:, 0], 200).numpy(), Verdict.LOST)


# --- string stability ----------------------------------------------------------------------


def test_string_stability_of_a_stable_and_an_unstable_follower() -> None:
    sys = PlatoonN({"cars": 8})
    gap = dict(measure="d", rate={"v_l": 1.0, "v_f": -1.0}, setpoint=6.0, feedforward=0.0981)
    damped = string_stability(sys, PerFollower(PID(Platoon(), **gap, kp=0.5, kd=2.0), 8))
    aggressive = string_stability(sys, PerFollower(PID(Platoon(), **gap, kp=4.0, kd=0.5), 8))
    assert damped["speed_deviation"].shape == (7,) and damped["gap_error"].shape == (7,)
    assert damped["amplification"] < 1.0 < aggressive["amplification"]


def test_extreme_gaps_are_exact_and_their_gradient_is_spread() -> None:
    sys_soft, sys_hard = PlatoonN({"cars": 4}), PlatoonN({"cars": 4, "gap_softness": 0.0})
    s = torch.tensor([[17.0, 20.0, 10.0, 20.0, 4.0, 20.0, 0.0, 20.0]], dtype=F64, requires_grad=True)
    for system in (sys_soft, sys_hard):
        sig = system.signal_values(s[:, None])
        assert sig["d_min"].item() == 4.0 and sig["d_max"].item() == 7.0
    sys_soft.signal_values(s[:, None])["d_min"].sum().backward()
    spread = s.grad[0, 0::2].clone()
    s.grad = None
    sys_hard.signal_values(s[:, None])["d_min"].sum().backward()
    hard = s.grad[0, 0::2]
    assert hard.tolist() == [0.0, 0.0, 1.0, -1.0]  # only the smallest gap, x2 - x3
    assert (spread[:3] != 0).all() and abs(spread.sum().item()) < 1e-12


def test_a_defender_trained_on_two_cars_is_evaluated_on_five(tmp_path, capsys) -> None:
    import json

    from adversarial.cli import eval_main, train_main

    run = tmp_path / "run"
    tiny = ["--set", "iterations=1", "--set", "batch_size=8", "--set", "n_test=6",
            "--set", "H_test=20", "--set", "eval_attacker_steps=0", "--set", "H_max=10",
            "--set", "H=10", "--set", "attackers=1"]
    assert train_main(["--plugin", "platoon-n", "--system", "cars=2", "--out", str(run),
                       "--no-progress", *tiny]) == 0
    out = tmp_path / "five"
    assert eval_main([str(run), "--system", "cars=5", "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert sum(report["certification"].values()) == 6
    # per gap and for the whole platoon, on every test set (not lost: viable and undetermined)
    assert report["reported_requirements"] == ["gap1", "gap2", "gap3", "gap4"]
    sets = {r["test_set"] for r in report["evaluation"]}
    cert = report["certification"]
    assert ("not lost" in sets) == (cert["lost"] > 0 and cert["undetermined"] > 0)
    cells = {(r["controller"], r["environment"], r["test_set"], r["requirement"]): r["satisfied_fraction"]
             for r in report["evaluation"]}
    for (c, e, t, q), frac in cells.items():
        if q == "distance":  # the whole platoon holds exactly when every gap does
            gaps = [cells[c, e, t, f"gap{i}"] for i in range(1, 5)]
            assert frac <= min(gaps) + 1e-12
    md = (out / "report.md").read_text()
    assert "worst satisfied fraction over the environments, test set 'all'" in md
    assert "| controller | distance | gap1 | gap2 | gap3 | gap4 |" in md
    header = (out / "scenarios" / "defender-1.csv").read_text().splitlines()[0].split(",")
    assert {"d1", "d2", "d3", "d4", "v4"} <= set(header) and "d5" not in header
    capsys.readouterr()
