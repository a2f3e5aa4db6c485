"""Roll a planner out over a list of episodes, many worlds at a time, recording each episode."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.planners.base import Planner
from midas.roads.network import RoadNetwork
from midas.sim import kernels as K
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import World, WorldState
from midas.validate import require_memory

#: Hash slots of the ego's exploration draws (beyond any vehicle slot).
_EXPLORE_SLOT, _EXPLORE_ACTION_SLOT = 1001, 1002


@dataclass(frozen=True)
class EpisodeRecords:
    """Per-episode results, in the order of the episodes given (E episodes, T = max_steps).

    Attributes:
        outcome: (E,) int8: 1 success, 2 collision, 3 timeout.
        steps: (E,) int64: episode length, steps.
        num_agents: (E,) int32: agents besides the ego.
        bg_collisions: (E,) int64: agents removed by collisions among themselves.
        ego_actions: (E, T) int8: the ego's action at each step (0 stop, 1 go), −1 after the end.
        min_ttc: (E,) float64, seconds: the smallest TTC between the ego and any agent under
            their current actions over the episode (inf: never within the 2 s horizon).
        agents_in_range_mean: (E,) float64: agents in the ego's observation range, mean over steps.
        agents_in_range_max: (E,) int64: the same, largest.
    """

    outcome: NDArray[np.int8]
    steps: NDArray[np.int64]
    num_agents: NDArray[np.int32]
    bg_collisions: NDArray[np.int64]
    ego_actions: NDArray[np.int8]
    min_ttc: NDArray[np.float64]
    agents_in_range_mean: NDArray[np.float64]
    agents_in_range_max: NDArray[np.int64]


def agents_in_range(st: WorldState, worlds: NDArray[np.intp], reach: float) -> NDArray[np.bool_]:
    """(W, N − 1) bool: the agents of ``worlds`` whose centre lies within ``reach`` metres of the
    ego's (the ego's observation range, widened by two footprint radii)."""
    return vehicles_in_range(st.horizon[worlds, :, 0, :2], st.active[worlds], 0, reach)[:, 1:]


def vehicles_in_range(
    positions: NDArray[np.float64], active: NDArray[np.bool_], vehicle: int, reach: float
) -> NDArray[np.bool_]:
    """(W, N) bool: the active slots whose centre lies within ``reach`` metres of slot
    ``vehicle``'s (its observation range, widened by two footprint radii: see
    :func:`observation_reach`), from ``positions`` ((W, N, 2) x, y, metres) and ``active``
    ((W, N) bool); ``vehicle`` itself is never in range."""
    d = np.hypot(*(positions - positions[:, vehicle : vehicle + 1]).transpose(2, 0, 1))
    in_range: NDArray[np.bool_] = (d <= reach) & active
    in_range[:, vehicle] = False
    return in_range


def observation_reach(config: SimConfig) -> float:
    """Centre distance within which an agent counts as in the ego's range, metres."""
    return config.observation_range + 2.0 * config.footprint_radius


def check_epsilon(epsilon: float) -> None:
    """Raise :class:`ConfigError` unless ``epsilon`` is a probability."""
    if not 0.0 <= epsilon <= 1.0:
        raise ConfigError(f"epsilon must be a probability in [0, 1], got {epsilon}")


def explore(
    st: WorldState, actions: NDArray[np.int64], epsilon: float, draws: NDArray[np.float64]
) -> NDArray[np.int64]:
    """ε-greedy exploration of the ego: each world's action replaced by a uniformly random one
    with probability ``epsilon``, drawn from the world's seed and step (so an episode explores
    alike in any batch).

    Args:
        st: The worlds' state before the step.
        actions: (B,) the planner's actions.
        epsilon: Probability of a random action.
        draws: (2, B) float64 scratch buffer.

    Returns:
        (B,) the actions to take.
    """
    if epsilon <= 0.0:
        return actions
    K.uniform_hash_batch(st.seed, st.t, _EXPLORE_SLOT, draws[0])
    K.uniform_hash_batch(st.seed, st.t, _EXPLORE_ACTION_SLOT, draws[1])
    return np.where(draws[0] < epsilon, (draws[1] < 0.5).astype(np.int64), actions)


#: An upper bound of the memory one episode run takes while a batch of them is run and recorded:
#: its spec (up to 64 vehicles), its records (the ego's actions, as an array and a string, and
#: about a dozen numbers) and the per-episode arrays of :func:`rollout`.
EPISODE_RUN_BYTES = 8 << 10


def require_episode_runs(count: int, config: SimConfig, what: str) -> None:
    """Refuse, before any is drawn or run, ``count`` episode runs that would not fit in this
    machine's available memory (:data:`EPISODE_RUN_BYTES` each, and the ego's actions).

    Raises:
        ConfigError: naming ``what`` and the memory it would need.
    """
    require_memory(f"{count:,} {what}", count * (EPISODE_RUN_BYTES + 2 * config.max_steps))


def rollout(
    network: RoadNetwork,
    config: SimConfig,
    planner: Planner,
    episodes: Sequence[EpisodeSpec],
    num_worlds: int = 256,
    epsilon: float = 0.0,
    progress: Callable[[int], object] | None = None,
) -> EpisodeRecords:
    """Run ``planner`` as the ego of every episode; up to ``num_worlds`` run at once.
    ``progress``, if given, is called with the number of episodes each step finished.

    With ``epsilon`` > 0 the ego takes a uniformly random action with that probability each step
    (ε-greedy exploration), drawn from the episode's seed. A world that finishes takes the next
    episode, so the results do not depend on ``num_worlds``: each episode evolves exactly as it
    would alone.
    """
    if not episodes:
        raise ConfigError("no episodes to run")
    check_epsilon(epsilon)
    E = len(episodes)
    require_episode_runs(E, config, "episode runs")
    for spec in episodes:
        spec.validate(network, config)
    B = max(1, min(num_worlds, E))
    world = World(network, config, num_worlds=B)
    slot_episode = np.arange(B)
    world.reset(list(episodes[:B]), validate=False)
    # The episodes after the first B, as the state arrays they start with: finished worlds
    # reload in one compiled call per step.
    pack = world.pack(episodes[B:], validate=False)
    next_episode = B
    T = config.max_steps
    outcome = np.zeros(E, np.int8)
    steps = np.zeros(E, np.int64)
    num_agents = np.zeros(E, np.int32)
    bg = np.zeros(E, np.int64)
    ego_actions = np.full((E, T), -1, np.int8)
    min_ttc = np.full(E, np.inf)
    in_range_sum = np.zeros(E)
    in_range_max = np.zeros(E, np.int64)
    live = np.ones(B, np.bool_)
    observe = bool(getattr(planner, "needs_observation", False))
    st = world.state
    reach = observation_reach(config)
    draws = np.zeros((2, B))
    while live.any():
        running = np.flatnonzero(live & (st.outcome == K.RUNNING))
        e_run = slot_episode[running]
        count = agents_in_range(st, running, reach).sum(axis=1)
        in_range_sum[e_run] += count
        np.maximum.at(in_range_max, e_run, count)
        ttc_now = st.ttc[running, K.HYP_CURRENT, 0, 1:].min(axis=1, initial=np.inf)
        np.minimum.at(min_ttc, e_run, ttc_now)
        actions = explore(st, np.asarray(planner.act(world), dtype=np.int64), epsilon, draws)
        ego_actions[e_run, st.t[running]] = actions[running]
        world.step(actions, observe=observe)
        finished = np.flatnonzero(live & (st.outcome != K.RUNNING))
        e_done = slot_episode[finished]
        if progress is not None and finished.size:
            progress(int(finished.size))
        outcome[e_done] = st.outcome[finished]
        steps[e_done] = st.t[finished]
        num_agents[e_done] = st.num_agents[finished]
        bg[e_done] = st.bg_collisions[finished]
        reload = finished[: max(0, E - next_episode)]
        new_episodes = np.arange(next_episode, next_episode + reload.size)
        world.load_packed(reload, new_episodes - B, pack)
        slot_episode[reload] = new_episodes
        next_episode += reload.size
        live[finished[reload.size :]] = False
    return EpisodeRecords(
        outcome,
        steps,
        num_agents,
        bg,
        ego_actions,
        min_ttc,
        in_range_sum / np.maximum(steps, 1),
        in_range_max,
    )
