"""The lock file of the project's own set-up: ``requirements/lock.txt``.

One universal lock (markers per Python version) of the package with every extra, for each Python
that ``pyproject.toml``'s classifiers name, with the CPU build of torch that
``requirements/torch-cpu.txt`` pins; ``make run`` and ``make test`` install exactly it. It is
made by ``uv pip compile`` and carries, in a comment, a digest of everything it was resolved
from (``pyproject.toml``'s requirements and build requirements, the torch pin), so that a lock
older than its inputs is caught without a network.

    python tools/lock.py compile            # make lock: re-resolve, keeping today's pins
    python tools/lock.py compile --upgrade  # make upgrade: the newest versions allowed
    python tools/lock.py check              # exit 1, saying why, when the lock is stale
    python tools/lock.py lowest --output F  # make test-lowest: the lower bounds, this Python
    python tools/lock.py diff LOCK FREEZE   # make test-latest: what differs from the lock

The digest check needs only the standard library (it runs before any venv exists); where
``packaging`` is importable, ``check`` also evaluates every requirement against its pin on every
supported Python.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
LOCK = Path("requirements/lock.txt")
TORCH_PIN = Path("requirements/torch-cpu.txt")
DIGEST_PREFIX = "# inputs-sha256: "
#: The platform the lock is checked on (the project's machines and CI).
PLATFORM = {
    "sys_platform": "linux",
    "platform_system": "Linux",
    "platform_machine": "x86_64",
    "platform_python_implementation": "CPython",
    "implementation_name": "cpython",
    "os_name": "posix",
}
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)\s*(?:;\s*(.+?))?\s*$")


class LockError(Exception):
    """The lock or its inputs cannot be read or resolved."""


@dataclass(frozen=True)
class Pin:
    """One line of the lock: ``name==version`` for the environments its marker admits."""

    name: str
    version: str
    marker: str | None


def canonical_name(name: str) -> str:
    """The package name as PEP 503 compares it."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _pyproject(root: Path) -> dict[str, Any]:
    try:
        with open(root / "pyproject.toml", "rb") as f:
            return tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise LockError(f"pyproject.toml: {e}") from e


def _torch_pin_lines(root: Path) -> list[str]:
    try:
        text = (root / TORCH_PIN).read_text()
    except OSError as e:
        raise LockError(f"{TORCH_PIN}: {e}") from e
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    if len(lines) != 1 or not lines[0].startswith("torch=="):
        raise LockError(f"{TORCH_PIN}: expected one line 'torch==VERSION', found {lines}")
    return lines


@dataclass(frozen=True)
class LockInputs:
    """Everything the lock is resolved from."""

    requires_python: str
    pythons: list[str]
    dependencies: list[str]
    optional_dependencies: dict[str, list[str]]
    build_system: list[str]
    torch: list[str]

    def requirements(self) -> list[tuple[str, str]]:
        """(extra or "", requirement) for every requirement the lock must meet."""
        found = [("", r) for r in self.dependencies]
        found += [(x, r) for x, reqs in self.optional_dependencies.items() for r in reqs]
        return found + [("", r) for r in self.build_system + self.torch]


def inputs(root: Path) -> LockInputs:
    """What the lock at ``root`` is resolved from."""
    data = _pyproject(root)
    project = data.get("project", {})
    build = data.get("build-system", {})
    if not isinstance(project, dict) or not isinstance(build, dict):
        raise LockError("pyproject.toml: [project] and [build-system] must be tables")
    return LockInputs(
        requires_python=str(project.get("requires-python", "")),
        pythons=supported_pythons(project),
        dependencies=list(project.get("dependencies", [])),
        optional_dependencies={
            k: list(v) for k, v in project.get("optional-dependencies", {}).items()
        },
        build_system=list(build.get("requires", [])),
        torch=_torch_pin_lines(root),
    )


def inputs_digest(root: Path) -> str:
    """sha256 of :func:`inputs` (whitespace and key order of pyproject.toml do not count)."""
    blob = json.dumps(asdict(inputs(root)), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def supported_pythons(project: dict[str, Any]) -> list[str]:
    """The Python versions of the ``Programming Language :: Python :: 3.X`` classifiers."""
    found = [
        c.rsplit("::", 1)[1].strip()
        for c in project.get("classifiers", [])
        if re.fullmatch(r"Programming Language :: Python :: 3\.\d+", c)
    ]
    if not found:
        raise LockError(
            "pyproject.toml names no 'Programming Language :: Python :: 3.X' classifier"
        )
    return sorted(found, key=lambda v: tuple(map(int, v.split("."))))


def read_pins(text: str) -> list[Pin]:
    """The ``name==version ; marker`` lines of a lock (comments and options skipped)."""
    pins = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith(("#", "-")):
            continue
        m = _PIN.match(line)
        if m is None:
            raise LockError(f"{LOCK}: not a pinned requirement: {line!r}")
        pins.append(Pin(canonical_name(m[1]), m[2], m[3]))
    return pins


def read_digest(text: str) -> str | None:
    """The inputs digest written into a lock, or None."""
    for line in text.splitlines():
        if line.startswith(DIGEST_PREFIX):
            return line[len(DIGEST_PREFIX) :].split()[0]
    return None


def check(root: Path = ROOT) -> list[str]:
    """What is wrong with the lock at ``root`` (empty: it matches its inputs)."""
    path = root / LOCK
    try:
        text = path.read_text()
    except OSError as e:
        return [f"{LOCK}: {e.strerror}: run `make lock`"]
    try:
        digest = inputs_digest(root)
        pins = read_pins(text)
    except LockError as e:
        return [str(e)]
    problems = []
    written = read_digest(text)
    if written is None:
        problems.append(f"{LOCK} carries no '{DIGEST_PREFIX.strip()}' line: run `make lock`")
    elif written != digest:
        problems.append(
            f"{LOCK} is stale: pyproject.toml's requirements or {TORCH_PIN} changed since it was "
            "made: run `make lock` and commit the result"
        )
    try:
        import packaging  # noqa: F401
    except ImportError:
        return problems
    return problems + check_pins(root, pins)


def check_pins(root: Path, pins: Sequence[Pin]) -> list[str]:
    """Every requirement of pyproject.toml (all extras, build requirements, the torch pin) met
    by exactly one pin on every supported Python; needs ``packaging``."""
    from packaging.markers import Marker
    from packaging.requirements import Requirement

    data = inputs(root)
    problems = []
    for python in data.pythons:
        env = dict(PLATFORM, python_version=python, python_full_version=f"{python}.0")
        chosen: dict[str, list[Pin]] = {}
        for pin in pins:
            if pin.marker is None or Marker(pin.marker).evaluate(env):
                chosen.setdefault(pin.name, []).append(pin)
        for name, found in chosen.items():
            if len(found) > 1:
                problems.append(f"Python {python}: {name} pinned {len(found)} times")
        for extra, line in data.requirements():
            req = Requirement(line)
            if req.marker is not None and not req.marker.evaluate(dict(env, extra=extra)):
                continue
            found = chosen.get(canonical_name(req.name), [])
            if not found:
                where = f"extra '{extra}'" if extra else "pyproject.toml"
                problems.append(f"Python {python}: {req} ({where}) has no pin in {LOCK}")
            elif not req.specifier.contains(found[0].version, prereleases=True):
                problems.append(
                    f"Python {python}: {req} is not met by the pin {req.name}=={found[0].version}"
                )
    return problems


def _python() -> str:
    return f"{sys.version_info.major}.{sys.version_info.minor}"


def pins_here(text: str) -> list[Pin]:
    """The lock's pins that apply to this interpreter, without their markers; needs
    ``packaging``."""
    from packaging.markers import Marker

    return [
        Pin(p.name, p.version, None)
        for p in read_pins(text)
        if p.marker is None or Marker(p.marker).evaluate()
    ]


def _find_links() -> list[str]:
    """pip's find-links (where this machine keeps the CPU build of torch): uv does not read
    pip's configuration."""
    links = os.environ.get("PIP_FIND_LINKS", "").split()
    try:
        out = subprocess.run(
            [sys.executable, "-m", "pip", "config", "get", "global.find-links"],
            capture_output=True,
            text=True,
            check=False,
        ).stdout
        links += out.split()
    except OSError:
        pass
    return list(dict.fromkeys(links))


def _uv_compile(
    root: Path, uv: str, out: Path, options: Sequence[str], torch_index: str | None
) -> str:
    """Run ``uv pip compile`` of pyproject.toml (every extra, the build requirements, the torch
    pin) into ``out`` and return what it wrote."""
    data = inputs(root)
    with tempfile.TemporaryDirectory(prefix="midas-lock-") as tmp:
        build_in = Path(tmp) / "build-system.in"
        build_in.write_text("".join(f"{r}\n" for r in data.build_system))
        cmd = [
            uv, "pip", "compile", "pyproject.toml", str(build_in), "--all-extras",
            "--constraint", str(TORCH_PIN), "--output-file", str(out), "--quiet", *options,
        ]  # fmt: skip
        for link in _find_links():
            cmd += ["--find-links", link]
        if torch_index:
            cmd += ["--extra-index-url", torch_index]
        result = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=False)
        if result.returncode != 0:
            raise LockError(f"uv pip compile failed:\n{result.stderr.strip()}")
        return out.read_text().replace(str(build_in), "build-system requires")


def compile_lock(
    root: Path, uv: str, *, upgrade: bool = False, torch_index: str | None = None
) -> dict[str, tuple[str | None, str | None]]:
    """Re-resolve the lock with ``uv pip compile`` (keeping the present pins unless
    ``upgrade``); write it atomically with its inputs digest; return what changed."""
    digest = inputs_digest(root)
    lock = root / LOCK
    before = read_pins(lock.read_text()) if lock.exists() else []
    with tempfile.TemporaryDirectory(prefix="midas-lock-") as tmp:
        out = Path(tmp) / "lock.txt"
        if lock.exists() and not upgrade:
            shutil.copyfile(lock, out)  # uv keeps the pins of its output file where they fit
        options = ["--universal", "--python-version", inputs(root).pythons[0]]
        options += ["--custom-compile-command", "make lock"]
        text = _uv_compile(root, uv, out, options + (["--upgrade"] if upgrade else []), torch_index)
    lines = [ln for ln in text.splitlines(keepends=True) if not ln.startswith(DIGEST_PREFIX)]
    header = next((i for i, ln in enumerate(lines) if not ln.startswith("#")), len(lines))
    stamp = f"{DIGEST_PREFIX}{digest} (of pyproject.toml's requirements and {TORCH_PIN})\n"
    lines.insert(header, stamp)
    tmp_lock = lock.with_name(lock.name + ".tmp")
    tmp_lock.write_text("".join(lines))
    os.replace(tmp_lock, lock)
    return changes(before, read_pins("".join(lines)))


def compile_lowest(root: Path, uv: str, out: Path, torch_index: str | None = None) -> None:
    """The lowest versions that pyproject.toml's lower bounds allow for the direct
    requirements (their own dependencies as new as allowed), for this Python, into ``out``:
    what ``make test-lowest`` tests the lower bounds with."""
    options = ["--resolution", "lowest-direct", "--python-version", _python()]
    _uv_compile(root, uv, out, [*options, "--no-header"], torch_index)


def changes(
    before: Sequence[Pin], after: Sequence[Pin]
) -> dict[str, tuple[str | None, str | None]]:
    """name (with its marker) → (old version, new version) for every pin that moved."""

    def key(p: Pin) -> str:
        return p.name if p.marker is None else f"{p.name} ; {p.marker}"

    old = {key(p): p.version for p in before}
    new = {key(p): p.version for p in after}
    return {
        k: (old.get(k), new.get(k))
        for k in sorted(old.keys() | new.keys())
        if old.get(k) != new.get(k)
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tools/lock.py", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("compile", help="re-resolve requirements/lock.txt with uv")
    c.add_argument("--uv", default="uv", help="the uv executable (default: uv on PATH)")
    c.add_argument("--upgrade", action="store_true", help="take the newest versions allowed")
    c.add_argument(
        "--torch-index",
        default=os.environ.get("TORCH_INDEX") or None,
        help="an extra index holding the CPU build of torch (default: $TORCH_INDEX)",
    )
    low = sub.add_parser("lowest", help="resolve the lowest versions allowed, for this Python")
    low.add_argument("--uv", default="uv", help="the uv executable (default: uv on PATH)")
    low.add_argument("--output", type=Path, required=True)
    sub.add_parser("check", help="exit 1 when the lock does not match its inputs")
    d = sub.add_parser("diff", help="the lock's pins for this Python against a `pip freeze`")
    d.add_argument("lock", type=Path)
    d.add_argument("freeze", type=Path)
    args = parser.parse_args(argv)
    try:
        if args.command == "check":
            problems = check(ROOT)
            for p in problems:
                print(f"lock: {p}", file=sys.stderr)
            return 1 if problems else 0
        if args.command == "lowest":
            compile_lowest(ROOT, args.uv, args.output.resolve(), os.environ.get("TORCH_INDEX"))
            print(f"{args.output}: the lowest versions allowed, for Python {_python()}")
            return 0
        if args.command == "diff":
            moved = changes(pins_here(args.lock.read_text()), read_pins(args.freeze.read_text()))
            print(f"{len(moved)} versions differ from {args.lock} on Python {_python()}:")
            for name, (old, new) in moved.items():
                print(f"  {name}: {old or '(not locked)'} -> {new or '(not installed)'}")
            return 0
        moved = compile_lock(ROOT, args.uv, upgrade=args.upgrade, torch_index=args.torch_index)
    except LockError as e:
        print(f"lock: {e}", file=sys.stderr)
        return 1
    if not moved:
        print(f"{LOCK}: no version changed")
    for name, (old, new) in moved.items():
        print(f"{name}: {old or '(new)'} -> {new or '(removed)'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
