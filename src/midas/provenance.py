"""Where a result came from: the versions of the packages that made it and the git commit of
the source (recorded in data-set manifests, training runs and reproduce reports)."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path

#: The packages a record names, besides Python.
PACKAGES: tuple[str, ...] = ("midas", "torch", "numpy", "numba")


def versions(packages: Sequence[str] = PACKAGES) -> dict[str, str]:
    """``{"python": …, package: version}``; a package that is not installed is ``"unknown"``."""
    out = {"python": sys.version.split()[0]}
    for package in packages:
        try:
            out[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            out[package] = "unknown"
    return out


def git_commit() -> str | None:
    """The commit of the source tree this package runs from (None outside a git checkout or
    without git)."""
    try:
        done = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
            cwd=Path(__file__).resolve().parent,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() or None


def cpu_model() -> str:
    """The CPU's model name as ``lscpu`` gives it (a figure's machine), else the platform's."""
    import platform

    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return platform.processor() or platform.machine()
