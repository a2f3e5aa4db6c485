"""The paper's metrics on hand-made episode records."""

from __future__ import annotations

import numpy as np
import pytest

from midas.evaluate import episode_metrics, mean_std, summarize


def test_episode_metrics_by_hand() -> None:
    # 2 successes (40, 60 steps), 1 collision (10 steps), 1 timeout (200 steps).
    outcome = np.array([1, 1, 2, 3])
    steps = np.array([40, 60, 10, 200])
    m = episode_metrics(outcome, steps)
    assert m == {"time_to_finish": 77.5, "collision": 25.0, "timeout": 25.0, "success": 50.0}
    assert np.isnan(episode_metrics(np.array([]), np.array([]))["success"])


def test_mean_and_sample_std_over_trials() -> None:
    trials = [
        {"time_to_finish": 60.0, "collision": 0.0, "timeout": 0.0, "success": 100.0},
        {"time_to_finish": 70.0, "collision": 2.0, "timeout": 0.0, "success": 98.0},
    ]
    m = mean_std(trials)
    assert m["time_to_finish"] == {"mean": 65.0, "std": pytest.approx(np.sqrt(50.0))}
    assert m["collision"]["mean"] == 1.0
    assert mean_std(trials[:1])["success"] == {"mean": 100.0, "std": 0.0}


def test_summarize_background_collisions() -> None:
    s = summarize(np.array([1, 2]), np.array([50, 20]), np.array([10, 30]), np.array([0, 4]))
    assert s["episodes"] == 2 and s["mean_agents"] == 20.0
    assert s["background_collisions_per_episode"] == 2.0
    assert s["background_collision_agent_pct"] == pytest.approx(10.0)
