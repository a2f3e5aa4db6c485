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
    # Per shift, the mean of its episodes' go %: (15/30 + 5/20) / 2 at shift −10.
    half = X.influence_curve(shift, np.array([15, 5, 25, 0]), length, dt=0.1)
    assert half["go_pct"] == [0.0, 100.0, 37.5]
    assert half["episodes"] == [1, 1, 2]
    # An episode without a step (an empty window) is left out; a shift with none is NaN.
    empty = X.influence_curve(shift, np.array([15, 0, 25, 0]), np.array([30, 0, 25, 0]), 0.1)
    assert empty["go_pct"][1:] == [100.0, 50.0] and math.isnan(empty["go_pct"][0])
    assert empty["episodes"] == [0, 1, 1]


def test_the_interaction_window_runs_from_the_agent_or_its_latest_step_to_the_site() -> None:
    # Episode 0: the agent comes into range at step 2 (before the window's latest opening, 4);
    # the ego reaches the site (s = 10) at step 5. Episode 1: the agent never comes into range:
    # the window opens at step 3. Episode 2: the ego never moves: to the episode's end.
    episode = np.array([0] * 7 + [1] * 6 + [2] * 4)
    t = np.r_[np.arange(7), np.arange(6), np.arange(4)]
    in_range = np.array([0, 0, 1, 0, 1, 1, 1] + [0] * 6 + [0] * 4)
    ego_s = np.array([0, 2, 4, 6, 8, 10, 12, 0, 2, 4, 6, 8, 10, 0, 0, 0, 0], float)
    window = X.interaction_window(episode, t, in_range, ego_s, [4, 3, 1], [10.0, 10.0, 10.0])
    first = [False, False, True, True, True, False, False]
    second = [False, False, False, True, True, False]
    third = [False, True, True, True]
    assert window.tolist() == first + second + third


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
    # The paper's whiskers (0.5th, 99.5th percentiles) by default; others when asked.
    assert out["0"]["whisker_low"] == pytest.approx(1.01)
    assert out["0"]["whisker_high"] == pytest.approx(2.99)
    wide = X.reward_by_agents(in_range, reward, largest=6, whiskers=(5.0, 95.0))
    assert wide["0"]["whisker_low"] == pytest.approx(1.1)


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


def test_illustration_steps_are_a_sequence_around_the_decisive_moment() -> None:
    t = np.arange(60)
    tau = np.full(60, 1.0)
    oracle = np.zeros(60, np.int8)
    model = np.zeros(60, np.int8)
    model[[22, 30]] = 1  # the first disagreement, at step 22, is the decisive moment
    assert X.illustration_steps(t, tau, oracle, model) == [12, 17, 22, 27, 32, 37]
    model[:] = 0
    model[[3, 50]] = 1  # near the start: the sequence begins with the episode
    assert X.illustration_steps(t, tau, oracle, model) == [0, 5, 10, 15, 20, 25]
    model[:] = 0
    model[57] = 1  # near the end: it ends with the episode
    assert X.illustration_steps(t, tau, oracle, model) == [34, 39, 44, 49, 54, 59]
    tau[57] = 5.0  # not highly interactive: no decisive moment, from the episode's start
    assert X.illustration_steps(t, tau, oracle, model) == [0, 5, 10, 15, 20, 25]
    # an episode shorter than the sequence: the frames closer together; fewer steps than
    # frames: the last one repeated
    short = X.illustration_steps(np.arange(12), np.ones(12), np.zeros(12), np.ones(12))
    assert short == [0, 2, 4, 6, 8, 10]
    tiny = X.illustration_steps(np.arange(4), np.ones(4), np.zeros(4), np.ones(4))
    assert tiny == [0, 1, 2, 3, 3, 3]


def test_mean_and_std_over_runs_skip_the_missing_points() -> None:
    from midas.viz.curves import mean_std_over_runs

    mean, std = mean_std_over_runs([[1.0, np.nan, np.nan, 4.0], [3.0, 5.0, np.nan, 4.0]])
    assert mean[0] == 2.0 and mean[1] == 5.0 and math.isnan(mean[2]) and mean[3] == 4.0
    assert std[0] == pytest.approx(np.std([1, 3], ddof=1)) and std[1] == 0.0
    assert math.isnan(std[2]) and std[3] == 0.0
