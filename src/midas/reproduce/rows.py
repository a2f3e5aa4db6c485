"""The rows of the report's tables from the jobs' results: one planner's metrics over its
trials or its seeds, each with its 95 % interval over seeds and episodes, shared by the
experiments (:mod:`midas.reproduce.sections`) and the claims."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from midas.evaluate.metrics import (
    METRICS,
    episode_metrics,
    mean_std,
    metric_intervals,
    per_episode_metrics,
    with_intervals,
)
from midas.names import MODELS
from midas.reproduce import experiments as X
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import Results, RunJob


def over_trials(result: Mapping[str, Any], name: str, kind: int | None = None) -> dict[str, Any]:
    """Mean ± std over the block's trials (one trial: std 0), as Evaluation.result does."""
    b = result["blocks"].index(name)
    rows = []
    for t in np.unique(result["trial"][result["block"] == b]):
        keep = (result["block"] == b) & (result["trial"] == t)
        if kind is not None:
            keep &= result["intersection_kind"] == kind
        rows.append(episode_metrics(result["outcome"][keep], result["length"][keep]))
    return dict(mean_std(rows))


def episode_values(
    result: Mapping[str, Any], name: str, kind: int | None = None
) -> tuple[dict[str, NDArray[np.float64]], NDArray[np.int8]]:
    """Each metric per episode of block ``name`` over its trials (at intersection kind
    ``kind``; None: all), and the episodes' kinds (the strata of the intervals)."""
    keep = result["block"] == result["blocks"].index(name)
    trials = np.unique(result["trial"][keep]).size
    shape = (trials, int(keep.sum()) // trials)  # trial-major within the block
    at = np.ones(shape[1], np.bool_)
    if kind is not None:
        at = result["intersection_kind"][keep].reshape(shape)[0] == kind
    values = per_episode_metrics(
        result["outcome"][keep].reshape(shape)[:, at], result["length"][keep].reshape(shape)[:, at]
    )
    return values, result["kind"][keep].reshape(shape)[0, at]


@dataclass(frozen=True)
class EpisodeStack:
    """One planner's per-episode metrics on one block: ``values`` metric → (S, E) (S runs: the
    seeds of a learned model, one for a rule-based planner; each entry an episode's value over
    its trials), ``strata`` (E,) the episodes' kinds."""

    values: dict[str, NDArray[np.float64]]
    strata: NDArray[np.int8]


def _found(
    policies: Sequence[Policy], results: Mapping[str, Any] | Results, job: RunJob | str
) -> list[tuple[Policy, Mapping[str, Any]]]:
    """The finished runs of ``job`` of ``policies`` (a :class:`RunJob`, or the name template it
    spells: :meth:`RunJob.parse`)."""
    run = RunJob.parse(job) if isinstance(job, str) else job
    found = [(p, Results.of(results).get(run.key(p.label))) for p in policies]
    return [(p, r) for p, r in found if r is not None]


def episode_stack(
    policies: Sequence[Policy],
    results: Mapping[str, Any] | Results,
    job: RunJob | str,
    block: str,
    kind: int | None = None,
) -> EpisodeStack | None:
    """The per-episode metrics of a planner's runs (``policies``: its seeds) of ``job`` on
    ``block`` (at intersection kind ``kind``), or None where no run has finished, or its runs
    hold no such block or no episode at that kind."""
    found = [(p, r) for p, r in _found(policies, results, job) if block in r["blocks"]]
    if not found:
        return None
    per_run = [episode_values(r, block, kind) for _, r in found]
    if per_run[0][1].size == 0:
        return None
    values = {m: np.stack([v[m] for v, _ in per_run]) for m in METRICS}
    return EpisodeStack(values, per_run[0][1])


def planner_row(
    policies: Sequence[Policy],
    results: Mapping[str, Any] | Results,
    job: RunJob | str,
    block: str,
    *,
    kind: int | None = None,
) -> dict[str, Any] | None:
    """One planner's row: over the trials of a rule-based planner or of a policy made outside,
    or over a learned model's seeds (each seed's value kept), each metric with its interval
    (:func:`episode_stack`)."""
    stack = episode_stack(policies, results, job, block, kind)
    if stack is None:
        return None
    found = _found(policies, results, job)
    first, result = found[0]
    if first.seed is None:
        trials = int(
            np.unique(result["trial"][result["block"] == result["blocks"].index(block)]).size
        )
        row = X.rule_row({**over_trials(result, block, kind), "trials": trials})
    else:
        row = X.over_runs([over_trials(r, block, kind) for _, r in found])
    return with_intervals(row, metric_intervals(stack.values, stack.strata))


#: Experiment 3's protocols, the figure's default first: which steps of each influence episode
#: count (the per-episode fields of the go steps and the steps of a run task's result).
INFLUENCE_PROTOCOLS: dict[str, tuple[str, str]] = {
    "window": ("window_go_steps", "window_length"),
    "all steps": ("go_steps", "length"),
}


def influence_stack(
    policies: Sequence[Policy], results: Mapping[str, Any] | Results, protocol: str, dt: float
) -> X.InfluenceStack | None:
    """The influence episodes of a planner's runs (``policies``: its seeds) under ``protocol``
    (:data:`INFLUENCE_PROTOCOLS`), or None where no run has finished."""
    go_key, steps_key = INFLUENCE_PROTOCOLS[protocol]
    found = [r for _, r in _found(policies, results, RunJob(0.0))]
    found = [r for r in found if "influence" in r["blocks"]]
    if not found:
        return None
    keeps = [r["block"] == r["blocks"].index("influence") for r in found]
    return X.InfluenceStack(
        np.stack([r[go_key][k] for r, k in zip(found, keeps, strict=True)]).astype(np.float64),
        np.stack([r[steps_key][k] for r, k in zip(found, keeps, strict=True)]).astype(np.float64),
        np.asarray(found[0]["shift"][keeps[0]], np.int64),
        dt,
    )


def agreement_sums(result: Mapping[str, Any], below_s: float) -> tuple[Any, Any, Any]:
    """Of a shadow job's result (the Oracle drives the test set): (agreeing steps, steps) (S, E)
    per seed and episode over the steps with τ₁₀ below ``below_s`` (inf: every step), the
    numerators ×100 (a % once divided), and the episodes' kinds (the strata)."""
    count = len(result["episode_ids"])
    counted = (
        result["tau10"] < below_s
        if np.isfinite(below_s)
        else np.ones_like(result["tau10"], np.bool_)
    )
    num, den = [], []
    for row in result["shadow_actions"]:
        agree, steps = X.episode_sums(result["episode"], counted, row == result["action"], count)
        num.append(100.0 * agree)
        den.append(steps)
    kinds = np.unique(np.asarray(result["episode_kinds"]), return_inverse=True)[1]
    return np.stack(num), np.stack(den), kinds


def model_groups(policies: Sequence[Policy]) -> dict[str, list[Policy]]:
    """Planner name → its policies (one for a rule-based planner, the seeds of a model, one for
    a policy made outside under its label), rule planners first, then the models in the
    paper's order, then the policies made outside in their order."""
    groups: dict[str, list[Policy]] = {}
    for p in policies:
        if p.rule_based:
            groups.setdefault(p.model, []).append(p)
    for model in MODELS:
        seeds = [p for p in policies if p.model == model and p.seed is not None]
        if seeds:
            groups[model] = seeds
    for p in policies:
        if p.outside:
            groups[p.label] = [p]
    return groups
