"""The system-plugin protocol: what a cyber-physical system must declare to be trained on.

A plugin is a subclass of :class:`System`. It is pure and batched: every method takes and returns
tensors whose first dimension is the batch ``B`` and never keeps per-rollout state on ``self``
(controllers and environments carry their own memory, see :class:`Controller`).

Shapes used throughout:

=========== ============ ==========================================================
name        shape        meaning
=========== ============ ==========================================================
state       ``[B, S]``   the physical state, ``S = len(state_names)``
u_a         ``[B, A]``   the defender's (agent's) action, inside ``defender_action``
u_e         ``[B, E]``   the attacker's (environment's) action, inside ``attacker_action``
o_a, o_e    ``[B, Oa]``  observations of the defender / attacker
trajectory  ``[B, T, S]`` states ``s_0 .. s_{T-1}``
=========== ============ ==========================================================

The dynamics follow the paper: ``s[i+1] = step(s[i], u_a[i], u_e[i], t[i])`` with the plugin's
``dt``; ``step`` must be differentiable in ``state``, ``u_a`` and ``u_e``.

A plugin is registered in its package's ``pyproject.toml``::

    [project.entry-points."adversarial.plugins"]
    mysystem = "mypackage.mysystem:MySystem"

and :func:`adversarial.check_system` tests it for conformance.
"""

from __future__ import annotations

import abc
import enum
import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import torch

from adversarial.errors import ConfigError, PluginError
from adversarial.params import build
from adversarial.plotting import default_panels, plot_runs, spec_thresholds

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "ActionSpace", "Controller", "Environment", "NoParams", "Signal", "System", "Verdict",
    "certified_names", "clip_into", "squash_into",
]


class Verdict(enum.IntEnum):
    """What :meth:`System.certify` proves about a test state (stored as int64 codes).

    ``VIABLE``: a defender strategy exists that meets every requirement against every admissible
    environment; ``LOST``: some fixed environment behaviour defeats every defender;
    ``UNDETERMINED``: neither is proved. The members are ints, so they compare with code arrays.

    Example:
        >>> import numpy as np
        >>> codes = np.array([Verdict.VIABLE, Verdict.LOST, Verdict.LOST])
        >>> int((codes == Verdict.LOST).sum()), Verdict(1).name
        (2, 'VIABLE')
    """

    UNDETERMINED = 0
    VIABLE = 1
    LOST = 2


@dataclass(frozen=True)
class Signal:
    """A named signal exposed to STL: its meaning and unit (for tables, docs and plots)."""

    name: str
    unit: str = ""
    description: str = ""


def squash_into(raw: torch.Tensor, low: torch.Tensor, high: torch.Tensor,
                rest: torch.Tensor | None = None, reach: float = 1.0) -> torch.Tensor:
    """Map unbounded ``raw [B, dim]`` into ``[low, high]``: ``mid + half * tanh(raw)``.

    ``low`` and ``high`` broadcast against ``raw`` (``[dim]`` for a fixed box, ``[B, dim]`` for a
    state-dependent one, see :meth:`System.action_bounds`). The one squash of the project: the
    networks of :mod:`adversarial.policies` and :meth:`ActionSpace.squash` both use it.

    With ``rest`` (broadcast likewise, clamped into the box) a zero ``raw`` maps to ``rest``
    instead of the centre, and each sign of ``raw`` has its own half-width:
    ``rest + (high - rest) tanh(raw)`` for ``raw >= 0``, ``rest + (rest - low) tanh(raw)`` below.
    A ``rest`` on an edge (a brake whose untrained output is "off") makes one side constant,
    ``low`` (or ``high``) exactly; that side passes back the other side's gradient
    (straight-through), so a network whose output sits in it still learns to leave it.

    With ``reach > 1`` the tanh is scaled by ``reach`` and clipped to ``[-1, 1]``, so the box's
    edges are outputs a network gives at a finite ``raw`` (``|raw| >= atanh(1 / reach)``), not
    only in the limit: a player whose best move is the edge itself (full throttle, the
    witness of a certificate) can play it exactly. ``reach = 1`` is the plain tanh.

    Example:
        >>> squash_into(torch.tensor([[0.0, 50.0]]), torch.tensor([-1.0, 0.0]), torch.tensor([3.0, 2.0]))
        tensor([[1., 2.]])
        >>> edge = torch.tensor([[5.0]], dtype=torch.float64)
        >>> lo, hi = torch.zeros(1, dtype=torch.float64), torch.ones(1, dtype=torch.float64)
        >>> squash_into(edge, lo, hi).item() < 1.0, squash_into(edge, lo, hi, reach=1.001).item()
        (True, 1.0)
        >>> raw = torch.tensor([[-1.0, 0.0, 1.0]], requires_grad=True)
        >>> u = squash_into(raw, torch.zeros(3), torch.full((3,), 2000.0), rest=torch.zeros(3))
        >>> u.sum().backward()  # the side below rest is constant, its gradient the other side's
        >>> [round(x, 1) for x in u[0].tolist()], [round(g, 1) for g in raw.grad[0].tolist()]
        ([0.0, 0.0, 1523.2], [839.9, 2000.0, 839.9])
    """
    t = _tanh(raw, reach)
    if rest is None:
        mid, half = _centre(low, high)
        return mid + half * t
    rest = torch.minimum(torch.maximum(rest, low), high)
    up, down = high - rest, rest - low
    width = torch.where(t >= 0, up, down)
    # Where the side's width is zero, the gradient is the other side's (straight-through).
    slope = torch.where(width > 0, width, torch.where(t >= 0, down, up))
    return rest + width * t.detach() + slope * (t - t.detach())


def _tanh(raw: torch.Tensor, reach: float) -> torch.Tensor:
    return torch.tanh(raw) if reach == 1 else (reach * torch.tanh(raw)).clamp(-1.0, 1.0)


def _centre(low: torch.Tensor, high: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return (high + low) / 2, (high - low) / 2


def clip_into(u: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Clamp ``u [B, dim]`` into ``[low, high]`` (broadcast as in :func:`squash_into`)."""
    return torch.maximum(torch.minimum(u, high), low)


@functools.lru_cache(maxsize=256)
def _box(low: tuple[float, ...], high: tuple[float, ...], dtype: torch.dtype, device: torch.device
         ) -> tuple[torch.Tensor, torch.Tensor]:
    # Cached: a rollout asks for the same box every step; building two tensors each time costs
    # as much as the arithmetic of a small system. The tensors are shared: never write into them.
    return (torch.tensor(low, dtype=dtype, device=device),
            torch.tensor(high, dtype=dtype, device=device))


@functools.lru_cache(maxsize=256)
def _box_centre(low: tuple[float, ...], high: tuple[float, ...], dtype: torch.dtype,
                device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    # Cached as the box is: a network squashes into the same box at every step.
    return _centre(*_box(low, high, dtype, device))


@dataclass(frozen=True)
class ActionSpace:
    """A box of actions; networks' raw outputs are squashed into it (see :meth:`squash`).

    ``rest`` (optional, one value per component inside the box) is the action of a zero raw
    output, the networks' untrained behaviour; by default the box's centre. A brake whose
    untrained value should be "off" declares ``rest`` at its lower edge (see :func:`squash_into`).
    ``reach`` (default 1, at least 1) above 1 makes the box's edges exact outputs of the squash
    (see :func:`squash_into`), for a player whose strongest move is an edge.

    Example:
        >>> space = ActionSpace(("a",), low=(-5.0,), high=(5.0,), units=("m/s^2",))
        >>> space.squash(torch.tensor([[0.0], [100.0]])).tolist()
        [[0.0], [5.0]]
        >>> brake = ActionSpace(("T_b",), (0.0,), (2000.0,), ("Nm",), rest=(0.0,))
        >>> [round(x, 1) for x in brake.squash(torch.tensor([[-1.0], [0.0], [1.0]]))[:, 0].tolist()]
        [0.0, 0.0, 1523.2]
    """

    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    units: tuple[str, ...] = ()
    rest: tuple[float, ...] | None = None
    reach: float = 1.0

    def __post_init__(self) -> None:
        if not 1.0 <= self.reach <= 2.0:  # NaN fails the comparison too
            raise ValueError(f"ActionSpace: reach must be a number in [1, 2], got {self.reach!r}")
        if not (len(self.names) == len(self.low) == len(self.high)):
            raise ValueError("ActionSpace: names, low and high must have the same length")
        if any(lo >= hi for lo, hi in zip(self.low, self.high)):
            raise ValueError(f"ActionSpace: every low must be < high, got {self.low} / {self.high}")
        if self.rest is not None and (
                len(self.rest) != len(self.names)
                or not all(lo <= r <= hi for lo, r, hi in zip(self.low, self.rest, self.high))):
            raise ValueError(f"ActionSpace: rest must have one value per component inside the box, "
                             f"got {self.rest} for {self.low} / {self.high}")

    @property
    def dim(self) -> int:
        return len(self.names)

    def bounds(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(low, high)`` as tensors of shape ``[dim]`` with ``like``'s dtype and device (shared,
        read-only)."""
        return _box(tuple(self.low), tuple(self.high), like.dtype, like.device)

    def rest_point(self, like: torch.Tensor) -> torch.Tensor | None:
        """:attr:`rest` as a ``[dim]`` tensor with ``like``'s dtype and device (``None``: the
        centre of whatever box the squash uses)."""
        return None if self.rest is None else _box(tuple(self.rest), tuple(self.rest), like.dtype, like.device)[0]

    def squash(self, raw: torch.Tensor) -> torch.Tensor:
        """Map unbounded ``raw [B, dim]`` into the box: ``mid + half * tanh(raw)`` (or around
        :attr:`rest`, see :func:`squash_into`).

        A network's output of order one reaches the whole box (an output of +-2 is already 96%
        of full throttle), so a policy can learn bang-bang actions in a few steps; an identity
        slope in physical units would ask it to grow its weights tenfold first.
        """
        if self.rest is None:  # squash_into's arithmetic, the centre and half-widths cached
            mid, half = _box_centre(tuple(self.low), tuple(self.high), raw.dtype, raw.device)
            return mid + half * _tanh(raw, self.reach)
        return squash_into(raw, *self.bounds(raw), self.rest_point(raw), self.reach)

    def clip(self, u: torch.Tensor) -> torch.Tensor:
        """Clamp ``u [B, dim]`` into the box (for scripted controllers and environments)."""
        return clip_into(u, *self.bounds(u))


class Controller(abc.ABC):
    """A defender-side policy with memory (a classical baseline, or the trained defender).

    ``reset`` is called once per rollout with the initial states and returns the memory (any
    pytree of tensors, or ``None``); ``act`` maps observations to actions and new memory.
    """

    @abc.abstractmethod
    def reset(self, state: torch.Tensor, generator: torch.Generator | None = None) -> Any:
        """Memory for a batch of rollouts starting at ``state [B, S]``."""

    @abc.abstractmethod
    def act(
        self, state: torch.Tensor, obs: torch.Tensor, step: int, memory: Any
    ) -> tuple[torch.Tensor, Any]:
        """Action ``[B, A]`` (inside the action box) and the new memory."""


class Environment(Controller):
    """An attacker-side policy with memory: the trained attacker or a scripted environment.

    Scripted environments may ignore ``state`` and ``obs`` entirely (constant, pulse, profile).
    """


@dataclass(frozen=True)
class NoParams:
    """The parameters of a system that has none."""


class System(abc.ABC):
    """Base class of every system plugin.

    Subclasses set the declarations and implement the abstract methods. Instances hold the
    resolved parameters (``dt`` and the physical constants ``params``), never rollout state.

    Declarations (class attributes are the simple way; a plugin whose declarations depend on its
    parameters sets them per instance in ``__init__`` after ``super().__init__``, or as
    properties -- the CLIs read them only from the instance):
        name: short name used on the command line (``advtrain --plugin NAME``).
        description: one line, shown by ``advtrain --list-plugins``.
        state_names: names of the state components, in order (``[B, S]``).
        signals: the signals exposed to STL, as :class:`Signal` objects.
        defender_action, attacker_action: :class:`ActionSpace` of each player.
        defender_obs, attacker_obs: names of the observation components.
        noise_dim: dimension of the attacker's noise ``z ~ N(0, I)``.
        defender_copies: ``K >= 1`` agents sharing one defender network (default 1). With
            ``K > 1``, ``defender_obs`` is ``K`` equal blocks (agent ``k``'s observation) and
            ``defender_action`` ``K`` equal blocks (agent ``k``'s action); the trainer's network
            maps one observation block to one action block and is applied to every block, so
            its weights do not depend on ``K`` (an n-car platoon's followers).
        default_spec: path of the default spec file (``.stl``).
        default_hparams: training hyperparameters (see ``adversarial.config``) this system
            prefers: ``H, h, iterations, attacker_steps, defender_steps, batch_size, ...``
            (not ``dt``: that is the attribute below).

    Class attributes with defaults:
        dt: the default sampling period, in the plugin's time unit (0.05 s unless the plugin says
            otherwise); ``advtrain --dt`` or the ``dt`` hyperparameter overrides it explicitly.
        Params: a frozen dataclass of the physical constants (typed, defaults, documented with
            ``field(metadata={"doc": ..., "unit": ...})``, range checks in its ``__post_init__``
            raising ``ValueError``); default :class:`NoParams`.
        evaluation_params: names of the ``Params`` fields ``adveval --system`` may change: the
            trained networks still fit a system that differs only in these (default: none).
        time_unit: the unit of ``dt`` and of the time axis (default ``"s"``; a thermostat in
            minutes says ``"min"``). Plots label time with it.

    Args:
        params: a ``Params`` instance, or a mapping of field name -> value (strings are parsed
            as the field's type), or ``None`` for the defaults.
        dt: the sampling period (``None``: the class's ``dt``).

    Raises:
        ConfigError: an unknown parameter, a value of the wrong type, one that ``Params``
            refuses, or a ``dt`` that is not a positive number.

    A plugin whose action box depends on the state (a motor's torque limit falls with its
    speed) overrides :meth:`action_bounds`; the declared :class:`ActionSpace` is then the
    envelope of every state's box.

    A plugin that overrides ``__init__`` keeps this signature, ``(params=None, *, dt=None)``:
    :func:`adversarial.registry.make_system` creates every plugin that way.
    """

    name: ClassVar[str]
    description: ClassVar[str]
    state_names: tuple[str, ...]
    signals: tuple[Signal, ...]
    defender_action: ActionSpace
    attacker_action: ActionSpace
    defender_obs: tuple[str, ...]
    attacker_obs: tuple[str, ...]
    noise_dim: int = 2
    defender_copies: int = 1
    default_spec: Path
    default_hparams: Mapping[str, Any] = {}
    time_unit: str = "s"

    dt: float = 0.05
    Params: ClassVar[type] = NoParams
    evaluation_params: ClassVar[tuple[str, ...]] = ()

    def __init__(self, params: Any = None, *, dt: float | None = None) -> None:
        label = f"{getattr(self, 'name', type(self).__name__)} system parameter"
        params_cls = type(self).Params
        if params is None or isinstance(params, params_cls):
            self.params = params if params is not None else build(params_cls, {}, where="", what=label)
        elif isinstance(params, Mapping):
            self.params = build(params_cls, params, where="", what=label)
        else:
            raise ConfigError(f"{label}s: expected a {params_cls.__name__} or a mapping, "
                              f"got {type(params).__name__}")
        self.dt = _check_dt(type(self).dt if dt is None else dt, getattr(self, "name", ""))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(params={self.params!r}, dt={self.dt!r})"

    # --- dynamics -------------------------------------------------------------------------

    @abc.abstractmethod
    def step(
        self, state: torch.Tensor, u_a: torch.Tensor, u_e: torch.Tensor, t: float
    ) -> torch.Tensor:
        """Next state ``[B, S]`` from ``state [B, S]``, ``u_a [B, A]``, ``u_e [B, E]`` at time t."""

    @abc.abstractmethod
    def observe_defender(self, state: torch.Tensor) -> torch.Tensor:
        """Defender observation ``[B, len(defender_obs)]``."""

    @abc.abstractmethod
    def observe_attacker(self, state: torch.Tensor) -> torch.Tensor:
        """Attacker observation ``[B, len(attacker_obs)]``."""

    @abc.abstractmethod
    def signal_values(self, trajectory: torch.Tensor) -> dict[str, torch.Tensor]:
        """STL signals of a trajectory ``[B, T, S]``: name -> ``[B, T]``, one per ``signals``."""

    # --- action boxes --------------------------------------------------------------------

    def action_space(self, player: str) -> ActionSpace:
        """The declared box of ``player`` (``"defender"`` or ``"attacker"``)."""
        if player == "defender":
            return self.defender_action
        if player == "attacker":
            return self.attacker_action
        raise ValueError(f"player must be 'defender' or 'attacker', got {player!r}")

    def action_bounds(self, state: torch.Tensor, player: str) -> tuple[torch.Tensor, torch.Tensor]:
        """``(low, high)`` of ``player``'s admissible actions in ``state [B, S]``.

        Each broadcasts to ``[B, dim]``. The default is the declared, fixed box (shape ``[dim]``);
        a plugin whose box depends on the state returns ``[B, dim]`` tensors, inside the declared
        box (the envelope) and differentiable or not as it likes. Every player honours it: the
        networks squash into it (:func:`squash_into`), the shared scripted environments and PID
        (:mod:`adversarial.profiles`, :mod:`adversarial.pid`) clip into it, the rollout's guard
        rejects actions outside it.

        Example:
            >>> class Motor(System):  # doctest: +SKIP
            ...     def action_bounds(self, state, player):
            ...         if player == "attacker":
            ...             return super().action_bounds(state, player)
            ...         limit = torque_limit(state[:, 1:2])  # [B, 1], falls with speed
            ...         return -limit, limit
        """
        return self.action_space(player).bounds(state)

    def normalise_defender_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Scale defender observations to order one for the network (default: identity)."""
        return obs

    def normalise_attacker_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Scale attacker observations to order one for the network (default: identity)."""
        return obs

    def defender_prior(self, obs: torch.Tensor) -> torch.Tensor:
        """A classical law for a residual defender (``defender_residual = true``): raw actions
        ``[B, A]`` for defender observations ``obs [B, Oa]`` (unnormalised).

        *Raw* means before the squash into the action box (:func:`squash_into`): the defender
        plays ``squash(prior(o) + net(o))``. For a box centred on zero, ``u / half_width`` is
        the law ``u`` where the squash is linear, saturating smoothly at the edges. It must be
        differentiable in ``obs`` or constant in it (the rollout backpropagates through it).
        The default declares none: a residual defender on such a system is a configuration
        error.

        Example:
            >>> class Lean(System):  # doctest: +SKIP
            ...     def defender_prior(self, obs):
            ...         return -(obs @ GAINS)[:, None] / FORCE_MAX
        """
        raise NotImplementedError(f"{type(self).__name__} declares no defender_prior")

    @property
    def has_defender_prior(self) -> bool:
        """Whether the system overrides :meth:`defender_prior`."""
        return type(self).defender_prior is not System.defender_prior

    # --- initial states -------------------------------------------------------------------

    @abc.abstractmethod
    def sample_initial(
        self, n: int, generator: torch.Generator, split: str = "train", dtype: torch.dtype = torch.float32
    ) -> torch.Tensor:
        """``n`` initial states ``[n, S]`` from the ``"train"`` or ``"test"`` distribution."""

    # --- baselines and scripted environments ----------------------------------------------

    @abc.abstractmethod
    def baselines(self) -> dict[str, Controller]:
        """Classical controllers by name (at least one)."""

    @abc.abstractmethod
    def scripted_environments(self) -> dict[str, Environment]:
        """Environments that ignore the system (constant, pulse, random profile, worst cases)."""

    # --- honest evaluation ----------------------------------------------------------------

    def certify(self, initial: torch.Tensor, steps: int) -> torch.Tensor:
        """Per test state ``[N, S]``: VIABLE, LOST or UNDETERMINED (int64 ``[N]``) over ``steps``.

        VIABLE: a defender strategy exists that keeps every requirement against every admissible
        environment; LOST: some fixed environment behaviour defeats every defender. "Every
        requirement" means those of :meth:`certified_requirements`. The default certifies
        nothing (all UNDETERMINED).
        """
        return torch.full((initial.shape[0],), Verdict.UNDETERMINED, dtype=torch.int64)

    def certified_requirements(self, spec: Any) -> tuple[str, ...] | None:
        """Names of ``spec``'s requirements that :meth:`certify` speaks about (``None``: all of
        them, the default).

        A plugin whose certificate proves something about part of the spec only (e.g. a gap kept
        in a band, but not an energy budget that no safe follower keeps behind a leader at full
        throttle) names that part here. Evaluation then counts a lost state as *falsified* when
        one of these requirements is violated, and the sweep score
        (:func:`adversarial.score.score_evaluation`) counts satisfaction of these requirements;
        the others are still evaluated, reported and weighted in the tie-break.
        """
        return None

    def report_requirements(self, spec: Any) -> Any:
        """Extra requirements the report scores besides ``spec``'s, e.g. one per part of the
        system (a parsed :class:`stl.spec.Spec`, or ``None``: none, the default).

        Evaluation scores them on every rollout and test set and the report lists them next to
        the spec's requirements; nothing trains on them, they do not choose the attacker's worst
        member nor rank the scenarios, and their names must differ from ``spec``'s.
        """
        return None

    # --- presentation ---------------------------------------------------------------------

    def plot_trajectory(
        self, figure: Figure, time: Any, runs: Mapping[str, Mapping[str, Any]], spec: Any = None
    ) -> None:
        """Draw trajectories of several controllers side by side on ``figure`` (matplotlib).

        Args:
            figure: an empty figure to draw on (the caller saves it).
            time: ``[T]`` time stamps, in :attr:`time_unit`.
            runs: label (``"defender"``, a baseline's name...) -> arrays by name: every signal of
                :attr:`signals` (``[T]``), plus ``"u_a"`` and ``"u_e"`` (``[T-1, A]`` / ``[T-1, E]``).
            spec: the spec evaluated (``None``: no thresholds drawn).

        The default (:func:`adversarial.plotting.plot_runs` with
        :func:`~adversarial.plotting.default_panels`) draws one panel per signal and one per
        action component, labelled with the declared units, the spec's thresholds on the
        signals they constrain and the action boxes. A plugin overrides it to group panels
        (call ``plot_runs`` with its own :class:`~adversarial.plotting.Panel` list).
        """
        plot_runs(figure, time, runs, default_panels(self), self,
                  thresholds=spec_thresholds(spec) if spec is not None else ())

    # --- helpers for subclasses -----------------------------------------------------------

    def signal_names(self) -> tuple[str, ...]:
        """The names of :attr:`signals`, in order."""
        return tuple(s.name for s in self.signals)


def _check_dt(dt: Any, name: str) -> float:
    ok = isinstance(dt, (int, float)) and not isinstance(dt, bool) and math.isfinite(dt) and dt > 0
    if not ok:
        raise ConfigError(f"dt = {dt!r} ({name or 'system'}): expected a positive number")
    return float(dt)


ControllerFactory = Callable[[System], Controller]


def certified_names(system: System, spec: Any) -> list[str]:
    """The checked names of ``system.certified_requirements(spec)``, in the spec's order (all of
    ``spec``'s when it returns ``None``).

    Evaluation counts falsification on these requirements, and the falsifier that evaluation
    adapts (:mod:`adversarial.adaptation`) breaks these: a falsifier free to break an uncovered
    requirement that nearly every rollout violates (an energy budget) has nothing left to learn.

    Raises:
        PluginError: the hook returned something other than a tuple of the spec's names, or none.

    Example:
        >>> from adversarial.registry import load_plugin, make_system
        >>> from stl.spec import load_spec
        >>> system = make_system(load_plugin("platoon-energy"))
        >>> certified_names(system, load_spec(system.default_spec))
        ['distance']
    """
    names = system.certified_requirements(spec)
    if names is None:
        return list(spec.names)
    if isinstance(names, str) or not all(isinstance(n, str) for n in names):
        raise PluginError(f"plugin '{system.name}': certified_requirements() must return requirement "
                          f"names (a tuple of str) or None, got {names!r}")
    unknown = sorted(set(names) - set(spec.names))
    if unknown or not names:
        raise PluginError(f"plugin '{system.name}': certified_requirements() names "
                          f"{', '.join(unknown) or 'no requirement'}; the spec has "
                          f"{', '.join(spec.names)}")
    return [n for n in spec.names if n in names]
