"""``midas reproduce`` end to end on a tiny suite with the smoke budget: every table and figure
written, the numbers finite, the page's links all there, a rerun served by the cache."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

from midas.cli import main
from midas.errors import ConfigError
from midas.names import MODELS
from midas.reproduce.command import reproduce

TABLES = (
    "table1-noise-0",
    "table1-noise-0.1",
    "tie-break",
    "per-intersection",
    "noise-sweep",
    "driver-type",
    "influence",
    "agreement",
)
FIGURES = (
    "fig3-boxplots",
    "fig4-boxplots-noise",
    "noise-sweep",
    "fig8-driver-type",
    "fig5-6-influence",
    "fig7-interactive",
    "fig7-episodes",
    "a1-reward-by-agents",
    "fig1-map",
    "b1-interaction-settings",
    "training-curves",
)
#: The page's tables and figures, in order.
PAGE = (
    "claims",
    "fig1-map",
    "table1-noise-0",
    "table1-noise-0.1",
    "fig3-boxplots",
    "fig4-boxplots-noise",
    "tie-break",
    "noise-sweep",
    "noise-sweep",
    "driver-type",
    "fig8-driver-type",
    "per-intersection",
    "influence",
    "fig5-6-influence",
    "a1-reward-by-agents",
    "agreement",
    "fig7-interactive",
    "fig7-episodes",
    "b1-interaction-settings",
    "training-curves",
)
SHIFTS = (-20, -10, 0, 10, 20)  # one per region of the influence figure, and later arrivals


@pytest.fixture(scope="module")
def tiny_suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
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
    out = tmp_path_factory.mktemp("suite")
    build_suite(out, seed=2, network=builtin_map(), sizes=sizes)
    return out


def _numbers(value: Any) -> list[float]:
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    if isinstance(value, list):
        return [x for v in value for x in _numbers(v)]
    return [float(value)] if isinstance(value, int | float) and not isinstance(value, bool) else []


def test_smoke_budget_end_to_end(tmp_path: Path, tiny_suite: Path) -> None:
    out = tmp_path / "results"
    report_dir, report = reproduce(
        out,
        budget="smoke",
        datasets_dir=str(tiny_suite),
        workers=2,
        progress=False,
        influence_shifts=SHIFTS,
        argv=["reproduce", "--budget", "smoke"],
    )
    assert report.failures == {}
    assert report_dir == out
    for name in TABLES:
        assert (out / f"{name}.csv").stat().st_size > 0, name
        assert (out / f"{name}.md").read_text().count("\n") >= 3, name
    for name in FIGURES:
        for ext in ("png", "svg"):
            assert (out / f"{name}.{ext}").stat().st_size > 1000, (name, ext)
    record = json.loads((out / "results.json").read_text())
    results = record["results"]
    # Every planner is in Table 1, learned rows over their (one) seed; all its numbers finite.
    assert list(results["table1"]) == ["oracle", "car-follower", *MODELS]
    for rows in results["table1"].values():
        for role in ("test", "test-interaction"):
            assert all(math.isfinite(x) for x in _numbers(rows["noise=0"][role]))
            assert all(math.isfinite(x) for x in _numbers(rows["noise=0.1"][role]))
            for metric in ("time_to_finish", "collision", "timeout", "success"):
                entry = rows["noise=0"][role][metric]
                low, high = entry["interval"]
                assert low - 1e-6 <= entry["mean"] <= high + 1e-6, (role, metric)
    assert "] | " in (out / "table1-noise-0.md").read_text()  # the intervals are in the table
    # The claims: a row for each, its verdict one of three, first on the page.
    ids = [c["id"] for c in results["claims"]]
    assert {"table1-collision-test", "noise-unchanged-test", "driver-type-safest"} <= set(ids)
    assert {"intersection-safest-t-intersection", "driver-type-flat-timeout"} <= set(ids)
    assert {"influence-ambiguous", "influence-agent-first", "influence-site-clear"} <= set(ids)
    assert {"agreement-interactive", "reward-by-density"} <= set(ids)
    assert all(
        c["verdict"] in ("holds", "does not hold", "not resolved") for c in results["claims"]
    )
    assert (out / "claims.csv").read_text().count("\n") == 1 + len(ids)
    for section in ("noise_sweep", "driver_type", "tie_break", "per_intersection"):
        assert results[section] and all(math.isfinite(x) for x in _numbers(results[section]))
    for name, protocols in results["influence"].items():
        assert list(protocols) == ["window", "all steps"], name
        for entry in protocols.values():
            for region in entry["regions"].values():
                low, high = region["interval"]
                assert low - 1e-9 <= region["mean"] <= high + 1e-9, name
            assert entry["precedes_s"] == [2.0, 1.0, 0.0, -1.0, -2.0][::-1]
    assert set(results["agreement"]) == set(MODELS)
    # Experiment 4's typical episodes: drawn from frames, which stay out of results.json.
    assert "illustration_frames" not in results
    drawn = results["typical_episodes"]["midas"]
    assert drawn and {ep["role"] for ep in drawn} <= {"car-following", "left-turn"}
    for ep in drawn:
        assert len(ep["frame_steps"]) == 6 and set(ep["frame_steps"]) <= set(ep["t"])
    provenance = record["provenance"]
    assert provenance["command"] == "midas reproduce --budget smoke"
    assert set(provenance["dataset_hashes"]) >= {"test", "test-interaction", "validation"}
    assert provenance["jobs_failed"] == {}
    assert provenance["policy_source"] == "trained: smoke"
    assert provenance["training_curves_source"].startswith("recomputed from the runs' logs")
    assert provenance["backend"] in ("local", "ray") and "ray" in provenance["versions"]
    assert set(provenance["policies"]) == {"oracle", "car-follower", *(f"{m}-0" for m in MODELS)}
    assert all(len(provenance["policies"][f"{m}-0"]["sha256"]) == 64 for m in MODELS)
    # The page: every figure inline, every link to a file that exists, nothing from a network.
    page = (out / "index.html").read_text()
    links = re.findall(r"(?:href|src)=['\"]([^'\"]+)['\"]", page)
    files = [link for link in links if not link.startswith(("data:", "#"))]
    assert files and all((out / link).is_file() for link in files)
    assert not [link for link in links if "://" in link]
    assert page.count("src='data:image/svg+xml;base64,") == len(FIGURES)
    assert page.index("id='claims'") < page.index("<figure")
    # The claims and the map first, then each section's tables and figures (SECTIONS' order).
    assert re.findall(r"<(?:h2|figure) id='([^']+)'", page) == list(PAGE)
    # A rerun: every job from the cache, the same numbers.
    _, again = reproduce(
        out,
        budget="smoke",
        datasets_dir=str(tiny_suite),
        workers=2,
        progress=False,
        influence_shifts=SHIFTS,
    )
    assert sorted(again.cached) == sorted(again.results) and not again.failures
    assert json.loads((out / "results.json").read_text())["results"] == results


def test_reproduce_refuses_bad_input_before_any_work(
    tmp_path: Path, tiny_suite: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["reproduce", "--quiet", "--datasets-dir", str(tiny_suite)]
    blocker = tmp_path / "a-file"
    blocker.write_text("keep me")
    assert main([*base, "--out", str(blocker)]) == 2
    assert "not a directory" in capsys.readouterr().err and blocker.read_text() == "keep me"
    assert main([*base, "--out", str(tmp_path / "o"), "--policies", str(tmp_path / "none")]) == 2
    assert "not a directory of training runs" in capsys.readouterr().err
    empty = tmp_path / "runs"
    empty.mkdir()
    assert main([*base, "--out", str(tmp_path / "o"), "--policies", str(empty)]) == 2
    assert "no finished run" in capsys.readouterr().err
    assert (
        main([*base, "--out", str(tmp_path / "o"), "--budget", "smoke", "--policies", str(empty)])
        == 2
    )
    assert "leave --policies out" in capsys.readouterr().err
    nowhere = tmp_path / "never-made"
    assert (
        main([*base[:2], "--datasets-dir", str(tmp_path / "nosuite"), "--out", str(nowhere)]) == 2
    )
    assert "no suite" in capsys.readouterr().err and not nowhere.exists()
    bad_map = tmp_path / "map.json"
    bad_map.write_text('{"format": "midas-map"}')
    assert main([*base, "--out", str(tmp_path / "o"), "--map", str(bad_map)]) == 2
    assert str(bad_map) in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    # The suite was built on the neighborhood: on another map every job would fail.
    assert main([*base, "--out", str(tmp_path / "o"), "--map", "twin-roundabouts"]) == 2
    assert "was built on map 'neighborhood'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    assert main([*base, "--out", str(tmp_path / "o"), "--ray-address", "127.0.0.1:1"]) == 2
    assert "nothing answers there" in capsys.readouterr().err and not (tmp_path / "o").exists()
    with pytest.raises(SystemExit):
        main([*base, "--budget", "huge"])
    with pytest.raises(SystemExit):
        main([*base, "--workers", "-1"])
    with pytest.raises(SystemExit):
        main([*base, "--backend", "dask"])
    assert "invalid choice: 'dask'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*base, "--on", "train"])
    assert "invalid choice: 'train'" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="--on must be one of test, validation"):
        reproduce(tmp_path / "o", datasets_dir=str(tiny_suite), on="train", progress=False)
    assert not (tmp_path / "o").exists()


def test_the_validation_twin_runs_on_the_validation_set(tiny_suite: Path) -> None:
    from midas.reproduce.pipeline import SPLITS, plan, rule_policies
    from midas.reproduce.tasks import load_block_dataset, run_task
    from midas.roads import builtin_map
    from midas.scenarios.datasets import EPISODE_KINDS
    from midas.sim.config import SimConfig

    network, sim = builtin_map(), SimConfig()
    every = load_block_dataset("validation", network, str(tiny_suite), sim)
    interaction = load_block_dataset("validation:interaction", network, str(tiny_suite), sim)
    assert interaction == [ep for ep in every if ep.kind == "interaction"] and interaction
    with pytest.raises(ConfigError, match="unknown episode kind 'crash'"):
        load_block_dataset("validation:crash", network, str(tiny_suite), sim)
    sets, seed = SPLITS["validation"]
    assert seed != SPLITS["test"][1]  # influence episodes of their own seed
    jobs = plan(rule_policies(), {"validation": "h"}, str(tiny_suite), None, sets, (0,), seed)
    datasets = {b.get("dataset") for j in jobs for b in j.config.get("blocks", [])}
    assert datasets == {None, "validation", "validation:interaction"}  # None: the influence block
    influence = [b for j in jobs for b in j.config.get("blocks", []) if "influence" in b]
    assert influence and {b["influence"] for b in influence} == {seed}
    # the settings job (the rule-based planners have no shadow job)
    assert {j.config.get("dataset") for j in jobs if "dataset" in j.config} == {
        "validation:interaction"
    }
    result = run_task(
        {
            "planner": "oracle",
            "datasets_dir": str(tiny_suite),
            "blocks": [{"name": "test-interaction", "dataset": "validation:interaction"}],
        }
    )
    assert set(result["kind"].tolist()) == {EPISODE_KINDS.index("interaction")}
    assert len(result["outcome"]) == len(interaction)
