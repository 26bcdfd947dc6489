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
environments (``scripted_mix_envs``; with ``scripted_worst`` the other rows meet the worst case over
the attackers and ``scripted_envs``). ``attacker_restarts`` re-initialises the weakest member at evenly spaced iterations.

The phases are :func:`adversarial.game.attacker_phase` and :meth:`adversarial.game.Game.defender_objective`
(the same game the attacker's adaptation before evaluation plays). :meth:`Trainer.train` is one
loop of :meth:`Trainer.run_iteration`; metrics, checkpoints, progress and any caller's hooks
(:class:`Callback`) sit around it.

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

import io
import json
import random
import signal
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from adversarial.config import TrainConfig, requirement_values
from adversarial.errors import ConfigError, TrainingError
from adversarial.game import Game, adam_step, attacker_phase, frozen
from adversarial.policies import AttackerPopulation, Defender, DefenderController
from adversarial.system import Environment, System
from stl._names import did_you_mean
from stl._output import atomic_write, atomic_write_text

__all__ = ["CHECKPOINT", "METRICS", "Callback", "read_metrics", "Checkpoints", "MetricsLog", "Progress",
           "TrainResult", "Trainer"]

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
    # Serialised in memory first: torch's file writer reports a failed write (a full disk,
    # `ulimit -f`) as a RuntimeError; Python's raises the OSError that names it. The temporary
    # file is removed on any failure (a second Ctrl-C too): the previous checkpoint survives.
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(buffer.getbuffer()), what="checkpoint")


def read_metrics(path: str | Path) -> list[dict[str, Any]]:
    """The records of a ``metrics.jsonl`` (``[]`` if it does not exist).

    A line that is not a JSON record with an ``iteration`` is dropped: a kill during a write
    leaves a truncated last line, and the checkpoint, not this log, is the truth.

    Example:
        >>> import tempfile
        >>> log = Path(tempfile.mkdtemp()) / "metrics.jsonl"
        >>> _ = log.write_text('{"iteration": 1}\\n{"iterat')
        >>> read_metrics(log)
        [{'iteration': 1}]
    """
    path = Path(path)
    if not path.exists():
        return []
    records = []
    for line in path.read_text(errors="replace").splitlines():
        try:
            record = json.loads(line)
        except ValueError:
            continue
        if isinstance(record, dict) and isinstance(record.get("iteration"), int):
            records.append(record)
    return records


def collapsed(metrics: Sequence[Mapping[str, Any]], healthy: float = 0.5) -> str | None:
    """A warning if training ended collapsed: the defender's satisfied share in training was 0
    over the last iterations (5 %, at least 5) after reaching ``healthy`` earlier; else ``None``.

    Training diverges loudly when a value turns non-finite (:class:`TrainingError`); a defender
    whose force saturates and stays there keeps every value finite, and only its satisfied
    share says so (the cart-pole with a distance weight of 2 and a 45 mrad angle margin fell
    from 0.86 to 0 within ten iterations and never recovered; docs/cartpole.md).

    Example:
        >>> collapsed([{"iteration": i, "satisfied": 0.9 if i < 140 else 0.0} for i in range(1, 201)])
        'training collapsed at iteration 140: the satisfied share in training fell from 0.90 (iteration 1) to 0 and stayed there for the last 61 iterations'
        >>> collapsed([{"iteration": i, "satisfied": 0.9} for i in range(1, 201)]) is None
        True
    """
    shares = [(int(r["iteration"]), float(r["satisfied"])) for r in metrics
              if isinstance(r.get("satisfied"), (int, float))]
    tail = max(5, len(shares) // 20)
    if len(shares) <= tail or any(s > 0 for _, s in shares[-tail:]):
        return None
    start = len(shares)
    while start > 0 and shares[start - 1][1] == 0:
        start -= 1
    best_it, best = max(shares[:start], key=lambda r: r[1], default=(0, 0.0))
    if best < healthy:
        return None
    return (f"training collapsed at iteration {shares[start][0]}: the satisfied share in training "
            f"fell from {best:.2f} (iteration {best_it}) to 0 and stayed there for the last "
            f"{len(shares) - start} iterations")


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
        ConfigError: ``scripted_envs`` or ``scripted_mix_envs`` names an environment the plugin
            does not have, or ``scripted_mix_weights`` a requirement the spec does not have.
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
            system, config.defender_hidden, generator=self.init_gen, dtype=self.dtype,
            residual=config.defender_residual,
        ).to(self.device)
        self.attacker = AttackerPopulation(
            system, config.attackers, config.attacker_hidden, config.noise_dim,
            generator=self.init_gen, dtype=self.dtype, bias_spread=config.attacker_bias_spread,
        ).to(self.device)
        self.opt_defender = torch.optim.Adam(self.defender.parameters(), lr=config.lr_defender)
        self.opt_attacker = torch.optim.Adam(self.attacker.parameters(), lr=config.lr_attacker)
        self.scripted = self._select_scripted()
        self.mixed = self._select_scripted("scripted_mix_envs")
        self.game = Game(system, spec, config.h, config.semantics, config.violation_weight,
                         self._per_requirement("scripted_mix_weights"),
                         self._per_requirement("violation_margins"),
                         self._per_requirement("violation_weights"))
        self.iteration = 0
        self.train_seconds = 0.0
        self.member_J = torch.zeros(config.attackers, dtype=torch.float64)
        self.last_checkpoint: Path | None = None
        self._restart_at = self._restart_iterations()

    # --- setup ---------------------------------------------------------------------------

    def _select_scripted(self, key: str = "scripted_envs") -> dict[str, Environment]:
        cfg = self.config
        if not (cfg.scripted_worst if key == "scripted_envs" else cfg.scripted_mix):
            return {}
        envs = self.system.scripted_environments()
        names = getattr(cfg, key) or cfg.scripted_envs or tuple(envs)
        for name in names:
            if name not in envs:
                raise ConfigError(
                    f"{key}: {self.system.name} has no scripted environment {name!r}"
                    f"{did_you_mean(name, envs)}; available: {', '.join(envs)}"
                )
        return {name: envs[name] for name in names}

    def _per_requirement(self, key: str) -> dict[str, float]:
        values = requirement_values(self.config, key)
        names = [req.name for req in self.spec.requirements]
        for name in values:
            if name not in names:
                raise ConfigError(f"{key}: the spec has no requirement {name!r}"
                                  f"{did_you_mean(name, names)}; requirements: {', '.join(names)}")
        return values

    def _restart_iterations(self) -> set[int]:
        n, total = self.config.attacker_restarts, self.config.iterations
        return {round((j + 1) * total / (n + 1)) for j in range(n)} - {0}

    # --- one iteration -------------------------------------------------------------------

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

    def defender_objective(self, initial: torch.Tensor, H: int, temperature: float | None,
                           where: str = "") -> tuple[torch.Tensor, torch.Tensor]:
        """J ``[N]`` the defender maximises and satisfied flags (:meth:`Game.defender_objective`
        with this run's settings)."""
        cfg = self.config
        return self.game.defender_objective(
            initial, DefenderController(self.defender), self.attacker, self.scripted, H,
            target=cfg.defender_target, scripted_worst=cfg.scripted_worst,
            scripted_mix=cfg.scripted_mix, mixed=self.mixed, generator=self.noise_gen,
            temperature=temperature, where=where)

    def _iteration(self, it: int) -> dict[str, Any]:
        cfg = self.config
        H, temperature = cfg.horizon_at(it), cfg.temperature_at(it)
        if it in self._restart_at:
            self._restart()
        initial = self.system.sample_initial(cfg.batch_size, self.state_gen, "train", self.dtype)
        initial = initial.to(self.device)

        # 1. the attackers minimise J against the frozen defender, all on the same batch
        J = attacker_phase(self.game, DefenderController(self.defender), self.attacker,
                           self.opt_attacker, [initial] * cfg.attacker_steps, H,
                           generator=self.noise_gen, temperature=temperature, clip=cfg.grad_clip,
                           freeze=[self.defender], where=f"in the attacker phase at iteration {it + 1}")
        if J is not None:
            self.member_J = J.mean(dim=1).to("cpu", torch.float64)

        # 2. the defender maximises its objective against the frozen attackers
        with frozen(self.attacker):
            for k in range(cfg.defender_steps):
                at = f"in the defender phase at iteration {it + 1} (step {k + 1})"
                J_all, ok_all = self.defender_objective(initial, H, temperature, at)
                adam_step(-J_all.mean(), self.defender, self.opt_defender, cfg.grad_clip, at)
        return {
            "iteration": it + 1,
            "J_attacker": None if J is None else float(J.mean()),
            "J_defender": float(J_all.detach().mean()),
            "satisfied": float(ok_all.float().mean()),
            "H": H,
            "temperature": temperature,
        }

    def run_iteration(self) -> dict[str, Any]:
        """Play one iteration (both phases) and return its metrics record.

        Raises:
            TrainingError: training diverged (naming the last good checkpoint).
            NonFiniteError: the plugin produced NaN or infinity.
        """
        start = time.perf_counter()
        try:
            record = self._iteration(self.iteration)
        except TrainingError as exc:
            self._diverged(str(exc))
        self.train_seconds += time.perf_counter() - start
        self.iteration += 1
        record["seconds"] = round(self.train_seconds, 6)
        return record

    # --- the loop ------------------------------------------------------------------------

    def train(self, *, until: int | None = None, progress: bool = False,
              callbacks: Sequence[Callback] = ()) -> TrainResult:
        """Run iterations up to ``until`` (default: ``config.iterations``), from where it stands.

        Around the loop: :class:`MetricsLog` (a line per iteration in ``metrics.jsonl``) and
        :class:`Checkpoints` (every ``checkpoint_every`` iterations and at the end), with a run
        directory; :class:`Progress` if ``progress``; then ``callbacks`` (evaluation hooks,
        sweep reporters), in that order. The first Ctrl-C finishes the current iteration, saves
        a checkpoint and returns (``interrupted=True``).

        Raises:
            TrainingError: a non-finite objective or gradient (the last good checkpoint is kept).
            NonFiniteError: the plugin produced NaN or infinity (one line naming it, the phase,
                the step and the component).
        """
        end = self.config.iterations if until is None else min(until, self.config.iterations)
        hooks: list[Callback] = []
        if self.run_dir is not None:
            hooks += [MetricsLog(self.run_dir / METRICS), Checkpoints(self.config.checkpoint_every)]
        if progress:
            hooks.append(Progress())
        hooks += list(callbacks)
        interrupt = _Interrupt()
        try:
            for hook in hooks:
                hook.on_train_start(self, end)
            with interrupt.installed():
                while self.iteration < end and not interrupt.requested:
                    record = self.run_iteration()
                    for hook in hooks:
                        hook.on_iteration_end(self, record)
            for hook in hooks:
                hook.on_train_end(self)
        finally:
            for hook in hooks:
                hook.close()
        return TrainResult(self.iteration, self.train_seconds, interrupt.requested, self.last_checkpoint)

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
        try:
            self.load_state_dict(state)
        except TrainingError:
            raise
        except (AttributeError, IndexError, KeyError, RuntimeError, TypeError, ValueError) as exc:
            # A valid torch file of another structure, or networks of other sizes (an edited
            # config.json): say so in one line.
            detail = " ".join(f"{type(exc).__name__}: {exc}".split())
            raise TrainingError(f"checkpoint {path} does not fit this run ({detail[:300]})") from None
        self.last_checkpoint = path


# --- callbacks ----------------------------------------------------------------------------


class Callback:
    """A hook around :meth:`Trainer.train`'s loop (in the manner of stable-baselines3).

    Override what you need: ``on_train_start(trainer, end)`` before the first iteration,
    ``on_iteration_end(trainer, record)`` after each (``record`` is the metrics line),
    ``on_train_end(trainer)`` when the loop ends normally or on Ctrl-C, and ``close()`` always,
    also after an error.

    Example:
        >>> class Every(Callback):
        ...     def __init__(self): self.seen = []
        ...     def on_iteration_end(self, trainer, record): self.seen.append(record["iteration"])
    """

    def on_train_start(self, trainer: Trainer, end: int) -> None:
        """Called once before the first iteration (``end``: the iteration training stops at)."""

    def on_iteration_end(self, trainer: Trainer, record: dict[str, Any]) -> None:
        """Called after each iteration with its metrics record."""

    def on_train_end(self, trainer: Trainer) -> None:
        """Called when the loop ends without an error (done, or interrupted)."""

    def close(self) -> None:
        """Called last, whatever happened."""


class MetricsLog(Callback):
    """Appends each iteration's record to ``metrics.jsonl`` (flushed per line).

    After a resume it first drops the lines written after the checkpoint: they are recomputed
    exactly, so the file always holds one line per iteration done.
    """

    def __init__(self, path: Path) -> None:
        self.path, self.file = Path(path), None

    def on_train_start(self, trainer: Trainer, end: int) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            keep = [r for r in read_metrics(self.path) if r["iteration"] <= trainer.iteration]
            text = "".join(json.dumps(r) + "\n" for r in keep)
            atomic_write_text(self.path, text, what="metrics")
        self.file = self.path.open("a")

    def on_iteration_end(self, trainer: Trainer, record: dict[str, Any]) -> None:
        self.file.write(json.dumps(record) + "\n")
        self.file.flush()

    def close(self) -> None:
        if self.file is not None:
            self.file.close()
            self.file = None


class Checkpoints(Callback):
    """Saves a checkpoint every ``every`` iterations and when the loop ends."""

    def __init__(self, every: int) -> None:
        self.every = every

    def on_iteration_end(self, trainer: Trainer, record: dict[str, Any]) -> None:
        if trainer.iteration % self.every == 0:
            trainer.save_checkpoint()

    def on_train_end(self, trainer: Trainer) -> None:
        trainer.save_checkpoint()


class Progress(Callback):
    """A progress bar on a terminal; otherwise (a log file, CI) one line every ``every`` seconds.

    Args:
        stream: where to write (default: ``sys.stderr``).
        every: seconds between lines when ``stream`` is not a terminal (the last iteration is
            always reported).
    """

    def __init__(self, stream: Any = None, every: float = 10.0) -> None:
        self.stream, self.every = stream, every
        self.bar, self.last, self.end = None, 0.0, 0

    def on_train_start(self, trainer: Trainer, end: int) -> None:
        stream = self.stream if self.stream is not None else sys.stderr
        self.stream, self.end = stream, end
        if getattr(stream, "isatty", lambda: False)():
            from tqdm.auto import tqdm

            self.bar = tqdm(total=end, initial=trainer.iteration, unit="it", dynamic_ncols=True,
                            leave=False, file=stream)
        self.last = time.monotonic()

    def on_iteration_end(self, trainer: Trainer, record: dict[str, Any]) -> None:
        J, sat = f"{record['J_defender']:.3g}", f"{record['satisfied']:.2f}"
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(J=J, sat=sat)
            return
        now = time.monotonic()
        if now - self.last >= self.every or trainer.iteration >= self.end:
            self.last = now
            print(f"iteration {trainer.iteration}/{self.end}: J {J}, satisfied {sat}, "
                  f"{trainer.train_seconds:.0f} s", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
