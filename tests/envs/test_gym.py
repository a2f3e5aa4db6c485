"""The Gymnasium env and its native vector env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import midas.envs
from midas.envs import ENV_ID, NeighborhoodEnv, NeighborhoodVectorEnv
from midas.errors import ConfigError
from tests.sim.scenes import EAST_STRAIGHT, go, make_spec, world_with


def test_registered_env_passes_the_gymnasium_checker() -> None:
    env = gym.make(ENV_ID)
    check_env(env.unwrapped)
    env.close()


def test_make_with_module_prefix_registers_on_the_fly() -> None:
    env = gym.make(f"midas.envs:{ENV_ID}", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.dtype == np.uint8
    env.close()


def _episode(env: gym.Env, seed: int) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    out = [np.concatenate([obs["agents"].ravel(), obs["mask"], obs["beta"]])]
    rng = np.random.default_rng(seed)
    done = False
    while not done:
        obs, reward, terminated, truncated, _info = env.step(int(rng.integers(2)))
        out.append(np.concatenate([obs["agents"].ravel(), obs["mask"], obs["beta"], [reward]]))
        done = terminated or truncated
    return out


def test_same_seed_same_episode() -> None:
    a, b = NeighborhoodEnv(), NeighborhoodEnv()
    for seed in (0, 1):
        ea, eb = _episode(a, seed), _episode(b, seed)
        assert len(ea) == len(eb)
        for x, y in zip(ea, eb, strict=True):
            np.testing.assert_array_equal(x, y)
    assert len(_episode(a, 0)) != len(_episode(a, 1)) or not np.array_equal(
        _episode(a, 0)[0], _episode(a, 1)[0]
    )


def test_info_reports_outcome_and_reward_terms() -> None:
    env = NeighborhoodEnv()
    spec = make_spec((("F0", "C3"), 30.0, 0.0))
    env.reset(options={"episode": spec})
    total = 0.0
    done = False
    while not done:
        _, reward, terminated, truncated, info = env.step(1)
        terms = sum(v for k, v in info.items() if k.startswith("reward_"))
        assert float(reward) == pytest.approx(terms)
        total += float(reward)
        done = terminated or truncated
    assert info["outcome"] == 1 and terminated and not truncated
    assert info["num_agents"] == 0 and info["background_collisions"] == 0
    # The episode's return is the simulator's for the same episode and actions.
    world, expected = world_with(spec), 0.0
    while not world.done[0]:
        world.step(go(world))
        expected += float(world.reward[0])
    assert total == pytest.approx(expected)


def test_reset_options_are_validated() -> None:
    env = NeighborhoodEnv()
    obs, info = env.reset(seed=0, options={"num_agents": 7})
    assert info["num_agents"] == 7
    spec = make_spec((EAST_STRAIGHT, 0.0, 0.5))
    obs, _ = env.reset(options={"episode": spec.to_dict()})
    assert obs["beta"][0] == pytest.approx(0.5)
    with pytest.raises(ConfigError, match="unknown reset option"):
        env.reset(options={"agents": 3})
    with pytest.raises(ConfigError, match="action must be 0"):
        env.step(2)
    with pytest.raises(ConfigError, match="render_mode"):
        NeighborhoodEnv(render_mode="human")
    with pytest.raises(ConfigError, match="unknown simulator setting"):
        NeighborhoodEnv(sim_config={"time_step": 0.2})


def test_step_before_reset_is_an_error() -> None:
    with pytest.raises(gym.error.ResetNeeded):
        NeighborhoodEnv().step(1)


def test_vector_env_matches_single_envs_and_autoresets_next_step() -> None:
    seeds = [11, 12, 13]
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, NeighborhoodVectorEnv)
    obs, _ = venv.reset(seed=seeds)
    singles = [NeighborhoodEnv() for _ in seeds]
    single_obs = [env.reset(seed=s)[0] for env, s in zip(singles, seeds, strict=True)]
    for i in range(3):
        np.testing.assert_array_equal(obs["agents"][i], single_obs[i]["agents"])
    finished_at: dict[int, int] = {}
    for t in range(250):
        obs, reward, terminated, truncated, info = venv.step(np.ones(3, np.int64))
        for i, env in enumerate(singles):
            if i in finished_at:
                continue
            o, r, te, tr, _ = env.step(1)
            np.testing.assert_array_equal(obs["agents"][i], o["agents"])
            assert reward[i] == pytest.approx(r)
            assert terminated[i] == te and truncated[i] == tr
            if te or tr:
                finished_at[i] = t
    assert set(finished_at) == {0, 1, 2}
    # The step after the end returns a fresh episode with zero reward.
    venv2 = NeighborhoodVectorEnv(num_envs=1)
    venv2.reset(seed=5)
    done = False
    while not done:
        _, _, te, tr, _ = venv2.step(np.ones(1, np.int64))
        done = bool(te[0] or tr[0])
    obs, reward, te, tr, info = venv2.step(np.ones(1, np.int64))
    assert reward[0] == 0.0 and not te[0] and not tr[0] and info["t"][0] == 0


def test_vector_env_spaces_and_errors() -> None:
    venv = NeighborhoodVectorEnv(num_envs=4)
    obs, info = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    assert info["outcome"].shape == (4,) and info["_outcome"].all()
    with pytest.raises(ConfigError, match="4 integers"):
        venv.step(np.ones(3, np.int64))
    # As the single env: 0.9 and 1.7 are not truncated to stop and go, nor a (1, 4) batch taken.
    for bad in (np.array([0.9, 1.7, 0.0, 1.0]), np.ones((1, 4), np.int64), ["a", "b", "c", "d"]):
        with pytest.raises(ConfigError, match="4 integers, each 0 or 1"):
            venv.step(bad)
    venv.step(np.array([True, False, True, True]))
    for seed in (-1, 1.5, True, [0, 1, 2, -3]):
        with pytest.raises(ConfigError, match="non-negative integer"):
            venv.reset(seed=seed)
    with pytest.raises(ConfigError, match="num_envs"):
        NeighborhoodVectorEnv(num_envs=0)
    assert midas.envs.ENV_ID in gym.registry
