"""Step-by-step traces of the ego: what it did, what other planners would have done in its place,
and the TTCs it faced (the paper's experiments 3, 4 and 6).

:func:`trace` drives every episode with one planner, as :func:`midas.evaluate.rollout` does, and
records one row per ego step: the action taken, the actions that each of the *shadow* planners
would have taken in the same observation (they never act), the smallest τ₁₀ and τ₁₁ between the
ego and the agents in its observation range (τᵢⱼ: the TTC if the ego takes action i and the
agent action j, from then on), the number of those agents and the reward received.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.evaluate.runner import agents_in_range, observation_reach
from midas.planners.base import Planner
from midas.roads.network import RoadNetwork
from midas.sim import kernels as K
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import World


@dataclass(frozen=True)
class StepTrace:
    """One row per ego step of every episode (S rows; episodes in order, steps in order).

    Attributes:
        episode: (S,) int64: index of the episode in the list given to :func:`trace`.
        t: (S,) int64: the step, from 0.
        action: (S,) int8: the driving planner's action (0 stop, 1 go).
        shadow_actions: (P, S) int8: each shadow planner's action in the same state.
        tau10: (S,) float64, seconds: the smallest τ₁₀ (the ego goes, the agent stops) over the
            agents in range (inf: none within the 2 s horizon, or none in range).
        tau11: (S,) float64, seconds: the same for τ₁₁ (both go).
        in_range: (S,) int64: agents in the ego's observation range.
        reward: (S,) float64: the ego's reward for the step.
        outcome: (E,) int8: each episode's outcome (1 success, 2 collision, 3 timeout).
    """

    episode: NDArray[np.int64]
    t: NDArray[np.int64]
    action: NDArray[np.int8]
    shadow_actions: NDArray[np.int8]
    tau10: NDArray[np.float64]
    tau11: NDArray[np.float64]
    in_range: NDArray[np.int64]
    reward: NDArray[np.float64]
    outcome: NDArray[np.int8]


def trace(
    network: RoadNetwork,
    config: SimConfig,
    driver: Planner,
    episodes: Sequence[EpisodeSpec],
    shadows: Sequence[Planner] = (),
    num_worlds: int = 256,
) -> StepTrace:
    """Drive every episode with ``driver`` and trace each ego step (see :class:`StepTrace`).

    Up to ``num_worlds`` episodes run at once; a world that finishes takes the next episode, so
    each episode evolves as it would alone.
    """
    if not episodes:
        raise ConfigError("no episodes to trace")
    for spec in episodes:
        spec.validate(network, config)
    E = len(episodes)
    B = max(1, min(num_worlds, E))
    world = World(network, config, num_worlds=B)
    world.reset(list(episodes[:B]), validate=False)
    slot_episode = np.arange(B)
    next_episode = B
    live = np.ones(B, np.bool_)
    observe = bool(getattr(driver, "needs_observation", False)) or any(
        getattr(p, "needs_observation", False) for p in shadows
    )
    st = world.state
    reach = observation_reach(config)
    rows: dict[str, list[NDArray[np.generic]]] = {
        k: [] for k in ("episode", "t", "action", "tau10", "tau11", "in_range", "reward")
    }
    shadow_rows: list[list[NDArray[np.int8]]] = [[] for _ in shadows]
    outcome = np.zeros(E, np.int8)
    while live.any():
        running = np.flatnonzero(live & (st.outcome == K.RUNNING))
        near = agents_in_range(st, running, reach)
        tau10 = np.where(near, st.ttc[running, K.HYP_GO_STOP, 0, 1:], np.inf).min(
            axis=1, initial=np.inf
        )
        tau11 = np.where(near, st.ttc[running, K.HYP_GO_GO, 0, 1:], np.inf).min(
            axis=1, initial=np.inf
        )
        for p, planner in enumerate(shadows):
            shadow_rows[p].append(np.asarray(planner.act(world), np.int8)[running])
        actions = np.asarray(driver.act(world), dtype=np.int64)
        rows["episode"].append(slot_episode[running].copy())
        rows["t"].append(st.t[running].astype(np.int64))
        rows["action"].append(actions[running].astype(np.int8))
        rows["tau10"].append(tau10)
        rows["tau11"].append(tau11)
        rows["in_range"].append(near.sum(axis=1).astype(np.int64))
        world.step(actions, observe=observe)
        rows["reward"].append(world.reward[running].copy())
        for b in np.flatnonzero(live & (st.outcome != K.RUNNING)):
            outcome[slot_episode[b]] = st.outcome[b]
            if next_episode < E:
                world.load(int(b), episodes[next_episode], validate=False)
                slot_episode[b] = next_episode
                next_episode += 1
            else:
                live[b] = False
    cat = {k: np.concatenate(v) for k, v in rows.items()}
    order = np.lexsort((cat["t"], cat["episode"]))
    shadow = (
        np.stack([np.concatenate(r) for r in shadow_rows])[:, order]
        if shadows
        else np.zeros((0, len(order)), np.int8)
    )
    return StepTrace(
        episode=cat["episode"][order],
        t=cat["t"][order],
        action=cat["action"][order],
        shadow_actions=shadow,
        tau10=cat["tau10"][order],
        tau11=cat["tau11"][order],
        in_range=cat["in_range"][order],
        reward=cat["reward"][order],
        outcome=outcome,
    )
