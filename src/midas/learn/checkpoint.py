"""Checkpoints: versioned, complete, checksummed, written atomically, validated on load.

A file of version 3 or later holds ``{"format", "version", "sha256", "payload"}``: ``payload`` is
the bytes of the checkpoint's dict as :func:`torch.save` wrote them and ``sha256`` their digest,
checked before they are read, so that a bit flipped anywhere in the tensors is found (torch
itself verifies no zip checksum). Versions 1 and 2 (the dict itself, no checksum) are still read.
"""

from __future__ import annotations

import hashlib
import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from midas.errors import CheckpointError, MidasError
from midas.io import atomic_writer, check_input_file
from midas.scenarios.datasets import EPISODE_KINDS
from midas.sim.kernels.layout import OUTCOMES
from midas.validate import is_finite_number, is_version, short_repr

CHECKPOINT_FORMAT = "midas-checkpoint"
#: The version written. 4: the replay buffer's observations as their present rows
#: (:data:`midas.learn.replay.PRESENT_ROWS`; a version-3 buffer's whole observations still load);
#: 3: the checkpoint's bytes with their SHA-256 (module docstring); 2: MIDAS's Q-value heads
#: stored stacked (``heads.stacked.…``).
CHECKPOINT_VERSION = 4
#: The versions read. 1: MIDAS's heads one entry per head (``heads.0.…``), which their
#: load-state-dict hook stacks; its networks load, its optimizer state (laid out per head) does not
#: fit, so a version-1 run cannot be resumed (the trainer says so).
READABLE_VERSIONS: tuple[int, ...] = (1, 2, 3, 4)
#: What resuming a run restores besides the REQUIRED_KEYS (a checkpoint written with
#: ``save_replay`` also holds ``replay``).
RESUME_KEYS: tuple[str, ...] = (
    "policy",
    "nstep",
    "history",
    "optimizer",
    "pending_updates",
    "rng",
    "torch_rng",
    "world",
    "episodes",
    "recent",
    "best",
    "timing",
)
#: The trainer's counters, every one an integer ≥ 0.
COUNTERS: tuple[str, ...] = ("env_steps", "updates", "episodes")
#: What the best validation so far records (the trainer compares the next one with it).
BEST_KEYS: tuple[str, ...] = ("success", "collision", "time_to_finish", "env_steps")
#: Keys every checkpoint has.
REQUIRED_KEYS: tuple[str, ...] = (
    "format",
    "version",
    "train_config",
    "sim_config",
    "num_rows",
    "num_features",
    "network",
    "lagged",
    "counters",
)


def save_checkpoint(payload: dict[str, Any], path: str | os.PathLike[str]) -> None:
    """Write a checkpoint atomically (``format`` and ``version`` are added), with the SHA-256
    of its bytes."""
    data = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, **payload}
    inner = io.BytesIO()
    torch.save(data, inner)
    body = inner.getbuffer()
    outer = io.BytesIO()
    torch.save(
        {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "sha256": hashlib.sha256(body).hexdigest(),
            "payload": torch.frombuffer(body, dtype=torch.uint8),
        },
        outer,
    )
    try:
        with atomic_writer(path) as fh:
            fh.write(outer.getbuffer())
    except MidasError as exc:
        raise CheckpointError(str(exc)) from None
    except OSError as exc:  # a full disk, a directory made read-only: the old file stays
        raise CheckpointError(
            f"{path}: cannot write the checkpoint ({exc.strerror or exc}); the previous one, if "
            "any, is unchanged"
        ) from None


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load and check a checkpoint (tensors only: no code is unpickled).

    Every tensor comes back on the CPU, wherever it was saved from: the random states and the
    worlds' and replay buffer's arrays must be CPU tensors, and ``load_state_dict`` copies
    parameters and optimizer state onto the device of the module or optimizer they load into.
    """
    p = Path(path)
    check_input_file(p, "checkpoint", CheckpointError)
    data = load_tensors(p, p)
    if isinstance(data, dict) and data.get("format") == CHECKPOINT_FORMAT and "sha256" in data:
        body = data.get("payload")
        if not isinstance(body, torch.Tensor) or body.dtype != torch.uint8 or body.dim() != 1:
            raise CheckpointError(f"{p}: not a MIDAS checkpoint (field 'payload')")
        raw = memoryview(body.numpy().data)
        if hashlib.sha256(raw).hexdigest() != data["sha256"]:
            raise CheckpointError(
                f"{p}: checksum mismatch: the file is corrupt (its bytes changed after it was "
                "written)"
            )
        data = load_tensors(io.BytesIO(raw), p)
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{p}: not a MIDAS checkpoint (field 'format')")
    if not is_version(data.get("version"), READABLE_VERSIONS):
        raise CheckpointError(
            f"{p}: checkpoint version {short_repr(data.get('version'))}; this release reads versions "
            f"{', '.join(map(str, READABLE_VERSIONS))}"
        )
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise CheckpointError(f"{p}: checkpoint lacks field(s) {', '.join(missing)}")
    try:
        check_training_state(data)
    except ValueError as exc:
        raise CheckpointError(f"{p}: {exc}; not a sound checkpoint") from None
    return data


def _check_counters(counters: Mapping[str, int], config: Any, sim_config: Any) -> None:
    """The counters a run can have reached: every step advances each of its ``num_worlds``
    worlds, the loop stops at the first step at or past ``total_steps``, and an episode lasts a
    step at least, of each of its controlled vehicles (a doctored ``env_steps`` of 10¹² would
    resume as a finished run)."""
    worlds = config.get("num_worlds") if isinstance(config, Mapping) else None
    total = config.get("total_steps") if isinstance(config, Mapping) else None
    controlled = config.get("controlled", 1) if isinstance(config, Mapping) else 1
    if type(controlled) is not int:  # "all": every slot of a world
        slots = sim_config.get("max_agents") if isinstance(sim_config, Mapping) else None
        controlled = slots if type(slots) is int and slots > 0 else 1
    steps = counters["env_steps"]
    if type(worlds) is int and worlds > 0:
        if steps % worlds:
            raise ValueError(
                f"field 'counters.env_steps' ({steps}) must be a multiple of "
                f"train_config.num_worlds ({worlds}): each step advances every world"
            )
        if type(total) is int and steps >= total + worlds:
            raise ValueError(
                f"field 'counters.env_steps' ({steps}) lies beyond the run's total_steps "
                f"({total}): its loop stops at the first step at or past them"
            )
    if counters["episodes"] > steps * controlled:
        raise ValueError(
            f"field 'counters.episodes' ({counters['episodes']}) exceeds the {steps} environment "
            f"steps of {controlled} controlled vehicle(s): an episode lasts a step at least"
        )


def optimizer_state_problem(
    shapes: Sequence[tuple[int, ...]], saved: Any, updates: int | None = None
) -> str | None:
    """What in a saved Adam state over parameters of ``shapes`` (in their order) would crash
    the resumed run, or change it silently, which ``load_state_dict`` lets through (it checks
    the parameter groups' sizes, not the moments'): a moment whose shape is not its parameter's
    (the next step writes out of bounds), or that is not finite; a step count that is not a
    finite number ≥ 0; no moments at all after ``updates`` > 0 updates (Adam would start again
    from zero moments without a word). None when there is none."""
    if not isinstance(saved, dict) or not isinstance(saved.get("state"), dict):
        return "not an optimizer state"
    if isinstance(updates, int) and updates > 0 and not saved["state"]:
        return f"no moments, after {updates} updates (the state was emptied)"
    for index, moments in saved["state"].items():
        if not isinstance(index, int) or not 0 <= index < len(shapes):
            return f"a state of parameter {index!r}, which the network does not have"
        if not isinstance(moments, dict):
            return f"the state of parameter {index} is not an object"
        shape = tuple(shapes[index])
        for name in ("exp_avg", "exp_avg_sq"):
            value = moments.get(name)
            if value is None:
                continue
            if not isinstance(value, torch.Tensor) or tuple(value.shape) != shape:
                return f"parameter {index}'s {name} is not a tensor of its shape {shape}"
            if not bool(torch.isfinite(value).all()):
                return f"parameter {index}'s {name} holds NaN or inf"
        step = moments.get("step")
        if step is not None:
            number = float(step) if isinstance(step, torch.Tensor) and step.numel() == 1 else step
            if not (is_finite_number(number) and number >= 0):
                return f"parameter {index}'s step is not a finite number ≥ 0"
    return None


def check_training_state(data: Mapping[str, Any]) -> None:
    """Check the plain parts of a training checkpoint that resuming restores (those present):
    counters, episodes under way, logs and random states. The worlds, the replay buffer and
    the n-step windows are checked where they are restored, the networks by
    :func:`check_finite`.

    Raises:
        ValueError: naming the field that is malformed.
    """
    for name in ("train_config", "sim_config"):
        if not isinstance(data[name], Mapping) or not _is_plain(data[name]):
            raise ValueError(f"field {name!r} must be an object of plain values")
    for name in ("num_rows", "num_features"):
        if type(data[name]) is not int or data[name] < 1:
            raise ValueError(f"field {name!r} must be a positive integer")
    for name in ("network", "lagged", "policy"):
        if name in data and not (
            isinstance(data[name], Mapping)
            and all(isinstance(v, torch.Tensor) for v in data[name].values())
        ):
            raise ValueError(f"field {name!r} must map parameter names to tensors")
    for name in ("optimizer", "replay", "nstep"):
        if name in data and not isinstance(data[name], Mapping):
            raise ValueError(f"field {name!r} must be an object")
    if "optimizer" in data and "network" in data:
        # Adam runs over the online network's parameters, in their order (the networks hold
        # no buffers: their state's tensors are the parameters).
        shapes = [tuple(t.shape) for t in data["network"].values()]
        counters = data.get("counters")
        updates = counters.get("updates") if isinstance(counters, Mapping) else None
        problem = optimizer_state_problem(shapes, data["optimizer"], updates)
        if problem is not None:
            raise ValueError(f"field 'optimizer': {problem}")
    counters = data["counters"]
    if (
        not isinstance(counters, Mapping)
        or set(counters) != set(COUNTERS)
        or not all(type(v) is int and v >= 0 for v in counters.values())
    ):
        raise ValueError(f"field 'counters' must map {', '.join(COUNTERS)} to integers ≥ 0")
    _check_counters(counters, data["train_config"], data["sim_config"])
    if "pending_updates" in data and not (
        is_finite_number(data["pending_updates"]) and data["pending_updates"] >= 0
    ):
        raise ValueError("field 'pending_updates' must be a finite number ≥ 0")
    config = data["train_config"]
    worlds = config.get("num_worlds") if isinstance(config, Mapping) else None
    if "episodes" in data:
        episodes = data["episodes"]
        if (
            not isinstance(episodes, Mapping)
            or not {"length", "return", "kind"} <= set(episodes)
            or not isinstance(worlds, int)
        ):
            raise ValueError(
                "field 'episodes' must be an object of length, return and kind, with "
                "train_config.num_worlds"
            )
        for name, value in episodes.items():
            if name == "kind":
                if not isinstance(value, list) or len(value) != worlds:
                    raise ValueError(f"field 'episodes.kind' must list {worlds} episode kinds")
                if not all(k in EPISODE_KINDS for k in value):
                    raise ValueError(f"field 'episodes.kind' holds a kind not in {EPISODE_KINDS}")
            elif (
                not isinstance(value, torch.Tensor)
                or value.shape != (worlds,)
                or (value.is_floating_point() and not bool(torch.isfinite(value).all()))
            ):
                raise ValueError(f"field 'episodes.{name}' must be {worlds} finite values")
            elif name in ("length", "explore_left") and (
                value.is_floating_point() or bool((value < 0).any())
            ):
                raise ValueError(f"field 'episodes.{name}' must be {worlds} integers ≥ 0")
            elif name == "explore_action" and not bool(((value == 0) | (value == 1)).all()):
                raise ValueError(f"field 'episodes.explore_action' must be {worlds} actions 0 or 1")
    recent = data.get("recent", [])
    if not isinstance(recent, list) or not all(
        isinstance(r, list | tuple)
        and len(r) == 4
        and type(r[0]) is int
        and 0 <= r[0] < len(OUTCOMES)
        and type(r[1]) is int
        and r[1] >= 0
        and isinstance(r[2], str)
        and is_finite_number(r[3])
        for r in recent
    ):
        raise ValueError(
            "field 'recent' must list [outcome, length, kind, return] entries (an outcome code, "
            "a length ≥ 0)"
        )
    if not isinstance(data.get("history", []), list) or not all(
        isinstance(h, Mapping) for h in data.get("history", [])
    ):
        raise ValueError("field 'history' must be a list of objects")
    best = data.get("best")
    if best is not None and not (
        isinstance(best, Mapping) and all(is_finite_number(best.get(k)) for k in BEST_KEYS)
    ):
        raise ValueError(f"field 'best' must be null or hold the numbers {', '.join(BEST_KEYS)}")
    timing = data.get("timing", {})
    if not isinstance(timing, Mapping) or not all(is_finite_number(v) for v in timing.values()):
        raise ValueError("field 'timing' must map names to finite numbers")
    if "torch_rng" in data:
        expected = torch.get_rng_state()
        state = data["torch_rng"]
        if (
            not isinstance(state, torch.Tensor)
            or state.dtype != expected.dtype
            or state.shape != expected.shape
        ):
            raise ValueError("field 'torch_rng' is not a state of torch's random generator")
        try:  # torch refuses some states of the right shape (all zeros) only when set
            torch.Generator().set_state(state)
        except (RuntimeError, ValueError):
            raise ValueError(
                "field 'torch_rng' is not a valid state of torch's generator"
            ) from None
    world = data.get("world", {})
    if not isinstance(world, Mapping) or not all(
        isinstance(v, torch.Tensor) for v in world.values()
    ):
        raise ValueError("field 'world' must map the worlds' field names to tensors")
    if "seed" in world and world["seed"].dtype != torch.int64:  # a uint64 saved as int64
        raise ValueError(f"field 'world.seed' is {world['seed'].dtype}, not torch.int64")
    rngs = data.get("rng", {})
    if not isinstance(rngs, Mapping):
        raise ValueError("field 'rng' must map names to random-generator states")
    for name, state in rngs.items():
        try:
            np.random.PCG64().state = state
        except (TypeError, ValueError, KeyError, OverflowError):
            raise ValueError(f"field 'rng.{name}' is not a state of a PCG64 generator") from None


def _is_plain(value: Any, depth: int = 0) -> bool:
    """Whether ``value`` holds only what a config holds: numbers, text, booleans, None, and lists
    and objects of them (no tensors: comparing those raises)."""
    if value is None or isinstance(value, bool | int | float | str):
        return True
    if depth > 8:
        return False
    if isinstance(value, list | tuple):
        return all(_is_plain(v, depth + 1) for v in value)
    if isinstance(value, Mapping):
        return all(isinstance(k, str) and _is_plain(v, depth + 1) for k, v in value.items())
    return False


def load_tensors(source: Path | io.BytesIO, path: Path, what: str = "checkpoint") -> Any:
    """:func:`torch.load` of tensors and plain data only (no code is unpickled); ``what`` the
    file holds (a checkpoint, a policy's weights) names it in errors."""
    try:
        return torch.load(source, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds on a damaged file (KeyError on text)
        # torch's own advice (load with weights_only=False, i.e. run the file's code) is not
        # passed on: a checkpoint that needs it is not one of ours.
        if "Weights only load failed" in str(exc):
            raise CheckpointError(
                f"{path}: not a MIDAS {what}: it holds objects other than tensors and plain "
                "data, which are not loaded (loading them would run code from the file)"
            ) from None
        reason = (str(exc).split("\n")[0] or type(exc).__name__)[:200]
        raise CheckpointError(
            f"{path}: not a readable {what} (corrupt or truncated: {reason})"
        ) from None


def check_finite(state: Mapping[str, Any], what: str, path: str | os.PathLike[str]) -> None:
    """Raise :class:`CheckpointError` if an entry of the network state dict ``state`` is not a
    floating-point tensor (``load_state_dict`` would convert it quietly) or holds NaN or ±inf
    (``what`` names the state dict in the message)."""
    if not isinstance(state, Mapping):
        raise CheckpointError(f"{path}: field {what!r} is not a state dict")
    for name, value in state.items():
        if not isinstance(value, torch.Tensor):
            raise CheckpointError(f"{path}: {what} entry {name!r} is not a tensor")
        if not value.is_floating_point():
            raise CheckpointError(
                f"{path}: {what} entry {name!r} has dtype {value.dtype}; a network's entries are "
                "floating-point"
            )
        if not bool(torch.isfinite(value).all()):
            bad = int((~torch.isfinite(value)).sum())
            raise CheckpointError(
                f"{path}: {what} entry {name!r} holds {bad} non-finite value(s) (NaN or inf): "
                "not a usable policy"
            )
