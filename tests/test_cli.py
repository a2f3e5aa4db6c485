"""Smoke runs of every `midas` subcommand with tiny budgets, and flag validation."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest
from PIL import Image

from midas.cli import main


def test_simulate_prints_rates_and_writes_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "summary.json"
    args = ["simulate", "--episodes", "6", "--worlds", "4", "--seed", "1", "--json", str(out)]
    assert main([*args, "--ego", "car-follower"]) == 0
    text = capsys.readouterr().out
    assert "success" in text and "collision" in text and "background collisions" in text
    summary = json.loads(out.read_text())
    assert summary["episodes"] == 6
    assert summary["success"] + summary["collision"] + summary["timeout"] == pytest.approx(100.0)
    # Results do not depend on how many worlds run at once.
    again = tmp_path / "again.json"
    main(
        [
            "simulate",
            "--episodes",
            "6",
            "--worlds",
            "1",
            "--seed",
            "1",
            "--json",
            str(again),
            "--ego",
            "car-follower",
        ]
    )
    assert json.loads(again.read_text()) == summary
    # --json means the same in every command: a file, or stdout with - or no PATH (then no text).
    for to_stdout in (["--json", "-"], ["--json"]):
        capsys.readouterr()
        argv = [
            "simulate",
            "--episodes",
            "6",
            "--worlds",
            "4",
            "--seed",
            "1",
            "--ego",
            "car-follower",
        ]
        assert main([*argv, *to_stdout]) == 0
        assert json.loads(capsys.readouterr().out) == summary
    assert not (tmp_path / "-").exists() and not Path("-").exists()


def test_bench_json_to_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench.json"
    argv = ["bench", "sim", "--worlds", "1", "--seconds", "0.05", "--peer-seconds", "0.05"]
    assert main([*argv, "--json", str(out)]) == 0
    assert "agent-steps/s" in capsys.readouterr().out
    assert json.loads(out.read_text())["results"][0]["worlds"] == 1


def test_render_writes_a_gif(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One frame before the first step and one after each step of the episode, at --fps."""
    import numpy as np

    from midas.planners.oracle import Oracle
    from midas.roads import builtin_map
    from midas.scenarios.generic import GenericEpisodes
    from midas.sim.config import SimConfig
    from midas.sim.world import OUTCOMES, World

    gif = tmp_path / "ep.gif"
    argv = ["render", "--seed", "2", "--agents", "3", "--out", str(gif), "--view", "ego"]
    assert main([*argv, "--fps", "20"]) == 0
    network, sim = builtin_map(), SimConfig()
    spec = GenericEpisodes(network, sim).draw(np.random.default_rng(2), 3)
    world = World(network, sim, num_worlds=1)
    world.load(0, spec)
    steps = 0
    while not world.done[0]:
        world.step(Oracle().act(world), observe=False)
        steps += 1
    outcome = OUTCOMES[int(world.state.outcome[0])]
    assert f"wrote {gif}: {steps + 1} frames, outcome {outcome}" in capsys.readouterr().out
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == steps + 1 > 1
        size = im.size
        for k in range(im.n_frames):
            im.seek(k)
            assert im.size == size and im.info["duration"] == 50  # ms: 20 frames per second


def test_bench_sim_prints_one_json_object(capsys: pytest.CaptureFixture[str]) -> None:
    """The documented keys; every configured batch size; counts that agree with each other (every
    world runs every step, 1 to 26 vehicles each; a vehicle-second is 10 agent-steps)."""
    code = main(
        ["bench", "sim", "--json", "--worlds", "1,2", "--seconds", "0.05", "--peer-seconds", "0.2"]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    peers = {"highway_env", "speedup_vs_highway_env"}
    assert set(result) - peers == {"results", "gym_env", "vector_env", "sb3_vec_env"}
    assert ("speedup_vs_highway_env" in result) == (result["highway_env"] is not None)
    world_keys = {"worlds", "agents", "steps", "wall_s", "agent_steps_per_s"}
    world_keys |= {"world_steps_per_s", "vehicle_seconds_per_s"}
    assert [r["worlds"] for r in result["results"]] == [1, 2]
    for r in result["results"]:
        assert set(r) == world_keys and r["agents"] == 26 and r["steps"] >= 10
        world_steps = r["world_steps_per_s"] * r["wall_s"]
        agent_steps = r["agent_steps_per_s"] * r["wall_s"]
        assert world_steps == pytest.approx(r["worlds"] * r["steps"])
        assert agent_steps == pytest.approx(round(agent_steps))
        assert world_steps <= agent_steps + 1e-6 <= 26 * world_steps + 1e-6
        assert r["vehicle_seconds_per_s"] == pytest.approx(r["agent_steps_per_s"] * 0.1)
    gym_env = result["gym_env"]
    assert set(gym_env) == {"env_steps_per_s", "steps", "wall_s", "vehicle_seconds_per_s"}
    assert gym_env["steps"] >= 10
    assert gym_env["env_steps_per_s"] * gym_env["wall_s"] == pytest.approx(gym_env["steps"])
    assert gym_env["vehicle_seconds_per_s"] <= 26 * 0.1 * gym_env["env_steps_per_s"] + 1e-6
    widest = result["results"][-1]
    for name in ("vector_env", "sb3_vec_env"):
        vector = result[name]
        if vector is None:
            assert name == "sb3_vec_env"  # without Stable-Baselines3
            continue
        assert set(vector) == {"envs", "env_steps_per_s", "steps", "wall_s", "share_of_world"}
        assert vector["envs"] == 2 and vector["steps"] >= 10
        env_steps = vector["env_steps_per_s"] * vector["wall_s"]
        assert 0 < env_steps <= vector["envs"] * vector["steps"] + 1e-6
        assert vector["share_of_world"] == pytest.approx(
            vector["env_steps_per_s"] / widest["world_steps_per_s"]
        )
    if result["highway_env"] is not None:
        best = max(r["vehicle_seconds_per_s"] for r in result["results"])
        speedup = result["speedup_vs_highway_env"]
        assert speedup["batched"] == pytest.approx(
            best / result["highway_env"]["vehicle_seconds_per_s"]
        )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "--episodes", "0"], "positive integer"),
        (["simulate", "--action-noise", "1.5"], "probability"),
        (["simulate", "--ego", "autopilot"], "invalid choice"),
        (["bench", "sim", "--worlds", "4,x"], "comma-separated"),
        (["render", "--fps", "-1"], "positive number"),
        # Issue 33, class 1: far more threads than CPUs made the thread pools abort or crash.
        (["eval", "--planner", "oracle", "--dataset", "test", "--threads", "100000"], "at most"),
        (["train", "--model", "mlp", "--threads", "999"], "the CPUs this process may use"),
    ],
)
def test_bad_flags_are_rejected(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_library_errors_become_clear_messages(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "map.json"
    bad.write_text("{not json")
    assert main(["simulate", "--episodes", "1", "--map", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "map.json" in err and "not valid JSON" in err
    out = tmp_path / "missing-dir" / "x.json"
    assert main(["simulate", "--episodes", "1", "--json", str(out), "--agents", "0"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_eval_on_a_suite_by_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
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
    suite = tmp_path / "suite"
    build_suite(suite, seed=2, network=builtin_map(), sizes=sizes)
    out, records = tmp_path / "r.json", tmp_path / "r.csv"
    argv = [
        "eval",
        "--planner",
        "oracle",
        "--dataset",
        "test",
        "--datasets-dir",
        str(suite),
        "--trials",
        "2",
        "--action-noise",
        "0.1",
        "--json",
        str(out),
        "--records",
        str(records),
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "time-to-finish" in text and "oracle on test" in text
    result = json.loads(out.read_text())
    assert result["dataset"] == "test" and result["trials"] == 2 and result["episodes"] == 8
    assert {"mean", "std", "interval"} == set(result["collision"])
    assert "95 % interval over episodes" in text
    assert len(records.read_text().splitlines()) == 1 + 16
    assert result["tie_break"] == "uniform"
    capsys.readouterr()
    assert main([*argv[:-4], "--json", "-"]) == 0  # only the JSON on stdout
    assert json.loads(capsys.readouterr().out) == result
    # A data-set file can be given by path too.
    path = suite / "test-interaction.json.gz"
    assert main(["eval", "--planner", "car-follower", "--dataset", str(path), "--trials", "1"]) == 0
    # The authors' tie-break: the ego ranks before nearly every agent; recorded in the result.
    tie = [*argv[:-4], "--tie-break", "original", "--json", str(out)]
    assert main(tie) == 0
    assert "tie-break original" in capsys.readouterr().out
    assert json.loads(out.read_text())["tie_break"] == "original"
    with pytest.raises(SystemExit):
        main([*argv[:-4], "--tie-break", "ego-last"])


def test_eval_without_a_suite_says_how_to_build_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["eval", "--planner", "oracle", "--dataset", "test", "--datasets-dir", str(tmp_path)]
    assert main(argv) == 2
    assert "midas datasets build" in capsys.readouterr().err


def test_bench_train_prints_one_json_object(capsys: pytest.CaptureFixture[str]) -> None:
    """One row per requested model and variant (eager and optimized; --no-compile leaves out the
    compiled one), each with the documented fields, at the requested batch and threads."""
    argv = [
        "bench",
        "train",
        "--json",
        "--models",
        "mlp,deepset",
        "--batch",
        "8",
        "--repeats",
        "1",
        "--no-compile",
        "--threads",
        "1",
    ]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {"results", "gemm_peak_gflops", "threads", "transitions"}
    assert result["threads"] == 1 and result["transitions"] > 8
    assert [(r["model"], r["variant"]) for r in result["results"]] == [
        ("mlp", "eager"),
        ("mlp", "optimized"),
        ("deepset", "eager"),
        ("deepset", "optimized"),
    ]
    fields = {"model", "batch", "variant", "rows", "ms_per_update", "gflops_per_s"}
    for r in result["results"]:
        assert set(r) == fields | {"gflop_per_update"} and r["batch"] == 8
        # Eager pads every batch to all 26 rows; ours only to the largest present row count.
        assert r["rows"] == 26 if r["variant"] == "eager" else 1 <= r["rows"] <= 26
        assert r["gflops_per_s"] == pytest.approx(
            r["gflop_per_update"] / (r["ms_per_update"] / 1e3)
        )
    with pytest.raises(SystemExit):
        main(["bench", "train", "--models", "resnet"])


def test_outputs_are_checked_before_the_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 13: a directory, a missing or read-only place, or a wrong extension is refused
    before anything runs; a run name cannot leave --out."""
    for argv, message in (
        (["simulate", "--episodes", "1", "--json", str(tmp_path)], "is a directory"),
        (
            ["simulate", "--episodes", "1", "--json", str(tmp_path / "no" / "x.json")],
            "does not exist",
        ),
        (["render", "--out", str(tmp_path / "episode.png")], "writes .gif files"),
        (
            ["train", "--model", "mlp", "--name", "../../escape", "--out", str(tmp_path)],
            "one directory name",
        ),
        (
            ["train", "--model", "mlp", "--name", ".hidden", "--out", str(tmp_path)],
            "one directory name",
        ),
    ):
        assert main(argv) == 2, argv
        assert message in capsys.readouterr().err, argv
    assert list(tmp_path.iterdir()) == []
    readonly = tmp_path / "readonly"
    readonly.mkdir()
    readonly.chmod(0o500)
    try:
        if not os.access(readonly, os.W_OK):  # root may write anywhere
            assert main(["simulate", "--episodes", "1", "--json", str(readonly / "x.json")]) == 2
            assert "not writable" in capsys.readouterr().err
    finally:
        readonly.chmod(0o700)


def test_datasets_build_never_replaces_another_suite_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    suite = tmp_path / "suite"
    suite.mkdir()
    manifest = suite / "manifest.json"
    manifest.write_text(json.dumps({"format": "midas-suite", "seed": 7, "map": "neighborhood"}))
    before = manifest.read_bytes()
    assert main(["datasets", "build", "--seed", "0", "--out", str(suite)]) == 2
    err = capsys.readouterr().err
    assert "holds a suite of seed 7" in err and "--force" in err
    assert manifest.read_bytes() == before and sorted(p.name for p in suite.iterdir()) == [
        "manifest.json"
    ]
    # An unreadable manifest is something there, of unknown seed: refused too.
    manifest.write_text("{not json")
    assert main(["datasets", "build", "--out", str(suite)]) == 2
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    assert main(["datasets", "build", "--out", str(a_file)]) == 2
    assert "not a directory" in capsys.readouterr().err


def test_an_output_even_root_cannot_write_or_of_the_wrong_kind_is_refused_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 13: the output's directory is tried by creating a file there (root passes
    ``os.access`` on /proc and on read-only file systems), and --json / --records name the
    format they write; each is refused before the work, with exit code 2."""
    cases = [
        (["simulate", "--episodes", "1", "--json", str(tmp_path / "s.txt")], "writes .json"),
        (["policies", "export", str(tmp_path), "--out", str(tmp_path / "f")], "not a directory"),
    ]
    (tmp_path / "f").write_text("x")
    if Path("/proc/self").is_dir():  # a place no one may create a file in
        cases.append((["simulate", "--episodes", "1", "--json", "/proc/x.json"], "not writable"))
    for argv, message in cases:
        assert main(argv) == 2, argv
        assert message in capsys.readouterr().err, argv
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]


def test_an_output_never_replaces_an_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 33, class 0: an output argument naming a file another argument reads (the data
    set, the map, the checkpoint; a link to it too) is refused before any work, the file kept."""
    data = tmp_path / "episodes.json"
    data.write_text('{"format": "midas-episodes"}')
    mapfile = tmp_path / "map.json"
    mapfile.write_text("{}")
    weights = tmp_path / "policy.json"
    weights.write_text("{}")
    link = tmp_path / "link.json"
    link.symlink_to(data)
    oracle = ["eval", "--planner", "oracle", "--dataset", str(data)]
    cases = [
        ([*oracle, "--json", str(data)], "--json", "--dataset"),
        ([*oracle, "--json", str(link)], "--json", "--dataset"),
        ([*oracle, "--records", str(data)], "--records", "--dataset"),
        (["simulate", "--map", str(mapfile), "--json", str(mapfile)], "--json", "--map"),
        (
            [
                "eval",
                "--planner",
                f"checkpoint:{weights}",
                "--dataset",
                "test",
                "--json",
                str(weights),
            ],
            "--json",
            "--planner",
        ),
    ]
    suite = tmp_path / "suite"  # a suite's manifest is read too, beside its data set
    suite.mkdir()
    manifest = suite / "manifest.json"
    manifest.write_text("{}")
    suite_eval = ["eval", "--planner", "oracle", "--dataset", "test", "--datasets-dir", str(suite)]
    cases.append(([*suite_eval, "--json", str(manifest)], "--json", "--datasets-dir"))
    before = {p: p.read_bytes() for p in (data, mapfile, weights, manifest)}
    for argv, output, source in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert f"{output} " in err and f"is also what {source} reads" in err, (argv, err)
    assert {p: p.read_bytes() for p in before} == before


def test_datasets_build_never_replaces_files_it_did_not_write(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 33, class 0: a directory without a suite manifest but with a file of a suite's
    name (the user's own ``test.json.gz``) is refused without --force, the file kept."""
    mine = tmp_path / "test.json.gz"
    mine.write_bytes(b"my own data")
    assert main(["datasets", "build", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "holds test.json.gz but no suite manifest" in err and "--force" in err
    assert mine.read_bytes() == b"my own data"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["test.json.gz"]


def test_lax_training_settings_and_empty_card_directories_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 33, class 5: settings under which a run trains nothing, or another model than its
    name says, and a table over no cards, are refused (before: exit 0)."""
    train = ["train", "--model", "mlp", "--preset", "smoke", "--out", str(tmp_path / "runs")]
    for setting, message in (
        ('model="deepset"', "--set model: set by a flag of its own"),
        ("seed=3", "--set seed: set by a flag of its own"),
        ("buffer_size=1", "batch_size (16) must be at most buffer_size (1)"),
        ("learning_starts=1000000000", "the run would end before its first update"),
        ("tau=0", "tau must lie in (0, 1]: at 0 the lagged network never moves"),
        ("n_step=100000", "n_step must be at most 200"),  # it hung
    ):
        assert main([*train, "--set", setting]) == 2, setting
        err = capsys.readouterr().err
        assert message in err, (setting, err)
    assert not (tmp_path / "runs").exists()
    a_file = tmp_path / "f"
    a_file.write_text("x")
    for directory, message in (
        (tmp_path / "missing", "not a directory of model cards"),
        (a_file, "not a directory of model cards"),
        (tmp_path, "holds no model card"),
    ):
        assert main(["policies", "table", "--dir", str(directory)]) == 2
        assert message in capsys.readouterr().err


def test_two_runs_of_one_policy_are_not_exported_over_each_other(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 33, class 0: two runs of one model and seed would be written to the same policy
    files, the second replacing the first; refused before any work."""
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "run.json").write_text('{"config": {"model": "mlp", "seed": 0}}')
    runs = [str(tmp_path / "a"), str(tmp_path / "b")]
    assert main(["policies", "export", *runs, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "are both runs of mlp seed 0" in err and "the second replacing the first" in err, err
    assert not (tmp_path / "out").exists()


def test_an_export_keeps_files_of_a_policy_name_that_are_not_that_policy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 33, class 0: ``policies export`` replaces a policy's files only where they are
    that policy (its model card); a user's file of the name is refused before any work."""
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "run.json").write_text('{"config": {"model": "mlp", "seed": 0}}')
    out = tmp_path / "out"
    out.mkdir()
    argv = ["policies", "export", str(tmp_path / "run"), "--out", str(out)]
    for name, message in (
        ("mlp-seed0.json", "mlp-seed0.json: exists and is not the model card of mlp seed 0"),
        ("mlp-seed0.pt", "mlp-seed0.pt: exists without its model card mlp-seed0.json"),
    ):
        (out / name).write_text("the user's own")
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and "--force" in err and len(err.strip().splitlines()) == 1, err
        assert (out / name).read_text() == "the user's own"
        (out / name).unlink()
    (out / "mlp-seed0.json").write_text("the user's own")
    assert main([*argv, "--force"]) == 2  # past the check: the stub run does not export
    assert "not the model card" not in capsys.readouterr().err


def test_training_sizes_the_machine_cannot_hold_are_refused_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.learn.scenes import write_alone_suite

    suite = write_alone_suite(tmp_path / "suite")
    train = ["train", "--model", "mlp", "--preset", "smoke", "--out", str(tmp_path / "runs")]
    train += ["--datasets-dir", str(suite)]
    for setting in ("num_worlds=100000000", "buffer_size=1000000000000"):
        assert main([*train, "--set", setting]) == 2, setting
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "GiB, more than this machine's" in err[0], err
    # Before the data sets are read: a missing suite is not what is reported.
    missing = ["--datasets-dir", str(tmp_path / "no-suite")]
    assert main([*train, *missing, "--set", "buffer_size=1000000000000"]) == 2
    assert "needs 6," in capsys.readouterr().err  # 6,076,879.8 GiB
    # Episode runs, before any is drawn: no hang, no traceback (on a machine of 16 GiB, 8 free).
    monkeypatch.setattr("midas.validate.memory_bytes", lambda: (16 << 30, 8 << 30))
    for argv, what in (
        (["simulate", "--episodes", "1000000000000"], "1,000,000,000,000 generic episodes needs"),
        (
            ["eval", "--planner", "oracle", "--dataset", "validation", "--datasets-dir", str(suite),
             "--trials", "1000000"],
            "12,000,000 episode runs (1,000,000 trials of 12 episodes) needs",
        ),
    ):  # fmt: skip
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and what in err[0] and "more than this machine's" in err[0], err


def test_python_dash_m_midas_and_card_reading_without_torch(tmp_path: Path) -> None:
    """``python -m midas`` is the console script; listing and tabling the cards loads no torch
    (their refusals come at once, issue 33)."""
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", "midas", "--version"], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0 and done.stdout.startswith("midas "), done
    probe = (
        "import sys; from midas.cli import main; "
        f"codes = [main(['policies', 'list']), main(['policies', 'table', '--dir', {str(tmp_path)!r}])]; "
        "print(codes, 'torch' in sys.modules)"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=False
    )
    assert done.stdout.strip().splitlines()[-1] == "[0, 2] False", (done.stdout, done.stderr)


def test_version_is_the_package_metadata(capsys: pytest.CaptureFixture[str]) -> None:
    from importlib import metadata

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"midas {metadata.version('midas')}"


def test_help_is_plain_text_without_markup(capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 32: the help showed the docstrings' reST backticks."""
    for argv in (["--help"], ["eval", "--help"], ["map", "show", "--help"], ["train", "--help"]):
        with pytest.raises(SystemExit):
            main(argv)
        out = capsys.readouterr().out
        assert "usage: midas" in out and "`" not in out, argv


def test_long_commands_show_progress_on_a_terminal_only(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["simulate", "--episodes", "5", "--worlds", "2", "--agents", "1"]
    assert main(argv) == 0
    assert "episodes" not in capsys.readouterr().err  # not a terminal: no bar
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "/5 [" in err and "episodes/s" in err
    assert main([*argv, "--quiet"]) == 0
    assert "episodes" not in capsys.readouterr().err


def test_ctrl_c_ends_a_command_without_touching_its_outputs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import midas.evaluate.runner as runner

    out = tmp_path / "summary.json"
    out.write_text('{"earlier": true}\n')

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "rollout", interrupted)
    assert main(["simulate", "--episodes", "3", "--json", str(out), "--force"]) == 130
    assert "midas simulate: interrupted" in capsys.readouterr().err
    assert out.read_text() == '{"earlier": true}\n'


def test_compile_fills_the_kernel_cache(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compile"]) == 0
    assert "kernels compiled or loaded in" in capsys.readouterr().out
