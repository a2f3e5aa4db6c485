"""Evaluating planners on a data set: trials, options, records, determinism."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.evaluate import EvalOptions, evaluate, rollout
from midas.planners import CarFollower, Oracle
from midas.roads import builtin_map
from midas.scenarios.datasets import Dataset, EpisodeRecord
from midas.scenarios.generic import GenericEpisodes
from midas.sim import SimConfig

NET = builtin_map()


@pytest.fixture(scope="module")
def dataset() -> Dataset:
    gen = GenericEpisodes(NET)
    rng = np.random.default_rng(1)
    records = []
    for k in range(24):
        spec = gen.draw(rng, num_agents=12)
        inter = NET.intersection_of_lane[spec.ego.route[1]]
        records.append(EpisodeRecord(f"e{k}", "generic", spec, inter, NET.intersection(inter).kind))
    return Dataset("mini", NET.name, NET.content_hash(), 1, tuple(records))


def test_result_has_table_one_fields(dataset: Dataset) -> None:
    ev = evaluate(NET, SimConfig(), Oracle(), dataset, EvalOptions(trials=2, num_worlds=8))
    r = ev.result()
    assert r["planner"] == "oracle" and r["dataset"] == "mini" and r["trials"] == 2
    assert r["dataset_hash"] == dataset.content_hash()
    for k in ("time_to_finish", "collision", "timeout", "success"):
        assert set(r[k]) == {"mean", "std", "interval"}
        low, high = r[k]["interval"]
        assert low <= r[k]["mean"] + 1e-9 and r[k]["mean"] <= high + 1e-9
    total = r["collision"]["mean"] + r["timeout"]["mean"] + r["success"]["mean"]
    assert total == pytest.approx(100.0)
    assert set(r["by_intersection"]) <= {"t-intersection", "roundabout", "corner"}
    assert sum(v["episodes"] for v in r["by_intersection"].values()) == 24
    # Without noise the Oracle is deterministic: the trials agree.
    assert r["success"]["std"] == 0.0
    assert len(ev.records) == 48


def test_intervals_resample_episodes_not_trials(dataset: Dataset) -> None:
    from midas.evaluate.stats import bootstrap_mean

    noisy = EvalOptions(trials=3, action_noise=0.3, num_worlds=8)
    ev = evaluate(NET, SimConfig(), CarFollower(), dataset, noisy)
    values = ev.episode_values()
    assert values["episode"] == [ep.id for ep in dataset.episodes]
    outcome = np.array([r["outcome"] for r in ev.records]).reshape(3, 24)
    assert values["collision"] == pytest.approx(100 * (outcome == "collision").mean(axis=0))
    r = ev.result()
    expected = bootstrap_mean(values["success"], values["kind"])
    assert r["success"]["interval"] == [round(expected.low, 4), round(expected.high, 4)]
    assert r["success"]["mean"] == pytest.approx(expected.estimate)
    for kind, row in r["by_intersection"].items():
        at = ev.episode_values(kind)
        assert len(at["success"]) == row["episodes"]
        assert row["success"]["mean"] == pytest.approx(float(np.mean(at["success"])))


def test_records_are_complete_and_consistent(dataset: Dataset) -> None:
    ev = evaluate(NET, SimConfig(), CarFollower(), dataset, EvalOptions(trials=1))
    rows = list(csv.DictReader(io.StringIO(ev.records_csv().decode())))
    assert len(rows) == 24
    for row in rows:
        assert len(row["ego_actions"]) == int(row["length"])
        assert set(row["ego_actions"]) <= {"0", "1"}
        assert row["outcome"] in {"success", "collision", "timeout"}
        assert float(row["min_ttc"]) > 0
        assert int(row["agents_in_range_max"]) >= float(row["agents_in_range_mean"]) >= 0


def test_noise_trials_differ_and_are_reproducible(dataset: Dataset) -> None:
    opts = EvalOptions(trials=3, action_noise=0.3, num_worlds=5)
    a = evaluate(NET, SimConfig(), Oracle(), dataset, opts).records
    b = evaluate(
        NET, SimConfig(), Oracle(), dataset, EvalOptions(trials=3, action_noise=0.3)
    ).records
    assert a == b  # independent of the batch size
    by_trial = [[r["ego_actions"] for r in a if r["trial"] == t] for t in range(3)]
    assert by_trial[0] != by_trial[1]


def test_ego_beta_override_and_exploration(dataset: Dataset) -> None:
    slow = evaluate(NET, SimConfig(), Oracle(), dataset, EvalOptions(trials=1, ego_beta=-1.0))
    fast = evaluate(NET, SimConfig(), Oracle(), dataset, EvalOptions(trials=1, ego_beta=1.0))
    assert slow.result()["time_to_finish"]["mean"] > fast.result()["time_to_finish"]["mean"]
    greedy = rollout(NET, SimConfig(), Oracle(), dataset.specs)
    explore = rollout(NET, SimConfig(), Oracle(), dataset.specs, epsilon=0.5)
    again = rollout(NET, SimConfig(), Oracle(), dataset.specs, num_worlds=3, epsilon=0.5)
    assert not np.array_equal(greedy.ego_actions, explore.ego_actions)
    np.testing.assert_array_equal(explore.ego_actions, again.ego_actions)


def test_bad_options() -> None:
    with pytest.raises(ConfigError, match="trials"):
        EvalOptions(trials=0)
    with pytest.raises(ConfigError, match="ego_beta"):
        EvalOptions(ego_beta=2.0)
    with pytest.raises(ConfigError, match="epsilon"):
        EvalOptions(epsilon=-0.1)
