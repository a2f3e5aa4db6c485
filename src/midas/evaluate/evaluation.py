"""Evaluate a planner on a data set: K trials, per-episode records, the paper's metrics."""

from __future__ import annotations

import csv
import dataclasses
import io
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from midas.errors import ConfigError
from midas.evaluate.metrics import (
    episode_metrics,
    mean_std,
    metric_intervals,
    per_episode_metrics,
    with_intervals,
)
from midas.evaluate.runner import require_episode_runs, rollout
from midas.evaluate.stats import Interval
from midas.io import write_atomic
from midas.names import INTERSECTION_KINDS
from midas.planners.base import Planner
from midas.roads.network import RoadNetwork
from midas.scenarios.datasets import Dataset
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import OUTCOMES
from midas.validate import require_int, require_number

RECORD_FIELDS: tuple[str, ...] = (
    "trial",
    "episode",
    "kind",
    "intersection",
    "intersection_kind",
    "outcome",
    "length",
    "num_agents",
    "min_ttc",
    "agents_in_range_mean",
    "agents_in_range_max",
    "background_collisions",
    "ego_actions",
)


@dataclass(frozen=True)
class EvalOptions:
    """How a data set is evaluated.

    Attributes:
        trials: K, runs of every episode; trials differ in the seeds of the agents' action noise
            and the ego's exploration.
        action_noise: Probability p that an agent's action is flipped each step.
        ego_beta: Overrides the ego's driver type in every episode (None: the episode's).
        epsilon: The ego's exploration: a random action with this probability each step.
        num_worlds: Worlds stepped at once (results do not depend on it).
    """

    trials: int = 4
    action_noise: float = 0.0
    ego_beta: float | None = None
    epsilon: float = 0.0
    num_worlds: int = 256

    def __post_init__(self) -> None:
        require_int("trials", self.trials, 1, 1_000_000)
        require_number("action_noise", self.action_noise, 0.0, 1.0)
        if self.ego_beta is not None:
            require_number("ego_beta", self.ego_beta, -1.0, 1.0)
        require_number("epsilon", self.epsilon, 0.0, 1.0)
        require_int("num_worlds", self.num_worlds, 1, 1 << 20)


def trial_seed(seed: int, trial: int) -> int:
    """The seed of an episode's in-episode draws in trial ``trial`` (mixed from both)."""
    state = np.random.SeedSequence([seed, trial]).generate_state(1, np.uint64)[0]
    return int(state >> np.uint64(1))


def _trial_spec(spec: EpisodeSpec, trial: int, ego_beta: float | None) -> EpisodeSpec:
    ego = spec.ego if ego_beta is None else dataclasses.replace(spec.ego, beta=ego_beta)
    return dataclasses.replace(spec, ego=ego, seed=trial_seed(spec.seed, trial))


def trial_specs(dataset: Dataset, options: EvalOptions, trial: int) -> list[EpisodeSpec]:
    """The episodes of ``dataset`` as :func:`evaluate` runs them in trial ``trial``: the trial's
    seeds and the ego's driver type of ``options``."""
    return [_trial_spec(ep.spec, trial, options.ego_beta) for ep in dataset.episodes]


def eval_config(sim: SimConfig, options: EvalOptions) -> SimConfig:
    """The simulator settings :func:`evaluate` runs with: ``sim`` with the options' action
    noise."""
    return dataclasses.replace(sim, action_noise=options.action_noise)


@dataclass(frozen=True)
class Evaluation:
    """The result of evaluating one planner on one data set."""

    planner: str
    dataset: Dataset
    options: EvalOptions
    records: list[dict[str, Any]]

    def result(self) -> dict[str, Any]:
        """Table-1 metrics as a JSON-ready dict (rates in percent, time in steps): for each
        metric its mean and std over trials and its 95 % ``interval`` over episodes
        (:meth:`intervals`), overall and per intersection kind."""
        trials = range(self.options.trials)
        per_trial = [self._metrics(lambda r, t=t: r["trial"] == t) for t in trials]
        intervals = self.intervals()
        out: dict[str, Any] = {
            "planner": self.planner,
            "dataset": self.dataset.name,
            "dataset_hash": self.dataset.content_hash(),
            "episodes": len(self.dataset),
            "trials": self.options.trials,
            "action_noise": self.options.action_noise,
            "ego_beta": self.options.ego_beta,
            "epsilon": self.options.epsilon,
            **with_intervals(mean_std(per_trial), intervals),
        }
        by_kind: dict[str, Any] = {}
        for kind in INTERSECTION_KINDS:
            if not any(r["intersection_kind"] == kind for r in self.records):
                continue
            per = [
                self._metrics(
                    lambda r, t=t, k=kind: r["trial"] == t and r["intersection_kind"] == k
                )
                for t in trials
            ]
            by_kind[kind] = {
                "episodes": sum(1 for r in self.records if r["intersection_kind"] == kind)
                // self.options.trials,
                **with_intervals(mean_std(per), self.intervals(kind)),
            }
        out["by_intersection"] = by_kind
        return out

    def episode_values(self, intersection_kind: str | None = None) -> dict[str, Any]:
        """Each metric per episode over its trials (:func:`per_episode_metrics`: (E,) arrays,
        rates in percent, time-to-finish in steps), with the episodes' ``kind`` (E,) and their
        ``episode`` ids, for those at ``intersection_kind`` (None: all)."""
        n, K = len(self.dataset), self.options.trials
        outcome = np.array([OUTCOMES.index(r["outcome"]) for r in self.records]).reshape(K, n)
        steps = np.array([r["length"] for r in self.records]).reshape(K, n)
        keep = np.array(
            [intersection_kind in (None, ep.intersection_kind) for ep in self.dataset.episodes]
        )
        values = per_episode_metrics(outcome[:, keep], steps[:, keep])
        return {
            **values,
            "kind": np.array([ep.kind for ep in self.dataset.episodes])[keep],
            "episode": [ep.id for ep, k in zip(self.dataset.episodes, keep, strict=True) if k],
        }

    def intervals(self, intersection_kind: str | None = None) -> dict[str, Interval]:
        """Each metric's 95 % bootstrap interval over the episodes (at ``intersection_kind``;
        None: all), stratified by episode kind (:func:`metric_intervals`)."""
        values = self.episode_values(intersection_kind)
        return metric_intervals(values, values["kind"])

    def _metrics(self, keep: Any) -> dict[str, float]:
        rows = [r for r in self.records if keep(r)]
        outcome = np.array([OUTCOMES.index(r["outcome"]) for r in rows], np.int64)
        steps = np.array([r["length"] for r in rows], np.int64)
        return episode_metrics(outcome, steps)

    def records_csv(self) -> bytes:
        """The per-episode records as CSV (one row per trial and episode)."""
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=RECORD_FIELDS, lineterminator="\n")
        writer.writeheader()
        for row in self.records:
            writer.writerow(row)
        return buffer.getvalue().encode()

    def save_records(self, path: str | os.PathLike[str]) -> None:
        """Write the records as CSV, atomically."""
        write_atomic(path, self.records_csv())


def evaluate(
    network: RoadNetwork,
    sim: SimConfig,
    planner: Planner,
    dataset: Dataset,
    options: EvalOptions | None = None,
    progress: Callable[[int], object] | None = None,
) -> Evaluation:
    """Run ``planner`` as the ego of every episode of ``dataset``, ``options.trials`` times
    (``progress``: called with the number of episode runs each step finished)."""
    options = options if options is not None else EvalOptions()
    if len(dataset) == 0:
        raise ConfigError(f"data set {dataset.name!r} has no episodes")
    config = eval_config(sim, options)
    require_episode_runs(
        options.trials * len(dataset),
        config,
        f"episode runs ({options.trials:,} trials of {len(dataset):,} episodes)",
    )
    specs = [spec for t in range(options.trials) for spec in trial_specs(dataset, options, t)]
    res = rollout(
        network, config, planner, specs, options.num_worlds, options.epsilon, progress=progress
    )
    records: list[dict[str, Any]] = []
    n = len(dataset)
    for k in range(len(specs)):
        ep = dataset.episodes[k % n]
        length = int(res.steps[k])
        records.append(
            {
                "trial": k // n,
                "episode": ep.id,
                "kind": ep.kind,
                "intersection": ep.intersection,
                "intersection_kind": ep.intersection_kind,
                "outcome": OUTCOMES[int(res.outcome[k])],
                "length": length,
                "num_agents": int(res.num_agents[k]),
                "min_ttc": float(res.min_ttc[k]),
                "agents_in_range_mean": round(float(res.agents_in_range_mean[k]), 4),
                "agents_in_range_max": int(res.agents_in_range_max[k]),
                "background_collisions": int(res.bg_collisions[k]),
                "ego_actions": "".join(str(int(a)) for a in res.ego_actions[k, :length]),
            }
        )
    return Evaluation(planner.name, dataset, options, records)
