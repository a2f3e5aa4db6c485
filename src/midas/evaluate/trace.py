"""Step-by-step traces of the ego: what it did, what other planners would have done in its place,
and the TTCs it faced (the paper's experiments 3, 4 and 6).

:func:`trace` drives every episode with one planner, as :func:`midas.evaluate.rollout` does, and
records one row per ego step: the action taken, the actions that each of the *shadow* planners
would have taken in the same observation (they never act), the smallest τ₁₀ and τ₁₁ between the
ego and the agents in its observation range (τᵢⱼ: the TTC if the ego takes action i and the
agent action j, from then on), the number of those agents and the reward received. With
``scenes=True`` it also records the whole scene at every step (:class:`SceneTrace`), what a
replay shows: every vehicle's pose and executed action, the ego's TTCs with each vehicle, who is
in its range and, for a driver with Q-values (:class:`midas.planners.base.QValuedPlanner`), its
Q-values per head.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.evaluate.runner import agents_in_range, check_epsilon, explore, observation_reach
from midas.planners.base import Planner, last_q_values
from midas.roads.network import RoadNetwork
from midas.sim import kernels as K
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import World

#: The TTC hypotheses a scene records, in this order: (current, current), (go, stop), (go, go).
SCENE_HYPOTHESES: tuple[str, ...] = ("current", "go-stop", "go-go")
#: The rows of the world's TTC table (``WorldState.ttc``) that hold them.
SCENE_HYPOTHESIS_INDEX = np.array([K.HYP_CURRENT, K.HYP_GO_STOP, K.HYP_GO_GO])

_Scalar = TypeVar("_Scalar", bound=np.generic)


def _joined(parts: list[NDArray[_Scalar]], order: NDArray[np.intp]) -> NDArray[_Scalar]:
    """The rows collected step by step, as one array in ``order``."""
    return np.concatenate(parts)[order]


@dataclass(frozen=True)
class SceneTrace:
    """The whole scene at every ego step of a :class:`StepTrace` (its S rows, in its order; N
    vehicle slots, slot 0 the ego), and each episode's last frame (E episodes).

    Attributes:
        poses: (S, N, 3) float64: x, y (metres) and heading (radians) of every slot before the
            step (only ``active`` slots hold a vehicle).
        active: (S, N) bool: which slots hold a vehicle before the step.
        executed: (S, N) int8: the action each vehicle executed in the step, after the stalemate
            breaker and the action noise (0 stop, 1 go; −1: no vehicle).
        ttc: (S, 3, N) float64, seconds: the TTC between the ego and each slot under the
            hypotheses of :data:`SCENE_HYPOTHESES` (the ego's action first); inf: none within
            the horizon (always for slot 0 and empty slots).
        near: (S, N) bool: the slots in the ego's observation range (slot 0: False).
        q_values: (S, H, 2) float32: the driver's Q-values (head, action 0 stop / 1 go) in each
            step; None for a driver without Q-values.
        agent_id: (E, N) int32: each episode's vehicle id per slot (0 the ego, −1 empty).
        final_poses: (E, N, 3) float64: each episode's poses after its last step.
        final_active: (E, N) bool: the slots holding a vehicle then.
    """

    poses: NDArray[np.float64]
    active: NDArray[np.bool_]
    executed: NDArray[np.int8]
    ttc: NDArray[np.float64]
    near: NDArray[np.bool_]
    q_values: NDArray[np.float32] | None
    agent_id: NDArray[np.int32]
    final_poses: NDArray[np.float64]
    final_active: NDArray[np.bool_]


@dataclass(frozen=True)
class StepTrace:
    """One row per ego step of every episode (S rows; episodes in order, steps in order).

    Attributes:
        episode: (S,) int64: index of the episode in the list given to :func:`trace`.
        t: (S,) int64: the step, from 0.
        action: (S,) int8: the ego's action (0 stop, 1 go): the driving planner's, or with
            ``epsilon`` > 0 a random one where the ego explored.
        shadow_actions: (P, S) int8: each shadow planner's action in the same state.
        tau10: (S,) float64, seconds: the smallest τ₁₀ (the ego goes, the agent stops) over the
            agents in range (inf: none within the 2 s horizon, or none in range).
        tau11: (S,) float64, seconds: the same for τ₁₁ (both go).
        in_range: (S,) int64: agents in the ego's observation range.
        front_gap: (S,) float64, metres: footprint gap from the ego to the vehicle ahead on its
            route (inf: none), as the Car Follower reads it.
        ego_s: (S,) float64, metres: the ego's arc length along its route before the step.
        reward: (S,) float64: the ego's reward for the step.
        outcome: (E,) int8: each episode's outcome (1 success, 2 collision, 3 timeout).
        scene: The whole scene at every step (``trace(..., scenes=True)``), else None.
    """

    episode: NDArray[np.int64]
    t: NDArray[np.int64]
    action: NDArray[np.int8]
    shadow_actions: NDArray[np.int8]
    tau10: NDArray[np.float64]
    tau11: NDArray[np.float64]
    in_range: NDArray[np.int64]
    front_gap: NDArray[np.float64]
    ego_s: NDArray[np.float64]
    reward: NDArray[np.float64]
    outcome: NDArray[np.int8]
    scene: SceneTrace | None = None


def trace(
    network: RoadNetwork,
    config: SimConfig,
    driver: Planner,
    episodes: Sequence[EpisodeSpec],
    shadows: Sequence[Planner] = (),
    num_worlds: int = 256,
    *,
    epsilon: float = 0.0,
    scenes: bool = False,
) -> StepTrace:
    """Drive every episode with ``driver`` and trace each ego step (see :class:`StepTrace`).

    Up to ``num_worlds`` episodes run at once; a world that finishes takes the next episode, so
    each episode evolves as it would alone. ``epsilon`` is the ego's exploration, as in
    :func:`midas.evaluate.rollout` (the same draws, so the same episodes); ``scenes`` records
    the whole scene at every step too (:attr:`StepTrace.scene`).
    """
    if not episodes:
        raise ConfigError("no episodes to trace")
    check_epsilon(epsilon)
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
    rows = _StepRows()
    shadow_rows: list[list[NDArray[np.int8]]] = [[] for _ in shadows]
    outcome = np.zeros(E, np.int8)
    draws = np.zeros((2, B))
    scene = _SceneRecorder(E, config.max_agents) if scenes else None
    if scene is not None:
        scene.agent_id[:B] = st.agent_id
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
        actions = explore(st, np.asarray(driver.act(world), dtype=np.int64), epsilon, draws)
        if scene is not None:
            scene.before_step(world, running, near, last_q_values(driver, B))
        rows.episode.append(slot_episode[running].copy())
        rows.t.append(st.t[running].astype(np.int64))
        rows.action.append(actions[running].astype(np.int8))
        rows.tau10.append(tau10)
        rows.tau11.append(tau11)
        rows.in_range.append(near.sum(axis=1).astype(np.int64))
        rows.front_gap.append(st.front_gap[running].copy())
        rows.ego_s.append(st.s[running, 0].copy())
        world.step(actions, observe=observe)
        rows.reward.append(world.reward[running].copy())
        if scene is not None:
            scene.after_step(world, running)
        for b in np.flatnonzero(live & (st.outcome != K.RUNNING)):
            outcome[slot_episode[b]] = st.outcome[b]
            if scene is not None:
                scene.finish(world, int(b), int(slot_episode[b]))
            if next_episode < E:
                world.load(int(b), episodes[next_episode], validate=False)
                if scene is not None:
                    scene.agent_id[next_episode] = st.agent_id[b]
                slot_episode[b] = next_episode
                next_episode += 1
            else:
                live[b] = False
    order = np.lexsort((np.concatenate(rows.t), np.concatenate(rows.episode)))
    shadow = (
        np.stack([np.concatenate(r) for r in shadow_rows])[:, order]
        if shadows
        else np.zeros((0, len(order)), np.int8)
    )
    return StepTrace(
        episode=_joined(rows.episode, order),
        t=_joined(rows.t, order),
        action=_joined(rows.action, order),
        shadow_actions=shadow,
        tau10=_joined(rows.tau10, order),
        tau11=_joined(rows.tau11, order),
        in_range=_joined(rows.in_range, order),
        front_gap=_joined(rows.front_gap, order),
        ego_s=_joined(rows.ego_s, order),
        reward=_joined(rows.reward, order),
        outcome=outcome,
        scene=None if scene is None else scene.result(order),
    )


@dataclass
class _StepRows:
    """The :class:`StepTrace` fields, one array of rows per step, in the order the steps come."""

    episode: list[NDArray[np.int64]] = field(default_factory=list)
    t: list[NDArray[np.int64]] = field(default_factory=list)
    action: list[NDArray[np.int8]] = field(default_factory=list)
    tau10: list[NDArray[np.float64]] = field(default_factory=list)
    tau11: list[NDArray[np.float64]] = field(default_factory=list)
    in_range: list[NDArray[np.int64]] = field(default_factory=list)
    front_gap: list[NDArray[np.float64]] = field(default_factory=list)
    ego_s: list[NDArray[np.float64]] = field(default_factory=list)
    reward: list[NDArray[np.float64]] = field(default_factory=list)


class _SceneRecorder:
    """Collects :class:`SceneTrace` rows in the order :func:`trace` meets the steps."""

    def __init__(self, num_episodes: int, num_slots: int) -> None:
        E, N = num_episodes, num_slots
        self.agent_id = np.full((E, N), -1, np.int32)
        self.final_poses = np.zeros((E, N, 3))
        self.final_active = np.zeros((E, N), np.bool_)
        self.poses: list[NDArray[np.float64]] = []
        self.active: list[NDArray[np.bool_]] = []
        self.executed: list[NDArray[np.int8]] = []
        self.ttc: list[NDArray[np.float64]] = []
        self.near: list[NDArray[np.bool_]] = []
        self.q_values: list[NDArray[np.float32]] = []

    def before_step(
        self,
        world: World,
        running: NDArray[np.intp],
        near: NDArray[np.bool_],
        q: NDArray[np.float32] | None,
    ) -> None:
        st = world.state
        active = st.active[running]
        others = active.copy()
        others[:, 0] = False
        ttc = st.ttc[running[:, None], SCENE_HYPOTHESIS_INDEX[None, :], 0]
        self.poses.append(st.horizon[running, :, 0, :])
        self.active.append(active)
        self.ttc.append(np.where(others[:, None, :], ttc, np.inf))
        self.near.append(np.concatenate([np.zeros((len(running), 1), np.bool_), near], 1))
        if q is not None:
            self.q_values.append(q[running])

    def after_step(self, world: World, running: NDArray[np.intp]) -> None:
        was_active = self.active[-1]
        went = world.action_taken[running].astype(np.int8)
        self.executed.append(np.where(was_active, went, np.int8(-1)).astype(np.int8))

    def finish(self, world: World, b: int, e: int) -> None:
        self.final_poses[e] = world.state.horizon[b, :, 0, :]
        self.final_active[e] = world.state.active[b]

    def result(self, order: NDArray[np.intp]) -> SceneTrace:
        return SceneTrace(
            poses=_joined(self.poses, order),
            active=_joined(self.active, order),
            executed=_joined(self.executed, order),
            ttc=_joined(self.ttc, order),
            near=_joined(self.near, order),
            q_values=_joined(self.q_values, order) if self.q_values else None,
            agent_id=self.agent_id,
            final_poses=self.final_poses,
            final_active=self.final_active,
        )
