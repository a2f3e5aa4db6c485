"""The experiments' computations on small hand-made records with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from midas.reproduce import experiments as X


def test_influence_curve_of_a_planner_that_always_goes_or_never_goes() -> None:
    shift = np.array([-10, -10, 0, 5])
    length = np.array([30, 20, 25, 40])
    always = X.influence_curve(shift, length, length, dt=0.1)
    never = X.influence_curve(shift, np.zeros(4), length, dt=0.1)
    assert always["precedes_s"] == [-0.5, 0.0, 1.0]  # the agent precedes by −shift·dt
    assert always["go_pct"] == [100.0, 100.0, 100.0]
    assert never["go_pct"] == [0.0, 0.0, 0.0]
    # Per shift, the go steps over all its steps: (15 + 5) / (30 + 20) at shift −10.
    half = X.influence_curve(shift, np.array([15, 5, 25, 0]), length, dt=0.1)
    assert half["go_pct"] == [0.0, 100.0, 40.0]


def test_influence_regions_are_the_papers() -> None:
    x = np.array([-0.5, -0.2, 0.0, 0.2, 0.3, 1.0, 1.5, 1.6, 3.0])
    masks = X.influence_region_masks(x)
    assert masks["ambiguous"].tolist() == [
        False,
        True,
        True,
        True,
        False,
        False,
        False,
        False,
        False,
    ]
    assert masks["agent first"].tolist() == [
        False,
        False,
        False,
        False,
        True,
        True,
        True,
        False,
        False,
    ]
    assert masks["site clear"].tolist() == [False] * 7 + [True, True]
    curve = {"precedes_s": x.tolist(), "go_pct": [50, 90, 100, 80, 10, 20, 30, 70, 90]}
    regions = X.influence_regions(curve)
    assert regions == {"ambiguous": 90.0, "agent first": 20.0, "site clear": 80.0}


def test_agreement_of_the_oracle_with_itself_is_complete() -> None:
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 2, 200)
    tau = rng.uniform(0, 4, 200)
    tau[:20] = np.inf
    same = X.agreement(tau, actions, actions)
    assert all(p == 100.0 for p in same["agree_pct"])
    assert same["steps"][-1] == 200  # the last threshold is every step
    assert same["steps"] == sorted(same["steps"])
    opposite = X.agreement(tau, actions, 1 - actions)
    assert all(p == 0.0 for p in opposite["agree_pct"])
    # By hand: two steps below 1 s, one agrees.
    by_hand = X.agreement([0.5, 0.8, 2.5], [1, 0, 1], [1, 1, 0], thresholds=(1.0, math.inf))
    assert by_hand["steps"] == [2, 3]
    assert by_hand["agree_pct"] == pytest.approx([50.0, 100 / 3])
    empty = X.agreement([2.5], [1], [1], thresholds=(1.0,))
    assert math.isnan(empty["agree_pct"][0]) and empty["steps"] == [0]


def test_go_by_ttc_bins_with_the_open_last_bin() -> None:
    ttc = np.array([0.1, 0.2, 0.6, 1.9, 5.0, np.inf])
    action = np.array([0, 1, 1, 1, 0, 1])
    out = X.go_by_ttc(ttc, action, edges=(0.0, 0.5, 2.0, np.inf))
    assert out["steps"] == [2, 2, 2]
    assert out["go_pct"] == [50.0, 100.0, 50.0]
    assert out["lower"] == [0.0, 0.5, 2.0] and out["upper"][-1] == math.inf


def test_reward_by_agents_groups_the_crowded_steps_together() -> None:
    in_range = np.array([0, 0, 0, 1, 7, 9])
    reward = np.array([1.0, 2.0, 3.0, -1.0, -5.0, -7.0])
    out = X.reward_by_agents(in_range, reward, largest=6)
    assert set(out) == {"0", "1", "6+"}
    assert out["0"]["median"] == 2.0 and out["0"]["mean"] == 2.0 and out["0"]["steps"] == 3
    assert out["6+"]["mean"] == -6.0 and out["6+"]["steps"] == 2
    assert out["0"]["q1"] == pytest.approx(1.5) and out["0"]["q3"] == pytest.approx(2.5)


def test_rows_over_seeds_and_over_trials() -> None:
    def result(success: float) -> dict[str, dict[str, float]]:
        return {
            m: {"mean": v, "std": 0.0}
            for m, v in zip(X.METRICS, (60.0, 100 - success, 0.0, success), strict=True)
        }

    row = X.over_runs([result(90.0), result(94.0)])
    assert row["runs"] == 2
    assert row["success"]["mean"] == 92.0
    assert row["success"]["std"] == pytest.approx(np.std([90, 94], ddof=1))
    assert row["success"]["values"] == [90.0, 94.0]
    assert X.over_runs([result(90.0)])["success"]["std"] == 0.0


def test_illustrations_pick_a_following_and_a_left_turn_episode_by_disagreement() -> None:
    # 5 episodes; the Oracle always stops, the model goes except where marked 0.
    episode = np.array([0, 0, 1, 1, 1, 2, 2, 3, 3, 3, 4])
    tau = np.array([1.0, 1.0, 1.0, 1.0, 3.0, 0.5, 0.5, 1.0, 1.0, 1.0, 1.0])
    gap = np.array([5.0, 5.0, 5.0, 50.0, 5.0, np.inf, np.inf, 8.0, 8.0, 20.0, 1.0])
    oracle = np.zeros(11, np.int8)
    model = np.array([1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1], np.int8)
    kinds = ["generic", "interaction", "interaction", "interaction", "interaction"]
    left = [True, False, True, True, False]
    picks = X.illustrative_episodes(episode, tau, gap, oracle, model, kinds, left, 10.0)
    # Following steps (disagreeing, τ₁₀ < 2 s, a car ahead within 10 m): episode 0: 2 (generic,
    # so last), 1: 1 (the 50 m and τ = 3 s steps do not count), 3: 2, 4: 1 → episode 3.
    assert picks["car-following"] == 3
    # Left turns: 0 (generic), 2 (2 steps), 3 (taken) → episode 2.
    assert picks["left-turn"] == 2
    # No disagreement at all: nothing to draw.
    none = X.illustrative_episodes(episode, tau, gap, oracle, oracle, kinds, left, 10.0)
    assert none == {"car-following": None, "left-turn": None}
    # Only generic episodes qualify: they are taken.
    only = X.illustrative_episodes(episode, tau, gap, oracle, model, ["generic"] * 5, left, 10.0)
    assert only == {"car-following": 0, "left-turn": 3}  # ties by index; 3 has 3 steps
    with pytest.raises(ValueError, match="left_turn"):
        X.illustrative_episodes(episode, tau, gap, oracle, model, kinds, left[:2], 10.0)


def test_illustration_steps_span_the_disagreement_with_a_margin() -> None:
    t = np.arange(40)
    tau = np.full(40, 1.0)
    oracle = np.zeros(40, np.int8)
    model = np.zeros(40, np.int8)
    model[[12, 20]] = 1
    assert X.illustration_steps(t, tau, oracle, model) == [7, 16, 25]
    model[:] = 0
    model[[1, 38]] = 1  # the margin stops at the episode's ends
    assert X.illustration_steps(t, tau, oracle, model) == [0, 20, 39]
    tau[[1, 38]] = 5.0  # not highly interactive: no disagreement, the whole episode is spread
    assert X.illustration_steps(t, tau, oracle, model) == [0, 20, 39]


def test_mean_and_std_over_runs_skip_the_missing_points() -> None:
    from midas.viz.curves import mean_std_over_runs

    mean, std = mean_std_over_runs([[1.0, np.nan, np.nan, 4.0], [3.0, 5.0, np.nan, 4.0]])
    assert mean[0] == 2.0 and mean[1] == 5.0 and math.isnan(mean[2]) and mean[3] == 4.0
    assert std[0] == pytest.approx(np.std([1, 3], ddof=1)) and std[1] == 0.0
    assert math.isnan(std[2]) and std[3] == 0.0
