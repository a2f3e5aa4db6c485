"""The arrays of a batch of worlds, grouped as the kernels take them.

A :class:`~midas.sim.world.World` builds these records once and hands them whole to every kernel
(``kernel(state, buffers, constants, …)``): no kernel takes its arrays one by one, so two arrays
of one dtype cannot change places unnoticed, and a new field is added in its record and where it
is read. Each record is a named tuple of NumPy arrays, which numba takes as an argument and reads
by field name; the World's public attributes (``state``, ``obs``, ``reward_terms``, …) are these
same arrays.

Shapes: B worlds, N vehicle slots (slot 0 is the ego), R route lanes, H horizon steps, F features,
T reward terms (``REWARD_TERMS``).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from midas.roads.network import RoadNetwork
from midas.sim.config import COLLISION_SHAPES, FEATURE_GROUPS, REWARD_TERMS, SimConfig
from midas.sim.kernels.layout import EMPTY
from midas.sim.spec import MAX_REACTION_STEPS


class WorldState(NamedTuple):
    """Struct-of-arrays state of B worlds with N vehicle slots (slot 0 is the ego).

    Attributes:
        route_lane: (B, N, R) int32, lane index of each route lane.
        route_start: (B, N, R + 1) float64, metres: route arc length at which each route lane
            starts; ``route_start[b, i, route_n[b, i]]`` is the route's length (the goal).
        route_n: (B, N) int32, lanes in each route.
        s: (B, N) float64, metres along the route.
        lane_slot: (B, N) int32, index into the route of the current lane.
        speed: (B, N) float64, m/s: desired speed v = w·β + b.
        beta: (B, N) float64, driver type.
        priority: (B, N) float64: tie-break rank (smaller has priority): the agent's id, or the
            episode's ``ego_priority`` for the ego.
        agent_id: (B, N) int32 (−1 for empty slots).
        active: (B, N) bool: the vehicle is in the world.
        moving: (B, N) bool: its last action was go (it starts moving).
        ttc_threshold: (B, N) float64, seconds: ttc_scale · ttc_travel / v (−1 for a Car
            Follower: its rule never makes it stop).
        driver: (B, N) int8: each agent's driver code (``midas.sim.spec.AGENT_DRIVERS``).
        reaction: (B, N) int8: each agent's reaction delay, steps (``AgentSpec.reaction_steps``).
        decisions: (B, N, MAX_REACTION_STEPS + 1) bool: a delayed agent's decisions (True: go)
            of the last steps, step t in slot t mod (MAX_REACTION_STEPS + 1).
        horizon: (B, N, H + 1, 3) float64: x, y (metres), heading (radians) at s + k·v·dt for
            k = 0..H (the go hypothesis; k = 0 is the current pose).
        ttc: (B, 4, N, N) float64, seconds (inf = none within the horizon): TTC tables, hypotheses
            (current, current), (stop, go), (go, stop), (go, go) for (i, j).
        oracle_stop: (B, N) bool: the Oracle's decision for each vehicle (ego included).
        stop_weight: (B, N, N) float64: τ₁₀ where i stops because of j, else −1.
        front_gap: (B,) float64, metres: footprint gap from the ego to the car ahead (inf: none).
        seed: (B,) uint64: seed of the world's action noise.
        t: (B,) int64, steps taken.
        outcome: (B,) int8: 0 running, 1 success, 2 collision, 3 timeout, 4 no episode loaded.
        bg_collisions: (B,) int64: agents removed by collisions between agents.
        stalemate_count: (B,) int64: consecutive steps the ego and its neighbours stood still.
        num_agents: (B,) int32: agents (besides the ego) the episode started with.
    """

    route_lane: NDArray[np.int32]
    route_start: NDArray[np.float64]
    route_n: NDArray[np.int32]
    s: NDArray[np.float64]
    lane_slot: NDArray[np.int32]
    speed: NDArray[np.float64]
    beta: NDArray[np.float64]
    priority: NDArray[np.float64]
    agent_id: NDArray[np.int32]
    active: NDArray[np.bool_]
    moving: NDArray[np.bool_]
    ttc_threshold: NDArray[np.float64]
    driver: NDArray[np.int8]
    reaction: NDArray[np.int8]
    decisions: NDArray[np.bool_]
    horizon: NDArray[np.float64]
    ttc: NDArray[np.float64]
    oracle_stop: NDArray[np.bool_]
    stop_weight: NDArray[np.float64]
    front_gap: NDArray[np.float64]
    seed: NDArray[np.uint64]
    t: NDArray[np.int64]
    outcome: NDArray[np.int8]
    bg_collisions: NDArray[np.int64]
    stalemate_count: NDArray[np.int64]
    num_agents: NDArray[np.int32]

    @classmethod
    def empty(cls, num_worlds: int, config: SimConfig) -> WorldState:
        """Zeroed state with every slot empty; worlds read as finished until an episode is loaded,
        so stepping them does nothing."""
        B, N, H = num_worlds, config.max_agents, config.horizon_steps
        return cls(
            **_empty_episodes(B, config),
            moving=np.zeros((B, N), np.bool_),
            decisions=np.zeros((B, N, MAX_REACTION_STEPS + 1), np.bool_),
            horizon=np.zeros((B, N, H + 1, 3), np.float64),
            ttc=np.full((B, 4, N, N), np.inf, np.float64),
            oracle_stop=np.zeros((B, N), np.bool_),
            stop_weight=np.full((B, N, N), -1.0, np.float64),
            front_gap=np.full(B, np.inf, np.float64),
            t=np.zeros(B, np.int64),
            outcome=np.full(B, EMPTY, np.int8),
            bg_collisions=np.zeros(B, np.int64),
            stalemate_count=np.zeros(B, np.int64),
        )


def _empty_episodes(count: int, config: SimConfig) -> dict[str, NDArray[Any]]:
    """The fields of :class:`EpisodePack` for ``count`` rows with every slot empty: what an empty
    world's state holds in them."""
    E, N, R = count, config.max_agents, config.max_route_lanes
    return {
        "route_lane": np.zeros((E, N, R), np.int32),
        "route_start": np.zeros((E, N, R + 1), np.float64),
        "route_n": np.ones((E, N), np.int32),
        "s": np.zeros((E, N), np.float64),
        "lane_slot": np.zeros((E, N), np.int32),
        "speed": np.ones((E, N), np.float64),
        "beta": np.zeros((E, N), np.float64),
        "priority": np.zeros((E, N), np.float64),
        "agent_id": np.full((E, N), -1, np.int32),
        "active": np.zeros((E, N), np.bool_),
        "ttc_threshold": np.zeros((E, N), np.float64),
        "driver": np.zeros((E, N), np.int8),
        "reaction": np.zeros((E, N), np.int8),
        "seed": np.zeros(E, np.uint64),
        "num_agents": np.zeros(E, np.int32),
    }


class EpisodePack(NamedTuple):
    """E episodes written once as the state arrays a world starts them with, so that a batch of
    worlds reloads in one compiled call (:meth:`midas.sim.world.World.load_packed`). Each field is
    the :class:`WorldState` field of the same name, with the episode axis E in place of the world
    axis B; slots past an episode's vehicles hold what an empty slot holds.
    """

    route_lane: NDArray[np.int32]
    route_start: NDArray[np.float64]
    route_n: NDArray[np.int32]
    s: NDArray[np.float64]
    lane_slot: NDArray[np.int32]
    speed: NDArray[np.float64]
    beta: NDArray[np.float64]
    priority: NDArray[np.float64]
    agent_id: NDArray[np.int32]
    active: NDArray[np.bool_]
    ttc_threshold: NDArray[np.float64]
    driver: NDArray[np.int8]
    reaction: NDArray[np.int8]
    seed: NDArray[np.uint64]
    num_agents: NDArray[np.int32]

    @classmethod
    def empty(cls, num_episodes: int, config: SimConfig) -> EpisodePack:
        """E empty episodes (every slot empty, as :meth:`WorldState.empty`)."""
        return cls(**_empty_episodes(num_episodes, config))

    @property
    def num_episodes(self) -> int:
        """E."""
        return int(self.seed.shape[0])


class Buffers(NamedTuple):
    """What the kernels write besides the state: the steps' read-outs, the multi-agent step's own
    per-vehicle records, and working memory (each world its own row, so worlds run in parallel).

    Attributes:
        obs: (B, N, F) float32: the ego's observation rows, ego first, then agents nearest first.
        mask: (B, N) bool: which rows of ``obs`` hold a vehicle.
        reward_terms: (B, T) float64: the ego's reward terms of the last step.
        action_taken: (B, N) bool: the action each vehicle executed in the last step (True = go).
        vehicle_outcome: (B, N) int8: each vehicle's own outcome under the multi-agent step
            (outcome codes; ``EMPTY`` for an empty slot).
        vehicle_reward_terms: (B, N, T) float64: each controlled vehicle's reward terms of the last
            multi-agent step (zero for the others).
        vehicle_stalemate: (B, N) int64: each controlled vehicle's consecutive standstill steps.
        vehicle_partner: (B, N) int64: under the multi-agent step, the slot of the vehicle each
            one collided with (−1: none).
        live: (B, N) bool, scratch: controlled vehicles running at the start of the step.
        forced: (B, N) bool, scratch: vehicles the stalemate breaker forced to go.
        removed: (B, N) bool, scratch: vehicles leaving the world this step.
        queue: (B, N) int64, scratch: the stalemate breaker's search queue.
        parent: (B, N) int64, scratch: the stalemate breaker's search tree.
        bbox: (B, 4, N) float64, metres, scratch: each horizon's bounding box (x0, x1, y0, y1),
            grown by the reach.
        near: (B, N) bool, scratch: the vehicles whose boxes meet the one of the pair scan.
        order: (B, N) int64, scratch: the observed vehicles, nearest first.
        dist: (B, N) float64, metres, scratch: their distances.
        waypoints: (B, N, K, 2) float64, metres, scratch: each vehicle's K route waypoints in
            the map's frame, as the observations of one scene computed them (K =
            ``num_waypoints``; shared by the observers of a fleet).
        waypoints_ready: (B, N) bool, scratch: which vehicles' ``waypoints`` are those of the
            scene being observed.
    """

    obs: NDArray[np.float32]
    mask: NDArray[np.bool_]
    reward_terms: NDArray[np.float64]
    action_taken: NDArray[np.bool_]
    vehicle_outcome: NDArray[np.int8]
    vehicle_reward_terms: NDArray[np.float64]
    vehicle_stalemate: NDArray[np.int64]
    vehicle_partner: NDArray[np.int64]
    live: NDArray[np.bool_]
    forced: NDArray[np.bool_]
    removed: NDArray[np.bool_]
    queue: NDArray[np.int64]
    parent: NDArray[np.int64]
    bbox: NDArray[np.float64]
    near: NDArray[np.bool_]
    order: NDArray[np.int64]
    dist: NDArray[np.float64]
    waypoints: NDArray[np.float64]
    waypoints_ready: NDArray[np.bool_]

    @classmethod
    def empty(cls, num_worlds: int, config: SimConfig) -> Buffers:
        """Zeroed buffers (every vehicle outcome ``EMPTY``)."""
        B, N, T = num_worlds, config.max_agents, len(REWARD_TERMS)
        return cls(
            obs=np.zeros((B, N, config.num_features), np.float32),
            mask=np.zeros((B, N), np.bool_),
            reward_terms=np.zeros((B, T), np.float64),
            action_taken=np.zeros((B, N), np.bool_),
            vehicle_outcome=np.full((B, N), EMPTY, np.int8),
            vehicle_reward_terms=np.zeros((B, N, T), np.float64),
            vehicle_stalemate=np.zeros((B, N), np.int64),
            vehicle_partner=np.full((B, N), -1, np.int64),
            live=np.zeros((B, N), np.bool_),
            forced=np.zeros((B, N), np.bool_),
            removed=np.zeros((B, N), np.bool_),
            queue=np.zeros((B, N), np.int64),
            parent=np.zeros((B, N), np.int64),
            bbox=np.zeros((B, 4, N), np.float64),
            near=np.zeros((B, N), np.bool_),
            order=np.zeros((B, N), np.int64),
            dist=np.zeros((B, N), np.float64),
            waypoints=np.zeros((B, N, config.num_waypoints, 2), np.float64),
            waypoints_ready=np.zeros((B, N), np.bool_),
        )


class Constants(NamedTuple):
    """What stays fixed for a World's life: the map, the settings, the footprint, the observation's
    layout. One flat record (numba's parallel loops take named tuples of arrays and scalars, not
    nested ones); the scalar settings copy the :class:`~midas.sim.config.SimConfig` fields of the
    same name, as float64 (counts included) in the same units.

    Attributes:
        lane_params: (L, 5) float64: the map's packed lane table (``RoadNetwork.lane_params``).
        feat_off: (len(FEATURE_GROUPS),) int64: first column of each feature group in an
            observation row, −1 for a group that is off.
        num_waypoints: int: waypoints per route in an observation row (K).
        ego_only: (N,) bool: slot 0 only (the vehicles the single-agent step never forces).
        dt: float64, seconds: step length.
        max_steps: float64, steps: the episode's time limit T_max.
        goal_tolerance: float64, metres: a vehicle has reached its goal within this arc length of
            its route's end.
        action_noise: float64, probability: that an Oracle-driven agent's action is flipped in a
            step.
        observation_range: float64, metres of footprint gap: the ego observes agents within it.
        stalemate_steps: float64, steps: consecutive standstill steps that make a stalemate.
        follow_distance: float64, metres of footprint gap: the Car Follower stops while the car
            ahead is within it.
        follow_reward_range: float64, metres of footprint gap: range of the follow penalty.
        front_lookahead: float64, metres of route: how far ahead a vehicle looks for the car ahead.
        position_scale: float64, metres: positions and waypoints are divided by it in an
            observation.
        velocity_scale: float64, m/s: velocities are divided by it in an observation.
        waypoint_spacing: float64, metres: arc-length spacing of the route waypoints.
        time_w, time_b, speed_w, speed_b, timeout_w, timeout_b, stalemate_w, stalemate_b,
            collision_w, collision_b: float64, reward: (w, b) of each reward term, paid in a step
            as w·β + b (:class:`~midas.sim.config.RewardConfig`).
        follow_weight: float64: scale of the follow penalty weight·(tanh(d/2) − 1), d the footprint
            gap in metres.
        shape: int: the collision shape's code, ``CIRCLE`` or ``RECTANGLE``
            (``midas.sim.kernels.layout``).
        reach2: float64, metres²: square of the centre distance beyond which two footprints never
            collide.
        half_length, half_width: float64, metres: a rectangle's half extents, grown by half the
            collision margin.
        radius: float64, metres: radius of a footprint's circumscribed circle.
    """

    lane_params: NDArray[np.float64]
    feat_off: NDArray[np.int64]
    num_waypoints: int
    ego_only: NDArray[np.bool_]
    dt: float
    max_steps: float
    goal_tolerance: float
    action_noise: float
    observation_range: float
    stalemate_steps: float
    follow_distance: float
    follow_reward_range: float
    front_lookahead: float
    position_scale: float
    velocity_scale: float
    waypoint_spacing: float
    time_w: float
    time_b: float
    speed_w: float
    speed_b: float
    timeout_w: float
    timeout_b: float
    stalemate_w: float
    stalemate_b: float
    collision_w: float
    collision_b: float
    follow_weight: float
    shape: int
    reach2: float
    half_length: float
    half_width: float
    radius: float

    @classmethod
    def build(cls, network: RoadNetwork, config: SimConfig) -> Constants:
        """The constants of worlds on ``network`` under ``config``."""
        cfg, rw = config, config.reward
        offsets = np.full(len(FEATURE_GROUPS), -1, np.int64)
        for name, columns in feature_slices(cfg).items():
            offsets[FEATURE_GROUPS.index(name)] = columns.start
        ego_only = np.zeros(cfg.max_agents, np.bool_)
        ego_only[0] = True
        half_l = cfg.vehicle_length / 2.0
        half_w = cfg.vehicle_width / 2.0
        if cfg.collision_shape == "circle":
            reach = cfg.collision_distance
        else:
            half_l += cfg.collision_margin / 2.0
            half_w += cfg.collision_margin / 2.0
            reach = 2.0 * math.hypot(half_l, half_w)
        return cls(
            lane_params=np.ascontiguousarray(network.lane_params),
            feat_off=offsets,
            num_waypoints=cfg.num_waypoints,
            ego_only=ego_only,
            dt=float(cfg.dt),
            max_steps=float(cfg.max_steps),
            goal_tolerance=float(cfg.goal_tolerance),
            action_noise=float(cfg.action_noise),
            observation_range=float(cfg.observation_range),
            stalemate_steps=float(cfg.stalemate_steps),
            follow_distance=float(cfg.follow_distance),
            follow_reward_range=float(cfg.follow_reward_range),
            front_lookahead=float(cfg.front_lookahead),
            position_scale=float(cfg.position_scale),
            velocity_scale=float(cfg.velocity_scale),
            waypoint_spacing=float(cfg.waypoint_spacing),
            time_w=float(rw.time[0]),
            time_b=float(rw.time[1]),
            speed_w=float(rw.speed[0]),
            speed_b=float(rw.speed[1]),
            timeout_w=float(rw.timeout[0]),
            timeout_b=float(rw.timeout[1]),
            stalemate_w=float(rw.stalemate[0]),
            stalemate_b=float(rw.stalemate[1]),
            collision_w=float(rw.collision[0]),
            collision_b=float(rw.collision[1]),
            follow_weight=float(rw.follow_weight),
            shape=COLLISION_SHAPES.index(cfg.collision_shape),
            reach2=reach * reach,
            half_length=half_l,
            half_width=half_w,
            radius=cfg.footprint_radius,
        )


def feature_slices(config: SimConfig) -> dict[str, slice]:
    """The columns of each feature group that is switched on, in row order."""
    slices: dict[str, slice] = {}
    at = 0
    for name, width in config.feature_widths().items():
        slices[name] = slice(at, at + width)
        at += width
    return slices
