"""Scenes of a trace and the replays made of them: the episode alone, step for step; the same
episodes as the evaluation; Q-values of a learned driver; the choice of episodes."""

from __future__ import annotations

import dataclasses
import re
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.evaluate import EvalOptions, evaluate, rollout
from midas.evaluate.replay import dataset_replays, episode_replays, select_episodes
from midas.evaluate.trace import SCENE_HYPOTHESES, trace
from midas.planners import CarFollower, Oracle, Planner, last_q_values
from midas.roads import builtin_map
from midas.scenarios import GenericEpisodes
from midas.scenarios.datasets import Dataset, EpisodeRecord
from midas.sim import EpisodeSpec, SimConfig, World

NET = builtin_map()
SIM = dataclasses.replace(SimConfig(), action_noise=0.1)


@pytest.fixture(scope="module")
def specs() -> list[EpisodeSpec]:
    gen = GenericEpisodes(NET)
    rng = np.random.default_rng(11)
    return [gen.draw(rng, num_agents=12) for _ in range(7)]


def _alone(spec: EpisodeSpec, planner: Planner) -> dict[str, NDArray[Any]]:
    """The episode stepped alone in one world: poses, activity, executed actions per step."""
    world = World(NET, SIM, num_worlds=1)
    world.load(0, spec)
    poses, active, executed = [world.poses()[0]], [world.state.active[0].copy()], []
    while not world.done[0]:
        was = world.state.active[0].copy()
        world.step(planner.act(world), observe=False)
        executed.append(np.where(was, world.action_taken[0], -1))
        poses.append(world.poses()[0])
        active.append(world.state.active[0].copy())
    return {"poses": np.array(poses), "active": np.array(active), "executed": np.array(executed)}


def test_a_scene_is_each_episode_as_it_runs_alone(specs: list[EpisodeSpec]) -> None:
    tr = trace(NET, SIM, CarFollower(), specs, num_worlds=3, scenes=True)
    scene = tr.scene
    assert scene is not None
    S, N = len(tr.t), SIM.max_agents
    assert scene.poses.shape == (S, N, 3) and scene.ttc.shape == (S, len(SCENE_HYPOTHESES), N)
    assert scene.q_values is None  # the Car Follower has none
    for e, spec in enumerate(specs):
        rows = tr.episode == e
        ref = _alone(spec, CarFollower())
        np.testing.assert_array_equal(scene.active[rows], ref["active"][:-1])
        on = ref["active"][:-1]
        np.testing.assert_array_equal(scene.poses[rows][on], ref["poses"][:-1][on])
        np.testing.assert_array_equal(scene.executed[rows], ref["executed"])
        np.testing.assert_array_equal(scene.final_active[e], ref["active"][-1])
        last = ref["active"][-1]
        np.testing.assert_array_equal(scene.final_poses[e][last], ref["poses"][-1][last])
        np.testing.assert_array_equal(
            scene.agent_id[e], [0, *(a.agent_id for a in spec.agents), *[-1] * (N - 13)]
        )
    # The ego executes its action unless the stalemate breaker makes it go.
    assert np.all(scene.executed[:, 0] >= tr.action)
    assert np.all((scene.executed == -1) == ~scene.active)
    # The TTC minima of the trace are the scene's over the agents in range.
    tau10 = np.where(scene.near, scene.ttc[:, 1], np.inf).min(axis=1)
    tau11 = np.where(scene.near, scene.ttc[:, 2], np.inf).min(axis=1)
    np.testing.assert_array_equal(tau10, tr.tau10)
    np.testing.assert_array_equal(tau11, tr.tau11)
    np.testing.assert_array_equal(scene.near.sum(axis=1), tr.in_range)
    assert not scene.near[:, 0].any() and np.all(np.isinf(scene.ttc[:, :, 0]))
    assert np.all(np.isinf(scene.ttc.transpose(0, 2, 1)[~scene.active]))
    assert np.isfinite(scene.ttc).any()


def test_a_trace_explores_as_the_rollout_does(specs: list[EpisodeSpec]) -> None:
    ref = rollout(NET, SIM, Oracle(), specs, num_worlds=4, epsilon=0.3)
    tr = trace(NET, SIM, Oracle(), specs, num_worlds=2, epsilon=0.3)
    np.testing.assert_array_equal(tr.outcome, ref.outcome)
    for e in range(len(specs)):
        np.testing.assert_array_equal(
            tr.action[tr.episode == e], ref.ego_actions[e, : ref.steps[e]]
        )
    greedy = trace(NET, SIM, Oracle(), specs, num_worlds=2)
    assert not np.array_equal(greedy.action[greedy.episode == 0], tr.action[tr.episode == 0])
    with pytest.raises(ConfigError, match="epsilon"):
        trace(NET, SIM, Oracle(), specs, epsilon=1.5)


def _q_planner() -> Any:
    torch = pytest.importorskip("torch")
    from midas.learn.networks import make_network
    from midas.learn.planner import QNetworkPlanner

    with torch.random.fork_rng():
        torch.manual_seed(3)
        net = make_network("deepset", SIM.max_agents, SIM.num_features)
    return QNetworkPlanner(net, name="deepset")


def test_a_learned_driver_leaves_its_q_values_in_the_scene(specs: list[EpisodeSpec]) -> None:
    planner = _q_planner()
    assert planner.last_q_values is None
    tr = trace(NET, SIM, planner, specs[:4], num_worlds=3, scenes=True)
    assert tr.scene is not None and tr.scene.q_values is not None
    q = tr.scene.q_values
    assert q.shape == (len(tr.t), 2, 2) and q.dtype == np.float32 and np.isfinite(q).all()
    np.testing.assert_array_equal(q.mean(axis=1).argmax(axis=1), tr.action)
    # The last call scored only the worlds still running; the others are NaN.
    last = planner.last_q_values
    assert last.shape == (3, 2, 2) and np.isnan(last).any()


class _Scorer:
    """A planner with Q-values of the wrong shape, or none after acting."""

    name = "scorer"
    needs_observation = False

    def __init__(self, q: NDArray[np.float32] | None) -> None:
        self.last_q_values = q

    def act(self, world: World) -> NDArray[np.int8]:
        return np.ones(world.num_worlds, np.int8)


def test_q_values_are_read_only_from_planners_that_have_them(specs: list[EpisodeSpec]) -> None:
    assert last_q_values(Oracle(), 4) is None
    good = np.zeros((4, 3, 2), np.float32)
    assert last_q_values(_Scorer(good), 4) is good
    with pytest.raises(ConfigError, match=re.escape("must be (B = 4, heads, 2), got (4, 2)")):
        last_q_values(_Scorer(np.zeros((4, 2), np.float32)), 4)
    with pytest.raises(ConfigError, match="no Q-values of its last act"):
        trace(NET, SIM, _Scorer(None), specs[:2], scenes=True)


def _dataset(specs: list[EpisodeSpec]) -> Dataset:
    records = tuple(
        EpisodeRecord(f"generic-{k:03d}", "generic", spec, "t1", "t-intersection")
        for k, spec in enumerate(specs)
    )
    return Dataset("tiny", NET.name, NET.content_hash(), 0, records)


def test_dataset_replays_show_what_the_evaluation_scored(specs: list[EpisodeSpec]) -> None:
    dataset = _dataset(specs)
    options = EvalOptions(trials=2, action_noise=0.1, ego_beta=0.5, epsilon=0.05, num_worlds=3)
    evaluation = evaluate(NET, SimConfig(), Oracle(), dataset, options)
    replays = dataset_replays(NET, SimConfig(), Oracle(), dataset, [4, 1], options, trial=1)
    for k, replay in zip([4, 1], replays, strict=True):
        record = next(
            r
            for r in evaluation.records
            if r["trial"] == 1 and r["episode"] == dataset.episodes[k].id
        )
        assert replay.outcome == record["outcome"]
        assert "".join(map(str, replay.ego_action)) == record["ego_actions"]
        assert replay.num_steps == record["length"]
        assert replay.poses.shape[0] == replay.num_steps + 1
        info = dict(replay.info)
        assert info["episode"] == f"{dataset.episodes[k].id} (#{k})"
        assert info["ego β"] == "0.500" and info["trial"] == "1 (of 0–1)"
        assert info["outcome"] == record["outcome"] and "exploration ε" in info
        replay.validate(NET)
    with pytest.raises(ConfigError, match=r"replay trial must be an integer in \[0, 2\)"):
        dataset_replays(NET, SimConfig(), Oracle(), dataset, [0], options, trial=2)
    with pytest.raises(ConfigError, match=r"positions must lie in \[0, 7\)"):
        dataset_replays(NET, SimConfig(), Oracle(), dataset, [7], options)


def test_one_title_and_info_per_episode(specs: list[EpisodeSpec]) -> None:
    with pytest.raises(ConfigError, match="one title and one info per episode"):
        episode_replays(NET, SIM, Oracle(), specs[:2], ["a"], [[], []])


def test_episodes_are_chosen_by_position_id_or_count(specs: list[EpisodeSpec]) -> None:
    dataset = _dataset(specs)
    assert select_episodes(dataset) == [0]
    assert select_episodes(dataset, ["5", "generic-002", " 0 "]) == [5, 2, 0]
    assert select_episodes(dataset, count=3) == [0, 1, 2]
    assert select_episodes(dataset, count=7) == list(range(7))
    for episodes, count, message in (
        (
            ["nope"],
            None,
            "no episode 'nope' in data set 'tiny': name episodes by position (0–6) or id (e.g. generic-000",
        ),
        (["7"], None, "episode 7 is out of range: data set 'tiny' has 7 episodes"),
        (["1", "generic-001"], None, "named twice"),
        ([], None, "no episodes named"),
        (None, 8, "replay count must be an integer in [1, 7]"),
        (None, 0, "replay count must be an integer in [1, 7]"),
        (["1"], 2, "not both"),
    ):
        with pytest.raises(ConfigError, match=re.escape(message)):
            select_episodes(dataset, episodes, count)
