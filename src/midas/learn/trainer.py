"""The trainer: batched acting, replay, twin double-DQN updates, validation, checkpoints, logs.

One iteration: the worlds take one ε-greedy step (:class:`~midas.learn.acting.Actor`: greedy in
the average of the two heads; the transitions go to the replay buffer as n-step transitions once
their windows are complete; each finished episode is replaced by a new one from the training
mix); each finished episode adds as many updates as it had steps (the paper's schedule; under ``update_schedule`` ``steps`` every step of the worlds adds
``num_worlds`` instead); the updates run; the lagged copies follow softly every ``target_every``
updates, and a Polyak average of the online weights (the evaluated policy) after every update
where ``policy_ema`` asks for one. Validation runs on the validation set every
``validate_every`` environment steps and keeps the best policy in ``best.pt``.

A run directory ``runs/<name>/`` holds ``run.json`` (config, git commit, versions, seeds,
data-set hashes, time split), ``last.pt`` (everything needed to resume exactly: networks, lagged
copies, optimizer, counters, random states, the worlds' state, the replay buffer), ``best.pt``,
``final.pt`` and TensorBoard logs in ``tb/``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from midas.errors import CheckpointError, ConfigError, TrainingError
from midas.evaluate.evaluation import EvalOptions, eval_config, trial_specs
from midas.evaluate.metrics import episode_metrics
from midas.evaluate.runner import rollout
from midas.io import write_atomic
from midas.learn.acting import Actor, TrainingSets, episode_rates
from midas.learn.checkpoint import (
    COUNTERS,
    RESUME_KEYS,
    check_finite,
    load_checkpoint,
    save_checkpoint,
)
from midas.learn.config import TrainConfig
from midas.learn.learner import Learner
from midas.learn.memory import keep_freed_memory
from midas.learn.planner import QNetworkPlanner
from midas.learn.replay import Batch, PrioritizedReplayBuffer, ReplayBuffer
from midas.names import DEVICES
from midas.provenance import git_commit, versions
from midas.sim.world import set_simulator_threads
from midas.validate import usable_cpus

_STREAMS = ("episodes", "exploration", "replay")


class Trainer:
    """One training run (see the module docstring).

    Args:
        config: Training settings.
        run_dir: Where the run writes; with ``resume``, where it reads ``last.pt`` from.
        sets: The training and validation data sets, with their map and simulator settings
            (:meth:`TrainingSets.load <midas.learn.acting.TrainingSets.load>` reads a suite).
        device: ``cpu`` or ``cuda``.
        resume: Continue the run in ``run_dir`` from its ``last.pt`` (``total_steps`` may grow).
        progress: Print a progress line with ETA to stderr.
        tensorboard: Write TensorBoard logs.
    """

    def __init__(
        self,
        config: TrainConfig,
        run_dir: str | Path,
        sets: TrainingSets,
        device: str = "cpu",
        resume: bool = False,
        progress: bool = True,
        tensorboard: bool = True,
    ) -> None:
        if device not in DEVICES and not device.startswith("cuda:"):
            raise ConfigError(f"device must be {' or '.join(map(repr, DEVICES))}, got {device!r}")
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise ConfigError("device 'cuda' asked for, but torch sees no CUDA device")
        self.config = config
        #: The commit of the code this process trains with, read when it starts (a commit made
        #: while a long run goes on is not the code it ran).
        self.source_commit = git_commit()
        self.run_dir = Path(run_dir)
        self.road, self.sim = sets.road, sets.sim
        self.device = torch.device(device)
        self.progress = progress
        self.dataset_hashes = sets.hashes()
        self.validation = sets.validation.subset(
            "validation", spread_indices(len(sets.validation), config.validation_episodes)
        )
        seeds = np.random.SeedSequence(config.seed).spawn(len(_STREAMS) + 2)
        self.rngs = {
            name: np.random.default_rng(s) for name, s in zip(_STREAMS, seeds, strict=False)
        }
        torch.manual_seed(int(seeds[len(_STREAMS)].generate_state(1)[0]))
        # The varied traffic's stream is there only when it varies anything, so that a run of the
        # paper's traffic keeps the streams it always had.
        if config.traffic_variety().varies:
            self.rngs["traffic"] = np.random.default_rng(seeds[len(_STREAMS) + 1])
        N, Fdim = self.sim.max_agents, self.sim.num_features
        keep_freed_memory()
        self.learner = Learner(config, N, Fdim, self.device)
        #: The seeds this run was trained with in one process (None: alone).
        self.group_seeds: list[int] | None = None
        self.buffer: ReplayBuffer = (
            PrioritizedReplayBuffer(config.buffer_size, N, Fdim, config.priority_alpha)
            if config.priority_alpha > 0
            else ReplayBuffer(config.buffer_size, N, Fdim)
        )
        self.actor = Actor(config, sets, self.rngs, self.buffer)
        self.counters = dict.fromkeys(COUNTERS, 0)
        self.pending_updates = 0.0
        # One entry per validation: the step, the validation metrics, the training episodes'.
        self.history: list[dict[str, Any]] = []
        self.best: dict[str, float] | None = None
        self.last_validation: tuple[int, dict[str, float]] | None = None
        # sampling_s (replay sampling and the batch's move to the device) is part of updates_s.
        self.timing = {"acting_s": 0.0, "updates_s": 0.0, "validation_s": 0.0, "sampling_s": 0.0}
        self.last_loss = math.nan
        self.last_q = math.nan
        if resume:
            self._resume()
        else:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            self.actor.start_episodes()
        remove_stale_temporaries(self.run_dir)
        self.writer: Any = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(self.run_dir / "tb"))
            settings = "\n".join(
                f"| {k} | {json.dumps(v)} |" for k, v in self.config.to_dict().items()
            )
            self.writer.add_text("config", "| setting | value |\n|---|---|\n" + settings, 0)

    # ------------------------------------------------------------------ learning
    def updates_due(self) -> int:
        """The updates the schedule owes now (``TrainConfig.update_schedule``): none until more
        than ``learning_starts`` transitions are stored (under ``steps``, until that many are
        sure to be, an n-step window holding back at most n − 1 steps of each world)."""
        cfg = self.config
        if cfg.update_schedule == "steps":
            stored = self.counters["env_steps"] - (cfg.n_step - 1) * cfg.num_worlds
            ready = stored > cfg.learning_starts
        else:
            ready = len(self.buffer) > cfg.learning_starts
        return int(self.pending_updates) if ready else 0

    def sample(self) -> Batch:
        """The next update's batch, drawn by the run's replay stream, on the run's device."""
        start = time.perf_counter()
        cfg, rng = self.config, self.rngs["replay"]
        if isinstance(self.buffer, PrioritizedReplayBuffer):
            beta = cfg.priority_exponent(self.counters["env_steps"])
            batch = self.buffer.sample(cfg.batch_size, rng, beta)
        else:
            batch = self.buffer.sample(cfg.batch_size, rng)
        batch = batch.to(self.device)
        self.timing["sampling_s"] += time.perf_counter() - start
        return batch

    def learned_from(self, batch: Batch, td_error: torch.Tensor) -> None:
        """After an update on ``batch``: its transitions' TD errors become their priorities
        (prioritized replay; nothing otherwise)."""
        if isinstance(self.buffer, PrioritizedReplayBuffer) and batch.index is not None:
            self.buffer.update_priorities(batch.index, td_error.cpu().numpy())

    def _update(self) -> None:
        lr = self.config.learning_rate(self.counters["env_steps"])
        batch = self.sample()
        self.last_loss, self.last_q, td_error = self.learner.update(batch, lr)
        self.learned_from(batch, td_error)
        if not math.isfinite(self.last_loss):
            self.diverged(f"the loss of update {self.counters['updates'] + 1} is {self.last_loss}")
        if self.count_update():
            self.learner.follow()
        self.learner.average()

    def count_update(self) -> bool:
        """Count one update done; whether the lagged copies follow now (every ``target_every``)."""
        self.counters["updates"] += 1
        self.pending_updates -= 1.0
        return self.counters["updates"] % self.config.target_every == 0

    def diverged(self, what: str) -> None:
        """Stop the run: ``what`` went NaN or infinite. Nothing more is written, so the last
        checkpoint (``last.pt``, ``best.pt``) stays the last good one.

        Raises:
            TrainingError: always.
        """
        last = self.run_dir / "last.pt"
        kept = f"; {last} is the last good checkpoint" if last.is_file() else ""
        raise TrainingError(
            f"training diverged at step {self.counters['env_steps']}: {what}{kept} (a smaller "
            "lr, grad_clip or the huber loss may help)"
        )

    def _check_finite(self) -> None:
        """:meth:`diverged` unless every parameter of the learner's networks is finite."""
        for role, module in (
            ("online network", self.learner.net),
            ("lagged copy", self.learner.lagged),
            ("policy", self.learner.policy),
        ):
            for name, p in module.named_parameters():
                if not bool(torch.isfinite(p).all()):
                    self.diverged(f"the {role}'s parameter {name!r} holds NaN or inf")

    # ------------------------------------------------------------------ validation
    def validate(self, action_noise: float = 0.0) -> dict[str, float]:
        """Metrics of the evaluated greedy policy on the validation episodes; with
        ``action_noise``, the other agents' actions flipped with that probability, as ``midas
        eval --trials 1 --action-noise`` runs them."""
        planner = QNetworkPlanner(
            self.learner.policy,
            name="training",
            device=str(self.device),
            action_heads=self.config.action_heads,
        )
        sim, specs = self.sim, self.validation.specs
        if action_noise:
            options = EvalOptions(trials=1, action_noise=action_noise)
            sim, specs = eval_config(sim, options), trial_specs(self.validation, options, 0)
        rec = rollout(self.road, sim, planner, specs, num_worlds=256)
        self.learner.net.train()
        return episode_metrics(rec.outcome, rec.steps)

    @staticmethod
    def _better(new: dict[str, float], old: dict[str, float] | None) -> bool:
        """Success % minus collision % decides (a policy that collides is not preferred to one
        that times out as often; close to the original's ``pfmc-2``), averaged with the same
        at the validation's action noise where both have one (``noise_success``,
        ``noise_collision``), then the shorter time."""
        if old is None:
            return True
        both_noisy = "noise_success" in new and "noise_success" in old

        def key(m: dict[str, float]) -> tuple[float, float]:
            score = m["success"] - m["collision"]
            if both_noisy:
                score = (score + m["noise_success"] - m["noise_collision"]) / 2
            return (score, -m["time_to_finish"])

        return key(new) > key(old)

    def _validate_and_keep_best(self) -> dict[str, float]:
        start = time.perf_counter()
        metrics = self.validate()
        entry: dict[str, dict[str, float]] = {"validation": metrics}
        candidate = dict(metrics)
        if self.config.validation_noise:
            noisy = self.validate(self.config.validation_noise)
            entry["validation_noise"] = noisy
            candidate |= {f"noise_{k}": v for k, v in noisy.items()}
        self._set_threads()
        self.timing["validation_s"] += time.perf_counter() - start
        step = self.counters["env_steps"]
        self.last_validation = (step, metrics)
        training = episode_rates(self.actor.recent)
        self.history.append({"env_steps": step, **entry, "training": training})
        if self.writer is not None:
            for which in ("validation", "validation_noise"):
                for name, value in entry.get(which, {}).items():
                    self.writer.add_scalar(f"{which}/{name}", value, step)
            # Throughput so far: environment steps per second of the run's timed work (acting,
            # updates, validation), updates per second of updating.
            t = self.timing
            timed = t["acting_s"] + t["updates_s"] + t["validation_s"]
            self.writer.add_scalar("perf/env_steps_per_s", step / timed if timed else 0.0, step)
            self.writer.add_scalar(
                "perf/updates_per_s",
                self.counters["updates"] / t["updates_s"] if t["updates_s"] else 0.0,
                step,
            )
        if self._better(candidate, self.best):
            self.best = {**candidate, "env_steps": float(step)}
            self._check_finite()
            save_checkpoint(self.state_dict(include_replay=False), self.run_dir / "best.pt")
        return metrics

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self, include_replay: bool) -> dict[str, Any]:
        """Everything a checkpoint holds: the configs, the learner's networks and optimizer,
        counters, every random state, the worlds, the episodes under way, the n-step windows,
        logs, and with ``include_replay`` the replay buffer (what resuming needs);
        :meth:`load_state_dict` restores it."""
        payload: dict[str, Any] = {
            "train_config": self.config.to_dict(),
            "sim_config": dataclasses.asdict(self.sim),
            "num_rows": self.sim.max_agents,
            "num_features": self.sim.num_features,
            **self.learner.state_dict(),
            "counters": dict(self.counters),
            "pending_updates": self.pending_updates,
            "rng": {name: rng.bit_generator.state for name, rng in self.rngs.items()},
            "torch_rng": torch.get_rng_state(),
            **self.actor.state_dict(),
            "history": self.history,
            "best": self.best,
            "timing": dict(self.timing),
            "dataset_hashes": self.dataset_hashes,
        }
        if include_replay:
            payload["replay"] = self.buffer.state_dict()
        return payload

    def save(self, name: str = "last.pt") -> None:
        """Write a checkpoint into the run directory (never one with NaN or inf parameters:
        :meth:`diverged` stops the run instead)."""
        self._check_finite()
        save_checkpoint(self.state_dict(self.config.save_replay), self.run_dir / name)

    def _resume(self) -> None:
        path = self.run_dir / "last.pt"
        if not path.exists():
            # A run stopped before its first checkpoint, or whose checkpoint could not be
            # written (a full disk leaves best.pt, the smaller file, without last.pt).
            present = sorted(p.name for p in self.run_dir.glob("*.pt"))
            raise CheckpointError(
                f"{path}: no such checkpoint, so the run cannot resume"
                + (f" ({', '.join(present)} present: was the disk full?)" if present else "")
                + (
                    f"; it saves last.pt every {self.config.checkpoint_every:,} steps"
                    if self.config.checkpoint_every
                    else ""
                )
                + ": start it again without --resume (another --name, or remove the directory)"
            )
        data = load_checkpoint(path)
        try:
            saved = TrainConfig.from_dict(data["train_config"])
        except (ConfigError, TypeError, AttributeError) as error:
            raise CheckpointError(f"{path}: field 'train_config': {error}") from None
        if data["sim_config"] != dataclasses.asdict(self.sim):
            theirs = data["sim_config"] if isinstance(data["sim_config"], dict) else {}
            mine = dataclasses.asdict(self.sim)
            diff = sorted(k for k in mine.keys() | theirs.keys() if mine.get(k) != theirs.get(k))
            raise CheckpointError(
                f"{path}: the run was trained with other simulator settings "
                f"({', '.join(diff) or 'sim_config'}); cannot resume"
            )
        ignore = {"total_steps", "validate_every", "checkpoint_every", "threads", "compile"}
        diff = [
            f.name
            for f in dataclasses.fields(TrainConfig)
            if f.name not in ignore and getattr(saved, f.name) != getattr(self.config, f.name)
        ]
        if diff:
            raise CheckpointError(
                f"{path}: cannot resume with different settings ({', '.join(diff)}); only "
                "total_steps, validate_every, checkpoint_every, threads and compile may change"
            )
        if data["dataset_hashes"] != self.dataset_hashes:
            raise CheckpointError(f"{path}: the training data sets differ from the run's")
        if "replay" not in data:
            raise CheckpointError(
                f"{path}: has no replay buffer (save_replay was off); cannot resume"
            )
        for key in RESUME_KEYS:
            if key not in data:
                raise CheckpointError(
                    f"{path}: has no {key!r} (written by an older release); cannot resume"
                )
        self.load_state_dict(data, str(path))

    def load_state_dict(self, data: dict[str, Any], source: str = "checkpoint") -> None:
        """Restore what :meth:`state_dict` saved, replay buffer included (``source`` names the
        checkpoint in errors).

        Raises:
            CheckpointError: if a part does not fit this run (the optimizer's parameters, the
                replay buffer's or the n-step windows' shapes).
        """
        for key in ("network", "lagged", "policy"):
            if key in data:
                check_finite(data[key], key, source)
        self.learner.load_state_dict(data, source)
        self.counters = {k: int(v) for k, v in data["counters"].items()}
        self.pending_updates = float(data["pending_updates"])
        # Updates are earned by environment steps only: more than those earned would run on
        # for as long as they say (10**40 of them is a hang, not an error).
        earned = self.counters["env_steps"] * self.config.updates_per_episode_step
        owed = self.counters["updates"] + self.pending_updates
        if owed > earned * (1 + 1e-9) + 1:
            raise CheckpointError(
                f"{source}: {self.counters['updates']} updates done and {self.pending_updates:g} "
                f"pending exceed the {earned:g} that {self.counters['env_steps']} environment "
                "steps earn"
            )
        if set(data["rng"]) != set(self.rngs):
            raise CheckpointError(
                f"{source}: field 'rng' must hold the random streams {', '.join(self.rngs)}"
            )
        for name, state in data["rng"].items():
            self.rngs[name].bit_generator.state = state
        torch.set_rng_state(data["torch_rng"])
        self.actor.load_state_dict(data, source)
        self.history = list(data["history"])
        self.best = data["best"]
        self.timing = {**self.timing, **data["timing"]}
        try:
            self.buffer.load_state_dict(data["replay"])
        except ConfigError as error:
            raise CheckpointError(f"{source}: {error}; cannot resume") from None

    # ------------------------------------------------------------------ the loop
    def _set_threads(self) -> None:
        # The run's threads for torch and for the simulator's parallel kernels (validation runs
        # them: beside another run, more threads than the run's share slow it by a third or more).
        # The kernels share the OpenMP runtime with torch and reset its thread count when they
        # first run, so the setting is applied again after them. At most one per usable CPU
        # (a run resumed on a smaller machine; far more make the thread pools abort).
        if self.config.threads:
            threads = min(self.config.threads, usable_cpus())
            set_simulator_threads(threads)
            torch.set_num_threads(threads)

    def train(self) -> dict[str, Any]:
        """Run until ``total_steps`` environment steps; returns the run record."""
        loop = self.start_loop()
        while not self.done():
            self.act()
            start = time.perf_counter()
            for _ in range(self.updates_due()):
                self._update()
            self.timing["updates_s"] += time.perf_counter() - start
            self.after_updates(loop)
        return self.finish()

    def start_loop(self) -> _Loop:
        """Set the threads and the next validation and checkpoint steps: the loop's state."""
        self._set_threads()
        steps = self.counters["env_steps"]
        return _Loop(
            start=time.perf_counter(),
            steps_at_start=steps,
            next_validation=_next_multiple(steps, self.config.validate_every),
            next_checkpoint=_next_multiple(steps, self.config.checkpoint_every),
        )

    def done(self) -> bool:
        """Whether the run has its ``total_steps``."""
        return self.counters["env_steps"] >= self.config.total_steps

    def act(self) -> None:
        """One step of every world; the finished episodes counted, and the updates they owe
        (timed as acting)."""
        start = time.perf_counter()
        cfg = self.config
        epsilon = cfg.epsilon(self.counters["env_steps"])
        finished = self.actor.step(self.learner.net, self.learner.policy, self.device, epsilon)
        self.counters["env_steps"] += cfg.num_worlds
        for episode in finished:
            self.counters["episodes"] += 1
            if cfg.update_schedule == "episodes":
                self.pending_updates += float(episode.length) * cfg.updates_per_episode_step
            if self.writer is not None:
                step = self.counters["env_steps"]
                self.writer.add_scalar("train/episode_return", episode.total_reward, step)
                self.writer.add_scalar("train/episode_length", episode.length, step)
        if cfg.update_schedule == "steps":
            self.pending_updates += cfg.num_worlds * cfg.updates_per_episode_step
        self.timing["acting_s"] += time.perf_counter() - start

    def after_updates(self, loop: _Loop) -> None:
        """Validate, checkpoint, log and print progress where due."""
        cfg = self.config
        steps = self.counters["env_steps"]
        if loop.next_validation and steps >= loop.next_validation:
            self._validate_and_keep_best()
            loop.next_validation = _next_multiple(steps, cfg.validate_every)
        if loop.next_checkpoint and steps >= loop.next_checkpoint:
            self.save()
            loop.next_checkpoint = _next_multiple(steps, cfg.checkpoint_every)
        self._log_scalars()
        now = time.perf_counter()
        if self.progress and now - loop.last_print > 2.0:
            loop.last_print = now
            self._print_progress(now - loop.start, steps - loop.steps_at_start)

    def finish(self) -> dict[str, Any]:
        """The last validation (unless this step had one), ``last.pt``, ``final.pt`` and
        ``run.json``; returns the run record."""
        if (
            self.last_validation is not None
            and self.last_validation[0] == self.counters["env_steps"]
        ):
            final = self.last_validation[1]
        else:
            final = self._validate_and_keep_best()
        self.save()
        save_checkpoint(self.state_dict(include_replay=False), self.run_dir / "final.pt")
        record = self._record(final)
        write_atomic(self.run_dir / "run.json", (json.dumps(record, indent=1) + "\n").encode())
        if self.writer is not None:
            # TensorBoard's HPARAMS tab: the settings beside the best and the final validation.
            hparams = {
                k: v if isinstance(v, int | float | str | bool) else json.dumps(v)
                for k, v in self.config.to_dict().items()
            }
            metrics = {f"hparam/final_{k}": float(v) for k, v in final.items()}
            metrics.update({f"hparam/best_{k}": float(v) for k, v in (self.best or {}).items()})
            self.writer.add_hparams(hparams, metrics, run_name=".")
            self.writer.close()
        if self.progress:
            print(file=sys.stderr)
        return record

    def _log_scalars(self) -> None:
        if self.writer is None or self.counters["updates"] == 0:
            return
        step = self.counters["env_steps"]
        if step % (10 * self.config.num_worlds) >= self.config.num_worlds:
            return
        w = self.writer
        w.add_scalar("train/loss", self.last_loss, step)
        w.add_scalar("train/q_mean", self.last_q, step)
        w.add_scalar("train/epsilon", self.config.epsilon(step), step)
        for name, value in episode_rates(self.actor.recent).items():
            w.add_scalar(f"train/{name}", value, step)

    def _print_progress(self, elapsed: float, done: int) -> None:
        cfg = self.config
        steps = self.counters["env_steps"]
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (cfg.total_steps - steps) / rate if rate > 0 else math.inf
        collisions = episode_rates(self.actor.recent).get("collision", math.nan)
        print(
            f"\r{cfg.model} seed {cfg.seed}: {steps}/{cfg.total_steps} steps "
            f"({100 * steps / cfg.total_steps:4.1f}%), {self.counters['updates']} updates, "
            f"ε {cfg.epsilon(steps):.3f}, loss {self.last_loss:.3f}, train collision "
            f"{collisions:5.1f}%, ETA {eta / 60:5.1f} min   ",
            end="",
            file=sys.stderr,
            flush=True,
        )

    def _record(self, final: dict[str, float]) -> dict[str, Any]:
        t = self.timing
        total = t["acting_s"] + t["updates_s"] + t["validation_s"]
        return {
            "config": self.config.to_dict(),
            "sim_config": dataclasses.asdict(self.sim),
            "git_commit": self.source_commit,
            "versions": versions(),
            "seed": self.config.seed,
            "device": str(self.device),
            "dataset_hashes": self.dataset_hashes,
            "compile_fallback": self.learner.compile_fallback,
            "trained_with_seeds": self.group_seeds,
            "counters": dict(self.counters),
            "final_validation": final,
            "best_validation": self.best,
            "history": self.history,
            "timing": {
                **self.timing,
                "acting_fraction": self.timing["acting_s"] / total if total else 0.0,
                "updates_fraction": self.timing["updates_s"] / total if total else 0.0,
                "sampling_fraction": self.timing["sampling_s"] / total if total else 0.0,
                "updates_per_s": (
                    self.counters["updates"] / self.timing["updates_s"]
                    if self.timing["updates_s"]
                    else 0.0
                ),
            },
        }


@dataclasses.dataclass
class _Loop:
    """The training loop's clock and its next validation and checkpoint steps (0: none)."""

    start: float
    steps_at_start: int
    next_validation: int
    next_checkpoint: int
    last_print: float = 0.0


def spread_indices(size: int, count: int) -> list[int]:
    """``count`` indices spread evenly over ``range(size)`` (all of them when ``count`` is 0 or
    at least ``size``), so that a subset keeps every kind of a set built in blocks by kind."""
    if count == 0 or count >= size:
        return list(range(size))
    return [i * size // count for i in range(count)]


def _next_multiple(value: int, every: int) -> int:
    """The first multiple of ``every`` above ``value`` (0 when ``every`` is 0: never)."""
    return 0 if every == 0 else (value // every + 1) * every


def remove_stale_temporaries(run_dir: Path) -> list[Path]:
    """Delete the temporary files that an interrupted atomic write left in ``run_dir``
    (``.NAME.<12 hex digits>.tmp``, :func:`midas.io.atomic_writer`; a killed ``paper`` run's is
    over a gigabyte); returns them."""
    stale = [p for p in run_dir.glob(".*.tmp") if re.fullmatch(r"\..+\.[0-9a-f]{12}\.tmp", p.name)]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale
