"""Networks: squashing into the action box, the vectorised population, seeded initialisation."""

from __future__ import annotations

import torch

from adversarial.policies import AttackerPopulation, Defender, PopulationMLP


def test_squash_keeps_actions_in_the_box(toy):
    defender = Defender(toy, (4,), generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        for p in defender.parameters():
            p.mul_(1e4)  # saturate
        u = defender(torch.randn(256, 2) * 100)
    assert u.min() >= -1.0 and u.max() <= 1.0
    assert (u.abs() > 0.99).any()  # saturation reaches the bounds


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
