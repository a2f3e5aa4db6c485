"""The job runner: cache hits and misses, retries, failures reported while the rest finish, the
same results in-process, in the local pool and on Ray."""

from __future__ import annotations

import importlib.util
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.reproduce.jobs import CacheEntryError, Job, load_cached, run_jobs

FNS = "tests.reproduce.jobfns"


def _calls(log: Path) -> list[str]:
    return log.read_text().split("\n")[:-1] if log.exists() else []


def _squares(log: Path, xs: list[int]) -> list[Job]:
    return [Job(f"square/{x}", f"{FNS}:square", {"x": x, "log": str(log)}) for x in xs]


@pytest.mark.parametrize("workers", [0, 2])
def test_the_cache_skips_finished_jobs_and_reruns_changed_ones(
    tmp_path: Path, workers: int
) -> None:
    log, cache = tmp_path / "log", tmp_path / "cache"
    report = run_jobs(_squares(log, [2, 3, 4]), cache, workers=workers, progress=False)
    assert {n: r["value"] for n, r in report.results.items()} == {
        "square/2": 4,
        "square/3": 9,
        "square/4": 16,
    }
    np.testing.assert_array_equal(report.results["square/3"]["array"], [0, 1, 2])
    assert len(_calls(log)) == 3 and report.cached == []
    # Rerun: nothing runs, the results come back from the cache (arrays included).
    again = run_jobs(_squares(log, [2, 3, 4]), cache, workers=workers, progress=False)
    assert len(_calls(log)) == 3
    assert sorted(again.cached) == ["square/2", "square/3", "square/4"]
    np.testing.assert_array_equal(again.results["square/4"]["array"], [0, 1, 2, 3])
    # A changed config (x) or changed input hash is another job: it runs.
    changed = _squares(log, [2, 3, 5])
    changed[0] = Job("square/2", f"{FNS}:square", {"x": 2, "log": str(log)}, {"data": "new"})
    third = run_jobs(changed, cache, workers=workers, progress=False)
    assert sorted(third.cached) == ["square/3"]
    assert len(_calls(log)) == 5
    assert third.results["square/5"]["value"] == 25


def _edit_value(path: Path, value: int) -> None:
    meta = json.loads(path.read_text())
    meta["result"]["value"] = value
    path.write_text(json.dumps(meta))


@pytest.mark.parametrize(
    "damage",
    [
        pytest.param(lambda c, k: (c / f"{k}.npz").write_bytes(b"not a zip"), id="arrays-replaced"),
        pytest.param(
            lambda c, k: (c / f"{k}.npz").write_bytes((c / f"{k}.npz").read_bytes()[:-7]),
            id="arrays-truncated",
        ),
        # A plausible number edited by hand parses, but fails the checksum.
        pytest.param(lambda c, k: _edit_value(c / f"{k}.json", 10), id="value-edited"),
    ],
)
def test_a_damaged_cache_entry_is_set_aside_and_run_again(
    tmp_path: Path, damage: Callable[[Path, str], object]
) -> None:
    log, cache = tmp_path / "log", tmp_path / "cache"
    [job] = _squares(log, [3])
    run_jobs([job], cache, workers=0, progress=False)
    damage(cache, job.key())
    with pytest.raises(CacheEntryError, match="checksum"):
        load_cached(cache, job)
    report = run_jobs([job], cache, workers=0, progress=False)
    assert report.cached == [] and report.rejected == ["square/3"] and len(_calls(log)) == 2
    assert report.results["square/3"]["value"] == 9
    assert (cache / f"{job.key()}.json.rejected").exists()
    hit = load_cached(cache, job)
    assert hit is not None and hit[0]["value"] == 9
    np.testing.assert_array_equal(hit[0]["array"], [0, 1, 2])


def test_an_unreadable_cache_entry_is_run_again(tmp_path: Path) -> None:
    log, cache = tmp_path / "log", tmp_path / "cache"
    [job] = _squares(log, [3])
    run_jobs([job], cache, workers=0, progress=False)
    (cache / f"{job.key()}.json").write_text("{not json")
    assert load_cached(cache, job) is None
    report = run_jobs([job], cache, workers=0, progress=False)
    assert report.cached == [] and report.rejected == [] and len(_calls(log)) == 2


@pytest.mark.parametrize("workers", [0, 2])
def test_a_failing_job_is_retried_once_then_reported_and_the_rest_finish(
    tmp_path: Path, workers: int
) -> None:
    log, cache = tmp_path / "log", tmp_path / "cache"
    jobs = [
        Job(
            "flaky", f"{FNS}:flaky", {"x": "flaky", "log": str(log), "marker": str(tmp_path / "m")}
        ),
        Job("broken", f"{FNS}:always_fails", {"x": "broken", "log": str(log)}),
        *_squares(log, [6]),
    ]
    report = run_jobs(jobs, cache, workers=workers, progress=False)
    assert report.results["flaky"]["value"] == "second try"
    assert report.results["square/6"]["value"] == 36
    assert set(report.failures) == {"broken"}
    failure = report.failures["broken"]
    assert failure.tries == 2 and "always fails" in failure.error
    assert "ValueError" in failure.traceback
    calls = [c.split()[0] for c in _calls(log)]
    assert calls.count("flaky") == 2 and calls.count("broken") == 2 and calls.count("6") == 1
    # The failed job is not cached: a rerun tries it again, and only it.
    again = run_jobs(jobs, cache, workers=workers, progress=False)
    assert set(again.cached) == {"flaky", "square/6"} and set(again.failures) == {"broken"}


def test_a_worker_that_dies_breaks_no_other_job(tmp_path: Path) -> None:
    """A process killed mid-job (a crash, the OOM killer) costs that job a try; the pool is
    started again and every job finishes."""
    log, cache = tmp_path / "log", tmp_path / "cache"
    jobs = [
        Job("dies", f"{FNS}:dies", {"x": "dies", "log": str(log), "marker": str(tmp_path / "m")}),
        *_squares(log, [2, 3]),
    ]
    report = run_jobs(jobs, cache, workers=2, progress=False)
    assert report.failures == {}
    assert report.results["dies"]["value"] == "survived"
    assert {report.results[f"square/{x}"]["value"] for x in (2, 3)} == {4, 9}


def test_bad_job_lists_are_refused(tmp_path: Path) -> None:
    log = tmp_path / "log"
    with pytest.raises(ConfigError, match="unique"):
        run_jobs(_squares(log, [2, 2]), tmp_path / "c", progress=False)
    with pytest.raises(ConfigError, match="backend"):
        run_jobs(_squares(log, [2]), tmp_path / "c", backend="dask", progress=False)
    report = run_jobs(
        [Job("nowhere", f"{FNS}:no_such_function", {})], tmp_path / "c", workers=0, progress=False
    )
    assert "does not exist" in report.failures["nowhere"].error


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="Ray is not installed")
def test_ray_runs_the_same_jobs(tmp_path: Path) -> None:
    log, cache = tmp_path / "log", tmp_path / "cache"
    jobs = [
        *_squares(log, [2, 3]),
        Job(
            "flaky", f"{FNS}:flaky", {"x": "flaky", "log": str(log), "marker": str(tmp_path / "m")}
        ),
        Job("broken", f"{FNS}:always_fails", {"x": "broken", "log": str(log)}),
    ]
    report = run_jobs(jobs, cache, backend="ray", progress=False)
    assert {report.results[f"square/{x}"]["value"] for x in (2, 3)} == {4, 9}
    assert report.results["flaky"]["value"] == "second try"
    assert set(report.failures) == {"broken"} and report.failures["broken"].tries == 2
    # Ray's results are the cache's: a local rerun runs nothing.
    again = run_jobs(jobs[:3], cache, workers=0, progress=False)
    assert sorted(again.cached) == ["flaky", "square/2", "square/3"]


def test_auto_runs_on_ray_where_installed_unless_local_workers_are_asked_for(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from midas.reproduce import jobs

    monkeypatch.setattr(jobs, "ray_installed", lambda: True)
    assert jobs.choose_backend("auto", None, None) == "ray"
    assert jobs.choose_backend("auto", 2, None) == "local"
    assert jobs.choose_backend("auto", 0, None) == "local"
    assert jobs.choose_backend("local", None, None) == "local"
    monkeypatch.setattr(jobs, "ray_installed", lambda: False)
    assert jobs.choose_backend("auto", None, None) == "local"
    assert jobs.choose_backend("auto", None, "ray://head:10001") == "ray"
    assert jobs.choose_backend("ray", None, None) == "ray"
    with pytest.raises(ConfigError, match="backend must be one of auto, local, ray"):
        jobs.choose_backend("dask", None, None)


def test_progress_weighs_the_eta_by_cost(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from midas.reproduce import jobs as J

    clock = iter([100.0, 190.0])  # started at 100 s; the costly job ends 90 s later
    monkeypatch.setattr(J.time, "perf_counter", lambda: next(clock))
    heavy, light = Job("heavy", "m:f", {}, cost=9.0), Job("light", "m:f", {}, cost=1.0)
    shown = J._Progress([heavy, light], enabled=True)
    if shown.bar is not None:  # the plain line, as without tqdm
        shown.bar.close()
        shown.bar = None
    capsys.readouterr()
    shown.update(1, finished=[heavy])
    line = capsys.readouterr().err.strip()
    assert line == "1/2 jobs, 1 running, 0 left, ETA 0.2 min"  # 90 s × 1/9 = 10 s


def test_jobs_carry_their_cost_outside_the_cache_key() -> None:
    from midas.reproduce.pipeline import by_cost

    cheap = Job("a", "m:f", {"planner": "oracle", "blocks": [{"trials": 1}]})
    dear = Job("b", "m:f", {"planner": "pretrained:midas/0", "blocks": [{"trials": 2}]})
    ordered = by_cost([cheap, dear])
    assert [(j.name, j.cost) for j in ordered] == [("b", 20.0), ("a", 1.0)]
    assert ordered[1].key() == cheap.key()


def test_a_ray_address_where_nothing_answers_is_refused_at_once(tmp_path: Path) -> None:
    """Ray's own retries ran for minutes (3 min 25 s and still going, 127.0.0.1:1)."""
    import socket

    from midas.reproduce.jobs import check_ray_address

    with socket.socket() as closed:  # a port of this machine with nothing listening
        closed.bind(("127.0.0.1", 0))
        port = closed.getsockname()[1]
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        with pytest.raises(ConfigError, match="nothing answers there within 5 s"):
            check_ray_address(address)
    for address in ("head-node", "10.0.0.5:port", ":6379", "10.0.0.5:70000"):
        with pytest.raises(ConfigError, match="expected HOST:PORT"):
            check_ray_address(address)
    with socket.socket() as listening:
        listening.bind(("127.0.0.1", 0))
        listening.listen()
        check_ray_address(f"127.0.0.1:{listening.getsockname()[1]}")  # something answers
    check_ray_address("auto")
    check_ray_address(None)
    with pytest.raises(ConfigError, match="give one of the two"):
        run_jobs([], tmp_path / "cache", workers=2, ray_address="auto")
    with pytest.raises(ConfigError, match="nothing answers"):
        run_jobs([], tmp_path / "cache", backend="ray", ray_address=f"127.0.0.1:{port}")
