"""Input files: regular files of bounded size only (``midas.io.read_input``), at every reader."""

from __future__ import annotations

import gzip
import os
import threading
from pathlib import Path

import pytest

from midas import io as midas_io
from midas.cli import main
from midas.errors import CheckpointError, DatasetError, MidasError
from midas.io import MAX_INPUT_BYTES, check_input_file, read_input
from midas.learn.cards import read_card
from midas.learn.checkpoint import load_checkpoint
from midas.roads import builtin_map
from midas.roads.mapfile import check_map_file
from midas.scenarios import datasets
from midas.scenarios.datasets import load_dataset
from midas.scenarios.suite import load_suite_dataset


def _fifo(tmp_path: Path) -> Path:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    return fifo


def test_only_regular_files_of_bounded_size_are_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    good = tmp_path / "good.json"
    good.write_bytes(b"{}")
    assert read_input(good, "map") == b"{}"
    link = tmp_path / "link"
    link.symlink_to(good)
    assert read_input(link, "map") == b"{}"
    fifo = _fifo(tmp_path)
    cases = {
        Path("/dev/zero"): "not a regular file",
        fifo: "not a regular file",  # opening it would wait for a writer for ever
        tmp_path: "it is a directory",
        tmp_path / "missing": "cannot read the data set file: no such file",
    }
    for path, message in cases.items():
        with pytest.raises(DatasetError, match=message):
            read_input(path, "data set", DatasetError)
    monkeypatch.setitem(MAX_INPUT_BYTES, "map", 1)
    with pytest.raises(MidasError, match="2 bytes; a map file is at most 1 bytes"):
        check_input_file(good, "map")


def test_every_reader_refuses_devices_and_fifos_at_once(tmp_path: Path) -> None:
    """A reader given /dev/zero, /dev/urandom or a FIFO fails at once with one clear error
    (before: a MemoryError traceback, or a hang)."""
    network = builtin_map()
    fifo = _fifo(tmp_path)
    done = threading.Event()

    def readers() -> None:
        for bad in (Path("/dev/zero"), Path("/dev/urandom"), fifo):
            with pytest.raises(DatasetError, match="not a regular file"):
                load_dataset(bad, network)
            with pytest.raises(CheckpointError, match="not a regular file"):
                load_checkpoint(bad)
            with pytest.raises(CheckpointError, match="not a regular file"):
                read_card(bad)
            check = check_map_file(bad)
            assert check.network is None and "not a regular file" in check.problems[0]
        done.set()

    worker = threading.Thread(target=readers, daemon=True)
    worker.start()
    worker.join(timeout=30)
    assert done.is_set(), "a reader hung"


def test_a_suite_file_linked_to_a_device_is_refused(tmp_path: Path) -> None:
    suite = tmp_path / "suite"
    network = builtin_map()
    suite.mkdir()
    (suite / "manifest.json").write_text(
        '{"format": "midas-suite", "version": 1, "seed": 0, "map": "neighborhood", '
        '"datasets": {"test": {"file": "test.json.gz"}}}'
    )
    (suite / "test.json.gz").symlink_to("/dev/zero")
    with pytest.raises(DatasetError, match="not a regular file"):
        load_suite_dataset("test", network, suite)


def test_a_gzip_bomb_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bomb = tmp_path / "bomb.json.gz"
    bomb.write_bytes(gzip.compress(b" " * 100_000))
    monkeypatch.setattr(datasets, "MAX_DECOMPRESSED_BYTES", 50_000)
    with pytest.raises(DatasetError, match="decompresses to more than 50,000 bytes"):
        load_dataset(bomb, builtin_map())


def test_the_command_line_says_so_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", "--planner", "oracle", "--dataset", "/dev/zero"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "/dev/zero: not a regular file" in err[0]


def test_the_caps_are_above_what_the_project_writes() -> None:
    assert MAX_INPUT_BYTES["checkpoint"] > 1 << 30
    assert MAX_INPUT_BYTES["data set"] <= midas_io.MAX_DECOMPRESSED_BYTES


def test_numba_caches_kernels_in_the_user_cache_directory(tmp_path: Path) -> None:
    """Not in the package's own tree: a fresh process with only XDG_CACHE_HOME set caches a
    kernel under it; an explicit NUMBA_CACHE_DIR is kept."""
    import subprocess
    import sys

    (tmp_path / "kernel.py").write_text(
        "from numba import njit\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"
    )
    script = (
        "import os, sys; sys.path.insert(0, sys.argv[1]); import midas, kernel; kernel.twice(3); "
        "print(os.environ['NUMBA_CACHE_DIR'])"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    out = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path)], env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    from midas.io import kernel_sources_key

    key = kernel_sources_key()
    assert len(key) == 16 and key == kernel_sources_key()  # one key per set of sources
    assert out.stdout.strip() == str(tmp_path / "cache" / "midas" / "numba" / key)
    assert list((tmp_path / "cache" / "midas" / "numba" / key).rglob("*.nbi"))
    assert not (tmp_path / "__pycache__").exists() or not list(
        (tmp_path / "__pycache__").glob("*.nbi")
    )
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    out = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path)], env=env, capture_output=True, text=True
    )
    assert out.stdout.strip() == str(tmp_path / "mine") and list((tmp_path / "mine").rglob("*.nbi"))
