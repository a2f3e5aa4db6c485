"""The built-in ``twin-roundabouts`` map: two neighbourhood squares merged, and the map registry."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from midas.errors import MapError
from midas.names import BUILTIN_MAPS, DEFAULT_MAP
from midas.roads import (
    RoadNetwork,
    build_twin_roundabouts,
    builtin_map,
    load_map,
    resolve_map,
    save_map,
)
from midas.roads import neighborhood as nb
from midas.roads.neighborhood import CENTER as C
from midas.roads.resolve import BUILDERS
from midas.roads.twin_roundabouts import EAST_OFFSET as D

EAST = {"E": "R", "H": "J", "B": "K"}


@pytest.fixture(scope="module")
def twin() -> RoadNetwork:
    return builtin_map("twin-roundabouts")


def test_registry_lists_every_builtin_map_once() -> None:
    assert tuple(BUILDERS) == BUILTIN_MAPS and DEFAULT_MAP == "neighborhood"
    assert builtin_map() is builtin_map("neighborhood")
    assert builtin_map("twin-roundabouts") is builtin_map("twin-roundabouts")
    assert builtin_map().content_hash() == nb.build_neighborhood().content_hash()
    with pytest.raises(MapError, match=r"unknown built-in map 'town'.*twin-roundabouts"):
        builtin_map("town")


def test_resolve_map_takes_a_name_a_file_or_nothing(twin: RoadNetwork, tmp_path: Path) -> None:
    assert resolve_map() is builtin_map()
    assert resolve_map("twin-roundabouts") is twin
    path = tmp_path / "copy.json"
    save_map(twin, path)
    assert resolve_map(path).content_hash() == twin.content_hash()
    assert resolve_map(str(path)).content_hash() == twin.content_hash()
    with pytest.raises(MapError, match="unknown map 'town': neither a built-in map"):
        resolve_map("town")
    with pytest.raises(MapError, match="cannot read the map file"):
        resolve_map(tmp_path / "absent.json")


def test_counts_and_kinds(twin: RoadNetwork) -> None:
    assert twin.name == "twin-roundabouts" and len(twin.lanes) == 150
    kinds = [it.kind for it in twin.intersections]
    assert (kinds.count("t-intersection"), kinds.count("roundabout"), kinds.count("corner")) == (
        6,
        8,
        4,
    )
    assert [it.id for it in twin.intersections] == [
        *(f"t{i}" for i in range(1, 7)),
        *(f"r{i}" for i in range(1, 9)),
        *(f"turn{i}" for i in range(1, 5)),
    ]
    xs = [p for ln in twin.lanes for p in (ln.start[0], ln.end[0])]
    ys = [p for ln in twin.lanes for p in (ln.start[1], ln.end[1])]
    assert pytest.approx(2 * (C - 23.0) + 13.0) == D
    assert min(xs) == pytest.approx(0.0, abs=1e-9) and max(xs) == pytest.approx(D + 2 * C, abs=1e-9)
    assert min(ys) == pytest.approx(0.0, abs=1e-9) and max(ys) == pytest.approx(2 * C, abs=1e-9)


def test_western_square_is_the_neighborhoods(twin: RoadNetwork) -> None:
    hood = builtin_map()
    # The same lanes in their file form (the lanes themselves, rebuilt from it, may differ from
    # the neighborhood's by a rounding error in length); the successors differ where a link
    # replaces a piece the map leaves out (see test_links_join_the_squares).
    records = {rec.pop("id"): rec for rec in twin.lane_records()}
    kept = [rec for rec in hood.lane_records() if rec["id"][0] in "EDHBAG"]
    assert len(kept) == 72
    relinked = {"E4", "H0", "B4"}
    for rec in kept:
        lane_id = rec.pop("id")
        if lane_id in relinked:
            del rec["successors"], records[lane_id]["successors"]
        assert records[lane_id] == rec, lane_id
    for it in hood.intersections:
        if it.id in ("t1", "t2", "t4", "r1", "r2", "r3", "r4", "turn1", "turn3"):
            assert twin.intersection(it.id) == it


def test_eastern_square_is_the_neighborhoods_shifted(twin: RoadNetwork) -> None:
    hood = builtin_map()
    kept = [ln for ln in hood.lanes if ln.id[0] in "EFHBIC"]
    assert len(kept) == 72
    for lane in kept:
        moved = twin.lane(EAST.get(lane.id[0], lane.id[0]) + lane.id[1:])
        assert moved.start == pytest.approx((lane.start[0] + D, lane.start[1]), abs=1e-9)
        assert moved.end == pytest.approx((lane.end[0] + D, lane.end[1]), abs=1e-9)
        assert math.cos(moved.heading - lane.heading) == pytest.approx(1.0, abs=1e-12)
        assert moved.length == pytest.approx(lane.length, abs=1e-9)
        assert moved.curvature == pytest.approx(lane.curvature, abs=1e-12)
    assert twin.intersection("r5").lanes == ("R8", "R9", "R16")
    assert twin.intersection("t6").lanes == tuple(f"K{i}" for i in range(6, 12))


def test_links_join_the_squares(twin: RoadNetwork) -> None:
    for link, before, after, length in [
        ("M0", "E4", "R1", 13.0),
        ("M1", "R0", "E5", 13.0),
        ("S0", "H0", "J5", D - 42.0),
        ("S1", "J4", "H1", D - 42.0),
        ("N0", "K0", "B5", D - 42.0),
        ("N1", "B4", "K1", D - 42.0),
    ]:
        assert twin.successors(before) == (link,) and twin.predecessors(link) == (before,)
        assert twin.successors(link) == (after,) and twin.predecessors(after) == (link,)
        assert twin.lane(link).is_straight
        assert twin.lane(link).length == pytest.approx(length, abs=1e-9)
    # One can drive from either roundabout to the other, both ways.
    assert twin.shortest_route("E9", "R9") == (
        "E9",
        "E17",
        "E18",
        "E19",
        "E12",
        "E4",
        "M0",
        "R1",
        "R9",
    )
    assert twin.shortest_route("R13", "E13") == (
        "R13", "R21", "R22", "R23", "R8", "R0", "M1", "E5", "E13"
    )  # fmt: skip


def test_every_join_is_continuous(twin: RoadNetwork) -> None:
    for i, lane in enumerate(twin.lanes):
        for j in twin.successor_index[i]:
            nxt = twin.lanes[j]
            assert math.dist(lane.end, nxt.start) < 1e-9, (lane.id, nxt.id)
            assert math.cos(nxt.heading - lane.end_heading) == pytest.approx(1.0, abs=1e-12)


def test_file_round_trip_is_exact(twin: RoadNetwork, tmp_path: Path) -> None:
    path = tmp_path / "twin.json"
    save_map(twin, path)
    loaded = load_map(path)
    assert json.loads(path.read_text())["content_hash"] == twin.content_hash()
    assert loaded.lanes == twin.lanes and loaded.successor_index == twin.successor_index
    assert loaded.intersections == twin.intersections
    assert build_twin_roundabouts().content_hash() == twin.content_hash()
