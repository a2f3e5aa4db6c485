"""Conflict sites: the points where lanes of one T-intersection or roundabout cross or merge,
and when a vehicle driving alone reaches one.

The interaction episodes (:mod:`midas.scenarios.interaction`) and the influence episodes
(:mod:`midas.scenarios.influence`) are timed at these sites, and checked by rollout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from midas.errors import SpecError
from midas.roads.intersections import IntersectionKind
from midas.roads.network import RoadNetwork
from midas.sim.config import SimConfig
from midas.sim.spec import AgentSpec, EpisodeSpec
from midas.sim.world import World

#: Conflict points closer than this are one site, metres.
SITE_TOLERANCE_M = 1e-6
#: Intersection kinds whose conflict points are sites.
SITE_KINDS: tuple[str, ...] = ("t-intersection", "roundabout")
#: Worlds stepped together when measuring arrivals.
ROLLOUT_WORLDS = 256


@dataclass(frozen=True)
class ConflictSite:
    """A point where two or three lanes of one intersection cross or merge.

    Attributes:
        id: ``"<intersection>:<lane>+<lane>[+<lane>]"``, e.g. ``"t4:B7+B10+B11"``.
        intersection: Id of the intersection.
        intersection_kind: ``"t-intersection"`` or ``"roundabout"``.
        kind: ``"merge"`` (the lanes end here and continue into one lane) or ``"cross"``.
        point: (x, y) of the point, metres.
        lanes: Ids of the lanes through the point, in map order.
        s: Arc length of the point along each lane, metres.
    """

    id: str
    intersection: str
    intersection_kind: IntersectionKind
    kind: Literal["cross", "merge"]
    point: tuple[float, float]
    lanes: tuple[str, ...]
    s: tuple[float, ...]


def conflict_sites(network: RoadNetwork) -> tuple[ConflictSite, ...]:
    """The conflict sites of ``network``: its conflict points grouped by location.

    Only points whose lanes both lie in one T-intersection or roundabout count; points closer than
    ``SITE_TOLERANCE_M`` are one site. The sites are ordered by intersection (map order), then by
    their lanes' map order.
    """
    groups: list[tuple[str, tuple[float, float], dict[str, float], set[str]]] = []
    for cp in network.conflict_points:
        inter_id = network.intersection_of_lane.get(cp.lane_a)
        if inter_id is None or network.intersection_of_lane.get(cp.lane_b) != inter_id:
            continue
        if network.intersection(inter_id).kind not in SITE_KINDS:
            continue
        for inter, point, at, kinds in groups:
            near = math.hypot(point[0] - cp.point[0], point[1] - cp.point[1]) <= SITE_TOLERANCE_M
            if inter == inter_id and near:
                at.setdefault(cp.lane_a, cp.s_a)
                at.setdefault(cp.lane_b, cp.s_b)
                kinds.add(cp.kind)
                break
        else:
            groups.append((inter_id, cp.point, {cp.lane_a: cp.s_a, cp.lane_b: cp.s_b}, {cp.kind}))
    inter_order = {it.id: i for i, it in enumerate(network.intersections)}
    sites = []
    for inter_id, point, lane_s, kinds in groups:
        lanes = tuple(sorted(lane_s, key=network.index.__getitem__))
        sites.append(
            ConflictSite(
                id=f"{inter_id}:{'+'.join(lanes)}",
                intersection=inter_id,
                intersection_kind=network.intersection(inter_id).kind,
                kind="merge" if kinds == {"merge"} else "cross",
                point=(float(point[0]), float(point[1])),
                lanes=lanes,
                s=tuple(float(lane_s[lane]) for lane in lanes),
            )
        )
    sites.sort(
        key=lambda site: (
            inter_order[site.intersection],
            tuple(network.index[lane] for lane in site.lanes),
        )
    )
    return tuple(sites)


def site_arc_length(
    network: RoadNetwork, site: ConflictSite, route: tuple[str, ...], episode: int
) -> float:
    """Route arc length of the site point: at the last site lane of the route, metres.

    Raises:
        SpecError: naming ``episode`` (its index, for the message) if ``route`` does not pass
            through ``site``.
    """
    on_site = [i for i, lane in enumerate(route) if lane in site.lanes]
    if not on_site:
        raise SpecError(f"episode {episode}: route {route} does not pass site {site.id}")
    i = on_site[-1]
    return network.route_length(route[:i]) + site.s[site.lanes.index(route[i])]


def solo_arrivals(
    network: RoadNetwork,
    sim: SimConfig,
    vehicles: Sequence[AgentSpec],
    site_s: Sequence[float],
) -> NDArray[np.int64]:
    """Steps at which each vehicle, driving alone and always going, reaches its site point.

    Each vehicle is the only one of its own world (as its ego); its arrival is the first step
    after which its arc length is at or past ``site_s`` (metres along its route).

    Returns:
        (V,) int64: each vehicle's arrival step; −1 where it did not arrive within
        ``SimConfig.max_steps``.
    """
    solo = [EpisodeSpec(AgentSpec(v.route, v.start_s, v.beta, 0), (), 0.5) for v in vehicles]
    arrivals = np.full(len(solo), -1, np.int64)
    if not solo:
        return arrivals
    # One vehicle per world is light work: the serial kernels are as fast here and spare the
    # compilation of the multi-threaded ones.
    world = World(network, sim, num_worlds=min(ROLLOUT_WORLDS, len(solo)), parallel=False)
    go = np.ones(world.num_worlds, np.int64)
    for start in range(0, len(solo), world.num_worlds):
        batch = solo[start : start + world.num_worlds]
        n = len(batch)
        target = np.full(world.num_worlds, np.inf)
        target[:n] = site_s[start : start + n]
        world.reset(batch + [batch[0]] * (world.num_worlds - n))
        reached = np.full(world.num_worlds, -1, np.int64)
        reached[n:] = 0
        for t in range(1, sim.max_steps + 1):
            world.step(go, observe=False)
            reached[(reached < 0) & (world.state.s[:, 0] >= target)] = t
            if np.all(reached >= 0) or np.all(world.done):
                break
        arrivals[start : start + n] = reached[:n]
    return arrivals
