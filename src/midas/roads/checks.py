"""Checks of a road network: every problem of its lanes, joins, lane graph and intersections,
each a message naming the lane or intersection."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from midas.names import INTERSECTION_KINDS
from midas.roads.geometry import Lane, wrap_angle
from midas.roads.intersections import Intersection

#: Largest allowed distance (metres) between the end of a lane and the start of its successor.
JOIN_TOLERANCE_M = 1e-3
#: Largest allowed heading change (radians) across a join.
JOIN_TOLERANCE_RAD = 1e-3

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
#: The farthest a map's points may lie from its origin, metres (1,000 km: any neighbourhood fits;
#: a coordinate of 1e308 m, or one in millimetres of a continent, is refused).
MAX_COORDINATE_M = 1e6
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

    Checked: lane ids are unique and printable (:func:`id_problem`), points within
    :data:`MAX_COORDINATE_M` of the origin, lengths at least :data:`MIN_LANE_LENGTH_M`, no lane a duplicate of another's geometry; successors name known lanes, once each;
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
        if not (lane.length > 0 and math.isfinite(lane.length)):
            problems.append(f"lane {lane.id!r}: length must be positive, got {lane.length}")
            continue
        far = [
            f"{name} ({x:.6g}, {y:.6g})"
            for name, (x, y) in (("start", lane.start), ("end", lane.end))
            if not (abs(x) <= MAX_COORDINATE_M and abs(y) <= MAX_COORDINATE_M)
        ]
        if far:
            problems.append(
                f"lane {lane.id!r}: {' and '.join(far)} beyond ±{MAX_COORDINATE_M:,.0f} m "
                "of the map's origin"
            )
            continue
        if lane.length >= MIN_LANE_LENGTH_M:
            good_length.add(lane.id)
        else:
            problems.append(
                f"lane {lane.id!r}: {lane.length:.3g} m long; a lane is at least "
                f"{MIN_LANE_LENGTH_M:g} m (is the map drawn in metres?)"
            )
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
