"""Job functions of the job runner's tests (importable by spawned workers and Ray workers)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np


def _log(config: dict[str, Any]) -> None:
    with open(config["log"], "a") as fh:
        fh.write(f"{config.get('x')} {os.getpid()}\n")


def square(config: dict[str, Any]) -> dict[str, Any]:
    """x², and an array of x values; each call leaves a line in the ``log`` file."""
    _log(config)
    x = int(config["x"])
    return {"value": x * x, "array": np.arange(x, dtype=np.int64)}


def flaky(config: dict[str, Any]) -> dict[str, Any]:
    """Fails on its first call (leaves a marker file), succeeds on the next."""
    _log(config)
    marker = Path(config["marker"])
    if not marker.exists():
        marker.write_text("tried")
        raise RuntimeError("first try fails")
    return {"value": "second try"}


def always_fails(config: dict[str, Any]) -> dict[str, Any]:
    """Raises every time."""
    _log(config)
    raise ValueError(f"job {config.get('x')} always fails")


def dies(config: dict[str, Any]) -> dict[str, Any]:
    """Kills its own process on the first call (as a crash or the OOM killer would)."""
    _log(config)
    marker = Path(config["marker"])
    if not marker.exists():
        marker.write_text("died")
        os._exit(9)
    return {"value": "survived"}
