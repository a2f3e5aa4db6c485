"""Data-set files: round trip, determinism, and every malformed case."""

from __future__ import annotations

import copy
import gzip
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from midas.errors import DatasetError
from midas.roads import builtin_map
from midas.scenarios.datasets import (
    Dataset,
    EpisodeRecord,
    dataset_from_bytes,
    dataset_to_bytes,
    load_dataset,
    save_dataset,
)
from midas.scenarios.generic import GenericEpisodes

NET = builtin_map()


def _dataset(n: int = 4, seed: int = 0) -> Dataset:
    gen = GenericEpisodes(NET)
    rng = np.random.default_rng(seed)
    records = []
    for k in range(n):
        spec = gen.draw(rng, num_agents=3)
        inter = NET.intersection_of_lane[spec.ego.route[1]]
        records.append(
            EpisodeRecord(f"g-{k}", "generic", spec, inter, NET.intersection(inter).kind)
        )
    return Dataset("tiny", NET.name, NET.content_hash(), seed, tuple(records))


@pytest.mark.parametrize("name", ["d.json", "d.json.gz"])
def test_round_trip(tmp_path: Path, name: str) -> None:
    ds = _dataset()
    path = tmp_path / name
    save_dataset(ds, path)
    loaded = load_dataset(path, NET)
    assert loaded == ds
    assert loaded.content_hash() == ds.content_hash()
    assert [p.name for p in tmp_path.iterdir()] == [name]


def test_same_content_same_bytes() -> None:
    a, b = _dataset(seed=3), _dataset(seed=3)
    assert dataset_to_bytes(a, True) == dataset_to_bytes(b, True)
    assert dataset_to_bytes(a, False) == dataset_to_bytes(b, False)
    assert dataset_to_bytes(a, True) != dataset_to_bytes(_dataset(seed=4), True)


def _doc() -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(dataset_to_bytes(_dataset(), compress=False))
    return doc


def _rehash(doc: dict[str, Any]) -> dict[str, Any]:
    from midas.scenarios.datasets import _episodes_hash

    if "episodes" in doc:
        doc["content_hash"] = _episodes_hash(doc["episodes"])
    return doc


def _edit(change: Any, rehash: bool = True) -> bytes:
    doc = _doc()
    change(doc)
    if rehash:
        _rehash(doc)
    return json.dumps(doc).encode()


def _set(path: list[Any], value: Any) -> Any:
    def change(doc: dict[str, Any]) -> None:
        target = doc
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return change


def _delete(path: list[Any]) -> Any:
    def change(doc: dict[str, Any]) -> None:
        target = doc
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]

    return change


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (_set(["version"], 2), "unsupported data-set version 2"),
        (_set(["format"], "pickle"), "field 'format'"),
        (_delete(["episodes"]), "missing field 'episodes'"),
        (_delete(["episodes", 1, "kind"]), r"episode 1 \('g-1'\): missing field 'kind'"),
        (_set(["episodes", 2, "kind"], "random"), r"episode 2 \('g-2'\): field 'kind'"),
        (_set(["episodes", 0, "setting"], 7), "field 'setting'"),
        (_set(["episodes", 0, "addon"], "no"), "field 'addon' has the wrong type"),
        (_delete(["episodes", 3, "spec", "ego"]), r"'g-3'.*missing field 'ego'"),
        (_set(["episodes", 1, "spec", "ego", "route"], ["Z9"]), r"'g-1'.*route.*'Z9'"),
        (_set(["episodes", 1, "spec", "ego", "beta"], 3.0), r"'g-1'.*ego: field 'beta'"),
        (_set(["episodes", 1, "spec", "agents", 0, "start_s"], -1.0), r"'g-1'.*field 'start_s'"),
        (_set(["episodes", 1, "id"], "g-0"), "ids are not unique"),
        (_set(["map_hash"], "0" * 64), "made for map"),
    ],
)
def test_malformed_files_name_file_record_and_field(
    tmp_path: Path, change: Any, message: str
) -> None:
    path = tmp_path / "bad.json"
    path.write_bytes(_edit(change))
    with pytest.raises(DatasetError, match=message) as info:
        load_dataset(path, NET)
    assert "bad.json" in str(info.value)


def test_edited_content_fails_the_hash(tmp_path: Path) -> None:
    path = tmp_path / "edited.json"
    path.write_bytes(_edit(_set(["episodes", 0, "spec", "ego", "beta"], 0.123), rehash=False))
    with pytest.raises(DatasetError, match="content hash mismatch"):
        load_dataset(path, NET)


def test_corrupt_and_truncated_files(tmp_path: Path) -> None:
    data = dataset_to_bytes(_dataset(), compress=True)
    truncated = tmp_path / "t.json.gz"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match=r"t\.json\.gz: corrupt or truncated"):
        load_dataset(truncated, NET)
    plain = dataset_to_bytes(_dataset(), compress=False)
    cut = tmp_path / "cut.json"
    cut.write_bytes(plain[:-10])
    with pytest.raises(DatasetError, match=r"cut\.json: not valid JSON"):
        load_dataset(cut, NET)
    garbage = tmp_path / "g.json.gz"
    garbage.write_bytes(gzip.compress(b"\xff\x00\x01"))
    with pytest.raises(DatasetError, match=r"g\.json\.gz: not valid JSON"):
        load_dataset(garbage, NET)
    with pytest.raises(DatasetError, match="cannot read"):
        load_dataset(tmp_path / "missing.json", NET)


def test_a_failed_save_keeps_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "d.json"
    save_dataset(_dataset(seed=1), path)
    before = path.read_bytes()
    import midas.io

    def broken(*args: Any, **kwargs: Any) -> None:
        raise OSError("disk full")

    with monkeypatch.context() as m:
        m.setattr(midas.io.os, "replace", broken)
        with pytest.raises(DatasetError, match="disk full"):
            save_dataset(_dataset(seed=2), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["d.json"]
    with pytest.raises(DatasetError, match="does not exist"):
        save_dataset(_dataset(), tmp_path / "nowhere" / "d.json")


def test_from_bytes_accepts_both_encodings() -> None:
    ds = _dataset()
    assert dataset_from_bytes(dataset_to_bytes(ds, True), NET) == ds
    assert dataset_from_bytes(copy.copy(dataset_to_bytes(ds, False)), NET) == ds


def test_the_original_tie_break_ranks_the_ego_as_the_authors_did() -> None:
    """``original``: the ego outranks min(n, max(P − 1, 0)) of its n agents, those with the
    largest ids, for a pseudo-id P uniform in 0 … 25 drawn from the episode's seed; ``uniform``
    leaves the episode alone."""
    from midas.errors import ConfigError
    from midas.scenarios.datasets import with_tie_break
    from midas.scenarios.generic import GenericEpisodes
    from midas.sim import SimConfig

    net = builtin_map()
    gen = GenericEpisodes(net)
    rng = np.random.default_rng(2)
    outranked_all = []
    for n in (1, 3, 12, 25):
        for _ in range(10):
            spec = gen.draw(rng, num_agents=n)
            assert with_tie_break(spec, "uniform") is spec
            ranked = with_tie_break(spec, "original")
            assert ranked.agents == spec.agents and ranked.seed == spec.seed
            ranked.validate(net, SimConfig())
            pseudo_id = int(np.random.default_rng([spec.seed, 0x71E]).integers(0, 26))
            outranked = [a.agent_id for a in spec.agents if ranked.ego_priority < a.agent_id]
            assert len(outranked) == min(n, max(pseudo_id - 1, 0))
            assert sorted(outranked) == list(range(n - len(outranked) + 1, n + 1))
            assert with_tie_break(spec, "original") == ranked  # deterministic
            outranked_all.append(len(outranked) / n)
    # In sparse episodes the ego nearly always has priority.
    assert np.mean(outranked_all[:10]) >= 0.8
    with pytest.raises(ConfigError, match="tie-break"):
        with_tie_break(spec, "ego-last")


def test_labels_and_values_the_map_or_the_world_cannot_hold_are_refused() -> None:
    """Issue 13: an intersection label that contradicts the map or the ego's route (results are
    reported by it), a version that only equals 1 (``true``, ``1.0``), an integer of more digits
    than Python reads, and an agent id beyond the worlds' int32 are refused, naming the field."""
    doc = json.loads(dataset_to_bytes(_dataset(2), compress=False))
    first = doc["episodes"][0]
    inter = NET.intersection(first["intersection"])
    other_kind = next(i for i in NET.intersections if i.kind != inter.kind)
    off_route = next(
        i for i in NET.intersections if not set(i.lanes) & set(first["spec"]["ego"]["route"])
    )

    def refused(edit: Any, message: str, rehash: bool = True) -> None:
        bad = copy.deepcopy(doc)
        edit(bad)
        if rehash:
            from midas.scenarios.datasets import _episodes_hash

            bad["content_hash"] = _episodes_hash(bad["episodes"])
        with pytest.raises(DatasetError, match=message):
            dataset_from_bytes(json.dumps(bad).encode(), NET, source="d.json")

    ep = lambda d: d["episodes"][0]  # noqa: E731
    refused(lambda d: ep(d).update(intersection_kind=other_kind.kind), "'intersection_kind' is")
    refused(lambda d: ep(d).update(intersection="nowhere"), "has no intersection 'nowhere'")
    refused(
        lambda d: ep(d).update(intersection=off_route.id, intersection_kind=off_route.kind),
        "does not cross intersection",
    )
    # The interaction labels go with the kind (generic episodes here).
    refused(lambda d: ep(d).update(setting=2), "describe interaction episodes")
    refused(lambda d: ep(d).update(addon=True), "describe interaction episodes")
    refused(lambda d: ep(d).update(kind="interaction"), "needs its 'setting' and 'variant'")
    refused(lambda d: d.update(version=True), "version True")
    refused(lambda d: d.update(version=1.0), "version 1.0")
    refused(lambda d: ep(d)["spec"]["ego"].update(agent_id=2**31), "agent_id")
    if ep(doc)["spec"]["agents"]:
        refused(lambda d: ep(d)["spec"]["agents"][0].update(agent_id=2**63), "agent_id")
    text = json.dumps(doc).replace('"seed": 0', '"seed": ' + "9" * 5000, 1).encode()
    with pytest.raises(DatasetError, match="not valid JSON"):
        dataset_from_bytes(text, NET, source="d.json")


def test_vehicles_starting_on_top_of_each_other_are_refused(tmp_path: Path) -> None:
    """Issue 33, class 5: an agent on the ego's spot, or agents on one spot, would collide at
    the first step; the file is refused naming the episode and the two vehicles."""
    from dataclasses import replace

    from midas.sim.spec import AgentSpec

    ds = _dataset(3)
    records = list(ds.episodes)
    ego = records[1].spec.ego
    on_ego = AgentSpec(ego.route, ego.start_s + 0.5, 0.0, 99)  # half a metre ahead: touching
    spec = replace(records[1].spec, agents=(*records[1].spec.agents, on_ego))
    records[1] = replace(records[1], spec=spec)
    path = tmp_path / "bad.json"
    save_dataset(replace(ds, episodes=tuple(records)), path)
    with pytest.raises(
        DatasetError, match=r"episode 'g-1': the ego and agent 99 overlap where they start"
    ):
        load_dataset(path, NET)
    apart = AgentSpec(ego.route, ego.start_s + 6.0, 0.0, 99)  # 6 m ahead: a car and a gap
    records[1] = replace(records[1], spec=replace(spec, agents=(*spec.agents[:-1], apart)))
    save_dataset(replace(ds, episodes=tuple(records)), path)
    assert load_dataset(path, NET).episodes[1].spec.agents[-1].start_s == ego.start_s + 6.0
