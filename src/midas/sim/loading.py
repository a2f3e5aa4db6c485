"""Episodes written as state arrays: an episode's vehicles (routes, positions, speeds, β,
priorities, drivers) into one row of a world's state or of an
:class:`~midas.sim.state.EpisodePack`, their routes rows of a table of the routes seen so far."""

from __future__ import annotations

from bisect import bisect_right
from itertools import accumulate

import numpy as np

from midas.roads.network import RoadNetwork
from midas.sim.config import SimConfig
from midas.sim.spec import AGENT_DRIVERS, EpisodeSpec
from midas.sim.state import EpisodePack, WorldState


class RouteTable:
    """The distinct routes loaded so far, each a row of ``lanes`` ((K, R) int32: lane indices,
    then 0), ``starts`` ((K, R + 1) float64, metres: the arc lengths at which its lanes start,
    then its length, repeated) and ``n_lanes`` ((K,) int32).

    A memo for :meth:`midas.sim.world.World.load`: a map has few distinct routes, and a reload is
    on the timed path of every batch of episodes, where one indexed copy per field beats one write per vehicle.
    """

    def __init__(self, network: RoadNetwork, max_route_lanes: int) -> None:
        self._index: dict[tuple[str, ...], int] = {}
        self._network = network
        self._lane_length = [lane.length for lane in network.lanes]
        self.lanes = np.zeros((16, max_route_lanes), np.int32)
        self.starts = np.zeros((16, max_route_lanes + 1), np.float64)
        self.n_lanes = np.zeros(16, np.int32)
        #: Each route's ``starts`` row up to its length and its lane count, as Python values.
        self.start_lists: list[list[float]] = []
        self.n_list: list[int] = []

    def row(self, route: tuple[str, ...]) -> int:
        """The row of ``route``, added on first sight."""
        r = self._index.get(route)
        if r is not None:
            return r
        r = len(self.n_list)
        if r == self.n_lanes.shape[0]:
            self.lanes = np.concatenate([self.lanes, np.zeros_like(self.lanes)])
            self.starts = np.concatenate([self.starts, np.zeros_like(self.starts)])
            self.n_lanes = np.concatenate([self.n_lanes, np.zeros_like(self.n_lanes)])
        lanes = [self._network.index[lane_id] for lane_id in route]
        n = len(lanes)
        # ``accumulate`` adds in route order as ``np.cumsum`` would.
        starts = [0.0, *accumulate(self._lane_length[i] for i in lanes)]
        self.lanes[r, :n] = lanes
        self.starts[r, : n + 1] = starts
        self.starts[r, n + 1 :] = starts[n]
        self.n_lanes[r] = n
        self.start_lists.append(starts)
        self.n_list.append(n)
        self._index[route] = r
        return r


def write_vehicles(
    rec: WorldState | EpisodePack,
    b: int,
    spec: EpisodeSpec,
    config: SimConfig,
    routes: RouteTable,
) -> None:
    """Write the vehicles of ``spec`` into row b of ``rec`` (a world's state, or a pack of
    episodes: the fields of :class:`~midas.sim.state.EpisodePack`) under ``config``, their routes
    rows of ``routes``."""
    rec.active[b] = False
    rec.agent_id[b] = -1
    rec.route_n[b] = 1
    rec.route_start[b] = 0.0
    rec.route_lane[b] = 0
    rec.s[b] = 0.0
    rec.lane_slot[b] = 0
    rec.speed[b] = 1.0
    rec.beta[b] = 0.0
    # Plain Python per vehicle and one array write per field: a reload is on the timed path of
    # every batch of episodes.
    vehicles = spec.vehicles
    m = len(vehicles)
    rows = np.array([routes.row(vehicle.route) for vehicle in vehicles], np.intp)
    rec.route_lane[b, :m] = routes.lanes[rows]
    rec.route_start[b, :m] = routes.starts[rows]
    rec.route_n[b, :m] = routes.n_lanes[rows]
    rec.lane_slot[b, :m] = [
        max(0, bisect_right(routes.start_lists[r], vehicle.start_s, 0, routes.n_list[r]) - 1)
        for r, vehicle in zip(rows.tolist(), vehicles, strict=True)
    ]
    speed = [config.speed(vehicle.beta) for vehicle in vehicles]
    rec.s[b, :m] = [vehicle.start_s for vehicle in vehicles]
    rec.speed[b, :m] = speed
    rec.beta[b, :m] = [vehicle.beta for vehicle in vehicles]
    rec.priority[b, :m] = [spec.ego_priority, *(float(agent.agent_id) for agent in spec.agents)]
    rec.agent_id[b, :m] = [vehicle.agent_id for vehicle in vehicles]
    rec.active[b, :m] = True
    rec.ttc_threshold[b, :m] = [
        -1.0 if vehicle.driver == "car-follower" else vehicle.ttc_scale * config.ttc_travel / v
        for vehicle, v in zip(vehicles, speed, strict=True)
    ]
    rec.driver[b, :m] = [AGENT_DRIVERS.index(vehicle.driver) for vehicle in vehicles]
    rec.reaction[b, :m] = [vehicle.reaction_steps for vehicle in vehicles]
    rec.seed[b] = np.uint64(spec.seed)
    rec.num_agents[b] = len(spec.agents)
