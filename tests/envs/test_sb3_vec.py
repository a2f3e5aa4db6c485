"""The SB3 VecEnv over the batched world: the same transitions as the single env on the same
episodes, SB3's autoreset and seeding conventions, and SB3's algorithms training on it."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import FlattenObservation

from midas.envs import ENV_ID, NeighborhoodEnv
from midas.errors import ConfigError
from midas.scenarios import GenericEpisodes
from tests.sim.scenes import NET

sb3 = pytest.importorskip("stable_baselines3")
from midas.envs.sb3 import NeighborhoodSB3VecEnv, flatten_observations  # noqa: E402


@pytest.fixture(autouse=True)
def _sb3_logs_in_tmp_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))


def _specs(n: int, seed: int = 0) -> list[Any]:
    gen = GenericEpisodes(NET)
    rng = np.random.default_rng(seed)
    return [gen.draw(rng, num_agents=3) for _ in range(n)]


def _assert_obs(got: dict[str, Any], b: int, want: dict[str, Any]) -> None:
    for key in ("agents", "mask", "beta"):
        np.testing.assert_array_equal(got[key][b], want[key])


def test_the_same_transitions_as_the_single_env_with_sb3_s_autoreset() -> None:
    specs = _specs(5, seed=2)
    venv = NeighborhoodSB3VecEnv(num_envs=3, episodes=specs, sim_config={"action_noise": 0.1})
    singles = [NeighborhoodEnv(episodes=specs, sim_config={"action_noise": 0.1}) for _ in range(3)]
    obs = venv.reset()
    playing = [int(info["episode_index"]) for info in venv.reset_infos]
    expected = [env.reset(seed=k)[0] for env, k in zip(singles, playing, strict=True)]
    rng = np.random.default_rng(0)
    ended = [0, 0, 0]
    while min(ended) < 2:
        for b in range(3):
            _assert_obs(obs, b, expected[b])
        actions = rng.integers(2, size=3)
        obs, rewards, dones, infos = venv.step(actions)
        assert rewards.dtype == np.float32 and dones.dtype == np.bool_
        for b, env in enumerate(singles):
            o, r, te, tr, info = env.step(int(actions[b]))
            assert rewards[b] == np.float32(r) and dones[b] == (te or tr)
            assert infos[b]["outcome"] == info["outcome"] and infos[b]["t"] == info["t"]
            expected[b] = o
            if te or tr:
                # The last observation in the info; the returned one is the next episode's.
                _assert_obs({k: v[None] for k, v in infos[b]["terminal_observation"].items()}, 0, o)
                assert infos[b]["TimeLimit.truncated"] == (tr and not te)
                assert infos[b]["episode_index"] == playing[b]  # the info of the ended one
                playing[b] = _next_index(venv, b)
                expected[b], _ = env.reset(seed=playing[b])
                ended[b] += 1
    assert sum(ended) >= 6


def _next_index(venv: NeighborhoodSB3VecEnv, b: int) -> int:
    """The data-set episode sub-env b plays now (after its autoreset)."""
    return int(venv.vector.infos()["episode_index"][b])


def test_seeding_and_flat_observations() -> None:
    venv = NeighborhoodSB3VecEnv(num_envs=3)
    assert venv.seed(5) == [5, 6, 7]
    obs = venv.reset()
    gym_vec = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    want, _ = gym_vec.reset(seed=[5, 6, 7])
    for key in ("agents", "mask", "beta"):
        np.testing.assert_array_equal(obs[key], want[key])
    again = venv.reset()  # the seeds were used once: the generators go on
    assert not np.array_equal(again["agents"], obs["agents"])
    flat = NeighborhoodSB3VecEnv(num_envs=2, flatten=True)
    flat.seed(3)
    single = FlattenObservation(gym.make(ENV_ID))
    got = flat.reset()
    assert got.shape == (2, 833) and got.dtype == np.float32
    np.testing.assert_array_equal(got[0], single.reset(seed=3)[0])
    assert flat.observation_space == single.observation_space
    with pytest.raises(ConfigError, match="actions must be an array of 2 integers"):
        flat.step(np.array([0.5, 1.0]))
    with pytest.raises(ConfigError, match="flatten must be True or False"):
        NeighborhoodSB3VecEnv(num_envs=2, flatten="yes")  # type: ignore[arg-type]


def test_flatten_observations_is_gymnasium_s_flatten() -> None:
    venv = NeighborhoodSB3VecEnv(num_envs=4)
    venv.seed(0)
    obs = venv.reset()
    for _ in range(5):
        obs, *_ = venv.step(np.ones(4, np.int64))
    space = venv.observation_space
    flat = flatten_observations(obs)
    for b in range(4):
        np.testing.assert_array_equal(
            flat[b], gym.spaces.flatten(space, {k: v[b] for k, v in obs.items()})
        )


@pytest.mark.parametrize(
    "algo, flatten", [("ppo", False), ("dqn", True)], ids=["ppo-dict", "dqn-flat"]
)
def test_sb3_trains_on_it(algo: str, flatten: bool) -> None:
    env = NeighborhoodSB3VecEnv(num_envs=8, flatten=flatten)
    policy = "MlpPolicy" if flatten else "MultiInputPolicy"
    if algo == "ppo":
        model: Any = sb3.PPO(
            policy, env, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu"
        )
    else:
        model = sb3.DQN(
            policy, env, learning_starts=32, buffer_size=500, batch_size=32, seed=0, device="cpu"
        )
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=256)
    assert any(
        not np.array_equal(a.detach().numpy(), b.numpy())
        for a, b in zip(model.policy.parameters(), before, strict=True)
    )
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape == (8,) and set(actions.tolist()) <= {0, 1}
