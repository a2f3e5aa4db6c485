"""Checking a map lists every problem at once; the loader raises one MapError listing them all."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from midas.errors import MapError
from midas.roads import (
    RoadNetwork,
    check_map_dict,
    check_map_file,
    load_map,
    map_from_dict,
    map_to_dict,
)
from midas.roads.resolve import check_map, example_map_path

EXAMPLE = example_map_path("loop")

Edit = Callable[[dict[str, Any]], None]


@pytest.fixture
def example() -> dict[str, Any]:
    """The shipped example map (a loop of four straights and four corners), safe to edit."""
    data: dict[str, Any] = json.loads(EXAMPLE.read_text())
    return data


def lane(data: dict[str, Any], lane_id: str) -> dict[str, Any]:
    return next(rec for rec in data["lanes"] if rec["id"] == lane_id)


def _second_loop(data: dict[str, Any], successor_of_last: str | None) -> None:
    """A copy of the loop 100 m east, ids prefixed with X; its last lane may lead back."""
    for rec in copy.deepcopy(data["lanes"]):
        for key in ("start", "end", "center"):
            if key in rec:
                rec[key] = [rec[key][0] + 100.0, rec[key][1]]
        rec["id"] = "X" + rec["id"]
        rec["successors"] = ["X" + s for s in rec["successors"]]
        data["lanes"].append(rec)
    if successor_of_last is not None:
        lane(data, "XK3")["successors"].append(successor_of_last)


def _bridge_to_second_loop(data: dict[str, Any]) -> None:
    """The loop's S0 also leads (by a straight X from its end) into a second loop that has no way
    back: that loop and the bridge are a dead end."""
    _second_loop(data, None)
    data["lanes"].append(
        {"id": "XB", "shape": "straight", "start": [15.0, 0.0], "end": [105.0, 0.0],
         "successors": ["XS0"]}
    )  # fmt: skip
    lane(data, "S0")["successors"].append("XB")
    lane(data, "XK3")["successors"] = ["XS0"]
    # XS0 now starts 90 m west of where XK3 ends: keep the loop closed by moving XS0's start.
    lane(data, "XS0")["start"] = [105.0, 0.0]


def _broken_join_and_unknown_field(data: dict[str, Any]) -> None:
    lane(data, "S1")["start"] = [20.5, 5.0]  # 0.5 m from K0's end, and tilted into K1
    lane(data, "S2")["colour"] = "red"


def _straight_with_turn(data: dict[str, Any]) -> None:
    lane(data, "S0")["turn"] = "left"


# (case, edit, the substrings of each expected problem, in order): exactly these problems.
CASES: list[tuple[str, Edit, list[list[str]]]] = [
    ("wrong types everywhere",
     lambda d: (lane(d, "S0").update(id=7), lane(d, "S1").update(start="20,5"),
                lane(d, "S2").update(successors="K2"), d.update(name=3)),
     [["field 'name' must be a non-empty string"],
      ["lanes[0]", "field 'id' must be a non-empty string"],
      ["lane 'S1', field 'start'", "'20,5'"],
      ["lane 'S2'", "field 'successors' must be a list of lane ids"],
      # lanes[0] has no id, so nothing is known as 'S0'.
      ["lane 'K3': successor 'S0' is not a lane of this map"]]),
    ("non-finite numbers",
     lambda d: (lane(d, "S0").update(start=[math.nan, 0.0]), lane(d, "K1").update(center=[15.0, math.inf]),
                lane(d, "S3").update(end=[0.0, 10**400])),
     [["lane 'S0', field 'start'", "finite"], ["lane 'K1', field 'center'", "finite"],
      ["lane 'S3', field 'end'", "finite"]]),
    ("booleans are not coordinates", lambda d: lane(d, "S2").update(end=[True, 20.0]),
     [["lane 'S2', field 'end'"]]),
    ("unknown fields at every level",
     lambda d: (d.update(author="me"), lane(d, "K0").update(radius=5.0),
                d["intersections"][0].update(priority=1)),
     [["the map: unknown field 'author'"], ["lane 'K0': unknown field 'radius'"],
      ["intersection 'k0': unknown field 'priority'"]]),
    ("a misspelt successors field",
     lambda d: lane(d, "S0").update(sucessors=lane(d, "S0").pop("successors")),
     [["lane 'S0': unknown field 'sucessors'"], ["lane 'S0' is a dead end: it has no successor"],
      ["lane 'K0' is unreachable: no lane leads into it"]]),
    ("a straight with a turn", _straight_with_turn,
     [["lane 'S0': field 'turn' is for arcs only"]]),
    ("arc fields missing",
     lambda d: (lane(d, "K0").pop("center"), lane(d, "K1").pop("turn"), lane(d, "K2").update(turn="up")),
     [["lane 'K0': missing field 'center'"], ["lane 'K1': missing field 'turn'"],
      ["lane 'K2': field 'turn' must be 'left' or 'right'", "'up'"]]),
    ("lanes that do not connect", _broken_join_and_unknown_field,
     [["lane 'S2': unknown field 'colour'"],
      ["lane 'K0': its end is 0.5000 m from the start of its successor 'S1'"],
      ["lane 'S1': heading jumps", "'K1'"]]),
    ("arc off its circle and a zero-length straight",
     lambda d: (lane(d, "K2").update(center=[5.0, 14.0]), lane(d, "S3").update(end=[0.0, 15.0])),
     [["lane 'K2': start and end are not on one circle"],
      ["lane 'S3': a straight lane needs distinct start and end points"]]),
    ("duplicate ids",
     lambda d: (d["lanes"].append(copy.deepcopy(lane(d, "K1"))),
                d["intersections"].append(copy.deepcopy(d["intersections"][2]))),
     [["lane 'K1' is defined twice (lanes[3] and lanes[8])"], ["intersection 'k2' is defined twice"]]),
    ("intersections with no lanes or unknown ones",
     lambda d: (d["intersections"][0].update(lanes=[]), d["intersections"][1].update(lanes=["K1", "Q"]),
                d["intersections"][2].update(kind="junction"),
                d["intersections"].append({"kind": "corner", "lanes": ["S0"]})),
     [["intersection 'k0': field 'lanes' must be a non-empty list"],
      ["intersection 'k2': field 'kind' must be one of", "'junction'"],
      ["intersections[4]", "'id'"],
      ["intersection 'k1': lane 'Q' is not a lane of this map"]]),
    ("a lane in two intersections", lambda d: d["intersections"][1]["lanes"].append("K0"),
     [["lane 'K0' belongs to two intersections ('k0' and 'k1')"]]),
    ("a dead end and an unreachable lane",
     lambda d: (d["lanes"].append({"id": "Y", "shape": "straight", "start": [15.0, 0.0], "end": [25.0, 0.0]}),
                lane(d, "S0")["successors"].append("Y"),
                d["lanes"].append({"id": "Z", "shape": "straight", "start": [-5.0, 0.0], "end": [5.0, 0.0], "successors": ["S0"]})),
     [["lane 'Y' is a dead end: it has no successor"], ["lane 'Z' is unreachable: no lane leads into it"]]),
    ("a separate loop is cut off", lambda d: _second_loop(d, None),
     [["lanes 'XS0', 'XK0', 'XS1', 'XK1', 'XS2', 'XK2', 'XS3', 'XK3' are cut off", "lane 'S0'"]]),
    ("a loop only entered is a dead end", _bridge_to_second_loop,
     [["lanes 'XS0', 'XK0', 'XS1', 'XK1', 'XS2', 'XK2', 'XS3', 'XK3' form a dead end: no route leads from them back to lane 'S0'"],
      ["lane 'XB' is a dead end: no route leads from it back to lane 'S0'"]]),
    ("successors naming unknown lanes skip the reachability check",
     lambda d: lane(d, "K3").update(successors=["S9"]),
     [["lane 'K3': successor 'S9' is not a lane of this map"]]),
    ("successor listed twice", lambda d: lane(d, "K3").update(successors=["S0", "S0"]),
     [["lane 'K3': a successor is listed twice"]]),
    ("lane records that are not objects",
     lambda d: (d["lanes"].insert(2, "S9"), d.update(intersections={"k0": ["K0"]})),
     [["lanes[2]: expected an object, got str"], ["field 'intersections' must be a list"]]),
    ("no lanes", lambda d: d.update(lanes=[]), [["field 'lanes' must be a non-empty list"]]),
    ("wrong format stops the check",
     lambda d: d.update(format="osm", version=True, lanes=7),
     [["field 'format' must be 'midas-map'", "'osm'"], ["unsupported map version True"]]),
    ("content hash of another map", lambda d: d.update(content_hash="0" * 64),
     [["field 'content_hash' does not match"]]),
    ("content hash not a string", lambda d: d.update(content_hash=5),
     [["field 'content_hash' must be a string"]]),
]  # fmt: skip


@pytest.mark.parametrize(("edit", "expected"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_check_lists_every_problem(
    example: dict[str, Any], tmp_path: Path, edit: Edit, expected: list[list[str]]
) -> None:
    assert check_map_dict(example).ok  # valid before the edit
    edit(example)
    path = tmp_path / "m.json"
    path.write_text(json.dumps(example))
    check = check_map_file(path)
    assert check.source == str(path) and check.network is None and not check.ok
    assert len(check.problems) == len(expected), check.problems
    for problem, parts in zip(check.problems, expected, strict=True):
        for part in parts:
            assert part in problem, (part, check.problems)
    # The loader raises one error naming the file and listing the same problems.
    with pytest.raises(MapError) as info:
        load_map(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    if len(expected) > 1:
        assert f"{len(expected)} problems:" in message
    assert all(problem in message for problem in check.problems)


def test_unreadable_and_malformed_files(tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    path.write_text('{"format": "midas-map",\n "lanes": [}')
    (problem,) = check_map_file(path).problems
    assert "not valid JSON" in problem and "line 2" in problem
    path.write_bytes(b"\xff\xfe{}")
    assert "not a text file" in check_map_file(path).problems[0]
    path.write_text("[" * 100_000 + "]" * 100_000)
    assert check_map_file(path).problems == ("not a map: JSON nested too deeply",)
    path.write_text("[]")
    assert check_map_file(path).problems == ("the top level must be a JSON object",)
    assert "cannot read" in check_map_file(tmp_path / "absent.json").problems[0]


def test_a_valid_map_checks_clean_and_matches_the_loader(loop_dict: dict[str, Any]) -> None:
    check = check_map_dict(loop_dict, source="loop.json")
    assert check.ok and check.problems == () and check.network is not None
    assert check.raise_for_problems() is check.network
    assert check.network.content_hash() == map_from_dict(loop_dict).content_hash()


def test_network_constructor_lists_every_problem(neighborhood: RoadNetwork) -> None:
    lanes = list(neighborhood.lanes)
    successors = {ln.id: list(neighborhood.successors(ln.id)) for ln in lanes}
    successors["E0"] = ["Q1"]
    successors["E1"] = ["E9", "E9"]
    with pytest.raises(MapError) as info:
        RoadNetwork("broken", lanes, successors, neighborhood.intersections)
    message = str(info.value)
    assert message.startswith("map 'broken': 2 problems:")
    assert (
        "lane 'E0': successor 'Q1'" in message
        and "lane 'E1': a successor is listed twice" in message
    )


def test_the_example_map_file_loads() -> None:
    network = load_map(EXAMPLE)
    assert network.name == "loop" and len(network.lanes) == 8
    assert [it.kind for it in network.intersections] == ["corner"] * 4
    assert network.shortest_route("S1", "S0")[-1] == "S0"
    assert check_map(EXAMPLE).ok


def test_builtin_maps_check_clean_in_their_file_form() -> None:
    for name in ("neighborhood", "twin-roundabouts"):
        check = check_map(name)
        assert check.ok, check.problems
        assert check.network is not None
        data = map_to_dict(check.network)
        assert data["name"] == name
    assert check_map("town").problems == (
        "unknown map 'town': neither a built-in map (neighborhood, twin-roundabouts), an example "
        "map (loop) nor a map file",
    )
    assert check_map("loop").ok and check_map("loop").source == str(example_map_path("loop"))


def test_huge_values_are_refused_without_a_traceback(
    example: dict[str, Any], tmp_path: Path
) -> None:
    path = tmp_path / "m.json"
    path.write_text('{"format": "midas-map", "version": ' + "9" * 5000 + "}")
    (problem,) = check_map_file(path).problems
    assert problem.startswith("not valid JSON")
    example["version"] = 10**5000  # too many digits to print
    assert check_map_dict(example).problems == (
        "unsupported map version a huge integer (this release reads 1)",
    )
    example["version"] = 1
    example["lanes"][0]["start"] = [10**400, 0.0]
    (problem,) = check_map_dict(example).problems
    assert "lane 'S0', field 'start'" in problem and len(problem) < 200  # the value shortened


def test_a_map_of_more_lanes_than_any_town_is_refused_at_once(tmp_path: Path) -> None:
    """Issue 33, class 1: a map of 20,000 lanes kept `map check` / `map show` busy for hours
    (conflict points among all pairs); it is refused before any geometry is built."""
    import time

    from midas.roads import builtin_map
    from midas.roads.mapfile import MAX_LANES, check_map_file, save_map

    path = tmp_path / "m.json"
    save_map(builtin_map(), path)
    data = json.loads(path.read_text())
    data["lanes"] = data["lanes"] * (MAX_LANES // len(data["lanes"]) + 1)
    path.write_text(json.dumps(data))
    start = time.perf_counter()
    check = check_map_file(path)
    assert time.perf_counter() - start < 5.0
    assert check.network is None and f"a map has at most {MAX_LANES:,}" in check.problems[0]


def test_the_example_maps_are_the_package_s_map_files() -> None:
    from midas.names import EXAMPLE_MAPS

    files = sorted(p.stem for p in example_map_path("loop").parent.glob("*.json"))
    assert files == sorted(EXAMPLE_MAPS)
