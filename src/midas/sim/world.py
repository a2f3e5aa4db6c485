"""The batched world: B independent worlds × N vehicle slots, stepped by compiled kernels.

One step of every world (dt = 0.1 s):

1. every non-ego agent takes the Oracle's action, computed from the TTC tables of the state the
   step starts from; the ego takes the action given to :meth:`World.step`;
2. the stalemate breaker forces one agent of every waiting cycle to go;
3. action noise flips each agent's action with probability ``SimConfig.action_noise``;
4. vehicles that go advance v·dt along their routes (across lane joins); a vehicle reaching the
   end of its route has reached its goal: an agent leaves the world, the ego succeeds;
5. collisions: the ego's ends the episode; two agents that collide are counted (the background
   collision count) and removed;
6. the ego's reward terms; the time limit;
7. prediction for the next step: go-horizons, TTC tables, the Oracle's decisions, the gap to the
   car ahead of the ego; then, when asked, the ego's observation.

:meth:`World.step_vehicles` is the multi-agent step: the caller drives any set of vehicles, each
with its own outcome and reward; :meth:`World.observe_vehicles` observes from any vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.roads.network import RoadNetwork
from midas.sim import kernels as K
from midas.sim.config import FEATURE_GROUPS, REWARD_TERMS, SimConfig
from midas.sim.spec import EpisodeSpec

#: Batches of at least this many worlds are stepped with the parallel kernels.
PARALLEL_MIN_WORLDS = 8

OUTCOMES: tuple[str, ...] = ("running", "success", "collision", "timeout")


@dataclass
class WorldState:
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
        ttc_threshold: (B, N) float64, seconds: ttc_travel / v.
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
        B, N, R, H = num_worlds, config.max_agents, config.max_route_lanes, config.horizon_steps
        return cls(
            route_lane=np.zeros((B, N, R), np.int32),
            route_start=np.zeros((B, N, R + 1), np.float64),
            route_n=np.ones((B, N), np.int32),
            s=np.zeros((B, N), np.float64),
            lane_slot=np.zeros((B, N), np.int32),
            speed=np.ones((B, N), np.float64),
            beta=np.zeros((B, N), np.float64),
            priority=np.zeros((B, N), np.float64),
            agent_id=np.full((B, N), -1, np.int32),
            active=np.zeros((B, N), np.bool_),
            moving=np.zeros((B, N), np.bool_),
            ttc_threshold=np.zeros((B, N), np.float64),
            horizon=np.zeros((B, N, H + 1, 3), np.float64),
            ttc=np.full((B, 4, N, N), np.inf, np.float64),
            oracle_stop=np.zeros((B, N), np.bool_),
            stop_weight=np.full((B, N, N), -1.0, np.float64),
            front_gap=np.full(B, np.inf, np.float64),
            seed=np.zeros(B, np.uint64),
            t=np.zeros(B, np.int64),
            outcome=np.full(B, K.EMPTY, np.int8),
            bg_collisions=np.zeros(B, np.int64),
            stalemate_count=np.zeros(B, np.int64),
            num_agents=np.zeros(B, np.int32),
        )


class World:
    """B independent worlds on one road network, stepped together.

    Args:
        network: The road network.
        config: Simulator settings.
        num_worlds: B.
        parallel: Use the multi-threaded kernels; default: when B ≥ ``PARALLEL_MIN_WORLDS``.

    After :meth:`reset` or :meth:`load` and after each :meth:`step`, the state holds the TTC tables
    and the Oracle's decisions for the next step, and :attr:`obs`, :attr:`mask` and
    :attr:`ego_beta` hold the ego's observation (when ``observe`` was requested).
    """

    def __init__(
        self,
        network: RoadNetwork,
        config: SimConfig | None = None,
        num_worlds: int = 1,
        parallel: bool | None = None,
    ) -> None:
        if not isinstance(num_worlds, int) or num_worlds < 1:
            raise ConfigError(f"num_worlds must be a positive integer, got {num_worlds!r}")
        self.network = network
        self.config = config if config is not None else SimConfig()
        self.num_worlds = num_worlds
        cfg = self.config
        self.state = WorldState.empty(num_worlds, cfg)
        B, N = num_worlds, cfg.max_agents
        use_parallel = num_worlds >= PARALLEL_MIN_WORLDS if parallel is None else parallel
        if use_parallel:
            self._predict, self._step, self._observe = (
                K.predict_parallel,
                K.step_parallel,
                K.observe_parallel,
            )
            self._step_vehicles, self._observe_vehicles = (
                K.step_vehicles_parallel,
                K.observe_vehicles_parallel,
            )
        else:
            self._predict, self._step, self._observe = (
                K.predict_serial,
                K.step_serial,
                K.observe_serial,
            )
            self._step_vehicles, self._observe_vehicles = (
                K.step_vehicles_serial,
                K.observe_vehicles_serial,
            )
        self._lane_params = np.ascontiguousarray(network.lane_params)
        self._geom = self._geometry(cfg)
        self._params = self._scalar_params(cfg)
        widths = cfg.feature_widths()
        self.feature_slices: dict[str, slice] = {}
        offsets = np.full(len(FEATURE_GROUPS), -1, np.int64)
        at = 0
        for name, width in widths.items():
            offsets[FEATURE_GROUPS.index(name)] = at
            self.feature_slices[name] = slice(at, at + width)
            at += width
        self._feat_off = offsets
        #: (B, N, F) float32: the ego's observation rows, ego first, then agents nearest first.
        self.obs = np.zeros((B, N, cfg.num_features), np.float32)
        #: (B, N) bool: which rows of :attr:`obs` hold a vehicle.
        self.mask = np.zeros((B, N), np.bool_)
        #: (B, len(REWARD_TERMS)) float64: the reward terms of the last step.
        self.reward_terms = np.zeros((B, len(REWARD_TERMS)), np.float64)
        #: (B, N) bool: the action each vehicle executed in the last step (True = go).
        self.action_taken = np.zeros((B, N), np.bool_)
        #: (B, N) int8: each vehicle's own outcome under :meth:`step_vehicles` (codes of
        #: ``OUTCOMES``; 4 for an empty slot): running while in the world, success once it reached
        #: its goal, collision, timeout. :meth:`step` leaves it as :meth:`load` set it.
        self.vehicle_outcome = np.full((B, N), K.EMPTY, np.int8)
        #: (B, N, len(REWARD_TERMS)) float64: each controlled vehicle's reward terms of the last
        #: :meth:`step_vehicles` (zero for the others).
        self.vehicle_reward_terms = np.zeros((B, N, len(REWARD_TERMS)), np.float64)
        self._vehicle_stalemate = np.zeros((B, N), np.int64)
        self._live = np.zeros((B, N), np.bool_)
        self._ego_only = np.zeros(N, np.bool_)
        self._ego_only[0] = True
        self._forced = np.zeros((B, N), np.bool_)
        self._removed = np.zeros((B, N), np.bool_)
        self._queue = np.zeros((B, N), np.int64)
        self._parent = np.zeros((B, N), np.int64)
        self._bbox = np.zeros((B, N, 4), np.float64)
        self._order = np.zeros((B, N), np.int64)
        self._dist = np.zeros((B, N), np.float64)
        self._all = np.ones(B, np.bool_)

    # ------------------------------------------------------------------ set-up
    @staticmethod
    def _geometry(cfg: SimConfig) -> NDArray[np.float64]:
        geom = np.zeros(5, np.float64)
        half_l = cfg.vehicle_length / 2.0
        half_w = cfg.vehicle_width / 2.0
        if cfg.collision_shape == "circle":
            geom[K.G_SHAPE] = K.CIRCLE
            reach = cfg.collision_distance
        else:
            geom[K.G_SHAPE] = K.RECTANGLE
            half_l += cfg.collision_margin / 2.0
            half_w += cfg.collision_margin / 2.0
            reach = 2.0 * math.hypot(half_l, half_w)
        geom[K.G_REACH2] = reach * reach
        geom[K.G_HALF_L] = half_l
        geom[K.G_HALF_W] = half_w
        geom[K.G_RADIUS] = cfg.footprint_radius
        return geom

    @staticmethod
    def _scalar_params(cfg: SimConfig) -> NDArray[np.float64]:
        p = np.zeros(K.NUM_PARAMS, np.float64)
        rw = cfg.reward
        p[K.P_DT] = cfg.dt
        p[K.P_MAX_STEPS] = cfg.max_steps
        p[K.P_GOAL_TOL] = cfg.goal_tolerance
        p[K.P_NOISE] = cfg.action_noise
        p[K.P_OBS_RANGE] = cfg.observation_range
        p[K.P_STALEMATE_STEPS] = cfg.stalemate_steps
        p[K.P_FOLLOW_RANGE] = cfg.follow_reward_range
        p[K.P_FOLLOW_WEIGHT] = rw.follow_weight
        p[K.P_LOOKAHEAD] = cfg.front_lookahead
        p[K.P_W_TIME], p[K.P_B_TIME] = rw.time
        p[K.P_W_SPEED], p[K.P_B_SPEED] = rw.speed
        p[K.P_W_TIMEOUT], p[K.P_B_TIMEOUT] = rw.timeout
        p[K.P_W_STALE], p[K.P_B_STALE] = rw.stalemate
        p[K.P_W_COLL], p[K.P_B_COLL] = rw.collision
        p[K.P_POS_SCALE] = cfg.position_scale
        p[K.P_VEL_SCALE] = cfg.velocity_scale
        p[K.P_WP_SPACING] = cfg.waypoint_spacing
        return p

    def load(self, world: int, spec: EpisodeSpec, *, validate: bool = True) -> None:
        """Start episode ``spec`` in world ``world`` (the other worlds are untouched)."""
        if not 0 <= world < self.num_worlds:
            raise ConfigError(f"world index {world} out of range [0, {self.num_worlds})")
        if validate:
            spec.validate(self.network, self.config)
        self._write_spec(world, spec)
        which = np.zeros(self.num_worlds, np.bool_)
        which[world] = True
        self._predict_and_observe(which, observe=True)

    def reset(self, specs: Sequence[EpisodeSpec], *, validate: bool = True) -> None:
        """Start one episode in every world (``len(specs)`` must equal B)."""
        if len(specs) != self.num_worlds:
            raise ConfigError(f"reset needs {self.num_worlds} episode specs, got {len(specs)}")
        for b, spec in enumerate(specs):
            if validate:
                spec.validate(self.network, self.config)
            self._write_spec(b, spec)
        self._predict_and_observe(self._all, observe=True)

    def _write_spec(self, b: int, spec: EpisodeSpec) -> None:
        st, cfg, net = self.state, self.config, self.network
        st.active[b] = False
        st.moving[b] = False
        st.agent_id[b] = -1
        st.route_n[b] = 1
        st.route_start[b] = 0.0
        st.route_lane[b] = 0
        st.s[b] = 0.0
        st.lane_slot[b] = 0
        st.speed[b] = 1.0
        st.beta[b] = 0.0
        for k, vehicle in enumerate(spec.vehicles):
            lanes = [net.index[lane_id] for lane_id in vehicle.route]
            n = len(lanes)
            st.route_lane[b, k, :n] = lanes
            st.route_start[b, k, 1 : n + 1] = np.cumsum([net.lanes[i].length for i in lanes])
            st.route_start[b, k, n + 1 :] = st.route_start[b, k, n]
            st.route_n[b, k] = n
            st.s[b, k] = vehicle.start_s
            st.lane_slot[b, k] = max(
                0, int(np.searchsorted(st.route_start[b, k, :n], vehicle.start_s, "right")) - 1
            )
            v = cfg.speed(vehicle.beta)
            st.speed[b, k] = v
            st.beta[b, k] = vehicle.beta
            st.priority[b, k] = spec.ego_priority if k == 0 else float(vehicle.agent_id)
            st.agent_id[b, k] = vehicle.agent_id
            st.active[b, k] = True
            st.moving[b, k] = True
            st.ttc_threshold[b, k] = cfg.ttc_travel / v
        st.seed[b] = np.uint64(spec.seed)
        st.t[b] = 0
        st.outcome[b] = K.RUNNING
        st.bg_collisions[b] = 0
        st.stalemate_count[b] = 0
        st.num_agents[b] = len(spec.agents)
        self.reward_terms[b] = 0.0
        self.action_taken[b] = False
        self.vehicle_outcome[b] = K.EMPTY
        self.vehicle_outcome[b, : len(spec.vehicles)] = K.RUNNING
        self.vehicle_reward_terms[b] = 0.0
        self._vehicle_stalemate[b] = 0
        K.fill_horizon_world(
            self._lane_params,
            st.route_lane[b],
            st.route_start[b],
            st.route_n[b],
            st.s[b],
            st.lane_slot[b],
            st.speed[b],
            st.active[b],
            st.horizon[b],
            cfg.dt,
        )

    # ------------------------------------------------------------------ stepping
    def step(
        self, ego_action: NDArray[np.integer] | Sequence[int], *, observe: bool = True
    ) -> None:
        """Advance every running world by one step; finished worlds stay as they are.

        Args:
            ego_action: (B,) ego actions, 0 = stop, 1 = go.
            observe: Also compute the ego's observation for the next step.
        """
        actions = np.asarray(ego_action)
        if actions.shape != (self.num_worlds,):
            raise ConfigError(
                f"ego_action must have shape ({self.num_worlds},), got {actions.shape}"
            )
        if not np.all((actions == 0) | (actions == 1)):
            raise ConfigError("ego actions must be 0 (stop) or 1 (go)")
        st = self.state
        running = st.outcome == K.RUNNING
        self._step(
            actions.astype(np.int64, copy=False),
            self._lane_params,
            st.route_lane,
            st.route_start,
            st.route_n,
            st.s,
            st.lane_slot,
            st.speed,
            st.beta,
            st.active,
            st.moving,
            st.horizon,
            st.oracle_stop,
            st.stop_weight,
            st.seed,
            st.t,
            st.outcome,
            st.bg_collisions,
            st.stalemate_count,
            self.reward_terms,
            self.action_taken,
            self._ego_only,
            self._forced,
            self._removed,
            self._queue,
            self._parent,
            self._geom,
            self._params,
        )
        self._predict_and_observe(running, observe=observe)

    def step_vehicles(
        self, actions: NDArray[np.integer] | NDArray[np.bool_], controlled: NDArray[np.bool_]
    ) -> None:
        """The multi-agent step: advance every running world by one step, the caller driving the
        vehicles of ``controlled``.

        Controlled vehicles take their actions as given (action noise and the stalemate breaker
        leave them alone); the other vehicles act by the Oracle. A vehicle that reaches its goal
        leaves the world (:attr:`vehicle_outcome` success), as does every vehicle of a colliding
        pair (collision; the Oracle-driven ones count in ``state.bg_collisions``). Each controlled
        vehicle that was running gets the reward terms of :class:`~midas.sim.config.RewardConfig`
        in :attr:`vehicle_reward_terms`, with its own β, its own stalemate count and the car
        ahead on its own route; at the time limit the running ones time out. A world's episode is
        over when none of its controlled vehicles is running; ``state.outcome`` then reads
        timeout if one timed out, else collision if one collided, else success. Nothing is
        observed: call :meth:`observe_vehicles`. (:meth:`snapshot` covers :meth:`step` only.)

        Args:
            actions: (B, N) integers, 0 = stop, 1 = go, for every slot (read where controlled).
            controlled: (B, N) bool: the vehicles the caller drives; every running world must
                have one that is running.
        """
        B, N = self.num_worlds, self.config.max_agents
        a = np.asarray(actions)
        c = np.asarray(controlled)
        if a.shape != (B, N) or a.dtype.kind not in "iub" or not np.all((a == 0) | (a == 1)):
            raise ConfigError(f"actions must be a ({B}, {N}) array of integers, each 0 or 1")
        if c.shape != (B, N) or c.dtype != np.bool_:
            raise ConfigError(f"controlled must be a ({B}, {N}) bool array")
        st = self.state
        running = st.outcome == K.RUNNING
        driven = (c & (self.vehicle_outcome == K.RUNNING)).any(axis=1)
        if (running & ~driven).any():
            b = int(np.flatnonzero(running & ~driven)[0])
            raise ConfigError(f"world {b} is running but none of its controlled vehicles is")
        self._step_vehicles(
            a.astype(np.int64, copy=False),
            np.ascontiguousarray(c),
            self._lane_params,
            st.route_lane,
            st.route_start,
            st.route_n,
            st.s,
            st.lane_slot,
            st.speed,
            st.beta,
            st.active,
            st.moving,
            st.horizon,
            st.oracle_stop,
            st.stop_weight,
            st.seed,
            st.t,
            st.outcome,
            st.bg_collisions,
            self.vehicle_outcome,
            self._vehicle_stalemate,
            self.vehicle_reward_terms,
            self.action_taken,
            self._live,
            self._forced,
            self._removed,
            self._queue,
            self._parent,
            self._geom,
            self._params,
        )
        self._predict_and_observe(running, observe=False)

    def _predict_and_observe(self, which: NDArray[np.bool_], *, observe: bool) -> None:
        st = self.state
        self._predict(
            which,
            self._lane_params,
            st.route_lane,
            st.route_start,
            st.route_n,
            st.s,
            st.lane_slot,
            st.active,
            st.moving,
            st.horizon,
            st.priority,
            st.ttc_threshold,
            self._geom,
            self.config.dt,
            st.ttc,
            st.oracle_stop,
            st.stop_weight,
            self._bbox,
            st.front_gap,
            self.config.front_lookahead,
        )
        if observe:
            self.observe(which)

    def observe(self, which: NDArray[np.bool_] | None = None) -> None:
        """Compute the ego's observation into :attr:`obs` and :attr:`mask` (for ``which`` worlds)."""
        st = self.state
        self._observe(
            self._all if which is None else which,
            self._lane_params,
            st.route_lane,
            st.route_start,
            st.route_n,
            st.s,
            st.lane_slot,
            st.speed,
            st.active,
            st.moving,
            st.horizon,
            st.ttc,
            self._geom,
            self._params,
            self._feat_off,
            self.config.num_waypoints,
            self.obs,
            self.mask,
            self._order,
            self._dist,
        )

    def observe_vehicles(
        self,
        vehicles: NDArray[np.integer],
        obs: NDArray[np.float32],
        mask: NDArray[np.bool_],
    ) -> None:
        """Observations from any vehicles, each in its own frame, batched over worlds.

        Vehicle ``vehicles[b, m]`` of world b observes as the ego does in :attr:`obs` (itself in
        row 0, then the vehicles in its range, nearest first; the same features, scales and TTC
        hypotheses, with itself in the ego's place) into ``obs[b, m]`` and ``mask[b, m]``. A vehicle
        that has left the world observes from where it left; −1 writes zeros.

        Args:
            vehicles: (B, M) integer slots in [−1, N).
            obs: (B, M, N, F) float32, written.
            mask: (B, M, N) bool, written.
        """
        B, N, F = self.num_worlds, self.config.max_agents, self.config.num_features
        v = np.asarray(vehicles)
        if v.ndim != 2 or v.shape[0] != B or v.dtype.kind not in "iu":
            raise ConfigError(f"vehicles must be a ({B}, M) integer array, got {v.dtype} {v.shape}")
        if v.size and (v.min() < -1 or v.max() >= N):
            raise ConfigError(f"vehicle slots must lie in [-1, {N}) (−1: none)")
        M = v.shape[1]
        for name, array, shape, dtype in (
            ("obs", obs, (B, M, N, F), np.float32),
            ("mask", mask, (B, M, N), np.bool_),
        ):
            if (
                not isinstance(array, np.ndarray)
                or array.shape != shape
                or array.dtype != dtype
                or not array.flags.c_contiguous
            ):
                raise ConfigError(f"{name} must be a C-contiguous {np.dtype(dtype)} array {shape}")
        st = self.state
        self._observe_vehicles(
            v.astype(np.int64, copy=False),
            self._lane_params,
            st.route_lane,
            st.route_start,
            st.route_n,
            st.s,
            st.lane_slot,
            st.speed,
            st.active,
            st.moving,
            st.horizon,
            st.ttc,
            self._geom,
            self._params,
            self._feat_off,
            self.config.num_waypoints,
            obs,
            mask,
            self._order,
            self._dist,
        )

    # ------------------------------------------------------------------ snapshots
    def snapshot(self) -> dict[str, NDArray[Any]]:
        """Copies of every array that determines the future of the worlds (for checkpoints)."""
        arrays = {f.name: getattr(self.state, f.name).copy() for f in fields(WorldState)}
        arrays.update(
            obs=self.obs.copy(),
            mask=self.mask.copy(),
            reward_terms=self.reward_terms.copy(),
            action_taken=self.action_taken.copy(),
        )
        return arrays

    def restore(self, snapshot: dict[str, NDArray[Any]]) -> None:
        """Put the worlds back in the state of :meth:`snapshot` (same B and config).

        Every array is checked before any is copied, so that a snapshot from a damaged or
        hand-made file never reaches the compiled kernels: shapes and dtypes, the route indices
        within the map and the routes, outcomes among the known ones, finite positions.

        Raises:
            ConfigError: naming the first field that does not fit; the worlds are unchanged.
        """
        names = [f.name for f in fields(WorldState)] + [
            "obs",
            "mask",
            "reward_terms",
            "action_taken",
        ]
        arrays: dict[str, NDArray[Any]] = {}
        for name in names:
            target = getattr(self.state, name) if hasattr(self.state, name) else getattr(self, name)
            if name not in snapshot:
                raise ConfigError(f"snapshot lacks field {name!r}")
            source = np.asarray(snapshot[name])
            if source.shape != target.shape or source.dtype != target.dtype:
                raise ConfigError(
                    f"snapshot field {name!r} is {source.dtype} {source.shape}, the world's "
                    f"{target.dtype} {target.shape}"
                )
            arrays[name] = source
        self._check_snapshot(arrays)
        for name, source in arrays.items():
            target = getattr(self.state, name) if hasattr(self.state, name) else getattr(self, name)
            target[...] = source

    def _check_snapshot(self, a: dict[str, NDArray[Any]]) -> None:
        """The value checks of :meth:`restore` (shapes and dtypes already fit)."""
        R = self.config.max_route_lanes
        lanes = len(self.network.lanes)
        route_n, lane_slot, route_lane = a["route_n"], a["lane_slot"], a["route_lane"]
        if route_n.min(initial=1) < 1 or route_n.max(initial=1) > R:
            raise ConfigError(f"snapshot field 'route_n' outside 1…{R}")
        if lane_slot.min(initial=0) < 0 or (lane_slot >= route_n).any():
            raise ConfigError("snapshot field 'lane_slot' outside its route")
        used = np.arange(R)[None, None, :] < route_n[..., None]
        if (route_lane[used] < 0).any() or (route_lane[used] >= lanes).any():
            raise ConfigError(f"snapshot field 'route_lane' outside the map's {lanes} lanes")
        if not np.isin(a["outcome"], (K.RUNNING, K.SUCCESS, K.COLLISION, K.TIMEOUT, K.EMPTY)).all():
            raise ConfigError("snapshot field 'outcome' holds an unknown outcome")
        if (a["agent_id"] < -1).any() or (a["t"] < 0).any() or (a["num_agents"] < 0).any():
            raise ConfigError("snapshot fields 'agent_id', 't' or 'num_agents' out of range")
        for name in ("route_start", "s", "speed", "beta", "priority", "horizon", "obs"):
            if not np.isfinite(a[name]).all():
                raise ConfigError(f"snapshot field {name!r} holds NaN or inf")

    # ------------------------------------------------------------------ read-outs
    @property
    def ego_beta(self) -> NDArray[np.float64]:
        """(B,) the ego's driver type."""
        return self.state.beta[:, 0]

    @property
    def reward(self) -> NDArray[np.float64]:
        """(B,) the ego's reward of the last step: the sum of :attr:`reward_terms`."""
        return np.asarray(self.reward_terms.sum(axis=1))

    @property
    def terminated(self) -> NDArray[np.bool_]:
        """(B,) the episode ended by success or the ego's collision."""
        o = self.state.outcome
        return np.asarray((o == K.SUCCESS) | (o == K.COLLISION))

    @property
    def truncated(self) -> NDArray[np.bool_]:
        """(B,) the episode reached the time limit."""
        return np.asarray(self.state.outcome == K.TIMEOUT)

    @property
    def done(self) -> NDArray[np.bool_]:
        """(B,) the episode is over."""
        return np.asarray(self.state.outcome != K.RUNNING)

    def poses(self) -> NDArray[np.float64]:
        """(B, N, 3) copy of the current x, y (metres) and heading (radians, unwrapped) of every
        slot; only slots with ``state.active`` hold a vehicle."""
        return self.state.horizon[:, :, 0, :].copy()
