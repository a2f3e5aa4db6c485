"""Roll a planner out over a list of episodes, many worlds at a time."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.planners.base import Planner
from midas.roads.network import RoadNetwork
from midas.sim import kernels as K
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import World


@dataclass(frozen=True)
class EpisodeRecords:
    """Per-episode results, in the order of the episodes given.

    Attributes:
        outcome: (E,) int8: 1 success, 2 collision, 3 timeout.
        steps: (E,) int64: episode length, steps.
        num_agents: (E,) int32: agents besides the ego.
        bg_collisions: (E,) int64: agents removed by collisions among themselves.
    """

    outcome: NDArray[np.int8]
    steps: NDArray[np.int64]
    num_agents: NDArray[np.int32]
    bg_collisions: NDArray[np.int64]


def rollout(
    network: RoadNetwork,
    config: SimConfig,
    planner: Planner,
    episodes: Sequence[EpisodeSpec],
    num_worlds: int = 256,
) -> EpisodeRecords:
    """Run ``planner`` as the ego of every episode; up to ``num_worlds`` run at once.

    A world that finishes takes the next episode, so the results do not depend on
    ``num_worlds``: each episode evolves exactly as it would alone.
    """
    if not episodes:
        raise ConfigError("no episodes to run")
    E = len(episodes)
    for spec in episodes:
        spec.validate(network, config)
    B = max(1, min(num_worlds, E))
    world = World(network, config, num_worlds=B)
    slot_episode = np.arange(B)
    world.reset(list(episodes[:B]), validate=False)
    next_episode = B
    outcome = np.zeros(E, np.int8)
    steps = np.zeros(E, np.int64)
    num_agents = np.zeros(E, np.int32)
    bg = np.zeros(E, np.int64)
    live = np.ones(B, np.bool_)
    observe = bool(getattr(planner, "needs_observation", False))
    st = world.state
    while live.any():
        world.step(planner.act(world), observe=observe)
        finished = np.flatnonzero(live & (st.outcome != K.RUNNING))
        for b in finished:
            e = slot_episode[b]
            outcome[e] = st.outcome[b]
            steps[e] = st.t[b]
            num_agents[e] = st.num_agents[b]
            bg[e] = st.bg_collisions[b]
            if next_episode < E:
                world.load(int(b), episodes[next_episode], validate=False)
                slot_episode[b] = next_episode
                next_episode += 1
            else:
                live[b] = False
    return EpisodeRecords(outcome, steps, num_agents, bg)


def summarize(records: EpisodeRecords) -> dict[str, Any]:
    """Outcome rates (%), mean time-to-finish (steps, over all episodes) and background collisions."""
    n = len(records.outcome)
    agents = int(records.num_agents.sum())
    return {
        "episodes": n,
        "success": 100.0 * float(np.mean(records.outcome == K.SUCCESS)),
        "collision": 100.0 * float(np.mean(records.outcome == K.COLLISION)),
        "timeout": 100.0 * float(np.mean(records.outcome == K.TIMEOUT)),
        "time_to_finish": float(np.mean(records.steps)),
        "mean_agents": float(np.mean(records.num_agents)),
        "background_collisions_per_episode": float(np.mean(records.bg_collisions)),
        "background_collision_agent_pct": (
            100.0 * float(records.bg_collisions.sum()) / agents if agents else 0.0
        ),
    }
