"""Stable-Baselines3 on the Gymnasium env: its checker, DQN and PPO with the Dict observation
(``MultiInputPolicy``) and through ``FlattenObservation`` (``MlpPolicy``), and the example."""

from __future__ import annotations

import runpy
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import FlattenObservation

from midas.envs import ENV_ID
from midas.scenarios import GenericEpisodes
from tests.sim.scenes import NET

sb3 = pytest.importorskip("stable_baselines3")
import torch  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "sb3_dqn.py"


@pytest.fixture(autouse=True)
def _sb3_logs_in_tmp_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """SB3's ``learn`` makes a log directory ``SB3-<time>`` in the system's temporary directory
    when no logger is set: here, in the test's own directory, not left behind in /tmp."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))


# Tiny budgets: a few updates each, so the smoke runs take seconds.
TINY: dict[str, dict[str, Any]] = {
    "dqn": {
        "learning_starts": 16,
        "buffer_size": 200,
        "batch_size": 16,
        "target_update_interval": 16,
    },
    "ppo": {"n_steps": 32, "batch_size": 16, "n_epochs": 1},
}


def _env(flatten: bool) -> gym.Env[Any, Any]:
    env = gym.make(ENV_ID)
    return FlattenObservation(env) if flatten else env


# SB3's checker recommends flattening a 2-D Box; MultiInputPolicy's extractor flattens each part
# itself, and the flattened env is checked below too.
@pytest.mark.filterwarnings(
    "ignore:Your observation agents has an unconventional shape:UserWarning"
)
@pytest.mark.parametrize("flatten", [False, True], ids=["dict", "flat"])
def test_sb3_env_checker_passes(flatten: bool) -> None:
    check_env(_env(flatten), warn=True)


def test_flat_observation_is_the_dict_parts_in_key_order() -> None:
    env = gym.make(ENV_ID)
    flat = FlattenObservation(gym.make(ENV_ID))
    low = np.concatenate([np.full(26 * 31 + 1, -1.0), np.zeros(26)]).astype(np.float32)
    assert flat.observation_space == gym.spaces.Box(low, 1.0, (833,), np.float32)
    obs, _ = env.reset(seed=3)
    flat_obs, _ = flat.reset(seed=3)
    for _ in range(5):
        expected = np.concatenate([obs["agents"].ravel(), obs["beta"], obs["mask"]])
        assert flat_obs.dtype == np.float32 and flat.observation_space.contains(flat_obs)
        np.testing.assert_array_equal(flat_obs, expected)
        obs, *_ = env.step(1)
        flat_obs, *_ = flat.step(1)
    assert obs["mask"].sum() > 1  # the comparison covered other vehicles' rows


@pytest.mark.parametrize("flatten", [False, True], ids=["MultiInputPolicy", "MlpPolicy"])
@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_sb3_trains_and_predicts_valid_actions(algo: str, flatten: bool) -> None:
    env = _env(flatten)
    policy = "MlpPolicy" if flatten else "MultiInputPolicy"
    model_class = sb3.DQN if algo == "dqn" else sb3.PPO
    model = model_class(policy, env, seed=0, device="cpu", **TINY[algo])
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=64)
    after = [p.detach() for p in model.policy.parameters()]
    assert any(not torch.equal(a, b) for a, b in zip(after, before, strict=True))
    obs, _ = env.reset(seed=1)
    for _ in range(10):
        action, _ = model.predict(obs, deterministic=True)
        assert env.action_space.contains(int(action))
        obs, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            break


def _episodes(n: int) -> list[Any]:
    gen = GenericEpisodes(NET)
    rng = np.random.default_rng(0)
    return [gen.draw(rng, num_agents=3) for _ in range(n)]


@pytest.mark.parametrize("flatten", [False, True], ids=["dict", "flat"])
def test_the_example_trains_and_evaluates(flatten: bool) -> None:
    example = runpy.run_path(str(EXAMPLE))
    settings = example["Settings"](
        steps=64, seed=0, flatten=flatten, sb3_kwargs='{"target_update_interval": 16}'
    )
    model, timing = example["train"](settings, learning_starts=16, batch_size=16)
    assert timing["train_s"] > 0
    assert model.target_update_interval == 16 and model.buffer_size == 64
    env = example["evaluation_env"](flatten, _episodes(3))
    result = example["evaluate"](model, env, limit=2)
    assert result["episodes"] == 2
    assert result["success"] + result["collision"] + result["timeout"] == pytest.approx(100.0)
    assert 1 <= result["time_to_finish"] <= 200


def test_the_example_trains_ppo_on_the_batched_vec_env() -> None:
    example = runpy.run_path(str(EXAMPLE))
    settings = example["Settings"](algo="ppo", steps=64, seed=0, envs=4)
    model, _ = example["train"](settings, n_steps=16, batch_size=32, n_epochs=1)
    assert type(model.get_env()).__name__ == "NeighborhoodSB3VecEnv" and model.n_envs == 4
    assert model.num_timesteps >= 64


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--steps", "0"], "steps must be an integer >= 1"),
        (["--envs", "0"], "envs must be an integer >= 1"),
        (["--seed", "-1"], "seed must be an integer >= 0"),
        (["--eval-episodes", "0"], "eval_episodes must be None or an integer >= 1"),
        (["--sb3-kwargs", '{"taux": 1}'], "taux not an argument of SB3's DQN"),
        (["--algo", "ppo", "--sb3-kwargs", '{"tau": 1}'], "tau not an argument of SB3's PPO"),
        (["--sb3-kwargs", "[1]"], "sb3_kwargs must be a JSON object"),
        (["--sb3-kwargs", "{"], "sb3_kwargs is not JSON"),
        (["--algo", "a2c"], "invalid choice"),
        (["--steps", "1.5"], "invalid int value"),
    ],
)
def test_the_example_rejects_bad_flags(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    parse_args = runpy.run_path(str(EXAMPLE))["parse_args"]
    with pytest.raises(SystemExit):
        parse_args(argv)
    assert message in capsys.readouterr().err


def test_the_example_checks_the_data_set_before_training(tmp_path: Path) -> None:
    main = runpy.run_path(str(EXAMPLE))["main"]
    with pytest.raises(SystemExit, match="no suite in"):
        main(["--steps", "1", "--datasets-dir", str(tmp_path)])
