"""Atomic file output: every file the project writes appears whole or not at all."""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from midas.errors import MidasError


@contextmanager
def atomic_writer(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """Open a temporary file beside ``path`` for binary writing; rename it onto ``path`` on success.

    The temporary file is created exclusively with the process's usual permissions (umask), and
    removed if the block raises, so an existing file at ``path`` is never left half-written.

    Raises:
        MidasError: if the directory of ``path`` does not exist, or the file cannot be written
            (a read-only place, a full disk: the message names the path and the reason).
    """
    target = Path(path)
    directory = target.parent
    if not directory.is_dir():
        raise MidasError(
            f"cannot write {str(target)!r}: directory {str(directory)!r} does not exist"
        )
    tmp = directory / f".{target.name}.{secrets.token_hex(6)}.tmp"
    try:
        with open(tmp, "xb") as fh:
            yield fh
        os.replace(tmp, target)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise MidasError(f"cannot write {str(target)!r}: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def check_writable_directory(directory: str | os.PathLike[str]) -> None:
    """Fail unless a file can be created in ``directory``, by creating and removing one: unlike
    :func:`os.access`, this also finds a read-only file system, an immutable directory and the
    places where even root cannot write (``/proc``, ``/sys``).

    Raises:
        MidasError: naming the directory and the reason.
    """
    probe = Path(directory) / f".midas-probe.{secrets.token_hex(6)}.tmp"
    try:
        with open(probe, "xb"):
            pass
    except OSError as exc:
        raise MidasError(
            f"directory {str(directory)!r} is not writable ({exc.strerror or exc})"
        ) from None
    probe.unlink(missing_ok=True)


def write_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_writer`)."""
    with atomic_writer(path) as fh:
        fh.write(data)
