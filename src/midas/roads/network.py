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


#: At most this many lane ids are named in one problem message (the rest are counted).
_IDS_SHOWN = 8


def describe_problems(problems: Sequence[str]) -> str:
    """One message for a list of map problems: the problem itself when there is one, else a count
    and one problem per line."""
    if len(problems) == 1:
        return problems[0]
    return f"{len(problems)} problems:\n" + "\n".join(f"  - {p}" for p in problems)


def _lane_list(ids: Sequence[str]) -> str:
    """``lane 'a'`` or ``lanes 'a', 'b' (and 3 more)``."""
    shown = ", ".join(repr(i) for i in ids[:_IDS_SHOWN])
    more = f" (and {len(ids) - _IDS_SHOWN} more)" if len(ids) > _IDS_SHOWN else ""
    return f"lane {shown}" if len(ids) == 1 else f"lanes {shown}{more}"


#: The shortest lane a map may hold, metres: a car (2 m long by default) must fit on a lane; a
#: map drawn at the wrong scale (in kilometres, or 1000× too small) is refused by it.
MIN_LANE_LENGTH_M = 1.0
#: The longest id or name of a map's lanes, intersections and the map itself.
MAX_ID_LENGTH = 64


def id_problem(value: str, what: str) -> str | None:
    """The problem of an id or name (of a lane, an intersection, the map), or None: it is at
    most :data:`MAX_ID_LENGTH` printable characters (no newline, NUL or other control
    character), so that every message, figure and file name that shows it shows what it is."""
    if not value.isprintable() or len(value) > MAX_ID_LENGTH:
        return (
            f"{what} {value[:MAX_ID_LENGTH]!r}: an id or name is 1–{MAX_ID_LENGTH} printable "
            "characters (no newline, NUL or other control character)"
        )
    return None


def network_problems(
    lanes: Sequence[Lane],
    successors: Mapping[str, Sequence[str]],
    intersections: Sequence[Intersection] = (),
    *,
    unbuilt: Sequence[str] = (),
    check_graph: bool = True,
) -> list[str]:
    """Every problem of a road network, each a message naming the lane or intersection.

    Checked: lane ids are unique and printable (:func:`id_problem`), lengths at least
    :data:`MIN_LANE_LENGTH_M`, no lane a duplicate of another's geometry; successors name known lanes, once each;
    every join is continuous (the end of a lane and the start of its successor at most
    ``JOIN_TOLERANCE_M`` apart, headings within ``JOIN_TOLERANCE_RAD``); every lane has a successor
    and a predecessor, and every lane can be reached from every other (agents route between any
    two lanes); intersection ids are unique, their kinds known, their lanes known, non-empty, and
    no lane is in two intersections.

    Args:
        lanes: The lanes, in map order.
        successors: For each lane id, the ids of the lanes it continues into.
        intersections: Named intersections.
        unbuilt: Ids of lanes that the map defines but whose geometry could not be built (their
            problems are reported by the caller): references to them are not problems, and joins
            with them are not checked.
        check_graph: Check reachability. A caller sets it False when some lane's successors could
            not be read, so that the graph is not what the map meant and its gaps would only
            repeat that problem.

    Returns:
        The problems, in map order (empty for a valid network).
    """
    problems: list[str] = []
    if not lanes and not unbuilt:
        return ["the map has no lanes"]
    unbuilt_ids = set(unbuilt)
    by_id: dict[str, Lane] = {}
    for lane in lanes:
        if lane.id in by_id or lane.id in unbuilt_ids:
            problems.append(f"lane {lane.id!r} is defined twice")
        else:
            by_id[lane.id] = lane
    for lane_id in [*by_id, *unbuilt_ids]:
        problem = id_problem(lane_id, "lane")
        if problem is not None:
            problems.append(problem)
    for inter in intersections:
        problem = id_problem(inter.id, "intersection")
        if problem is not None:
            problems.append(problem)
    built = list(by_id.values())
    good_length: set[str] = set()
    same_geometry: dict[tuple[float, ...], str] = {}
    for lane in built:
        if lane.length >= MIN_LANE_LENGTH_M and math.isfinite(lane.length):
            good_length.add(lane.id)
        elif lane.length > 0 and math.isfinite(lane.length):
            problems.append(
                f"lane {lane.id!r}: {lane.length:.3g} m long; a lane is at least "
                f"{MIN_LANE_LENGTH_M:g} m (is the map drawn in metres?)"
            )
        else:
            problems.append(f"lane {lane.id!r}: length must be positive, got {lane.length}")
        # A lane drawn twice (another id, the same start, heading, curvature and length): two
        # vehicles could drive through each other on it.
        key = (
            round(lane.start[0], 3),
            round(lane.start[1], 3),
            round(math.remainder(lane.heading, math.tau), 6),
            round(lane.curvature, 9),
            round(lane.length, 3),
        )
        if key in same_geometry:
            problems.append(
                f"lane {lane.id!r} duplicates lane {same_geometry[key]!r} (the same start, "
                "heading, curvature and length)"
            )
        else:
            same_geometry[key] = lane.id
    known = [lane.id for lane in built] + [i for i in dict.fromkeys(unbuilt) if i not in by_id]
    known_set = set(known)
    for lane_id in successors:
        if lane_id not in known_set:
            problems.append(f"successors are given for {lane_id!r}, which is not a lane of the map")
    graph_ok = check_graph
    for lane_id in known:
        ids = list(successors.get(lane_id, ()))
        for nxt in ids:
            if nxt not in known_set:
                problems.append(f"lane {lane_id!r}: successor {nxt!r} is not a lane of this map")
                graph_ok = False
        if len(set(ids)) != len(ids):
            problems.append(f"lane {lane_id!r}: a successor is listed twice")
        if lane_id not in good_length:
            continue  # unbuilt, or its length is already a problem
        for nxt in dict.fromkeys(ids):
            if nxt in good_length:
                problems.extend(_join_problems(by_id[lane_id], by_id[nxt]))
    if graph_ok:
        problems.extend(_graph_problems(known, successors))
    problems.extend(_intersection_problems(intersections, known_set))
    return problems


def _join_problems(lane: Lane, nxt: Lane) -> list[str]:
    ex, ey = lane.end
    gap = math.hypot(nxt.start[0] - ex, nxt.start[1] - ey)
    if not gap <= JOIN_TOLERANCE_M:
        return [
            f"lane {lane.id!r}: its end is {gap:.4f} m from the start of its successor "
            f"{nxt.id!r} (at most {JOIN_TOLERANCE_M} m allowed)"
        ]
    turn = abs(float(wrap_angle(nxt.heading - lane.end_heading)))
    if not turn <= JOIN_TOLERANCE_RAD:
        return [
            f"lane {lane.id!r}: heading jumps by {turn:.4f} rad into its successor "
            f"{nxt.id!r} (at most {JOIN_TOLERANCE_RAD} rad allowed)"
        ]
    return []


def _graph_problems(ids: Sequence[str], successors: Mapping[str, Sequence[str]]) -> list[str]:
    """Lanes without successors or predecessors; else the lanes outside the map's main strongly
    connected component (the largest; the earliest in map order on a tie), one problem per other
    component."""
    position = {lane_id: i for i, lane_id in enumerate(ids)}
    succ = [sorted({position[n] for n in successors.get(i, ())}) for i in ids]
    pred: list[list[int]] = [[] for _ in ids]
    for i, nexts in enumerate(succ):
        for j in nexts:
            pred[j].append(i)
    problems = [
        f"lane {ids[i]!r} is a dead end: it has no successor" for i, s in enumerate(succ) if not s
    ]
    problems += [
        f"lane {ids[i]!r} is unreachable: no lane leads into it"
        for i, p in enumerate(pred)
        if not p
    ]
    if problems:
        return problems
    component = _strong_components(succ, pred)
    sizes: dict[int, int] = {}
    for c in component:
        sizes[c] = sizes.get(c, 0) + 1
    if len(sizes) == 1:
        return []
    main = max(sizes, key=lambda c: (sizes[c], -component.index(c)))
    downstream = _reach([i for i, c in enumerate(component) if c == main], succ)
    upstream = _reach([i for i, c in enumerate(component) if c == main], pred)
    first = ids[component.index(main)]
    rest = f"lane {first!r} and the rest of the map"
    for c in sorted(set(component) - {main}, key=component.index):
        members = [ids[i] for i, ci in enumerate(component) if ci == c]
        one = len(members) == 1
        these, them = _lane_list(members), "it" if one else "them"
        if component.index(c) in downstream:
            problems.append(
                f"{these} {'is' if one else 'form'} a dead end: no route leads from {them} back "
                f"to {rest}"
            )
        elif component.index(c) in upstream:
            problems.append(
                f"{these} {'is' if one else 'are'} unreachable: no route leads to {them} from {rest}"
            )
        else:
            problems.append(
                f"{these} {'is' if one else 'are'} cut off: no route leads between {them} and {rest}"
            )
    return problems


def _reach(start: Sequence[int], adjacency: Sequence[Sequence[int]]) -> set[int]:
    seen = set(start)
    stack = list(start)
    while stack:
        for j in adjacency[stack.pop()]:
            if j not in seen:
                seen.add(j)
                stack.append(j)
    return seen


def _strong_components(succ: Sequence[Sequence[int]], pred: Sequence[Sequence[int]]) -> list[int]:
    """Component number of every node of a directed graph (Kosaraju's algorithm, iterative)."""
    n = len(succ)
    order: list[int] = []
    visited = [False] * n
    for root in range(n):
        if visited[root]:
            continue
        visited[root] = True
        stack = [(root, 0)]
        while stack:
            node, k = stack.pop()
            if k < len(succ[node]):
                stack.append((node, k + 1))
                nxt = succ[node][k]
                if not visited[nxt]:
                    visited[nxt] = True
                    stack.append((nxt, 0))
            else:
                order.append(node)
    component = [-1] * n
    count = 0
    for root in reversed(order):
        if component[root] >= 0:
            continue
        component[root] = count
        stack2 = [root]
        while stack2:
            for j in pred[stack2.pop()]:
                if component[j] < 0:
                    component[j] = count
                    stack2.append(j)
        count += 1
    return component


def _intersection_problems(intersections: Sequence[Intersection], known: set[str]) -> list[str]:
    problems: list[str] = []
    seen: set[str] = set()
    owner: dict[str, str] = {}
    for inter in intersections:
        if inter.id in seen:
            problems.append(f"intersection {inter.id!r} is defined twice")
            continue
        seen.add(inter.id)
        if inter.kind not in INTERSECTION_KINDS:
            problems.append(
                f"intersection {inter.id!r}: kind {inter.kind!r} is not one of "
                f"{', '.join(INTERSECTION_KINDS)}"
            )
        if not inter.lanes:
            problems.append(f"intersection {inter.id!r} has no lanes")
        for lane_id in inter.lanes:
            if lane_id not in known:
                problems.append(
                    f"intersection {inter.id!r}: lane {lane_id!r} is not a lane of this map"
                )
            elif lane_id in owner:
                problems.append(
                    f"lane {lane_id!r} belongs to two intersections "
                    f"({owner[lane_id]!r} and {inter.id!r})"
                )
            else:
                owner[lane_id] = inter.id
    return problems


class RoadNetwork:
    """A validated map of one-way lanes.

    Args:
        name: Map name.
        lanes: The lanes, in map order (their index is the lane's integer id in the simulator).
        successors: For each lane id, the ids of the lanes it continues into.
        intersections: Named intersections.

    Raises:
        MapError: listing every problem that :func:`network_problems` finds: repeated ids, an
            unknown successor or intersection lane, a broken join (end of a lane and start of its
            successor farther apart than ``JOIN_TOLERANCE_M`` or headings differing by more than
            ``JOIN_TOLERANCE_RAD``), or a lane that cannot be reached from every other lane
            (agents route between any two lanes).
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
