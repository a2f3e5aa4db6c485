"""The PettingZoo env, the env-id registration and the data-set episodes of the Gymnasium env."""

from __future__ import annotations

import runpy
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from midas.envs import ENV_ID, NeighborhoodEnv
from midas.envs.multi import STATE_COLUMNS, NeighborhoodParallelEnv, parallel_env
from midas.errors import ConfigError, DatasetError, MidasError
from midas.scenarios import GenericEpisodes
from midas.scenarios.datasets import Dataset, save_dataset
from midas.scenarios.suite import generic_record, write_suite
from midas.sim import SimConfig
from midas.sim import kernels as K
from tests.sim.scenes import EAST_STRAIGHT, FAR_AWAY, NET, conflict_point, make_spec

with warnings.catch_warnings():
    # PettingZoo's test package imports one of its own deprecated example envs, which warns.
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, state_test
from pettingzoo.utils.conversions import parallel_to_aec


def _crossing(beta_a: float, beta_b: float) -> Any:
    """Vehicles 0 and 1 turn left across each other inside t4 and reach the conflict point
    together: each starts 12 m before it, scaled by its speed over the speed at β = 0."""
    cfg = SimConfig()
    s1, s2, _ = conflict_point("B10", "B11")
    da, db = (12.0 * cfg.speed(b) / cfg.speed(0.0) for b in (beta_a, beta_b))
    return make_spec(
        (("B3", "B10", "B0"), NET.lane("B3").length + s1 - da, beta_a),
        [(("B5", "B11", "B2"), NET.lane("B5").length + s2 - db, beta_b)],
    )


# ---------------------------------------------------------------------- the peers' checkers
#: What the checkers say about the env, and why (docs/envs-and-tools.md): PettingZoo's API test
#: resets once with a made-up option, which the env ignores with a warning naming it.
_PROBE_WARNING = "ignored unknown reset option(s) 'options'"
#: A generic episode holds 1–26 vehicles, so an episode can end before every one of the 26
#: possible agents has been in it; the API test warns when one ends so.
_ABSENT_WARNING = "No agents present but not all possible_agents are terminated or truncated"


def _checked(check: Any, *args: Any, **kwargs: Any) -> set[str]:
    """Run a peer's checker exactly as a user calls it; the warnings it gave, as texts."""
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        check(*args, **kwargs)
    return {str(w.message) for w in seen if not issubclass(w.category, DeprecationWarning)}


def test_parallel_api_test_on_generic_episodes() -> None:
    said = _checked(parallel_api_test, NeighborhoodParallelEnv(), num_cycles=300)
    assert said <= {_PROBE_WARNING + "; known: episode, num_agents", _ABSENT_WARNING}, said


def test_parallel_api_test_with_every_possible_agent_present() -> None:
    spec = make_spec((EAST_STRAIGHT, 0.0, 0.3), [(FAR_AWAY, 0.0, -0.2), (EAST_STRAIGHT, 30.0, 0.9)])
    # "all" over a data set stops at its largest episode: the three vehicles of this one.
    env = NeighborhoodParallelEnv(episodes=[spec])
    assert env.possible_agents == ["vehicle_0", "vehicle_1", "vehicle_2"]
    said = _checked(parallel_api_test, env, num_cycles=300)
    assert said == {_PROBE_WARNING + "; known: episode, num_agents"}, said
    # A vehicle that no episode holds would be an agent that never appears.
    for controlled in (4, [0, 3]):
        with pytest.raises(ConfigError, match=r"vehicle\(s\) \[3\].*more than 3 vehicles"):
            NeighborhoodParallelEnv(controlled=controlled, episodes=[spec])
    assert NeighborhoodParallelEnv(controlled=[2], episodes=[spec]).possible_agents == ["vehicle_2"]


@pytest.mark.parametrize("controlled", [4, [0, 3]])
def test_parallel_api_test_on_chosen_vehicles(controlled: Any) -> None:
    env = NeighborhoodParallelEnv(controlled=controlled, generic_config={"min_agents": 3})
    said = _checked(parallel_api_test, env, num_cycles=300)
    assert said == {_PROBE_WARNING + "; known: episode, num_agents"}, said


def test_api_test_of_the_aec_conversion() -> None:
    said = _checked(api_test, parallel_to_aec(NeighborhoodParallelEnv(controlled=2)), num_cycles=60)
    assert said == {_PROBE_WARNING + "; known: episode, num_agents"}, said


def test_parallel_seed_test() -> None:
    parallel_seed_test(lambda: NeighborhoodParallelEnv(sim_config={"action_noise": 0.1}))


def test_pettingzoo_state_test() -> None:
    env = NeighborhoodParallelEnv(controlled=4)
    state_test(parallel_to_aec(env), env, num_cycles=50)


# ---------------------------------------------------------------------- the global state
def test_state_is_every_slot_in_the_world_frame() -> None:
    route = ("F0", "C3")
    spec = make_spec(
        (EAST_STRAIGHT, 10.0, 0.5),
        [(route, NET.route_length(route) - 0.5, -0.4), (FAR_AWAY, 5.0, 1.0)],
    )
    env = NeighborhoodParallelEnv(controlled=[0, 2])  # vehicle 1 is the Oracle's
    env.reset(options={"episode": spec})
    N, C = env.sim_config.max_agents, len(STATE_COLUMNS)
    assert env.state_space.shape == (N * C,) and env.state_space.dtype == np.float32
    env.step({"vehicle_0": 1, "vehicle_2": 0})
    state = env.state()
    assert state.dtype == np.float32 and env.state_space.contains(state)
    rows = state.reshape(N, C)
    # Vehicle 0 drove 0.1 s at 2.7 · 0.5 + 8.3 m/s; vehicle 1 went past its goal (0.5 m ahead)
    # and left; vehicle 2 stood; the other slots are empty.
    poses, active = env.world.poses()[0], env.world.state.active[0]
    assert active.tolist() == [True, False, True] + [False] * (N - 3)
    speed0 = 2.7 * 0.5 + 8.3
    x, y, _ = NET.route_poses(EAST_STRAIGHT, [10.0 + 0.1 * speed0])
    np.testing.assert_allclose(poses[0, :2], [x[0], y[0]])
    for k, speed in ((0, speed0), (2, 0.0)):
        x, y, heading = poses[k]
        beta = spec.vehicles[k].beta
        expected = [x / 25, y / 25, np.cos(heading), np.sin(heading), speed / 22, beta, 1.0]
        np.testing.assert_allclose(rows[k], expected, rtol=1e-6, atol=1e-7)
    assert not rows[[1, *range(3, N)]].any()


def test_state_bounds_hold_the_whole_map() -> None:
    env = NeighborhoodParallelEnv(road_map="twin-roundabouts")
    low = env.state_space.low.reshape(-1, len(STATE_COLUMNS))[0]
    high = env.state_space.high.reshape(-1, len(STATE_COLUMNS))[0]
    for lane in env.network.lanes:
        x, y, _ = lane.pose_at(np.linspace(0.0, lane.length, 101))
        assert (low[0] * 25 <= x).all() and (x <= high[0] * 25).all()
        assert (low[1] * 25 <= y).all() and (y <= high[1] * 25).all()
    assert (low[2:].tolist(), high[2:].tolist()) == ([-1, -1, 0, -1, 0], [1, 1, 0.5, 1, 1])
    assert env.state_space.contains(env.state())  # before any episode: every row empty


# ---------------------------------------------------------------------- hand-drawn scenes
def test_two_agents_that_collide_both_end_with_their_own_collision_reward() -> None:
    beta = {"vehicle_0": 0.5, "vehicle_1": -0.5}
    env = NeighborhoodParallelEnv(controlled=2)
    obs, infos = env.reset(options={"episode": _crossing(*beta.values())})
    assert env.agents == ["vehicle_0", "vehicle_1"]
    assert {a: float(o["beta"][0]) for a, o in obs.items()} == pytest.approx(beta)
    assert infos["vehicle_1"]["agent_id"] == 1 and infos["vehicle_0"]["outcome"] == 0
    for _ in range(40):
        obs, rewards, terminated, truncated, infos = env.step({a: 1 for a in env.agents})
        if not env.agents:
            break
        assert not any(terminated.values()) and not any(truncated.values())
    assert env.agents == []
    assert terminated == {"vehicle_0": True, "vehicle_1": True}
    assert truncated == {"vehicle_0": False, "vehicle_1": False}
    for agent, b in beta.items():
        expected = (-0.05 * b - 0.15) + (0.5 * b + 1.5) + (-5 * b - 45)
        assert rewards[agent] == pytest.approx(expected)
        assert infos[agent]["outcome"] == K.COLLISION
        assert infos[agent]["reward_collision"] == pytest.approx(-5 * b - 45)
        assert infos[agent]["background_collisions"] == 0
    with pytest.raises(gym.error.ResetNeeded):
        env.step({})


def test_an_agent_reaching_its_goal_leaves_and_the_other_drives_on() -> None:
    route = ("F0", "C3")
    spec = make_spec((route, NET.route_length(route) - 3.0, 0.0), [(FAR_AWAY, 0.0, 0.0)])
    env = NeighborhoodParallelEnv()
    env.reset(options={"episode": spec})
    assert env.agents == ["vehicle_0", "vehicle_1"]
    for step in range(1, 5):  # 3 m at 0.83 m per step, within the 0.5 m tolerance: 4 steps
        _, rewards, terminated, truncated, infos = env.step({a: 1 for a in env.agents})
        # Alone on their roads: the time and speed terms only, −0.15 + 1.5 at β = 0.
        assert rewards == pytest.approx({"vehicle_0": 1.35, "vehicle_1": 1.35})
        assert terminated == {"vehicle_0": step == 4, "vehicle_1": False}
        assert not any(truncated.values())
    assert infos["vehicle_0"]["outcome"] == K.SUCCESS and infos["vehicle_1"]["outcome"] == 0
    assert env.agents == ["vehicle_1"]
    assert not env.world.state.active[0, 0]  # it has left the world
    obs, rewards, *_ = env.step({"vehicle_1": 1})
    assert list(obs) == list(rewards) == ["vehicle_1"]


def test_agents_are_truncated_at_the_time_limit_with_stalemate_and_timeout_terms() -> None:
    beta = {"vehicle_0": 0.4, "vehicle_1": -0.6}
    spec = make_spec((EAST_STRAIGHT, 0.0, beta["vehicle_0"]), [(FAR_AWAY, 0.0, beta["vehicle_1"])])
    env = NeighborhoodParallelEnv(sim_config={"max_steps": 5, "stalemate_steps": 4})
    env.reset(options={"episode": spec})
    for step in range(1, 6):
        _, rewards, terminated, truncated, infos = env.step({a: 0 for a in env.agents})
        for agent, b in beta.items():
            expected = -0.05 * b - 0.15
            expected += (-0.5 * b - 1.5) if step >= 4 else 0.0
            expected += (-5 * b - 20) if step == 5 else 0.0
            assert rewards[agent] == pytest.approx(expected)
            assert infos[agent]["reward_speed"] == 0.0
        assert truncated == dict.fromkeys(beta, step == 5)
        assert not any(terminated.values())
    assert env.agents == [] and infos["vehicle_0"]["outcome"] == K.TIMEOUT


def test_uncontrolled_vehicles_are_driven_by_the_oracle() -> None:
    # Vehicle 1, behind the standing vehicle 0, is the Oracle's: it drives up and waits.
    spec = make_spec((EAST_STRAIGHT, 20.0, 0.0), [(EAST_STRAIGHT, 1.0, 1.0)])
    env = NeighborhoodParallelEnv(controlled=[0])
    env.reset(options={"episode": spec})
    assert env.possible_agents == env.agents == ["vehicle_0"]
    st = env.world.state
    moved = False
    for _ in range(100):
        decision = not st.oracle_stop[0, 1]
        env.step({"vehicle_0": 0})
        assert env.world.action_taken[0, 1] == decision
        moved |= decision
    assert moved and not env.world.action_taken[0, 1]  # drove, then waits behind vehicle 0
    assert st.active[0, 1] and st.s[0, 1] < st.s[0, 0]


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_controlling_only_the_first_vehicle_is_the_single_agent_env(seed: int) -> None:
    sim = {"action_noise": 0.1}
    single, multi = (
        NeighborhoodEnv(sim_config=sim),
        NeighborhoodParallelEnv(sim_config=sim, controlled=1),
    )
    obs, _ = single.reset(seed=seed)
    mobs, _ = multi.reset(seed=seed)
    rng = np.random.default_rng(seed)
    done = False
    while not done:
        for key in obs:
            np.testing.assert_array_equal(obs[key], mobs["vehicle_0"][key])
        action = int(rng.integers(2))
        obs, reward, terminated, truncated, info = single.step(action)
        mobs, mrewards, mterminated, mtruncated, minfo = multi.step({"vehicle_0": action})
        done = terminated or truncated
        assert (mterminated["vehicle_0"], mtruncated["vehicle_0"]) == (terminated, truncated)
        assert minfo["vehicle_0"]["outcome"] == info["outcome"]
        if (
            not done
        ):  # at the end, the single env keeps the vehicles that the multi-agent one removes
            assert mrewards["vehicle_0"] == reward
    assert multi.agents == []


def test_observations_are_each_agents_own() -> None:
    env = NeighborhoodParallelEnv()
    obs, _ = env.reset(seed=7, options={"num_agents": 25})
    w = env.world
    for _ in range(20):
        assert set(obs) >= set(env.agents)
        for agent, o in obs.items():
            k = env.vehicle_of(agent)
            assert env.observation_space(agent).contains(o)
            assert o["beta"][0] == np.float32(w.state.beta[0, k])
            n = int(o["mask"].sum())
            assert o["mask"][:n].all() and not o["agents"][n:].any()
            heading = o["agents"][0, w.feature_slices["heading"]]
            np.testing.assert_array_equal(heading, [1.0, 0.0])  # its own frame
        obs, *_ = env.step({a: 1 for a in env.agents})
        if not env.agents:
            break


def test_same_seed_same_everything() -> None:
    def run(seed: int) -> list[Any]:
        env = NeighborhoodParallelEnv(sim_config={"action_noise": 0.1})
        out: list[Any] = [env.reset(seed=seed)]
        rng = np.random.default_rng(seed)
        while env.agents:
            out.append(env.step({a: int(rng.integers(2)) for a in env.agents}))
        return out

    a, b, c = run(11), run(11), run(12)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert gym.utils.env_checker.data_equivalence(x, y, exact=True)
    assert not gym.utils.env_checker.data_equivalence(a[0], c[0])


# ---------------------------------------------------------------------- validation
def test_bad_actions_are_rejected() -> None:
    env = NeighborhoodParallelEnv(controlled=3)
    env.reset(seed=0, options={"num_agents": 4})
    agents = list(env.agents)
    ok = dict.fromkeys(agents, 1)
    for bad in (2, -1, 0.5, 1.0, "1", None, np.float64(1.0), np.array([1])):
        with pytest.raises(ConfigError, match=r"action must be 0 \(stop\) or 1 \(go\)"):
            env.step({**ok, agents[0]: bad})
    with pytest.raises(ConfigError, match="missing: vehicle_2"):
        env.step({a: 1 for a in agents[:2]})
    with pytest.raises(ConfigError, match="not running: vehicle_7"):
        env.step({**ok, "vehicle_7": 1})
    with pytest.raises(ConfigError, match="must be a dict"):
        env.step([1, 1, 1])  # type: ignore[arg-type]
    env.step({**ok, agents[0]: np.int64(0), agents[1]: True})  # numpy integers and bools are fine


def test_bad_settings_and_options_are_rejected() -> None:
    for controlled, message in (
        ("some", "controlled must be 'all'"),
        (0, r"in \[1, 26\]"),
        (27, r"in \[1, 26\]"),
        (True, "controlled must be"),
        ([], "distinct integers"),
        ([0, 0], "distinct integers"),
        ([0, 26], "distinct integers"),
        ([0.0], "distinct integers"),
        (2.5, "controlled must be"),
    ):
        with pytest.raises(ConfigError, match=message):
            NeighborhoodParallelEnv(controlled=controlled)  # type: ignore[arg-type]
    env = NeighborhoodParallelEnv(controlled=[4, 2])
    assert env.possible_agents == ["vehicle_2", "vehicle_4"]
    with pytest.raises(ConfigError, match="none of the controlled vehicles"):
        env.reset(options={"episode": make_spec((EAST_STRAIGHT, 0.0, 0.0), [(FAR_AWAY, 0.0, 0.0)])})
    alone = NeighborhoodParallelEnv()
    with pytest.warns(UserWarning, match="ignored unknown reset option.*'agents'"):
        alone.reset(options={"agents": 3, "episode": make_spec((EAST_STRAIGHT, 0.0, 0.0))})
    assert alone.agents == ["vehicle_0"]
    with pytest.raises(ConfigError, match="non-negative integer"):
        env.reset(seed=-1)
    with pytest.raises(ConfigError, match="unknown agent"):
        env.observation_space("vehicle_0")
    with pytest.raises(gym.error.ResetNeeded):
        env.step({})
    with pytest.raises(ConfigError, match="render_mode"):
        NeighborhoodParallelEnv(render_mode="human")


def test_render_and_the_pettingzoo_constructor() -> None:
    env = parallel_env(render_mode="rgb_array", controlled=2)
    env.reset(seed=1)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.dtype == np.uint8
    assert NeighborhoodParallelEnv().render() is None


# ---------------------------------------------------------------------- registration
def test_import_midas_registers_the_env_ids_without_the_simulator_or_torch() -> None:
    code = (
        "import sys, gymnasium, midas\n"
        "assert 'midas/Neighborhood-v0' in gymnasium.registry\n"
        "heavy = [m for m in ('torch', 'numba', 'midas.sim', 'pettingzoo') if m in sys.modules]\n"
        "print(heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "midas.envs.gym:NeighborhoodEnv"


# ---------------------------------------------------------------------- data-set episodes
def _tiny_dataset(name: str, n: int = 5) -> Dataset:
    gen = GenericEpisodes(NET)
    rng = np.random.default_rng(0)
    records = tuple(
        generic_record(NET, gen.draw(rng, num_agents=3), f"{name}-{k}", "generic") for k in range(n)
    )
    return Dataset(name, NET.name, NET.content_hash(), 0, records)


@pytest.fixture(scope="module")
def suite_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("suite")
    write_suite(out, {"test-interaction": _tiny_dataset("test-interaction")}, 0, NET)
    return out


def test_make_with_a_suite_name_plays_its_episodes_in_order(suite_dir: Path) -> None:
    env = gym.make(ENV_ID, episodes="test-interaction", datasets_dir=suite_dir)
    expected = _tiny_dataset("test-interaction")
    ids = [env.reset()[1]["episode_id"] for _ in range(7)]
    assert ids == [f"test-interaction-{k}" for k in (0, 1, 2, 3, 4, 0, 1)]
    obs, info = env.reset(seed=8)  # 8 mod 5
    assert info["episode_index"] == 3 and info["dataset"] == "test-interaction"
    assert env.unwrapped.episode == expected.episodes[3].spec
    assert env.reset()[1]["episode_index"] == 4
    np.testing.assert_array_equal(env.reset(seed=3)[0]["agents"], obs["agents"])
    assert info["num_agents"] == 3
    with pytest.raises(ConfigError, match="applies to generic episodes"):
        env.reset(options={"num_agents": 3})
    check_env(env.unwrapped)
    env.close()


def test_data_set_episodes_from_a_file_a_dataset_or_specs(tmp_path: Path) -> None:
    ds = _tiny_dataset("mine", 3)
    save_dataset(ds, tmp_path / "mine.json.gz")
    for episodes in (str(tmp_path / "mine.json.gz"), tmp_path / "mine.json.gz", ds, ds.specs):
        env = NeighborhoodEnv(episodes=episodes)
        assert [env.reset()[1]["episode_index"] for _ in range(4)] == [0, 1, 2, 0]
        assert env.episode == ds.specs[0]
    multi = NeighborhoodParallelEnv(episodes=ds, controlled=2)
    _, infos = multi.reset(seed=4)
    assert infos["vehicle_0"]["episode_id"] == "mine-1" and multi.episode == ds.specs[1]


def test_bad_data_sets_are_rejected(tmp_path: Path, suite_dir: Path) -> None:
    with pytest.raises(DatasetError, match="neither a suite data set"):
        NeighborhoodEnv(episodes="no-such-set")
    with pytest.raises(DatasetError, match=r"missing manifest\.json"):
        NeighborhoodEnv(episodes="test", datasets_dir=tmp_path)
    with pytest.raises(DatasetError, match="cannot read"):
        NeighborhoodEnv(episodes=str(tmp_path / "absent.json.gz"))
    with pytest.raises(DatasetError, match="no episodes"):
        NeighborhoodEnv(episodes=[])
    with pytest.raises(ConfigError, match="must be an EpisodeSpec"):
        NeighborhoodEnv(episodes=[1, 2])  # type: ignore[list-item]
    with pytest.raises(ConfigError, match="episodes must be"):
        NeighborhoodEnv(episodes=3)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="datasets_dir"):
        NeighborhoodEnv(episodes="test", datasets_dir=3)  # type: ignore[arg-type]
    # A spec that does not fit the simulator is named by its data set and index.
    crowded = _tiny_dataset("crowded", 2)
    with pytest.raises(DatasetError, match="crowded, episode crowded-0"):
        NeighborhoodEnv(episodes=crowded, sim_config={"max_agents": 3})
    with pytest.raises(DatasetError, match="episodes, episode 0"):
        NeighborhoodEnv(episodes=crowded.specs, sim_config={"max_agents": 3})
    # The suite's own loader checks the data set against the simulator too.
    with pytest.raises(DatasetError):
        NeighborhoodEnv(
            episodes="test-interaction", datasets_dir=suite_dir, sim_config={"max_agents": 3}
        )


def test_the_random_agents_example_runs() -> None:
    example = Path(__file__).resolve().parents[2] / "examples" / "pettingzoo_random.py"
    result = runpy.run_path(str(example))["run"](3, 0, "all")
    assert result["episodes"] == 3 and result["agents"] > 3
    rates = [result[f"{name}_rate"] for name in ("success", "collision", "timeout")]
    assert sum(rates) == pytest.approx(1.0)


ACTION_VALUES = st.one_of(
    st.sampled_from([0, 1, 2, -1, True, 0.5, 1.7, "a", None, [1], np.int64(1), np.array(1)]),
    st.integers(min_value=-(2**70), max_value=2**70),
)


@settings(
    max_examples=40, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["reset", "step", "step-all"]), ACTION_VALUES, st.integers(0, 30)
        ),
        max_size=10,
    )
)
def test_random_calls_work_or_fail_cleanly(calls: list[tuple[str, Any, int]]) -> None:
    env = _FUZZED_ENV
    for method, value, k in calls:
        try:
            if method == "reset":
                env.reset(seed=value)
            elif method == "step-all":
                obs, rewards, *_ = env.step(dict.fromkeys(env.agents, value))
                assert all(np.isfinite(r) for r in rewards.values())
                assert all(env.observation_space(a).contains(o) for a, o in obs.items())
            else:
                env.step({**dict.fromkeys(env.agents, 1), f"vehicle_{k}": value})
        except (MidasError, gym.error.Error):
            continue


_FUZZED_ENV = NeighborhoodParallelEnv(controlled=4)
