"""Replays of fleet episodes for the HTML viewer (:mod:`midas.viz.html`).

:func:`fleet_replays` runs each episode through :func:`midas.evaluate.fleet.fleet_rollout`
itself, with a :class:`~midas.evaluate.fleet.FleetStepHook` that records every step: the same
policy calls, the same controlled vehicles and the same steps as the evaluation, so a page shows
what the fleet's evaluation scored. The viewer is built around one vehicle (slot 0, the ego's
place: its route, actions, reward, TTCs and observation range); a fleet's page follows the
vehicle that finishes last (:func:`followed_vehicle`), present in every frame since no vehicle
enters mid-episode, and marks the vehicles the policy drove (:attr:`Replay.learned`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.evaluate.fleet import FleetPolicy, FleetRecords, fleet_rollout
from midas.evaluate.runner import observation_reach, vehicles_in_range
from midas.evaluate.trace import SCENE_HYPOTHESIS_INDEX
from midas.roads.network import RoadNetwork
from midas.scenarios.datasets import Dataset
from midas.sim import kernels as K
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import OUTCOMES, World
from midas.viz.html import Replay

#: Fleet episodes recorded at once: each holds its whole TTC table (3 × N × N) at every step.
FLEET_REPLAY_WORLDS = 8


def followed_vehicle(
    outcome: NDArray[np.int8], learned: NDArray[np.bool_], finish_step: NDArray[np.int64]
) -> int:
    """The slot a fleet episode's replay follows: the vehicle that finished last (``outcome``,
    ``learned``, ``finish_step``: (N,), one episode's row of :class:`FleetRecords`); among
    those that finished together the lowest learned slot, else the lowest slot."""
    present = outcome != K.EMPTY
    if not present.any():
        raise ConfigError("an episode without vehicles has none to follow")
    last = present & (finish_step == finish_step[present].max())
    learned_last = np.flatnonzero(last & learned)
    return int(learned_last[0] if learned_last.size else np.flatnonzero(last)[0])


class _FleetScenes:
    """The whole scene of every step of one batch of fleet episodes (a
    :class:`~midas.evaluate.fleet.FleetStepHook`): B worlds that start together, so step k of
    every episode is the k-th step recorded."""

    def __init__(self, num_worlds: int, num_slots: int) -> None:
        B, N = num_worlds, num_slots
        self.agent_id = np.full((B, N), -1, np.int32)
        self.final_poses = np.zeros((B, N, 3))
        self.final_active = np.zeros((B, N), np.bool_)
        self.poses: list[NDArray[np.float64]] = []
        self.active: list[NDArray[np.bool_]] = []
        self.ttc: list[NDArray[np.float64]] = []
        self.actions: list[NDArray[np.int64]] = []
        self.executed: list[NDArray[np.int8]] = []
        self.reward: list[NDArray[np.float64]] = []
        self._running = np.zeros(B, np.bool_)

    def before_step(
        self,
        world: World,
        first: int,
        actions: NDArray[np.int64],
        controlled: NDArray[np.bool_],
    ) -> None:
        if first != 0:  # a programming error: fleet_replays runs one batch per recorder
            raise RuntimeError("a fleet scene recorder holds one batch of episodes")
        st = world.state
        if not self.poses:
            self.agent_id[:] = st.agent_id
        self._running = st.outcome == K.RUNNING
        self.poses.append(world.poses())
        self.active.append(st.active.copy())
        self.ttc.append(st.ttc[:, SCENE_HYPOTHESIS_INDEX])
        self.actions.append(actions.copy())

    def after_step(self, world: World, first: int) -> None:
        st, ran = world.state, self._running
        went = world.action_taken.astype(np.int8)
        self.executed.append(np.where(self.active[-1], went, np.int8(-1)).astype(np.int8))
        self.reward.append(world.vehicle_reward_terms.sum(axis=-1))
        self.final_poses[ran] = st.horizon[ran, :, 0, :]
        self.final_active[ran] = st.active[ran]

    def replay(
        self,
        config: SimConfig,
        r: int,
        records: FleetRecords,
        spec: EpisodeSpec,
        title: str,
        info: Sequence[tuple[str, str]],
    ) -> Replay:
        """Row ``r``'s episode (its records' row ``r``) as a :class:`Replay` that follows
        :func:`followed_vehicle` in slot 0, the other slots after it in their order."""
        outcome, learned = records.outcome[r], records.learned[r]
        f = followed_vehicle(outcome, learned, records.finish_step[r])
        T, N = int(records.steps[r]), len(outcome)
        order = np.array([f, *(j for j in range(N) if j != f)], np.intp)
        poses = np.stack([p[r] for p in self.poses[:T]])
        active = np.stack([a[r] for a in self.active[:T]])
        executed = np.stack([a[r] for a in self.executed[:T]])
        # The followed vehicle's row of the TTC table, with the vehicles in the world.
        ttc = np.stack([table[r, :, f] for table in self.ttc[:T]])
        others = active.copy()
        others[:, f] = False
        ttc = np.where(others[:, None, :], ttc, np.inf)
        near = vehicles_in_range(poses[..., :2], active, f, observation_reach(config))
        # A learned vehicle executes the policy's action as given; the Oracle's show what it did.
        actions = np.stack([a[r, f] for a in self.actions[:T]]).astype(np.int8)
        final_active = self.final_active[r].copy()
        final_active[f] = True  # it has just left the world: shown where it finished
        vehicles = len(spec.vehicles)
        drove = int(learned[:vehicles].sum())
        counts = ", ".join(
            f"{OUTCOMES[code]} {int((outcome[:vehicles] == code).sum())}"
            for code in (K.SUCCESS, K.COLLISION, K.TIMEOUT)
        )
        name = OUTCOMES[int(outcome[f])]
        driver = "learned" if learned[f] else "Oracle"
        followed = spec.vehicles[f]
        return Replay(
            title=title,
            info=(
                *info,
                ("followed", f"vehicle id {followed.agent_id}, the last to finish ({driver})"),
                ("learned", f"{drove} of {vehicles}"),
                ("vehicles", counts),
                ("outcome", f"{name} (the followed vehicle's)"),
                ("steps", f"{T}"),
            ),
            outcome=name,
            poses=np.concatenate([poses, self.final_poses[r][None]])[:, order],
            active=np.concatenate([active, final_active[None]])[:, order],
            agent_id=self.agent_id[r][order],
            executed=executed[:, order],
            ego_action=np.where(learned[f], actions, executed[:, f]).astype(np.int8),
            reward=np.array([terms[r, f] for terms in self.reward[:T]]),
            ttc=ttc[:, :, order],
            near=near[:, order],
            q_values=None,
            ego_route=followed.route,
            ego_start_s=followed.start_s,
            learned=learned[order].copy(),
        )


def fleet_replays(
    network: RoadNetwork,
    config: SimConfig,
    policy: FleetPolicy | None,
    specs: Sequence[EpisodeSpec],
    learned: NDArray[np.bool_],
    titles: Sequence[str],
    infos: Sequence[Sequence[tuple[str, str]]],
) -> list[Replay]:
    """Run each fleet episode as :func:`~midas.evaluate.fleet.fleet_rollout` does (``learned``
    ((E, N) bool) the vehicles ``policy`` drives; None for the all-Oracle fleet) and return it
    as a :class:`Replay` that follows :func:`followed_vehicle` in slot 0, with the given title
    and facts (to which the followed vehicle, the learned vehicles, every vehicle's outcomes and
    the length are added). The followed vehicle's reward is the one the world gives a learned
    vehicle (0 for an Oracle one); its TTCs are its row of the world's TTC table.

    Raises:
        ConfigError: for a title and an info not one per episode, or as ``fleet_rollout``.
    """
    if not len(specs) == len(titles) == len(infos):
        raise ConfigError(
            f"one title and one info per episode: {len(specs)} episodes, {len(titles)} titles, "
            f"{len(infos)} infos"
        )
    learned = np.asarray(learned, np.bool_)
    if learned.shape != (len(specs), config.max_agents):
        raise ConfigError(
            f"learned must be an ({len(specs)}, {config.max_agents}) bool array, got "
            f"{learned.shape}"
        )
    replays: list[Replay] = []
    for first in range(0, len(specs), FLEET_REPLAY_WORLDS):
        batch = list(specs[first : first + FLEET_REPLAY_WORLDS])
        scenes = _FleetScenes(len(batch), config.max_agents)
        mask = learned[first : first + len(batch)]
        records = fleet_rollout(
            network, config, policy, batch, mask, num_worlds=len(batch), hook=scenes
        )
        replays += [
            scenes.replay(config, r, records, spec, titles[first + r], infos[first + r])
            for r, spec in enumerate(batch)
        ]
    return replays


def fleet_dataset_replays(
    network: RoadNetwork,
    config: SimConfig,
    policy: FleetPolicy | None,
    planner_name: str,
    dataset: Dataset,
    indices: Sequence[int],
    learned: NDArray[np.bool_],
    controlled: str,
) -> list[Replay]:
    """Replays of the episodes at ``indices`` of ``dataset`` as a fleet's evaluation ran them:
    ``learned`` ((len(dataset), N) bool) is the evaluation's mask of every episode (a share's
    draws depend on the whole list), ``controlled`` how it was asked for (``all``, ``K``,
    ``P%``), for the page's facts.

    Raises:
        ConfigError: if an index is out of range or the mask is not the data set's.
    """
    n = len(dataset)
    bad = [k for k in indices if not 0 <= k < n]
    if bad or not indices:
        raise ConfigError(f"episode positions must lie in [0, {n}), got {list(indices)}")
    learned = np.asarray(learned, np.bool_)
    if learned.shape != (n, config.max_agents):
        raise ConfigError(
            f"learned must be an ({n}, {config.max_agents}) bool array, got {learned.shape}"
        )
    hash12 = dataset.content_hash()[:12]
    titles, infos = [], []
    for k in indices:
        ep = dataset.episodes[k]
        titles.append(f"fleet of {planner_name} · {dataset.name} · {ep.id}")
        infos.append(
            [
                ("planner", planner_name),
                ("data set", f"{dataset.name} ({hash12})"),
                ("episode", f"{ep.id} (#{k})"),
                ("kind", ep.kind),
                ("intersection", f"{ep.intersection} ({ep.intersection_kind})"),
                ("agents", f"{len(ep.spec.agents)}"),
                ("controlled", controlled),
                ("action noise", f"{config.action_noise:g}"),
            ]
        )
    specs = [dataset.specs[k] for k in indices]
    return fleet_replays(network, config, policy, specs, learned[list(indices)], titles, infos)
