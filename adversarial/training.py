"""The alternating minmax game (paper, Sec. 3 and Appendix A), batched, checkpointed, resumable.

Each iteration draws one batch of ``batch_size`` initial states (the train split) and then

1. ``attacker_steps`` Adam steps on the attackers, minimising J (defender frozen);
2. ``defender_steps`` Adam steps on the defender, maximising J (attackers frozen).

A frozen player's parameters get no gradient, but the gradient still flows through its *reaction*
to the state: the whole rollout is differentiated, as in the paper.

With a population of ``K`` attackers every initial state is rolled out once per member (one
batched rollout of ``K * B`` states); each member minimises its own J, and the defender maximises
the per-state minimum over members (``defender_target = "worst"``) or the mean (``"all"``).
``scripted_mix`` replaces a share of the defender's batch by rollouts against the plugin's scripted
environments. ``attacker_restarts`` re-initialises the weakest member at evenly spaced iterations.

Everything random is drawn from three seeded generators (initial states and network weights on
the CPU; attacker noise on the training device), so one seed gives the same numbers on the same
machine, and :meth:`Trainer.load_checkpoint` restores them: training ``2N`` iterations equals
training ``N``, then resuming for ``N`` more, bit for bit on the CPU.

Example:
    >>> trainer = Trainer(system, spec, TrainConfig(iterations=2))  # doctest: +SKIP
    >>> trainer.train().iterations  # doctest: +SKIP
    2
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from adversarial.config import TrainConfig
from adversarial.errors import TrainingError
from adversarial.objective import combine, window_robustness
from adversarial.policies import (
    AttackerEnvironment,
    AttackerPopulation,
    Defender,
    DefenderController,
)
from adversarial.rollout import StackedEnvironment, rollout
from adversarial.system import Environment, System

__all__ = ["CHECKPOINT", "METRICS", "TrainResult", "Trainer"]

CHECKPOINT = "checkpoint.pt"
METRICS = "metrics.jsonl"
_FORMAT = 1


@dataclass(frozen=True)
class TrainResult:
    """What :meth:`Trainer.train` did.

    Attributes:
        iterations: iterations completed in total (including any before a resume).
        train_seconds: wall time spent in training iterations, in total.
        interrupted: True if Ctrl-C stopped training early (a checkpoint was saved).
        checkpoint: the last checkpoint written (``None`` without a run directory).
    """

    iterations: int
    train_seconds: float
    interrupted: bool
    checkpoint: Path | None


def _dtype(name: str) -> torch.dtype:
    return {"float32": torch.float32, "float64": torch.float64}[name]


def _atomic_save(obj: Any, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _numpy_state() -> dict[str, Any]:
    key, keys, pos, has_gauss, cached = np.random.get_state()
    return {"key": key, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
            "has_gauss": int(has_gauss), "cached": float(cached)}


def _set_numpy_state(state: dict[str, Any]) -> None:
    keys = state["keys"].numpy().astype(np.uint32)
    np.random.set_state((state["key"], keys, state["pos"], state["has_gauss"], state["cached"]))


def _python_state() -> list[Any]:
    version, internal, gauss = random.getstate()
    return [version, list(internal), gauss]


def _set_python_state(state: list[Any]) -> None:
    random.setstate((state[0], tuple(state[1]), state[2]))


class _Interrupt:
    """Turns the first Ctrl-C into a flag checked between iterations; the second one aborts."""

    def __init__(self) -> None:
        self.requested = False

    def _handler(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    @contextmanager
    def installed(self) -> Iterator[_Interrupt]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = signal.signal(signal.SIGINT, self._handler)
        try:
            yield self
        finally:
            signal.signal(signal.SIGINT, previous)


class Trainer:
    """Adversarial training of a defender against an attacker population on one system.

    Args:
        system: the plugin instance (its ``dt`` should equal ``config.dt``).
        spec: the parsed spec (requirements with weights); its signals must be the system's.
        config: the resolved hyperparameters.
        run_dir: where ``checkpoint.pt`` and ``metrics.jsonl`` go (``None``: keep nothing on disk).

    Raises:
        ConfigError: ``scripted_envs`` names an environment the plugin does not have.
    """

    def __init__(
        self, system: System, spec: Any, config: TrainConfig, run_dir: str | Path | None = None
    ) -> None:
        self.system, self.spec, self.config = system, spec, config
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.device = torch.device(config.device)
        self.dtype = _dtype(config.dtype)
        random.seed(config.seed)
        np.random.seed(config.seed % 2**32)
        torch.manual_seed(config.seed)
        # Three streams so that changing one knob (say the batch size) leaves the others alone.
        self.state_gen = torch.Generator().manual_seed(config.seed)
        self.init_gen = torch.Generator().manual_seed(config.seed + 1)
        self.noise_gen = torch.Generator(device=self.device).manual_seed(config.seed + 2)
        self.defender = Defender(
            system, config.defender_hidden, generator=self.init_gen, dtype=self.dtype
        ).to(self.device)
        self.attacker = AttackerPopulation(
            system, config.attackers, config.attacker_hidden, config.noise_dim,
            generator=self.init_gen, dtype=self.dtype, bias_spread=config.attacker_bias_spread,
        ).to(self.device)
        self.opt_defender = torch.optim.Adam(self.defender.parameters(), lr=config.lr_defender)
        self.opt_attacker = torch.optim.Adam(self.attacker.parameters(), lr=config.lr_attacker)
        self.scripted = self._select_scripted()
        self.iteration = 0
        self.train_seconds = 0.0
        self.member_J = torch.zeros(config.attackers, dtype=torch.float64)
        self.last_checkpoint: Path | None = None
        self._restart_at = self._restart_iterations()

    # --- setup ---------------------------------------------------------------------------

    def _select_scripted(self) -> dict[str, Environment]:
        from adversarial.config import _did_you_mean
        from adversarial.errors import ConfigError

        if self.config.scripted_mix == 0 and not self.config.scripted_worst:
            return {}
        envs = self.system.scripted_environments()
        names = self.config.scripted_envs or tuple(envs)
        for name in names:
            if name not in envs:
                raise ConfigError(
                    f"scripted_envs: {self.system.name} has no scripted environment {name!r}"
                    f"{_did_you_mean(name, envs)} (available: {', '.join(envs)})"
                )
        return {name: envs[name] for name in names}

    def _restart_iterations(self) -> set[int]:
        n, total = self.config.attacker_restarts, self.config.iterations
        return {round((j + 1) * total / (n + 1)) for j in range(n)} - {0}

    # --- one iteration -------------------------------------------------------------------

    def _terms(self, initial: torch.Tensor, environment: Environment, H: int, temperature: float | None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-rollout J ``[N]`` and satisfied flags ``[N]`` of one batched rollout."""
        cfg = self.config
        run = rollout(self.system, DefenderController(self.defender), environment, initial, H,
                      generator=self.noise_gen)
        signals = self.system.signal_values(run.states)
        per_req = window_robustness(self.spec, signals, cfg.h, dt=self.system.dt,
                                    semantics=cfg.semantics, temperature=temperature)
        J = combine(self.spec, per_req).sum(dim=-1)
        ok = torch.stack([r.detach().amin(dim=-1) > 0 for r in per_req.values()]).all(dim=0)
        return J, ok

    def _against_attackers(self, initial: torch.Tensor, H: int, temperature: float | None
                           ) -> tuple[torch.Tensor, torch.Tensor]:
        """J ``[K, B]`` and satisfied ``[K, B]``: every state against every member."""
        K, B = self.config.attackers, initial.shape[0]
        J, ok = self._terms(initial.repeat(K, 1), AttackerEnvironment(self.attacker), H, temperature)
        return J.reshape(K, B), ok.reshape(K, B)

    def _step(self, loss: torch.Tensor, module: torch.nn.Module, opt: torch.optim.Optimizer,
              phase: str, it: int, k: int) -> None:
        opt.zero_grad(set_to_none=True)
        where = f"in the {phase} phase at iteration {it + 1} (step {k + 1})"
        if not torch.isfinite(loss):
            self._diverged(f"non-finite objective ({loss.item()}) {where}")
        loss.backward()
        clip = self.config.grad_clip if self.config.grad_clip is not None else math.inf
        norm = torch.nn.utils.clip_grad_norm_(module.parameters(), clip)
        if not torch.isfinite(norm):
            self._diverged(f"non-finite gradient {where}")
        opt.step()

    def _diverged(self, message: str) -> None:
        if self.last_checkpoint is not None:
            ckpt = torch.load(self.last_checkpoint, weights_only=True)
            keep = f"last good checkpoint: {self.last_checkpoint} (iteration {ckpt['iteration']})"
        else:
            keep = "no checkpoint was written yet"
        raise TrainingError(f"training stopped: {message}; {keep}")

    def _restart(self) -> None:
        member = int(torch.argmax(self.member_J))
        self.attacker.reinitialise([member], self.init_gen)
        for p in self.attacker.parameters():
            state = self.opt_attacker.state.get(p, {})
            for key in ("exp_avg", "exp_avg_sq"):
                if key in state:
                    state[key][member].zero_()

    def _defender_objective(self, initial: torch.Tensor, H: int, temperature: float | None
                            ) -> tuple[torch.Tensor, torch.Tensor]:
        """J ``[N]`` the defender maximises and satisfied flags, per the scripted-environment mode."""
        cfg = self.config
        if cfg.scripted_worst:
            # One rollout plays every state against every attacker member and every scripted
            # environment; the defender's objective per state is the worst of them.
            K, B = cfg.attackers, initial.shape[0]
            parts = [(AttackerEnvironment(self.attacker), K * B)]
            parts += [(env, B) for env in self.scripted.values()]
            J, ok = self._terms(initial.repeat(len(parts) - 1 + K, 1), StackedEnvironment(parts),
                                H, temperature)
            J, ok = J.reshape(-1, B), ok.reshape(-1, B)
            J = J.amin(dim=0) if cfg.defender_target == "worst" else J.mean(dim=0)
            return J, ok.all(dim=0)
        n_scripted = min(cfg.batch_size - 1, round(cfg.scripted_mix * cfg.batch_size)) if self.scripted else 0
        J, ok = self._against_attackers(initial[n_scripted:], H, temperature)
        J = J.amin(dim=0) if cfg.defender_target == "worst" else J.mean(dim=0)
        parts, oks = [J], [ok.reshape(-1)]
        chunks = torch.tensor_split(initial[:n_scripted], len(self.scripted)) if n_scripted else ()
        for env, chunk in zip(self.scripted.values(), chunks):
            if chunk.shape[0]:
                Js, oks_ = self._terms(chunk, env, H, temperature)
                parts.append(Js)
                oks.append(oks_)
        return torch.cat(parts), torch.cat(oks)

    def _iteration(self, it: int) -> dict[str, Any]:
        cfg = self.config
        H, temperature = cfg.horizon_at(it), cfg.temperature_at(it)
        if it in self._restart_at:
            self._restart()
        initial = self.system.sample_initial(cfg.batch_size, self.state_gen, "train", self.dtype)
        initial = initial.to(self.device)

        J_attacker = None
        self.defender.requires_grad_(False)
        for k in range(cfg.attacker_steps):
            J, _ = self._against_attackers(initial, H, temperature)
            # Each member minimises its own batch mean; summing keeps their gradients apart.
            self._step(J.mean(dim=1).sum(), self.attacker, self.opt_attacker, "attacker", it, k)
            self.member_J = J.detach().mean(dim=1).to("cpu", torch.float64)
            J_attacker = float(J.detach().mean())
        self.defender.requires_grad_(True)

        self.attacker.requires_grad_(False)
        for k in range(cfg.defender_steps):
            J_all, ok_all = self._defender_objective(initial, H, temperature)
            self._step(-J_all.mean(), self.defender, self.opt_defender, "defender", it, k)
        self.attacker.requires_grad_(True)
        return {
            "iteration": it + 1,
            "J_attacker": J_attacker,
            "J_defender": float(J_all.detach().mean()),
            "satisfied": float(ok_all.float().mean()),
            "H": H,
            "temperature": temperature,
        }

    # --- the loop ------------------------------------------------------------------------

    def train(self, *, until: int | None = None, progress: bool = False) -> TrainResult:
        """Run iterations up to ``until`` (default: ``config.iterations``), from where it stands.

        Writes a line to ``metrics.jsonl`` per iteration and a checkpoint every
        ``checkpoint_every`` iterations and at the end (with a run directory). The first Ctrl-C
        finishes the current iteration, saves a checkpoint and returns (``interrupted=True``).

        Raises:
            TrainingError: a non-finite objective or gradient (the last good checkpoint is kept).
        """
        from tqdm.auto import tqdm

        end = self.config.iterations if until is None else min(until, self.config.iterations)
        metrics = self._open_metrics()
        interrupt = _Interrupt()
        bar = tqdm(total=end, initial=self.iteration, disable=not progress, unit="it",
                   dynamic_ncols=True, leave=False)
        try:
            with interrupt.installed():
                while self.iteration < end and not interrupt.requested:
                    start = time.perf_counter()
                    record = self._iteration(self.iteration)
                    self.train_seconds += time.perf_counter() - start
                    self.iteration += 1
                    record["seconds"] = round(self.train_seconds, 6)
                    if metrics is not None:
                        metrics.write(json.dumps(record) + "\n")
                        metrics.flush()
                    if self.iteration % self.config.checkpoint_every == 0:
                        self.save_checkpoint()
                    bar.update(1)
                    bar.set_postfix(J=f"{record['J_defender']:.3g}", sat=f"{record['satisfied']:.2f}")
            self.save_checkpoint()
        finally:
            bar.close()
            if metrics is not None:
                metrics.close()
        return TrainResult(self.iteration, self.train_seconds, interrupt.requested, self.last_checkpoint)

    def _open_metrics(self) -> Any:
        if self.run_dir is None:
            return None
        self.run_dir.mkdir(parents=True, exist_ok=True)
        path = self.run_dir / METRICS
        # After a resume, drop lines written after the checkpoint: they are recomputed exactly.
        if path.exists():
            keep = [ln for ln in path.read_text().splitlines()
                    if ln.strip() and json.loads(ln)["iteration"] <= self.iteration]
            tmp = path.with_name(f".{path.name}.tmp")
            tmp.write_text("".join(ln + "\n" for ln in keep))
            os.replace(tmp, path)
        return path.open("a")

    # --- checkpoints ---------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly: networks, optimisers, RNG states, counters."""
        cuda = None
        if self.device.type == "cuda":
            cuda = torch.cuda.get_rng_state(self.device)
        return {
            "format": _FORMAT,
            "iteration": self.iteration,
            "train_seconds": self.train_seconds,
            "config": self.config.to_dict(),
            "plugin": self.system.name,
            "defender": self.defender.state_dict(),
            "attacker": self.attacker.state_dict(),
            "opt_defender": self.opt_defender.state_dict(),
            "opt_attacker": self.opt_attacker.state_dict(),
            "member_J": self.member_J.clone(),
            "rng": {
                "state": self.state_gen.get_state(),
                "init": self.init_gen.get_state(),
                "noise": self.noise_gen.get_state().cpu(),
                "torch": torch.get_rng_state(),
                "cuda": cuda,
                "python": _python_state(),
                "numpy": _numpy_state(),
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""
        if state.get("format") != _FORMAT:
            raise TrainingError(f"checkpoint format {state.get('format')!r} is not {_FORMAT}")
        self.iteration = int(state["iteration"])
        self.train_seconds = float(state["train_seconds"])
        self.defender.load_state_dict(state["defender"])
        self.attacker.load_state_dict(state["attacker"])
        self.opt_defender.load_state_dict(state["opt_defender"])
        self.opt_attacker.load_state_dict(state["opt_attacker"])
        self.member_J = state["member_J"].clone()
        rng = state["rng"]
        self.state_gen.set_state(rng["state"])
        self.init_gen.set_state(rng["init"])
        self.noise_gen.set_state(rng["noise"])
        torch.set_rng_state(rng["torch"])
        if rng["cuda"] is not None and self.device.type == "cuda":
            torch.cuda.set_rng_state(rng["cuda"], self.device)
        _set_python_state(rng["python"])
        _set_numpy_state(rng["numpy"])

    def save_checkpoint(self) -> Path | None:
        """Write ``checkpoint.pt`` atomically (temp file + ``os.replace``); ``None`` without a run dir."""
        if self.run_dir is None:
            return None
        self.run_dir.mkdir(parents=True, exist_ok=True)
        path = self.run_dir / CHECKPOINT
        _atomic_save(self.state_dict(), path)
        self.last_checkpoint = path
        return path

    def load_checkpoint(self, path: str | Path) -> None:
        """Continue from a checkpoint file (loaded with ``weights_only=True``).

        Raises:
            TrainingError: the file is missing or not a checkpoint of this format.
        """
        path = Path(path)
        try:
            # Loaded on the CPU: generator states must stay there; load_state_dict moves the rest.
            state = torch.load(path, map_location="cpu", weights_only=True)
        except FileNotFoundError:
            raise TrainingError(f"no checkpoint at {path}") from None
        except Exception as exc:  # unpickling errors come in many types
            raise TrainingError(f"cannot read checkpoint {path}: {type(exc).__name__}: {exc}") from None
        self.load_state_dict(state)
        self.last_checkpoint = path
