"""A policy made outside the package in ``midas reproduce --policies``: a Stable-Baselines3 model
trained here joins the experiments under its label, its Table 1 row the one ``midas eval`` gives
on the same data set and trials, its hash in the provenance and in its jobs' cache keys; bad
values refused in one line."""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from midas.cli import main
from midas.envs import ENV_ID
from midas.errors import ConfigError
from midas.reproduce import claims as C
from midas.reproduce.command import reproduce
from midas.reproduce.pipeline import TABLE_SETS, plan, rule_policies
from midas.reproduce.policies import Policy, outside_policy, read_policy_values
from tests.reproduce.test_claims import _run
from tests.reproduce.test_reproduce import SHIFTS, tiny_suite  # noqa: F401  (a fixture)

sb3 = pytest.importorskip("stable_baselines3")


@pytest.fixture
def sb3_zip(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A DQN trained for a few steps on the env, its output biased to stop in about half of the
    states (:func:`tests.envs.test_outside._stop_half_the_time`), saved as ``mine.zip``."""
    from tests.envs.test_outside import _stop_half_the_time

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # SB3's logs
    env: gym.Env[Any, Any] = gym.make(ENV_ID)
    model = sb3.DQN(
        "MultiInputPolicy", env, seed=0, device="cpu", learning_starts=16, buffer_size=200,
        batch_size=16, target_update_interval=16, exploration_final_eps=0.0,
    )  # fmt: skip
    model.learn(total_timesteps=64)
    _stop_half_the_time(model, env)
    path = tmp_path / "mine.zip"
    model.save(path)
    return path


def test_an_sb3_model_gets_its_row_of_table1(
    tmp_path: Path,
    tiny_suite: Path,  # noqa: F811
    sb3_zip: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "results"
    _, report = reproduce(
        out,
        policies=[f"sb3:{sb3_zip}"],
        datasets_dir=str(tiny_suite),
        workers=0,
        progress=False,
        influence_shifts=SHIFTS,
    )
    assert report.failures == {}
    record = json.loads((out / "results.json").read_text())
    results, provenance = record["results"], record["provenance"]
    assert list(results["table1"]) == ["oracle", "car-follower", "mine"]
    assert provenance["policies"]["mine"] == {
        "planner": f"sb3:{sb3_zip.resolve()}",
        "sha256": hashlib.sha256(sb3_zip.read_bytes()).hexdigest(),
    }
    for section in ("table1_epsilon", "noise_sweep", "driver_type", "influence"):
        assert "mine" in results[section], section
    assert "mine" not in results["tie_break"] and "mine" not in results["agreement"]
    assert "| mine | ours (1 trial) |" in (out / "table1-noise-0.md").read_text()
    for role in TABLE_SETS:
        row = results["table1"]["mine"]["noise=0"][role]
        evaluated = tmp_path / f"{role}.json"
        argv = ["eval", "--planner", f"sb3:{sb3_zip}", "--dataset", role, "--trials", "1"]
        assert main([*argv, "--datasets-dir", str(tiny_suite), "--json", str(evaluated)]) == 0
        expected = json.loads(evaluated.read_text())
        for metric in ("success", "collision", "timeout", "time_to_finish"):
            assert row[metric]["mean"] == pytest.approx(expected[metric]["mean"]), (role, metric)
            assert row[metric]["interval"] == expected[metric]["interval"], (role, metric)
    capsys.readouterr()


def test_the_policys_hash_keys_its_jobs(tmp_path: Path) -> None:
    model = tmp_path / "mine.zip"
    model.write_bytes(b"one")
    before = outside_policy(f"sb3:{model}=theirs")
    model.write_bytes(b"two")
    after = outside_policy(f"sb3:{model}=theirs")
    assert before.label == "theirs" and before.outside and not before.rule_based
    assert after.sha256 == hashlib.sha256(b"two").hexdigest() != before.sha256

    def keys(policy: Policy) -> dict[str, str]:
        jobs = plan([*rule_policies(), policy], {"test": "a", "test-interaction": "b"}, "d")
        return {j.name: j.key() for j in jobs if "theirs" in j.name}

    assert (
        keys(before).keys()
        == keys(after).keys()
        == {
            *(f"run/theirs/noise={n:g}" for n in (0, 0.05, 0.1, 0.2, 0.3)),
            "run/theirs/noise=0/epsilon=0.01",
        }
    )
    assert not set(keys(before).values()) & set(keys(after).values())
    module = tmp_path / "policy.py"
    module.write_text("def make(sim):\n    return lambda obs: obs['beta'][:, 0] * 0 + 1\n")
    made = outside_policy(f"python:{module}:make")
    assert made.label == "policy" and made.planner == f"python:{module.resolve()}:make"
    assert made.sha256 == hashlib.sha256(module.read_bytes()).hexdigest()
    by_name = outside_policy("python:json:loads=json-loads")
    assert by_name.planner == "python:json:loads" and len(by_name.sha256) == 64


def test_bad_policy_values_are_refused_in_one_line(
    tmp_path: Path,
    tiny_suite: Path,  # noqa: F811
    capsys: pytest.CaptureFixture[str],
) -> None:
    model = tmp_path / "mine.zip"
    model.write_bytes(b"not a zip")
    other = tmp_path / "other"
    other.mkdir()
    (other / "mine.zip").write_bytes(b"not a zip either")
    for values, message in (
        (["onnx:model.onnx"], "unknown prefix"),
        (["pretrained:midas/2"], "unknown prefix"),
        ([f"sb3:{tmp_path / 'absent.zip'}"], "no such file"),
        ([f"python:{tmp_path / 'absent.py'}:make"], "no such file"),
        (["python:no_such_module_here:make"], "no module 'no_such_module_here'"),
        ([f"sb3:{model}", f"sb3:{other / 'mine.zip'}"], "two policies labelled 'mine'"),
        ([f"sb3:{model}=oracle"], "the label 'oracle' is a planner of the experiments'"),
        ([f"sb3:{model}=midas-0"], "the label 'midas-0' is a planner of the experiments'"),
        ([f"sb3:{model}=a b"], "no such file"),
        ([f"sb3:{model}"], "not a Stable-Baselines3 model"),
    ):
        argv = ["reproduce", "--quiet", "--datasets-dir", str(tiny_suite), "--out"]
        assert main([*argv, str(tmp_path / "o"), "--policies", *values]) == 2, values
        err = capsys.readouterr().err
        assert message in err and err.strip().count("\n") == 0, (values, err)
        assert not (tmp_path / "o").exists()
    with pytest.raises(ConfigError, match="not a directory of training runs"):
        read_policy_values([str(tmp_path / "nowhere")])
    chosen = read_policy_values(["pretrained", f"sb3:{model}=a", f"sb3:{model}=b"])
    assert chosen.pretrained and not chosen.runs_dirs
    assert [p.label for p in chosen.outside] == ["a", "b"]


def test_claims_rank_midas_against_an_outside_policy() -> None:
    rng = np.random.default_rng(0)
    n = 800
    kinds = np.arange(n) % 3
    policies = [Policy("midas", seed, f"pretrained:midas/{seed}") for seed in range(4)]
    policies.append(Policy("mine", None, "sb3:/m.zip", "h", outside=True))
    results = {
        f"run/{p.label}/noise=0": _run(rng.random(n) < (0.01 if p.seed is not None else 0.1), kinds)
        for p in policies
    }
    rows = {r["id"]: r for r in C.claims(policies, results)}
    mine = rows["table1-collision-test-vs-mine"]
    assert mine["verdict"] == "holds" and "MIDAS − mine" in mine["ours"]
    assert mine["claim"] == "MIDAS has fewer collisions than mine on test (%)"
    assert rows["intersection-safest-t-intersection-vs-mine"]["verdict"] == "holds"
    assert "table1-collision-test" not in rows  # the paper's row needs the other learned models
