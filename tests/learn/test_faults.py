"""Faults during training (issue 13): a run killed by SIGKILL at any moment resumes to the same
parameters as an uninterrupted one, and a checkpoint write that fails (a full disk) leaves the
previous checkpoint whole."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from midas.errors import CheckpointError
from midas.learn.checkpoint import load_checkpoint

_SETTINGS = [
    "--set",
    "mix=[0.0, 0.0, 1.0]",
    "--set",
    "checkpoint_every=40",
]


def _train_command(out: Path, suite: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "midas.cli",
        "train",
        "--model",
        "mlp",
        "--preset",
        "smoke",
        "--seed",
        "3",
        "--steps",
        "400",
        "--threads",
        "1",
        "--quiet",
        "--out",
        str(out),
        "--datasets-dir",
        str(suite),
        *_SETTINGS,
        *extra,
    ]


def _final_params(run: Path) -> dict[str, torch.Tensor]:
    return dict(load_checkpoint(run / "final.pt")["network"])


def test_a_run_killed_with_sigkill_resumes_to_the_uninterrupted_parameters(
    tmp_path: Path, suite: Path
) -> None:
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    whole = tmp_path / "whole"
    subprocess.run(_train_command(whole, suite), check=True, env=env, timeout=600)
    killed = tmp_path / "killed"
    run = killed / "mlp-smoke-seed3"
    proc = subprocess.Popen(_train_command(killed, suite), env=env)
    deadline = time.monotonic() + 300
    while not (run / "last.pt").exists() and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(0.3)  # somewhere in the run: acting, updating or writing a checkpoint
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    if (run / "final.pt").exists():
        pytest.skip("the run finished before it could be killed")
    load_checkpoint(run / "last.pt")  # whole, whatever the moment of the kill
    subprocess.run(_train_command(killed, suite, "--resume"), check=True, env=env, timeout=600)
    assert not list(run.glob(".*.tmp"))
    ours, theirs = _final_params(run), _final_params(whole / "mlp-smoke-seed3")
    for name, value in theirs.items():
        assert torch.equal(ours[name], value), name


def test_a_failed_checkpoint_write_keeps_the_previous_checkpoint(
    tmp_path: Path, suite: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from midas.learn import Trainer
    from midas.learn.acting import TrainingSets
    from tests.learn.test_trainer import _config

    trainer = Trainer(
        _config(checkpoint_every=0, total_steps=80),  # type: ignore[arg-type]
        tmp_path / "run",
        TrainingSets.load(suite),
        progress=False,
        tensorboard=False,
    )
    trainer.train()
    last = tmp_path / "run" / "last.pt"
    before = last.read_bytes()
    real_open = open

    def full_disk(path: object, mode: str = "r", *args: object, **kwargs: object) -> object:
        if "x" in mode and str(path).endswith(".tmp"):
            handle = real_open(path, mode, *args, **kwargs)  # type: ignore[call-overload]

            class Full:
                def __enter__(self) -> Full:
                    return self

                def __exit__(self, *exc: object) -> None:
                    handle.close()

                def write(self, data: bytes) -> int:
                    handle.write(bytes(data)[: len(data) // 2])
                    raise OSError(errno.ENOSPC, "No space left on device")

            return Full()
        return real_open(path, mode, *args, **kwargs)  # type: ignore[call-overload]

    import midas.io

    monkeypatch.setattr(midas.io, "open", full_disk, raising=False)
    with pytest.raises(CheckpointError, match="No space left on device"):
        trainer.save()
    monkeypatch.undo()
    assert last.read_bytes() == before
    assert not list((tmp_path / "run").glob(".*.tmp"))
    load_checkpoint(last)
