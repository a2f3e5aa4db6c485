"""The paper's metrics: time-to-finish, collision, timeout and success rates, over trials."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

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
