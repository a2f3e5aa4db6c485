"""Policies made outside the package scored by ``midas eval``: ``sb3:PATH`` (a Stable-Baselines3
model trained here on the Gymnasium env) and ``python:MODULE:NAME``, each against the same policy
driven step by step through the Gymnasium env on the same episodes."""

from __future__ import annotations

import csv
import re
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import FlattenObservation

from midas.cli import main
from midas.envs import ENV_ID
from midas.envs.outside import ObservationPolicy, python_planner, sb3_planner
from midas.errors import CheckpointError, ConfigError
from midas.evaluate.evaluation import EvalOptions, trial_specs
from midas.scenarios import GenericEpisodes
from midas.scenarios.datasets import Dataset, save_dataset
from midas.scenarios.suite import generic_record
from midas.sim import SimConfig
from tests.sim.scenes import NET

sb3 = pytest.importorskip("stable_baselines3")


@pytest.fixture(autouse=True)
def _sb3_logs_in_tmp_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))


def _dataset(path: Path, n: int = 8) -> Dataset:
    gen = GenericEpisodes(NET)
    rng = np.random.default_rng(5)
    records = tuple(
        generic_record(NET, gen.draw(rng, num_agents=4), f"mine-{k}", "generic") for k in range(n)
    )
    dataset = Dataset("mine", NET.name, NET.content_hash(), 0, records)
    save_dataset(dataset, path)
    return dataset


def _eval_rows(tmp_path: Path, planner: str, data: Path) -> list[tuple[str, int]]:
    records = tmp_path / "records.csv"
    argv = ["eval", "--planner", planner, "--dataset", str(data), "--trials", "1"]
    assert main([*argv, "--records", str(records)]) == 0
    with open(records) as fh:
        return [(row["outcome"], int(row["length"])) for row in csv.DictReader(fh)]


def _driven(
    dataset: Dataset, act: Any, flatten: bool = False
) -> tuple[list[tuple[str, int]], set[int]]:
    """Each episode as ``midas eval`` runs it (trial 0), stepped through the Gymnasium env."""
    env: gym.Env[Any, Any] = gym.make(ENV_ID)
    if flatten:
        env = FlattenObservation(env)
    rows, taken = [], set()
    for spec in trial_specs(dataset, EvalOptions(trials=1), 0):
        obs, _ = env.reset(options={"episode": spec})
        for _ in range(SimConfig().max_steps):
            action = int(act(obs))
            taken.add(action)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        rows.append((("running", "success", "collision", "timeout")[info["outcome"]], info["t"]))
    return rows, taken


def _stop_half_the_time(model: Any, env: gym.Env[Any, Any]) -> None:
    """Shift the trained model's output bias so that it prefers going in half of the states of
    a rollout: after 64 steps it goes everywhere (moving is rewarded), and an adapter that lost
    the observation would then score as well as one that kept it."""
    import torch

    observations, (obs, _) = [], env.reset(seed=0)
    for _ in range(120):
        observations.append(obs)
        obs, _, terminated, truncated, _ = env.step(int(env.action_space.sample()))
        if terminated or truncated:
            obs, _ = env.reset()
    batch = (
        {k: np.stack([o[k] for o in observations]) for k in observations[0]}
        if isinstance(observations[0], dict)
        else np.stack(observations)
    )
    tensor, _ = model.policy.obs_to_tensor(batch)
    with torch.no_grad():
        if isinstance(model, sb3.DQN):
            scores, heads = model.q_net(tensor), [model.q_net.q_net[-1]]
        else:
            scores = model.policy.get_distribution(tensor).distribution.logits
            heads = [model.policy.action_net]
        margin = float(torch.median(scores[:, 1] - scores[:, 0]))
        for head in heads:
            head.bias[1] -= margin


@pytest.mark.parametrize(
    "algo, flatten", [("dqn", False), ("ppo", True)], ids=["dqn-dict", "ppo-flat"]
)
def test_an_sb3_model_scores_as_it_drives_the_gym_env(
    tmp_path: Path, algo: str, flatten: bool
) -> None:
    env: gym.Env[Any, Any] = gym.make(ENV_ID)
    if flatten:
        env = FlattenObservation(env)
    if algo == "dqn":
        model: Any = sb3.DQN(
            "MultiInputPolicy", env, seed=0, device="cpu", learning_starts=16, buffer_size=200,
            batch_size=16, target_update_interval=16, exploration_final_eps=0.0,
        )  # fmt: skip
    else:
        model = sb3.PPO(
            "MlpPolicy", env, seed=1, device="cpu", n_steps=32, batch_size=16, n_epochs=1
        )
    model.learn(total_timesteps=64)
    _stop_half_the_time(model, env)
    zip_path = tmp_path / "model.zip"
    model.save(zip_path)
    data = tmp_path / "mine.json.gz"
    dataset = _dataset(data)
    expected, taken = _driven(
        dataset, lambda obs: model.predict(obs, deterministic=True)[0], flatten
    )
    assert taken == {0, 1}, "the model must both stop and go for the comparison to mean anything"
    assert _eval_rows(tmp_path, f"sb3:{zip_path}", data) == expected


def _cautious_module(tmp_path: Path) -> Path:
    """A policy module of ``python:PATH:make``: go while at most one other vehicle is in sight."""
    module = tmp_path / "cautious.py"
    module.write_text(
        "import numpy as np\n\n"
        "def make(sim_config):\n"
        "    # go while at most one other vehicle is in sight, else stop\n"
        "    return lambda obs: (obs['mask'].sum(axis=1) <= 2).astype(np.int64)\n"
    )
    return module


def test_a_python_policy_over_the_observation(tmp_path: Path) -> None:
    module = _cautious_module(tmp_path)
    data = tmp_path / "mine.json.gz"
    dataset = _dataset(data)
    expected, taken = _driven(dataset, lambda obs: int(obs["mask"].sum() <= 2))
    assert taken == {0, 1}
    assert _eval_rows(tmp_path, f"python:{module}:make", data) == expected


def test_an_outside_policy_gets_replay_pages(tmp_path: Path) -> None:
    from tests.test_cli_replay import _data, _records

    module = _cautious_module(tmp_path)
    data, replays, records = tmp_path / "mine.json.gz", tmp_path / "pages", tmp_path / "r.csv"
    dataset = _dataset(data, n=3)
    planner = f"python:{module}:make"
    argv = ["eval", "--planner", planner, "--dataset", str(data), "--trials", "1"]
    assert (
        main([*argv, "--records", str(records), "--replay", str(replays), "--replay-count", "3"])
        == 0
    )
    rows = {r["episode"]: r for r in _records(records)}
    for spec in dataset.episodes:
        page = _data(replays / f"{spec.id}.html")
        assert page["outcome"] == rows[spec.id]["outcome"]
        assert "".join(map(str, page["ego_action"])) == rows[spec.id]["ego_actions"]
        assert page["q_values"] is None and dict(page["info"])["planner"] == planner


def test_a_python_planner_object_is_used_as_it_is(tmp_path: Path) -> None:
    module = tmp_path / "always.py"
    module.write_text(
        "import numpy as np\n\n"
        "class Always:\n"
        "    name = 'always-go'\n"
        "    needs_observation = False\n"
        "    def act(self, world):\n"
        "        return np.ones(world.num_worlds, np.int8)\n\n"
        "def make(sim_config):\n"
        "    return Always()\n"
    )
    planner = python_planner(f"{module}:make", SimConfig())
    assert planner.name == "always-go" and not planner.needs_observation


def test_outside_policies_are_checked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sim = SimConfig()
    not_zip = tmp_path / "model.zip"
    not_zip.write_bytes(b"not a zip")
    with pytest.raises(CheckpointError, match="not a Stable-Baselines3 model"):
        sb3_planner(not_zip, sim)
    with pytest.raises(CheckpointError, match="no such file"):
        sb3_planner(tmp_path / "missing.zip", sim)
    cartpole = sb3.DQN("MlpPolicy", gym.make("CartPole-v1"), device="cpu", learning_starts=1)
    cartpole.save(tmp_path / "cartpole.zip")
    with pytest.raises(CheckpointError, match="its observation space is Box"):
        sb3_planner(tmp_path / "cartpole.zip", sim)
    for target, message in (
        ("nomodule", "expected python:MODULE:NAME"),
        ("no_such_module_here:make", "cannot import 'no_such_module_here'"),
        ("json:no_such_name", "has no callable 'no_such_name'"),
        (f"{tmp_path / 'absent.py'}:make", "is not a file"),
    ):
        with pytest.raises(ConfigError, match=message):
            python_planner(target, sim)
    (tmp_path / "odd.py").write_text("def make(sim_config):\n    return 3\n")
    with pytest.raises(ConfigError, match="must return a planner"):
        python_planner(f"{tmp_path / 'odd.py'}:make", sim)
    data = tmp_path / "mine.json.gz"
    _dataset(data, 2)
    for body, message in (
        ("lambda obs: np.ones(3, np.int64)", r"one action per world, shape \(2,\)"),
        ("lambda obs: np.full(len(obs['beta']), 2)", r"must be 0 \(stop\) or 1 \(go\)"),
        ("lambda obs: np.full(len(obs['beta']), 0.5)", r"must be 0 \(stop\) or 1 \(go\)"),
    ):
        (tmp_path / "bad.py").write_text(
            f"import numpy as np\n\ndef make(sim):\n    return {body}\n"
        )
        argv = ["eval", "--planner", f"python:{tmp_path / 'bad.py'}:make", "--dataset", str(data)]
        assert main([*argv, "--trials", "1"]) == 2
        assert re.search(message, capsys.readouterr().err)
    with pytest.raises(ConfigError, match="one action per world"):
        ObservationPolicy(lambda obs: 0, "scalar").act(_two_worlds())


def _two_worlds() -> Any:
    from midas.sim.world import World

    world = World(NET, SimConfig(), num_worlds=2)
    gen = GenericEpisodes(NET)
    rng = np.random.default_rng(0)
    for b in range(2):
        world.load(b, gen.draw(rng, num_agents=1))
    return world
