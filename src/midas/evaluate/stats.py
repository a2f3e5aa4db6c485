"""Interval estimates of rates and of differences between planners, as deep RL now reports them
(Agarwal et al., NeurIPS 2021, "Deep RL at the edge of the statistical precipice").

The data of one planner is a (S, E) array: S runs (training seeds; one for a rule-based
planner) × E episodes, each entry an episode's value averaged over its trials (for a rate, the
share of the trials with that outcome, in [0, 1]). A trial repeats an episode with other noise
draws, so the trials of one episode are not independent samples: the bootstrap resamples runs
and, within each run, episodes, never trials.

:func:`bootstrap_mean` is the stratified two-level percentile bootstrap: each replicate draws S
runs with replacement, then for each drawn run the episodes with replacement within each stratum
(a data set, or an episode kind inside one), so every replicate keeps each stratum's size.
:func:`compare` resamples two planners' runs independently and their episodes jointly (both
drove the same episodes: a paired design), and gives the difference of their means and the
probability of improvement P(X > Y), the share of run pairs (i, j) in which run i of X scores
above run j of Y (ties count a half; rliable's statistic, here over one task), each with its
interval.

Percentile intervals of a rate that is 0 in every run and episode are the point 0: the
bootstrap cannot see what the data never shows (0 collisions in 2,000 runs has a Clopper-Pearson
upper bound of 0.18 %). Every draw comes from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from midas.errors import ConfigError
from midas.validate import require_int, require_number

#: Bootstrap replicates unless told otherwise.
RESAMPLES = 2000
#: Replicates drawn at once (bounds the memory of one draw to about 8·chunk·S·E bytes).
_CHUNK = 64


@dataclass(frozen=True)
class Interval:
    """An estimate with its percentile interval.

    Attributes:
        estimate: The statistic on the data itself.
        low: The ``(1 − level) / 2`` quantile of the bootstrap replicates.
        high: The ``(1 + level) / 2`` quantile.
        level: The interval's coverage (0.95: a 95 % interval).
    """

    estimate: float
    low: float
    high: float
    level: float = 0.95

    def scaled(self, factor: float) -> Interval:
        """The same interval in other units (e.g. ×100 for percent)."""
        return Interval(self.estimate * factor, self.low * factor, self.high * factor, self.level)

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in [low, high]."""
        return self.low <= value <= self.high

    def as_dict(self, digits: int = 4) -> dict[str, float]:
        """``{"estimate", "low", "high", "level"}``, rounded, for JSON."""
        return {
            "estimate": round(self.estimate, digits),
            "low": round(self.low, digits),
            "high": round(self.high, digits),
            "level": self.level,
        }


@dataclass(frozen=True)
class Comparison:
    """Planner X against planner Y on one metric (see :func:`compare`).

    Attributes:
        difference: mean(X) − mean(Y), with its interval.
        probability: P(X > Y) over run pairs, with its interval (0.5: neither is ahead).
    """

    difference: Interval
    probability: Interval

    def verdict(self, better: Literal["higher", "lower"]) -> Literal["X", "Y", "not resolved"]:
        """Which planner is better when ``better`` values are better: the one ahead where the
        difference's interval excludes 0, else "not resolved"."""
        if self.difference.low > 0:
            return "X" if better == "higher" else "Y"
        if self.difference.high < 0:
            return "Y" if better == "higher" else "X"
        return "not resolved"


def _values(name: str, values: ArrayLike) -> NDArray[np.float64]:
    data = np.asarray(values, dtype=np.float64)
    if data.ndim == 1:
        data = data[None, :]
    if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] == 0:
        raise ConfigError(
            f"{name}: expected a (runs, episodes) array with at least one of each, "
            f"got shape {np.shape(values)}"
        )
    if not np.isfinite(data).all():
        raise ConfigError(f"{name}: every value must be finite (a NaN or inf is a missing result)")
    return data


def _strata(strata: ArrayLike | None, episodes: int) -> list[NDArray[np.intp]]:
    if strata is None:
        return [np.arange(episodes)]
    labels = np.asarray(strata)
    if labels.shape != (episodes,):
        raise ConfigError(
            f"strata: expected one label per episode ({episodes}), got shape {labels.shape}"
        )
    return [np.flatnonzero(labels == label) for label in np.unique(labels)]


def _check(level: float, resamples: int) -> None:
    require_number("level", level, 0.0, 1.0)
    if not 0.0 < level < 1.0:
        raise ConfigError(f"level must lie strictly between 0 and 1, got {level}")
    require_int("resamples", resamples, 1, 10_000_000)


def _episode_draws(
    rng: np.random.Generator, groups: list[NDArray[np.intp]], shape: tuple[int, int]
) -> NDArray[np.intp]:
    """(r, S, E) episode indices: each stratum's episodes drawn with replacement, its size kept."""
    return np.concatenate(
        [idx[rng.integers(0, len(idx), (*shape, len(idx)))] for idx in groups], axis=2
    )


def _run_means(
    data: NDArray[np.float64], runs: NDArray[np.intp], episodes: NDArray[np.intp]
) -> NDArray[np.float64]:
    """(r, S) the mean of each drawn run over its drawn episodes."""
    return np.asarray(data[runs[:, :, None], episodes].mean(axis=2), dtype=np.float64)


def _chunks(resamples: int) -> Iterator[int]:
    done = 0
    while done < resamples:
        r = min(_CHUNK, resamples - done)
        yield r
        done += r


def _interval(estimate: float, replicates: NDArray[np.float64], level: float) -> Interval:
    low, high = np.quantile(replicates, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return Interval(float(estimate), float(low), float(high), level)


def bootstrap_mean(
    values: ArrayLike,
    strata: ArrayLike | None = None,
    *,
    resamples: int = RESAMPLES,
    level: float = 0.95,
    seed: int = 0,
) -> Interval:
    """The mean of ``values`` ((S, E) runs × episodes, or (E,) for one run) with its stratified
    two-level bootstrap interval; ``strata`` (E,) labels the episodes' strata (None: one)."""
    data = _values("values", values)
    (interval,) = bootstrap_means(data[None], strata, resamples=resamples, level=level, seed=seed)
    return interval


def bootstrap_means(
    values: ArrayLike,
    strata: ArrayLike | None = None,
    *,
    resamples: int = RESAMPLES,
    level: float = 0.95,
    seed: int = 0,
) -> list[Interval]:
    """:func:`bootstrap_mean` of M metrics of the same runs and episodes at once, ``values``
    (M, S, E), every metric resampled with the same draws (so each equals its own
    :func:`bootstrap_mean`, at a quarter of the cost for four)."""
    stack = np.asarray(values, dtype=np.float64)
    if stack.ndim != 3:
        raise ConfigError(f"values: expected (metrics, runs, episodes), got shape {stack.shape}")
    data = [_values("values", m) for m in stack]
    _check(level, resamples)
    S, E = data[0].shape
    groups = _strata(strata, E)
    rng = np.random.default_rng(seed)
    replicates: list[list[NDArray[np.float64]]] = [[] for _ in data]
    for r in _chunks(resamples):
        runs = rng.integers(0, S, (r, S)) if S > 1 else np.zeros((r, 1), np.intp)
        episodes = _episode_draws(rng, groups, (r, S))
        for m, metric in enumerate(data):
            replicates[m].append(_run_means(metric, runs, episodes).mean(1))
    return [
        _interval(float(metric.mean()), np.concatenate(reps), level)
        for metric, reps in zip(data, replicates, strict=True)
    ]


def probability_of_improvement(x_runs: ArrayLike, y_runs: ArrayLike) -> float:
    """P(X > Y): the share of pairs (i, j) with x_i > y_j, ties counting a half (the
    Mann-Whitney U statistic over Sx·Sy pairs)."""
    x = np.asarray(x_runs, dtype=np.float64)[..., :, None]
    y = np.asarray(y_runs, dtype=np.float64)[..., None, :]
    return float(np.mean((x > y) + 0.5 * (x == y)))


def _pairwise_improvement(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """(r,) P(X > Y) of each replicate from (r, Sx) and (r, Sy) run means."""
    a, b = x[:, :, None], y[:, None, :]
    return np.asarray(((a > b) + 0.5 * (a == b)).mean(axis=(1, 2)), dtype=np.float64)


def compare(
    x_values: ArrayLike,
    y_values: ArrayLike,
    strata: ArrayLike | None = None,
    *,
    resamples: int = RESAMPLES,
    level: float = 0.95,
    seed: int = 0,
) -> Comparison:
    """Planner X against planner Y over the same E episodes: ``x_values`` (Sx, E) and
    ``y_values`` (Sy, E), column e the same episode in both; runs resampled apart, episodes
    together (one draw of episode indices per replicate and run slot)."""
    x = _values("x_values", x_values)
    y = _values("y_values", y_values)
    if x.shape[1] != y.shape[1]:
        raise ConfigError(
            f"compare: both planners must have driven the same episodes, got {x.shape[1]} "
            f"and {y.shape[1]}"
        )
    _check(level, resamples)
    (Sx, E), Sy = x.shape, y.shape[0]
    groups = _strata(strata, E)
    rng = np.random.default_rng(seed)
    slots = max(Sx, Sy)
    differences, improvements = [], []
    for r in _chunks(resamples):
        episodes = _episode_draws(rng, groups, (r, slots))
        runs_x = rng.integers(0, Sx, (r, Sx)) if Sx > 1 else np.zeros((r, 1), np.intp)
        runs_y = rng.integers(0, Sy, (r, Sy)) if Sy > 1 else np.zeros((r, 1), np.intp)
        mx = _run_means(x, runs_x, episodes[:, :Sx])
        my = _run_means(y, runs_y, episodes[:, :Sy])
        differences.append(mx.mean(1) - my.mean(1))
        improvements.append(_pairwise_improvement(mx, my))
    estimate = float(x.mean() - y.mean())
    return Comparison(
        difference=_interval(estimate, np.concatenate(differences), level),
        probability=_interval(
            probability_of_improvement(x.mean(1), y.mean(1)), np.concatenate(improvements), level
        ),
    )


def _ratio_data(
    numerators: ArrayLike, denominators: ArrayLike, name: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    num = _values(f"{name} numerators", numerators)
    den = _values(f"{name} denominators", denominators)
    if num.shape != den.shape:
        raise ConfigError(
            f"{name}: numerators {num.shape} and denominators {den.shape} must have one shape"
        )
    if (den < 0).any() or (den.sum(axis=1) <= 0).any():
        raise ConfigError(f"{name}: denominators must be ≥ 0 with a positive sum in every run")
    return num, den


def _run_ratios(
    num: NDArray[np.float64],
    den: NDArray[np.float64],
    runs: NDArray[np.intp],
    episodes: NDArray[np.intp],
) -> NDArray[np.float64]:
    """(r, S) each drawn run's Σ numerators / Σ denominators over its drawn episodes (NaN where
    the drawn episodes have no denominator)."""
    top = num[runs[:, :, None], episodes].sum(axis=2)
    bottom = den[runs[:, :, None], episodes].sum(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(np.where(bottom > 0, top / bottom, np.nan), dtype=np.float64)


def _mean_of_defined(ratios: NDArray[np.float64]) -> NDArray[np.float64]:
    """(r,) the mean over each replicate's runs whose ratio is defined (NaN where none is)."""
    defined = np.isfinite(ratios)
    n = defined.sum(axis=1)
    total = np.where(defined, ratios, 0.0).sum(axis=1)
    return np.asarray(np.where(n > 0, total / np.maximum(n, 1), np.nan), np.float64)


def _ratio_interval(estimate: float, replicates: NDArray[np.float64], level: float) -> Interval:
    """:func:`_interval` over the replicates whose drawn episodes had a denominator."""
    kept = replicates[np.isfinite(replicates)]
    if kept.size == 0:
        raise ConfigError("every bootstrap replicate drew episodes without a denominator")
    return _interval(estimate, kept, level)


def bootstrap_ratio(
    numerators: ArrayLike,
    denominators: ArrayLike,
    strata: ArrayLike | None = None,
    *,
    resamples: int = RESAMPLES,
    level: float = 0.95,
    seed: int = 0,
) -> Interval:
    """A pooled ratio per run, averaged over the runs, with its stratified two-level bootstrap
    interval: ``numerators`` and ``denominators`` are (S, E) per-episode sums (e.g. the steps an
    episode went and the steps it had in a window), the statistic is the mean over runs of
    Σₑ numerator / Σₑ denominator. Episodes are the clusters: the steps of one episode are never
    resampled apart. A drawn run whose drawn episodes have no denominator has no ratio: its
    replicate averages the others (and a replicate with none is left out). With every
    denominator 1 this is :func:`bootstrap_mean` (the same draws)."""
    num, den = _ratio_data(numerators, denominators, "bootstrap_ratio")
    _check(level, resamples)
    S, E = num.shape
    groups = _strata(strata, E)
    rng = np.random.default_rng(seed)
    replicates = []
    for r in _chunks(resamples):
        runs = rng.integers(0, S, (r, S)) if S > 1 else np.zeros((r, 1), np.intp)
        episodes = _episode_draws(rng, groups, (r, S))
        replicates.append(_mean_of_defined(_run_ratios(num, den, runs, episodes)))
    estimate = float(np.mean(num.sum(axis=1) / den.sum(axis=1)))
    return _ratio_interval(estimate, np.concatenate(replicates), level)


def compare_ratios(
    x: tuple[ArrayLike, ArrayLike],
    y: tuple[ArrayLike, ArrayLike],
    strata: ArrayLike | None = None,
    *,
    resamples: int = RESAMPLES,
    level: float = 0.95,
    seed: int = 0,
    same_runs: bool = False,
) -> Interval:
    """ratio(X) − ratio(Y) (:func:`bootstrap_ratio`'s statistic) with its interval; ``x`` and
    ``y`` are (numerators, denominators), (Sx, E) and (Sy, E) over the same episodes, resampled
    as :func:`compare` does (runs apart, episodes together). With every denominator 1 this is
    :func:`compare`'s difference (the same draws). ``same_runs``: X and Y are two statistics of
    the same runs (e.g. two regions of one planner's episodes), drawn together."""
    xn, xd = _ratio_data(*x, "compare_ratios x")
    yn, yd = _ratio_data(*y, "compare_ratios y")
    if xn.shape[1] != yn.shape[1]:
        raise ConfigError(
            f"compare_ratios: both planners must have driven the same episodes, got "
            f"{xn.shape[1]} and {yn.shape[1]}"
        )
    _check(level, resamples)
    (Sx, E), Sy = xn.shape, yn.shape[0]
    if same_runs and Sx != Sy:
        raise ConfigError(f"compare_ratios: same_runs needs as many runs of each, got {Sx}, {Sy}")
    groups = _strata(strata, E)
    rng = np.random.default_rng(seed)
    slots = max(Sx, Sy)
    differences = []
    for r in _chunks(resamples):
        episodes = _episode_draws(rng, groups, (r, slots))
        runs_x = rng.integers(0, Sx, (r, Sx)) if Sx > 1 else np.zeros((r, 1), np.intp)
        if same_runs:
            runs_y = runs_x
        else:
            runs_y = rng.integers(0, Sy, (r, Sy)) if Sy > 1 else np.zeros((r, 1), np.intp)
        mx = _mean_of_defined(_run_ratios(xn, xd, runs_x, episodes[:, :Sx]))
        my = _mean_of_defined(_run_ratios(yn, yd, runs_y, episodes[:, :Sy]))
        differences.append(mx - my)
    estimate = float(np.mean(xn.sum(1) / xd.sum(1)) - np.mean(yn.sum(1) / yd.sum(1)))
    return _ratio_interval(estimate, np.concatenate(differences), level)
