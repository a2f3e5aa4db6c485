"""Map files: a documented JSON format for road networks, validated on load.

Format (``"format": "midas-map"``, ``"version": 1``)::

    {
      "format": "midas-map",
      "version": 1,
      "name": "neighborhood",
      "lanes": [
        {"id": "E1", "shape": "straight", "start": [23.0, 52.33], "end": [36.0, 52.33],
         "successors": ["E9"]},
        {"id": "E9", "shape": "arc", "start": [36.0, 52.33], "end": [41.499, 48.730],
         "center": [36.0, 46.33], "turn": "right", "successors": ["E17"]}
      ],
      "intersections": [
        {"id": "r1", "kind": "roundabout", "lanes": ["E8", "E9", "E16"]}
      ],
      "content_hash": "<optional sha256 of the canonical content>"
    }

Coordinates are metres in a right-handed frame (x east, y north). Lanes are one-way; traffic
drives from ``start`` to ``end``. An arc turns ``left`` (counter-clockwise) or ``right`` around
``center``; ``start`` and ``end`` must lie on one circle around it; a straight has neither
``center`` nor ``turn``. ``successors`` (default: none) lists the lanes a lane continues into;
predecessors are derived from them. Each lane's end must meet each successor's start within 1 mm
with the same heading (within 1 mrad), and every lane must be reachable from every other (so every
lane has a successor and a predecessor). Intersection kinds are ``t-intersection``, ``roundabout``
and ``corner``; an intersection names at least one lane, and a lane lies in at most one
intersection. Fields other than those shown are refused (a misspelt ``sucessors`` would otherwise
silently make a dead end). ``name`` is optional (default ``"unnamed"``) and so is
``intersections``. When ``content_hash`` is present, it must match.

:func:`check_map_file` and :func:`check_map_dict` list every problem of a map at once;
:func:`load_map` and :func:`map_from_dict` raise one :class:`~midas.errors.MapError` listing them.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from midas.errors import MapError, MidasError
from midas.io import read_input, write_atomic
from midas.names import INTERSECTION_KINDS
from midas.roads.checks import describe_problems, id_problem, network_problems
from midas.roads.geometry import Lane
from midas.roads.intersections import Intersection
from midas.roads.network import RoadNetwork
from midas.validate import is_finite_number, short_repr

MAP_FORMAT = "midas-map"
MAP_VERSION = 1


def map_to_dict(network: RoadNetwork) -> dict[str, Any]:
    """The map-file form of ``network``, with its content hash: that of :func:`settled`
    ``(network)``, the network the form loads back as."""
    settled_network = settled(network)
    return {
        "format": MAP_FORMAT,
        "version": MAP_VERSION,
        "name": settled_network.name,
        "lanes": settled_network.lane_records(),
        "intersections": settled_network.intersection_records(),
        "content_hash": settled_network.content_hash(),
    }


#: Rebuilds :func:`settled` tries before it gives up.
_SETTLE_ROUNDS = 8


def settled(network: RoadNetwork) -> RoadNetwork:
    """``network`` as its map file loads back: bit for bit, so with the same content hash.

    A file holds a lane's points (start, end, centre), from which loading rebuilds its heading,
    curvature and length; those can differ from the original's by a rounding error, and so the
    points written next time. The network is rebuilt from its records until they no longer change
    (at most a few times; a network built from a map file, such as the built-in neighborhood,
    is returned as it is).

    Raises:
        MapError: if the records have not settled after a few rebuilds.
    """
    current = network
    for _ in range(_SETTLE_ROUNDS):
        records = current.lane_records()
        rebuilt = map_from_dict(
            {
                "format": MAP_FORMAT,
                "version": MAP_VERSION,
                "name": current.name,
                "lanes": records,
                "intersections": current.intersection_records(),
            },
            source=f"map {current.name!r}",
        )
        if rebuilt.lane_records() == records:
            return current
        current = rebuilt
    raise MapError(
        f"map {network.name!r}: its lane records still change after {_SETTLE_ROUNDS} rebuilds"
    )


#: Fields of the top level, of a lane record and of an intersection record.
MAP_FIELDS: tuple[str, ...] = (
    "format",
    "version",
    "name",
    "lanes",
    "intersections",
    "content_hash",
)
LANE_FIELDS: tuple[str, ...] = ("id", "shape", "start", "end", "center", "turn", "successors")
INTERSECTION_FIELDS: tuple[str, ...] = ("id", "kind", "lanes")
#: Lane fields that only arcs have.
_ARC_FIELDS: tuple[str, ...] = ("center", "turn")


@dataclass(frozen=True)
class MapCheck:
    """What checking a map found.

    Attributes:
        source: The file (or ``"<map>"`` for a dictionary) the map came from.
        problems: Every problem found, each naming the lane, intersection or field; empty when the
            map is valid.
        network: The map, when it is valid (None otherwise).
    """

    source: str
    problems: tuple[str, ...]
    network: RoadNetwork | None

    @property
    def ok(self) -> bool:
        """Whether the map is valid."""
        return not self.problems

    def raise_for_problems(self) -> RoadNetwork:
        """The map, or a :class:`MapError` naming the source and listing every problem."""
        if self.network is None:
            raise MapError(f"{self.source}: {describe_problems(self.problems)}")
        return self.network


def _unknown_fields(rec: dict[str, Any], allowed: tuple[str, ...], where: str) -> list[str]:
    return [
        f"{where}: unknown field {short_repr(key)} (allowed: {', '.join(allowed)})"
        for key in rec
        if key not in allowed
    ]


def _point(value: Any, where: str, problems: list[str]) -> tuple[float, float] | None:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(is_finite_number(v) for v in value)
    ):
        problems.append(
            f"{where}: expected a point [x, y] of two finite numbers, got {short_repr(value)}"
        )
        return None
    return (float(value[0]), float(value[1]))


def _lane_from_record(
    rec: dict[str, Any], lane_id: str, problems: list[str]
) -> tuple[Lane | None, list[str] | None]:
    """The lane of a record and its successors (None where they cannot be read), its problems
    appended to ``problems``."""
    where = f"lane {lane_id!r}"
    problems.extend(_unknown_fields(rec, LANE_FIELDS, where))
    shape = rec.get("shape")
    points: dict[str, tuple[float, float] | None] = {}
    for field in ("start", "end"):
        if field not in rec:
            problems.append(f"{where}: missing field {field!r}")
            points[field] = None
        else:
            points[field] = _point(rec[field], f"{where}, field {field!r}", problems)
    turn = rec.get("turn")
    if shape == "arc":
        if "center" not in rec:
            problems.append(f"{where}: missing field 'center' (required for arcs)")
            points["center"] = None
        else:
            points["center"] = _point(rec["center"], f"{where}, field 'center'", problems)
        if "turn" not in rec:
            problems.append(f"{where}: missing field 'turn' (required for arcs: 'left' or 'right')")
        elif turn not in ("left", "right"):
            problems.append(
                f"{where}: field 'turn' must be 'left' or 'right', got {short_repr(turn)}"
            )
    elif shape == "straight":
        problems.extend(
            f"{where}: field {field!r} is for arcs only (this lane's shape is 'straight')"
            for field in _ARC_FIELDS
            if field in rec
        )
    else:
        problems.append(
            f"{where}: field 'shape' must be 'straight' or 'arc', got {short_repr(shape)}"
        )
    succ = rec.get("successors", [])
    successors: list[str] | None = list(succ) if isinstance(succ, list) else None
    if successors is None or not all(isinstance(s, str) for s in successors):
        problems.append(f"{where}: field 'successors' must be a list of lane ids")
        successors = None
    start, end, center = points["start"], points["end"], points.get("center")
    lane = None
    if start is not None and end is not None and shape in ("straight", "arc"):
        try:
            if shape == "straight":
                lane = Lane.straight(lane_id, start, end)
            elif center is not None and turn in ("left", "right"):
                lane = Lane.arc(lane_id, start, end, center, turn)
        except MapError as exc:
            problems.append(str(exc))
    return lane, successors


def _intersection_from_record(rec: Any, position: int, problems: list[str]) -> Intersection | None:
    if not isinstance(rec, dict) or not isinstance(rec.get("id"), str) or not rec["id"]:
        problems.append(
            f"intersections[{position}]: expected an object with a non-empty string 'id'"
        )
        return None
    where = f"intersection {rec['id']!r}"
    problems.extend(_unknown_fields(rec, INTERSECTION_FIELDS, where))
    kind = rec.get("kind")
    ok = True
    if kind not in INTERSECTION_KINDS:
        problems.append(
            f"{where}: field 'kind' must be one of {', '.join(INTERSECTION_KINDS)}, got "
            f"{short_repr(kind)}"
        )
        ok = False
    members = rec.get("lanes")
    if not isinstance(members, list) or not members or not all(isinstance(m, str) for m in members):
        problems.append(f"{where}: field 'lanes' must be a non-empty list of lane ids")
        ok = False
    return Intersection(rec["id"], kind, tuple(members)) if ok else None  # type: ignore[arg-type]


#: The most lanes a map may have (the built-in maps have about a hundred).
MAX_LANES = 2000


def check_map_dict(data: Any, source: str = "<map>") -> MapCheck:
    """Check a map in its map-file form and list every problem (see the module docstring).

    A wrong ``format`` or ``version`` stops the check there: the rest would be read by the wrong
    rules. Problems that follow from one already listed are left out: the joins of a lane whose
    geometry is broken, and the graph's reachability when some successors cannot be read or name
    unknown lanes. The content hash is compared only when nothing else is wrong.
    """
    if not isinstance(data, dict):
        return MapCheck(source, ("the top level must be a JSON object",), None)
    problems: list[str] = []
    if data.get("format") != MAP_FORMAT:
        problems.append(
            f"field 'format' must be {MAP_FORMAT!r}, got {short_repr(data.get('format'))}"
        )
    version = data.get("version")
    if type(version) is not int or version != MAP_VERSION:
        problems.append(
            f"unsupported map version {short_repr(version)} (this release reads {MAP_VERSION})"
        )
    if problems:
        return MapCheck(source, tuple(problems), None)
    problems.extend(_unknown_fields(data, MAP_FIELDS, "the map"))
    name = data.get("name", "unnamed")
    if not isinstance(name, str) or not name:
        problems.append("field 'name' must be a non-empty string")
    elif (problem := id_problem(name, "map name")) is not None:
        problems.append(problem)
    elif "/" in name or "\\" in name or name in (".", ".."):
        problems.append(
            f"map name {name!r}: no path separators ('/', '\\') and not '.' or '..' (a name "
            "is shown in titles and file names)"
        )
    hash_field = data.get("content_hash")
    if hash_field is not None and not isinstance(hash_field, str):
        problems.append("field 'content_hash' must be a string (or left out)")
    lanes: list[Lane] = []
    successors: dict[str, list[str]] = {}
    unbuilt: list[str] = []
    graph_readable = True
    first_position: dict[str, int] = {}
    raw_lanes = data.get("lanes")
    if not isinstance(raw_lanes, list) or not raw_lanes:
        problems.append("field 'lanes' must be a non-empty list")
        raw_lanes = []
    if len(raw_lanes) > MAX_LANES:
        # The conflict points are found among all pairs of lanes: far more lanes than any town
        # map has would keep every command reading the map busy for hours.
        return MapCheck(
            source,
            (f"field 'lanes' holds {len(raw_lanes):,} lanes; a map has at most {MAX_LANES:,}",),
            None,
        )
    for position, rec in enumerate(raw_lanes):
        if not isinstance(rec, dict):
            problems.append(f"lanes[{position}]: expected an object, got {type(rec).__name__}")
            graph_readable = False
            continue
        lane_id = rec.get("id")
        if not isinstance(lane_id, str) or not lane_id:
            problems.append(f"lanes[{position}]: field 'id' must be a non-empty string")
            graph_readable = False
            continue
        if lane_id in first_position:
            problems.append(
                f"lane {lane_id!r} is defined twice (lanes[{first_position[lane_id]}] and "
                f"lanes[{position}])"
            )
            continue
        first_position[lane_id] = position
        lane, succ = _lane_from_record(rec, lane_id, problems)
        if lane is None:
            unbuilt.append(lane_id)
        else:
            lanes.append(lane)
        if succ is None:
            graph_readable = False
        else:
            successors[lane_id] = succ
    intersections: list[Intersection] = []
    raw_inter = data.get("intersections", [])
    if not isinstance(raw_inter, list):
        problems.append("field 'intersections' must be a list")
        raw_inter = []
    for position, rec in enumerate(raw_inter):
        inter = _intersection_from_record(rec, position, problems)
        if inter is not None:
            intersections.append(inter)
    if lanes or unbuilt:
        problems.extend(
            network_problems(
                lanes, successors, intersections, unbuilt=unbuilt, check_graph=graph_readable
            )
        )
    if problems:
        return MapCheck(source, tuple(problems), None)
    network = RoadNetwork(name, lanes, successors, intersections)
    if hash_field is not None and hash_field != network.content_hash():
        return MapCheck(
            source,
            ("field 'content_hash' does not match the content (the file was edited or corrupted)",),
            None,
        )
    return MapCheck(source, (), network)


def check_map_file(path: str | os.PathLike[str]) -> MapCheck:
    """Read and check a map file, listing every problem (see :func:`check_map_dict`)."""
    p = Path(path)
    try:
        text = read_input(p, "map").decode("utf-8")
    except MidasError as exc:
        return MapCheck(str(p), (str(exc).removeprefix(f"{p}: "),), None)
    except UnicodeDecodeError:
        return MapCheck(str(p), ("not a text file (the map format is UTF-8 JSON)",), None)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        return MapCheck(
            str(p), (f"not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})",), None
        )
    except ValueError as exc:  # an integer of more digits than Python converts
        return MapCheck(str(p), (f"not valid JSON ({exc})",), None)
    except RecursionError:
        return MapCheck(str(p), ("not a map: JSON nested too deeply",), None)
    return check_map_dict(data, source=str(p))


def map_from_dict(data: Any, source: str = "<map>") -> RoadNetwork:
    """Build and validate a :class:`RoadNetwork` from its map-file form.

    Raises:
        MapError: naming ``source`` and listing every problem (:func:`check_map_dict`).
    """
    return check_map_dict(data, source).raise_for_problems()


def load_map(path: str | os.PathLike[str]) -> RoadNetwork:
    """Load and validate a map file.

    Raises:
        MapError: naming the file and listing every problem (:func:`check_map_file`).
    """
    return check_map_file(path).raise_for_problems()


def save_map(network: RoadNetwork, path: str | os.PathLike[str]) -> None:
    """Write ``network`` as a map file, atomically (a temporary file renamed into place)."""
    try:
        write_atomic(path, json.dumps(map_to_dict(network), indent=1).encode("utf-8"))
    except MidasError as exc:
        raise MapError(str(exc)) from None
