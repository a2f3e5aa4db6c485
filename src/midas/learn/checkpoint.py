"""Checkpoints: versioned, complete, checksummed, written atomically, validated on load.

A version-3 file holds ``{"format", "version", "sha256", "payload"}``: ``payload`` is the bytes
of the checkpoint's dict as :func:`torch.save` wrote them and ``sha256`` their digest, checked
before they are read, so that a bit flipped anywhere in the tensors is found (torch itself
verifies no zip checksum). Versions 1 and 2 (the dict itself, no checksum) are still read.
"""

from __future__ import annotations

import hashlib
import io
import os
import pickle
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from midas.errors import CheckpointError, MidasError
from midas.io import atomic_writer

CHECKPOINT_FORMAT = "midas-checkpoint"
#: The version written. 3: the checkpoint's bytes with their SHA-256 (module docstring);
#: 2: MIDAS's Q-value heads stored stacked (``heads.stacked.…``).
CHECKPOINT_VERSION = 3
#: The versions read. 1: MIDAS's heads one entry per head (``heads.0.…``), which their
#: load-state-dict hook stacks; its networks load, its optimizer state (laid out per head) does not
#: fit, so a version-1 run cannot be resumed (the trainer says so).
READABLE_VERSIONS: tuple[int, ...] = (1, 2, 3)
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
    if not p.is_file():
        raise CheckpointError(f"{p}: no such checkpoint file")
    data = _read(p, p)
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
        data = _read(io.BytesIO(raw), p)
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


def _read(source: Path | io.BytesIO, path: Path) -> Any:
    """:func:`torch.load` of tensors and plain data only (no code is unpickled)."""
    try:
        return torch.load(source, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError) as exc:
        # torch's own advice (load with weights_only=False, i.e. run the file's code) is not
        # passed on: a checkpoint that needs it is not one of ours.
        if "Weights only load failed" in str(exc):
            raise CheckpointError(
                f"{path}: not a MIDAS checkpoint: it holds objects other than tensors and plain "
                "data, which are not loaded (loading them would run code from the file)"
            ) from None
        reason = str(exc).split("\n")[0][:200]
        raise CheckpointError(
            f"{path}: not a readable checkpoint (corrupt or truncated: {reason})"
        ) from None


def check_finite(state: Mapping[str, Any], what: str, path: str | os.PathLike[str]) -> None:
    """Raise :class:`CheckpointError` if a floating-point tensor of the state dict ``state`` is
    not a tensor or holds NaN or ±inf (``what`` names the state dict in the message)."""
    for name, value in state.items():
        if not isinstance(value, torch.Tensor):
            raise CheckpointError(f"{path}: {what} entry {name!r} is not a tensor")
        if value.is_floating_point() and not bool(torch.isfinite(value).all()):
            bad = int((~torch.isfinite(value)).sum())
            raise CheckpointError(
                f"{path}: {what} entry {name!r} holds {bad} non-finite value(s) (NaN or inf): "
                "not a usable policy"
            )
