"""A fleet: one Q-network drives k vehicles of every training world (``TrainConfig.controlled``).

:class:`FleetActor` is the :class:`~midas.learn.acting.Actor` of k > 1. In each world the first
k vehicles of the episode (the ego, then the agents in their order; fewer where the episode
holds fewer) are controlled: each acts from its own ego-centric observation
(:meth:`World.observe_vehicles <midas.sim.world.World.observe_vehicles>`) with its own driver
type β, ε-greedily (εz-greedy runs of its own), and gets the paper's reward for itself from
the multi-agent step (:meth:`World.step_vehicles <midas.sim.world.World.step_vehicles>`); the
other vehicles keep their drivers. Every (world, vehicle) pair is a stream of n-step windows,
and the transitions of all streams go into the one replay buffer. A vehicle that reaches its
goal or collides leaves its world as in the multi-agent env (its stream ends there: a finished
vehicle-episode); the world's episode ends when none of its controlled vehicles is running, and
a new one from the training mix takes its place. Random draws come from the run's exploration
stream in stream order (world by world, vehicle by vehicle), so a run is reproducible and
resumes exactly. k = 1 is the plain :class:`Actor` (:func:`make_actor`): today's recipe, bit
for bit. A fleet run validates as a fleet (:class:`midas.learn.validation.Validation`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from midas.errors import CheckpointError, ConfigError
from midas.learn.acting import Actor, Episode, TrainingSets
from midas.learn.config import CONTROLLED_ALL, TrainConfig
from midas.learn.networks import QNetwork, greedy_actions
from midas.learn.nstep import NStepWindows
from midas.learn.planner import observation_q_values
from midas.learn.replay import ReplayBuffer
from midas.learn.shaping import junction_stop_penalty
from midas.sim import kernels as K

#: The per-stream state a checkpoint holds for a fleet (each (B, k)).
_STREAM_FIELDS: tuple[str, ...] = (
    "vehicles",
    "length",
    "return",
    "explore_left",
    "explore_action",
)


def controlled_count(config: TrainConfig, max_agents: int) -> int:
    """The vehicles per world ``config.controlled`` asks for, on a simulator of
    ``max_agents`` slots.

    Raises:
        ConfigError: when it asks for more vehicles than a world holds.
    """
    if config.controlled == CONTROLLED_ALL:
        return max_agents
    k = int(config.controlled)
    if k > max_agents:
        raise ConfigError(
            f"controlled ({k}) must be at most the vehicles a world holds "
            f"(SimConfig.max_agents, {max_agents})"
        )
    return k


def make_actor(
    config: TrainConfig,
    sets: TrainingSets,
    rngs: Mapping[str, np.random.Generator],
    buffer: ReplayBuffer,
) -> Actor:
    """The actor of ``config``: the single ego's (``controlled`` 1) or a fleet's."""
    if controlled_count(config, sets.sim.max_agents) == 1:
        return Actor(config, sets, rngs, buffer)
    return FleetActor(config, sets, rngs, buffer)


class FleetActor(Actor):
    """The training worlds with k controlled vehicles each (see the module docstring)."""

    def __init__(
        self,
        config: TrainConfig,
        sets: TrainingSets,
        rngs: Mapping[str, np.random.Generator],
        buffer: ReplayBuffer,
    ) -> None:
        super().__init__(config, sets, rngs, buffer)
        B, N, F = config.num_worlds, sets.sim.max_agents, sets.sim.num_features
        self.k = k = controlled_count(config, N)
        self.windows = NStepWindows(config.n_step, config.gamma, B * k, N, F)
        #: (B, k) the slot of each world's m-th controlled vehicle (−1: the episode has fewer).
        self.vehicles = np.full((B, k), -1, np.int64)
        #: (B, N) the controlled slots, as the multi-agent step reads them.
        self.controlled = np.zeros((B, N), np.bool_)
        self.obs = np.zeros((B, k, N, F), np.float32)
        self.mask = np.zeros((B, k, N), np.bool_)
        self._next_obs = np.zeros_like(self.obs)
        self._next_mask = np.zeros_like(self.mask)
        self._actions = np.zeros((B, N), np.int64)
        #: Each stream's vehicle-episode under way: steps and return so far.
        self.v_len = np.zeros((B, k), np.int64)
        self.v_return = np.zeros((B, k))
        self.explore_left = np.zeros((B, k), np.int64)
        self.explore_action = np.zeros((B, k), np.int64)

    # ------------------------------------------------------------------ episodes
    def start_episodes(self) -> None:
        super().start_episodes()
        self._observe()

    def _start_episode(self, b: int) -> None:
        super()._start_episode(b)  # the world's episode, its kind; explore_left[b] = 0
        present = np.flatnonzero(self.world.vehicle_outcome[b] == K.RUNNING)[: self.k]
        self.vehicles[b] = -1
        self.vehicles[b, : len(present)] = present
        self.controlled[b] = False
        self.controlled[b, present] = True
        self.v_len[b] = 0
        self.v_return[b] = 0.0

    def _observe(self) -> None:
        """Every controlled vehicle's observation into :attr:`obs` and :attr:`mask`."""
        self.world.observe_vehicles(self.vehicles, self.obs, self.mask)

    # ------------------------------------------------------------------ acting
    def step(
        self, net: QNetwork, policy: QNetwork, device: torch.device, epsilon: float
    ) -> list[Episode]:
        """One multi-agent step of every world: ε/εz-greedy actions of ``net`` for every running
        controlled vehicle (greedy ones of ``policy`` in the last ``policy_worlds`` worlds), the
        completed n-step transitions into the buffer, each finished world replaced; returns the
        finished vehicle-episodes, stream by stream."""
        cfg, world, k = self.config, self.world, self.k
        B, N, F = self.vehicles.shape[0], self.obs.shape[2], self.obs.shape[3]
        slots = np.maximum(self.vehicles, 0)
        running = np.take_along_axis(world.vehicle_outcome, slots, axis=1) == K.RUNNING
        streams = np.flatnonzero(((self.vehicles >= 0) & running).reshape(-1))
        world_of, slot = streams // k, self.vehicles.reshape(-1)[streams]
        obs = self.obs.reshape(B * k, N, F)[streams]
        mask = self.mask.reshape(B * k, N)[streams]
        beta = world.state.beta[world_of, slot].astype(np.float32)
        rule = cfg.action_heads
        net.eval()
        q = observation_q_values(net, obs, mask, beta, device)
        greedy: NDArray[np.int64] = greedy_actions(q, rule).cpu().numpy()
        net.train()
        rng = self.rngs["exploration"]
        explore = rng.random(len(streams)) < epsilon
        if cfg.policy_worlds:
            own = world_of >= B - cfg.policy_worlds
            if policy is not net and own.any():
                q = observation_q_values(policy, obs[own], mask[own], beta[own], device)
                greedy[own] = greedy_actions(q, rule).cpu().numpy()
            explore[own] = False
        random_action = rng.integers(0, 2, size=len(streams))
        if cfg.explore_repeat > 1.0:
            left, saved = self.explore_left.reshape(-1), self.explore_action.reshape(-1)
            start = explore & (left[streams] == 0)
            runs = rng.geometric(1.0 / cfg.explore_repeat, size=len(streams))
            left[streams[start]] = runs[start]
            saved[streams[start]] = random_action[start]
            explore = left[streams] > 0
            random_action = saved[streams]
            left[streams[explore]] -= 1
        actions = np.where(explore, random_action, greedy).astype(np.int64)
        st = world.state
        lane = st.route_lane[world_of, slot, st.lane_slot[world_of, slot]]
        in_junction = self.junction[lane]
        self._actions[:] = 0
        self._actions[world_of, slot] = actions
        world.step_vehicles(self._actions, self.controlled)
        reward = world.vehicle_reward_terms[world_of, slot].sum(axis=1)
        if cfg.junction_stop_penalty:
            reward = reward + junction_stop_penalty(in_junction, actions, cfg.junction_stop_penalty)
        outcome = world.vehicle_outcome[world_of, slot]
        done = outcome != K.RUNNING
        terminated = (outcome == K.SUCCESS) | (outcome == K.COLLISION)
        world.observe_vehicles(self.vehicles, self._next_obs, self._next_mask)
        completed = self.windows.push(
            obs,
            mask,
            beta,
            actions,
            reward,
            self._next_obs.reshape(B * k, N, F)[streams],
            self._next_mask.reshape(B * k, N)[streams],
            terminated,
            done,
            streams=streams,
        )
        self.buffer.add(**completed)
        self.obs, self._next_obs = self._next_obs, self.obs
        self.mask, self._next_mask = self._next_mask, self.mask
        lengths, returns = self.v_len.reshape(-1), self.v_return.reshape(-1)
        lengths[streams] += 1
        returns[streams] += reward
        self.ep_len += 1
        finished = []
        for r, o in zip(streams[done], outcome[done], strict=True):
            b = int(r) // k
            episode = Episode(int(o), int(lengths[r]), self.ep_kind[b], float(returns[r]))
            self.recent.append(episode)
            finished.append(episode)
        ended = np.flatnonzero(world.done)
        self.ended_lengths = [int(self.ep_len[w]) for w in ended]
        for w in ended:
            self._start_episode(int(w))
        if len(ended):  # the new episodes' first observations; the other worlds' are current
            fresh = np.full_like(self.vehicles, -1)
            fresh[ended] = self.vehicles[ended]
            world.observe_vehicles(fresh, self._next_obs, self._next_mask)
            self.obs[ended] = self._next_obs[ended]
            self.mask[ended] = self._next_mask[ended]
        return finished

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """The single ego's state (:meth:`Actor.state_dict`) and the streams' (``fleet``)."""
        data = super().state_dict()
        data["episodes"]["explore_left"] = torch.zeros(self.config.num_worlds, dtype=torch.int64)
        data["episodes"]["explore_action"] = torch.zeros(self.config.num_worlds, dtype=torch.int64)
        data["fleet"] = {
            name: torch.from_numpy(getattr(self, _ATTRIBUTE[name]).copy())
            for name in _STREAM_FIELDS
        }
        return data

    def load_state_dict(self, data: Mapping[str, Any], source: str = "checkpoint") -> None:
        """Restore what :meth:`state_dict` saved.

        Raises:
            CheckpointError: if the saved worlds, windows or streams do not fit.
        """
        fleet = data.get("fleet")
        if not isinstance(fleet, Mapping):
            raise CheckpointError(f"{source}: lacks field 'fleet' (the controlled vehicles)")
        arrays = _stream_arrays(fleet, self.vehicles.shape, self.obs.shape[2], source)
        # The per-world exploration runs of a single ego are the streams' here.
        episodes = {
            name: value
            for name, value in data["episodes"].items()
            if name not in ("explore_left", "explore_action")
        }
        super().load_state_dict({**data, "episodes": episodes}, source)
        for name, value in arrays.items():
            getattr(self, _ATTRIBUTE[name])[...] = value
        self.controlled[:] = False
        rows, cols = np.nonzero(self.vehicles >= 0)
        self.controlled[rows, self.vehicles[rows, cols]] = True
        self._observe()


#: The actor's attribute of each field of ``fleet``.
_ATTRIBUTE = {
    "vehicles": "vehicles",
    "length": "v_len",
    "return": "v_return",
    "explore_left": "explore_left",
    "explore_action": "explore_action",
}


def _stream_arrays(
    fleet: Mapping[str, Any], shape: tuple[int, ...], slots: int, source: str
) -> dict[str, NDArray[Any]]:
    """The checked arrays of a checkpoint's ``fleet`` field (each of ``shape``)."""
    arrays: dict[str, NDArray[Any]] = {}
    for name in _STREAM_FIELDS:
        value = fleet.get(name)
        if not isinstance(value, torch.Tensor) or tuple(value.shape) != shape:
            raise CheckpointError(f"{source}: field 'fleet.{name}' must be a tensor of {shape}")
        array = value.numpy()
        if name == "return":
            if not array.dtype.kind == "f" or not np.isfinite(array).all():
                raise CheckpointError(f"{source}: field 'fleet.return' must be finite numbers")
        elif array.dtype != np.int64:
            raise CheckpointError(f"{source}: field 'fleet.{name}' must hold int64 integers")
        arrays[name] = array.astype(np.float64) if name == "return" else array
    vehicles = arrays["vehicles"]
    if ((vehicles < -1) | (vehicles >= slots)).any():
        raise CheckpointError(f"{source}: field 'fleet.vehicles' outside −1 … {slots - 1}")
    if (arrays["length"] < 0).any() or (arrays["explore_left"] < 0).any():
        raise CheckpointError(f"{source}: fields 'fleet.length', 'fleet.explore_left' below 0")
    if not np.isin(arrays["explore_action"], (0, 1)).all():
        raise CheckpointError(f"{source}: field 'fleet.explore_action' must hold actions 0 or 1")
    return arrays
