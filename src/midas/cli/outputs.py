"""Which existing files a command may replace: those it wrote itself.

A command replaces an existing output file only when that file is what the same command wrote
there before and no one changed since (``midas eval --json r.json`` run again replaces its own
``r.json``); any other file (a user's own, one another command wrote, one edited since) is kept
unless ``--force`` says to replace it. What was written is known from a ledger in the user's
cache (``outputs.jsonl`` in :func:`midas.io.user_cache_dir`, or the file ``MIDAS_OUTPUTS_LEDGER``
names): one line per file written, with its resolved path, the command, and the size, time and
SHA-256 of what was written. A file whose line is lost (another machine, a cleared cache) counts
as not written by the command: ``--force`` replaces it once.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from midas.errors import MidasError
from midas.io import user_cache_dir, write_atomic

#: The environment variable naming the ledger file instead of the user's cache.
LEDGER_VARIABLE = "MIDAS_OUTPUTS_LEDGER"
#: A ledger past this size is compacted (one line per path that still exists) when written.
LEDGER_COMPACT_BYTES = 4 << 20


def ledger_path() -> Path:
    """Where the ledger of written outputs is."""
    named = os.environ.get(LEDGER_VARIABLE)
    return Path(named) if named else user_cache_dir() / "outputs.jsonl"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _entries() -> dict[str, dict[str, object]]:
    """The ledger's last line for each path (lines that do not read are skipped: a ledger is a
    record of the package's own writes, never a reason to fail)."""
    try:
        lines = ledger_path().read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return {}
    last: dict[str, dict[str, object]] = {}
    for line in lines:
        try:
            entry = json.loads(line)
        except ValueError:
            continue
        if isinstance(entry, dict) and isinstance(entry.get("path"), str):
            last[entry["path"]] = entry
    return last


def written_by(path: Path, command: str) -> bool:
    """Whether the file ``path`` is, unchanged, what ``command`` last wrote there."""
    entry = _entries().get(str(path.resolve()))
    if entry is None or entry.get("command") != command:
        return False
    info = path.stat()
    if entry.get("size") != info.st_size or entry.get("mtime_ns") != info.st_mtime_ns:
        return False
    return entry.get("sha256") == _sha256(path)


def _append(lines: list[str]) -> None:
    """Add ``lines`` to the ledger (compacting a large one); a ledger that cannot be written is
    left as it is: the files were written, only their replacement will need ``--force``."""
    target = ledger_path()
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.is_file() and target.stat().st_size > LEDGER_COMPACT_BYTES:
            kept = [json.dumps(e) for p, e in _entries().items() if Path(p).is_file()]
            write_atomic(target, ("\n".join(kept + lines) + "\n").encode())
            return
        with open(target, "a", encoding="utf-8") as fh:
            fh.write("".join(line + "\n" for line in lines))
    except (OSError, MidasError):
        pass


@dataclass
class CommandOutputs:
    """The output files one command invocation claims before any work, and records once
    written.

    Attributes:
        command: The command, as the ledger names it (``eval``, ``map show``).
        force: ``--force``: existing files are replaced whoever wrote them.
    """

    command: str
    force: bool = False
    _before: dict[Path, tuple[int, int] | None] = field(default_factory=dict)

    def claim(self, path: str | os.PathLike[str]) -> None:
        """Fail before any work when ``path`` is an existing file this command may not replace.

        Raises:
            MidasError: naming the file, and ``--force``.
        """
        target = Path(path).resolve()
        if target.is_file() and not self.force and not written_by(target, self.command):
            raise MidasError(
                f"{path}: exists, and is not a file `midas {self.command}` wrote (or it changed "
                "since); pass --force to replace it, or choose another path"
            )
        self._before[target] = _stamp(target)

    def record(self) -> None:
        """Add to the ledger every claimed file that this invocation wrote (it is new or changed
        since its claim)."""
        lines = []
        for path, before in self._before.items():
            now = _stamp(path)
            if now is None or now == before:
                continue
            entry = {
                "path": str(path),
                "command": self.command,
                "size": now[0],
                "mtime_ns": now[1],
                "sha256": _sha256(path),
            }
            lines.append(json.dumps(entry))
        if lines:
            _append(lines)
        self._before.clear()


def _stamp(path: Path) -> tuple[int, int] | None:
    """The size and modification time of the file ``path``; None when it is not a file."""
    try:
        info = path.stat()
    except OSError:
        return None
    return (info.st_size, info.st_mtime_ns) if path.is_file() else None
