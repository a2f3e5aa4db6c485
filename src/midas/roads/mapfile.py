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
``center``; ``start`` and ``end`` must lie on one circle around it. Predecessors are derived from
the successors. Each lane's end must meet each successor's start within 1 mm with the same heading
(within 1 mrad), and every lane must be reachable from every other. Intersection kinds are
``t-intersection``, ``roundabout`` and ``corner``. When ``content_hash`` is present, it must match.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from midas.errors import MapError, MidasError
from midas.io import write_atomic
from midas.names import INTERSECTION_KINDS
from midas.roads.geometry import Lane
from midas.roads.network import Intersection, RoadNetwork
from midas.validate import is_finite_number

MAP_FORMAT = "midas-map"
MAP_VERSION = 1


def map_to_dict(network: RoadNetwork) -> dict[str, Any]:
    """The map-file form of ``network``, with its content hash."""
    return {
        "format": MAP_FORMAT,
        "version": MAP_VERSION,
        "name": network.name,
        "lanes": network.lane_records(),
        "intersections": network.intersection_records(),
        "content_hash": network.content_hash(),
    }


def _point(value: Any, where: str) -> tuple[float, float]:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(is_finite_number(v) for v in value)
    ):
        raise MapError(
            f"{where}: expected a point [x, y] of two finite numbers, got {repr(value)[:80]}"
        )
    return (float(value[0]), float(value[1]))


def _lane_from_record(rec: Any, position: int) -> tuple[Lane, list[str]]:
    if not isinstance(rec, dict):
        raise MapError(f"lanes[{position}]: expected an object, got {type(rec).__name__}")
    lane_id = rec.get("id")
    if not isinstance(lane_id, str) or not lane_id:
        raise MapError(f"lanes[{position}]: field 'id' must be a non-empty string")
    where = f"lane {lane_id!r}"
    shape = rec.get("shape")
    for field in ("start", "end"):
        if field not in rec:
            raise MapError(f"{where}: missing field {field!r}")
    start = _point(rec["start"], f"{where}, field 'start'")
    end = _point(rec["end"], f"{where}, field 'end'")
    if shape == "straight":
        lane = Lane.straight(lane_id, start, end)
    elif shape == "arc":
        if "center" not in rec:
            raise MapError(f"{where}: missing field 'center' (required for arcs)")
        center = _point(rec["center"], f"{where}, field 'center'")
        lane = Lane.arc(lane_id, start, end, center, rec.get("turn"))  # type: ignore[arg-type]
    else:
        raise MapError(f"{where}: field 'shape' must be 'straight' or 'arc', got {shape!r}")
    succ = rec.get("successors", [])
    if not isinstance(succ, list) or not all(isinstance(s, str) for s in succ):
        raise MapError(f"{where}: field 'successors' must be a list of lane ids")
    return lane, list(succ)


def map_from_dict(data: Any, source: str = "<map>") -> RoadNetwork:
    """Build and validate a :class:`RoadNetwork` from its map-file form.

    Raises:
        MapError: naming ``source`` and the lane or field that is wrong.
    """
    try:
        if not isinstance(data, dict):
            raise MapError("the top level must be a JSON object")
        if data.get("format") != MAP_FORMAT:
            raise MapError(f"field 'format' must be {MAP_FORMAT!r}, got {data.get('format')!r}")
        if data.get("version") != MAP_VERSION:
            raise MapError(
                f"unsupported map version {data.get('version')!r} (this release reads {MAP_VERSION})"
            )
        name = data.get("name", "unnamed")
        if not isinstance(name, str):
            raise MapError("field 'name' must be a string")
        raw_lanes = data.get("lanes")
        if not isinstance(raw_lanes, list) or not raw_lanes:
            raise MapError("field 'lanes' must be a non-empty list")
        lanes: list[Lane] = []
        successors: dict[str, list[str]] = {}
        for position, rec in enumerate(raw_lanes):
            lane, succ = _lane_from_record(rec, position)
            if lane.id in successors:
                raise MapError(f"lane {lane.id!r} is defined twice")
            lanes.append(lane)
            successors[lane.id] = succ
        intersections: list[Intersection] = []
        raw_inter = data.get("intersections", [])
        if not isinstance(raw_inter, list):
            raise MapError("field 'intersections' must be a list")
        for position, rec in enumerate(raw_inter):
            if not isinstance(rec, dict) or not isinstance(rec.get("id"), str):
                raise MapError(f"intersections[{position}]: expected an object with a string 'id'")
            kind = rec.get("kind")
            if kind not in INTERSECTION_KINDS:
                raise MapError(
                    f"intersection {rec['id']!r}: field 'kind' must be one of "
                    f"{', '.join(INTERSECTION_KINDS)}, got {kind!r}"
                )
            members = rec.get("lanes")
            if (
                not isinstance(members, list)
                or not members
                or not all(isinstance(m, str) for m in members)
            ):
                raise MapError(
                    f"intersection {rec['id']!r}: field 'lanes' must be a non-empty list of lane ids"
                )
            intersections.append(Intersection(rec["id"], kind, tuple(members)))
        network = RoadNetwork(name, lanes, successors, intersections)
        expected = data.get("content_hash")
        if expected is not None and expected != network.content_hash():
            raise MapError(
                "field 'content_hash' does not match the content (the file was edited or corrupted)"
            )
        return network
    except MapError as exc:
        raise MapError(f"{source}: {exc}") from None


def load_map(path: str | os.PathLike[str]) -> RoadNetwork:
    """Load and validate a map file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise MapError(f"{p}: cannot read the map file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise MapError(f"{p}: not a text file (the map format is UTF-8 JSON)") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MapError(f"{p}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    return map_from_dict(data, source=str(p))


def save_map(network: RoadNetwork, path: str | os.PathLike[str]) -> None:
    """Write ``network`` as a map file, atomically (a temporary file renamed into place)."""
    try:
        write_atomic(path, json.dumps(map_to_dict(network), indent=1).encode("utf-8"))
    except MidasError as exc:
        raise MapError(str(exc)) from None
