"""What the Gymnasium and PettingZoo envs share: settings, spaces, reset options, episode sources."""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from midas.errors import ConfigError, DatasetError, SpecError
from midas.names import DEFAULT_DATASETS_DIR
from midas.roads.mapfile import load_map
from midas.roads.network import RoadNetwork
from midas.roads.resolve import builtin_map
from midas.scenarios.datasets import Dataset
from midas.scenarios.generic import GenericConfig, GenericEpisodes
from midas.scenarios.suite import load_suite_dataset
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import World

RESET_OPTIONS = ("episode", "num_agents")


def is_action(space: spaces.Space[Any], action: Any) -> bool:
    """Whether ``action`` is a member of the stop/go ``space``: a plain int 0 or 1 at once, the
    space deciding for the rest (numpy integers, bools), and a value the space cannot even
    convert (Gymnasium 1.1 raises OverflowError on ints past int64) is not a member."""
    if type(action) is int:
        return 0 <= action <= 1
    try:
        return bool(space.contains(action))
    except (OverflowError, TypeError, ValueError):
        return False


class Frames:
    """An env's ``rgb_array`` frames: the renderer is made at the first frame, so an env that
    never renders never imports matplotlib."""

    def __init__(self, network: RoadNetwork, sim_config: SimConfig) -> None:
        self.network = network
        self.sim_config = sim_config
        self._renderer: Any = None

    def frame(self, world: World, b: int) -> NDArray[np.uint8]:
        """World ``b``'s current frame, (H, W, 3) uint8."""
        if self._renderer is None:
            from midas.viz.render import Renderer

            self._renderer = Renderer(self.network, self.sim_config)
        frame: NDArray[np.uint8] = self._renderer.frame(world, b)
        return frame

    def close(self) -> None:
        """Drop the renderer (a later frame makes a new one)."""
        self._renderer = None


#: What an env's ``episodes`` argument may be.
Episodes = str | os.PathLike[str] | Dataset | Sequence[EpisodeSpec]


def resolve_settings(
    road_map: str | RoadNetwork,
    sim_config: SimConfig | dict[str, Any] | None,
    generic_config: GenericConfig | dict[str, Any] | None,
) -> tuple[RoadNetwork, SimConfig, GenericConfig]:
    """The map, simulator settings and generic-episode settings an env was given, checked."""
    if isinstance(road_map, RoadNetwork):
        network = road_map
    elif isinstance(road_map, str) and road_map.endswith(".json"):
        network = load_map(road_map)
    elif isinstance(road_map, str):
        network = builtin_map(road_map)
    else:
        raise ConfigError("road_map must be a built-in map name, a .json map file or a RoadNetwork")
    if sim_config is None:
        sim = SimConfig()
    elif isinstance(sim_config, SimConfig):
        sim = sim_config
    elif isinstance(sim_config, dict):
        sim = SimConfig.from_dict(sim_config)
    else:
        raise ConfigError("sim_config must be a SimConfig, a dict of its fields, or None")
    if generic_config is None:
        generic = GenericConfig(max_agents=min(25, sim.max_agents - 1))
    elif isinstance(generic_config, GenericConfig):
        generic = generic_config
    elif isinstance(generic_config, dict):
        try:
            generic = GenericConfig(**generic_config)
        except TypeError as exc:
            raise ConfigError(f"generic_config: {exc}") from None
    else:
        raise ConfigError("generic_config must be a GenericConfig, a dict of its fields, or None")
    return network, sim, generic


def observation_space(sim: SimConfig) -> spaces.Dict:
    """One vehicle's observation: ``agents`` (N, F), ``mask`` (N,), ``beta`` (1,)."""
    n, f = sim.max_agents, sim.num_features
    return spaces.Dict(
        {
            "agents": spaces.Box(-1.0, 1.0, (n, f), np.float32),
            "mask": spaces.MultiBinary(n),
            "beta": spaces.Box(-1.0, 1.0, (1,), np.float32),
        }
    )


def reset_options(options: dict[str, Any] | None) -> tuple[EpisodeSpec | None, int | None]:
    """The episode and the agent count asked for by reset ``options`` (each None when absent);
    unknown options are ignored with a warning."""
    if options is None:
        return None, None
    if not isinstance(options, dict):
        raise ConfigError("reset options must be a dict")
    unknown = sorted(map(str, set(options) - set(RESET_OPTIONS)))
    if unknown:
        # Gymnasium and PettingZoo envs ignore options they do not know (PettingZoo's API test
        # probes reset with a made-up one); a warning names them, so that a misspelt option is
        # not silently without effect.
        warnings.warn(
            f"ignored unknown reset option(s) {', '.join(map(repr, unknown))}; known: "
            f"{', '.join(RESET_OPTIONS)}",
            UserWarning,
            stacklevel=3,
        )
    episode = options.get("episode")
    if isinstance(episode, dict):
        episode = EpisodeSpec.from_dict(episode)
    if episode is not None and not isinstance(episode, EpisodeSpec):
        raise ConfigError("reset option 'episode' must be an EpisodeSpec or its dict form")
    num_agents = options.get("num_agents")
    if num_agents is not None and (not isinstance(num_agents, int) or isinstance(num_agents, bool)):
        raise ConfigError("reset option 'num_agents' must be an integer")
    return episode, num_agents


def check_seed(seed: object) -> None:
    """A reset seed is None or a non-negative integer (Gymnasium's rule for ``reset``)."""
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
    ):
        raise ConfigError(f"seed must be None or a non-negative integer, got {seed!r}")


class EpisodeSource:
    """Where an env's episodes come from when reset is given no episode.

    Without ``episodes``: a generic episode drawn from the env's generator (``num_agents``
    fixes its agent count). With ``episodes``, the data set's episodes in order: each reset takes
    the next one (the first reset the first, wrapping round at the end), and ``reset(seed=s)``
    takes episode ``s mod len(episodes)`` and goes on from there, so the same seed starts the same
    episode and a seed sweep 0 … len − 1 visits each episode once.

    With ``streams`` S > 1 (the S sub-envs of a vector env), the data set in that order is dealt
    round robin: stream i takes episodes i, i + S, i + 2S, … (mod len), so the j-th episode of
    stream i is number g = i + jS of the deal, episode ``g mod len``, and every L = len
    consecutive numbers of the deal (a pass) play each episode once. A seed s given to stream i
    restarts it at episode ``s mod len``, from where it goes on in steps of S.

    Args:
        network: The map the episodes must fit.
        sim: The simulator settings they must fit.
        generic: Settings of the generic episodes.
        episodes: None (generic episodes), a suite data-set name (``test``, ``test-interaction``,
            …, looked up in ``datasets_dir`` as ``midas eval --dataset`` does), the path of a
            data-set file, a loaded :class:`~midas.scenarios.datasets.Dataset`, or a sequence of
            episode specs.
        datasets_dir: Where ``midas datasets build`` wrote the suite.
        streams: How many sub-envs share the data set (1 for a single env).

    Raises:
        DatasetError: the data set cannot be found or read, does not fit the map or the
            simulator, or has no episode.
        ConfigError: ``episodes`` is of none of these kinds.
    """

    def __init__(
        self,
        network: RoadNetwork,
        sim: SimConfig,
        generic: GenericConfig,
        episodes: Episodes | None = None,
        datasets_dir: str | os.PathLike[str] = DEFAULT_DATASETS_DIR,
        streams: int = 1,
    ) -> None:
        if isinstance(streams, bool) or not isinstance(streams, int) or streams < 1:
            raise ConfigError(f"streams must be a positive integer, got {streams!r}")
        self.generator = GenericEpisodes(network, sim, generic)
        self.streams = streams
        #: The data set's name (None for generic episodes).
        self.name: str | None = None
        #: The data set's episodes and their ids, in order (empty for generic episodes).
        self.specs: tuple[EpisodeSpec, ...] = ()
        self.ids: tuple[str, ...] = ()
        #: The index of each stream's next episode.
        self._cursors = list(range(streams))
        if episodes is None:
            return
        if not isinstance(datasets_dir, str | os.PathLike):
            raise ConfigError(f"datasets_dir must be a directory path, got {datasets_dir!r}")
        checked = isinstance(episodes, str | os.PathLike)
        if isinstance(episodes, str | os.PathLike):
            # Loading checks every episode against the map and the simulator.
            episodes = load_suite_dataset(os.fspath(episodes), network, datasets_dir, sim)
        if isinstance(episodes, Dataset):
            self.name = episodes.name
            self.ids = tuple(r.id for r in episodes.episodes)
            self.specs = tuple(episodes.specs)
        elif isinstance(episodes, Sequence) and not isinstance(episodes, str):
            if not all(isinstance(e, EpisodeSpec) for e in episodes):
                raise ConfigError("episodes: every item of a sequence must be an EpisodeSpec")
            self.name = "episodes"
            self.ids = tuple(str(k) for k in range(len(episodes)))
            self.specs = tuple(episodes)
        else:
            raise ConfigError(
                "episodes must be None, a suite data-set name, a data-set file, a Dataset or a "
                f"sequence of EpisodeSpec, got {type(episodes).__name__}"
            )
        if not self.specs:
            raise DatasetError(f"data set {self.name!r} has no episodes")
        if not checked:
            for spec, episode_id in zip(self.specs, self.ids, strict=True):
                try:
                    spec.validate(network, sim)
                except SpecError as exc:
                    raise DatasetError(f"{self.name}, episode {episode_id}: {exc}") from None
        self._cursors = [i % len(self.specs) for i in range(streams)]

    @property
    def from_dataset(self) -> bool:
        """Whether the episodes are a data set's (not generic)."""
        return bool(self.specs)

    def next(
        self,
        rng: np.random.Generator,
        seed: int | None,
        num_agents: int | None,
        stream: int = 0,
    ) -> tuple[EpisodeSpec, int | None]:
        """The next episode and its index in the data set (None for a generic episode).

        Args:
            rng: The env's generator (generic episodes draw from it).
            seed: The seed reset was given, if any (picks the data set's episode).
            num_agents: Agent count of a generic episode (reset option ``num_agents``).
            stream: Which stream takes the episode, in [0, streams).
        """
        if not self.specs:
            return self.generator.draw(rng, num_agents), None
        if num_agents is not None:
            raise ConfigError(
                f"reset option 'num_agents' applies to generic episodes; this env plays the "
                f"episodes of data set {self.name!r}"
            )
        index = self._cursors[stream] if seed is None else int(seed) % len(self.specs)
        self._cursors[stream] = (index + self.streams) % len(self.specs)
        return self.specs[index], index

    def info(self, index: int | None) -> dict[str, Any]:
        """Reset-info entries naming a data set's episode (none for a generic one)."""
        if index is None:
            return {}
        return {"dataset": self.name, "episode_index": index, "episode_id": self.ids[index]}
