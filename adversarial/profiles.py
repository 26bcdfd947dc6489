"""Scripted environments (and open-loop controllers) built from action profiles.

A :class:`Profile` says what one action component does over time: hold a level, run a
schedule of levels (a pulse), alternate between the box's extremes (bang-bang), follow a sine
or a smooth random curve. A :class:`Scripted` player gives every component of a player's
action its own profile, so a cart-pole attacker with two outputs (friction and target speed)
is ``Scripted(system, "attacker", {"mu": constant(0.5), "v_target": bang_bang(2.0)})``.

Levels are numbers in the component's unit, or ``"low"`` / ``"high"`` / ``"mid"``: the bound of
the box *in the current state* (:meth:`System.action_bounds`), so "full throttle" follows a
speed-dependent torque limit. Every action is clipped into that box.

Profiles are functions of time only (``t = step * system.dt``, in the system's time unit):
the same for every controller, which is what makes a scripted environment a fair test.
Deterministic profiles also give their whole sequence at once (:meth:`Profile.sequence`), for
certificates computed without a rollout.

Example:
    >>> import torch
    >>> from adversarial.system import ActionSpace
    >>> class Toy:  # the part of a System that Scripted uses
    ...     dt = 0.5
    ...     space = ActionSpace(("w",), (-0.5,), (0.5,))
    ...     def action_space(self, player): return self.space
    ...     def action_bounds(self, state, player): return self.space.bounds(state)
    >>> env = Scripted(Toy(), "attacker", {"w": bang_bang(1.0)})
    >>> s = torch.zeros(1, 2)
    >>> [env.act(s, s, i, env.reset(s))[0].item() for i in range(5)]
    [0.5, 0.5, -0.5, -0.5, 0.5]
"""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from adversarial.system import Environment, System, clip_into

__all__ = [
    "Level", "Profile", "Scripted",
    "bang_bang", "constant", "full_high", "full_low", "schedule", "sine", "smooth_random",
]

Level = float | str
"""A number in the component's unit, or ``"low"``, ``"high"`` or ``"mid"`` of its current box."""

# Phase boundaries are tested with this slack so that t = k * dt lands in the intended phase
# although k * dt is not exact in binary (20 * 0.05 = 1.0000000000000002).
_EPS = 1e-9


def _level(level: Level, low: Any, high: Any) -> Any:
    if isinstance(level, str):
        if level == "low":
            return low
        if level == "high":
            return high
        if level == "mid":
            return (low + high) / 2
        raise ValueError(f"a level is a number or 'low', 'high', 'mid', got {level!r}")
    return float(level)


def _check_level(level: Level) -> Level:
    if isinstance(level, str) and level not in ("low", "high", "mid"):
        raise ValueError(f"a level is a number or 'low', 'high', 'mid', got {level!r}")
    if not isinstance(level, str) and not math.isfinite(float(level)):
        raise ValueError(f"a level must be finite, got {level!r}")
    return level


class Profile(abc.ABC):
    """One action component over time. Subclasses implement :meth:`value` (and :meth:`reset`
    when they draw something per rollout)."""

    def reset(self, batch: int, generator: torch.Generator | None, dtype: torch.dtype,
              device: torch.device) -> Any:
        """Per-rollout memory for ``batch`` rollouts (default: none)."""
        return None

    @abc.abstractmethod
    def value(self, t: float, low: Any, high: Any, memory: Any) -> Any:
        """The component at time ``t``: a float or a ``[B]`` tensor (clipped afterwards).

        ``low`` and ``high`` are the component's bounds now (floats, 0-dim or ``[B]`` tensors).
        """

    def sequence(self, steps: int, dt: float, low: float, high: float) -> np.ndarray:
        """The values at ``t = 0, dt, .., (steps - 1) dt`` in a fixed box, clipped (``[steps]``).

        Raises:
            TypeError: the profile is random (it has no fixed sequence).
        """
        return np.clip([float(self.value(i * dt, low, high, None)) for i in range(steps)], low, high)


class _Constant(Profile):
    def __init__(self, level: Level) -> None:
        self.level = _check_level(level)

    def value(self, t: float, low: Any, high: Any, memory: Any) -> Any:
        return _level(self.level, low, high)

    def __repr__(self) -> str:
        return f"constant({self.level!r})"


class _Schedule(Profile):
    def __init__(self, segments: Sequence[tuple[float, Level]], repeat: bool) -> None:
        if not segments:
            raise ValueError("schedule: give at least one (duration, level) segment")
        self.ends, self.levels, end = [], [], 0.0
        for duration, level in segments:
            if not duration > 0:
                raise ValueError(f"schedule: durations must be > 0, got {duration!r}")
            end += duration
            self.ends.append(end)
            self.levels.append(_check_level(level))
        if repeat and not math.isfinite(end):
            raise ValueError("schedule: a repeating schedule needs finite durations")
        self.repeat = repeat

    def value(self, t: float, low: Any, high: Any, memory: Any) -> Any:
        x = t + _EPS
        if self.repeat:
            x %= self.ends[-1]
        for end, level in zip(self.ends, self.levels):
            if x < end:
                return _level(level, low, high)
        return _level(self.levels[-1], low, high)

    def __repr__(self) -> str:
        return f"schedule(ends={self.ends}, levels={self.levels}, repeat={self.repeat})"


class _BangBang(Profile):
    def __init__(self, half_period: float, first: str) -> None:
        if not half_period > 0:
            raise ValueError(f"bang_bang: half_period must be > 0, got {half_period!r}")
        if first not in ("high", "low"):
            raise ValueError(f"bang_bang: first must be 'high' or 'low', got {first!r}")
        self.half_period, self.first = half_period, first

    def value(self, t: float, low: Any, high: Any, memory: Any) -> Any:
        starts = math.floor(t / self.half_period + _EPS) % 2 == 0
        high_now = starts == (self.first == "high")
        return high if high_now else low

    def __repr__(self) -> str:
        return f"bang_bang({self.half_period}, first={self.first!r})"


class _Sine(Profile):
    def __init__(self, amplitude: float, period: float, offset: Level, phase: float) -> None:
        if not period > 0:
            raise ValueError(f"sine: period must be > 0, got {period!r}")
        self.amplitude, self.period, self.offset, self.phase = amplitude, period, _check_level(offset), phase

    def value(self, t: float, low: Any, high: Any, memory: Any) -> Any:
        wave = self.amplitude * math.sin(2 * math.pi * t / self.period + self.phase)
        return _level(self.offset, low, high) + wave


class _SmoothRandom(Profile):
    def __init__(self, terms: int, amplitude: tuple[float, float], frequency: tuple[float, float],
                 offset: Level) -> None:
        if terms < 1:
            raise ValueError(f"smooth_random: terms must be >= 1, got {terms}")
        for name, (lo, hi) in (("amplitude", amplitude), ("frequency", frequency)):
            if not 0 <= lo <= hi:
                raise ValueError(f"smooth_random: {name} must be a range 0 <= lo <= hi, got {(lo, hi)}")
        self.terms, self.amplitude, self.frequency = terms, amplitude, frequency
        self.offset = _check_level(offset)

    def reset(self, batch: int, generator: torch.Generator | None, dtype: torch.dtype,
              device: torch.device) -> Any:
        gen = generator if generator is not None else torch.Generator().manual_seed(0)
        draw = torch.rand(batch, self.terms, 3, generator=gen, dtype=torch.float64, device=gen.device)
        (a0, a1), (f0, f1) = self.amplitude, self.frequency
        amplitude = a0 + (a1 - a0) * draw[..., 0]
        frequency = f0 + (f1 - f0) * draw[..., 1]
        phase = 2 * math.pi * draw[..., 2]
        like = dict(dtype=dtype, device=device)
        return amplitude.to(**like), frequency.to(**like), phase.to(**like)

    def value(self, t: float, low: Any, high: Any, memory: Any) -> Any:
        if memory is None:
            raise TypeError("smooth_random is drawn per rollout: it has no fixed sequence")
        amplitude, frequency, phase = memory
        return (amplitude * torch.sin(2 * math.pi * frequency * t + phase)).sum(-1) + _level(
            self.offset, low, high)


def constant(level: Level) -> Profile:
    """Hold ``level`` (a number, or ``"low"``/``"high"``/``"mid"`` of the current box)."""
    return _Constant(level)


def full_low() -> Profile:
    """The lower bound of the box at every step (full brake, full reverse)."""
    return _Constant("low")


def full_high() -> Profile:
    """The upper bound of the box at every step (full throttle)."""
    return _Constant("high")


def schedule(segments: Sequence[tuple[float, Level]], *, repeat: bool = True) -> Profile:
    """Piecewise-constant levels: ``[(duration, level), ...]``, repeated (a pulse train) or not
    (the last level then holds for ever; ``math.inf`` is a valid last duration).

    Example:
        >>> schedule([(1.0, 0.0), (1.0, "high")]).sequence(6, 0.5, -2.0, 2.0).tolist()
        [0.0, 0.0, 2.0, 2.0, 0.0, 0.0]
    """
    return _Schedule(segments, repeat)


def bang_bang(half_period: float, *, first: str = "high") -> Profile:
    """The box's extremes in turn, switching every ``half_period`` (``first``: ``"high"``/``"low"``)."""
    return _BangBang(half_period, first)


def sine(amplitude: float, period: float, *, offset: Level = "mid", phase: float = 0.0) -> Profile:
    """``offset + amplitude * sin(2 pi t / period + phase)`` (clipped to the box)."""
    return _Sine(amplitude, period, offset, phase)


def smooth_random(terms: int = 3, *, amplitude: tuple[float, float] = (1.0, 3.0),
                  frequency: tuple[float, float] = (0.05, 0.5), offset: Level = "mid") -> Profile:
    """A smooth random curve, drawn per rollout: ``offset + sum_k A_k sin(2 pi f_k t + p_k)``.

    ``A_k ~ U(amplitude)``, ``f_k ~ U(frequency)`` (cycles per time unit), ``p_k ~ U(0, 2 pi)``,
    ``terms`` terms, drawn at reset from the rollout's generator (a fixed default generator
    if none is given), so a seed fixes them.
    """
    return _SmoothRandom(terms, amplitude, frequency, offset)


class Scripted(Environment):
    """A player that follows one :class:`Profile` per action component, clipped into its box.

    Args:
        system: supplies ``dt`` and the (possibly state-dependent) box,
            :meth:`System.action_bounds`.
        player: ``"attacker"`` (a scripted environment) or ``"defender"`` (an open-loop
            controller, e.g. the best response to a known environment).
        profiles: action component name -> profile, one for every component of the player.

    Raises:
        ValueError: a component without a profile, or a name the player's action lacks.
    """

    def __init__(self, system: System, player: str, profiles: Mapping[str, Profile]) -> None:
        names = system.action_space(player).names
        unknown = sorted(set(profiles) - set(names))
        missing = [n for n in names if n not in profiles]
        if unknown or missing:
            raise ValueError(f"Scripted {player}: profiles must name each of {list(names)} once; "
                             f"unknown {unknown}, missing {missing}")
        self.system, self.player = system, player
        self.profiles = [profiles[n] for n in names]

    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        memories = [p.reset(state.shape[0], generator, state.dtype, state.device) for p in self.profiles]
        low, high = self.system.action_bounds(state, self.player)
        if low.dim() > 1 or high.dim() > 1:
            return _ScriptedMemory(memories, None, None, {}, {})
        # A fixed box (the declared one, [dim]): the profiles see each bound as one 0-dim
        # tensor, the same objects at every step, so that an action made of numbers and bounds
        # is recognised and built once per rollout (building it was a sixth of a cart-pole
        # training step). The values are those of the per-row bounds, bit for bit.
        box = (list(low.unbind()), list(high.unbind()))
        marks = {id(b): (side, i) for side, bounds in zip(("low", "high"), box) for i, b in enumerate(bounds)}
        return _ScriptedMemory(memories, (low, high), box, marks, {})

    def act(self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any
            ) -> tuple[torch.Tensor, Any]:
        t = step * self.system.dt
        batch = state.shape[0]
        if memory.box is None:
            low, high = (b.expand(batch, -1) for b in self.system.action_bounds(state, self.player))
            values = [profile.value(t, low[:, i], high[:, i], mem)
                      for i, (profile, mem) in enumerate(zip(self.profiles, memory.profiles))]
            return _stacked(values, batch, state, low, high), memory
        values = [profile.value(t, lo, hi, mem)
                  for profile, lo, hi, mem in zip(self.profiles, *memory.box, memory.profiles)]
        low, high = memory.bounds
        key = tuple(memory.marks.get(id(v), None) if isinstance(v, torch.Tensor) else float(v)
                    for v in values)
        if None in key:  # a value computed this step (a sine, a random curve): built anew
            return _stacked(values, batch, state, low, high), memory
        action = memory.actions.get(key)
        if action is None:
            action = clip_into(torch.stack([v if isinstance(v, torch.Tensor) else state.new_tensor(v)
                                            for v in values]), low, high)
            memory.actions[key] = action
        return action.expand(batch, -1), memory


def _stacked(values: list[Any], batch: int, like: torch.Tensor, low: torch.Tensor,
             high: torch.Tensor) -> torch.Tensor:
    """``[batch, dim]``: the components (numbers, 0-dim or ``[batch]`` tensors), clipped."""
    columns = [v.expand(batch) if isinstance(v, torch.Tensor) else like.new_full((batch,), v)
               for v in values]
    return clip_into(torch.stack(columns, dim=-1), low, high)


@dataclass
class _ScriptedMemory:
    """A :class:`Scripted` player's rollout memory: its profiles'; with a fixed box (else
    ``None``), the box ``(low, high)``, its bounds as 0-dim tensors ``(lows, highs)``, their ids
    (``id -> ("low" | "high", component)``) and the actions built so far, by their values' key."""

    profiles: list[Any]
    bounds: tuple[torch.Tensor, torch.Tensor] | None
    box: tuple[list[torch.Tensor], list[torch.Tensor]] | None
    marks: dict[int, tuple[str, int]]
    actions: dict[tuple[Any, ...], torch.Tensor]
