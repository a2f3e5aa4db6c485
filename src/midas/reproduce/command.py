"""``midas reproduce``: train (with a budget) or take the policies, run every job, write the
report."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import shlex
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from midas.errors import ConfigError, DatasetError
from midas.io import read_input
from midas.names import DEFAULT_DATASETS_DIR, MODELS
from midas.provenance import PACKAGES, versions
from midas.reproduce.claims import claims
from midas.reproduce.jobs import Job, JobReport, run_jobs
from midas.reproduce.pipeline import assemble, by_cost, plan
from midas.reproduce.policies import (
    Policy,
    named_planner,
    read_policy_values,
    rule_policies,
    run_policies,
    unique_labels,
)
from midas.reproduce.protocol import MAP_IMAGE_KEY, SPLITS, TASKS, Results, dataset_name
from midas.reproduce.report import write_report
from midas.sim.config import SimConfig

#: ``--budget``: the training preset and the seeds of each model.
BUDGETS: dict[str, tuple[str, tuple[int, ...]]] = {
    "smoke": ("smoke", (0,)),
    "cpu": ("cpu", (0, 1, 2, 3)),
    "paper": ("paper", (0, 1, 2, 3)),
}


def suite_hashes(
    datasets_dir: str | os.PathLike[str], names: Sequence[str], map_hash: str | None = None
) -> dict[str, str]:
    """Content hash of each named data set of the suite in ``datasets_dir`` (its manifest's).

    Raises:
        DatasetError: if there is no suite there, it lacks one of ``names``, or (with
            ``map_hash``) it was built on another map: every job would fail on it.
    """
    path = Path(datasets_dir) / "manifest.json"
    if not path.exists():
        raise DatasetError(
            f"no suite in {datasets_dir} (missing manifest.json): run `midas datasets build "
            f"--out {datasets_dir}` first"
        )
    try:
        manifest = json.loads(read_input(path, "suite manifest", DatasetError))
        hashes = {name: str(manifest["datasets"][name]["content_hash"]) for name in names}
        built_on = manifest.get("map_hash")
    except DatasetError:
        raise
    except (ValueError, KeyError, TypeError, AttributeError, RecursionError) as exc:
        raise DatasetError(f"{path}: malformed manifest or a data set missing ({exc!r})") from None
    if map_hash is not None and built_on is not None and built_on != map_hash:
        raise DatasetError(
            f"the suite in {datasets_dir} was built on map {manifest.get('map')!r} (content hash "
            f"{str(built_on)[:12]}), not on this one ({map_hash[:12]}): build one for it with "
            f"`midas datasets build --map MAP --out DIR` and pass --datasets-dir DIR"
        )
    return hashes


def code_hash() -> str:
    """SHA-256 of the package's source (every ``.py`` file of ``midas``, by path): an input of
    every job, so that results computed by other code are never taken from the cache."""
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def train_jobs(budget: str, runs_dir: Path, datasets_dir: str, hashes: dict[str, str]) -> list[Job]:
    """The training jobs of a budget: each model × the budget's seeds."""
    if budget not in BUDGETS:
        raise ConfigError(f"budget must be one of {', '.join(BUDGETS)}, got {budget!r}")
    preset_name, seeds = BUDGETS[budget]
    jobs = []
    for model in MODELS:
        for seed in seeds:
            name = f"{model}-{preset_name}-seed{seed}"
            config = {
                "model": model,
                "preset": preset_name,
                "seed": seed,
                "name": name,
                "out": str(runs_dir),
                "datasets_dir": datasets_dir,
            }
            jobs.append(Job(f"train/{name}", f"{TASKS}:train_task", config, hashes))
    return jobs


def reproduce(
    out: str | os.PathLike[str] = "results",
    *,
    policies: str | Sequence[str] | None = None,
    budget: str | None = None,
    datasets_dir: str = DEFAULT_DATASETS_DIR,
    map_path: str | None = None,
    workers: int | None = None,
    backend: str = "auto",
    ray_address: str | None = None,
    progress: bool = True,
    sets: dict[str, str] | None = None,
    influence_shifts: Sequence[int] | None = None,
    on: str = "test",
    argv: Sequence[str] | None = None,
) -> tuple[Path, JobReport]:
    """Write the report of the paper's section 4 into ``out``; returns it and the job report.

    Args:
        out: The report's directory; its ``cache/`` holds every job's result, so a rerun skips
            finished jobs.
        policies: One or more of ``pretrained`` (the shipped policies), a directory of ``midas
            train`` runs, and policies made outside the package (``sb3:PATH``,
            ``python:MODULE:NAME``, ``checkpoint:PATH``, each optionally ``=LABEL``:
            :func:`midas.reproduce.policies.outside_policy`), each one more planner of the
            experiments. Default: ``pretrained`` (with ``budget``: none).
        budget: Train the policies first (``smoke``, ``cpu`` or ``paper``) into ``out/runs``;
            then ``policies`` may name only policies made outside the package.
        datasets_dir: The suite.
        map_path: A built-in map's name or a map file (None: the built-in neighborhood).
        workers, backend, ray_address: How the jobs run (:func:`midas.reproduce.jobs.run_jobs`).
        progress: Show the jobs' progress on stderr.
        sets: Role → data set, for smaller suites in tests (default: those of ``on``).
        influence_shifts: Experiment 3's shifts (steps; default: −3 s … 3 s by 0.1 s).
        on: ``test`` (the paper's experiments) or ``validation``: their validation twins
            (:data:`midas.reproduce.protocol.SPLITS`), where a learner's choices are made.
        argv: The command line, recorded in the report.
    """
    start = time.perf_counter()
    out_dir = Path(out)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out {str(out_dir)!r} exists and is not a directory")
    if on not in SPLITS:
        raise ConfigError(f"--on must be one of {', '.join(SPLITS)}, got {on!r}")
    split_sets, influence_seed = SPLITS[on]
    roles = dict(sets or split_sets)
    wanted = sorted({dataset_name(r) for r in roles.values()})
    if budget is not None:
        wanted = sorted({*wanted, "train-collision", "train-interaction", "validation"})
    code = {"code": code_hash()}
    # A bad map, or a suite of another map, fails here, naming the problem, not in every job.
    # The jobs' cache key holds the map's content hash, so a built-in map and a file copy of it
    # share results.
    map_hash = _network(map_path).content_hash()
    if map_path is not None:
        code["map"] = map_hash
    hashes = suite_hashes(datasets_dir, wanted, map_hash)
    values = [policies] if isinstance(policies, str) else list(policies or ())
    if not values and budget is None:
        values = ["pretrained"]
    chosen = read_policy_values(values)
    if budget is not None and (chosen.pretrained or chosen.runs_dirs):
        raise ConfigError(
            "--budget trains the policies itself: leave --policies out (or give it only "
            "policies made outside the package: sb3:, python:, checkpoint:)"
        )
    learned: list[Policy] = [] if budget is not None else chosen.learned()
    for p in chosen.outside:  # a file that does not load fails here, not in every job
        named_planner(p.planner, SimConfig())
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {str(out_dir)!r}: cannot make it ({exc.strerror})") from None
    cache = out_dir / "cache"
    train_report = None
    runs_dirs = list(chosen.runs_dirs)
    if budget is not None:
        runs_dir = out_dir / "runs"
        runs_dirs = [runs_dir]
        runs_dir.mkdir(parents=True, exist_ok=True)
        train_report = run_jobs(
            train_jobs(budget, runs_dir, datasets_dir, {**hashes, **code}),
            cache,
            workers=workers,
            backend=backend,
            ray_address=ray_address,
            progress=progress,
        )
        learned = run_policies(runs_dir)
    every = unique_labels(rule_policies() + learned + list(chosen.outside))
    jobs = by_cost(
        [
            dataclasses.replace(job, inputs={**job.inputs, **code})
            for job in plan(
                every, hashes, datasets_dir, map_path, roles, influence_shifts, influence_seed
            )
        ]
    )
    report = run_jobs(
        jobs, cache, workers=workers, backend=backend, ray_address=ray_address, progress=progress
    )
    if train_report is not None:
        report.failures.update(train_report.failures)
    results = Results(report.results, failed=report.failures)
    data = assemble(every, results)
    data["claims"] = claims(every, results)
    network = _network(map_path)
    data["map"] = network.name
    data["split"] = on
    data[MAP_IMAGE_KEY] = _map_image(network)
    extra: dict[str, str] = {}
    curves_source = _plot_training_curves(runs_dirs, chosen.pretrained, out_dir / "training-curves")
    if curves_source is not None:
        extra["training-curves"] = (
            "Appendix D.1, training curves: validation success, collision and timeout of the "
            "evaluated policy and the training return, against environment steps (mean ± std "
            f"over seeds), {curves_source}"
        )
    provenance = _provenance(argv, every, hashes, report, time.perf_counter() - start)
    provenance["code_sha256"] = code["code"]
    provenance["budget"] = budget
    # Where the policies came from; provenance["policies"] keeps each one's hash.
    provenance["policy_source"] = " ".join(
        values if budget is None else [f"trained: {budget}", *values]
    )
    provenance["training_curves_source"] = curves_source
    provenance["split"] = {"on": on, "sets": roles, "influence_seed": influence_seed}
    write_report(out_dir, data, provenance, extra)
    return out_dir, report


def _network(map_path: str | None) -> Any:
    """The map of the experiments (:func:`midas.roads.resolve.resolve_map`)."""
    from midas.roads.resolve import resolve_map

    return resolve_map(map_path)


def _map_image(network: Any) -> Any:
    """The map as ``midas map show`` draws it (RGB, :data:`MAP_FIGURE_PX` wide)."""
    from midas.viz.mapview import draw_map

    return draw_map(network, width_px=MAP_FIGURE_PX)


#: Width of the report's map figure, pixels.
MAP_FIGURE_PX = 1400


def _plot_training_curves(runs_dirs: Sequence[Path], cards: bool, out: Path) -> str | None:
    """The training curves of the runs under ``runs_dirs`` (from their logs, ``run.json``), or
    (with none, and ``cards``) of the shipped policies (from the histories on their cards);
    where they came from, or None where there is none."""
    from midas.viz.curves import Histories, plot_histories, read_histories

    by_model: Histories = {}
    source = ""
    if runs_dirs:
        by_model = read_histories(sorted(p.parent for d in runs_dirs for p in d.glob("*/run.json")))
        where = ", ".join(f"{d}/*/run.json" for d in runs_dirs)
        source = f"recomputed from the runs' logs ({where})"
    elif cards:
        from midas.learn.cards import list_policies

        for card in list_policies():
            if card.get("history"):
                by_model.setdefault(card["model"], []).append(card["history"])
        source = "read from the shipped policies' cards (the histories of their training runs)"
    if not by_model:
        return None
    plot_histories(by_model, out)
    return source


def _provenance(
    argv: Sequence[str] | None,
    policies: Sequence[Policy],
    hashes: dict[str, str],
    report: JobReport,
    wall_s: float,
) -> dict[str, Any]:
    return {
        "command": "midas " + shlex.join(argv) if argv is not None else "midas reproduce",
        "dataset_hashes": hashes,
        "policies": {p.label: {"planner": p.planner, "sha256": p.sha256} for p in policies},
        "jobs": len(report.results) + len(report.failures),
        "jobs_cached": len(report.cached),
        "jobs_rejected_from_cache": sorted(report.rejected),
        "jobs_failed": {n: f.error for n, f in report.failures.items()},
        "wall_s": round(wall_s, 1),
        "job_wall_s": round(sum(report.wall_s.values()), 1),
        "backend": report.backend,
        "versions": versions((*PACKAGES, "ray")),
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()},
    }
