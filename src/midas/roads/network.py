"""The road network: a validated record of lanes, the lane graph and named intersections, with
its queries (lanes, successors, routes and their poses, shortest routes, the map-file records, the
content hash). Its checks live in :mod:`midas.roads.checks`, its conflict points are computed by
:mod:`midas.roads.conflicts`."""

from __future__ import annotations

import hashlib
import heapq
import itertools
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from midas.errors import MapError
from midas.names import INTERSECTION_KINDS
from midas.roads.checks import describe_problems, network_problems
from midas.roads.conflicts import ConflictPoint, find_conflict_points
from midas.roads.geometry import Lane
from midas.roads.intersections import Intersection


class RoadNetwork:
    """A validated map of one-way lanes.

    Args:
        name: Map name.
        lanes: The lanes, in map order (their index is the lane's integer id in the simulator).
        successors: For each lane id, the ids of the lanes it continues into.
        intersections: Named intersections.

    Raises:
        MapError: listing every problem that :func:`~midas.roads.checks.network_problems`
            finds: repeated ids, an unknown successor or intersection lane, a broken join (end of
            a lane and start of its successor farther apart than ``JOIN_TOLERANCE_M`` or headings
            differing by more than ``JOIN_TOLERANCE_RAD``), or a lane that cannot be reached from
            every other lane (agents route between any two lanes).
    """

    def __init__(
        self,
        name: str,
        lanes: Sequence[Lane],
        successors: Mapping[str, Sequence[str]],
        intersections: Sequence[Intersection] = (),
    ) -> None:
        problems = network_problems(lanes, successors, intersections)
        if problems:
            raise MapError(f"map {name!r}: {describe_problems(problems)}")
        self.name = name
        self.lanes: tuple[Lane, ...] = tuple(lanes)
        self.index: dict[str, int] = {lane.id: i for i, lane in enumerate(self.lanes)}
        self.successor_index: tuple[tuple[int, ...], ...] = tuple(
            tuple(self.index[n] for n in successors.get(lane.id, ())) for lane in self.lanes
        )
        pred: list[list[int]] = [[] for _ in self.lanes]
        for i, nxts in enumerate(self.successor_index):
            for j in nxts:
                pred[j].append(i)
        self.predecessor_index: tuple[tuple[int, ...], ...] = tuple(tuple(p) for p in pred)
        self.intersections: tuple[Intersection, ...] = tuple(intersections)
        self.intersection_of_lane: dict[str, str] = {
            lane_id: inter.id for inter in self.intersections for lane_id in inter.lanes
        }

    # ----------------------------------------------------------------- queries
    def lane(self, lane_id: str) -> Lane:
        """The lane with id ``lane_id`` (MapError if there is none)."""
        try:
            return self.lanes[self.index[lane_id]]
        except KeyError:
            raise MapError(f"map {self.name!r} has no lane {lane_id!r}") from None

    def successors(self, lane_id: str) -> tuple[str, ...]:
        """Ids of the lanes that ``lane_id`` continues into."""
        return tuple(self.lanes[j].id for j in self.successor_index[self.index[lane_id]])

    def predecessors(self, lane_id: str) -> tuple[str, ...]:
        """Ids of the lanes that continue into ``lane_id``."""
        return tuple(self.lanes[j].id for j in self.predecessor_index[self.index[lane_id]])

    def intersection(self, intersection_id: str) -> Intersection:
        """The intersection named ``intersection_id``."""
        for inter in self.intersections:
            if inter.id == intersection_id:
                return inter
        raise MapError(f"map {self.name!r} has no intersection {intersection_id!r}")

    @cached_property
    def lane_params(self) -> NDArray[np.float64]:
        """Packed lane table for the compiled kernels, (L, 5) float64: x₀, y₀, h₀, κ, length."""
        table = np.array(
            [(ln.start[0], ln.start[1], ln.heading, ln.curvature, ln.length) for ln in self.lanes],
            dtype=np.float64,
        )
        table.setflags(write=False)
        return table

    @cached_property
    def lane_intersection_kind(self) -> NDArray[np.int8]:
        """Per lane: index into :data:`INTERSECTION_KINDS`, or −1 outside intersections, (L,) int8."""
        kinds = np.full(len(self.lanes), -1, dtype=np.int8)
        for inter in self.intersections:
            for lane_id in inter.lanes:
                kinds[self.index[lane_id]] = INTERSECTION_KINDS.index(inter.kind)
        return kinds

    def route_length(self, route: Iterable[str]) -> float:
        """Total length of a route (metres)."""
        return float(sum(self.lane(lane_id).length for lane_id in route))

    def check_route(self, route: Sequence[str]) -> None:
        """Raise MapError unless ``route`` is a non-empty chain of known, joined lanes."""
        if not route:
            raise MapError("a route needs at least one lane")
        for lane_id in route:
            self.lane(lane_id)
        for a, b in itertools.pairwise(route):
            if self.index[b] not in self.successor_index[self.index[a]]:
                raise MapError(f"route breaks: lane {b!r} does not follow lane {a!r}")

    def route_poses(
        self, route: Sequence[str], s: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Poses along a route at route arc lengths ``s`` (clamped to [0, route length]).

        Returns x, y (metres) and heading (radians), each of the shape of ``s``.
        """
        lanes = [self.lane(lane_id) for lane_id in route]
        starts = np.concatenate([[0.0], np.cumsum([ln.length for ln in lanes])])
        s_arr = np.clip(np.asarray(s, dtype=np.float64), 0.0, starts[-1])
        which = np.clip(np.searchsorted(starts, s_arr, side="right") - 1, 0, len(lanes) - 1)
        x = np.empty_like(s_arr)
        y = np.empty_like(s_arr)
        h = np.empty_like(s_arr)
        for k in np.unique(which):
            sel = which == k
            x[sel], y[sel], h[sel] = lanes[k].pose_at(s_arr[sel] - starts[k])
        return x, y, h

    def shortest_route(self, from_lane: str, to_lane: str) -> tuple[str, ...]:
        """Shortest route (by length driven) from the start of ``from_lane`` to the end of ``to_lane``.

        Both ends are included. Ties are broken by lane order, so the result is deterministic.
        """
        self.lane(from_lane), self.lane(to_lane)  # MapError for unknown ids
        src, dst = self.index[from_lane], self.index[to_lane]
        dist = {src: self.lanes[src].length}
        parent: dict[int, int] = {}
        heap = [(dist[src], src)]
        while heap:
            d, i = heapq.heappop(heap)
            if i == dst:
                break
            if d > dist[i]:
                continue
            for j in self.successor_index[i]:
                nd = d + self.lanes[j].length
                if nd < dist.get(j, math.inf) - 1e-12:
                    dist[j] = nd
                    parent[j] = i
                    heapq.heappush(heap, (nd, j))
        path = [dst]
        while path[-1] != src:
            path.append(parent[path[-1]])
        return tuple(self.lanes[i].id for i in reversed(path))

    def lane_records(self) -> list[dict[str, Any]]:
        """The lanes as map-file records (:mod:`midas.roads.mapfile`), in map order."""
        records: list[dict[str, Any]] = []
        for lane in self.lanes:
            rec: dict[str, Any] = {"id": lane.id}
            rec["shape"] = "straight" if lane.is_straight else "arc"
            rec["start"] = [lane.start[0], lane.start[1]]
            rec["end"] = list(lane.end)
            if not lane.is_straight:
                center = lane.center
                assert center is not None
                rec["center"] = [center[0], center[1]]
                rec["turn"] = lane.turn
            rec["successors"] = list(self.successors(lane.id))
            records.append(rec)
        return records

    def intersection_records(self) -> list[dict[str, Any]]:
        """The intersections as map-file records, in map order."""
        return [
            {"id": it.id, "kind": it.kind, "lanes": list(it.lanes)} for it in self.intersections
        ]

    def content_hash(self) -> str:
        """SHA-256 of the map's canonical JSON form (its name, lane and intersection records)."""
        payload = json.dumps(
            {
                "name": self.name,
                "lanes": self.lane_records(),
                "intersections": self.intersection_records(),
            },
            sort_keys=True,
            separators=(",", ":"),
        )
        return hashlib.sha256(payload.encode()).hexdigest()

    # ----------------------------------------------------------------- conflicts
    @cached_property
    def conflict_points(self) -> tuple[ConflictPoint, ...]:
        """All points where two lanes cross or merge, in map order of their lanes."""
        return find_conflict_points(self.lanes)
