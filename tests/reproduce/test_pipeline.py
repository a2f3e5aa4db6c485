"""The report's rows from per-episode job results: intervals over seeds and episodes."""

from __future__ import annotations

import numpy as np
import pytest

from midas.evaluate.stats import bootstrap_mean
from midas.reproduce import pipeline as P
from midas.sim import kernels as K


def _result(outcome_by_trial: list[list[int]], kinds: list[int], ikinds: list[int]) -> dict:
    """A run's result of one block "test": trial-major, as run_block writes it."""
    trials, episodes = len(outcome_by_trial), len(kinds)
    return {
        "blocks": ["influence", "test"],
        "block": np.full(trials * episodes, 1, np.int16),
        "trial": np.repeat(np.arange(trials), episodes).astype(np.int16),
        "kind": np.tile(kinds, trials).astype(np.int8),
        "intersection_kind": np.tile(ikinds, trials).astype(np.int8),
        "outcome": np.array(outcome_by_trial, np.int8).ravel(),
        "length": np.full(trials * episodes, 50, np.int64),
    }


def test_episode_values_average_the_trials_of_each_episode() -> None:
    S, C = K.SUCCESS, K.COLLISION
    result = _result([[S, C, S, S], [S, S, S, C]], kinds=[0, 0, 1, 1], ikinds=[0, 1, 0, 1])
    values, strata = P._episode_values(result, "test")
    assert values["collision"] == pytest.approx([0.0, 50.0, 0.0, 50.0])
    assert values["success"] == pytest.approx([100.0, 50.0, 100.0, 50.0])
    assert strata.tolist() == [0, 0, 1, 1]
    at, strata_at = P._episode_values(result, "test", kind=1)
    assert at["collision"] == pytest.approx([50.0, 50.0]) and strata_at.tolist() == [0, 1]


def test_a_models_row_resamples_its_seeds_and_episodes() -> None:
    S, C = K.SUCCESS, K.COLLISION
    rng = np.random.default_rng(0)
    runs = {
        f"run/midas-{seed}/noise=0": _result(
            [list(np.where(rng.random(40) < 0.1, C, S))], kinds=[0] * 20 + [1] * 20, ikinds=[0] * 40
        )
        for seed in range(3)
    }
    policies = [P.Policy("midas", seed, f"pretrained:midas/{seed}") for seed in range(3)]
    row = P._row(policies, runs, "run/{label}/noise=0", "test")
    assert row is not None and row["runs"] == 3
    stacked = np.stack([P._episode_values(r, "test")[0]["collision"] for r in runs.values()])
    expected = bootstrap_mean(stacked, [0] * 20 + [1] * 20)
    assert row["collision"]["interval"] == [round(expected.low, 4), round(expected.high, 4)]
    assert row["collision"]["mean"] == pytest.approx(stacked.mean())
