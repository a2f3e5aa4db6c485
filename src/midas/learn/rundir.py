"""A run's directory and what it says as it goes: checkpoints read back on resume, ``run.json``,
TensorBoard logs and the progress line.

``runs/<name>/`` holds ``run.json`` (config, git commit, versions, seeds, data-set hashes, time
split), ``last.pt`` (everything needed to resume exactly), ``best.pt``, ``final.pt`` and
TensorBoard logs in ``tb/``. A resumed run must be the run that wrote ``last.pt``: the same
settings but for :data:`RESUMABLE`, the same simulator settings and data sets.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from midas.errors import CheckpointError, ConfigError, TrainingError
from midas.io import write_atomic
from midas.learn.acting import Actor, Episode, episode_rates
from midas.learn.checkpoint import RESUME_KEYS, check_finite, load_checkpoint
from midas.learn.config import TrainConfig
from midas.learn.learner import Learner
from midas.learn.replay import ReplayBuffer
from midas.learn.validation import Validation
from midas.provenance import versions
from midas.sim.config import SimConfig

#: The settings a resumed run may change (all others must be those the run was trained with).
RESUMABLE: tuple[str, ...] = (
    "total_steps",
    "validate_every",
    "checkpoint_every",
    "threads",
    "compile",
)


def remove_stale_temporaries(run_dir: Path) -> list[Path]:
    """Delete the temporary files that an interrupted atomic write left in ``run_dir``
    (``.NAME.<12 hex digits>.tmp``, :func:`midas.io.atomic_writer`; a killed ``paper`` run's is
    over a gigabyte); returns them."""
    stale = [p for p in run_dir.glob(".*.tmp") if re.fullmatch(r"\..+\.[0-9a-f]{12}\.tmp", p.name)]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


def read_last_checkpoint(
    run_dir: Path,
    config: TrainConfig,
    sim: SimConfig,
    dataset_hashes: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The ``last.pt`` of the run in ``run_dir``, checked to be resumable by a run of ``config``
    and ``sim`` on the data sets of ``dataset_hashes`` (None: not yet known; then
    :func:`check_run_datasets` checks them once they are).

    Raises:
        CheckpointError: if there is no ``last.pt``, it cannot be read, or it was written by a
            run of other settings (but for :data:`RESUMABLE`), other simulator settings or other
            data sets, or lacks the replay buffer or another part resuming needs.
    """
    path = run_dir / "last.pt"
    if not path.exists():
        # A run stopped before its first checkpoint, or whose checkpoint could not be
        # written (a full disk leaves best.pt, the smaller file, without last.pt).
        present = sorted(p.name for p in run_dir.glob("*.pt"))
        raise CheckpointError(
            f"{path}: no such checkpoint, so the run cannot resume"
            + (f" ({', '.join(present)} present: was the disk full?)" if present else "")
            + (
                f"; it saves last.pt every {config.checkpoint_every:,} steps"
                if config.checkpoint_every
                else ""
            )
            + ": start it again without --resume (another --name, or remove the directory)"
        )
    data = load_checkpoint(path)
    try:
        saved = TrainConfig.from_dict(data["train_config"])
    except (ConfigError, TypeError, AttributeError) as error:
        raise CheckpointError(f"{path}: field 'train_config': {error}") from None
    mine = dataclasses.asdict(sim)
    if data["sim_config"] != mine:
        theirs = data["sim_config"] if isinstance(data["sim_config"], dict) else {}
        diff = sorted(k for k in mine.keys() | theirs.keys() if mine.get(k) != theirs.get(k))
        raise CheckpointError(
            f"{path}: the run was trained with other simulator settings "
            f"({', '.join(diff) or 'sim_config'}); cannot resume"
        )
    changed = [
        f.name
        for f in dataclasses.fields(TrainConfig)
        if f.name not in RESUMABLE and getattr(saved, f.name) != getattr(config, f.name)
    ]
    if changed:
        raise CheckpointError(
            f"{path}: cannot resume with different settings ({', '.join(changed)}); only "
            f"{', '.join(RESUMABLE[:-1])} and {RESUMABLE[-1]} may change"
        )
    if dataset_hashes is not None:
        check_run_datasets(data, dataset_hashes, path)
    if "replay" not in data:
        raise CheckpointError(f"{path}: has no replay buffer (save_replay was off); cannot resume")
    for key in RESUME_KEYS:
        if key not in data:
            raise CheckpointError(
                f"{path}: has no {key!r} (written by an older release); cannot resume"
            )
    _check_owed_updates(data["counters"], float(data["pending_updates"]), saved, str(path))
    return data


def check_run_datasets(
    data: Mapping[str, Any], dataset_hashes: Mapping[str, str], path: Path
) -> None:
    """Raise :class:`CheckpointError` unless the checkpoint ``data`` (read from ``path``) was
    trained on the data sets of ``dataset_hashes``."""
    if data["dataset_hashes"] != dataset_hashes:
        raise CheckpointError(f"{path}: the training data sets differ from the run's")


def _check_owed_updates(
    counters: Mapping[str, int], pending_updates: float, config: TrainConfig, source: str
) -> None:
    """Raise :class:`CheckpointError` where the updates done and pending exceed those the
    environment steps earn: updates are earned by steps only, and more than those earned would
    run on for as long as they say (10**40 of them is a hang, not an error)."""
    earned = counters["env_steps"] * config.updates_per_episode_step
    owed = counters["updates"] + pending_updates
    if owed > earned * (1 + 1e-9) + 1:
        raise CheckpointError(
            f"{source}: {counters['updates']} updates done and {pending_updates:g} "
            f"pending exceed the {earned:g} that {counters['env_steps']} environment "
            "steps earn"
        )


def nonfinite_parameter(learner: Learner) -> str | None:
    """Which parameter of the learner's networks holds NaN or inf (None: none does); a
    checkpoint is never written with one."""
    for role, module in (
        ("online network", learner.net),
        ("lagged copy", learner.lagged),
        ("policy", learner.policy),
    ):
        for name, p in module.named_parameters():
            if not bool(torch.isfinite(p).all()):
                return f"the {role}'s parameter {name!r} holds NaN or inf"
    return None


def diverged(run_dir: Path, step: int, what: str) -> TrainingError:
    """The error that stops a run whose ``what`` went NaN or infinite at environment step
    ``step``. Nothing more is written, so the last checkpoint (``last.pt``, ``best.pt``) stays
    the last good one."""
    last = run_dir / "last.pt"
    kept = f"; {last} is the last good checkpoint" if last.is_file() else ""
    return TrainingError(
        f"training diverged at step {step}: {what}{kept} (a smaller lr, grad_clip or the huber "
        "loss may help)"
    )


class Run(Protocol):
    """What a run's checkpoints and ``run.json`` hold of it (a
    :class:`~midas.learn.trainer.Trainer`)."""

    config: TrainConfig
    sim: SimConfig
    device: torch.device
    source_commit: str | None
    dataset_hashes: dict[str, str]
    group_seeds: list[int] | None
    run_dir: Path
    learner: Learner
    actor: Actor
    buffer: ReplayBuffer
    validation: Validation
    rngs: dict[str, np.random.Generator]
    counters: dict[str, int]
    pending_updates: float
    timing: dict[str, float]
    last_loss: float


def checkpoint_payload(run: Run, include_replay: bool) -> dict[str, Any]:
    """Everything a checkpoint holds: the configs, the learner's networks and optimizer,
    counters, every random state, the worlds, the episodes under way, the n-step windows,
    logs, and with ``include_replay`` the replay buffer (what resuming needs);
    :func:`restore_checkpoint` restores it."""
    payload: dict[str, Any] = {
        "train_config": run.config.to_dict(),
        "sim_config": dataclasses.asdict(run.sim),
        "num_rows": run.sim.max_agents,
        "num_features": run.sim.num_features,
        **run.learner.state_dict(),
        "counters": dict(run.counters),
        "pending_updates": run.pending_updates,
        "rng": {name: rng.bit_generator.state for name, rng in run.rngs.items()},
        "torch_rng": torch.get_rng_state(),
        **run.actor.state_dict(),
        "history": run.validation.history,
        "best": run.validation.best,
        "timing": dict(run.timing),
        "dataset_hashes": run.dataset_hashes,
    }
    if include_replay:
        payload["replay"] = run.buffer.state_dict()
    return payload


def restore_checkpoint(run: Run, data: dict[str, Any], source: str = "checkpoint") -> None:
    """Restore into ``run`` what :func:`checkpoint_payload` saved, replay buffer included
    (``source`` names the checkpoint in errors).

    Raises:
        CheckpointError: if a part does not fit the run (non-finite networks, the optimizer's
            parameters, the replay buffer's or the n-step windows' shapes, the worlds, the
            random streams; the owed updates are checked where it is read).
    """
    for key in ("network", "lagged", "policy"):
        if key in data:
            check_finite(data[key], key, source)
    run.learner.load_state_dict(data, source)
    run.counters = {k: int(v) for k, v in data["counters"].items()}
    run.pending_updates = float(data["pending_updates"])
    if set(data["rng"]) != set(run.rngs):
        raise CheckpointError(
            f"{source}: field 'rng' must hold the random streams {', '.join(run.rngs)}"
        )
    for name, state in data["rng"].items():
        run.rngs[name].bit_generator.state = state
    torch.set_rng_state(data["torch_rng"])
    run.actor.load_state_dict(data, source)
    run.validation.history = list(data["history"])
    run.validation.best = data["best"]
    run.timing = {**run.timing, **data["timing"]}
    try:
        run.buffer.load_state_dict(data["replay"])
    except ConfigError as error:
        raise CheckpointError(f"{source}: {error}; cannot resume") from None


def write_run_record(run: Run, final: dict[str, float]) -> dict[str, Any]:
    """Write ``run.json`` (atomically) and return it: the settings, the code and its versions,
    the data sets, the counters, the final and best validations and the history, and the time
    split (each part's seconds, and its fraction of acting, updates and validation)."""
    timing, counters = run.timing, run.counters
    total = timing["acting_s"] + timing["updates_s"] + timing["validation_s"]
    record = {
        "config": run.config.to_dict(),
        "sim_config": dataclasses.asdict(run.sim),
        "git_commit": run.source_commit,
        "versions": versions(),
        "seed": run.config.seed,
        "device": str(run.device),
        "dataset_hashes": run.dataset_hashes,
        "compile_fallback": run.learner.compile_fallback,
        "trained_with_seeds": run.group_seeds,
        "counters": dict(counters),
        "final_validation": final,
        "best_validation": run.validation.best,
        "history": run.validation.history,
        "timing": {
            **timing,
            "acting_fraction": timing["acting_s"] / total if total else 0.0,
            "updates_fraction": timing["updates_s"] / total if total else 0.0,
            "sampling_fraction": timing["sampling_s"] / total if total else 0.0,
            "updates_per_s": (
                counters["updates"] / timing["updates_s"] if timing["updates_s"] else 0.0
            ),
        },
    }
    write_atomic(run.run_dir / "run.json", (json.dumps(record, indent=1) + "\n").encode())
    return record


class RunLog:
    """The run's TensorBoard logs in ``run_dir/tb`` (nothing where ``enabled`` is false).

    Args:
        run_dir: The run's directory.
        config: The run's settings, written as a table when the log opens.
        enabled: Whether to write logs at all.
    """

    def __init__(self, run_dir: Path, config: TrainConfig, enabled: bool = True) -> None:
        self.config = config
        self.writer: Any = None
        if enabled:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(run_dir / "tb"))
            settings = "\n".join(f"| {k} | {json.dumps(v)} |" for k, v in config.to_dict().items())
            self.writer.add_text("config", "| setting | value |\n|---|---|\n" + settings, 0)

    def episode(self, episode: Episode, step: int) -> None:
        """A finished training episode's return and length at environment step ``step``."""
        if self.writer is not None:
            self.writer.add_scalar("train/episode_return", episode.total_reward, step)
            self.writer.add_scalar("train/episode_length", episode.length, step)

    def training(self, step: int, loss: float, q_mean: float, recent: Iterable[Episode]) -> None:
        """The last update's loss and mean Q, ε and the rates of the ``recent`` training
        episodes (:func:`~midas.learn.acting.episode_rates`), every tenth step of the worlds."""
        num_worlds = self.config.num_worlds
        if self.writer is None or step % (10 * num_worlds) >= num_worlds:
            return
        w = self.writer
        w.add_scalar("train/loss", loss, step)
        w.add_scalar("train/q_mean", q_mean, step)
        w.add_scalar("train/epsilon", self.config.epsilon(step), step)
        for name, value in episode_rates(recent).items():
            w.add_scalar(f"train/{name}", value, step)

    def validation(
        self,
        entry: Mapping[str, Mapping[str, float]],
        step: int,
        timing: Mapping[str, float],
        updates: int,
    ) -> None:
        """A validation's metrics (``validation``, ``validation_noise``) and the throughput so
        far: environment steps per second of the run's timed work (acting, updates,
        validation), updates per second of updating."""
        if self.writer is None:
            return
        for which in ("validation", "validation_noise"):
            for name, value in entry.get(which, {}).items():
                self.writer.add_scalar(f"{which}/{name}", value, step)
        timed = timing["acting_s"] + timing["updates_s"] + timing["validation_s"]
        self.writer.add_scalar("perf/env_steps_per_s", step / timed if timed else 0.0, step)
        self.writer.add_scalar(
            "perf/updates_per_s",
            updates / timing["updates_s"] if timing["updates_s"] else 0.0,
            step,
        )

    def close(self, final: Mapping[str, float], best: Mapping[str, float] | None) -> None:
        """TensorBoard's HPARAMS tab (the settings beside the best and the final validation);
        the log closed."""
        if self.writer is None:
            return
        hparams = {
            k: v if isinstance(v, int | float | str | bool) else json.dumps(v)
            for k, v in self.config.to_dict().items()
        }
        metrics = {f"hparam/final_{k}": float(v) for k, v in final.items()}
        metrics.update({f"hparam/best_{k}": float(v) for k, v in (best or {}).items()})
        self.writer.add_hparams(hparams, metrics, run_name=".")
        self.writer.close()


def print_run_progress(run: Run, elapsed: float, done: int) -> None:
    """The progress line of a run trained alone: its steps, updates, ε, last loss and recent
    training collision rate, and the ETA at the rate of ``done`` steps in ``elapsed`` seconds."""
    cfg, steps = run.config, run.counters["env_steps"]
    collisions = episode_rates(run.actor.recent).get("collision", math.nan)
    details = (
        f"{run.counters['updates']} updates, ε {cfg.epsilon(steps):.3f}, loss "
        f"{run.last_loss:.3f}, train collision {collisions:5.1f}%"
    )
    print_progress(f"{cfg.model} seed {cfg.seed}", steps, cfg, elapsed, done, details)


def print_progress(
    who: str, steps: int, config: TrainConfig, elapsed: float, done: int, details: str
) -> None:
    """The progress line on stderr (rewritten in place): ``who``, the steps of
    ``config.total_steps``, ``details``, the ETA at the rate of ``done`` steps in ``elapsed``
    seconds."""
    rate = done / elapsed if elapsed > 0 else 0.0
    eta = (config.total_steps - steps) / rate if rate > 0 else math.inf
    print(
        f"\r{who}: {steps}/{config.total_steps} steps "
        f"({100 * steps / config.total_steps:4.1f}%), {details}, ETA {eta / 60:5.1f} min   ",
        end="",
        file=sys.stderr,
        flush=True,
    )
