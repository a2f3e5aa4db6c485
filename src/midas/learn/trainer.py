"""The trainer: the loop of acting, twin double-DQN updates, validation and checkpoints.

One iteration: the worlds take one ε-greedy step (:class:`~midas.learn.acting.Actor`: greedy in
the average of the two heads; the transitions go to the replay buffer as n-step transitions once
their windows are complete; each finished episode is replaced by a new one from the training
mix); each finished episode adds as many updates as it had steps (the paper's schedule; under
``update_schedule`` ``steps`` every step of the worlds adds ``num_worlds`` instead); the updates
run; the lagged copies follow softly every ``target_every`` updates, and a Polyak average of the
online weights (the evaluated policy) after every update where ``policy_ema`` asks for one.
Validation runs on the validation set every ``validate_every`` environment steps and keeps the
best policy in ``best.pt``; the run directory (:mod:`midas.learn.rundir`) holds the checkpoints,
``run.json`` and the TensorBoard logs.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from midas.errors import ConfigError
from midas.learn.acting import TrainingSets, episode_rates
from midas.learn.checkpoint import COUNTERS, save_checkpoint
from midas.learn.config import TrainConfig
from midas.learn.fleet import controlled_count, make_actor
from midas.learn.learner import Learner
from midas.learn.memory import keep_freed_memory
from midas.learn.nstep import window_bytes
from midas.learn.planner import require_device
from midas.learn.replay import Batch, PrioritizedReplayBuffer, ReplayBuffer, replay_bytes
from midas.learn.rundir import (
    RunLog,
    check_run_datasets,
    checkpoint_payload,
    diverged,
    nonfinite_parameter,
    print_run_progress,
    read_last_checkpoint,
    remove_stale_temporaries,
    restore_checkpoint,
    write_run_record,
)
from midas.learn.validation import Validation, set_run_threads
from midas.names import DEVICES
from midas.provenance import git_commit
from midas.sim.config import SimConfig
from midas.sim.world import world_bytes
from midas.validate import require_memory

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
        checkpoint: dict[str, Any] | None = None,
    ) -> None:
        if device not in DEVICES and not device.startswith("cuda:"):
            raise ConfigError(f"device must be {' or '.join(map(repr, DEVICES))}, got {device!r}")
        require_device(device)
        self.config = config
        #: The commit of the code this process trains with, read when it starts (a commit made
        #: while a long run goes on is not the code it ran).
        self.source_commit = git_commit()
        self.run_dir = Path(run_dir)
        self.road, self.sim = sets.road, sets.sim
        self.device = torch.device(device)
        self.progress = progress
        self.dataset_hashes = sets.hashes()
        # A resumed run's checkpoint is read and checked first: a damaged one is refused before
        # the networks, the buffer and the worlds are built (``checkpoint``: read already, by
        # read_last_checkpoint, before the data sets were).
        data = None
        if resume and checkpoint is not None:
            check_run_datasets(checkpoint, self.dataset_hashes, self.run_dir / "last.pt")
            data = checkpoint
        elif resume:
            data = read_last_checkpoint(self.run_dir, config, self.sim, self.dataset_hashes)
        episodes = spread_indices(len(sets.validation), config.validation_episodes)
        self.validation = Validation(
            self.road, self.sim, sets.validation.subset("validation", episodes), config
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
        self.actor = make_actor(config, sets, self.rngs, self.buffer)
        self.counters = dict.fromkeys(COUNTERS, 0)
        self.pending_updates = 0.0
        # sampling_s (replay sampling and the batch's move to the device) is part of updates_s.
        self.timing = {"acting_s": 0.0, "updates_s": 0.0, "validation_s": 0.0, "sampling_s": 0.0}
        self.last_loss = self.last_q = math.nan
        if data is not None:
            restore_checkpoint(self, data, str(self.run_dir / "last.pt"))
        else:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            self.actor.start_episodes()
        remove_stale_temporaries(self.run_dir)
        self.log = RunLog(self.run_dir, config, enabled=tensorboard)

    def train(self) -> dict[str, Any]:
        """Run until ``total_steps`` environment steps; returns the run record."""
        loop = self.start_loop()
        while not self.done():
            self.act()
            start = time.perf_counter()
            for _ in range(self.updates_due()):
                self._update()
            self.after_updates(loop, time.perf_counter() - start)
        return self.finish()

    def start_loop(self) -> _Loop:
        """Set the threads and the next validation and checkpoint steps: the loop's state."""
        set_run_threads(self.config.threads)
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
            self.log.episode(episode, self.counters["env_steps"])
        if cfg.update_schedule == "episodes":
            # The world episodes' steps, not the vehicles': a fleet costs the updates of one ego.
            for length in self.actor.ended_lengths:
                self.pending_updates += float(length) * cfg.updates_per_episode_step
        if cfg.update_schedule == "steps":
            self.pending_updates += cfg.num_worlds * cfg.updates_per_episode_step
        self.timing["acting_s"] += time.perf_counter() - start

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

    def _update(self) -> None:
        lr = self.config.learning_rate(self.counters["env_steps"])
        batch = self.sample()
        follow = self.learned(batch, *self.learner.update(batch, lr))
        if not math.isfinite(self.last_loss):
            what = f"the loss of update {self.counters['updates']} is {self.last_loss}"
            raise diverged(self.run_dir, self.counters["env_steps"], what)
        if follow:
            self.learner.follow()
        self.learner.average()

    def after_updates(self, loop: _Loop, updates_s: float) -> None:
        """Count ``updates_s`` seconds of updating; validate, checkpoint, log and print
        progress where due."""
        self.timing["updates_s"] += updates_s
        steps = self.counters["env_steps"]
        if loop.next_validation and steps >= loop.next_validation:
            self._validate_and_keep_best()
            loop.next_validation = _next_multiple(steps, self.config.validate_every)
        if loop.next_checkpoint and steps >= loop.next_checkpoint:
            self.save()
            loop.next_checkpoint = _next_multiple(steps, self.config.checkpoint_every)
        if self.counters["updates"]:
            self.log.training(steps, self.last_loss, self.last_q, self.actor.recent)
        now = time.perf_counter()
        if self.progress and now - loop.last_print > 2.0:
            loop.last_print = now
            print_run_progress(self, now - loop.start, steps - loop.steps_at_start)

    def finish(self) -> dict[str, Any]:
        """The last validation (unless this step had one), ``last.pt``, ``final.pt`` and
        ``run.json``; returns the run record."""
        last = self.validation.last
        if last is not None and last[0] == self.counters["env_steps"]:
            final = last[1]
        else:
            final = self._validate_and_keep_best()
        self.save()
        save_checkpoint(checkpoint_payload(self, include_replay=False), self.run_dir / "final.pt")
        record = write_run_record(self, final)
        self.log.close(final, self.validation.best)
        if self.progress:
            print(file=sys.stderr)
        return record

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

    def learned(self, batch: Batch, loss: float, q_mean: float, td_error: torch.Tensor) -> bool:
        """After an update on ``batch`` (its ``loss``, mean Q(s, a) and each transition's TD
        error |δ|): the TD errors become the transitions' priorities (prioritized replay), the
        update is counted; whether the lagged copies follow now (every ``target_every``)."""
        self.last_loss, self.last_q = loss, q_mean
        if isinstance(self.buffer, PrioritizedReplayBuffer) and batch.index is not None:
            self.buffer.update_priorities(batch.index, td_error.cpu().numpy())
        return self.count_update()

    def count_update(self) -> bool:
        """Count one update done; whether the lagged copies follow now (every ``target_every``)."""
        self.counters["updates"] += 1
        self.pending_updates -= 1.0
        return self.counters["updates"] % self.config.target_every == 0

    def _validate_and_keep_best(self) -> dict[str, float]:
        start = time.perf_counter()
        step = self.counters["env_steps"]
        training = episode_rates(self.actor.recent)
        entry, best = self.validation.run(self.learner, self.device, step, training)
        set_run_threads(self.config.threads)
        self.timing["validation_s"] += time.perf_counter() - start
        self.log.validation(entry, step, self.timing, self.counters["updates"])
        if best:
            self.save("best.pt", include_replay=False)
        return entry["validation"]

    def save(self, name: str = "last.pt", include_replay: bool | None = None) -> None:
        """Write a checkpoint into the run directory, with the replay buffer where
        ``include_replay`` (default: ``save_replay``) asks; never one with NaN or inf
        parameters (the run stops with :class:`TrainingError` instead)."""
        problem = nonfinite_parameter(self.learner)
        if problem is not None:
            raise diverged(self.run_dir, self.counters["env_steps"], problem)
        replay = self.config.save_replay if include_replay is None else include_replay
        save_checkpoint(checkpoint_payload(self, replay), self.run_dir / name)


@dataclasses.dataclass
class _Loop:
    """The training loop's clock and its next validation and checkpoint steps (0: none)."""

    start: float
    steps_at_start: int
    next_validation: int
    next_checkpoint: int
    last_print: float = 0.0


def training_bytes(config: TrainConfig, sim: SimConfig) -> int:
    """The bytes of what a run of ``config`` allocates by its sizes: its training worlds, its
    replay buffer and its n-step windows (one per controlled vehicle of each world)."""
    N, F = sim.max_agents, sim.num_features
    streams = config.num_worlds * controlled_count(config, N)
    return (
        config.num_worlds * world_bytes(sim)
        + replay_bytes(config.buffer_size, N, F)
        + window_bytes(config.n_step, streams, N, F)
    )


def check_training_memory(configs: list[TrainConfig], sim: SimConfig) -> None:
    """Refuse, before any data set is read, runs that together need more memory than this
    machine has (:func:`training_bytes`; the runs of one process add up).

    Raises:
        ConfigError: naming the runs, the GiB they need and the machine's.
    """
    needed = sum(training_bytes(c, sim) for c in configs)
    what = "the run" if len(configs) == 1 else f"the {len(configs)} runs"
    require_memory(
        f"{what} (worlds, replay buffer and n-step windows of its settings)", needed, touched=False
    )


def spread_indices(size: int, count: int) -> list[int]:
    """``count`` indices spread evenly over ``range(size)`` (all of them when ``count`` is 0 or
    at least ``size``), so that a subset keeps every kind of a set built in blocks by kind."""
    if count == 0 or count >= size:
        return list(range(size))
    return [i * size // count for i in range(count)]


def _next_multiple(value: int, every: int) -> int:
    """The first multiple of ``every`` above ``value`` (0 when ``every`` is 0: never)."""
    return 0 if every == 0 else (value // every + 1) * every
