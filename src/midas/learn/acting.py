"""Acting in the training worlds: the data sets, the training mix, ε/εz-greedy actions, n-step
transitions into the replay buffer and the episodes' bookkeeping.

An :class:`Actor` holds a run's ``num_worlds`` worlds and everything that acting in them keeps
from one step to the next: the episodes under way (their length, return, kind and exploratory
runs), the n-step windows (:mod:`midas.learn.nstep`) and the last 100 finished episodes. One
:meth:`Actor.step` picks an action for every ego (greedy in the average of the two heads, or a
random one with probability ε), steps the worlds, pushes the transitions whose windows completed
into the replay buffer and replaces each finished episode by a new one from the training mix; it
returns the finished episodes, whose counting and logging are the trainer's.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from midas.errors import CheckpointError, ConfigError
from midas.evaluate.metrics import episode_metrics
from midas.learn.config import TrainConfig
from midas.learn.networks import QNetwork, greedy_actions
from midas.learn.nstep import NStepWindows
from midas.learn.planner import q_values
from midas.learn.replay import ReplayBuffer
from midas.learn.shaping import ego_in_junction, junction_lanes, junction_stop_penalty
from midas.names import DEFAULT_DATASETS_DIR
from midas.roads.network import RoadNetwork
from midas.scenarios.datasets import Dataset
from midas.scenarios.generic import GenericEpisodes
from midas.scenarios.suite import TrainingMix, load_suite_dataset
from midas.sim.config import SimConfig
from midas.sim.spec import MAX_SEED
from midas.sim.world import World

#: How many finished training episodes the training metrics are taken over.
RECENT_EPISODES = 100


@dataclasses.dataclass(frozen=True)
class TrainingSets:
    """The data sets a run trains and validates on, read for one map and simulator settings.

    Attributes:
        road: The map the episodes are on.
        sim: The simulator settings they were checked against.
        collision: ``train-collision``, a part of the training mix.
        interaction: ``train-interaction``, a part of the training mix.
        validation: ``validation``, whose spread subset picks the best policy.
    """

    road: RoadNetwork
    sim: SimConfig
    collision: Dataset
    interaction: Dataset
    validation: Dataset

    @classmethod
    def load(
        cls,
        datasets_dir: str | Path = DEFAULT_DATASETS_DIR,
        road: RoadNetwork | None = None,
        sim: SimConfig | None = None,
    ) -> TrainingSets:
        """The suite's three training data sets, written by ``midas datasets build`` into
        ``datasets_dir`` (default map: the built-in one; default settings: ``SimConfig()``).

        Raises:
            DatasetError: if the suite is missing or a set does not fit ``road`` and ``sim``.
        """
        from midas.roads.resolve import builtin_map

        road = road if road is not None else builtin_map()
        sim = sim if sim is not None else SimConfig()
        collision, interaction, validation = (
            load_suite_dataset(name, road, datasets_dir, sim)
            for name in ("train-collision", "train-interaction", "validation")
        )
        return cls(road, sim, collision, interaction, validation)

    def hashes(self) -> dict[str, str]:
        """Each set's content hash by its name (what ``run.json`` and a checkpoint record)."""
        return {
            d.name: d.content_hash() for d in (self.collision, self.interaction, self.validation)
        }


@dataclasses.dataclass(frozen=True)
class Episode:
    """A finished training episode.

    Attributes:
        outcome: How it ended (``midas.sim.kernels`` ``SUCCESS``, ``COLLISION``, ``TIMEOUT``).
        length: Its steps.
        kind: Where the training mix drew it from (``generic``, ``collision``, ``interaction``).
        total_reward: The sum of its rewards (undiscounted, shaping included).
    """

    outcome: int
    length: int
    kind: str
    total_reward: float

    def to_list(self) -> list[Any]:
        """``[outcome, length, kind, total_reward]``, as a checkpoint's ``recent`` holds it."""
        return [self.outcome, self.length, self.kind, self.total_reward]

    @classmethod
    def from_list(cls, entry: Iterable[Any]) -> Episode:
        """The episode that :meth:`to_list` wrote."""
        outcome, length, kind, total_reward = entry
        return cls(int(outcome), int(length), str(kind), float(total_reward))


def episode_rates(episodes: Iterable[Episode]) -> dict[str, float]:
    """Success, collision and timeout rates (%), time to finish and mean return of
    ``episodes`` (empty when there are none)."""
    episodes = list(episodes)
    if not episodes:
        return {}
    outcome = np.array([e.outcome for e in episodes])
    length = np.array([e.length for e in episodes])
    return {
        **episode_metrics(outcome, length),
        "return": float(np.mean([e.total_reward for e in episodes])),
    }


class Actor:
    """The training worlds and what acting in them keeps (see the module docstring).

    Args:
        config: The run's settings (worlds, mix, exploration, n-step, shaping, traffic).
        sets: The training data sets and their map and simulator settings.
        rngs: The run's random streams; the actor draws from ``episodes``, ``exploration``
            and, where the traffic varies, ``traffic``.
        buffer: Where the completed n-step transitions go.
    """

    def __init__(
        self,
        config: TrainConfig,
        sets: TrainingSets,
        rngs: Mapping[str, np.random.Generator],
        buffer: ReplayBuffer,
    ) -> None:
        self.config = config
        self.rngs = rngs
        self.buffer = buffer
        self.mix = TrainingMix(
            GenericEpisodes(sets.road, sets.sim), sets.collision, sets.interaction, config.mix
        )
        #: The training episodes' varied traffic (TrainConfig.car_follower_agents,
        #: agent_ttc_scale), there only when it varies anything.
        self.traffic = config.traffic_variety()
        N, Fdim = sets.sim.max_agents, sets.sim.num_features
        self.windows = NStepWindows(config.n_step, config.gamma, config.num_worlds, N, Fdim)
        # Serial kernels: acting is a small part of the work, and the parallel kernels' OpenMP
        # workers spin after each step, starving torch's updates on a small machine.
        training_sim = sets.sim
        if config.action_noise:  # TrainConfig.action_noise: training episodes only, not validation
            training_sim = dataclasses.replace(sets.sim, action_noise=config.action_noise)
        self.world = World(sets.road, training_sim, num_worlds=config.num_worlds, parallel=False)
        self.junction = junction_lanes(sets.road)
        B = config.num_worlds
        #: The episodes under way: (B,) steps so far, return so far, the mix's kind.
        self.ep_len = np.zeros(B, np.int64)
        self.ep_return = np.zeros(B)
        self.ep_kind = [""] * B
        # εz-greedy (TrainConfig.explore_repeat): steps left of each world's exploratory run.
        self.explore_left = np.zeros(B, np.int64)
        self.explore_action = np.zeros(B, np.int64)
        #: The last RECENT_EPISODES finished training episodes.
        self.recent: deque[Episode] = deque(maxlen=RECENT_EPISODES)
        #: The steps of each world episode the last :meth:`step` ended, in world order (what
        #: the ``episodes`` update schedule owes updates for).
        self.ended_lengths: list[int] = []

    def start_episodes(self) -> None:
        """A fresh episode from the training mix in every world (a new run's start)."""
        for b in range(self.config.num_worlds):
            self._start_episode(b)

    def _start_episode(self, b: int) -> None:
        kind, spec = self.mix.draw(self.rngs["episodes"])
        if self.config.action_noise:
            # The noise is a hash of the episode's seed: a data-set episode drawn again gets
            # other flips.
            seed = int(self.rngs["episodes"].integers(0, MAX_SEED, dtype=np.uint64, endpoint=True))
            spec = dataclasses.replace(spec, seed=seed)
        if self.traffic.varies:
            spec = self.traffic.apply(spec, self.rngs["traffic"])
        self.world.load(b, spec, validate=False)
        self.ep_len[b] = 0
        self.ep_return[b] = 0.0
        self.ep_kind[b] = kind
        self.explore_left[b] = 0

    def step(
        self, net: QNetwork, policy: QNetwork, device: torch.device, epsilon: float
    ) -> list[Episode]:
        """One step of every world: ε/εz-greedy actions of ``net`` (greedy ones of ``policy``
        in the last ``policy_worlds`` worlds), the completed n-step transitions into the
        buffer, each finished episode replaced; returns the finished ones, in world order."""
        cfg, world = self.config, self.world
        B = cfg.num_worlds
        net.eval()
        rule = cfg.action_heads
        greedy = greedy_actions(q_values(net, world, device), rule).cpu().numpy()
        net.train()
        rng = self.rngs["exploration"]
        explore = rng.random(B) < epsilon
        if cfg.policy_worlds:
            # The last worlds: the evaluated policy, greedy (TrainConfig.policy_worlds).
            own = slice(B - cfg.policy_worlds, B)
            if policy is not net:
                q = q_values(policy, world, device)
                greedy[own] = greedy_actions(q, rule).cpu().numpy()[own]
            explore[own] = False
        random_action = rng.integers(0, 2, size=B)
        if cfg.explore_repeat > 1.0:
            # εz-greedy: a world exploring keeps its random action for its drawn run of steps.
            start = explore & (self.explore_left == 0)
            runs = rng.geometric(1.0 / cfg.explore_repeat, size=B)
            self.explore_left[start] = runs[start]
            self.explore_action[start] = random_action[start]
            explore = self.explore_left > 0
            random_action = self.explore_action
            self.explore_left[explore] -= 1
        actions = np.where(explore, random_action, greedy).astype(np.int64)
        obs, mask = world.obs.copy(), world.mask.copy()
        beta = world.ego_beta.astype(np.float32)
        st = world.state
        in_junction = ego_in_junction(st.route_lane, st.lane_slot, self.junction)
        world.step(actions)
        reward = world.reward
        if cfg.junction_stop_penalty:
            reward = reward + junction_stop_penalty(in_junction, actions, cfg.junction_stop_penalty)
        done = world.done
        completed = self.windows.push(
            obs, mask, beta, actions, reward, world.obs, world.mask, world.terminated, done
        )
        self.buffer.add(**completed)
        self.ep_len += 1
        self.ep_return += reward
        finished = []
        for b in np.flatnonzero(done):
            episode = Episode(
                int(world.state.outcome[b]),
                int(self.ep_len[b]),
                self.ep_kind[b],
                float(self.ep_return[b]),
            )
            self.recent.append(episode)
            finished.append(episode)
            self._start_episode(int(b))
        self.ended_lengths = [e.length for e in finished]
        return finished

    def state_dict(self) -> dict[str, Any]:
        """The worlds' state, the episodes under way, the n-step windows and the recent
        episodes, as a checkpoint holds them; :meth:`load_state_dict` restores them."""
        world = {
            k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in self.world.snapshot().items()
        }
        world["seed"] = world["seed"].view(torch.int64)
        return {
            "world": world,
            "episodes": {
                "length": torch.from_numpy(self.ep_len.copy()),
                "return": torch.from_numpy(self.ep_return.copy()),
                "kind": list(self.ep_kind),
                "explore_left": torch.from_numpy(self.explore_left.copy()),
                "explore_action": torch.from_numpy(self.explore_action.copy()),
            },
            "nstep": self.windows.state_dict(),
            "recent": [e.to_list() for e in self.recent],
        }

    def load_state_dict(self, data: Mapping[str, Any], source: str = "checkpoint") -> None:
        """Restore what :meth:`state_dict` saved (``source`` names the checkpoint in errors).

        Raises:
            CheckpointError: if the saved worlds or the n-step windows do not fit.
        """
        world = {k: v.numpy() for k, v in data["world"].items()}
        if "seed" not in world:
            raise CheckpointError(f"{source}: the saved worlds lack field 'seed'; cannot resume")
        world["seed"] = world["seed"].view(np.uint64)
        try:
            self.world.restore(world)
        except ConfigError as error:
            raise CheckpointError(f"{source}: the saved worlds: {error}; cannot resume") from None
        self.ep_len[:] = data["episodes"]["length"].numpy()
        self.ep_return[:] = data["episodes"]["return"].numpy()
        self.ep_kind = list(data["episodes"]["kind"])
        if "explore_left" in data["episodes"]:  # absent before explore_repeat existed (all 0)
            self.explore_left[:] = data["episodes"]["explore_left"].numpy()
            self.explore_action[:] = data["episodes"]["explore_action"].numpy()
        self.recent = deque(map(Episode.from_list, data["recent"]), maxlen=RECENT_EPISODES)
        try:
            self.windows.load_state_dict(data["nstep"])
        except ConfigError as error:
            raise CheckpointError(f"{source}: {error}; cannot resume") from None
