"""The lock of the project's set-up (tools/lock.py): the committed one matches pyproject.toml, and
the check fails, saying why, on a stale digest, a missing pin and a pin outside its range."""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("midas_lock_tool", ROOT / "tools" / "lock.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


lock = _load()


@pytest.fixture
def project(tmp_path: Path) -> Path:
    """A copy of the project's lock inputs and lock."""
    (tmp_path / "requirements").mkdir()
    for name in ("pyproject.toml", "requirements/lock.txt", "requirements/torch-cpu.txt"):
        shutil.copyfile(ROOT / name, tmp_path / name)
    return tmp_path


def test_committed_lock_matches_pyproject() -> None:
    assert lock.check(ROOT) == []


def test_check_command_exits_zero_on_the_committed_lock() -> None:
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "lock.py"), "check"], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr


def test_lock_covers_every_supported_python_with_the_cpu_torch() -> None:
    pythons = lock.inputs(ROOT).pythons
    assert pythons == ["3.11", "3.12", "3.13"]
    pins = lock.read_pins((ROOT / lock.LOCK).read_text())
    torch = [p for p in pins if p.name == "torch"]
    assert [(p.version, p.marker) for p in torch] == [("2.13.0+cpu", None)]
    assert not [p for p in pins if p.name.startswith("nvidia-")]


def test_a_changed_requirement_makes_the_lock_stale(project: Path) -> None:
    text = (project / "pyproject.toml").read_text()
    (project / "pyproject.toml").write_text(text.replace('"tqdm>=4.60"', '"tqdm>=4.61"'))
    (problem,) = lock.check(project)
    assert "is stale" in problem and "make lock" in problem


def test_a_changed_torch_pin_makes_the_lock_stale(project: Path) -> None:
    (project / "requirements/torch-cpu.txt").write_text("torch==2.14.1\n")
    problems = lock.check(project)
    assert any("is stale" in p for p in problems)
    assert any("torch==2.14.1 is not met by the pin torch==2.13.0+cpu" in p for p in problems)


def test_layout_of_pyproject_does_not_count(project: Path) -> None:
    text = (project / "pyproject.toml").read_text()
    (project / "pyproject.toml").write_text("# a comment\n" + text.replace(" = ", "  =  "))
    assert lock.check(project) == []


def test_a_missing_pin_is_named(project: Path) -> None:
    path = project / "requirements/lock.txt"
    path.write_text(re.sub(r"(?m)^tqdm==.*\n", "", path.read_text()))
    problems = lock.check(project)
    assert len(problems) == 3  # one per supported Python
    assert all("tqdm>=4.60 (pyproject.toml) has no pin" in p for p in problems)


def test_a_pin_outside_its_range_is_named(project: Path) -> None:
    path = project / "requirements/lock.txt"
    path.write_text(re.sub(r"(?m)^mypy==.*$", "mypy==1.10.0", path.read_text()))
    problems = lock.check(project)
    assert problems and all("mypy==2.5.0 is not met by the pin mypy==1.10.0" in p for p in problems)


def test_a_lock_without_digest_or_file_is_refused(project: Path) -> None:
    path = project / "requirements/lock.txt"
    path.write_text(re.sub(r"(?m)^# inputs-sha256: .*\n", "", path.read_text()))
    assert any("carries no" in p for p in lock.check(project))
    path.unlink()
    assert lock.check(project) == [
        "requirements/lock.txt: No such file or directory: run `make lock`"
    ]


def test_pins_with_markers_apply_per_python() -> None:
    pins = lock.read_pins(
        "# header\n"
        "numpy==2.4.6 ; python_full_version < '3.12'\n"
        "    # via midas\n"
        "numpy==2.5.5 ; python_full_version >= '3.12'\n"
        "Typing_Extensions==4.16.0\n"
    )
    assert [(p.name, p.version) for p in pins] == [
        ("numpy", "2.4.6"),
        ("numpy", "2.5.5"),
        ("typing-extensions", "4.16.0"),
    ]
    split = "numpy==2.4.6 ; python_full_version < '3.12'\nnumpy==2.5.5 ; python_full_version >= '3.12'\n"
    here = {p.name: p.version for p in lock.pins_here(split)}
    assert here["numpy"] == ("2.4.6" if sys.version_info < (3, 12) else "2.5.5")
    with pytest.raises(lock.LockError, match="not a pinned requirement"):
        lock.read_pins("numpy>=2\n")


def test_changes_name_what_moved() -> None:
    before = lock.read_pins("a==1\nb==2\nc==3 ; sys_platform == 'win32'\n")
    after = lock.read_pins("a==1\nb==2.1\nd==4\n")
    assert lock.changes(before, after) == {
        "b": ("2", "2.1"),
        "c ; sys_platform == 'win32'": ("3", None),
        "d": (None, "4"),
    }
