"""The paper's metrics: time-to-finish, collision, timeout and success rates, over trials."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from midas.errors import ConfigError
from midas.evaluate.stats import Interval, bootstrap_means
from midas.sim import kernels as K

METRICS: tuple[str, ...] = ("time_to_finish", "collision", "timeout", "success")


def episode_metrics(outcome: NDArray[np.integer], steps: NDArray[np.integer]) -> dict[str, float]:
    """Metrics of one set of episodes: mean episode length over all episodes (steps) and the
    percentages of episodes that end in collision, timeout and success (they add up to 100)."""
    if len(outcome) == 0:
        return {name: float("nan") for name in METRICS}
    return {
        "time_to_finish": float(np.mean(steps)),
        "collision": 100.0 * float(np.mean(outcome == K.COLLISION)),
        "timeout": 100.0 * float(np.mean(outcome == K.TIMEOUT)),
        "success": 100.0 * float(np.mean(outcome == K.SUCCESS)),
    }


def per_episode_metrics(outcome: ArrayLike, steps: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """Each metric per episode over its trials: (K, E) outcomes and lengths (trial k of episode
    e) → (E,) arrays: a rate as the percentage of the episode's trials with that outcome, the
    time-to-finish as its mean length in steps. The trials of an episode repeat it with other
    noise draws: this is the unit the intervals resample."""
    out = np.asarray(outcome)
    length = np.asarray(steps, dtype=np.float64)
    if out.ndim != 2 or out.shape != length.shape or out.shape[0] == 0:
        raise ConfigError(
            f"expected (trials ≥ 1, episodes) outcomes and lengths of one shape, got {out.shape} "
            f"and {length.shape}"
        )
    return {
        "time_to_finish": length.mean(axis=0),
        "collision": 100.0 * (out == K.COLLISION).mean(axis=0),
        "timeout": 100.0 * (out == K.TIMEOUT).mean(axis=0),
        "success": 100.0 * (out == K.SUCCESS).mean(axis=0),
    }


def metric_intervals(
    values: Mapping[str, ArrayLike], strata: ArrayLike | None = None
) -> dict[str, Interval]:
    """The 95 % bootstrap interval of each metric from its (E,) or (runs, E) per-episode values
    (:func:`per_episode_metrics`, stacked over a model's seeds), episodes stratified by
    ``strata`` (:func:`midas.evaluate.stats.bootstrap_mean`)."""
    stack = [np.asarray(values[name], dtype=np.float64) for name in METRICS]
    found = bootstrap_means(np.stack([v if v.ndim == 2 else v[None] for v in stack]), strata)
    return dict(zip(METRICS, found, strict=True))


def with_intervals(
    metrics: Mapping[str, dict[str, Any]], intervals: Mapping[str, Interval]
) -> dict[str, Any]:
    """``metrics`` (metric → {"mean", "std", ...}) with each metric's ``"interval": [low,
    high]`` added, rounded to 4 digits; other keys kept."""
    out = dict(metrics)
    for name, ci in intervals.items():
        out[name] = {**metrics[name], "interval": [round(ci.low, 4), round(ci.high, 4)]}
    return out


def mean_std(per_trial: Sequence[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Mean and standard deviation of each metric over trials (sample std, 0 for one trial)."""
    out: dict[str, dict[str, float]] = {}
    for name in METRICS:
        values = np.array([t[name] for t in per_trial], dtype=np.float64)
        std = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
        out[name] = {"mean": float(np.mean(values)), "std": std}
    return out


def summarize(
    outcome: NDArray[np.integer],
    steps: NDArray[np.integer],
    num_agents: NDArray[np.integer],
    bg_collisions: NDArray[np.integer],
) -> dict[str, Any]:
    """Metrics of one run plus the agent count and the background collisions."""
    agents = int(np.sum(num_agents))
    return {
        "episodes": len(outcome),
        **episode_metrics(outcome, steps),
        "mean_agents": float(np.mean(num_agents)),
        "background_collisions_per_episode": float(np.mean(bg_collisions)),
        "background_collision_agent_pct": (
            100.0 * float(np.sum(bg_collisions)) / agents if agents else 0.0
        ),
    }
