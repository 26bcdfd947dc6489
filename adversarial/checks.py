"""Conformance checks for system plugins (in the spirit of Gymnasium's ``check_env``).

:func:`check_system` exercises every part of the :class:`~adversarial.system.System` protocol on
a small batch and raises :class:`~adversarial.errors.SystemCheckError` at the first breach, naming
the method, what it returned and what was expected. It checks:

* the declarations (names, signals, action spaces, default spec and hyperparameters, ``dt``,
  ``params``), read from the instance;
* ``sample_initial``: shape ``[n, S]``, the requested dtype, finite, same seed -> same states;
* observations: shapes ``[B, len(defender_obs)]`` / ``[B, len(attacker_obs)]``, finite, also after
  the plugin's normalisation;
* ``step``: shape, dtype, finite, finite gradients, and gradients that *reach* the state and
  every component of both actions (not ``None``, not zero for a whole batch, over a few steps
  from random states and random actions inside the boxes): a step written in NumPy, or one that
  calls ``.detach()`` or ``.item()`` on an action, fails here instead of training a crippled
  player;
* ``signal_values``: one ``[B, T]`` tensor per declared signal;
* baselines and scripted environments: actions of the right shape inside their boxes over a few
  steps, and seeded determinism (same generator seed -> same actions);
* ``certify``: int64 ``[N]`` codes in ``{UNDETERMINED, VIABLE, LOST}``;
* the default spec parses and names only signals the plugin exposes.

Any exception a plugin method raises during the check becomes a :class:`SystemCheckError`
naming the method (``step raised IndexError: ...``): ``advtrain`` and ``adveval`` run the check
before any training and report it in one line (exit status 2).

Example:
    >>> from adversarial.registry import load_plugin, make_system
    >>> check_system(make_system(load_plugin("platoon")))  # None: it conforms
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import torch

from adversarial.errors import SystemCheckError
from adversarial.system import ActionSpace, Controller, Signal, System, Verdict

__all__ = ["check_system"]


def _fail(system: System, message: str) -> None:
    raise SystemCheckError(f"plugin {getattr(system, 'name', type(system).__name__)!r}: {message}")


def _check_tensor(system: System, what: str, x: Any, shape: tuple[int, ...], dtype: torch.dtype) -> None:
    if not isinstance(x, torch.Tensor):
        _fail(system, f"{what} returned {type(x).__name__}, expected a tensor")
    if tuple(x.shape) != shape:
        _fail(system, f"{what} has shape {list(x.shape)}, expected {list(shape)}")
    if x.dtype != dtype:
        _fail(system, f"{what} has dtype {x.dtype}, expected {dtype}")
    if not torch.isfinite(x).all():
        _fail(system, f"{what} is not finite")


def _names(system: System, attr: str, allow_empty: bool = False) -> None:
    value = getattr(system, attr)
    if not (isinstance(value, (tuple, list)) and all(isinstance(n, str) for n in value)):
        _fail(system, f"{attr} must be a tuple of names, got {value!r}")
    if len(set(value)) != len(value) or (not value and not allow_empty):
        _fail(system, f"{attr} must be {'' if allow_empty else 'non-empty '}with unique names, "
                      f"got {tuple(value)}")


def _check_attributes(system: System) -> None:
    for attr in ("name", "description", "state_names", "signals", "defender_action",
                 "attacker_action", "defender_obs", "attacker_obs", "default_spec"):
        if not hasattr(system, attr):
            _fail(system, f"declaration {attr!r} is missing (a class attribute, or set in __init__)")
    if not isinstance(getattr(system, "params", None), system.Params):
        _fail(system, f"params is {getattr(system, 'params', None)!r}, not a {system.Params.__name__}"
                      " (does __init__ call super().__init__(params, dt=dt)?)")
    if not (isinstance(system.dt, float) and math.isfinite(system.dt) and system.dt > 0):
        _fail(system, f"dt = {system.dt!r}: expected a positive float")
    for attr in ("defender_action", "attacker_action"):
        space = getattr(system, attr)
        if not isinstance(space, ActionSpace):
            _fail(system, f"{attr} is not an ActionSpace")
        if not all(math.isfinite(b) for b in (*space.low, *space.high)):
            _fail(system, f"{attr} has a non-finite bound: {space.low} / {space.high}")
    _names(system, "state_names")
    _names(system, "defender_obs", allow_empty=True)
    _names(system, "attacker_obs", allow_empty=True)
    if not all(isinstance(s, Signal) for s in system.signals):
        _fail(system, "signals must be Signal objects")
    names = system.signal_names()
    if len(set(names)) != len(names) or not names:
        _fail(system, f"signals must be non-empty with unique names, got {names}")
    if not isinstance(system.noise_dim, int) or system.noise_dim < 0:
        _fail(system, f"noise_dim must be an integer >= 0, got {system.noise_dim!r}")
    unknown = [n for n in system.evaluation_params if n not in
               {f.name for f in dataclasses.fields(system.Params)}]
    if unknown:
        _fail(system, f"evaluation_params names {unknown[0]!r}, which is not a field of "
                      f"{system.Params.__name__}")
    from adversarial.config import resolve_config

    try:
        resolve_config(plugin_defaults=system.default_hparams)
    except Exception as exc:
        _fail(system, f"default_hparams: {exc}")


def _random_actions(space: ActionSpace, batch: int, gen: torch.Generator) -> torch.Tensor:
    """Actions strictly inside the box (away from any clamp), float64."""
    low, high = space.bounds(torch.zeros((), dtype=torch.float64))
    r = torch.rand(batch, space.dim, generator=gen, dtype=torch.float64)
    return low + (high - low) * (0.1 + 0.8 * r)


def _check_gradients(system: System, initial: torch.Tensor, steps: int, seed: int) -> None:
    """Gradients of a few steps reach the state and every action component, finite and non-zero."""
    gen = torch.Generator().manual_seed(seed + 1)
    batch, S = initial.shape
    state0 = initial.clone().requires_grad_(True)
    u_a = _random_actions(system.defender_action, batch, gen).requires_grad_(True)
    u_e = _random_actions(system.attacker_action, batch, gen).requires_grad_(True)
    state = state0
    for i in range(steps):
        state = system.step(state, u_a, u_e, i * system.dt)
        _check_tensor(system, "step" if i == 0 else f"step (call {i + 1})", state.detach() if isinstance(state, torch.Tensor)
                      else state, (batch, S), initial.dtype)
    if not state.requires_grad:
        _fail(system, "step returns a tensor with no gradient: it cuts the graph (NumPy, "
                      ".detach(), .item(), or a new tensor built from values?)")
    # A random projection: a plain sum could cancel an action's opposite effects on two states.
    weights = torch.rand(batch, S, generator=gen, dtype=initial.dtype) + 0.5
    (state * weights).sum().backward()
    for name, x, labels in (("state", state0, system.state_names),
                            ("u_a", u_a, system.defender_action.names),
                            ("u_e", u_e, system.attacker_action.names)):
        if x.grad is None:
            _fail(system, f"no gradient reaches {name} through step: it is cut (NumPy, "
                          f".detach() or .item() on {name}?)")
        if not torch.isfinite(x.grad).all():
            _fail(system, f"step has a non-finite gradient with respect to {name}")
        if name == "state":
            continue
        for j, label in enumerate(labels):
            if not x.grad[:, j].any():
                _fail(system, f"the gradient of step with respect to {name}[:, {j}] ({label!r}) "
                              f"is zero for all {batch} probe states over {steps} steps: that "
                              f"action does not reach the dynamics differentiably (.item(), "
                              f".detach(), NumPy, or unused?)")


def _check_player(system: System, kind: str, name: str, player: Controller, space: ActionSpace,
                  initial: torch.Tensor, steps: int) -> None:
    def actions(seed: int) -> list[torch.Tensor]:
        gen = torch.Generator().manual_seed(seed)
        memory = player.reset(initial, gen)
        state, out = initial, []
        for i in range(steps):
            obs = system.observe_defender(state) if kind == "baseline" else system.observe_attacker(state)
            u, memory = player.act(state, obs, i, memory)
            _check_tensor(system, f"{kind} {name!r} action at step {i}", u,
                          (initial.shape[0], space.dim), initial.dtype)
            low, high = system.action_bounds(state, "defender" if kind == "baseline" else "attacker")
            tol = 1e-6 * (high - low)
            if ((u < low - tol) | (u > high + tol)).any():
                _fail(system, f"{kind} {name!r} leaves its action box (action_bounds) at step {i}")
            envelope_low, envelope_high = space.bounds(u)
            if ((low < envelope_low - tol) | (high > envelope_high + tol)).any():
                _fail(system, f"action_bounds leaves the declared box {list(zip(space.low, space.high))}"
                              f" at step {i}")
            out.append(u)
            zeros_a = torch.zeros(initial.shape[0], system.defender_action.dim, dtype=initial.dtype)
            zeros_e = torch.zeros(initial.shape[0], system.attacker_action.dim, dtype=initial.dtype)
            ua, ue = (u, zeros_e) if kind == "baseline" else (zeros_a, u)
            # Drive with the box centre for the other player so that both sides are exercised.
            if kind == "baseline":
                ue = ue + sum(system.attacker_action.bounds(ue)) / 2
            else:
                ua = ua + sum(system.defender_action.bounds(ua)) / 2
            state = system.step(state, ua, ue, i * system.dt)
        return out

    first, again = actions(7), actions(7)
    if any(not torch.equal(a, b) for a, b in zip(first, again)):
        _fail(system, f"{kind} {name!r} is not deterministic for a fixed generator seed")


def check_system(system: System, *, batch: int = 8, steps: int = 5, seed: int = 0) -> None:
    """Check ``system`` against the protocol; return ``None`` if it conforms.

    Args:
        system: a plugin instance.
        batch: batch size of the probes (moved off any dimension of the system, so that a
            transposed tensor cannot pass for a batch).
        steps: steps simulated for the trajectory, gradient, baseline and environment probes.
        seed: seed of the probes.

    Raises:
        SystemCheckError: the first breach found, in one line.
    """
    stage = ["the declarations"]
    try:
        _check(system, batch, steps, seed, stage)
    except SystemCheckError:
        raise
    except Exception as exc:  # the plugin's own code failed: say where, in one line
        detail = " ".join(str(exc).split())
        _fail(system, f"{stage[0]} raised {type(exc).__name__}: {detail}")


def _check(system: System, batch: int, steps: int, seed: int, stage: list[str]) -> None:
    _check_attributes(system)
    S, A, E = len(system.state_names), system.defender_action.dim, system.attacker_action.dim
    dims = {S, A, E, len(system.defender_obs), len(system.attacker_obs), len(system.signals)}
    while batch in dims:
        batch += 1
    for split in ("train", "test"):
        for dtype in (torch.float32, torch.float64):
            stage[0] = f"sample_initial(split={split!r}, dtype={dtype})"
            a = system.sample_initial(batch, torch.Generator().manual_seed(seed), split, dtype)
            b = system.sample_initial(batch, torch.Generator().manual_seed(seed), split, dtype)
            _check_tensor(system, stage[0], a, (batch, S), dtype)
            if not torch.equal(a, b):
                _fail(system, f"sample_initial(split={split!r}) differs for the same generator seed")
    initial = system.sample_initial(batch, torch.Generator().manual_seed(seed), "train", torch.float64)

    for who, fn, norm, names in (
        ("defender", system.observe_defender, system.normalise_defender_obs, system.defender_obs),
        ("attacker", system.observe_attacker, system.normalise_attacker_obs, system.attacker_obs),
    ):
        stage[0] = f"observe_{who}"
        obs = fn(initial)
        _check_tensor(system, stage[0], obs, (batch, len(names)), initial.dtype)
        stage[0] = f"normalise_{who}_obs"
        _check_tensor(system, stage[0], norm(obs), (batch, len(names)), initial.dtype)

    if system.has_defender_prior:
        stage[0] = "defender_prior"
        obs = system.observe_defender(initial)
        for dtype in (torch.float32, torch.float64):
            _check_tensor(system, f"defender_prior (dtype {dtype})", system.defender_prior(obs.to(dtype)),
                          (batch, A), dtype)

    stage[0] = "step"
    _check_gradients(system, initial, steps, seed)

    stage[0] = "signal_values"
    traj = torch.stack([initial] * (steps + 1), dim=1)
    signals = system.signal_values(traj)
    if not isinstance(signals, dict):
        _fail(system, f"signal_values returned {type(signals).__name__}, expected a dict")
    missing = set(system.signal_names()) - set(signals)
    if missing:
        _fail(system, f"signal_values lacks {sorted(missing)}")
    for name in system.signal_names():
        _check_tensor(system, f"signal_values()[{name!r}]", signals[name], (batch, steps + 1),
                      initial.dtype)

    stage[0] = "baselines()"
    baselines = system.baselines()
    if not baselines:
        _fail(system, "baselines() is empty; at least one classical controller is required")
    for name, ctrl in baselines.items():
        stage[0] = f"baseline {name!r}"
        _check_player(system, "baseline", name, ctrl, system.defender_action, initial, steps)
    stage[0] = "scripted_environments()"
    for name, env in system.scripted_environments().items():
        stage[0] = f"scripted environment {name!r}"
        _check_player(system, "scripted environment", name, env, system.attacker_action, initial, steps)

    stage[0] = "certify"
    codes = system.certify(initial, steps)
    if not isinstance(codes, torch.Tensor) or codes.dtype != torch.int64 or tuple(codes.shape) != (batch,):
        _fail(system, f"certify must return int64 [{batch}], got {getattr(codes, 'dtype', type(codes))}"
                      f" {list(getattr(codes, 'shape', []))}")
    if not torch.isin(codes, torch.tensor([Verdict.UNDETERMINED, Verdict.VIABLE, Verdict.LOST])).all():
        _fail(system, "certify returned codes outside {UNDETERMINED, VIABLE, LOST}")

    from stl.errors import STLError
    from stl.spec import load_spec

    stage[0] = "the default spec"
    try:
        load_spec(system.default_spec).check_signals(system.signal_names())
    except STLError as exc:
        _fail(system, f"default spec: {exc}")
