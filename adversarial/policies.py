"""Attacker and defender networks, and their wrapping as Environment / Controller.

* :class:`Defender`: ``o_a -> u_a``, an MLP on the system's normalised defender observation,
  squashed into ``defender_action`` (paper: 2 hidden layers of 10, LeakyReLU).
* :class:`AttackerPopulation`: ``K`` independent attackers ``(o_e, z) -> u_e``, evaluated in one
  batched matrix product (parameters have a leading ``[K]`` dimension); ``K = 1`` is the paper's
  single attacker (1 hidden layer of 10). A batch of ``K * B`` states is split into ``K`` blocks,
  member ``k`` acting on block ``k``.

Initialisation draws from an explicit generator (uniform in ``±1/sqrt(fan_in)``, as
``torch.nn.Linear``), so that a seed fixes the networks whatever else used the global RNG.

Example:
    >>> import torch
    >>> net = PopulationMLP(2, 3, (4,), 1, generator=torch.Generator().manual_seed(0))
    >>> net(torch.zeros(2, 5, 3)).shape
    torch.Size([2, 5, 1])
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from adversarial.errors import ConfigError
from adversarial.system import Controller, Environment, System, squash_into

__all__ = ["AttackerEnvironment", "AttackerPopulation", "Defender", "DefenderController",
           "PopulationMLP"]

_SLOPE = 0.01  # LeakyReLU negative slope (torch's default)


class PopulationMLP(nn.Module):
    """``K`` independent MLPs of the same shape, applied block-wise: ``[K, B, in] -> [K, B, out]``.

    Args:
        members: K.
        in_dim, out_dim: input and output widths.
        hidden: hidden widths; LeakyReLU after each hidden layer, none after the last.
        generator: source of the initial weights.
        dtype: parameter dtype.
    """

    def __init__(
        self,
        members: int,
        in_dim: int,
        hidden: Sequence[int],
        out_dim: int,
        *,
        generator: torch.Generator | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        widths = [in_dim, *hidden, out_dim]
        self.members = members
        self.weights = nn.ParameterList(
            nn.Parameter(torch.empty(members, a, b, dtype=dtype)) for a, b in zip(widths, widths[1:])
        )
        self.biases = nn.ParameterList(
            nn.Parameter(torch.empty(members, b, dtype=dtype)) for b in widths[1:]
        )
        self.reset_parameters(generator)

    @torch.no_grad()
    def reset_parameters(
        self, generator: torch.Generator | None = None, members: Sequence[int] | None = None
    ) -> None:
        """Re-draw the weights of ``members`` (default: all) from ``generator``."""
        idx = list(range(self.members)) if members is None else list(members)
        for w, b in zip(self.weights, self.biases):
            bound = 1.0 / math.sqrt(w.shape[1])
            for k in idx:
                # Drawn on the CPU so that a seed gives the same networks on every device.
                for p in (w[k], b[k]):
                    fresh = torch.rand(p.shape, generator=generator, dtype=torch.float64)
                    p.copy_(((2 * fresh - 1) * bound).to(p.dtype))

    def layers(self) -> list[tuple[nn.Parameter, nn.Parameter]]:
        """``(weight [K, in, out], bias [K, out])`` of each layer, input first."""
        # Read from the lists' own dicts: ParameterList's indexing costs more than a layer's
        # arithmetic on a rollout's batch (the networks run once per time step).
        return list(zip(self.weights._parameters.values(), self.biases._parameters.values()))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x [K, B, in]`` -> ``[K, B, out]``."""
        *hidden, (w_out, b_out) = self.layers()
        for w, b in hidden:
            x = torch.nn.functional.leaky_relu(torch.baddbmm(self._rows(b), x, w), _SLOPE)
        return torch.baddbmm(self._rows(b_out), x, w_out)

    def _rows(self, bias: torch.Tensor) -> torch.Tensor:
        """``bias [K, out]`` broadcastable to ``[K, B, out]``."""
        # One member's [1, out] broadcasts as it is: an unsqueeze per layer and step, with its
        # backward, costs as much as a small layer's arithmetic.
        return bias if self.members == 1 else bias.unsqueeze(1)


def _cpu_generator(generator: torch.Generator | None) -> torch.Generator | None:
    return generator if generator is None or generator.device.type == "cpu" else None


def _squash(system: System, player: str, raw: torch.Tensor, state: torch.Tensor | None) -> torch.Tensor:
    """``raw`` squashed into the player's box in ``state`` (the declared box without a state)."""
    space = system.action_space(player)
    declared = space.bounds(raw)
    low, high = declared if state is None else system.action_bounds(state, player)
    if low is declared[0] and high is declared[1]:  # the declared box (shared tensors)
        return space.squash(raw)
    return squash_into(raw, low.to(raw.dtype), high.to(raw.dtype), space.rest_point(raw), space.reach)


class Defender(nn.Module):
    """The defender ``D(theta_D, o_a) -> u_a``: ``[B, Oa]`` raw observations -> ``[B, A]`` actions.

    Args:
        system: supplies observation normalisation and the action box.
        hidden: hidden widths.
        generator: CPU generator for the initial weights.
        dtype: parameter dtype.
        residual: add the system's classical law (:meth:`System.defender_prior`) to the
            network's raw output; the network's last layer then starts at zero, so the
            untrained defender plays the prior.

    Raises:
        ConfigError: ``residual`` for a system that declares no prior.
    """

    def __init__(
        self,
        system: System,
        hidden: Sequence[int] = (10, 10),
        *,
        generator: torch.Generator | None = None,
        dtype: torch.dtype = torch.float32,
        residual: bool = False,
    ) -> None:
        super().__init__()
        self.system = system
        copies = int(getattr(system, "defender_copies", 1))
        n_obs, n_act = len(system.defender_obs), system.defender_action.dim
        if copies < 1 or n_obs % copies or n_act % copies:
            raise ValueError(f"{type(system).__name__}: defender_copies = {copies} must divide "
                             f"the {n_obs} observations and the {n_act} actions")
        self.net = PopulationMLP(
            1, n_obs // copies, hidden, n_act // copies,
            generator=_cpu_generator(generator), dtype=dtype,
        )
        if residual and not system.has_defender_prior:
            raise ConfigError(f"defender_residual: the {getattr(system, 'name', type(system).__name__)} "
                              "system declares no defender_prior")
        self.residual = bool(residual)
        if self.residual:
            with torch.no_grad():
                for p in self.net.layers()[-1]:
                    p.zero_()

    def forward(self, obs: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        """``u_a [B, A]``, squashed into ``system.action_bounds(state, "defender")`` (the declared
        box when ``state`` is ``None``)."""
        first, _ = self.net.layers()[0]
        x = self.system.normalise_defender_obs(obs).to(first.dtype)
        in_dim = first.shape[1]
        # Every agent's block is one row of the shared network: [B, K * in] -> [1, B * K, in].
        out = self.net(x.reshape(1, -1, in_dim)).reshape(obs.shape[0], -1)
        if self.residual:
            out = out + self.system.defender_prior(obs).to(out.dtype)
        return _squash(self.system, "defender", out, state)


class AttackerPopulation(nn.Module):
    """``K`` attackers ``A_k(theta_k, o_e, z) -> u_e``: ``[K*B, Oe]``, ``[K*B, Z]`` -> ``[K*B, E]``.

    Row block ``k`` (rows ``k*B .. (k+1)*B - 1``) is acted on by member ``k``.

    ``bias_spread`` diversifies the population: member ``k``'s output bias starts at
    ``bias_spread * (2k / (K-1) - 1)`` (raw units, before the tanh squash), so that the members
    start from behaviours spread across the action box (e.g. K = 4, spread 2: from about -96%
    to +96% of the box's half-width) instead of all near its centre. Gradient descent on J is
    local; members started in different basins find attacks a centred start never reaches.
    """

    def __init__(
        self,
        system: System,
        members: int = 1,
        hidden: Sequence[int] = (10,),
        noise_dim: int | None = None,
        *,
        generator: torch.Generator | None = None,
        dtype: torch.dtype = torch.float32,
        bias_spread: float = 0.0,
    ) -> None:
        super().__init__()
        self.system = system
        self.bias_spread = bias_spread
        self.noise_dim = system.noise_dim if noise_dim is None else noise_dim
        self.members = members
        self.net = PopulationMLP(
            members, len(system.attacker_obs) + self.noise_dim, hidden, system.attacker_action.dim,
            generator=_cpu_generator(generator), dtype=dtype,
        )
        self._spread(range(members))

    @classmethod
    def joined(cls, *populations: AttackerPopulation) -> AttackerPopulation:
        """One population whose members are those of ``populations``, in order (same system,
        widths and noise; the parameters copied, ``requires_grad`` off).

        Example:
            >>> from adversarial.registry import load_plugin, make_system
            >>> platoon = make_system(load_plugin("platoon"))
            >>> a, b = AttackerPopulation(platoon, 2), AttackerPopulation(platoon, 3)
            >>> AttackerPopulation.joined(a, b).members
            5
        """
        first = populations[0]
        widths = [w.shape[2] for w in first.net.weights[:-1]]
        param = first.net.weights[0]
        # Initialised from a throwaway generator (overwritten below): no global random state used.
        out = cls(first.system, sum(p.members for p in populations), widths, first.noise_dim,
                  generator=torch.Generator().manual_seed(0), dtype=param.dtype).to(param.device)
        with torch.no_grad():
            for name, tensor in out.named_parameters():
                tensor.copy_(torch.cat([dict(p.named_parameters())[name] for p in populations]))
        return out.requires_grad_(False)

    def reinitialise(self, members: Sequence[int], generator: torch.Generator | None) -> None:
        """Fresh weights for the given members (an attacker restart)."""
        self.net.reset_parameters(_cpu_generator(generator), members)
        self._spread(members)

    @torch.no_grad()
    def _spread(self, members: Sequence[int]) -> None:
        if self.bias_spread == 0 or self.members == 1:
            return
        for k in members:
            self.net.biases[-1][k].fill_(self.bias_spread * (2 * k / (self.members - 1) - 1))

    def forward(self, obs: torch.Tensor, z: torch.Tensor, state: torch.Tensor | None = None
                ) -> torch.Tensor:
        """``u_e [K*B, E]``, squashed into ``system.action_bounds(state, "attacker")`` (the
        declared box when ``state`` is ``None``)."""
        k = self.members
        if obs.shape[0] % k:
            raise ValueError(f"batch of {obs.shape[0]} rows does not split into {k} attacker blocks")
        x = torch.cat([self.system.normalise_attacker_obs(obs), z], dim=-1)
        x = x.to(self.net.layers()[0][0].dtype).reshape(k, obs.shape[0] // k, -1)
        out = self.net(x).reshape(obs.shape[0], -1)
        return _squash(self.system, "attacker", out, state)


class DefenderController(Controller):
    """A :class:`Defender` as a memoryless :class:`~adversarial.system.Controller`."""

    learned = True  # a non-finite action of a network means training diverged (rollout's guard)

    def __init__(self, defender: Defender) -> None:
        self.defender = defender

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        return None

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any) -> tuple[torch.Tensor, Any]:
        return self.defender(obs, state).to(state.dtype), memory


class AttackerEnvironment(Environment):
    """An :class:`AttackerPopulation` as an :class:`~adversarial.system.Environment`.

    Draws fresh noise ``z ~ N(0, I)`` every step from the generator given to :meth:`reset`
    (the memory); rollouts from the same generator state are identical.
    """

    learned = True

    def __init__(self, population: AttackerPopulation) -> None:
        self.population = population

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        return generator

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any) -> tuple[torch.Tensor, Any]:
        z = torch.randn(
            (state.shape[0], self.population.noise_dim), generator=memory,
            dtype=state.dtype, device=state.device,
        )
        return self.population(obs, z, state).to(state.dtype), memory
