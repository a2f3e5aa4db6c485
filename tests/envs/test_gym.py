"""The Gymnasium env and its native vector env."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

import midas.envs
from midas.envs import ENV_ID, NeighborhoodEnv, NeighborhoodVectorEnv
from midas.errors import ConfigError, DatasetError, MidasError
from midas.names import SUITE_NAMES
from midas.scenarios import GenericEpisodes
from midas.scenarios.datasets import Dataset
from midas.scenarios.suite import generic_record, write_suite
from midas.sim import EpisodeSpec
from tests.sim.scenes import EAST_STRAIGHT, NET, go, make_spec, world_with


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
    with pytest.warns(UserWarning, match="ignored unknown reset option.*'agents'; known"):
        obs, _ = env.reset(options={"agents": 3, "episode": spec})
    assert obs["beta"][0] == pytest.approx(0.5)
    with pytest.raises(ConfigError, match="action must be 0"):
        env.step(2)
    for seed in (True, -1, 1.5):  # a bool is not a seed; as the vector env's reset
        with pytest.raises(ConfigError, match="non-negative integer"):
            env.reset(seed=seed)  # type: ignore[arg-type]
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


def test_vector_env_renders_each_world_as_the_single_env_does() -> None:
    """The vector env's frames are its worlds' own: world i's frame equals the single env's frame
    of the same episode; a closed env renders again, and no render mode renders nothing."""
    venv = NeighborhoodVectorEnv(num_envs=2, render_mode="rgb_array")
    venv.reset(seed=[3, 4])
    venv.step(np.ones(2, np.int64))
    frames = venv.render()
    assert frames is not None and len(frames) == 2
    for i, seed in enumerate((3, 4)):
        env = NeighborhoodEnv(render_mode="rgb_array")
        env.reset(seed=seed)
        env.step(1)
        np.testing.assert_array_equal(frames[i], env.render())
        env.close()
        again = env.render()
        assert again is not None and again.shape == frames[i].shape
    assert not np.array_equal(frames[0], frames[1])
    assert NeighborhoodVectorEnv(num_envs=2).render() is None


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


# ---------------------------------------------------------------------- the vector env's data sets
def _specs(n: int, seed: int = 0) -> tuple[EpisodeSpec, ...]:
    """n generic episodes with 3 agents each (the tiny data sets of these tests)."""
    gen, rng = GenericEpisodes(NET), np.random.default_rng(seed)
    return tuple(gen.draw(rng, num_agents=3) for _ in range(n))


@pytest.fixture(scope="module")
def suite_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A suite whose ``test-interaction`` holds 5 episodes, ids ``test-interaction-k``."""
    records = tuple(
        generic_record(NET, spec, f"test-interaction-{k}", "generic")
        for k, spec in enumerate(_specs(5))
    )
    out = tmp_path_factory.mktemp("suite")
    dataset = Dataset("test-interaction", NET.name, NET.content_hash(), 0, records)
    write_suite(out, {"test-interaction": dataset}, 0, NET)
    return out


def _starts(venv: Any, count: int, seed: int | None = None) -> list[list[int]]:
    """The episode index of every episode each sub-env starts, until each has started ``count``
    (all actions go); the infos name the episode throughout."""
    _, info = venv.reset(seed=seed)
    starts = [[int(k)] for k in info["episode_index"]]
    done = np.zeros(venv.num_envs, np.bool_)
    while min(map(len, starts)) < count:
        _, _, terminated, truncated, info = venv.step(np.ones(venv.num_envs, np.int64))
        assert info["_episode_index"].all()
        for i in np.flatnonzero(done):
            starts[i].append(int(info["episode_index"][i]))
        for i in np.flatnonzero(~done):
            assert info["episode_index"][i] == starts[i][-1]  # still the same episode
        done = terminated | truncated
    return [row[:count] for row in starts]


def test_make_vec_with_a_suite_name_deals_its_episodes_round_robin(suite_dir: Path) -> None:
    venv = gym.make_vec(
        ENV_ID,
        num_envs=2,
        vectorization_mode="vector_entry_point",
        episodes="test-interaction",
        datasets_dir=suite_dir,
    )
    assert isinstance(venv.unwrapped, NeighborhoodVectorEnv)
    # Two passes of the 5 episodes: sub-env i plays i, i + 2, i + 4, … mod 5.
    assert _starts(venv, 5) == [[0, 2, 4, 1, 3], [1, 3, 0, 2, 4]]
    _, info = venv.reset()  # without a seed, each sub-env goes on with its deal
    assert info["episode_index"].tolist() == [0, 1]
    assert info["dataset"].tolist() == ["test-interaction"] * 2
    assert info["episode_id"].tolist() == ["test-interaction-0", "test-interaction-1"]
    _, info = venv.reset(seed=9)  # sub-env i at (9 + i) mod 5, as the single env's seed 9 + i
    assert info["episode_index"].tolist() == [4, 0]
    _, info = venv.reset(seed=[7, None])  # sub-env 1 goes on: 0 + 2
    assert info["episode_index"].tolist() == [2, 2]
    venv.close()


def test_every_episode_is_played_once_per_pass_when_the_count_divides() -> None:
    venv = NeighborhoodVectorEnv(num_envs=3, episodes=_specs(6))
    starts = _starts(venv, 4)
    assert starts == [[0, 3, 0, 3], [1, 4, 1, 4], [2, 5, 2, 5]]
    for first in (0, 2):  # each pass: every sub-env's next two episodes
        assert sorted(k for row in starts for k in row[first : first + 2]) == list(range(6))
    assert venv.reset()[1]["episode_id"].tolist() == ["0", "1", "2"]  # ids of a spec list


def test_vector_env_plays_each_episode_as_the_single_env_does() -> None:
    specs, sim = _specs(4, seed=1), {"action_noise": 0.1}
    venv = NeighborhoodVectorEnv(num_envs=3, sim_config=sim, episodes=specs)
    singles = [NeighborhoodEnv(sim_config=sim, episodes=specs) for _ in range(3)]
    rng = np.random.default_rng(0)
    obs, info = venv.reset()
    playing = info["episode_index"].tolist()
    finished = [0, 0, 0]
    expected = [env.reset(seed=k)[0] for env, k in zip(singles, playing, strict=True)]
    done = np.zeros(3, np.bool_)
    while min(finished) < 2:
        for i in range(3):
            for key in ("agents", "mask", "beta"):
                np.testing.assert_array_equal(obs[key][i], expected[i][key])
        actions = rng.integers(2, size=3)
        obs, reward, terminated, truncated, info = venv.step(actions)
        for i, env in enumerate(singles):
            if done[i]:  # the vector env's autoreset: the sub-env's next episode, reward 0
                playing[i] = int(info["episode_index"][i])
                expected[i], single_info = env.reset(seed=playing[i])
                assert single_info["episode_index"] == playing[i]
                assert reward[i] == 0.0 and not terminated[i] and not truncated[i]
                continue
            expected[i], r, te, tr, single_info = env.step(int(actions[i]))
            assert (reward[i], terminated[i], truncated[i]) == (r, te, tr)
            assert info["episode_index"][i] == playing[i]
            for key in ("outcome", "t", "num_agents", "reward_collision"):
                assert info[key][i] == single_info[key]
            finished[i] += te or tr
        done = terminated | truncated
    assert playing != [0, 1, 2]  # it went beyond the first episodes


@pytest.mark.parametrize("episodes", [None, "specs"])
def test_vector_env_same_seed_same_arrays(episodes: str | None) -> None:
    def run(seed: int) -> list[Any]:
        venv = NeighborhoodVectorEnv(
            num_envs=3,
            sim_config={"action_noise": 0.1},
            episodes=_specs(4) if episodes else None,
        )
        out: list[Any] = [venv.reset(seed=seed)]
        rng = np.random.default_rng(seed)
        for step in range(120):
            out.append(venv.step(rng.integers(2, size=3)))
            if step == 60:
                out.append(venv.reset())  # a reset without a seed goes on deterministically
        return out

    a, b, c = run(3), run(3), run(4)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert data_equivalence(x, y, exact=True)
    assert not data_equivalence(a, c)


def test_vector_env_rejects_bad_episodes_and_reset_options(tmp_path: Path) -> None:
    with pytest.raises(
        DatasetError, match=rf"neither a suite data set \({', '.join(SUITE_NAMES)}\)"
    ):
        gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", episodes="tset")
    with pytest.raises(DatasetError, match=r"missing manifest\.json"):
        NeighborhoodVectorEnv(num_envs=2, episodes="test", datasets_dir=tmp_path)
    with pytest.raises(DatasetError, match="no episodes"):
        NeighborhoodVectorEnv(num_envs=2, episodes=[])
    crowded = [make_spec((EAST_STRAIGHT, 0.0, 0.0)), *_specs(1)]  # the second has 3 agents
    with pytest.raises(DatasetError, match="episodes, episode 1: 3 agents"):
        NeighborhoodVectorEnv(num_envs=2, episodes=crowded, sim_config={"max_agents": 3})
    with pytest.raises(ConfigError, match="episodes must be None, a suite data-set name"):
        NeighborhoodVectorEnv(num_envs=2, episodes=3)  # type: ignore[arg-type]
    for num_envs in (True, 2.0, -1):
        with pytest.raises(ConfigError, match="num_envs must be a positive integer"):
            NeighborhoodVectorEnv(num_envs=num_envs)  # type: ignore[arg-type]
    venv = NeighborhoodVectorEnv(num_envs=2, episodes=_specs(3))
    for options, message in (
        ({"episode": _specs(1)[0]}, r"no reset options, got 'episode'; .*episodes=\[spec"),
        ({"num_agents": 3}, r"got 'num_agents'; .*generic_config=\{'min_agents': n"),
        ({"agents": 3}, r"takes no reset options, got 'agents'$"),
        ([("episode", 1)], "reset options must be a dict"),
    ):
        with pytest.raises(ConfigError, match=message):
            venv.reset(options=options)  # type: ignore[arg-type]
    venv.reset(options={})  # no option at all is fine
    with pytest.raises(ConfigError, match=r"one seed per sub-env \(2\), got 3"):
        venv.reset(seed=[0, 1, 2])
    with pytest.raises(MidasError, match="non-negative integer"):
        venv.reset(seed=[0, -1])


def test_the_gymnasium_env_refuses_settings_outside_a_towns_scale() -> None:
    """Issue 33, class 5: `sim_config` extremes given to `gym.make` are refused at make."""
    from midas.errors import ConfigError

    for settings in ({"dt": 1e308}, {"vehicle_length": 1e308}, {"goal_tolerance": 1e308}):
        with pytest.raises(ConfigError, match="must be at most"):
            gym.make(ENV_ID, sim_config=settings)


def test_stepping_a_finished_episode_is_refused() -> None:
    env = NeighborhoodEnv()
    env.reset(options={"episode": make_spec((EAST_STRAIGHT, 0.0, 0.5))})
    for _ in range(env.sim_config.max_steps):
        _, _, terminated, truncated, info = env.step(1)
        if terminated or truncated:
            break
    assert info["outcome"] == 1  # alone on its route, the ego arrives
    with pytest.raises(gym.error.ResetNeeded, match=r"the episode is over \(success at step \d+\)"):
        env.step(1)
    env.reset(seed=0)
    env.step(0)  # a reset starts the next one


def test_human_render_mode_shows_frames_through_gymnasium(monkeypatch: pytest.MonkeyPatch) -> None:
    """``gym.make(..., render_mode="human")``: Gymnasium wraps the env's rgb_array frames in its
    HumanRendering window (pygame; SDL's dummy driver here, as no display is present)."""
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", ".*You are trying to use 'human' rendering")
        env = gym.make(ENV_ID, render_mode="human")
    assert type(env.unwrapped).__name__ == "NeighborhoodEnv"
    assert env.unwrapped.render_mode == "rgb_array" and env.render_mode == "human"
    env.reset(seed=0)
    env.step(1)
    assert env.render() is None  # drawn in the window, not returned
    env.close()
