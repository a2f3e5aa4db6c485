"""The cache of the jobs' results (:mod:`midas.reproduce.jobs`): each result under its job's
key, ``KEY.json`` (its JSON values, the job, and a SHA-256 of the result) beside ``KEY.npz``
(its arrays). An entry of another cache version, or unreadable, is ignored (its job runs
again); one whose content fails its checksum is refused (:class:`CacheEntryError`) and set aside
(:func:`reject`).
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from midas.errors import MidasError
from midas.io import write_atomic


class CachedJob(Protocol):
    """What the cache reads of a job (:class:`midas.reproduce.jobs.Job`)."""

    @property
    def name(self) -> str: ...
    @property
    def function(self) -> str: ...
    @property
    def config(self) -> Mapping[str, Any]: ...
    @property
    def inputs(self) -> Mapping[str, str]: ...
    def key(self) -> str: ...


#: Bump when the layout of cached results changes: older entries are then ignored.
#: Version 2: entries carry the checksum of their result. Version 3: run tasks record
#: experiment 3's interaction window.
CACHE_VERSION = 3


def _entry_paths(cache_dir: Path, job: CachedJob) -> tuple[Path, Path]:
    key = job.key()
    return cache_dir / f"{key}.json", cache_dir / f"{key}.npz"


def result_checksum(plain: Mapping[str, Any], arrays_bytes: bytes) -> str:
    """SHA-256 (hex) of a cached result: its JSON values (canonical text) and its ``.npz``
    bytes."""
    text = json.dumps(plain, sort_keys=True, allow_nan=True).encode()
    return hashlib.sha256(text + b"\0" + arrays_bytes).hexdigest()


class CacheEntryError(MidasError):
    """A cache entry of the right key and version whose content fails its checksum."""


def load_cached(cache_dir: Path, job: CachedJob) -> tuple[dict[str, Any], float] | None:
    """The cached result of ``job`` and its recorded wall time, or None (not there, written by
    another cache version, or unreadable: the job is then simply run again).

    Raises:
        CacheEntryError: the entry is there but its content does not match its checksum.
    """
    meta_path, arrays_path = _entry_paths(cache_dir, job)
    try:
        meta = json.loads(meta_path.read_text())
        if meta.get("cache_version") != CACHE_VERSION or meta.get("key") != job.key():
            return None
        plain = meta["result"]
        names = meta.get("arrays") or []
        arrays_bytes = arrays_path.read_bytes() if names else b""
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError):
        return None
    if not isinstance(plain, dict) or meta.get("checksum") != result_checksum(plain, arrays_bytes):
        raise CacheEntryError(f"{meta_path}: the cached result does not match its checksum")
    try:
        result = dict(plain)
        if names:
            with np.load(io.BytesIO(arrays_bytes), allow_pickle=False) as arrays:
                for name in names:
                    result[name] = arrays[name]
        return result, float(meta.get("wall_s", 0.0))
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile):
        return None


def reject(cache_dir: Path, job: CachedJob) -> None:
    """Set a rejected entry aside (``KEY.json.rejected``, ``KEY.npz.rejected``) so that the job's
    new result takes its place and the old one stays there to look at."""
    for path in _entry_paths(cache_dir, job):
        if path.exists():
            path.replace(path.with_name(path.name + ".rejected"))


def store(cache_dir: Path, job: CachedJob, result: Mapping[str, Any], wall_s: float) -> None:
    """Write ``result`` into the cache (arrays first, so that a JSON entry is never without
    them)."""
    if not isinstance(result, Mapping):
        raise MidasError(f"job {job.name!r} returned {type(result).__name__}, not a dict")
    meta_path, arrays_path = _entry_paths(cache_dir, job)
    arrays = {k: v for k, v in result.items() if isinstance(v, np.ndarray)}
    plain = {k: v for k, v in result.items() if not isinstance(v, np.ndarray)}
    arrays_bytes = b""
    if arrays:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, allow_pickle=False, **arrays)
        arrays_bytes = buffer.getvalue()
        write_atomic(arrays_path, arrays_bytes)
    # The checksum covers the values as they read back from the JSON text (tuples as lists).
    plain = json.loads(json.dumps(plain, allow_nan=True))
    meta = {
        "cache_version": CACHE_VERSION,
        "key": job.key(),
        "name": job.name,
        "function": job.function,
        "config": job.config,
        "inputs": dict(job.inputs),
        "wall_s": wall_s,
        "arrays": sorted(arrays),
        "result": plain,
        "checksum": result_checksum(plain, arrays_bytes),
    }
    write_atomic(meta_path, (json.dumps(meta, indent=1, allow_nan=True) + "\n").encode())
