"""Smoke runs of the HTML replays on the command line (`midas render --format html`, `midas eval
--replay`), and their flags' validation."""

from __future__ import annotations

import csv
import dataclasses
import json
import re
from pathlib import Path
from typing import Any

import pytest

from midas.cli import main

_DATA = re.compile(r'<script type="application/json" id="replay-data">(.*?)</script>', re.S)


def _data(page: Path) -> dict[str, Any]:
    found = _DATA.findall(page.read_text(encoding="utf-8"))
    assert len(found) == 1
    data: dict[str, Any] = json.loads(found[0])
    return data


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from midas.roads import builtin_map
    from midas.scenarios.suite import SuiteSizes, build_suite

    sizes = SuiteSizes(
        collision_per_count=1,
        interaction_test=4,
        generic_test=4,
        interaction_in_test=4,
        generic_validation=2,
        fleet_validation_per_count=1,
        fleet_test_per_count=1,
        interaction_counts={(1, "essential"): 4, (2, "essential"): 4},
        validation_counts={(1, "essential"): 2},
    )
    path = tmp_path_factory.mktemp("suite")
    build_suite(path, seed=2, network=builtin_map(), sizes=sizes)
    return path


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained MLP's checkpoint, as `midas train` writes one."""
    torch = pytest.importorskip("torch")
    from midas.learn.checkpoint import save_checkpoint
    from midas.learn.config import preset
    from midas.learn.networks import make_network
    from midas.sim.config import SimConfig

    sim = SimConfig()
    with torch.random.fork_rng():
        torch.manual_seed(0)
        state = make_network("mlp", sim.max_agents, sim.num_features).state_dict()
    path = tmp_path_factory.mktemp("run") / "best.pt"
    save_checkpoint(
        {
            "train_config": preset("smoke", "mlp").to_dict(),
            "sim_config": dataclasses.asdict(sim),
            "num_rows": sim.max_agents,
            "num_features": sim.num_features,
            "network": state,
            "lagged": state,
            "counters": {"env_steps": 0, "updates": 0, "episodes": 0},
        },
        path,
    )
    return path


def test_render_writes_an_html_replay(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    page = tmp_path / "ep.html"
    argv = ["render", "--format", "html", "--seed", "2", "--agents", "3", "--out", str(page)]
    assert main([*argv, "--view", "ego", "--fps", "20"]) == 0
    out = capsys.readouterr().out
    data = _data(page)
    assert f"wrote {page}: {data['steps'] + 1} frames, outcome {data['outcome']}" in out
    assert data["follow_ego"] is True and data["fps"] == 20.0 and data["q_values"] is None
    assert sum(slot is not None for slot in data["poses"][0]) == 4  # the ego and 3 agents
    # The GIF of the same episode has as many frames (same seed, same episode).
    gif = tmp_path / "ep.gif"
    assert main(["render", "--seed", "2", "--agents", "3", "--out", str(gif)]) == 0
    assert f"{data['steps'] + 1} frames" in capsys.readouterr().out


def test_the_output_suffix_must_be_the_formats(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for argv, message in (
        (
            ["render", "--format", "html", "--out", str(tmp_path / "e.gif")],
            "--format html writes .html files",
        ),
        (["render", "--out", str(tmp_path / "e.html")], "or pass --format html"),
        (["render", "--format", "html", "--out", str(tmp_path / "e.png")], "writes .html files"),
        (
            ["render", "--format", "html", "--out", str(tmp_path / "no" / "e.html")],
            "does not exist",
        ),
    ):
        assert main(argv) == 2, argv
        assert message in capsys.readouterr().err, argv
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(SystemExit):
        main(["render", "--format", "mp4"])


def _records(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_eval_writes_replays_of_a_checkpoint(
    tmp_path: Path, suite: Path, checkpoint: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from midas.roads import builtin_map
    from midas.scenarios.datasets import load_dataset

    dataset = load_dataset(suite / "test.json.gz", builtin_map())
    third = dataset.episodes[2].id
    replays, records = tmp_path / "replays", tmp_path / "r.csv"
    argv = [
        "eval",
        "--planner",
        f"checkpoint:{checkpoint}",
        "--dataset",
        "test",
        "--datasets-dir",
        str(suite),
        "--trials",
        "2",
        "--action-noise",
        "0.1",
        "--records",
        str(records),
        "--replay",
        str(replays),
        "--replay-episodes",
        f"0,{third}",
        "--replay-trial",
        "1",
    ]
    assert main(argv) == 0
    assert f"wrote 2 replay page(s) to {replays}" in capsys.readouterr().out
    names = sorted(p.name for p in replays.iterdir())
    first = dataset.episodes[0].id
    assert names == sorted([f"{first}-trial1.html", f"{third}-trial1.html", "index.html"])
    rows = {(r["trial"], r["episode"]): r for r in _records(records)}
    for episode in (first, third):
        data = _data(replays / f"{episode}-trial1.html")
        record = rows[("1", episode)]
        assert data["outcome"] == record["outcome"]
        assert "".join(map(str, data["ego_action"])) == record["ego_actions"]
        assert data["q_heads"] == 2 and len(data["q_values"]) == data["steps"]
        assert dict(data["info"])["planner"] == f"checkpoint:{checkpoint}"
    index = (replays / "index.html").read_text(encoding="utf-8")
    assert f'href="{first}-trial1.html"' in index and f'href="{third}-trial1.html"' in index


def test_eval_replays_the_first_episodes_of_a_rule_based_planner(
    tmp_path: Path, suite: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    replays = tmp_path / "deep" / "replays"  # made, parents included
    argv = ["eval", "--planner", "oracle", "--dataset", "test", "--datasets-dir", str(suite)]
    assert main([*argv, "--trials", "1", "--replay", str(replays), "--replay-count", "3"]) == 0
    pages = sorted(p for p in replays.iterdir() if p.name != "index.html")
    assert len(pages) == 3 and all(_data(p)["q_values"] is None for p in pages)
    capsys.readouterr()
    # Without a choice: the first episode only.
    again = tmp_path / "again"
    assert main([*argv, "--trials", "1", "--replay", str(again)]) == 0
    assert len(list(again.iterdir())) == 2


def test_eval_replay_flags_are_checked_before_the_work(
    tmp_path: Path, suite: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["eval", "--planner", "oracle", "--dataset", "test", "--datasets-dir", str(suite)]
    replays = tmp_path / "replays"
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    for extra, message in (
        (["--replay-episodes", "0"], "--replay-episodes: give --replay DIR too"),
        (["--replay-count", "2", "--replay-trial", "1"], "--replay-count, --replay-trial: give"),
        (
            ["--replay", str(replays), "--replay-episodes", "nope"],
            "no episode 'nope' in data set 'test'",
        ),
        (["--replay", str(replays), "--replay-episodes", "0,99"], "episode 99 is out of range"),
        (["--replay", str(replays), "--replay-episodes", "1,1"], "named twice"),
        (
            ["--replay", str(replays), "--replay-count", "99"],
            "replay count must be an integer in [1, 8]",
        ),
        (["--replay", str(replays), "--trials", "2", "--replay-trial", "2"], "runs trials 0–1"),
        (["--replay", str(a_file)], "exists and is not a directory"),
    ):
        assert main([*argv, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert message in err, (extra, err)
        assert "time-to-finish" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]  # nothing was written
    for extra, message in (
        (["--replay-episodes", "0,,1"], "comma-separated episode positions or ids"),
        (["--replay-episodes", "0", "--replay-count", "1"], "not allowed with argument"),
        (["--replay-count", "0"], "positive integer"),
    ):
        with pytest.raises(SystemExit) as exc:
            main([*argv, "--replay", str(replays), *extra])
        assert exc.value.code == 2
        assert message in capsys.readouterr().err


def test_eval_controlled_writes_replays_of_a_fleet(
    tmp_path: Path, suite: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from midas.roads import builtin_map
    from midas.scenarios.datasets import load_dataset

    dataset = load_dataset(suite / "fleet-validation.json.gz", builtin_map())
    argv = ["eval", "--dataset", "fleet-validation", "--datasets-dir", str(suite)]
    replays = tmp_path / "fleet"
    fleet = [*argv, "--controlled", "all", "--replay", str(replays), "--replay-count", "2"]
    assert main([*fleet, "--planner", "pretrained:deepset"]) == 0
    assert f"wrote 2 replay page(s) to {replays}" in capsys.readouterr().out
    chosen = dataset.episodes[:2]
    names = sorted(p.name for p in replays.iterdir())
    assert names == sorted([f"{ep.id}.html" for ep in chosen] + ["index.html"])
    for ep in chosen:
        data = _data(replays / f"{ep.id}.html")
        vehicles = len(ep.spec.vehicles)
        # Every vehicle learned; slot 0 the followed one, in every frame.
        assert data["learned"][:vehicles] == [True] * vehicles and not any(
            data["learned"][vehicles:]
        )
        assert "learned" in data["colours"] and len(data["poses"]) == data["steps"] + 1
        assert all(frame[0] is not None for frame in data["poses"])
        info = dict(data["info"])
        assert info["followed"] == (
            f"vehicle id {data['agent_id'][0]}, the last to finish (learned)"
        )
        assert info["learned"] == f"{vehicles} of {vehicles}" and info["controlled"] == "all"
        assert data["outcome"] in info["outcome"] and data["q_values"] is None
    index = (replays / "index.html").read_text(encoding="utf-8")
    assert all(f'href="{ep.id}.html"' in index for ep in chosen)
    # The all-Oracle fleet: no learned vehicle; the first episode by default.
    oracle = tmp_path / "oracle"
    assert main([*argv, "--planner", "oracle", "--controlled", "all", "--replay", str(oracle)]) == 0
    capsys.readouterr()
    (page,) = [p for p in oracle.iterdir() if p.name != "index.html"]
    data = _data(page)
    assert page.name == f"{chosen[0].id}.html" and not any(data["learned"])
    assert dict(data["info"])["followed"].endswith("the last to finish (Oracle)")


def test_eval_controlled_refuses_a_replay_trial_in_one_line(
    tmp_path: Path, suite: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["eval", "--planner", "oracle", "--dataset", "fleet-validation", "--controlled", "all"]
    argv += ["--datasets-dir", str(suite)]
    replays = tmp_path / "replays"
    for extra, message in (
        (
            ["--replay", str(replays), "--replay-trial", "0"],
            "--replay-trial: not with --controlled",
        ),
        (["--replay-count", "2"], "--replay-count: give --replay DIR too"),
        (["--replay", str(replays), "--replay-episodes", "nope"], "no episode 'nope'"),
    ):
        assert main([*argv, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, (extra, err)
    assert not replays.exists()  # refused before any work
