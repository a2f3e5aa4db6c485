"""Smoke runs of `midas map show` and `midas map check`, and `--map NAME` on other commands."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from PIL import Image

from midas.cli import main
from midas.roads.resolve import example_map_path

EXAMPLE = example_map_path("loop")


@pytest.mark.parametrize("name", ["twin-roundabouts", str(EXAMPLE)])
def test_map_show_writes_a_png(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "map.png"
    assert main(["map", "show", name, "--out", str(out), "--width", "500"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    assert out.stat().st_size > 0
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size[0] == 500


def test_map_show_names_the_file_after_the_map(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["map", "show", str(EXAMPLE), "--width", "400"]) == 0
    assert (tmp_path / "loop.png").stat().st_size > 0
    assert main(["map", "show", "neighborhood", "--out", "m.gif"]) == 2
    assert "writes .png files" in capsys.readouterr().err
    assert main(["map", "show", "town"]) == 2
    assert "unknown map 'town'" in capsys.readouterr().err


def test_map_check_summarizes_a_valid_map(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["map", "check", "twin-roundabouts"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("ok: twin-roundabouts")
    assert "lanes: 150 (86 straight, 64 arcs)" in out
    assert "intersections: 18 (6 t-intersection, 8 roundabout, 4 corner)" in out
    assert "conflict points: 44 (18 cross, 26 merge)" in out
    assert "interaction sites: 32 (6 with three lanes)" in out and "note" not in out
    assert main(["map", "check", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out
    assert "lanes: 8 (4 straight, 4 arcs)" in out and "note: no interaction site" in out


def test_example_maps_resolve_by_name_anywhere(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)  # outside the repository: the file comes with the package
    assert main(["map", "check", "loop"]) == 0
    assert capsys.readouterr().out.startswith("ok: ")
    assert main(["simulate", "--episodes", "2", "--map", "loop", "--agents", "1"]) == 0
    assert main(["map", "check", "lopo"]) == 1
    assert "example map (loop)" in capsys.readouterr().out


def test_map_check_lists_every_problem(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = json.loads(EXAMPLE.read_text())
    data["lanes"][0]["start"] = [5.0, "0"]  # S0: a text coordinate
    data["lanes"][3]["turn"] = "around"  # K1
    data["intersections"][0]["lanes"] = []
    data["colour"] = "blue"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    assert main(["map", "check", str(path)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"{path}: 4 problems"
    assert len(lines) == 5 and all(line.startswith("  - ") for line in lines[1:])
    text = "\n".join(lines)
    for part in ("unknown field 'colour'", "lane 'S0', field 'start'", "lane 'K1'", "'around'",
                 "intersection 'k0'"):  # fmt: skip
        assert part in text, part
    path.write_text("{not json")
    assert main(["map", "check", str(path)]) == 1
    assert "not valid JSON" in capsys.readouterr().out
    assert main(["map", "check", str(tmp_path / "absent.json")]) == 1
    assert "cannot read the map file" in capsys.readouterr().out


def test_map_subcommand_needs_an_action(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["map"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        main(["map", "show", "neighborhood", "--width", "0"])
    assert "positive integer" in capsys.readouterr().err


def test_other_commands_take_a_builtin_map_by_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.json"
    argv = ["simulate", "--episodes", "4", "--worlds", "4", "--agents", "3", "--json", str(out)]
    assert main([*argv, "--map", "twin-roundabouts"]) == 0
    assert json.loads(out.read_text())["episodes"] == 4
    assert main([*argv, "--map", str(EXAMPLE)]) == 0
    assert main([*argv, "--map", "twin"]) == 2
    assert "unknown map 'twin'" in capsys.readouterr().err


def test_map_show_never_writes_outside_the_current_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 33, class 0: the default output is named after the map. A name with a path
    separator, a newline or a NUL is refused with the map; the file name made from any name is
    a plain one here besides (``../victim`` → ``_victim``, ``/abs/x`` → ``_abs_x``)."""
    from midas.cli.maps import file_name

    here = tmp_path / "here"
    here.mkdir()
    victim = tmp_path / "victim.png"
    victim.write_bytes(b"keep")
    monkeypatch.chdir(here)
    for name, problem in (
        ("../victim", "no path separators"),
        ("/abs/x", "no path separators"),
        ("..", "no path separators"),
        ("two\nlines", "printable characters"),
        ("nul\x00", "printable characters"),
    ):
        data = json.loads(EXAMPLE.read_text())
        data["name"] = name
        evil = tmp_path / "evil.json"
        evil.write_text(json.dumps(data))
        assert main(["map", "show", str(evil), "--width", "400"]) == 2, name
        assert problem in capsys.readouterr().err, name
    assert victim.read_bytes() == b"keep" and not list(here.iterdir())
    assert (file_name("../victim"), file_name("/abs/x")) == ("_victim", "_abs_x")


def test_maps_at_the_wrong_scale_or_with_a_lane_drawn_twice_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tiny = _scaled_loop(tmp_path, 0.001)  # 1000× too small: lanes of 1 cm
    assert main(["map", "check", str(tiny)]) == 1
    out = capsys.readouterr().out
    assert "lane 'S0': 0.01 m long; a lane is at least 1 m (is the map drawn in metres?)" in out
    data = json.loads(EXAMPLE.read_text())
    twin = dict(data["lanes"][0], id="S0b", successors=["K0"])
    data["lanes"].append(twin)
    data["lanes"][-2]["successors"] = ["S0", "S0b"]  # K3 leads into both
    data["lanes"][0]["id"] = "S0"
    bad_id = dict(data["lanes"][2], id="S1\n")
    data["lanes"][2] = bad_id
    data["lanes"][1]["successors"] = ["S1\n"]
    path = tmp_path / "twice.json"
    path.write_text(json.dumps(data))
    assert main(["map", "check", str(path)]) == 1
    out = capsys.readouterr().out
    assert "lane 'S0b' duplicates lane 'S0' (the same start, heading, curvature and length)" in out
    assert "lane 'S1\\n': an id or name is 1–64 printable characters" in out


def _scaled_loop(tmp_path: Path, factor: float) -> Path:
    """The example loop with every coordinate × ``factor`` (straights 10·factor m, arcs of
    radius 5·factor m)."""
    data = json.loads(EXAMPLE.read_text())
    for lane in data["lanes"]:
        for key in ("start", "end", "center"):
            if key in lane:
                lane[key] = [factor * v for v in lane[key]]
    data["name"] = f"loop-x{factor:g}"
    path = tmp_path / f"loop-x{factor:g}.json"
    path.write_text(json.dumps(data))
    return path


def test_map_check_warns_of_routes_too_long_for_the_episode_limit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Routes of 2.5 m + a quarter arc + a straight + a quarter arc: × 8, 208 m (longer than
    # 5.6 m/s drives in 20 s, 112 m, shorter than 11 m/s does, 220 m); × 10, 260 m: both.
    assert main(["map", "check", str(_scaled_loop(tmp_path, 8))]) == 0
    out = capsys.readouterr().out
    assert out.count("warning: intersection") == 4
    assert "4 of its 1 ego routes" not in out and "1 of its 1 ego routes are longer" in out
    assert "(112 m; the longest is 208 m)" in out and "fastest" not in out
    assert main(["map", "check", str(_scaled_loop(tmp_path, 10))]) == 0
    out = capsys.readouterr().out
    assert "the longest is 260 m), 1 longer than even the fastest (β = 1, 11.0 m/s)" in out
    assert main(["map", "check", "loop"]) == 0
    assert "warning" not in capsys.readouterr().out


def test_datasets_build_refuses_a_siteless_map_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import midas.scenarios.suite as suite

    def no_work(*args: object, **kwargs: object) -> None:
        raise AssertionError("the build started before refusing the map")

    monkeypatch.setattr(suite, "collision_episodes", no_work)
    long_loop = str(_scaled_loop(tmp_path, 8))
    assert main(["datasets", "build", "--map", long_loop, "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert "warning: intersection 'k0'" in err  # the map's checks come first
    assert "has no conflict site" in err and not (tmp_path / "d").exists()


def test_points_beyond_the_bound_are_one_short_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 33: a lane end at 1e308 m is named in one short line (not a 300-digit distance to
    its successor), and a map of millimetres (a continent wide) is refused the same way."""
    data = json.loads(EXAMPLE.read_text())
    data["lanes"][0]["end"] = [1e308, data["lanes"][0]["end"][1]]
    path = tmp_path / "far.json"
    path.write_text(json.dumps(data))
    assert main(["map", "check", str(path)]) == 1
    out = capsys.readouterr().out
    assert "lane 'S0': end (1e+308, " in out and "beyond ±1,000,000 m of the map's origin" in out
    assert max(len(line) for line in out.splitlines()) < 200, out
    huge = _scaled_loop(tmp_path, 1e6)
    assert main(["map", "check", str(huge)]) == 1
    assert "beyond ±1,000,000 m" in capsys.readouterr().out
