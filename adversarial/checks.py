"""Conformance checks for system plugins (in the spirit of Gymnasium's ``check_env``).

:func:`check_system` exercises every part of the :class:`~adversarial.system.System` protocol on
a small batch and raises :class:`~adversarial.errors.SystemCheckError` at the first breach, naming
the method, what it returned and what was expected. It checks:

* the class attributes (names, signals, action spaces, default spec and hyperparameters);
* ``sample_initial``: shape ``[n, S]``, the requested dtype, finite, same seed -> same states;
* observations: shapes ``[B, len(defender_obs)]`` / ``[B, len(attacker_obs)]``, finite, also after
  the plugin's normalisation;
* ``step``: shape, dtype, finite, and finite gradients with respect to state and both actions;
* ``signal_values``: one ``[B, T]`` tensor per declared signal;
* baselines and scripted environments: actions of the right shape inside their boxes over a few
  steps, and seeded determinism (same generator seed -> same actions);
* ``certify``: int64 ``[N]`` codes in ``{UNDETERMINED, VIABLE, LOST}``;
* the default spec parses and names only signals the plugin exposes.

Example:
    >>> check_system(MySystem())  # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any

import torch

from adversarial.errors import SystemCheckError
from adversarial.system import LOST, UNDETERMINED, VIABLE, ActionSpace, Controller, System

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


def _check_attributes(system: System) -> None:
    for attr in ("name", "description", "state_names", "signals", "defender_action",
                 "attacker_action", "defender_obs", "attacker_obs", "default_spec"):
        if not hasattr(system, attr):
            _fail(system, f"class attribute {attr!r} is missing")
    for attr in ("defender_action", "attacker_action"):
        if not isinstance(getattr(system, attr), ActionSpace):
            _fail(system, f"{attr} is not an ActionSpace")
    names = system.signal_names()
    if len(set(names)) != len(names) or not names:
        _fail(system, f"signals must be non-empty with unique names, got {names}")
    if not isinstance(system.noise_dim, int) or system.noise_dim < 0:
        _fail(system, f"noise_dim must be an integer >= 0, got {system.noise_dim!r}")
    from adversarial.config import resolve_config

    try:
        resolve_config(plugin_defaults=system.default_hparams)
    except Exception as exc:
        _fail(system, f"default_hparams: {exc}")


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
        batch: batch size of the probes.
        steps: steps simulated for the trajectory, baseline and environment probes.
        seed: seed of the probes.

    Raises:
        SystemCheckError: the first breach found, in one line.
    """
    _check_attributes(system)
    S, A, E = len(system.state_names), system.defender_action.dim, system.attacker_action.dim
    for split in ("train", "test"):
        for dtype in (torch.float32, torch.float64):
            a = system.sample_initial(batch, torch.Generator().manual_seed(seed), split, dtype)
            b = system.sample_initial(batch, torch.Generator().manual_seed(seed), split, dtype)
            _check_tensor(system, f"sample_initial(split={split!r}, dtype={dtype})", a, (batch, S), dtype)
            if not torch.equal(a, b):
                _fail(system, f"sample_initial(split={split!r}) differs for the same generator seed")
    initial = system.sample_initial(batch, torch.Generator().manual_seed(seed), "train", torch.float64)

    for who, fn, norm, names in (
        ("defender", system.observe_defender, system.normalise_defender_obs, system.defender_obs),
        ("attacker", system.observe_attacker, system.normalise_attacker_obs, system.attacker_obs),
    ):
        obs = fn(initial)
        _check_tensor(system, f"observe_{who}", obs, (batch, len(names)), initial.dtype)
        _check_tensor(system, f"normalise_{who}_obs", norm(obs), (batch, len(names)), initial.dtype)

    state = initial.clone().requires_grad_(True)
    u_a = (sum(system.defender_action.bounds(initial)) / 2).expand(batch, A).clone().requires_grad_(True)
    u_e = (sum(system.attacker_action.bounds(initial)) / 2).expand(batch, E).clone().requires_grad_(True)
    nxt = system.step(state, u_a, u_e, 0.0)
    _check_tensor(system, "step", nxt.detach(), (batch, S), initial.dtype)
    nxt.sum().backward()
    for name, x in (("state", state), ("u_a", u_a), ("u_e", u_e)):
        if x.grad is not None and not torch.isfinite(x.grad).all():
            _fail(system, f"step has a non-finite gradient with respect to {name}")
    if state.grad is None:
        _fail(system, "step is not differentiable in state (no gradient reached it)")

    traj = torch.stack([initial] * (steps + 1), dim=1)
    signals = system.signal_values(traj)
    missing = set(system.signal_names()) - set(signals)
    if missing:
        _fail(system, f"signal_values lacks {sorted(missing)}")
    for name in system.signal_names():
        _check_tensor(system, f"signal_values()[{name!r}]", signals[name], (batch, steps + 1),
                      initial.dtype)

    baselines = system.baselines()
    if not baselines:
        _fail(system, "baselines() is empty; at least one classical controller is required")
    for name, ctrl in baselines.items():
        _check_player(system, "baseline", name, ctrl, system.defender_action, initial, steps)
    for name, env in system.scripted_environments().items():
        _check_player(system, "scripted environment", name, env, system.attacker_action, initial, steps)

    codes = system.certify(initial, steps)
    if not isinstance(codes, torch.Tensor) or codes.dtype != torch.int64 or tuple(codes.shape) != (batch,):
        _fail(system, f"certify must return int64 [{batch}], got {getattr(codes, 'dtype', type(codes))}"
                      f" {list(getattr(codes, 'shape', []))}")
    if not torch.isin(codes, torch.tensor([UNDETERMINED, VIABLE, LOST])).all():
        _fail(system, "certify returned codes outside {UNDETERMINED, VIABLE, LOST}")

    from stl.errors import STLError
    from stl.spec import load_spec

    try:
        load_spec(system.default_spec).check_signals(system.signal_names())
    except STLError as exc:
        _fail(system, f"default spec: {exc}")
