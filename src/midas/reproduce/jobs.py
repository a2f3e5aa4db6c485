"""Jobs: named, cached, retried units of work, run in a local process pool or on Ray.

A :class:`Job` names a module-level function (``"package.module:function"``) and the JSON-ready
config it is called with, and the content hashes of the inputs it reads (data sets, policies),
so that its :meth:`Job.key` changes whenever anything it depends on does. :func:`run_jobs` runs
a list of jobs and caches each result under ``cache_dir`` by that key: a rerun skips finished
jobs, an interrupted run resumes where it stopped. Each cache entry carries a SHA-256 of its
result (the JSON values and the arrays' bytes); an entry whose content does not match it
(damaged, truncated or edited by hand) is set aside as ``*.rejected`` and its job run again. A
job that raises is run once more, then reported as failed while the others go on.

A job function takes the config (a dict) and returns a dict of JSON values and NumPy arrays;
the arrays are stored beside the JSON in an ``.npz`` file. Jobs run in ``workers`` processes of
their own (spawned, one torch and one numba thread each), in this process when ``workers`` is 0,
or as Ray tasks (one CPU each) when Ray is installed and chosen: on a local Ray instance sized to
the machine, or on the cluster at ``ray_address``.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import importlib
import importlib.util
import json
import math
import multiprocessing as mp
import os
import socket
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from midas.errors import ConfigError
from midas.names import JOB_BACKENDS
from midas.reproduce.cache import (
    CACHE_VERSION,
    CacheEntryError,
    load_cached,
    reject,
    store,
)

#: Backends of :func:`run_jobs`: ``auto`` is Ray where it is installed, else the local pool.
BACKENDS = JOB_BACKENDS


def ray_installed() -> bool:
    """Whether Ray can be imported (the ``ray`` extra)."""
    return importlib.util.find_spec("ray") is not None


#: Seconds to wait for a Ray cluster's address to answer before refusing it (Ray's own
#: connection retries run for minutes).
RAY_CONNECT_TIMEOUT_S = 5.0


def check_ray_address(address: str | None, timeout: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """Refuse at once a ``--ray-address`` that is malformed or where nothing answers: a TCP
    connection to its host and port within ``timeout`` seconds (``auto`` and None, which Ray
    resolves itself, are not checked).

    Raises:
        ConfigError: naming the address and what failed.
    """
    if address is None or address in ("auto", "local"):
        return
    target = address.removeprefix("ray://")
    host, sep, port_text = target.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ConfigError(
            f"--ray-address {address!r}: expected HOST:PORT (the head node's GCS address, e.g. "
            "10.0.0.5:6379), ray://HOST:PORT (Ray Client) or auto"
        )
    try:
        with socket.create_connection((host.strip("[]"), int(port_text)), timeout=timeout):
            pass
    except UnicodeError:  # a host name the IDNA codec refuses: an empty or too long label
        raise ConfigError(
            f"--ray-address {address!r}: {host!r} is not a host name (labels of 1–63 characters)"
        ) from None
    except (OSError, ValueError) as exc:
        raise ConfigError(
            f"--ray-address {address!r}: nothing answers there within {timeout:g} s "
            f"({getattr(exc, 'strerror', None) or exc}); is the head node running "
            "(`ray start --head`)?"
        ) from None


def choose_backend(backend: str, workers: int | None, ray_address: str | None) -> str:
    """The backend that runs the jobs: ``auto`` becomes ``ray`` when Ray is installed or a
    cluster address is given, unless ``workers`` asks for local processes (0: this process)."""
    if backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if ray_address is not None and workers is not None:
        raise ConfigError(
            "--workers counts local processes; with --ray-address the cluster's CPUs run the "
            "jobs: give one of the two"
        )
    if backend != "auto":
        return backend
    if ray_address is not None:
        return "ray"
    return "ray" if workers is None and ray_installed() else "local"


@dataclass(frozen=True)
class Job:
    """One unit of work.

    Attributes:
        name: Unique among the jobs of a run, e.g. ``"eval/test/midas-2/noise-0.1"``.
        function: ``"package.module:function"``: a module-level function of one argument, the
            config, returning a dict (JSON values and NumPy arrays).
        config: Its JSON-ready argument.
        inputs: Name → content hash of every file the job reads.
        cost: Its expected cost relative to the others (the progress line's ETA weighs the
            jobs by it; not part of :meth:`key`).
    """

    name: str
    function: str
    config: Mapping[str, Any]
    inputs: Mapping[str, str] = field(default_factory=dict)
    cost: float = 1.0

    def key(self) -> str:
        """SHA-256 of the function, the config and the inputs' hashes (hex)."""
        text = json.dumps(
            {
                "cache_version": CACHE_VERSION,
                "function": self.function,
                "config": self.config,
                "inputs": dict(self.inputs),
            },
            sort_keys=True,
            allow_nan=False,
        )
        return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class JobFailure:
    """A job that raised on every try: the last error's type, message and traceback."""

    name: str
    error: str
    traceback: str
    tries: int


@dataclass
class JobReport:
    """What :func:`run_jobs` did.

    Attributes:
        results: Job name → its result (finished jobs, cached or run now).
        failures: Job name → :class:`JobFailure`.
        cached: Names of the jobs whose results came from the cache.
        rejected: Names of the jobs whose cache entry failed its checksum (run again).
        wall_s: Job name → seconds its successful run took (cached jobs: as recorded).
        backend: Where the jobs ran: ``local`` (a process pool, or in this process with no
            workers) or ``ray`` (:func:`choose_backend`'s choice for ``auto``).
    """

    results: dict[str, dict[str, Any]] = field(default_factory=dict)
    failures: dict[str, JobFailure] = field(default_factory=dict)
    cached: list[str] = field(default_factory=list)
    rejected: list[str] = field(default_factory=list)
    wall_s: dict[str, float] = field(default_factory=dict)
    backend: str = "local"


# ---------------------------------------------------------------------------------- running
def resolve(function: str) -> Callable[[dict[str, Any]], dict[str, Any]]:
    """The function named ``"package.module:function"``."""
    module, _, name = function.partition(":")
    if not module or not name:
        raise ConfigError(f"job function must be 'package.module:function', got {function!r}")
    target = getattr(importlib.import_module(module), name, None)
    if not callable(target):
        raise ConfigError(f"job function {function!r} does not exist")
    return target  # type: ignore[no-any-return]


def execute(function: str, config: dict[str, Any]) -> tuple[dict[str, Any], float]:
    """Run one job here; its result and wall time."""
    start = time.perf_counter()
    result = resolve(function)(config)
    return result, time.perf_counter() - start


def _init_worker() -> None:
    """A pool worker: one thread for torch and for numba (the pool has a process per core)."""
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["NUMBA_NUM_THREADS"] = "1"


def _worker_execute(function: str, config: dict[str, Any]) -> tuple[dict[str, Any], float]:
    """A job in a Ray worker (one CPU each): one thread for torch and for numba, as in the pool."""
    if "numba" in sys.modules:
        sys.modules["numba"].set_num_threads(1)
    else:
        _init_worker()
    if "torch" not in sys.modules:
        try:
            import torch
        except ImportError:
            pass
        else:
            torch.set_num_threads(1)
    return execute(function, config)


class _Progress:
    """Jobs done / running / left with an ETA, on one line (tqdm when installed). The ETA
    weighs the jobs by their :attr:`Job.cost`: the cost done so far against the time it took."""

    def __init__(self, jobs: Sequence[Job], enabled: bool) -> None:
        self.total, self.enabled, self.start = len(jobs), enabled, time.perf_counter()
        self.cost = {job.name: max(float(job.cost), 1e-9) for job in jobs}
        self.total_cost = sum(self.cost.values())
        self.done = self.failed = 0
        self.done_cost = 0.0
        self.bar: Any = None
        if enabled:
            try:
                from tqdm import tqdm
            except ImportError:
                pass
            else:
                self.bar = tqdm(
                    total=self.total_cost,
                    file=sys.stderr,
                    dynamic_ncols=True,
                    bar_format="{percentage:3.0f}%|{bar}| {elapsed}<{remaining}, {postfix}",
                )

    def update(
        self, running: int, finished: Sequence[Job] = (), failed: Sequence[Job] = ()
    ) -> None:
        """``running`` jobs under way now; ``finished`` and ``failed`` just ended."""
        self.done += len(finished)
        self.failed += len(failed)
        cost = sum(self.cost[j.name] for j in (*finished, *failed))
        self.done_cost += cost
        if not self.enabled:
            return
        ended = self.done + self.failed
        left = self.total - ended - running
        status = f"{ended}/{self.total} jobs, {running} running, {left} left" + (
            f", {self.failed} failed" if self.failed else ""
        )
        if self.bar is not None:
            self.bar.update(cost)
            self.bar.set_postfix_str(status, refresh=True)
            return
        elapsed = time.perf_counter() - self.start
        share = self.done_cost / self.total_cost
        eta = elapsed / share * (1 - share) if share > 0 else math.nan
        eta_text = f"{eta / 60:.1f} min" if math.isfinite(eta) else "?"
        print(f"{status}, ETA {eta_text}", file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_jobs(
    jobs: Sequence[Job],
    cache_dir: str | os.PathLike[str],
    *,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    retries: int = 1,
    progress: bool = True,
) -> JobReport:
    """Run every job not yet in the cache; each result is stored as soon as it is there.

    Args:
        jobs: Jobs with distinct names.
        cache_dir: Directory of the cache (made if missing).
        workers: Processes (``local``; default: the machine's cores, at most the jobs left);
            0 runs the jobs one after another in this process.
        backend: ``local`` (a process pool), ``ray``, or ``auto`` (:func:`choose_backend`).
        ray_address: With ``ray``: the cluster to join (None: start a local instance sized to
            the machine).
        retries: Further tries of a job that raised before it counts as failed.
        progress: Show jobs done / running / left with an ETA on stderr.
    """
    names = [job.name for job in jobs]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ConfigError(f"job names must be unique; repeated: {', '.join(dup)}")
    if workers is not None and (isinstance(workers, bool) or workers < 0):
        raise ConfigError(f"workers must be an integer ≥ 0, got {workers!r}")
    backend = choose_backend(backend, workers, ray_address)
    if backend == "ray":
        check_ray_address(ray_address)
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    report = JobReport(backend=backend)
    todo: list[Job] = []
    for job in jobs:
        try:
            hit = load_cached(cache, job)
        except CacheEntryError:
            reject(cache, job)
            report.rejected.append(job.name)
            hit = None
        if hit is None:
            todo.append(job)
        else:
            report.results[job.name], report.wall_s[job.name] = hit
            report.cached.append(job.name)
    shown = _Progress(jobs, progress)
    shown.update(0, finished=[job for job in jobs if job.name in set(report.cached)])
    try:
        if not todo:
            return report
        if backend == "ray":
            _run_ray(todo, cache, report, shown, ray_address, retries)
        elif workers == 0:
            _run_here(todo, cache, report, shown, retries)
        else:
            n = min(workers or os.cpu_count() or 1, len(todo))
            _run_pool(todo, cache, report, shown, n, retries)
    finally:
        shown.close()
    return report


def _finish(
    job: Job,
    outcome: tuple[dict[str, Any], float],
    cache: Path,
    report: JobReport,
) -> None:
    result, wall = outcome
    store(cache, job, result, wall)
    report.results[job.name] = dict(result)
    report.wall_s[job.name] = wall


def _failure(job: Job, error: BaseException, tries: int) -> JobFailure:
    text = "".join(traceback.format_exception(type(error), error, error.__traceback__))
    return JobFailure(job.name, f"{type(error).__name__}: {error}", text, tries)


def _run_here(
    todo: Sequence[Job], cache: Path, report: JobReport, shown: _Progress, retries: int
) -> None:
    for job in todo:
        for attempt in range(retries + 1):
            shown.update(1)
            try:
                outcome = execute(job.function, dict(job.config))
            except Exception as error:
                if attempt == retries:
                    report.failures[job.name] = _failure(job, error, attempt + 1)
                    shown.update(0, failed=[job])
                continue
            _finish(job, outcome, cache, report)
            shown.update(0, finished=[job])
            break


def _run_pool(
    todo: Sequence[Job],
    cache: Path,
    report: JobReport,
    shown: _Progress,
    workers: int,
    retries: int,
) -> None:
    """A spawned pool; a worker that dies (a crash, the OOM killer) breaks the pool: the jobs it
    held count a try each and go to a new pool."""
    context = mp.get_context("spawn")
    tries: dict[str, int] = {}
    waiting = list(todo)
    while waiting:
        with cf.ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker) as pool:
            running: dict[cf.Future[tuple[dict[str, Any], float]], Job] = {}
            for job in waiting:
                tries[job.name] = tries.get(job.name, 0) + 1
                running[pool.submit(_worker_execute, job.function, dict(job.config))] = job
            waiting = []
            broken = False
            shown.update(min(workers, len(running)))
            while running:
                done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                for future in done:
                    job = running.pop(future)
                    try:
                        outcome = future.result()
                    except Exception as error:
                        broken = broken or isinstance(error, cf.process.BrokenProcessPool)
                        if tries[job.name] <= retries:
                            if broken:
                                waiting.append(job)
                            else:
                                tries[job.name] += 1
                                running[
                                    pool.submit(_worker_execute, job.function, dict(job.config))
                                ] = job
                        else:
                            report.failures[job.name] = _failure(job, error, tries[job.name])
                            shown.update(min(workers, len(running)), failed=[job])
                        continue
                    _finish(job, outcome, cache, report)
                    shown.update(min(workers, len(running)), finished=[job])


def _run_ray(
    todo: Sequence[Job],
    cache: Path,
    report: JobReport,
    shown: _Progress,
    address: str | None,
    retries: int,
) -> None:
    try:
        import ray
    except ImportError:
        raise ConfigError(
            "the ray backend needs Ray: pip install 'midas[ray]' (or --backend local)"
        ) from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_worker_execute)
        tries: dict[str, int] = {}
        running: dict[Any, Job] = {}

        def submit(job: Job) -> None:
            tries[job.name] = tries.get(job.name, 0) + 1
            running[remote.remote(job.function, dict(job.config))] = job

        for job in todo:
            submit(job)
        # Every job is submitted at once; only as many as the cluster has CPUs run at a time.
        slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
        shown.update(min(slots, len(running)))
        while running:
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                job = running.pop(ref)
                try:
                    outcome = ray.get(ref)
                except Exception as error:
                    cause = getattr(error, "cause", None) or error
                    if tries[job.name] <= retries:
                        submit(job)
                    else:
                        report.failures[job.name] = _failure(job, cause, tries[job.name])
                        shown.update(min(slots, len(running)), failed=[job])
                    continue
                _finish(job, outcome, cache, report)
                shown.update(min(slots, len(running)), finished=[job])
    finally:
        if started:
            ray.shutdown()
