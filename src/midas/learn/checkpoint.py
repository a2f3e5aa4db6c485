"""Checkpoints: versioned, complete, written atomically, validated on load."""

from __future__ import annotations

import io
import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from midas.errors import CheckpointError, MidasError
from midas.io import atomic_writer

CHECKPOINT_FORMAT = "midas-checkpoint"
#: The version written. 2: MIDAS's Q-value heads stored stacked (``heads.stacked.…``).
CHECKPOINT_VERSION = 2
#: The versions read. 1: MIDAS's heads one entry per head (``heads.0.…``), which their
#: load-state-dict hook stacks; its networks load, its optimizer state (laid out per head) does not
#: fit, so a version-1 run cannot be resumed (the trainer says so).
READABLE_VERSIONS: tuple[int, ...] = (1, 2)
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
    """Write a checkpoint atomically (``format`` and ``version`` are added)."""
    data = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, **payload}
    buffer = io.BytesIO()
    torch.save(data, buffer)
    try:
        with atomic_writer(path) as fh:
            fh.write(buffer.getvalue())
    except MidasError as exc:
        raise CheckpointError(str(exc)) from None


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load and check a checkpoint (tensors only: no code is unpickled).

    Every tensor comes back on the CPU, wherever it was saved from: the random states and the
    worlds' and replay buffer's arrays must be CPU tensors, and ``load_state_dict`` copies
    parameters and optimizer state onto the device of the module or optimizer they load into.
    """
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{p}: no such checkpoint file")
    try:
        data = torch.load(p, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError) as exc:
        raise CheckpointError(
            f"{p}: not a readable checkpoint (corrupt or truncated: {exc})"
        ) from None
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{p}: not a MIDAS checkpoint (field 'format')")
    if data.get("version") not in READABLE_VERSIONS:
        raise CheckpointError(
            f"{p}: checkpoint version {data.get('version')!r}; this release reads versions "
            f"{', '.join(map(str, READABLE_VERSIONS))}"
        )
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise CheckpointError(f"{p}: checkpoint lacks field(s) {', '.join(missing)}")
    return data
