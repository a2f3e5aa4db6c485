"""The bootstrap intervals against closed forms and constructed data."""

from __future__ import annotations

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.evaluate.stats import (
    Comparison,
    Interval,
    bootstrap_mean,
    bootstrap_means,
    bootstrap_ratio,
    compare,
    compare_ratios,
    probability_of_improvement,
)


def test_a_binomial_rate_matches_its_normal_interval() -> None:
    n, p = 2000, 0.3
    outcomes = np.zeros(n)
    outcomes[: int(n * p)] = 1.0
    ci = bootstrap_mean(outcomes, resamples=4000, seed=1)
    half = 1.959964 * np.sqrt(p * (1 - p) / n)  # 0.0201
    assert ci.estimate == pytest.approx(p)
    assert ci.low == pytest.approx(p - half, abs=0.003)
    assert ci.high == pytest.approx(p + half, abs=0.003)
    assert ci.level == 0.95


def test_a_90_percent_interval_is_narrower() -> None:
    outcomes = (np.arange(1000) % 10 == 0).astype(float)
    wide = bootstrap_mean(outcomes, resamples=3000, seed=0)
    narrow = bootstrap_mean(outcomes, resamples=3000, seed=0, level=0.9)
    half90 = 1.644854 * np.sqrt(0.1 * 0.9 / 1000)
    assert narrow.high - narrow.low == pytest.approx(2 * half90, rel=0.12)
    assert narrow.high - narrow.low < wide.high - wide.low


def test_strata_keep_their_sizes() -> None:
    # stratum "a" always 1, stratum "b" always 0: every stratified replicate has mean 1/4
    values = np.array([1.0] * 5 + [0.0] * 15)
    strata = ["a"] * 5 + ["b"] * 15
    assert bootstrap_mean(values, strata) == Interval(0.25, 0.25, 0.25)
    unstratified = bootstrap_mean(values)
    assert unstratified.low < 0.25 < unstratified.high


def test_runs_are_resampled() -> None:
    # two runs, constant 0 and constant 1: replicate means are 0, 1/2, 1 with 1/4, 1/2, 1/4
    values = np.array([[0.0] * 50, [1.0] * 50])
    ci = bootstrap_mean(values, resamples=4000, seed=3)
    assert (ci.estimate, ci.low, ci.high) == (0.5, 0.0, 1.0)
    assert bootstrap_mean(values, resamples=4000, seed=3, level=0.4) == Interval(0.5, 0.5, 0.5, 0.4)


def test_same_seed_same_interval_other_seed_other_draws() -> None:
    values = np.random.default_rng(0).random((4, 300))
    assert bootstrap_mean(values, seed=7) == bootstrap_mean(values, seed=7)
    assert bootstrap_mean(values, seed=7) != bootstrap_mean(values, seed=8)


def test_identical_planners_are_even() -> None:
    values = np.random.default_rng(1).integers(0, 2, (4, 500)).astype(float)
    c = compare(values, values.copy())
    assert (c.difference.estimate, c.probability.estimate) == (0.0, 0.5)
    assert c.difference.low < 0 < c.difference.high  # runs are drawn apart for each planner
    assert c.probability.low < 0.5 < c.probability.high
    assert c.verdict("lower") == "not resolved"
    one = compare(values[:1], values[:1].copy())  # one run each: every replicate is even
    assert (one.difference, one.probability) == (Interval(0.0, 0.0, 0.0), Interval(0.5, 0.5, 0.5))


def test_a_clear_difference_is_resolved_and_an_unclear_one_is_not() -> None:
    rng = np.random.default_rng(2)
    y = (rng.random((4, 2000)) < 0.05).astype(float)  # Y collides in about 5 % of the runs
    x = y.copy()
    x[:, :400] = 0.0  # X never in the first 400 episodes: about 1 point fewer
    clear = compare(x, y)
    assert clear.difference.high < 0
    assert clear.verdict("lower") == "X" and clear.verdict("higher") == "Y"
    assert clear.probability.estimate < 0.5
    close = y.copy()
    close[0, np.flatnonzero(close[0])[:1]] = 0.0  # one collision fewer in one run
    unclear = compare(close, y)
    assert unclear.verdict("lower") == "not resolved"
    assert unclear.difference.contains(0.0)


def test_probability_of_improvement_counts_pairs() -> None:
    assert probability_of_improvement([3, 4], [1, 2]) == 1.0
    assert probability_of_improvement([1, 2], [3, 4]) == 0.0
    assert probability_of_improvement([1, 3], [2, 2]) == 0.5
    assert probability_of_improvement([2], [2]) == 0.5
    assert probability_of_improvement([1, 2, 3], [2]) == pytest.approx(0.5)


def test_paired_episodes_shrink_the_interval() -> None:
    # the same hard episodes are hard for both: pairing cancels the episode-to-episode spread
    hardness = np.random.default_rng(4).random((1, 1000))
    paired = compare(hardness - 0.01, hardness)
    assert paired.difference.low == pytest.approx(-0.01)
    assert paired.difference.high == pytest.approx(-0.01)
    alone = bootstrap_mean(hardness)
    assert alone.high - alone.low > 0.03


def test_bad_input_is_refused() -> None:
    with pytest.raises(ConfigError, match="at least one"):
        bootstrap_mean([])
    with pytest.raises(ConfigError, match="finite"):
        bootstrap_mean([0.0, float("nan")])
    with pytest.raises(ConfigError, match="one label per episode"):
        bootstrap_mean([0.0, 1.0], strata=["a"])
    with pytest.raises(ConfigError, match="same episodes"):
        compare(np.zeros((2, 3)), np.zeros((2, 4)))
    with pytest.raises(ConfigError, match="level"):
        bootstrap_mean([0.0, 1.0], level=1.0)
    with pytest.raises(ConfigError, match="resamples"):
        bootstrap_mean([0.0, 1.0], resamples=0)


def test_interval_helpers() -> None:
    ci = Interval(0.01, 0.005, 0.02)
    assert ci.scaled(100) == Interval(1.0, 0.5, 2.0)
    assert ci.as_dict(3) == {"estimate": 0.01, "low": 0.005, "high": 0.02, "level": 0.95}
    assert Comparison(Interval(0.1, 0.05, 0.2), Interval(0.9, 0.8, 1.0)).verdict("higher") == "X"


def test_metrics_resampled_together_equal_each_alone() -> None:
    rng = np.random.default_rng(5)
    stack = rng.random((3, 4, 200))
    strata = np.arange(200) % 3
    together = bootstrap_means(stack, strata, seed=2)
    assert together == [bootstrap_mean(m, strata, seed=2) for m in stack]
    with pytest.raises(ConfigError, match="metrics, runs, episodes"):
        bootstrap_means(stack[0])


def test_a_ratio_with_unit_denominators_is_the_mean() -> None:
    rng = np.random.default_rng(6)
    x, y = rng.random((4, 300)), rng.random((3, 300))
    strata = np.arange(300) % 4
    ones_x, ones_y = np.ones_like(x), np.ones_like(y)
    mean = bootstrap_mean(x, strata, seed=3)
    ratio = bootstrap_ratio(x, ones_x, strata, seed=3)
    assert ratio.estimate == pytest.approx(mean.estimate)
    assert (ratio.low, ratio.high) == pytest.approx((mean.low, mean.high))
    difference = compare_ratios((x, ones_x), (y, ones_y), strata, seed=3)
    assert difference.low == pytest.approx(compare(x, y, strata, seed=3).difference.low)
    assert difference.high == pytest.approx(compare(x, y, strata, seed=3).difference.high)


def test_a_ratio_pools_the_steps_of_its_episodes() -> None:
    # two episodes: one went 1 of 1 steps, the other 0 of 3: the pooled rate is 1/4, not 1/2
    ci = bootstrap_ratio([[1.0, 0.0]], [[1.0, 3.0]], resamples=500)
    assert ci.estimate == pytest.approx(0.25)
    # the only replicates are {e1,e1} 1.0, {e1,e2} 0.25, {e2,e2} 0.0: the interval spans them
    assert ci.low == 0.0 and ci.high == 1.0
    # a clustered binomial rate: 400 episodes of 5 steps each, all steps of an episode alike
    went = (np.arange(400) % 4 == 0) * 5.0
    ci = bootstrap_ratio(went[None], np.full((1, 400), 5.0), resamples=4000, seed=1)
    half = 1.959964 * np.sqrt(0.25 * 0.75 / 400)  # episodes, not steps, are the samples
    assert (ci.low, ci.high) == pytest.approx((0.25 - half, 0.25 + half), abs=0.006)


def test_a_ratio_refuses_what_has_no_denominator() -> None:
    with pytest.raises(ConfigError, match="one shape"):
        bootstrap_ratio(np.zeros((1, 3)), np.ones((1, 4)))
    with pytest.raises(ConfigError, match="positive sum"):
        bootstrap_ratio(np.zeros((2, 3)), np.array([[1.0, 1, 1], [0, 0, 0]]))
    with pytest.raises(ConfigError, match="same episodes"):
        compare_ratios((np.zeros((1, 3)), np.ones((1, 3))), (np.zeros((1, 4)), np.ones((1, 4))))


def test_two_statistics_of_the_same_runs_draw_their_runs_together() -> None:
    # run 0 scores 0 and run 1 scores 1 in both halves: drawn together, the difference is 0
    values = np.array([[0.0] * 50, [1.0] * 50])
    ones = np.ones_like(values)
    first, second = np.r_[np.ones(25), np.zeros(25)], np.r_[np.zeros(25), np.ones(25)]
    together = compare_ratios(
        (values * first, ones * first), (values * second, ones * second), same_runs=True
    )
    assert together.low == together.high == 0.0
    apart = compare_ratios((values * first, ones * first), (values * second, ones * second))
    assert apart.high - apart.low > 0.5
    with pytest.raises(ConfigError, match="as many runs"):
        compare_ratios((values, ones), (values[:1], ones[:1]), same_runs=True)
