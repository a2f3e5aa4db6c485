"""Generic episodes: an ego crossing one intersection, with 0–25 agents placed around its route.

Recipe (the original's, with its bugs fixed; see the "Choices" in docs/design.md):

1. The ego: pick one of the map's intersections uniformly (optionally of one kind), then one of
   its lanes uniformly; the route is [a predecessor, the lane, a successor, a successor of that],
   each choice uniform. The ego starts 2.5 m before the end of the first lane; its goal is the end
   of the route. β ~ U[−1, 1].
2. The lane set: the ego's route, every lane of an intersection on it, and their direct
   predecessors and successors.
3. Each agent: a lane of the set and a position on it, uniform in arc length; a random walk
   through successors while inside the set, then ``extra_lanes`` more lanes; β ~ U[−1, 1].
   A placement is rejected if it collides with a vehicle already placed, is within the follow
   distance of one on the same lane or a directly joined lane, or would collide with one within
   ``spawn_horizon_s`` under any of the hypotheses (stop, go), (go, stop), (go, go) sooner than
   either vehicle's TTC threshold. After ``max_tries`` rejections the lane set grows by one
   degree (up to ``max_lane_set_depth``); an agent that still does not fit is dropped.
4. Agent ids are a random permutation of 1..n; the ego's tie-break rank is uniform among them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.names import INTERSECTION_KINDS
from midas.roads.geometry import LANE_LENGTH
from midas.roads.network import RoadNetwork
from midas.scenarios.placement import conflict_free, go_horizon, start_is_clear
from midas.sim.config import SimConfig
from midas.sim.spec import AgentSpec, EpisodeSpec
from midas.validate import require_int, require_number, require_positive, short_repr


@dataclass(frozen=True)
class GenericConfig:
    """Settings of the generic episode generator.

    Attributes:
        min_agents: Fewest agents requested (inclusive).
        max_agents: Most agents requested (inclusive); at most ``SimConfig.max_agents − 1``.
        intersection_kind: Restrict the ego's intersection to one kind (None: any).
        ego_start_before_end: The ego starts this far before the end of its first lane, metres.
        extra_lanes: Lanes an agent's route continues after leaving the lane set.
        max_tries: Placement attempts per agent before the lane set grows.
        max_lane_set_depth: Most degrees of predecessors and successors the lane set grows to.
        spawn_horizon_s: Look-ahead of the placement's collision check, seconds.
    """

    min_agents: int = 0
    max_agents: int = 25
    intersection_kind: str | None = None
    ego_start_before_end: float = 2.5
    extra_lanes: int = 2
    max_tries: int = 20
    max_lane_set_depth: int = 8
    spawn_horizon_s: float = 1.0

    def __post_init__(self) -> None:
        # At most 63 agents: a world holds at most 64 vehicles (SimConfig.max_agents), the ego
        # included.
        require_int("min_agents", self.min_agents, 0, 63)
        require_int("max_agents", self.max_agents, 0, 63)
        if self.min_agents > self.max_agents:
            raise ConfigError(
                f"need 0 ≤ min_agents ≤ max_agents, got {self.min_agents} and {self.max_agents}"
            )
        if self.intersection_kind is not None and self.intersection_kind not in INTERSECTION_KINDS:
            raise ConfigError(
                f"intersection_kind must be one of {', '.join(INTERSECTION_KINDS)} or None, "
                f"got {self.intersection_kind!r}"
            )
        require_number("ego_start_before_end", self.ego_start_before_end, 0.0)
        require_int("extra_lanes", self.extra_lanes, 0, 1000)
        require_int("max_tries", self.max_tries, 1, 1_000_000)
        require_int("max_lane_set_depth", self.max_lane_set_depth, 1, 1000)
        require_positive("spawn_horizon_s", self.spawn_horizon_s)


class GenericEpisodes:
    """Draws generic episodes for one map and simulator configuration."""

    def __init__(
        self,
        network: RoadNetwork,
        sim: SimConfig | None = None,
        config: GenericConfig | None = None,
    ) -> None:
        self.network = network
        self.sim = sim if sim is not None else SimConfig()
        self.config = config if config is not None else GenericConfig()
        if self.config.max_agents > self.sim.max_agents - 1:
            raise ConfigError(
                f"generic max_agents {self.config.max_agents} exceeds the world's capacity "
                f"({self.sim.max_agents - 1} agents besides the ego)"
            )
        kind = self.config.intersection_kind
        self._intersections = [
            it for it in network.intersections if kind is None or it.kind == kind
        ]
        if not self._intersections:
            raise ConfigError(
                f"map {network.name!r} has no intersection" + (f" of kind {kind!r}" if kind else "")
            )
        self._steps = max(1, round(self.config.spawn_horizon_s / self.sim.dt))
        self._lane_params = np.ascontiguousarray(network.lane_params)
        # joined[a, b]: lanes a and b are the same lane or one directly follows the other.
        n = len(network.lanes)
        self._joined = np.eye(n, dtype=np.bool_)
        for a, nexts in enumerate(network.successor_index):
            for b in nexts:
                self._joined[a, b] = self._joined[b, a] = True

    def draw(self, rng: np.random.Generator, num_agents: int | None = None) -> EpisodeSpec:
        """One episode; ``num_agents`` requested agents (default: uniform in the configured range).

        When an agent cannot be placed after ``max_tries`` attempts, the lane set grows by one more
        degree of predecessors and successors (up to ``max_lane_set_depth``); an agent that still
        cannot be placed is dropped, so crowded episodes may hold fewer agents than requested.
        """
        net, cfg, sim = self.network, self.config, self.sim
        if num_agents is None:
            num_agents = int(rng.integers(cfg.min_agents, cfg.max_agents + 1))
        elif (
            isinstance(num_agents, bool)
            or not isinstance(num_agents, int | np.integer)
            or not 0 <= num_agents <= sim.max_agents - 1
        ):
            raise ConfigError(
                f"num_agents must be an integer in [0, {sim.max_agents - 1}], "
                f"got {short_repr(num_agents)}"
            )
        inter = self._intersections[int(rng.integers(len(self._intersections)))]
        lane = inter.lanes[int(rng.integers(len(inter.lanes)))]
        pred = _choice(rng, net.predecessors(lane))
        succ1 = _choice(rng, net.successors(lane))
        succ2 = _choice(rng, net.successors(succ1))
        ego_route = (pred, lane, succ1, succ2)
        ego_s = max(0.0, net.lane(pred).length - cfg.ego_start_before_end)
        ego = AgentSpec(ego_route, ego_s, float(rng.uniform(-1.0, 1.0)), 0)
        return self.populate(rng, ego, (), num_agents)

    def populate(
        self,
        rng: np.random.Generator,
        ego: AgentSpec,
        vehicles: Sequence[AgentSpec],
        num_agents: int,
    ) -> EpisodeSpec:
        """An episode of ``ego``, the given agents and ``num_agents`` more placed around its route.

        The new agents avoid every vehicle already there (the checks of step 3). The episode's
        agents are the given ones, in order, then the new ones; their ids are drawn as a random
        permutation of 1..n over all of them, then the ego's tie-break rank and the seed.
        """
        net, cfg, sim = self.network, self.config, self.sim
        if len(vehicles) + num_agents > sim.max_agents - 1:
            raise ConfigError(
                f"{len(vehicles)} + {num_agents} agents exceed the world's capacity "
                f"({sim.max_agents - 1} besides the ego)"
            )
        depth = 1
        lane_set = self._lane_set(ego.route, depth)
        lane_list = sorted(lane_set)
        placed = _Placement(sim, self._steps)
        for vehicle in (ego, *vehicles):
            lanes = [net.index[lane_id] for lane_id in vehicle.route]
            slot = int(
                np.searchsorted(
                    np.cumsum([net.lanes[i].length for i in lanes]), vehicle.start_s, "right"
                )
            )
            placed.add(
                self._horizon(lanes, vehicle.start_s, vehicle.beta),
                lanes[min(slot, len(lanes) - 1)],
                sim.ttc_travel / sim.speed(vehicle.beta),
            )
        agents: list[AgentSpec] = list(vehicles)
        for _ in range(num_agents):
            while True:
                agent = self._place(rng, lane_list, lane_set, placed)
                if agent is not None:
                    agents.append(agent)
                    break
                if depth >= cfg.max_lane_set_depth:
                    break
                depth += 1
                lane_set = self._lane_set(ego.route, depth)
                lane_list = sorted(lane_set)
        ids = rng.permutation(len(agents)) + 1
        agents = [
            AgentSpec(a.route, a.start_s, a.beta, int(i)) for a, i in zip(agents, ids, strict=True)
        ]
        ego_priority = float(rng.integers(0, len(agents) + 1)) + 0.5
        seed = int(rng.integers(0, 2**63 - 1))
        return EpisodeSpec(ego, tuple(agents), ego_priority, seed)

    # ------------------------------------------------------------------ helpers
    def _lane_set(self, route: tuple[str, ...], depth: int) -> set[int]:
        net = self.network
        grown = {net.index[lane_id] for lane_id in route}
        for lane_id in route:
            inter = net.intersection_of_lane.get(lane_id)
            if inter is not None:
                grown.update(net.index[i] for i in net.intersection(inter).lanes)
        for _ in range(depth):
            ring = set(grown)
            for i in grown:
                ring.update(net.predecessor_index[i])
                ring.update(net.successor_index[i])
            grown = ring
        return grown

    def _place(
        self,
        rng: np.random.Generator,
        lane_list: list[int],
        lane_set: set[int],
        placed: _Placement,
    ) -> AgentSpec | None:
        net, sim = self.network, self.sim
        for _try in range(self.config.max_tries):
            lane = lane_list[int(rng.integers(len(lane_list)))]
            s0 = float(rng.uniform(0.0, net.lanes[lane].length))
            beta = float(rng.uniform(-1.0, 1.0))
            if not start_is_clear(
                self._lane_params,
                lane,
                s0,
                placed.go,
                placed.lane,
                placed.count,
                self._joined,
                placed.collision_distance,
                placed.follow_centre,
            ):
                continue
            route = self._walk(rng, lane, lane_set)
            go = self._horizon(route, s0, beta)
            threshold = sim.ttc_travel / sim.speed(beta)
            if conflict_free(
                go,
                threshold,
                placed.go,
                placed.threshold,
                placed.count,
                placed.collision_distance,
                sim.dt,
            ):
                placed.add(go, lane, threshold)
                return AgentSpec(tuple(net.lanes[i].id for i in route), s0, beta, -1)
        return None

    def _walk(self, rng: np.random.Generator, start: int, lane_set: set[int]) -> list[int]:
        succ = self.network.successor_index
        limit = self.sim.max_route_lanes
        route = [start]
        while route[-1] in lane_set and len(route) < limit:
            options = succ[route[-1]]
            route.append(options[int(rng.integers(len(options)))])
        for _ in range(self.config.extra_lanes):
            if len(route) >= limit:
                break
            options = succ[route[-1]]
            route.append(options[int(rng.integers(len(options)))])
        return route

    def _horizon(self, route: list[int], s0: float, beta: float) -> NDArray[np.float64]:
        """(steps + 1, 2) positions under the go hypothesis."""
        lanes = np.asarray(route, np.int64)
        starts = np.zeros(len(route) + 1)
        np.cumsum(self._lane_params[lanes, LANE_LENGTH], out=starts[1:])
        out = np.empty((self._steps + 1, 2))
        go_horizon(self._lane_params, lanes, starts, s0, self.sim.speed(beta) * self.sim.dt, out)
        return out


def long_routes(
    network: RoadNetwork, sim: SimConfig | None = None, config: GenericConfig | None = None
) -> list[str]:
    """Warnings about the ego routes generic episodes draw that are too long for the episode
    limit: per intersection, the routes (predecessor, intersection lane, successor, its
    successor; the ego starting ``ego_start_before_end`` before the predecessor's end) that a
    driver of type β = −1 (the slowest), or even β = 1, cannot drive to the end within
    ``max_steps`` steps at its desired speed, never stopping. Their episodes time out however
    the ego drives. Empty when every route fits."""
    sim = sim if sim is not None else SimConfig()
    config = config if config is not None else GenericConfig()
    limit = sim.max_steps * sim.dt
    slow, fast = sim.speed(-1.0), sim.speed(1.0)
    length = {lane.id: lane.length for lane in network.lanes}
    warnings: list[str] = []
    for inter in network.intersections:
        if config.intersection_kind is not None and inter.kind != config.intersection_kind:
            continue
        distances = [
            min(length[pred], config.ego_start_before_end)
            + length[lane]
            + length[succ1]
            + length[succ2]
            for lane in inter.lanes
            for pred in network.predecessors(lane)
            for succ1 in network.successors(lane)
            for succ2 in network.successors(succ1)
        ]
        if not distances:
            continue
        too_slow = sum(d > slow * limit for d in distances)
        too_fast = sum(d > fast * limit for d in distances)
        if too_slow:
            longest = max(distances)
            warnings.append(
                f"intersection {inter.id!r}: {too_slow} of its {len(distances)} ego routes are "
                f"longer than the slowest driver (β = −1, {slow:.1f} m/s) drives in the "
                f"{limit:g} s episode limit ({slow * limit:.0f} m; the longest is {longest:.0f} "
                f"m)"
                + (
                    f", {too_fast} longer than even the fastest (β = 1, {fast:.1f} m/s) drives"
                    if too_fast
                    else ""
                )
                + ": their generic episodes time out however the ego drives"
            )
    return warnings


class _Placement:
    """The vehicles placed so far, as arrays for the compiled checks."""

    def __init__(self, sim: SimConfig, steps: int) -> None:
        self.collision_distance = sim.collision_distance
        self.follow_centre = sim.follow_distance + 2.0 * sim.footprint_radius
        self.dt = sim.dt
        capacity = sim.max_agents
        self.go = np.zeros((capacity, steps + 1, 2))
        self.lane = np.zeros(capacity, np.int64)
        self.threshold = np.zeros(capacity)
        self.count = 0

    def add(self, go: NDArray[np.float64], lane: int, threshold: float) -> None:
        self.go[self.count] = go
        self.lane[self.count] = lane
        self.threshold[self.count] = threshold
        self.count += 1


def _choice(rng: np.random.Generator, options: tuple[str, ...]) -> str:
    return options[int(rng.integers(len(options)))]
