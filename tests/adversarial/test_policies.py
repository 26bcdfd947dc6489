"""Networks: squashing into the action box, the vectorised population, seeded initialisation."""

from __future__ import annotations

import pytest
import torch

from adversarial.errors import ConfigError
from adversarial.policies import AttackerPopulation, Defender, PopulationMLP
from adversarial.system import ActionSpace, squash_into
from tests.adversarial.toy import DoubleIntegrator


def test_squash_keeps_actions_in_the_box(toy):
    defender = Defender(toy, (4,), generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        for p in defender.parameters():
            p.mul_(1e4)  # saturate
        u = defender(torch.randn(256, 2) * 100)
    assert u.min() >= -1.0 and u.max() <= 1.0
    assert (u.abs() > 0.99).any()  # saturation reaches the bounds


def test_squash_around_a_rest_point():
    low, high = torch.tensor([-1.0, 0.0, 0.0]), torch.tensor([3.0, 2000.0, 10.0])
    rest = torch.tensor([0.0, 0.0, 10.0])  # inside, on the lower edge, on the upper edge
    raw = torch.linspace(-6, 6, 241).unsqueeze(1).expand(-1, 3).clone().requires_grad_()
    u = squash_into(raw, low, high, rest)
    assert (u >= low).all() and (u <= high).all()
    torch.testing.assert_close(u[120], rest)  # raw 0 -> rest
    assert (u[:, 1][:120] == 0).all() and (u[:, 2][121:] == 10).all()  # the edge's side is exact
    torch.testing.assert_close(u[-1], torch.tensor([3.0, 2000.0, 10.0]), atol=0, rtol=1e-4)
    torch.testing.assert_close(u[0], torch.tensor([-1.0, 0.0, 0.0]), atol=1e-3, rtol=0)
    u.sum().backward()
    assert (raw.grad > 0).all()  # monotone, and the constant side still passes a gradient back
    expected = torch.tensor([1.0, 2000.0, 10.0]) / torch.cosh(torch.tensor(1.0)) ** 2
    torch.testing.assert_close(raw.grad[100], expected)  # raw = -1: each side's own width
    # Without rest: the centre, as before.
    torch.testing.assert_close(squash_into(torch.zeros(1, 3), low, high)[0], (low + high) / 2)


def test_action_space_rest_is_checked():
    import pytest

    assert ActionSpace(("b",), (0.0,), (1.0,), rest=(0.0,)).squash(torch.zeros(2, 1)).eq(0).all()
    for rest in ((2.0,), (0.0, 0.0)):
        with pytest.raises(ValueError, match="rest"):
            ActionSpace(("b",), (0.0,), (1.0,), rest=rest)


def test_action_space_reach_makes_the_edges_exact_outputs():
    import pytest

    raw = torch.linspace(-6, 6, 241, dtype=torch.float64).reshape(-1, 1)
    plain = ActionSpace(("a",), (-2.0,), (3.0,))
    reaching = ActionSpace(("a",), (-2.0,), (3.0,), reach=1.001)
    assert torch.equal(plain.squash(raw), squash_into(raw, *plain.bounds(raw)))  # reach 1: the plain tanh
    assert plain.squash(raw).max() < 3.0 and plain.squash(raw).min() > -2.0
    u = reaching.squash(raw)
    assert u.max() == 3.0 and u.min() == -2.0 and (u[1:] >= u[:-1]).all()  # monotone, edges reached
    assert (u[raw[:, 0].abs() <= 3] == squash_into(raw, *plain.bounds(raw), reach=1.001)[raw[:, 0].abs() <= 3]).all()
    # With rest: both sides reach their edge, and zero still rests.
    brake = ActionSpace(("b",), (0.0,), (2000.0,), rest=(0.0,), reach=1.001)
    assert brake.squash(torch.tensor([[5.0], [0.0], [-5.0]])).flatten().tolist() == [2000.0, 0.0, 0.0]
    for reach in (0.5, 2.5, float("nan")):
        with pytest.raises(ValueError, match="reach"):
            ActionSpace(("a",), (0.0,), (1.0,), reach=reach)


def test_population_members_act_on_their_own_block(toy):
    pop = AttackerPopulation(toy, members=3, hidden=(5,), generator=torch.Generator().manual_seed(1))
    obs, z = torch.randn(3 * 4, 2), torch.randn(3 * 4, 1)
    out = pop(obs, z)
    assert out.shape == (12, 1)
    for k in range(3):
        x = torch.cat([obs[4 * k: 4 * (k + 1)], z[4 * k: 4 * (k + 1)]], dim=1)
        h = torch.nn.functional.leaky_relu(x @ pop.net.weights[0][k] + pop.net.biases[0][k], 0.01)
        raw = h @ pop.net.weights[1][k] + pop.net.biases[1][k]
        torch.testing.assert_close(out[4 * k: 4 * (k + 1)], 0.5 * torch.tanh(raw))
    assert not torch.equal(pop.net.weights[0][0], pop.net.weights[0][1])


def test_initialisation_follows_the_seed():
    a = PopulationMLP(2, 3, (4, 4), 1, generator=torch.Generator().manual_seed(5))
    torch.manual_seed(123)  # the global RNG plays no part
    b = PopulationMLP(2, 3, (4, 4), 1, generator=torch.Generator().manual_seed(5))
    for p, q in zip(a.parameters(), b.parameters()):
        assert torch.equal(p, q)
    bound = 1 / 3**0.5
    assert a.weights[0].abs().max() <= bound


def test_reinitialise_touches_one_member(toy):
    pop = AttackerPopulation(toy, members=2, generator=torch.Generator().manual_seed(0))
    before = [p.detach().clone() for p in pop.parameters()]
    pop.reinitialise([1], torch.Generator().manual_seed(99))
    for old, new in zip(before, pop.parameters()):
        assert torch.equal(old[0], new[0]) and not torch.equal(old[1], new[1])


class _Leaning(DoubleIntegrator):
    """The toy with a classical law to learn a residual on: a PD in raw (pre-squash) units."""

    def defender_prior(self, obs):
        return -(2.0 * obs[:, :1] + 1.5 * obs[:, 1:2])


def test_residual_defender_starts_as_its_prior_and_learns():
    system = _Leaning()
    defender = Defender(system, (8,), generator=torch.Generator().manual_seed(0), residual=True)
    obs = torch.randn(64, 2)
    prior = system.defender_action.squash(system.defender_prior(obs))
    assert torch.equal(defender(obs), prior)  # the last layer starts at zero
    opt = torch.optim.Adam(defender.parameters(), lr=0.05)
    for _ in range(50):  # learn to play +0.5 whatever the prior says
        opt.zero_grad()
        ((defender(obs) - 0.5) ** 2).mean().backward()
        opt.step()
    assert ((defender(obs) - 0.5) ** 2).mean() < 0.5 * ((prior - 0.5) ** 2).mean()


def test_residual_needs_a_prior(toy):
    assert not toy.has_defender_prior and _Leaning().has_defender_prior
    with pytest.raises(ConfigError, match="declares no defender_prior"):
        Defender(toy, residual=True)
    # Without the flag the weights are the plain defender's, drawn from the same generator.
    plain = Defender(_Leaning(), (4,), generator=torch.Generator().manual_seed(3))
    residual = Defender(_Leaning(), (4,), generator=torch.Generator().manual_seed(3), residual=True)
    assert torch.equal(plain.net.weights[0], residual.net.weights[0])
