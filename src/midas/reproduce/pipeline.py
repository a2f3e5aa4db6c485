"""``midas reproduce``: the jobs of the paper's section 4 and appendix D, and their results.

:func:`plan` lists the jobs for a set of policies; :func:`assemble` turns their results into the
tables and series of every experiment (plain data, JSON-ready); :mod:`midas.reproduce.report`
writes them. Each experiment is a module of :mod:`midas.reproduce.sections` (its blocks of the
run jobs, its own jobs, its assembly, its tables and figures), listed in :data:`SECTIONS`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from types import ModuleType
from typing import Any

from midas.errors import MidasError
from midas.reproduce.jobs import Job
from midas.reproduce.policies import Policy, rule_policies
from midas.reproduce.protocol import (
    INFLUENCE_SEED,
    SPLITS,
    TABLE_SETS,
    TASKS,
    Planning,
    Results,
    RunBlocks,
    RunJob,
    dataset_name,
)
from midas.reproduce.rows import episode_values as _episode_values
from midas.reproduce.rows import model_groups
from midas.reproduce.rows import planner_row as _row
from midas.reproduce.sections import (
    Context,
    agreement,
    driver_type,
    influence,
    noise_sweep,
    per_intersection,
    settings,
    table1,
    tie_break,
)
from midas.sim.config import SimConfig

#: The experiments, in the order of the report's data and of its page.
SECTIONS: tuple[ModuleType, ...] = (
    table1,
    tie_break,
    noise_sweep,
    driver_type,
    per_intersection,
    influence,
    agreement,
    settings,
)
#: Besides its own: the names that callers (and the tests) read here.
__all__ = [
    "INFLUENCE_SEED",
    "SECTIONS",
    "SPLITS",
    "Policy",
    "_episode_values",
    "_row",
    "assemble",
    "by_cost",
    "plan",
    "rule_policies",
]


def plan(
    policies: Sequence[Policy],
    dataset_hashes: Mapping[str, str],
    datasets_dir: str,
    map_path: str | None = None,
    sets: Mapping[str, str] | None = None,
    influence_shifts: Sequence[int] | None = None,
    influence_seed: int = INFLUENCE_SEED,
) -> list[Job]:
    """Every job of the experiments for ``policies``: each planner's run jobs, whose blocks the
    experiments that read them add up (:data:`SECTIONS`), then the experiments' own jobs.

    Args:
        policies: The planners.
        dataset_hashes: Content hash of every data set read (keys of the cache).
        datasets_dir: Where the suite lies.
        map_path: A built-in map's name or a map file (None: the built-in neighborhood).
        sets: Role → data set (``NAME`` or ``NAME:KIND``, :data:`SPLITS`): ``test``,
            ``test-interaction`` (default: the suite's names; tests give smaller ones).
        influence_shifts: The agent's arrival shifts of experiment 3, steps (default:
            :data:`midas.scenarios.influence.INFLUENCE_SHIFTS`, −3 s … 3 s by 0.1 s).
        influence_seed: Their seed.
    """
    block: dict[str, Any] = {"name": "influence", "influence": influence_seed, "trials": 1}
    if influence_shifts is not None:
        block["shifts"] = [int(k) for k in influence_shifts]
    roles = dict(sets or {"test": "test", "test-interaction": "test-interaction"})
    planning = Planning(
        roles,
        {"datasets_dir": datasets_dir, "map": map_path},
        {f"dataset:{roles[r]}": dataset_hashes[dataset_name(roles[r])] for r in TABLE_SETS},
        block,
    )
    jobs: list[Job] = []
    for policy in policies:
        own = {**planning.inputs, f"policy:{policy.label}": policy.sha256}
        wanted = [
            b
            for section in SECTIONS
            for b in getattr(section, "run_blocks", _none)(policy, planning)
        ]
        for job, (blocks, extra) in _merged(wanted).items():
            config = {
                **planning.common,
                "planner": policy.planner,
                "tie_break": job.tie_break,
                "action_noise": job.noise,
                **({"epsilon": job.epsilon} if job.epsilon else {}),
                "blocks": blocks,
                **extra,
            }
            jobs.append(Job(job.key(policy.label).name, f"{TASKS}:run_task", config, own))
    for section in SECTIONS:
        jobs += getattr(section, "jobs", _no_jobs)(policies, planning)
    return jobs


def _none(policy: Policy, planning: Planning) -> list[RunBlocks]:
    return []


def _no_jobs(policies: Sequence[Policy], planning: Planning) -> list[Job]:
    return []


def _merged(
    wanted: Iterable[RunBlocks],
) -> dict[RunJob, tuple[list[dict[str, Any]], dict[str, Any]]]:
    """The experiments' blocks of one planner's run jobs, one job each (greedy and uniform
    first, by noise; then under exploration; then under the other tie-break), its blocks in the
    order the experiments ask for them, a block asked for twice run once.

    Raises:
        MidasError: where two experiments ask for one block with different settings.
    """
    merged: dict[RunJob, tuple[list[dict[str, Any]], dict[str, Any]]] = {}
    for job, blocks, extra in wanted:
        have, fields = merged.setdefault(job, ([], {}))
        for b in blocks:
            same = [h for h in have if h["name"] == b["name"]]
            if same and same[0] != b:
                raise MidasError(f"two experiments ask for block {b['name']!r} of one job unlike")
            if not same:
                have.append(b)
        fields.update(extra)
    order = sorted(merged, key=lambda j: (j.tie_break != "uniform", j.epsilon, j.noise))
    return {job: merged[job] for job in order}


#: Rough cost of a planner's step relative to the MLP's (its network's forward and the
#: simulator's step), for the order in which jobs start.
_STEP_COST = {"midas": 10.0, "social-attention": 2.0, "deepset": 2.0, "mlp": 1.0}


def by_cost(jobs: Sequence[Job]) -> list[Job]:
    """The jobs with their :attr:`Job.cost`, most expensive first (so that two workers do not
    end on one long job): the planner's step cost times the trials of the job's blocks,
    roughly."""

    def cost(job: Job) -> float:
        c = job.config
        planner = str(c.get("planner") or c.get("driver") or "")
        model = next((m for m in _STEP_COST if m in planner), "")
        step = _STEP_COST.get(model, 1.0) * max(1, len(c.get("shadows", [])))
        blocks = c.get("blocks", [{"trials": 1}])
        return step * sum(int(b.get("trials", 1)) for b in blocks)

    costed = [dataclasses.replace(job, cost=cost(job)) for job in jobs]
    return sorted(costed, key=lambda job: job.cost, reverse=True)


def assemble(
    policies: Sequence[Policy],
    results: Mapping[str, Any] | Results,
    sim: SimConfig | None = None,
) -> dict[str, Any]:
    """Every table and series of the report from the jobs' results, each experiment's
    (:data:`SECTIONS`) in turn: plain data, but for :data:`~midas.reproduce.protocol.IMAGE_KEYS`
    (drawn into the figures and kept out of ``results.json``): ``FRAMES_KEY`` (model → the
    rendered frames of its illustrations, (K, F, H, W, 3) uint8) and ``SETTINGS_FRAMES_KEY``
    (the settings' frames, (K, 2, H, W, 3)); the caller adds ``MAP_IMAGE_KEY``.

    A job that failed leaves its gap (``results`` as :class:`~midas.reproduce.protocol.Results`
    naming the failed jobs; a plain mapping: any part of a run).

    Raises:
        MissingResultError: naming the job, where an experiment reads a job that the run has
            not (the plan and the experiments disagree).
    """
    context = Context(policies, model_groups(policies), Results.of(results), sim or SimConfig())
    out: dict[str, Any] = {}
    for section in SECTIONS:
        out.update(section.assemble(context))
    return out
