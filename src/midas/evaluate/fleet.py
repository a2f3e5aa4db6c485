"""A fleet's evaluation (issue 35): one shared policy drives some vehicles of every episode, the
Oracle the others, and every vehicle's own outcome is counted.

:func:`fleet_rollout` runs each episode with the multi-agent step in its fleet mode
(:meth:`World.step_vehicles <midas.sim.world.World.step_vehicles>` with ``every_vehicle``):
the controlled vehicles act by the policy from their own observations and driver types, the
others by their drivers, and the episode runs until no vehicle at all is running (each
vehicle's success, collision or, at the limit, timeout). :func:`fleet_metrics` gives the
per-vehicle rates of the learned vehicles, the Oracle ones and all, the vehicles finished per
simulated minute, and the collisions by the pair of drivers involved. Which vehicles are
controlled is :func:`controlled_vehicles`: the first K of an episode (as a fleet is trained), or
a share drawn per episode from a seed (the mixed-autonomy sweep). A :class:`FleetStepHook` given
to :func:`fleet_rollout` sees every step without changing it (the replays of
:mod:`midas.evaluate.fleet_replay`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.evaluate.metrics import episode_metrics
from midas.evaluate.runner import require_episode_runs
from midas.evaluate.stats import bootstrap_ratio
from midas.roads.network import RoadNetwork
from midas.sim import kernels as K
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import World

#: A fleet's shared policy: (M,) actions (0 stop, 1 go) of M vehicles from their observations
#: (obs (M, N, F) float32, mask (M, N) bool) and driver types (β (M,) float32).
FleetPolicy = Callable[
    [NDArray[np.float32], NDArray[np.bool_], NDArray[np.float32]], NDArray[np.int64]
]

#: The pairs of drivers a collision can involve.
PAIR_KINDS: tuple[str, ...] = ("learned-learned", "learned-oracle", "oracle-oracle")


class FleetStepHook(Protocol):
    """What :func:`fleet_rollout` shows a recorder of each step (the recorder changes nothing).
    The world's rows 0, 1, … hold the batch's episodes ``first``, ``first`` + 1, … in order (the
    rows after the batch's last episode are padding, never stepped); a row's episode is over
    once ``world.state.outcome`` is no longer running."""

    def before_step(
        self,
        world: World,
        first: int,
        actions: NDArray[np.int64],
        controlled: NDArray[np.bool_],
    ) -> None:
        """The worlds before the step, ``actions`` ((B, N): the policy's for the driven vehicles,
        0 elsewhere) and ``controlled`` ((B, N) bool: the learned vehicles)."""

    def after_step(self, world: World, first: int) -> None:
        """The worlds after the step (its executed actions in ``world.action_taken``, the learned
        vehicles' rewards in ``world.vehicle_reward_terms``)."""


@dataclasses.dataclass(frozen=True)
class FleetRecords:
    """Every vehicle of every episode of a fleet's evaluation.

    Attributes:
        outcome: (E, N) int8: each vehicle's outcome (``EMPTY`` where a slot holds none).
        learned: (E, N) bool: the vehicles the policy drove.
        partner: (E, N) int64: the slot each collided vehicle hit (−1: none).
        finish_step: (E, N) int64: the step at which each vehicle left (success, collision) or
            timed out; −1 where a slot holds none.
        steps: (E,) int64: each episode's steps, until no vehicle ran.
    """

    outcome: NDArray[np.int8]
    learned: NDArray[np.bool_]
    partner: NDArray[np.int64]
    finish_step: NDArray[np.int64]
    steps: NDArray[np.int64]


def controlled_vehicles(
    specs: Sequence[EpisodeSpec],
    max_agents: int,
    count: int | None = None,
    share: float | None = None,
    seed: int = 0,
) -> NDArray[np.bool_]:
    """(E, N) which vehicles of each episode a fleet controls: the first ``count`` (the ego,
    then the agents in their order; all where the episode holds fewer), or ``share`` of them
    (rounded to the nearest count) drawn per episode from ``seed``; exactly one of the two.

    Raises:
        ConfigError: for a count below 0 or a share outside [0, 1], or neither or both.
    """
    if (count is None) == (share is None):
        raise ConfigError("give the controlled vehicles as a count or as a share, not both")
    if count is not None and count < 0:
        raise ConfigError(f"a count of controlled vehicles must be ≥ 0, got {count}")
    if share is not None and not 0.0 <= share <= 1.0:
        raise ConfigError(f"a share of controlled vehicles must lie in [0, 1], got {share}")
    chosen = np.zeros((len(specs), max_agents), np.bool_)
    rng = np.random.default_rng(seed)
    for e, spec in enumerate(specs):
        n = len(spec.vehicles)
        if count is not None:
            chosen[e, : min(count, n)] = True
        else:
            k = int(np.floor(float(share) * n + 0.5))  # type: ignore[arg-type]
            chosen[e, rng.choice(n, size=k, replace=False)] = True
    return chosen


def fleet_rollout(
    network: RoadNetwork,
    config: SimConfig,
    policy: FleetPolicy | None,
    episodes: Sequence[EpisodeSpec],
    learned: NDArray[np.bool_],
    num_worlds: int = 64,
    hook: FleetStepHook | None = None,
) -> FleetRecords:
    """Run every episode with its ``learned`` ((E, N) bool) vehicles driven by ``policy`` and
    the others by their drivers, until no vehicle runs; up to ``num_worlds`` at once (each
    episode evolves as it would alone). ``policy`` may be None only where no vehicle is
    learned (the all-Oracle fleet). ``hook``, if given, sees each step before and after it.

    Raises:
        ConfigError: for no episodes, a mask of another shape, or learned vehicles without a
            policy.
    """
    if not episodes:
        raise ConfigError("no episodes to run")
    E, N, F = len(episodes), config.max_agents, config.num_features
    learned = np.asarray(learned, np.bool_)
    if learned.shape != (E, N):
        raise ConfigError(f"learned must be an ({E}, {N}) bool array, got {learned.shape}")
    if policy is None and learned.any():
        raise ConfigError("learned vehicles need a policy")
    require_episode_runs(E, config, "fleet episode runs")
    for spec in episodes:
        spec.validate(network, config)
    B = max(1, min(num_worlds, E))
    world = World(network, config, num_worlds=B)
    outcome = np.full((E, N), K.EMPTY, np.int8)
    partner = np.full((E, N), -1, np.int64)
    finish = np.full((E, N), -1, np.int64)
    steps = np.zeros(E, np.int64)
    obs = np.zeros((B, N, N, F), np.float32)
    mask = np.zeros((B, N, N), np.bool_)
    observers = np.tile(np.arange(N, dtype=np.int64), (B, 1))
    actions = np.zeros((B, N), np.int64)
    st = world.state
    for first in range(0, E, B):
        batch = list(episodes[first : first + B])
        rows = np.arange(len(batch))
        world.reset(batch + [batch[-1]] * (B - len(batch)), validate=False)
        controlled = np.zeros((B, N), np.bool_)
        controlled[rows] = learned[first : first + len(batch)]
        if len(batch) < B:  # padding worlds: over at once, never stepped
            st.outcome[len(batch) :] = K.TIMEOUT
        before = world.vehicle_outcome.copy()
        while (st.outcome[rows] == K.RUNNING).any():
            actions[:] = 0
            driven = controlled & (world.vehicle_outcome == K.RUNNING)
            driven[st.outcome != K.RUNNING] = False
            if driven.any():  # only the driven vehicles observe (−1: a row not written)
                world.observe_vehicles(np.where(driven, observers, -1), obs, mask)
                b, i = np.nonzero(driven)
                beta = st.beta[b, i].astype(np.float32)
                assert policy is not None
                actions[b, i] = policy(obs[b, i], mask[b, i], beta)
            if hook is not None:
                hook.before_step(world, first, actions, controlled)
            world.step_vehicles(actions, controlled, every_vehicle=True)
            if hook is not None:
                hook.after_step(world, first)
            changed = (world.vehicle_outcome != before) & (before == K.RUNNING)
            b, i = np.nonzero(changed)
            finish[first + b, i] = st.t[b]
            before = world.vehicle_outcome.copy()
        outcome[first + rows] = world.vehicle_outcome[rows]
        partner[first + rows] = world.vehicle_partner[rows]
        steps[first + rows] = st.t[rows]
    return FleetRecords(outcome, learned.copy(), partner, finish, steps)


def select_episodes(records: FleetRecords, episodes: NDArray[np.int64]) -> FleetRecords:
    """The records of some episodes (indices into ``records``), in that order."""
    return FleetRecords(
        records.outcome[episodes],
        records.learned[episodes],
        records.partner[episodes],
        records.finish_step[episodes],
        records.steps[episodes],
    )


def fleet_metrics_by_agents(
    records: FleetRecords, specs: Sequence[EpisodeSpec], dt: float
) -> dict[str, dict[str, Any]]:
    """:func:`fleet_metrics` of the episodes of each number of agents (keys: that number, in
    increasing order; the fleet data sets' 10, 15, 20 and 25)."""
    counts = np.array([len(spec.agents) for spec in specs], np.int64)
    if len(counts) != len(records.steps):
        raise ConfigError(f"{len(counts)} episodes for records of {len(records.steps)}")
    return {
        str(n): fleet_metrics(select_episodes(records, np.flatnonzero(counts == n)), dt)
        for n in np.unique(counts).tolist()
    }


def vehicle_counts(
    records: FleetRecords, which: NDArray[np.bool_], code: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(E,) per episode: how many of the vehicles of ``which`` ((E, N) bool) ended with
    ``code``, and how many there are (the numerators and denominators of a per-vehicle rate,
    episodes the clusters: :func:`midas.evaluate.stats.bootstrap_ratio`)."""
    events = ((records.outcome == code) & which).sum(axis=1).astype(np.float64)
    return events, which.sum(axis=1).astype(np.float64)


def learned_vehicle_metrics(records: FleetRecords) -> dict[str, float]:
    """The paper's four metrics over the learned vehicles, each vehicle its own episode: the
    success, collision and timeout % and the mean step at which they finished (what a fleet
    run's validation compares, :mod:`midas.learn.validation`)."""
    which = (records.outcome != K.EMPTY) & records.learned
    return episode_metrics(records.outcome[which], records.finish_step[which])


def fleet_metrics(records: FleetRecords, dt: float) -> dict[str, Any]:
    """A fleet's rates: for ``all``, ``learned`` and ``oracle`` vehicles, their count and the
    success, collision and timeout % of each vehicle's own episode, each with its 95 %
    interval (episodes resampled, their vehicles together: ``RATE_interval``; both null where
    there is no such vehicle); ``finished_per_minute``,
    vehicles that reached their goal per simulated minute of a world (``dt`` seconds a step);
    ``collisions``, the collisions (a pair of vehicles each) by the drivers involved
    (:data:`PAIR_KINDS`), and their count per 100 vehicles."""
    present = records.outcome != K.EMPTY
    out: dict[str, Any] = {}
    for name, which in (
        ("all", present),
        ("learned", present & records.learned),
        ("oracle", present & ~records.learned),
    ):
        n = int(which.sum())
        group: dict[str, Any] = {"vehicles": n}
        for rate, code in (
            ("success", K.SUCCESS),
            ("collision", K.COLLISION),
            ("timeout", K.TIMEOUT),
        ):
            events, vehicles = vehicle_counts(records, which, code)
            if n == 0:  # no such vehicle: no rate (JSON null)
                group[rate], group[f"{rate}_interval"] = None, None
                continue
            interval = bootstrap_ratio(events[None], vehicles[None]).scaled(100.0)
            group[rate] = interval.estimate
            group[f"{rate}_interval"] = [interval.low, interval.high]
        out[name] = group
    minutes = float(records.steps.sum()) * dt / 60.0
    successes = int((records.outcome == K.SUCCESS).sum())
    out["finished_per_minute"] = successes / minutes if minutes > 0 else None
    pairs: dict[str, int] = dict.fromkeys(PAIR_KINDS, 0)
    seen: set[tuple[int, int, int]] = set()
    for e, i in zip(*np.nonzero(records.partner >= 0), strict=True):
        j = int(records.partner[e, i])
        key = (int(e), min(int(i), j), max(int(i), j))
        if key in seen:
            continue
        seen.add(key)
        kind = int(records.learned[e, i]) + int(records.learned[e, j])
        pairs[PAIR_KINDS[2 - kind]] += 1
    total = int(present.sum())
    out["collisions"] = {
        **pairs,
        "per_100_vehicles": 100.0 * sum(pairs.values()) / total if total else None,
    }
    out["episodes"] = len(records.steps)
    out["steps"] = int(records.steps.sum())
    return out
