"""The standard suite: reproducible, disjoint, validated, loadable by name; the training mix."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from midas.cli import main
from midas.errors import ConfigError, DatasetError
from midas.names import SUITE_NAMES
from midas.roads import builtin_map
from midas.scenarios import suite
from midas.scenarios.generic import GenericEpisodes
from midas.scenarios.suite import (
    SuiteSizes,
    TrainingMix,
    _stratified_split,
    build_suite,
    build_suite_datasets,
    load_suite_dataset,
)

NET = builtin_map()
SMALL = SuiteSizes(
    collision_per_count=3,
    interaction_test=12,
    generic_test=6,
    interaction_in_test=6,
    generic_validation=4,
    fleet_validation_per_count=1,
    fleet_test_per_count=2,
    interaction_counts={
        (1, "essential"): 6,
        (1, "basic"): 8,
        (2, "essential"): 6,
        (2, "basic"): 8,
        (3, "essential"): 3,
        (3, "basic"): 8,
    },
    validation_counts={(1, "essential"): 2, (2, "basic"): 2, (3, "basic"): 4},
)


@pytest.fixture(scope="module")
def suite_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("suite")
    build_suite(out, seed=11, network=NET, sizes=SMALL)
    return out


def test_files_counts_and_manifest(suite_dir: Path) -> None:
    manifest = json.loads((suite_dir / "manifest.json").read_text())
    assert set(manifest["datasets"]) == set(SUITE_NAMES)
    assert manifest["seed"] == 11 and manifest["map_hash"] == NET.content_hash()
    assert {"midas", "numpy", "numba"} <= set(manifest["versions"])
    counts = {name: e["episodes"] for name, e in manifest["datasets"].items()}
    assert counts == {
        "train-collision": 15,
        "train-interaction": 39 - 12,
        "validation": 4 + 8,
        "test": 6 + 6,
        "test-interaction": 12,
        "fleet-validation": 4,
        "fleet-test": 8,
    }
    assert manifest["datasets"]["test"]["kinds"] == {"generic": 6, "interaction": 6}
    for name in SUITE_NAMES:
        ds = load_suite_dataset(name, NET, suite_dir)
        assert ds.name == name
        assert ds.content_hash() == manifest["datasets"][name]["content_hash"]


def test_same_seed_same_bytes(suite_dir: Path, tmp_path: Path) -> None:
    build_suite(tmp_path, seed=11, network=NET, sizes=SMALL)
    for f in suite_dir.iterdir():
        assert (tmp_path / f.name).read_bytes() == f.read_bytes(), f.name


def test_splits_are_disjoint(suite_dir: Path) -> None:
    ds = {name: load_suite_dataset(name, NET, suite_dir) for name in SUITE_NAMES}

    def keys(name: str) -> set[str]:
        return {json.dumps(e.spec.to_dict(), sort_keys=True) for e in ds[name].episodes}

    assert not keys("validation") & keys("test")
    assert not keys("validation") & keys("test-interaction")
    assert not keys("train-interaction") & keys("test-interaction")
    assert not keys("train-interaction") & keys("validation")
    assert not keys("fleet-validation") & keys("fleet-test")
    interaction_in_test = {
        json.dumps(e.spec.to_dict(), sort_keys=True)
        for e in ds["test"].episodes
        if e.kind == "interaction"
    }
    assert interaction_in_test <= keys("test-interaction")


def test_stratified_split_keeps_proportions() -> None:
    keys = ["a"] * 60 + ["b"] * 30 + ["c"] * 10
    train, test = _stratified_split(keys, 20, np.random.default_rng(0))
    assert len(test) == 20 and len(train) == 80 and not set(train) & set(test)
    assert sorted(keys[i] for i in test).count("a") == 12
    assert sorted(keys[i] for i in test).count("c") == 2


def test_missing_suite_and_tampered_files(suite_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="midas datasets build"):
        load_suite_dataset("test", NET, tmp_path)
    copy = tmp_path / "copy"
    copy.mkdir()
    for f in suite_dir.iterdir():
        (copy / f.name).write_bytes(f.read_bytes())
    original = json.loads((copy / "manifest.json").read_text())
    # Issue 33, class 5: the manifest's file hash and episode count are checked too.
    for field, value, message in (
        ("content_hash", "0" * 64, "its content hash does not match"),
        ("file_sha256", "0" * 64, "its SHA-256 does not match"),
        ("episodes", 7, "12 episodes, .*manifest.json says 7"),
    ):
        manifest = json.loads(json.dumps(original))
        manifest["datasets"]["test"][field] = value
        (copy / "manifest.json").write_text(json.dumps(manifest))
        with pytest.raises(DatasetError, match=message):
            load_suite_dataset("test", NET, copy)


def test_an_earlier_suite_gains_the_fleet_sets(
    suite_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A suite of an earlier release (no fleet data sets) refuses them by name, and a rebuild
    of its seed adds them without --force, the other files byte for byte as they were."""
    old = tmp_path / "old"
    old.mkdir()
    manifest = json.loads((suite_dir / "manifest.json").read_text())
    for name in ("fleet-validation", "fleet-test"):
        del manifest["datasets"][name]
    for f in suite_dir.iterdir():
        if not f.name.startswith("fleet-"):
            (old / f.name).write_bytes(f.read_bytes())
    (old / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match=r"has no data set 'fleet-test' .*midas datasets build"):
        load_suite_dataset("fleet-test", NET, old)
    before = {f.name: f.read_bytes() for f in old.iterdir() if f.name != "manifest.json"}
    small = build_suite_datasets(NET, 11, sizes=SMALL)
    monkeypatch.setattr(suite, "build_suite_datasets", lambda *args, **kwargs: small)
    assert main(["datasets", "build", "--seed", "11", "--out", str(old), "--quiet"]) == 0
    for name, data in before.items():
        assert (old / name).read_bytes() == data, name
    assert (
        load_suite_dataset("fleet-test", NET, old).content_hash()
        == load_suite_dataset("fleet-test", NET, suite_dir).content_hash()
    )


def test_training_mix_fractions(suite_dir: Path) -> None:
    mix = TrainingMix(
        GenericEpisodes(NET),
        load_suite_dataset("train-collision", NET, suite_dir),
        load_suite_dataset("train-interaction", NET, suite_dir),
    )
    # One set per agent count, in increasing order, each all of that count's episodes.
    assert [{len(e.agents) for e in s} for s in mix.collision_sets] == [{5}, {10}, {15}, {20}, {25}]
    assert [len(s) for s in mix.collision_sets] == [
        sum(
            1
            for e in load_suite_dataset("train-collision", NET, suite_dir).specs
            if len(e.agents) == n
        )
        for n in (5, 10, 15, 20, 25)
    ]
    rng = np.random.default_rng(0)
    kinds = [mix.draw(rng)[0] for _ in range(2000)]
    assert abs(kinds.count("generic") / 2000 - 0.25) < 0.03
    assert abs(kinds.count("collision") / 2000 - 0.25) < 0.03
    assert abs(kinds.count("interaction") / 2000 - 0.5) < 0.03
    rng_a, rng_b = np.random.default_rng(4), np.random.default_rng(4)
    assert [mix.draw(rng_a)[1] for _ in range(20)] == [mix.draw(rng_b)[1] for _ in range(20)]
    with pytest.raises(ConfigError, match="sum to 1"):
        TrainingMix(
            GenericEpisodes(NET),
            mix_collision(suite_dir),
            mix_interaction(suite_dir),
            (0.5, 0.5, 0.5),
        )


def mix_collision(suite_dir: Path):  # type: ignore[no-untyped-def]
    return load_suite_dataset("train-collision", NET, suite_dir)


def mix_interaction(suite_dir: Path):  # type: ignore[no-untyped-def]
    return load_suite_dataset("train-interaction", NET, suite_dir)


def test_a_manifest_of_another_format_or_version_is_refused(
    suite_dir: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "copy"
    copy.mkdir()
    for f in suite_dir.iterdir():
        (copy / f.name).write_bytes(f.read_bytes())
    manifest = json.loads((copy / "manifest.json").read_text())
    for change, message in (
        ({"version": True}, "version True"),
        ({"version": 2}, "version 2"),
        ({"format": "something-else"}, "not a suite manifest"),
    ):
        (copy / "manifest.json").write_text(json.dumps(manifest | change))
        with pytest.raises(DatasetError, match=message):
            load_suite_dataset("test", NET, copy)
    escape = json.loads(json.dumps(manifest))
    escape["datasets"]["test"]["file"] = "../test.json.gz"
    (copy / "manifest.json").write_text(json.dumps(escape))
    with pytest.raises(DatasetError, match="not a file name") as refused:
        load_suite_dataset("test", NET, copy)
    # One message naming the manifest once (it was wrapped in "malformed manifest (…)" again).
    assert str(refused.value).count("manifest.json") == 1, str(refused.value)
    del escape["datasets"]["test"]["file"]
    (copy / "manifest.json").write_text(json.dumps(escape))
    with pytest.raises(DatasetError, match=r"malformed manifest \(no field 'file'\)"):
        load_suite_dataset("test", NET, copy)
    with pytest.raises(DatasetError, match="neither a suite data set"):
        load_suite_dataset("tset", NET, copy)
