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
        MidasError: if the directory of ``path`` does not exist.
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
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_writer`)."""
    with atomic_writer(path) as fh:
        fh.write(data)
