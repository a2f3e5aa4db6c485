"""Gymnasium adapters over the batched world: ``midas/Neighborhood-v0`` and its native vector env.

Both are thin: one :class:`~midas.sim.world.World` (B = 1 or B = ``num_envs``) does the work.
"""

from __future__ import annotations

import os
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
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
from midas.sim.config import REWARD_TERMS, SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import OUTCOMES, World

Observation = dict[str, NDArray[Any]]


class NeighborhoodEnv(gym.Env[Observation, np.int64]):
    """The ego drives through the neighbourhood map; every other vehicle runs the TTC Oracle.

    **Action** ``Discrete(2)``: 0 = stop, 1 = go (drive v = 2.7β + 8.3 m/s along the route for
    one 0.1 s step).

    **Observation** ``Dict``:

    - ``agents``: (N, F) float32 in [−1, 1], N = 26 rows: row 0 is the ego, then the agents whose
      footprint gap to the ego is within 10 m, nearest first; unused rows are zero. Each row, in
      the ego's frame (x forward, y left), with the groups of ``SimConfig.features`` in this order:
      position (2: x, y / 25 m), velocity (2: the agent's velocity minus the ego's / 22 m/s; the
      ego's row holds its own velocity), heading (2: cos, sin of the heading relative to the
      ego's), waypoints (2K: K = 10 points of the agent's route ahead, 1 m apart, / 25 m), ttc
      (4: tanh(τ/2) of the TTC with the ego for (current, current), (ego stops, agent goes), (ego
      goes, agent stops), (both go); 1 = no collision within 2 s), gap (1: tanh(d/2) of the
      footprint gap d to the ego; 0 in the ego's row). Positions and velocities are clipped to
      [−1, 1]. F = 31 with every group on.
    - ``mask``: (N,) int8, 1 where a row holds a vehicle (row 0 always).
    - ``beta``: (1,) float32, the ego's driver type β ∈ [−1, 1]. Other agents' β are never
      observed.

    **Reward**: the sum of the terms in ``info["reward_<term>"]`` (see
    :class:`~midas.sim.config.RewardConfig`): time −0.05β − 0.15 every step; speed 0.5β + 1.5 when
    the ego moved; stalemate −0.5β − 1.5 while it and its neighbours stand still; collision
    −5β − 45; timeout −5β − 20 at the time limit; follow tanh(d/2) − 1 while the car ahead on its
    route is within 10 m.

    **Termination**: ``terminated`` when the ego reaches the end of its route (success) or
    collides; ``truncated`` at 200 steps (timeout). ``info`` holds ``outcome`` (0 running,
    1 success, 2 collision, 3 timeout; 4, no episode, only before the first reset), ``t``,
    ``num_agents``, ``background_collisions`` (agents removed by collisions among themselves)
    and the reward terms. A step after the episode ended raises ``gymnasium.error.ResetNeeded``.

    **Reset** ``options``: ``{"episode": EpisodeSpec | dict}`` starts that episode. Otherwise,
    without ``episodes``, a generic episode is drawn from ``self.np_random`` (``{"num_agents": n}``
    fixes its agent count); with ``episodes`` (``gymnasium.make("midas/Neighborhood-v0",
    episodes="test-interaction")``), the data set's episodes are played in order, one per reset,
    and ``reset(seed=s)`` starts episode ``s mod len`` (see
    :class:`~midas.envs.common.EpisodeSource`); the reset ``info`` then names it (``dataset``,
    ``episode_index``, ``episode_id``). Other options are ignored with a ``UserWarning`` that
    names them.

    Args:
        render_mode: None or ``"rgb_array"``. ``gymnasium.make(..., render_mode="human")``
            shows the frames in a window: Gymnasium wraps the env in its ``HumanRendering``
            (pygame, which the ``peers`` extra installs); the class itself refuses ``"human"``.
        road_map: Built-in map name, path of a ``.json`` map file, or a RoadNetwork.
        sim_config: Simulator settings (SimConfig or a dict of its fields).
        generic_config: Settings of the generic episodes drawn at reset.
        episodes: None (generic episodes), a suite data-set name (looked up in ``datasets_dir``),
            a data-set file, a Dataset or a sequence of EpisodeSpec.
        datasets_dir: Where ``midas datasets build`` wrote the suite (default ``datasets``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012 (Gymnasium API)

    def __init__(
        self,
        render_mode: str | None = None,
        road_map: str | RoadNetwork = DEFAULT_MAP,
        sim_config: SimConfig | dict[str, Any] | None = None,
        generic_config: GenericConfig | dict[str, Any] | None = None,
        episodes: Episodes | None = None,
        datasets_dir: str | os.PathLike[str] = DEFAULT_DATASETS_DIR,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.network, self.sim_config, self.generic_config = resolve_settings(
            road_map, sim_config, generic_config
        )
        self.world = World(self.network, self.sim_config, num_worlds=1)
        self.episodes = EpisodeSource(
            self.network, self.sim_config, self.generic_config, episodes, datasets_dir
        )
        self.generator = self.episodes.generator
        self.observation_space = observation_space(self.sim_config)  # type: ignore[assignment]
        self.action_space = spaces.Discrete(2)
        self.episode: EpisodeSpec | None = None
        self._frames = Frames(self.network, self.sim_config)
        self._action = np.zeros(1, np.int64)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        check_seed(seed)
        super().reset(seed=seed)
        episode, num_agents = reset_options(options)
        index = None
        if episode is None:
            episode, index = self.episodes.next(self.np_random, seed, num_agents)
        self.world.load(0, episode)
        self.episode = episode
        return self._observation(), {**self._info(), **self.episodes.info(index)}

    def step(
        self, action: np.int64 | int
    ) -> tuple[Observation, SupportsFloat, bool, bool, dict[str, Any]]:
        if self.episode is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        outcome = int(self.world.state.outcome[0])
        if OUTCOMES[outcome] != "running":
            raise gym.error.ResetNeeded(
                f"the episode is over ({OUTCOMES[outcome]} at step "
                f"{int(self.world.state.t[0])}): call reset() before step()"
            )
        if not is_action(self.action_space, action):
            raise ConfigError(f"action must be 0 (stop) or 1 (go), got {action!r}")
        self._action[0] = int(action)
        self.world.step(self._action)
        w = self.world
        return (
            self._observation(),
            float(w.reward_terms[0].sum()),
            bool(w.terminated[0]),
            bool(w.truncated[0]),
            self._info(),
        )

    def _observation(self) -> Observation:
        w = self.world
        return {
            "agents": w.obs[0].copy(),
            "mask": w.mask[0].astype(np.int8),
            "beta": np.array([w.ego_beta[0]], np.float32),
        }

    def _info(self) -> dict[str, Any]:
        return _info_at(self.world, 0)

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        return self._frames.frame(self.world, 0)

    def close(self) -> None:
        self._frames.close()


def _info_at(world: World, b: int) -> dict[str, Any]:
    st = world.state
    info: dict[str, Any] = {
        "outcome": int(st.outcome[b]),
        "t": int(st.t[b]),
        "num_agents": int(st.num_agents[b]),
        "background_collisions": int(st.bg_collisions[b]),
    }
    for k, name in enumerate(REWARD_TERMS):
        info[f"reward_{name}"] = float(world.reward_terms[b, k])
    return info


#: What to do instead of the single env's reset options, which the vector env refuses: a reset
#: starts B episodes and autoreset starts more, which one option for all would not describe.
_VECTOR_OPTION_HINTS = {
    "episode": (
        "to play given episodes, pass them to the constructor (episodes=[spec, ...] or a data-set "
        "name): the sub-envs share them round robin"
    ),
    "num_agents": (
        "to fix the agent count of every generic episode, autoresets included, pass "
        "generic_config={'min_agents': n, 'max_agents': n}"
    ),
}


class NeighborhoodVectorEnv(VectorEnv[Observation, NDArray[np.int64], NDArray[Any]]):
    """``num_envs`` copies of :class:`NeighborhoodEnv` stepped as one batched world.

    Spaces, reward and termination are those of the single env, batched on a leading axis.
    ``info`` holds the single env's keys as (num_envs,) arrays, each with its ``_key`` mask (all
    True).

    **Episodes**: without ``episodes``, every sub-env draws generic episodes from its own
    generator. With ``episodes`` (as the single env's: ``gymnasium.make_vec(
    "midas/Neighborhood-v0", num_envs=B, vectorization_mode="vector_entry_point",
    episodes="test-interaction")``), the data set's L episodes are dealt round robin: sub-env i
    plays episodes i, i + B, i + 2B, … (mod L), in order, wrapping round. Taken together, the
    sub-envs' j-th episodes are numbers jB … jB + B − 1 of the single env's order, so each pass of
    L numbers plays every episode once (when B divides L, a pass is L / B episodes of every
    sub-env). Every ``info`` then also holds ``dataset``, ``episode_index`` and ``episode_id`` (the
    single env's reset keys, as object, int64 and object arrays) of the episode each sub-env's
    returned observation belongs to: on the step that ends an episode, that episode; on the step
    after, the new one.

    **Reset** ``reset(seed=s)``: generic episodes draw from generators spawned from ``s``
    (``numpy.random.SeedSequence(s).spawn(B)``); data-set episodes restart the deal at episode
    ``s mod L`` (sub-env i at ``(s + i) mod L``, as Gymnasium seeds sub-env i of a synchronous
    vector env with s + i). A list of B seeds seeds sub-env i with ``seed[i]`` (its generator, or
    episode ``seed[i] mod L``). Without a seed, the generators go on and every sub-env starts its
    next episode, unfinished ones too. Reset options are refused with a ConfigError (one option
    for B episodes and their autoresets would be ambiguous); for the single env's ``episode`` and
    ``num_agents`` it names the constructor argument to use instead.

    **Autoreset** follows Gymnasium's default ``NEXT_STEP`` mode: the step after a sub-env's
    episode ends returns the first observation of that sub-env's next episode (reward 0, not
    terminated, not truncated), taken as ``reset()`` without a seed takes it: the next episode of
    its deal, or a generic episode drawn from its generator. The action given for that sub-env in
    that step is ignored.

    Args:
        num_envs: B, the number of sub-envs.
        render_mode: None or ``"rgb_array"``.
        road_map: Built-in map name, path of a ``.json`` map file, or a RoadNetwork.
        sim_config: Simulator settings (SimConfig or a dict of its fields).
        generic_config: Settings of the generic episodes.
        episodes: None (generic episodes), a suite data-set name (looked up in ``datasets_dir``),
            a data-set file, a Dataset or a sequence of EpisodeSpec (see
            :class:`~midas.envs.common.EpisodeSource`).
        datasets_dir: Where ``midas datasets build`` wrote the suite (default ``datasets``).
    """

    metadata = {  # noqa: RUF012 (Gymnasium API)
        "render_modes": ["rgb_array"],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        render_mode: str | None = None,
        road_map: str | RoadNetwork = DEFAULT_MAP,
        sim_config: SimConfig | dict[str, Any] | None = None,
        generic_config: GenericConfig | dict[str, Any] | None = None,
        episodes: Episodes | None = None,
        datasets_dir: str | os.PathLike[str] = DEFAULT_DATASETS_DIR,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None and render_mode != "rgb_array":
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.network, self.sim_config, self.generic_config = resolve_settings(
            road_map, sim_config, generic_config
        )
        self.world = World(self.network, self.sim_config, num_worlds=num_envs)
        self.episodes = EpisodeSource(
            self.network,
            self.sim_config,
            self.generic_config,
            episodes,
            datasets_dir,
            streams=num_envs,
        )
        self.generator = self.episodes.generator
        self.single_observation_space = observation_space(self.sim_config)
        self.single_action_space = spaces.Discrete(2)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(num_envs)]
        #: The ``EpisodeSource.info`` entries of each sub-env's episode (data-set episodes only):
        #: int64 arrays for integers, object arrays for names (as Gymnasium batches infos).
        first = self.episodes.info(0) if self.episodes.from_dataset else {}
        self._episode_info: dict[str, NDArray[Any]] = {
            key: np.zeros(num_envs, np.int64)
            if isinstance(value, int)
            else np.full(num_envs, None, object)
            for key, value in first.items()
        }
        self._needs_reset = np.zeros(num_envs, np.bool_)
        self._started = False
        self._frames = Frames(self.network, self.sim_config)
        #: A data set's episodes as the state arrays they start with: the sub-envs that restart
        #: in a step load in one compiled call (generic episodes are drawn one by one).
        self._pack = (
            self.world.pack(self.episodes.specs, validate=False)
            if self.episodes.from_dataset
            else None
        )

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        self._refuse_options(options)
        if isinstance(seed, list):
            if len(seed) != self.num_envs:
                raise ConfigError(
                    f"a list of seeds must have one seed per sub-env ({self.num_envs}), got "
                    f"{len(seed)}"
                )
            for s in seed:
                check_seed(s)
            seeds = list(seed)
            for b, s in enumerate(seeds):
                if s is not None:
                    self._rngs[b] = np.random.default_rng(s)
        else:
            check_seed(seed)
            if seed is None:
                seeds = [None] * self.num_envs
            else:
                seeds = [int(seed) + b for b in range(self.num_envs)]
                children = np.random.SeedSequence(int(seed)).spawn(self.num_envs)
                self._rngs = [np.random.default_rng(c) for c in children]
        specs = [self._next_episode(b, s) for b, s in enumerate(seeds)]
        self.world.reset(specs, validate=False)
        self._needs_reset[:] = False
        self._started = True
        return self.observation(), self.infos()

    @staticmethod
    def _refuse_options(options: dict[str, Any] | None) -> None:
        if options is None or (isinstance(options, dict) and not options):
            return
        if not isinstance(options, dict):
            raise ConfigError(f"reset options must be a dict, got {type(options).__name__}")
        names = sorted(map(str, options))
        hints = [_VECTOR_OPTION_HINTS[name] for name in names if name in _VECTOR_OPTION_HINTS]
        raise ConfigError(
            f"the vector env takes no reset options, got {', '.join(map(repr, names))}"
            + "".join(f"; {hint}" for hint in hints)
        )

    def _next_episode(self, b: int, seed: int | None) -> EpisodeSpec:
        """Sub-env b's next episode (``seed``: restart its deal there), its info recorded."""
        return self._next(b, seed)[0]

    def _next(self, b: int, seed: int | None) -> tuple[EpisodeSpec, int | None]:
        """Sub-env b's next episode and its index in the data set (None: a generic one)."""
        spec, index = self.episodes.next(self._rngs[b], seed, None, stream=b)
        for key, value in self.episodes.info(index).items():
            self._episode_info[key][b] = value
        return spec, index

    def step(
        self, actions: NDArray[np.int64]
    ) -> tuple[
        Observation, NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]
    ]:
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = np.asarray(actions)
        # Exactly 0 or 1, of an integer or bool dtype: 0.9 or 1.7 is not truncated to an action.
        if (
            a.shape != (self.num_envs,)
            or a.dtype.kind not in "iub"
            or not np.all((a == 0) | (a == 1))
        ):
            raise ConfigError(
                f"actions must be an array of {self.num_envs} integers, each 0 or 1, got "
                f"{repr(actions)[:80]}"
            )
        a = a.astype(np.int64)
        restart = np.flatnonzero(self._needs_reset)
        self.world.step(a)
        self.restart(restart)
        w = self.world
        reward = w.reward_terms.sum(axis=1)
        terminated = w.terminated.copy()
        truncated = w.truncated.copy()
        reward[restart] = 0.0
        terminated[restart] = False
        truncated[restart] = False
        self._needs_reset = terminated | truncated
        return self.observation(), reward, terminated, truncated, self.infos()

    def restart(self, envs: NDArray[np.integer]) -> None:
        """Start the next episode of each sub-env of ``envs`` (indices), as an autoreset does: a
        data set's in one compiled call, generic ones drawn one by one. (The SB3 VecEnv, whose
        autoreset is in the same step, calls it too.)"""
        if not envs.size:
            return
        self._needs_reset[envs] = False
        if self._pack is not None:
            indices = np.array([self._next(int(b), None)[1] for b in envs], np.int64)
            self.world.load_packed(envs, indices, self._pack)
        else:
            for b in envs:
                self.world.load(int(b), self._next_episode(int(b), None), validate=False)

    def observation(self) -> Observation:
        """Every sub-env's observation now, batched (what :meth:`step` returns)."""
        w = self.world
        return {
            "agents": w.obs.copy(),
            "mask": w.mask.astype(np.int8),
            "beta": w.ego_beta.astype(np.float32)[:, None],
        }

    def infos(self) -> dict[str, Any]:
        """Every sub-env's info now, batched (what :meth:`step` returns)."""
        st, w = self.world.state, self.world
        info: dict[str, Any] = {
            "outcome": st.outcome.astype(np.int64),
            "t": st.t.copy(),
            "num_agents": st.num_agents.astype(np.int64),
            "background_collisions": st.bg_collisions.copy(),
        }
        for k, name in enumerate(REWARD_TERMS):
            info[f"reward_{name}"] = w.reward_terms[:, k].copy()
        for key, values in self._episode_info.items():
            info[key] = values.copy()
        everyone = np.ones(self.num_envs, np.bool_)
        info.update({f"_{key}": everyone for key in list(info)})
        return info

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        if self.render_mode != "rgb_array":
            return None
        return tuple(self._frames.frame(self.world, b) for b in range(self.num_envs))


__all__ = ["OUTCOMES", "NeighborhoodEnv", "NeighborhoodVectorEnv"]
