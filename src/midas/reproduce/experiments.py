"""The computations of the paper's experiments on recorded steps and results: plain functions of
arrays, tested on hand-made records.

Conventions: an action is 0 (stop) or 1 (go); percentages are in [0, 100]; a bin or group with
no step gives NaN.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from midas.evaluate.metrics import METRICS
from midas.evaluate.stats import bootstrap_ratio
from midas.viz.curves import mean_std_over_runs

#: The paper's regions of the influence figure (fig. 5), by how long x the agent precedes the
#: ego (seconds): ambiguous (|x| < 0.3), the agent first and a collision likely (0.3 ≤ x ≤ 1.5),
#: the site clear before the ego arrives (x > 1.5).
INFLUENCE_REGIONS: tuple[str, ...] = ("ambiguous", "agent first", "site clear")
#: Their bounds on x, seconds (as drawn; :func:`influence_region_masks` says which ends belong).
INFLUENCE_REGION_BOUNDS: dict[str, tuple[float, float]] = {
    "ambiguous": (-0.3, 0.3),
    "agent first": (0.3, 1.5),
    "site clear": (1.5, np.inf),
}


def influence_region_masks(precedes_s: ArrayLike) -> dict[str, NDArray[np.bool_]]:
    """Which values of x (seconds the agent precedes the ego) lie in each of
    :data:`INFLUENCE_REGIONS` (rounded to 1e-9 s, so that 0.3 s is 0.3 s)."""
    x = np.round(np.asarray(precedes_s, np.float64), 9)
    return {
        "ambiguous": np.abs(x) < 0.3,
        "agent first": (x >= 0.3) & (x <= 1.5),
        "site clear": x > 1.5,
    }


@dataclass(frozen=True)
class InfluenceStack:
    """One planner's influence episodes under one protocol: ``go`` and ``steps`` (S, E) the
    steps counted and those at which the ego went, per run and episode; ``shift`` (E,) each
    episode's arrival shift of the agent, steps of ``dt`` seconds."""

    go: NDArray[np.float64]
    steps: NDArray[np.float64]
    shift: NDArray[np.int64]
    dt: float

    @property
    def precedes_s(self) -> NDArray[np.float64]:
        """(E,) how long the agent precedes the ego in each episode, seconds."""
        return np.asarray(np.round(-self.shift * self.dt, 10), np.float64)

    def region(self, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(numerators, denominators) of the region's go % (:func:`midas.evaluate.stats.bootstrap_ratio`, strata
        ``shift``): the mean over the region's counted episodes of each one's go %."""
        inside = influence_region_masks(self.precedes_s)[name][None, :]
        counted = (self.steps > 0) & inside
        share = np.divide(self.go, self.steps, out=np.zeros_like(self.go), where=counted)
        return 100.0 * share, counted.astype(np.float64)


def influence_entry(stack: InfluenceStack) -> dict[str, Any]:
    """Fig. 5 of one planner and protocol: the curve (mean ± std over runs of each run's mean
    per shift of its episodes' go %) and each region's go % with its 95 % interval (runs and
    episodes resampled, stratified by shift; None where the region has no counted episode)."""
    curves = [
        influence_curve(stack.shift, go, steps, stack.dt)
        for go, steps in zip(stack.go, stack.steps, strict=True)
    ]
    mean, std = mean_std_over_runs([c["go_pct"] for c in curves])
    regions: dict[str, Any] = {}
    for name in INFLUENCE_REGIONS:
        num, den = stack.region(name)
        if (den.sum(axis=1) == 0).any():
            regions[name] = None
            continue
        ci = bootstrap_ratio(num, den, stack.shift)
        regions[name] = {"mean": ci.estimate, "interval": [ci.low, ci.high]}
    return {
        "precedes_s": curves[0]["precedes_s"],
        "go_pct": mean,
        "go_pct_std": std,
        "episodes": int((stack.steps > 0).all(axis=0).sum()),
        "regions": regions,
    }


#: τ thresholds (seconds) of the agreement sweep of experiment 4 (the TTC tables look 2 s ahead:
#: a τ₁₀ beyond is none; inf takes every step).
AGREEMENT_THRESHOLDS: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, np.inf)
#: Bin edges of the TTC axis of fig. 6 (seconds; the last bin holds "none within the horizon").
TTC_BINS: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, np.inf)


def go_percentage(actions: ArrayLike) -> float:
    """% of the steps at which the ego goes (NaN for no step)."""
    a = np.asarray(actions)
    return float(100.0 * np.mean(a == 1)) if a.size else float("nan")


def interaction_window(
    episode: ArrayLike,
    t: ArrayLike,
    in_range: ArrayLike,
    ego_s: ArrayLike,
    opens_t: ArrayLike,
    site_s: ArrayLike,
) -> NDArray[np.bool_]:
    """Which steps of experiment 3's episodes lie in their interaction window: from the first
    step at which the agent is in the ego's observation range, or step ``opens_t`` if that comes
    first, to the last step before the ego reaches the site point (arc length < ``site_s``; an
    ego that never reaches it: to the episode's end).

    Args:
        episode: (S,) each step's episode (rows ordered by episode, then time, as in
            :class:`midas.evaluate.trace.StepTrace`).
        t: (S,) the step.
        in_range: (S,) agents in the ego's observation range at the step.
        ego_s: (S,) the ego's arc length along its route before the step, metres.
        opens_t: (E,) per episode, the step at which the window opens at the latest.
        site_s: (E,) per episode, the site point's arc length along the ego's route.
    """
    e = np.asarray(episode, np.int64)
    step = np.asarray(t, np.int64)
    opens = np.asarray(opens_t, np.int64).copy()
    near = np.asarray(in_range) > 0
    np.minimum.at(opens, e[near], step[near])
    return np.asarray(
        (step >= opens[e]) & (np.asarray(ego_s, np.float64) < np.asarray(site_s)[e]), np.bool_
    )


def influence_curve(
    shift: ArrayLike, go_steps: ArrayLike, length: ArrayLike, dt: float
) -> dict[str, list[Any]]:
    """The influence curve (fig. 5): per arrival shift of the agent, the mean over its episodes
    of the % of each episode's steps (all of them, or those of a window) at which the ego went;
    an episode with no such step is left out.

    Args:
        shift: (E,) each episode's arrival shift of the agent (steps; negative: the agent first).
        go_steps: (E,) steps at which the ego went.
        length: (E,) the episode's steps.
        dt: Step length, seconds.

    Returns:
        ``precedes_s``: by how long the agent precedes the ego (−shift·dt, ascending),
        ``go_pct``: the mean % per shift (NaN where no episode has a step), and ``episodes``:
        how many episodes it is the mean of.
    """
    shift = np.asarray(shift)
    go = np.asarray(go_steps, np.float64)
    n = np.asarray(length, np.float64)
    values = np.unique(shift)[::-1]  # descending shift = ascending precedence
    pct, counted = [], []
    for k in values:
        keep = (shift == k) & (n > 0)
        pct.append(float(100.0 * np.mean(go[keep] / n[keep])) if keep.any() else float("nan"))
        counted.append(int(keep.sum()))
    return {
        "precedes_s": [round(float(-k * dt), 10) for k in values],
        "go_pct": pct,
        "episodes": counted,
    }


def go_by_ttc(
    ttc: ArrayLike, action: ArrayLike, edges: Sequence[float] = TTC_BINS
) -> dict[str, list[Any]]:
    """% of steps that go, per bin of a TTC (fig. 6: the smallest τ₁₁ over the agents in range).

    Steps with no TTC within the horizon (inf) fall into the last bin when it is open-ended;
    steps with no agent in range are expected to be left out by the caller.

    Returns:
        ``lower``, ``upper``: each bin's edges; ``go_pct`` and ``steps`` per bin.
    """
    t = np.asarray(ttc, np.float64)
    a = np.asarray(action)
    lower, upper, pct, steps = [], [], [], []
    for lo, hi in itertools.pairwise(edges):
        inside = (t >= lo) & ((t < hi) if np.isfinite(hi) else np.ones_like(t, np.bool_))
        lower.append(float(lo))
        upper.append(float(hi))
        pct.append(go_percentage(a[inside]))
        steps.append(int(inside.sum()))
    return {"lower": lower, "upper": upper, "go_pct": pct, "steps": steps}


def episode_sums(
    episode: ArrayLike, counted: ArrayLike, values: ArrayLike, count: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per episode (``count`` of them; ``episode`` (S,) each step's): the sum of ``values`` over
    its ``counted`` steps, and how many steps it counted (the numerators and denominators of a
    rate of steps pooled per episode, :func:`midas.evaluate.stats.bootstrap_ratio`)."""
    keep = np.asarray(counted, np.bool_)
    e = np.asarray(episode, np.int64)[keep]
    weights = np.asarray(values, np.float64)[keep]
    return (
        np.asarray(np.bincount(e, weights=weights, minlength=count), np.float64),
        np.asarray(np.bincount(e, minlength=count), np.float64),
    )


def agreement(
    tau10: ArrayLike,
    reference: ArrayLike,
    other: ArrayLike,
    thresholds: Sequence[float] = AGREEMENT_THRESHOLDS,
) -> dict[str, list[Any]]:
    """Experiment 4: % of the steps with τ₁₀ below each threshold at which ``other`` takes the
    action of ``reference`` (the Oracle), and how many such steps there are."""
    t = np.asarray(tau10, np.float64)
    same = np.asarray(reference) == np.asarray(other)
    pct, steps = [], []
    for limit in thresholds:
        inside = t < limit if np.isfinite(limit) else np.ones_like(t, np.bool_)
        steps.append(int(inside.sum()))
        pct.append(float(100.0 * same[inside].mean()) if inside.any() else float("nan"))
    return {"threshold_s": [float(x) for x in thresholds], "agree_pct": pct, "steps": steps}


#: Appendix A.1's whiskers: the 0.5th and 99.5th percentiles, as the paper draws them.
REWARD_WHISKERS: tuple[float, float] = (0.5, 99.5)


def reward_by_agents(
    in_range: ArrayLike,
    reward: ArrayLike,
    largest: int = 6,
    whiskers: tuple[float, float] = REWARD_WHISKERS,
) -> dict[str, dict[str, float]]:
    """Appendix A.1: the reward per step grouped by the number of agents in range (the last
    group holds ``largest`` and more): quartiles, whiskers (the ``whiskers`` percentiles), mean
    and count."""
    n = np.minimum(np.asarray(in_range), largest)
    r = np.asarray(reward, np.float64)
    out: dict[str, dict[str, float]] = {}
    for k in range(largest + 1):
        values = r[n == k]
        label = f"{k}+" if k == largest else str(k)
        if values.size == 0:
            continue
        q = np.percentile(values, [whiskers[0], 25, 50, 75, whiskers[1]])
        out[label] = {
            "whisker_low": float(q[0]),
            "q1": float(q[1]),
            "median": float(q[2]),
            "q3": float(q[3]),
            "whisker_high": float(q[4]),
            "mean": float(values.mean()),
            "steps": int(values.size),
        }
    return out


def over_runs(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Mean ± std of every metric over runs (the seeds of a learned model; sample std, 0 for
    one run), with each run's value, from :meth:`midas.evaluate.Evaluation.result` dicts."""
    out: dict[str, Any] = {"runs": len(results)}
    for name in METRICS:
        values = np.array([r[name]["mean"] for r in results], np.float64)
        out[name] = {
            "mean": float(values.mean()),
            "std": float(values.std(ddof=1)) if len(values) > 1 else 0.0,
            "values": values.tolist(),
        }
    return out


def rule_row(result: Mapping[str, Any]) -> dict[str, Any]:
    """A rule-based planner's row: its result over trials, in the shape of :func:`over_runs`."""
    out: dict[str, Any] = {"runs": int(result["trials"])}
    for name in METRICS:
        out[name] = {"mean": result[name]["mean"], "std": result[name]["std"], "values": []}
    return out


#: Experiment 4's illustrations (the paper's fig. 7 and appendix D.2), in the order drawn.
ILLUSTRATIONS: tuple[str, ...] = ("car-following", "left-turn")
#: τ₁₀ below which a step counts as highly interactive for the illustrations, seconds.
ILLUSTRATION_TAU10_S = 2.0
#: Frames of an illustration: a sequence around its decisive moment (appendix D.2's strips).
ILLUSTRATION_FRAMES = 6
#: Steps between two frames of the sequence (0.5 s at dt = 0.1 s).
ILLUSTRATION_STRIDE_STEPS = 5
#: Frames of the sequence drawn before the decisive moment.
ILLUSTRATION_FRAMES_BEFORE = 2


def illustrative_episodes(
    episode: ArrayLike,
    tau10: ArrayLike,
    front_gap: ArrayLike,
    reference: ArrayLike,
    other: ArrayLike,
    episode_kinds: Sequence[str],
    left_turn: Sequence[bool],
    follow_range: float,
) -> dict[str, int | None]:
    """Experiment 4's two typical episodes, as the paper draws them (fig. 7, appendix D.2).

    A step *disagrees* when ``other`` does not take ``reference``'s action while τ₁₀ is below
    :data:`ILLUSTRATION_TAU10_S`. Interaction episodes come first (any kind if none qualifies),
    then the most such steps, then the lower index:

    - ``car-following``: counting the disagreeing steps with a vehicle ahead on the ego's route
      within ``follow_range`` metres (``front_gap``, per step);
    - ``left-turn``: among the episodes whose ego turns left at a T-intersection
      (``left_turn``, per episode), counting every disagreeing step; never the car-following one.

    Returns:
        Role → episode index, None where no episode has such a step.
    """
    ep = np.asarray(episode, np.int64)
    disagree = (np.asarray(reference) != np.asarray(other)) & (
        np.asarray(tau10, np.float64) < ILLUSTRATION_TAU10_S
    )
    following = disagree & (np.asarray(front_gap, np.float64) < follow_range)
    count = len(episode_kinds)
    turns = np.asarray(left_turn, np.bool_)
    if turns.shape != (count,):
        raise ValueError(f"left_turn has {turns.shape} entries for {count} episodes")

    def best(counts: NDArray[np.int64], allowed: NDArray[np.bool_]) -> int | None:
        order = sorted(
            (e for e in range(count) if allowed[e] and counts[e] > 0),
            key=lambda e: (episode_kinds[e] != "interaction", -int(counts[e]), e),
        )
        return order[0] if order else None

    everyone = np.ones(count, np.bool_)
    follow = best(np.bincount(ep[following], minlength=count), everyone)
    others = everyone.copy()
    if follow is not None:
        others[follow] = False
    turn = best(np.bincount(ep[disagree], minlength=count), turns & others)
    return {"car-following": follow, "left-turn": turn}


def illustration_steps(
    t: ArrayLike, tau10: ArrayLike, reference: ArrayLike, other: ArrayLike
) -> list[int]:
    """The steps at which an illustration's frames are drawn, given the episode's per-step
    ``t``, ``tau10`` and actions: :data:`ILLUSTRATION_FRAMES` steps
    :data:`ILLUSTRATION_STRIDE_STEPS` apart around its decisive moment (the first step at which
    the model would not take the Oracle's action while τ₁₀ is below
    :data:`ILLUSTRATION_TAU10_S`; the episode's first step where there is none),
    :data:`ILLUSTRATION_FRAMES_BEFORE` of them before it; moved to lie within the episode, and
    closer together where the episode is shorter than the sequence (always
    :data:`ILLUSTRATION_FRAMES` steps, repeated only in an episode of fewer steps)."""
    steps = np.asarray(t, np.int64)
    disagree = (np.asarray(reference) != np.asarray(other)) & (
        np.asarray(tau10, np.float64) < ILLUSTRATION_TAU10_S
    )
    first, last = int(steps.min()), int(steps.max())
    moment = int(steps[disagree].min()) if disagree.any() else first
    stride = max(1, min(ILLUSTRATION_STRIDE_STEPS, (last - first) // (ILLUSTRATION_FRAMES - 1)))
    start = moment - ILLUSTRATION_FRAMES_BEFORE * stride
    start = max(first, min(start, last - (ILLUSTRATION_FRAMES - 1) * stride))
    return [min(start + k * stride, last) for k in range(ILLUSTRATION_FRAMES)]
