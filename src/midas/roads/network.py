"""The road network: lanes, the lane graph, named intersections, routing and conflict points."""

from __future__ import annotations

import hashlib
import heapq
import itertools
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from midas.errors import MapError
from midas.names import INTERSECTION_KINDS
from midas.roads.geometry import Lane, wrap_angle

IntersectionKind = Literal["t-intersection", "roundabout", "corner"]

#: Largest allowed distance (metres) between the end of a lane and the start of its successor.
JOIN_TOLERANCE_M = 1e-3
#: Largest allowed heading change (radians) across a join.
JOIN_TOLERANCE_RAD = 1e-3


@dataclass(frozen=True)
class Intersection:
    """A named group of lanes where traffic meets.

    Attributes:
        id: Name, e.g. ``"t4"``, ``"r2"``, ``"turn1"``.
        kind: ``"t-intersection"``, ``"roundabout"`` or ``"corner"``.
        lanes: Ids of the lanes inside the intersection.
    """

    id: str
    kind: IntersectionKind
    lanes: tuple[str, ...]


@dataclass(frozen=True)
class ConflictPoint:
    """A point where two lanes cross or merge, computed from their geometry.

    Attributes:
        kind: ``"cross"`` (the centrelines cross inside both lanes) or ``"merge"`` (both lanes end
            at the same point and continue into a common successor).
        lane_a, lane_b: The two lane ids (``lane_a`` < ``lane_b`` in map order).
        s_a, s_b: Arc length of the point along each lane, metres.
        point: (x, y) of the point, metres.
    """

    kind: Literal["cross", "merge"]
    lane_a: str
    s_a: float
    lane_b: str
    s_b: float
    point: tuple[float, float]


class RoadNetwork:
    """A validated map of one-way lanes.

    Args:
        name: Map name.
        lanes: The lanes, in map order (their index is the lane's integer id in the simulator).
        successors: For each lane id, the ids of the lanes it continues into.
        intersections: Named intersections.

    Raises:
        MapError: naming the lane, if ids repeat, a successor or intersection lane is unknown, a
            join is broken (end of a lane and start of its successor farther apart than
            ``JOIN_TOLERANCE_M`` or headings differing by more than ``JOIN_TOLERANCE_RAD``), or some
            lane cannot be reached from every other lane (agents route between any two lanes).
    """

    def __init__(
        self,
        name: str,
        lanes: Sequence[Lane],
        successors: Mapping[str, Sequence[str]],
        intersections: Sequence[Intersection] = (),
    ) -> None:
        self.name = name
        self.lanes: tuple[Lane, ...] = tuple(lanes)
        if not self.lanes:
            raise MapError(f"map {name!r} has no lanes")
        self.index: dict[str, int] = {}
        for i, lane in enumerate(self.lanes):
            if lane.id in self.index:
                raise MapError(f"lane {lane.id!r} is defined twice")
            if not (lane.length > 0 and math.isfinite(lane.length)):
                raise MapError(f"lane {lane.id!r}: length must be positive, got {lane.length}")
            self.index[lane.id] = i
        for lane_id in successors:
            if lane_id not in self.index:
                raise MapError(
                    f"successors are given for {lane_id!r}, which is not a lane of the map"
                )
        succ: list[tuple[int, ...]] = []
        for lane in self.lanes:
            ids = tuple(successors.get(lane.id, ()))
            for nxt in ids:
                if nxt not in self.index:
                    raise MapError(f"lane {lane.id!r}: successor {nxt!r} is not a lane of this map")
            if len(set(ids)) != len(ids):
                raise MapError(f"lane {lane.id!r}: a successor is listed twice")
            succ.append(tuple(self.index[n] for n in ids))
        self.successor_index: tuple[tuple[int, ...], ...] = tuple(succ)
        pred: list[list[int]] = [[] for _ in self.lanes]
        for i, nxts in enumerate(succ):
            for j in nxts:
                pred[j].append(i)
        self.predecessor_index: tuple[tuple[int, ...], ...] = tuple(tuple(p) for p in pred)
        self._check_joins()
        self._check_reachable()
        self.intersections: tuple[Intersection, ...] = tuple(intersections)
        self.intersection_of_lane: dict[str, str] = {}
        seen: set[str] = set()
        for inter in self.intersections:
            if inter.id in seen:
                raise MapError(f"intersection {inter.id!r} is defined twice")
            seen.add(inter.id)
            if inter.kind not in INTERSECTION_KINDS:
                raise MapError(
                    f"intersection {inter.id!r}: kind {inter.kind!r} is not one of "
                    f"{', '.join(INTERSECTION_KINDS)}"
                )
            for lane_id in inter.lanes:
                if lane_id not in self.index:
                    raise MapError(
                        f"intersection {inter.id!r}: lane {lane_id!r} is not a lane of this map"
                    )
                if lane_id in self.intersection_of_lane:
                    raise MapError(
                        f"lane {lane_id!r} belongs to two intersections "
                        f"({self.intersection_of_lane[lane_id]!r} and {inter.id!r})"
                    )
                self.intersection_of_lane[lane_id] = inter.id

    # ----------------------------------------------------------------- validation
    def _check_joins(self) -> None:
        for i, lane in enumerate(self.lanes):
            ex, ey = lane.end
            eh = lane.end_heading
            for j in self.successor_index[i]:
                nxt = self.lanes[j]
                gap = math.hypot(nxt.start[0] - ex, nxt.start[1] - ey)
                if gap > JOIN_TOLERANCE_M:
                    raise MapError(
                        f"lane {lane.id!r}: its end is {gap:.4f} m from the start of its successor "
                        f"{nxt.id!r} (at most {JOIN_TOLERANCE_M} m allowed)"
                    )
                turn = abs(float(wrap_angle(nxt.heading - eh)))
                if turn > JOIN_TOLERANCE_RAD:
                    raise MapError(
                        f"lane {lane.id!r}: heading jumps by {turn:.4f} rad into its successor "
                        f"{nxt.id!r} (at most {JOIN_TOLERANCE_RAD} rad allowed)"
                    )

    def _check_reachable(self) -> None:
        def reach(adjacency: tuple[tuple[int, ...], ...]) -> set[int]:
            seen = {0}
            stack = [0]
            while stack:
                for j in adjacency[stack.pop()]:
                    if j not in seen:
                        seen.add(j)
                        stack.append(j)
            return seen

        first = self.lanes[0].id
        forward = reach(self.successor_index)
        for i, lane in enumerate(self.lanes):
            if i not in forward:
                raise MapError(
                    f"lane {lane.id!r} is unreachable: no route leads to it from {first!r}"
                )
        backward = reach(self.predecessor_index)
        for i, lane in enumerate(self.lanes):
            if i not in backward:
                raise MapError(
                    f"lane {lane.id!r} is a dead end: no route leads from it to {first!r}"
                )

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
        points: list[ConflictPoint] = []
        n = len(self.lanes)
        ends = [ln.end for ln in self.lanes]
        for a in range(n):
            la = self.lanes[a]
            for b in range(a + 1, n):
                lb = self.lanes[b]
                if math.hypot(ends[a][0] - ends[b][0], ends[a][1] - ends[b][1]) < JOIN_TOLERANCE_M:
                    points.append(
                        ConflictPoint("merge", la.id, la.length, lb.id, lb.length, ends[a])
                    )
                    continue
                for p in _curve_intersections(la, lb):
                    sa, sb = la.project(p), lb.project(p)
                    eps = 1e-6
                    if eps < sa < la.length - eps and eps < sb < lb.length - eps:
                        points.append(
                            ConflictPoint("cross", la.id, sa, lb.id, sb, (float(p[0]), float(p[1])))
                        )
        return tuple(points)


def _curve_intersections(a: Lane, b: Lane) -> list[NDArray[np.float64]]:
    """Intersection points of the full curves (lines or circles) carrying lanes ``a`` and ``b``."""
    if a.is_straight and b.is_straight:
        return _line_line(a, b)
    if a.is_straight:
        return _line_circle(a, b)
    if b.is_straight:
        return _line_circle(b, a)
    return _circle_circle(a, b)


def _direction(lane: Lane) -> NDArray[np.float64]:
    return np.array([math.cos(lane.heading), math.sin(lane.heading)])


def _line_line(a: Lane, b: Lane) -> list[NDArray[np.float64]]:
    da, db = _direction(a), _direction(b)
    cross = da[0] * db[1] - da[1] * db[0]
    if abs(cross) < 1e-12:
        return []
    diff = np.asarray(b.start) - np.asarray(a.start)
    t = (diff[0] * db[1] - diff[1] * db[0]) / cross
    return [np.asarray(a.start) + t * da]


def _line_circle(line: Lane, arc: Lane) -> list[NDArray[np.float64]]:
    c = np.asarray(arc.center)
    p0 = np.asarray(line.start)
    d = _direction(line)
    f = p0 - c
    bq = float(np.dot(f, d))
    cq = float(np.dot(f, f)) - arc.radius**2
    disc = bq * bq - cq
    if disc < 0:
        return []
    root = math.sqrt(disc)
    return [p0 + t * d for t in (-bq - root, -bq + root)]


def _circle_circle(a: Lane, b: Lane) -> list[NDArray[np.float64]]:
    ca, cb = np.asarray(a.center), np.asarray(b.center)
    ra, rb = a.radius, b.radius
    d = float(math.hypot(*(cb - ca)))
    if d < 1e-12 or d > ra + rb or d < abs(ra - rb):
        return []
    along = (ra * ra - rb * rb + d * d) / (2 * d)
    h = math.sqrt(max(ra * ra - along * along, 0.0))
    u = (cb - ca) / d
    mid = ca + along * u
    perp = np.array([-u[1], u[0]])
    return [mid + h * perp, mid - h * perp]
