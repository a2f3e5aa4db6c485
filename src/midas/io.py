"""Files: every file the project writes appears whole or not at all (atomic output), and every
file it reads is a regular file of bounded size (:func:`read_input`)."""

from __future__ import annotations

import os
import secrets
import stat
import sys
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


#: Size caps of the files the project reads, bytes: far above any file it writes (a data set is
#: under 1 MB gzipped, a map under 100 kB, a checkpoint with its replay buffer some 150 MB), far
#: below what would exhaust a machine's memory before a clear error.
MAX_INPUT_BYTES: dict[str, int] = {
    "data set": 256 << 20,
    "map": 16 << 20,
    "policy card": 16 << 20,
    "run record": 64 << 20,
    "suite manifest": 16 << 20,
    "results file": 64 << 20,
    "checkpoint": 8 << 30,
}
#: A gzipped data set decompresses to at most this many bytes.
MAX_DECOMPRESSED_BYTES = 1 << 30


def check_input_file(
    path: str | os.PathLike[str], kind: str, error: type[MidasError] = MidasError
) -> int:
    """The size of the input file ``path``, one of the kinds of :data:`MAX_INPUT_BYTES`, if it
    is a regular file (a device such as /dev/zero, a FIFO or a directory is refused, also behind
    a link) of at most the kind's size cap.

    Raises:
        error: naming the file, the kind and what is wrong.
    """
    p = Path(path)
    cap = MAX_INPUT_BYTES[kind]
    try:
        # Checked before opening: opening a FIFO for reading waits for a writer.
        info = os.stat(p)
    except FileNotFoundError:
        raise error(f"{p}: cannot read the {kind} file: no such file") from None
    except OSError as exc:
        raise error(f"{p}: cannot read the {kind} file ({exc.strerror or exc})") from None
    if stat.S_ISDIR(info.st_mode):
        raise error(f"{p}: cannot read the {kind} file: it is a directory")
    if not stat.S_ISREG(info.st_mode):
        raise error(f"{p}: not a regular file (a {kind} is read from a file)")
    if info.st_size > cap:
        raise error(f"{p}: {info.st_size:,} bytes; a {kind} file is at most {cap:,} bytes")
    return info.st_size


def read_input(
    path: str | os.PathLike[str], kind: str, error: type[MidasError] = MidasError
) -> bytes:
    """The bytes of the input file ``path`` once :func:`check_input_file` has passed it.

    Raises:
        error: naming the file, the kind and what is wrong.
    """
    p = Path(path)
    check_input_file(p, kind, error)
    cap = MAX_INPUT_BYTES[kind]
    try:
        with open(p, "rb") as fh:
            data = fh.read(cap + 1)
    except OSError as exc:
        raise error(f"{p}: cannot read the {kind} file ({exc.strerror or exc})") from None
    if len(data) > cap:  # it grew while read
        raise error(f"{p}: more than {cap:,} bytes; a {kind} file is at most that")
    return data


def user_cache_dir() -> Path:
    """The package's directory in the user's cache: ``$XDG_CACHE_HOME/midas`` (default
    ``~/.cache/midas``) on Linux, ``~/Library/Caches/midas`` on macOS, ``%LOCALAPPDATA%\\midas``
    on Windows."""
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or str(Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = str(Path.home() / "Library" / "Caches")
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "midas"


def kernel_sources_key() -> str:
    """A digest of the sources Numba compiles (``midas/sim/kernels/*.py`` and the lane geometry
    they inline, ``midas/roads/geometry.py``). Numba's cache checks only the file of the
    function it compiled, so a kernel could load another kernel's code compiled from an older
    release; under a directory of this key, kernels of other sources are never loaded."""
    import hashlib

    root = Path(__file__).resolve().parent
    files = [*sorted((root / "sim" / "kernels").glob("*.py")), root / "roads" / "geometry.py"]
    digest = hashlib.sha256()
    for f in files:
        digest.update(f.name.encode() + b"\0" + f.read_bytes())
    return digest.hexdigest()[:16]


def use_user_numba_cache() -> None:
    """Numba's compiled kernels go to ``user_cache_dir() / "numba" / kernel_sources_key()``,
    never into the package's own tree (an installed package may be read-only, a source tree is
    the user's), and never beside kernels of other sources. An explicit ``NUMBA_CACHE_DIR`` is
    kept. Sets the variable for this process and its children (the workers of ``midas
    reproduce``) and, where Numba is imported already, its setting; Numba itself is not
    imported here."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    path = str(user_cache_dir() / "numba" / kernel_sources_key())
    os.environ["NUMBA_CACHE_DIR"] = path
    numba = sys.modules.get("numba")
    if numba is not None:
        numba.config.CACHE_DIR = path
