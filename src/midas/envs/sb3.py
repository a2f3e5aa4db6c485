"""Stable-Baselines3's ``VecEnv`` over the batched world: :class:`NeighborhoodSB3VecEnv`.

SB3 trains on its own vector API, not Gymnasium's (``PPO("MultiInputPolicy", gym.make_vec(...))``
is refused as "not a Gymnasium environment"), and wrapping B single envs in its ``DummyVecEnv``
steps them one by one. This adapter steps all B sub-envs as one batched world, through
:class:`~midas.envs.gym.NeighborhoodVectorEnv` (its episodes, seeding, batched resets), with SB3's
conventions: the autoreset in the same step (the observation returned for a sub-env whose
episode ended is its next episode's first; the last one is ``infos[i]["terminal_observation"]``),
``dones = terminated | truncated``, ``infos[i]["TimeLimit.truncated"]`` for a timeout, float32
rewards, and ``seed(s)`` taking effect at the next ``reset()`` (sub-env i with s + i, as
``DummyVecEnv`` seeds it). Needs the ``sb3`` extra.

    from stable_baselines3 import PPO
    from midas.envs.sb3 import NeighborhoodSB3VecEnv

    env = NeighborhoodSB3VecEnv(num_envs=256)              # Dict observation: MultiInputPolicy
    model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=2048).learn(200_000)
    flat = NeighborhoodSB3VecEnv(num_envs=256, flatten=True)   # Box (833,): MlpPolicy
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from midas.envs.common import Episodes
from midas.envs.gym import NeighborhoodVectorEnv
from midas.errors import ConfigError
from midas.names import DEFAULT_DATASETS_DIR, DEFAULT_MAP
from midas.roads.network import RoadNetwork
from midas.scenarios.generic import GenericConfig
from midas.sim.config import SimConfig

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as exc:
    raise ImportError("midas.envs.sb3 needs Stable-Baselines3: pip install 'midas[sb3]'") from exc


def flatten_observations(obs: dict[str, NDArray[Any]]) -> NDArray[np.float32]:
    """A batch of the env's Dict observations flattened as Gymnasium's ``FlattenObservation``
    flattens one (its parts in key order: ``agents`` row-major, ``beta``, ``mask``), (B, 833)."""
    b = obs["beta"].shape[0]
    return np.concatenate(
        [obs["agents"].reshape(b, -1), obs["beta"], obs["mask"].astype(np.float32)], axis=1
    ).astype(np.float32)


class NeighborhoodSB3VecEnv(VecEnv):
    """``num_envs`` copies of the Gymnasium env as one SB3 ``VecEnv`` (see the module doc).

    Args:
        num_envs: B, the number of sub-envs.
        flatten: Flat ``Box`` observations (as ``FlattenObservation``; for ``MlpPolicy``)
            instead of the ``Dict`` (``MultiInputPolicy``).
        road_map, sim_config, generic_config, episodes, datasets_dir: as
            :class:`~midas.envs.gym.NeighborhoodVectorEnv`'s.
    """

    render_mode = None

    def __init__(
        self,
        num_envs: int = 1,
        flatten: bool = False,
        road_map: str | RoadNetwork = DEFAULT_MAP,
        sim_config: SimConfig | dict[str, Any] | None = None,
        generic_config: GenericConfig | dict[str, Any] | None = None,
        episodes: Episodes | None = None,
        datasets_dir: str | os.PathLike[str] = DEFAULT_DATASETS_DIR,
    ) -> None:
        if not isinstance(flatten, bool):
            raise ConfigError(f"flatten must be True or False, got {flatten!r}")
        self.vector = NeighborhoodVectorEnv(
            num_envs=num_envs,
            road_map=road_map,
            sim_config=sim_config,
            generic_config=generic_config,
            episodes=episodes,
            datasets_dir=datasets_dir,
        )
        self.flatten = flatten
        single = self.vector.single_observation_space
        space = spaces.flatten_space(single) if flatten else single
        super().__init__(num_envs, space, spaces.Discrete(2))
        self._actions: NDArray[Any] | None = None

    @property
    def world(self) -> Any:
        """The batched world the sub-envs are."""
        return self.vector.world

    def _observe(self) -> Any:
        obs = self.vector.observation()
        return flatten_observations(obs) if self.flatten else obs

    def reset(self) -> Any:
        seeds = list(self._seeds)
        obs, infos = self.vector.reset(seed=seeds if any(s is not None for s in seeds) else None)
        self._reset_seeds()
        self.reset_infos = _per_env(infos)
        return flatten_observations(obs) if self.flatten else obs

    def step_async(self, actions: NDArray[Any]) -> None:
        # SB3's policies give (B,) or, for a Discrete space, sometimes (B, 1); the Gymnasium
        # vector env's step checks the values.
        a = np.asarray(actions)
        self._actions = a.reshape(self.num_envs) if a.shape == (self.num_envs, 1) else a

    def step_wait(self) -> tuple[Any, NDArray[np.float32], NDArray[np.bool_], list[dict[str, Any]]]:
        if self._actions is None:
            raise ConfigError("step_wait() without step_async(actions)")
        actions, self._actions = self._actions, None
        observed, reward, terminated, truncated, info = self.vector.step(actions)
        dones = terminated | truncated
        infos = _per_env(info)
        ended = np.flatnonzero(dones)
        for b in ended:
            terminal: Any = {k: v[b] for k, v in observed.items()}
            if self.flatten:
                terminal = flatten_observations({k: v[None] for k, v in terminal.items()})[0]
            infos[b]["terminal_observation"] = terminal
            infos[b]["TimeLimit.truncated"] = bool(truncated[b] and not terminated[b])
        # SB3's autoreset is in the same step: the next episodes start now (and the Gymnasium
        # vector env's own, next-step autoreset is cleared for them).
        if ended.size:
            self.vector.restart(ended)
            obs = self._observe()
        else:
            obs = flatten_observations(observed) if self.flatten else observed
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.vector.close()

    # SB3's attribute access to the sub-envs: they are one world here, so every sub-env answers
    # what the adapter holds.
    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def _get_indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices)


def _per_env(info: dict[str, Any]) -> list[dict[str, Any]]:
    """Gymnasium's batched info as SB3's list of per-env dicts (the ``_key`` masks dropped;
    numbers as Python numbers)."""
    keys = [k for k in info if not k.startswith("_")]
    columns = [np.asarray(info[k]).tolist() for k in keys]
    return [dict(zip(keys, row, strict=True)) for row in zip(*columns, strict=True)]
