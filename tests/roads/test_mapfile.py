"""Map files: round trips, atomic writes, and a precise MapError for every malformed file."""

from __future__ import annotations

import copy
import json
import math
import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from midas.errors import MapError
from midas.roads import RoadNetwork, load_map, map_from_dict, map_to_dict, save_map
from midas.roads.neighborhood import CENTER as C


def assert_same_network(a: RoadNetwork, b: RoadNetwork) -> None:
    assert a.name == b.name
    assert [ln.id for ln in a.lanes] == [ln.id for ln in b.lanes]
    for la, lb in zip(a.lanes, b.lanes, strict=True):
        assert la.start == pytest.approx(lb.start, abs=1e-12), la.id
        assert math.cos(la.heading - lb.heading) == pytest.approx(1.0, abs=1e-12), la.id
        assert la.curvature == pytest.approx(lb.curvature, abs=1e-12), la.id
        assert la.length == pytest.approx(lb.length, abs=1e-12), la.id
        assert la.end == pytest.approx(lb.end, abs=1e-12), la.id
    assert a.successor_index == b.successor_index
    assert a.predecessor_index == b.predecessor_index
    assert a.intersections == b.intersections
    assert a.content_hash() == b.content_hash()


# ----------------------------------------------------------------------------- round trips
def test_builtin_map_round_trips_through_a_file(neighborhood: RoadNetwork, tmp_path: Path) -> None:
    path = tmp_path / "neighborhood.json"
    save_map(neighborhood, path)
    loaded = load_map(path)
    assert_same_network(neighborhood, loaded)
    # A second generation is identical too (no drift from recomputing the geometry).
    save_map(loaded, tmp_path / "again.json")
    assert_same_network(neighborhood, load_map(tmp_path / "again.json"))
    assert json.loads(path.read_text())["content_hash"] == neighborhood.content_hash()


def test_dict_round_trip_and_string_paths(neighborhood: RoadNetwork, tmp_path: Path) -> None:
    assert_same_network(neighborhood, map_from_dict(map_to_dict(neighborhood)))
    assert_same_network(
        neighborhood, map_from_dict(json.loads(json.dumps(map_to_dict(neighborhood))))
    )
    save_map(neighborhood, str(tmp_path / "m.json"))
    assert_same_network(neighborhood, load_map(str(tmp_path / "m.json")))


def test_small_loop_round_trips(loop_dict: dict[str, Any], tmp_path: Path) -> None:
    net = map_from_dict(loop_dict)
    assert len(net.lanes) == 8 and net.name == "loop"
    path = tmp_path / "loop.json"
    save_map(net, path)
    assert_same_network(net, load_map(path))


def test_map_file_format_fields(neighborhood: RoadNetwork) -> None:
    data = map_to_dict(neighborhood)
    assert data["format"] == "midas-map" and data["version"] == 1
    assert data["name"] == "neighborhood" and len(data["lanes"]) == 96
    e8 = next(rec for rec in data["lanes"] if rec["id"] == "E8")
    assert e8["shape"] == "arc" and e8["turn"] == "right"
    assert e8["center"] == pytest.approx([36.0, C + 8.0], abs=1e-9)
    assert e8["successors"] == ["E0"]
    b0 = next(rec for rec in data["lanes"] if rec["id"] == "B0")
    assert b0["shape"] == "straight" and "center" not in b0 and "turn" not in b0
    assert {it["id"] for it in data["intersections"]} == {
        *(f"t{i}" for i in range(1, 5)),
        *(f"r{i}" for i in range(1, 5)),
        *(f"turn{i}" for i in range(1, 5)),
    }


def test_content_hash_is_optional_and_sensitive(neighborhood: RoadNetwork) -> None:
    data = map_to_dict(neighborhood)
    del data["content_hash"]
    assert map_from_dict(data).content_hash() == neighborhood.content_hash()
    renamed = copy.deepcopy(data)
    renamed["name"] = "other"
    assert map_from_dict(renamed).content_hash() != neighborhood.content_hash()
    moved = copy.deepcopy(data)
    moved["intersections"][0]["lanes"].reverse()
    assert map_from_dict(moved).content_hash() != neighborhood.content_hash()


# ----------------------------------------------------------------------------- atomic writes
def test_save_map_leaves_no_temporary_files(neighborhood: RoadNetwork, tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    save_map(neighborhood, path)
    save_map(neighborhood, path)  # overwrite in place
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]


def test_failed_save_keeps_the_old_file_and_cleans_up(
    neighborhood: RoadNetwork,
    loop_dict: dict[str, Any],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    path = tmp_path / "m.json"
    save_map(map_from_dict(loop_dict), path)
    before = path.read_text()

    def broken_replace(src: object, dst: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(MapError, match="disk full"):
        save_map(neighborhood, path)
    monkeypatch.undo()
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]


def test_saved_map_has_ordinary_permissions(neighborhood: RoadNetwork, tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    path.write_text("{}")
    wanted = stat.S_IMODE(path.stat().st_mode)  # what the umask gives an ordinary file
    path.unlink()
    save_map(neighborhood, path)
    assert stat.S_IMODE(path.stat().st_mode) == wanted


# ----------------------------------------------------------------------------- malformed files
Edit = Callable[[dict[str, Any]], None]


def lane_record(data: dict[str, Any], lane_id: str) -> dict[str, Any]:
    return next(rec for rec in data["lanes"] if rec["id"] == lane_id)


def _move_b0_start(data: dict[str, Any]) -> None:
    rec = lane_record(data, "B0")  # westbound: moving the start 0.1 m west keeps it straight
    rec["start"] = [rec["start"][0] - 0.1, rec["start"][1]]


def _bend_b0(data: dict[str, Any]) -> None:
    # Same end points, but an arc: B6 → B0 (and B0 → A3) now jump in heading.
    rec = lane_record(data, "B0")
    rec.update(
        shape="arc",
        center=[(rec["start"][0] + rec["end"][0]) / 2, rec["start"][1] - 20.0],
        turn="left",
    )


def _add_unreachable(data: dict[str, Any]) -> None:
    b0 = lane_record(data, "B0")
    data["lanes"].append(
        {"id": "X0", "shape": "straight", "start": [b0["start"][0] + 13.0, b0["start"][1]],
         "end": b0["start"], "successors": ["B0"]}
    )  # fmt: skip


def _add_dead_end(data: dict[str, Any]) -> None:
    b0 = lane_record(data, "B0")
    data["lanes"].append(
        {"id": "Y0", "shape": "straight", "start": b0["end"],
         "end": [b0["end"][0] - 10.0, b0["end"][1]], "successors": []}
    )  # fmt: skip
    b0["successors"].append("Y0")


def _set(path: tuple[Any, ...], value: Any) -> Edit:
    def edit(data: dict[str, Any]) -> None:
        target = data
        for key in path[:-1]:
            target = (
                lane_record(target, key)
                if isinstance(key, str) and key[0].isupper()
                else target[key]
            )
        target[path[-1]] = value

    return edit


def _delete(path: tuple[Any, ...]) -> Edit:
    def edit(data: dict[str, Any]) -> None:
        target = data
        for key in path[:-1]:
            target = (
                lane_record(target, key)
                if isinstance(key, str) and key[0].isupper()
                else target[key]
            )
        del target[path[-1]]

    return edit


BUILTIN_CASES: list[tuple[str, Edit, list[str]]] = [
    ("wrong format", _set(("format",), "osm"), ["field 'format'", "'midas-map'", "'osm'"]),
    ("wrong version", _set(("version",), 2), ["version 2"]),
    ("missing lanes", _delete(("lanes",)), ["field 'lanes'"]),
    ("empty lanes", _set(("lanes",), []), ["field 'lanes'"]),
    ("lanes not a list", _set(("lanes",), {"E0": {}}), ["field 'lanes'"]),
    ("empty object", dict.clear, ["field 'format'"]),
    ("lane not an object", _set(("lanes", 3), "E3"), ["lanes[3]"]),
    ("lane without id", _delete(("lanes", 3, "id")), ["lanes[3]", "'id'"]),
    ("lane missing start", _delete(("E5", "start")), ["lane 'E5'", "'start'"]),
    ("lane missing end", _delete(("E8", "end")), ["lane 'E8'", "'end'"]),
    ("bad point: one coordinate", _set(("E5", "end"), [1.0]), ["lane 'E5'", "field 'end'", "[1.0]"]),
    ("bad point: a string", _set(("E5", "start"), "0,0"), ["lane 'E5'", "field 'start'"]),
    ("bad point: text coordinate", _set(("B1", "start"), [1.0, "2"]), ["lane 'B1'", "field 'start'"]),
    ("bad point: boolean", _set(("B1", "start"), [True, 2.0]), ["lane 'B1'", "field 'start'"]),
    # Non-finite coordinates fail, naming the lane (the message blames the length, not the field).
    ("bad point: NaN", _set(("E5", "start"), [math.nan, 0.0]), ["lane 'E5'"]),
    ("bad point: infinite", _set(("E8", "start"), [math.inf, 0.0]), ["lane 'E8'"]),
    ("bad centre", _set(("E9", "center"), [None, 3.0]), ["lane 'E9'", "field 'center'"]),
    ("unknown shape", _set(("E5", "shape"), "spiral"), ["lane 'E5'", "field 'shape'", "'spiral'"]),
    ("missing shape", _delete(("E5", "shape")), ["lane 'E5'", "field 'shape'"]),
    ("arc without centre", _delete(("E8", "center")), ["lane 'E8'", "'center'"]),
    ("arc with unknown turn", _set(("E8", "turn"), "around"), ["lane 'E8'", "turn", "'around'"]),
    ("arc without turn", _delete(("E8", "turn")), ["lane 'E8'", "turn"]),
    ("arc off its circle", _set(("E8", "center"), [36.0, C + 8.5]), ["lane 'E8'", "not on one circle"]),
    ("straight of zero length", lambda d: lane_record(d, "E5").update(end=lane_record(d, "E5")["start"]), ["lane 'E5'", "distinct start and end"]),
    ("successors not a list", _set(("E5", "successors"), "E13"), ["lane 'E5'", "'successors'"]),
    ("unknown successor", _set(("E0", "successors"), ["Z9"]), ["lane 'E0'", "successor 'Z9'"]),
    ("successor listed twice", _set(("E0", "successors"), ["D3", "D3"]), ["lane 'E0'", "twice"]),
    ("broken join", _move_b0_start, ["'B6'", "'B0'", "0.1000 m"]),
    ("heading jump", _bend_b0, ["'B0'", "heading jumps"]),
    ("unreachable lane", _add_unreachable, ["lane 'X0'", "unreachable"]),
    ("dead-end lane", _add_dead_end, ["lane 'Y0'", "dead end"]),
    ("duplicate lane id", lambda d: d["lanes"].append(copy.deepcopy(d["lanes"][0])), ["lane 'E0'", "defined twice"]),
    ("intersections not a list", _set(("intersections",), {}), ["field 'intersections'"]),
    ("intersection without id", _delete(("intersections", 0, "id")), ["intersections[0]", "'id'"]),
    ("intersection naming an unknown lane", lambda d: d["intersections"][0]["lanes"].append("Z9"), ["intersection 't1'", "'Z9'"]),
    ("intersection lanes not a list", _set(("intersections", 0, "lanes"), "D6"), ["intersection 't1'", "field 'lanes'"]),
    ("unknown intersection kind", _set(("intersections", 0, "kind"), "cloverleaf"), ["intersection 't1'", "field 'kind'", "'cloverleaf'"]),
    ("duplicate intersection", lambda d: d["intersections"].append(copy.deepcopy(d["intersections"][0])), ["intersection 't1'", "twice"]),
    ("lane in two intersections", lambda d: d["intersections"][1]["lanes"].append("D6"), ["lane 'D6'", "two intersections"]),
    ("name not a string", _set(("name",), 7), ["field 'name'"]),
]  # fmt: skip


@pytest.mark.parametrize(
    ("edit", "expected"), [c[1:] for c in BUILTIN_CASES], ids=[c[0] for c in BUILTIN_CASES]
)
def test_malformed_builtin_map_file(
    neighborhood: RoadNetwork, tmp_path: Path, edit: Edit, expected: list[str]
) -> None:
    data = map_to_dict(neighborhood)
    del data["content_hash"]  # so the check under test fires, not the hash check
    edit(data)
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(data))
    with pytest.raises(MapError) as info:
        load_map(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    for part in expected:
        assert part in message, (part, message)


def _heading_jump_in_loop(data: dict[str, Any]) -> None:
    k0 = lane_record(data, "K0")  # the quarter circle becomes a diagonal chord
    k0["shape"] = "straight"
    del k0["center"], k0["turn"]


LOOP_CASES: list[tuple[str, Edit, list[str]]] = [
    ("heading jump", _heading_jump_in_loop, ["lane 'S0'", "heading jumps by 0.7854 rad", "'K0'"]),
    ("broken join", _set(("S1", "start"), [20.0, 5.1]), ["lane 'K0'", "'S1'", "0.1000 m"]),
    ("unreachable lane", lambda d: d["lanes"].append(
        {"id": "X", "shape": "straight", "start": [-5.0, 0.0], "end": [5.0, 0.0], "successors": ["S0"]}
    ), ["lane 'X'", "unreachable"]),
    ("dead-end lane", lambda d: (d["lanes"].append(
        {"id": "Y", "shape": "straight", "start": [15.0, 0.0], "end": [25.0, 0.0]}
    ), lane_record(d, "S0")["successors"].append("Y")), ["lane 'Y'", "dead end"]),
    ("loop broken", _set(("K3", "successors"), []), ["lane 'K3' is a dead end", "lane 'S0' is unreachable"]),
    ("unknown successor", _set(("S2", "successors"), ["K9"]), ["lane 'S2'", "'K9'"]),
    ("intersection naming an unknown lane", _set(("intersections", 0, "lanes"), ["K0", "Q"]), ["intersection 'k0'", "'Q'"]),
    ("unknown intersection kind", _set(("intersections", 0, "kind"), "junction"), ["intersection 'k0'", "'junction'"]),
]  # fmt: skip


@pytest.mark.parametrize(
    ("edit", "expected"), [c[1:] for c in LOOP_CASES], ids=[c[0] for c in LOOP_CASES]
)
def test_malformed_loop_map_file(
    loop_dict: dict[str, Any], tmp_path: Path, edit: Edit, expected: list[str]
) -> None:
    map_from_dict(loop_dict)  # valid before the edit
    edit(loop_dict)
    path = tmp_path / "loop.json"
    path.write_text(json.dumps(loop_dict))
    with pytest.raises(MapError) as info:
        load_map(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    for part in expected:
        assert part in message, (part, message)


def test_content_hash_mismatch(neighborhood: RoadNetwork, tmp_path: Path) -> None:
    data = map_to_dict(neighborhood)
    data["name"] = "renamed"  # the hash no longer matches the content
    path = tmp_path / "m.json"
    path.write_text(json.dumps(data))
    with pytest.raises(MapError, match=r"field 'content_hash' does not match") as info:
        load_map(path)
    assert str(info.value).startswith(f"{path}: ")
    data = map_to_dict(neighborhood)
    data["content_hash"] = "0" * 64
    path.write_text(json.dumps(data))
    with pytest.raises(MapError, match="content_hash"):
        load_map(path)


def test_invalid_json(tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    path.write_text('{"format": "midas-map", "version": 1,\n "lanes": [')
    with pytest.raises(MapError, match=r"not valid JSON .* line 2") as info:
        load_map(path)
    assert str(info.value).startswith(f"{path}: ")


def test_json_that_is_not_an_object(tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    path.write_text("[1, 2]")
    with pytest.raises(MapError, match="top level must be a JSON object") as info:
        load_map(path)
    assert str(info.value).startswith(f"{path}: ")


def test_unreadable_paths(tmp_path: Path) -> None:
    missing = tmp_path / "absent.json"
    with pytest.raises(MapError, match="cannot read the map file") as info:
        load_map(missing)
    assert str(info.value).startswith(f"{missing}: ")
    with pytest.raises(MapError, match="cannot read the map file") as info:
        load_map(tmp_path)  # a directory
    assert str(tmp_path) in str(info.value)


def test_non_utf8_file(tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    path.write_bytes(b"\xff\xfe{}")
    with pytest.raises(MapError, match=r"m\.json"):
        load_map(path)


def test_map_from_dict_names_its_source(loop_dict: dict[str, Any]) -> None:
    loop_dict["version"] = 9
    with pytest.raises(MapError, match=r"^<map>: unsupported map version 9"):
        map_from_dict(loop_dict)
    with pytest.raises(MapError, match=r"^roads\.json: "):
        map_from_dict(loop_dict, source="roads.json")


def test_an_intersection_without_lanes_is_refused() -> None:
    from midas.roads import builtin_map
    from midas.roads.mapfile import map_from_dict, map_to_dict

    doc = {k: v for k, v in map_to_dict(builtin_map()).items() if k != "content_hash"}
    doc["intersections"][0]["lanes"] = []
    with pytest.raises(MapError, match="non-empty list of lane ids"):
        map_from_dict(doc)


def test_a_network_whose_points_drift_is_saved_as_it_loads_back(tmp_path: Path) -> None:
    from midas.roads import Intersection, Lane
    from midas.roads.mapfile import settled

    # A loop of two half circles, shifted by an awkward offset: rebuilding a lane from the points
    # written for it moves them by a rounding error.
    dx = math.pi * 7.123456789
    lanes = [
        Lane.arc("A", (dx + 10.0, 0.0), (dx - 10.0, 0.0), (dx, 0.0), "left"),
        Lane.arc("B", (dx - 10.0, 0.0), (dx + 10.0, 0.0), (dx, 0.0), "left"),
    ]
    net = RoadNetwork(
        "drift", lanes, {"A": ["B"], "B": ["A"]}, [Intersection("a", "corner", ("A",))]
    )
    path = tmp_path / "drift.json"
    save_map(net, path)
    loaded = load_map(path)  # the hash written is the hash of what loads back
    assert loaded.content_hash() == json.loads(path.read_text())["content_hash"]
    assert settled(loaded) is loaded
    assert_same_network(net, loaded)
