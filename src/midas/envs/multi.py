"""PettingZoo adapter over the batched world: :class:`NeighborhoodParallelEnv`.

One :class:`~midas.sim.world.World` with B = 1 does the work through its multi-agent step
(:meth:`~midas.sim.world.World.step_vehicles`) and its observation from any vehicle
(:meth:`~midas.sim.world.World.observe_vehicles`). Needs the ``multi`` extra (PettingZoo).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from numpy.typing import NDArray

from midas.envs.common import (
    Episodes,
    EpisodeSource,
    Frames,
    check_seed,
    is_action,
    observation_space,
    reset_options,
    resolve_settings,
)
from midas.errors import ConfigError
from midas.names import DEFAULT_DATASETS_DIR, DEFAULT_MAP
from midas.roads.network import RoadNetwork
from midas.scenarios.generic import GenericConfig
from midas.sim import kernels as K
from midas.sim.config import REWARD_TERMS, SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import World

try:
    from pettingzoo import ParallelEnv
except ImportError as exc:
    raise ImportError("midas.envs.multi needs PettingZoo: pip install 'midas[multi]'") from exc

Observation = dict[str, NDArray[Any]]

_REWARD_KEYS = tuple(f"reward_{name}" for name in REWARD_TERMS)
#: The columns of each vehicle slot's row of :meth:`NeighborhoodParallelEnv.state`, in order.
STATE_COLUMNS = ("x", "y", "cos_heading", "sin_heading", "speed", "beta", "active")
#: The state's position bounds are the map's bounding box grown by this much, metres (the box is
#: sampled every 0.5 m along each lane, so it is at most 0.25 m short of the exact one).
_STATE_MAP_MARGIN_M = 1.0
#: Agent names are this prefix and the vehicle's index in ``EpisodeSpec.vehicles`` (0: the spec's ego).
AGENT_PREFIX = "vehicle_"


def agent_name(vehicle: int) -> str:
    """The PettingZoo name of vehicle ``vehicle`` of an episode (its index in
    ``EpisodeSpec.vehicles``)."""
    return f"{AGENT_PREFIX}{vehicle}"


def controlled_vehicles(controlled: object, max_agents: int) -> tuple[int, ...]:
    """The vehicle indices an env's ``controlled`` argument names, sorted.

    ``"all"``: every slot; an integer k in [1, max_agents]: the first k vehicles; a sequence of
    distinct vehicle indices in [0, max_agents).
    """
    if isinstance(controlled, str):
        if controlled != "all":
            raise ConfigError(
                f"controlled must be 'all', a count or a sequence of vehicle indices, got "
                f"{controlled!r}"
            )
        return tuple(range(max_agents))
    if isinstance(controlled, int | np.integer) and not isinstance(controlled, bool | np.bool_):
        if not 1 <= controlled <= max_agents:
            raise ConfigError(
                f"controlled: a count of vehicles must lie in [1, {max_agents}], got {controlled}"
            )
        return tuple(range(int(controlled)))
    if isinstance(controlled, Sequence | np.ndarray):
        items = list(controlled)
        if (
            not items
            or not all(
                isinstance(k, int | np.integer) and not isinstance(k, bool | np.bool_)
                for k in items
            )
            or not all(0 <= k < max_agents for k in items)
            or len(set(items)) != len(items)
        ):
            raise ConfigError(
                f"controlled: vehicle indices must be distinct integers in [0, {max_agents}) "
                f"(at least one), got {repr(controlled)[:80]}"
            )
        return tuple(sorted(int(k) for k in items))
    raise ConfigError(
        f"controlled must be 'all', a count or a sequence of vehicle indices, got "
        f"{type(controlled).__name__}"
    )


def _vehicles_that_can_appear(
    controlled: object, vehicles: tuple[int, ...], source: EpisodeSource
) -> tuple[int, ...]:
    """The controlled vehicles that an episode of ``source`` can hold: with a data set, those
    below its largest episode's vehicle count (``"all"`` is cut there; a count or an index beyond
    it is refused, since it would name an agent that never appears); generic episodes can hold
    every slot.

    Raises:
        ConfigError: a count or index beyond every episode of the data set.
    """
    if not source.specs:
        return vehicles
    most = max(len(spec.vehicles) for spec in source.specs)
    if controlled == "all" or max(vehicles) < most:
        return tuple(k for k in vehicles if k < most)
    beyond = [k for k in vehicles if k >= most]
    raise ConfigError(
        f"controlled names vehicle(s) {beyond}, but no episode of the data set holds more than "
        f"{most} vehicles (indices 0–{most - 1})"
    )


class NeighborhoodParallelEnv(ParallelEnv[str, Observation, int]):  # type: ignore[misc]
    """Many vehicles driven by the caller at once; the others run the TTC Oracle.

    **Agents**: ``"vehicle_k"`` is vehicle k of the episode (its index in
    ``EpisodeSpec.vehicles``: 0 is the spec's ego, then its agents in order). ``controlled``
    picks them: ``"all"`` (default), a count k (vehicles 0 … k − 1) or a sequence of vehicle
    indices; ``possible_agents`` lists those that can appear: with ``episodes``, ``"all"`` stops at
    the data set's largest episode (a count or an index beyond it is refused), so an env whose
    episodes all hold the same vehicles has every possible agent in every episode. An episode's
    ``agents`` are the controlled vehicles it holds (an episode with 6 vehicles has no
    ``vehicle_7``); the other vehicles (also those of a ``reset(options={"episode": ...})`` spec
    beyond ``possible_agents``) are driven by the Oracle, with ``SimConfig.action_noise``. Agents
    leave ``agents`` when they end.

    **Action** per agent ``Discrete(2)``: 0 = stop, 1 = go (drive v = 2.7β + 8.3 m/s along its
    route for one 0.1 s step). ``step`` takes exactly one action, an integer 0 or 1, for each
    agent in ``agents``. Agents' actions are never flipped by noise, nor forced by the stalemate
    breaker.

    **Observation** per agent: that of :class:`~midas.envs.gym.NeighborhoodEnv`, from the agent's
    own place: a ``Dict`` of

    - ``agents``: (N, F) float32 in [−1, 1], N = ``max_agents`` = 26 rows: row 0 is the agent
      itself, then every other vehicle (controlled or not) whose footprint gap to it is within
      10 m, nearest first; unused rows are zero; each row in the agent's frame (x forward, y left)
      with the feature groups position (2), velocity (2), heading (2), waypoints (2K, K = 10),
      ttc (4: the TTC hypotheses with the agent in the ego's place), gap (1): F = 31.
    - ``mask``: (N,) int8, 1 where a row holds a vehicle (row 0 always).
    - ``beta``: (1,) float32, the agent's own driver type β.

    **Reward** per agent: the sum of the single env's terms (``info["reward_<term>"]``, see
    :class:`~midas.sim.config.RewardConfig`), each with the agent's own β: time −0.05β − 0.15
    every step; speed 0.5β + 1.5 when it moved; stalemate −0.5β − 1.5 while it and every vehicle
    within its observation range stood still for 4 steps; collision −5β − 45; timeout −5β − 20;
    follow tanh(d/2) − 1 while the car ahead on its route is within 10 m.

    **Termination** per agent: ``terminated`` when it reaches the end of its route (success) or
    collides with any vehicle; ``truncated`` when the episode reaches ``SimConfig.max_steps`` =
    200 steps. A vehicle that reaches its goal, and both vehicles of a collision (Oracle-driven
    ones too), leave the world at once; an agent's last observation is taken where it ended, and
    its last follow and stalemate terms evaluated, without the vehicles that left in that step.
    The episode is over when ``agents`` is empty. ``info`` per agent: ``outcome`` (0 running,
    1 success, 2 collision, 3 timeout), ``t``, ``agent_id`` (the spec's id), ``num_agents`` (the
    episode's vehicles besides the spec's ego), ``background_collisions`` (Oracle-driven vehicles
    removed by collisions) and the reward terms; reset ``info`` names a data set's episode as
    the single env's does.

    **State** (:meth:`state`, for centralized critics): the whole world in the world frame, one
    row per vehicle slot, ``state_space`` a ``Box`` of shape (N · 7,) float32, the (N, 7) rows
    flattened row-major (``env.state().reshape(N, 7)``); row k is vehicle k (the slot of
    ``vehicle_k``, controlled or not), with the columns ``STATE_COLUMNS``: x, y (metres in the
    map's frame / 25 m, ``SimConfig.position_scale``, as the observation scales positions), cos
    and sin of the heading, speed (the speed it drives at when its last action was go, else 0,
    / 22 m/s, ``SimConfig.velocity_scale``), β, active (1 while the vehicle is in the world).
    Rows of slots without a vehicle (empty, or left the world) are zero. The bounds: x, y within
    the map's bounding box grown by 1 m (and 0), cos, sin, β in [−1, 1], speed in
    [0, max speed / 22 m/s], active in [0, 1].

    **Reset** ``options``: as the single env's (``episode``, ``num_agents``). Generic episodes
    are drawn from the env's generator, seeded by ``reset(seed=...)``: the same seed gives the
    same episode and, with the same actions, the same observations, rewards and outcomes. With
    ``episodes``, the data set's episodes are played in order (``reset(seed=s)``: episode
    ``s mod len``), as in the single env.

    Args:
        render_mode: None or ``"rgb_array"``.
        road_map: Built-in map name, path of a ``.json`` map file, or a RoadNetwork.
        sim_config: Simulator settings (SimConfig or a dict of its fields).
        generic_config: Settings of the generic episodes drawn at reset.
        controlled: ``"all"``, a count, or a sequence of vehicle indices (see **Agents**).
        episodes: None (generic episodes), a suite data-set name (looked up in ``datasets_dir``),
            a data-set file, a Dataset or a sequence of EpisodeSpec.
        datasets_dir: Where ``midas datasets build`` wrote the suite (default ``datasets``).
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 (PettingZoo API)
        "name": "midas_neighborhood_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        render_mode: str | None = None,
        road_map: str | RoadNetwork = DEFAULT_MAP,
        sim_config: SimConfig | dict[str, Any] | None = None,
        generic_config: GenericConfig | dict[str, Any] | None = None,
        controlled: str | int | Sequence[int] = "all",
        episodes: Episodes | None = None,
        datasets_dir: str | os.PathLike[str] = DEFAULT_DATASETS_DIR,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.network, self.sim_config, self.generic_config = resolve_settings(
            road_map, sim_config, generic_config
        )
        cfg = self.sim_config
        N, F = cfg.max_agents, cfg.num_features
        self.world = World(self.network, cfg, num_worlds=1)
        self.episodes = EpisodeSource(
            self.network, cfg, self.generic_config, episodes, datasets_dir
        )
        self.vehicles = _vehicles_that_can_appear(
            controlled, controlled_vehicles(controlled, N), self.episodes
        )
        self.possible_agents: list[str] = [agent_name(k) for k in self.vehicles]
        self.agents: list[str] = []
        self._vehicle_of = dict(zip(self.possible_agents, self.vehicles, strict=True))
        self.observation_spaces = {a: observation_space(cfg) for a in self.possible_agents}
        self.action_spaces = {a: spaces.Discrete(2) for a in self.possible_agents}
        self.state_space = _state_space(self.network, cfg)
        self.episode: EpisodeSpec | None = None
        self._np_random: np.random.Generator | None = None
        self._np_random_seed: int | None = None
        M = len(self.vehicles)
        self._observers = np.full((1, M), -1, np.int64)
        self._obs = np.zeros((1, M, N, F), np.float32)
        self._mask = np.zeros((1, M, N), np.bool_)
        self._actions = np.zeros((1, N), np.int64)
        self._controlled = np.zeros((1, N), np.bool_)
        self._frames = Frames(self.network, self.sim_config)

    # ------------------------------------------------------------------ PettingZoo API
    def observation_space(self, agent: str) -> spaces.Dict:
        """The observation space of ``agent`` (the same object on every call)."""
        return self.observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Discrete:
        """The action space of ``agent`` (the same object on every call)."""
        return self.action_spaces[self._check_agent(agent)]

    def vehicle_of(self, agent: str) -> int:
        """The vehicle index of ``agent`` (its slot in the world, its index in
        ``EpisodeSpec.vehicles``)."""
        return self._vehicle_of[self._check_agent(agent)]

    @property
    def np_random(self) -> np.random.Generator:
        """The env's generator (generic episodes draw from it); seeded by ``reset(seed=...)``."""
        if self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random()
        return self._np_random

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Observation], dict[str, dict[str, Any]]]:
        check_seed(seed)
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        episode, num_agents = reset_options(options)
        index = None
        if episode is None:
            episode, index = self.episodes.next(self.np_random, seed, num_agents)
        count = len(episode.vehicles)
        present = [k for k in self.vehicles if k < count]
        if not present:
            raise ConfigError(
                f"the episode has {count} vehicles: none of the controlled vehicles "
                f"{list(self.vehicles)} is in it"
            )
        self.world.load(0, episode)
        self.episode = episode
        self._controlled[0] = False
        self._controlled[0, present] = True
        self.agents = [agent_name(k) for k in present]
        extra = self.episodes.info(index)
        infos = self._infos(self.agents)
        return self._observe(self.agents), {a: {**info, **extra} for a, info in infos.items()}

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, Observation],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not self.agents:
            raise gym.error.ResetNeeded("no agent is running: call reset() before step()")
        if not isinstance(actions, dict):
            raise ConfigError(
                f"actions must be a dict of agent → action, got {type(actions).__name__}"
            )
        if actions.keys() != set(self.agents):
            missing = sorted(set(self.agents) - actions.keys())
            extra = sorted(set(actions) - set(self.agents), key=str)
            raise ConfigError(
                "actions must hold one action for each agent in env.agents"
                + (f"; missing: {', '.join(missing)}" if missing else "")
                + (f"; not running: {', '.join(map(str, extra))}" if extra else "")
            )
        self._actions[0] = 0
        for agent in self.agents:
            action = actions[agent]
            if not is_action(self.action_spaces[agent], action):
                raise ConfigError(f"{agent}: action must be 0 (stop) or 1 (go), got {action!r}")
            self._actions[0, self._vehicle_of[agent]] = int(action)
        self.world.step_vehicles(self._actions, self._controlled)
        ran = self.agents
        w = self.world
        outcomes = w.vehicle_outcome[0].tolist()
        reward = w.vehicle_reward_terms[0].sum(axis=1).tolist()
        rewards: dict[str, float] = {}
        terminated: dict[str, bool] = {}
        truncated: dict[str, bool] = {}
        for agent in ran:
            k = self._vehicle_of[agent]
            rewards[agent] = reward[k]
            terminated[agent] = outcomes[k] in (K.SUCCESS, K.COLLISION)
            truncated[agent] = outcomes[k] == K.TIMEOUT
        self.agents = [a for a in ran if not (terminated[a] or truncated[a])]
        return self._observe(ran), rewards, terminated, truncated, self._infos(ran)

    def state(self) -> NDArray[np.float32]:
        """The global state of the world: (N · 7,) float32, the rows described under **State**."""
        st, cfg = self.world.state, self.sim_config
        pose = st.horizon[0, :, 0, :]
        active = st.active[0]
        rows = np.empty((cfg.max_agents, len(STATE_COLUMNS)), np.float64)
        rows[:, 0:2] = pose[:, 0:2] / cfg.position_scale
        rows[:, 2] = np.cos(pose[:, 2])
        rows[:, 3] = np.sin(pose[:, 2])
        rows[:, 4] = np.where(st.moving[0], st.speed[0], 0.0) / cfg.velocity_scale
        rows[:, 5] = st.beta[0]
        rows[:, 6] = 1.0
        rows[~active] = 0.0
        return rows.astype(np.float32).ravel()

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        return self._frames.frame(self.world, 0)

    def close(self) -> None:
        self._frames.close()

    # ------------------------------------------------------------------ helpers
    def _check_agent(self, agent: str) -> str:
        if agent not in self._vehicle_of:
            raise ConfigError(
                f"unknown agent {agent!r}; possible agents: {', '.join(self.possible_agents)}"
            )
        return agent

    def _observe(self, agents: list[str]) -> dict[str, Observation]:
        m = len(agents)
        vehicles = [self._vehicle_of[a] for a in agents]
        self._observers[0] = -1
        self._observers[0, :m] = vehicles
        self.world.observe_vehicles(self._observers, self._obs, self._mask)
        rows = self._obs[0, :m].copy()
        masks = self._mask[0, :m].astype(np.int8)
        betas = self.world.state.beta[0, vehicles].astype(np.float32)
        return {
            a: {"agents": rows[i], "mask": masks[i], "beta": betas[i : i + 1]}
            for i, a in enumerate(agents)
        }

    def _infos(self, agents: list[str]) -> dict[str, dict[str, Any]]:
        w, st = self.world, self.world.state
        outcomes = w.vehicle_outcome[0].tolist()
        ids = st.agent_id[0].tolist()
        terms = w.vehicle_reward_terms[0].tolist()
        shared = {
            "t": int(st.t[0]),
            "num_agents": int(st.num_agents[0]),
            "background_collisions": int(st.bg_collisions[0]),
        }
        infos: dict[str, dict[str, Any]] = {}
        for agent in agents:
            k = self._vehicle_of[agent]
            info: dict[str, Any] = {"outcome": outcomes[k], "agent_id": ids[k], **shared}
            info.update(zip(_REWARD_KEYS, terms[k], strict=True))
            infos[agent] = info
        return infos


def _state_space(network: RoadNetwork, cfg: SimConfig) -> spaces.Box:
    """The bounds of :meth:`NeighborhoodParallelEnv.state` on ``network`` (see **State**)."""
    points = []
    for lane in network.lanes:
        s = np.linspace(0.0, lane.length, max(2, math.ceil(lane.length / 0.5) + 1))
        x, y, _ = lane.pose_at(s)
        points.append(np.stack([x, y], axis=1))
    xy = np.concatenate(points)
    low_xy = np.minimum(xy.min(axis=0) - _STATE_MAP_MARGIN_M, 0.0) / cfg.position_scale
    high_xy = np.maximum(xy.max(axis=0) + _STATE_MAP_MARGIN_M, 0.0) / cfg.position_scale
    low = np.array([*low_xy, -1.0, -1.0, 0.0, -1.0, 0.0])
    high = np.array([*high_xy, 1.0, 1.0, cfg.max_speed / cfg.velocity_scale, 1.0, 1.0])
    n = cfg.max_agents
    return spaces.Box(
        np.tile(low, n).astype(np.float32), np.tile(high, n).astype(np.float32), dtype=np.float32
    )


def parallel_env(**kwargs: Any) -> NeighborhoodParallelEnv:
    """PettingZoo's constructor convention: ``NeighborhoodParallelEnv(**kwargs)``."""
    return NeighborhoodParallelEnv(**kwargs)


__all__ = [
    "AGENT_PREFIX",
    "STATE_COLUMNS",
    "NeighborhoodParallelEnv",
    "agent_name",
    "controlled_vehicles",
    "parallel_env",
]
