"""A fleet's evaluation (issue 35): every vehicle's own outcome on hand-built scenes."""

from __future__ import annotations

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.evaluate.fleet import (
    controlled_vehicles,
    fleet_metrics,
    fleet_metrics_by_agents,
    fleet_rollout,
)
from midas.scenarios.collision import collision_episodes
from midas.scenarios.generic import GenericEpisodes
from midas.sim import SimConfig
from midas.sim import kernels as K
from midas.sim.world import World
from tests.learn.scenes import NET, alone_record

SIM = SimConfig()
N = SIM.max_agents


def _always(action: int):
    def policy(obs: np.ndarray, mask: np.ndarray, beta: np.ndarray) -> np.ndarray:
        assert obs.shape[1:] == (N, SIM.num_features) and mask.shape == obs.shape[:2]
        assert len(beta) == len(obs)
        return np.full(len(obs), action, np.int64)

    return policy


def _crossing() -> object:
    """The ego and one agent on crossing paths: both going at once collide."""
    return collision_episodes(GenericEpisodes(NET), np.random.default_rng(5), 1, 1)[0]


def test_known_outcomes_of_hand_built_scenes() -> None:
    crossing, alone = _crossing(), alone_record(0).spec
    specs = [crossing, alone]
    both = controlled_vehicles(specs, N, count=2)
    assert both[0, :2].all() and both[1, 0] and both.sum() == 3
    go = fleet_rollout(NET, SIM, _always(1), specs, both, num_worlds=1)
    # Both vehicles of the crossing go and hit each other; the lone ego reaches its goal.
    assert list(go.outcome[0, :2]) == [K.COLLISION, K.COLLISION]
    assert list(go.partner[0, :2]) == [1, 0]
    assert go.outcome[1, 0] == K.SUCCESS and go.partner[1, 0] == -1
    assert (go.outcome[:, 2:] == K.EMPTY).all() and (go.outcome[1, 1:] == K.EMPTY).all()
    assert go.finish_step[0, 0] == go.finish_step[0, 1] == go.steps[0]
    assert go.finish_step[1, 0] == go.steps[1] > 0
    m = fleet_metrics(go, SIM.dt)
    rates = {k: m["all"][k] for k in ("vehicles", "success", "collision", "timeout")}
    assert rates == pytest.approx(
        {"vehicles": 3, "success": 100 / 3, "collision": 200 / 3, "timeout": 0.0}
    )
    # Episodes are the clusters of the intervals: two episodes, one with both collisions.
    low, high = m["all"]["collision_interval"]
    assert 0.0 <= low <= 200 / 3 <= high <= 100.0
    assert m["all"]["timeout_interval"] == [0.0, 0.0] and m["oracle"]["success_interval"] is None
    assert m["learned"]["vehicles"] == 3 and m["oracle"]["vehicles"] == 0
    assert m["collisions"]["learned-learned"] == 1 and m["collisions"]["learned-oracle"] == 0
    assert m["collisions"]["per_100_vehicles"] == pytest.approx(100 / 3)
    minutes = (go.steps[0] + go.steps[1]) * SIM.dt / 60
    assert m["finished_per_minute"] == pytest.approx(1 / minutes)
    # A lone ego that never goes times out at the limit; so does nobody else.
    stop = fleet_rollout(NET, SIM, _always(0), [alone], controlled_vehicles([alone], N, count=1))
    assert stop.outcome[0, 0] == K.TIMEOUT and stop.steps[0] == SIM.max_steps
    assert fleet_metrics(stop, SIM.dt)["all"]["timeout"] == 100.0
    # The all-Oracle fleet needs no policy: the Oracle yields, and both vehicles get through.
    nobody = controlled_vehicles([crossing], N, count=0)
    oracle = fleet_rollout(NET, SIM, None, [crossing], nobody)
    assert list(oracle.outcome[0, :2]) == [K.SUCCESS, K.SUCCESS]
    assert fleet_metrics(oracle, SIM.dt)["oracle"]["success"] == 100.0
    # One learned vehicle beside an Oracle: a collision between them is learned-oracle.
    one = controlled_vehicles([crossing], N, count=1)
    mixed = fleet_metrics(fleet_rollout(NET, SIM, _always(1), [crossing], one), SIM.dt)
    assert mixed["learned"]["vehicles"] == 1 and mixed["oracle"]["vehicles"] == 1
    assert mixed["collisions"]["learned-learned"] == 0


def test_rates_by_number_of_agents() -> None:
    """The hand-built scenes grouped by their agents: the lone ego's episode (0 agents) and the
    crossing's (1 agent), each group's rates its own episode's."""
    crossing, alone = _crossing(), alone_record(0).spec
    specs = [crossing, alone, crossing]
    records = fleet_rollout(NET, SIM, _always(1), specs, controlled_vehicles(specs, N, count=2))
    groups = fleet_metrics_by_agents(records, specs, SIM.dt)
    assert list(groups) == ["0", "1"]
    assert groups["0"]["episodes"] == 1 and groups["0"]["all"]["success"] == 100.0
    assert groups["1"]["episodes"] == 2 and groups["1"]["all"]["vehicles"] == 4
    assert groups["1"]["all"]["collision"] == 100.0
    assert groups["1"]["collisions"]["learned-learned"] == 2
    with pytest.raises(ConfigError, match="2 episodes for records of 3"):
        fleet_metrics_by_agents(records, specs[:2], SIM.dt)


def test_results_do_not_depend_on_the_batch() -> None:
    specs = [GenericEpisodes(NET).draw(np.random.default_rng(k), 6) for k in range(5)]
    learned = controlled_vehicles(specs, N, share=0.5, seed=3)
    a = fleet_rollout(NET, SIM, _always(1), specs, learned, num_worlds=2)
    b = fleet_rollout(NET, SIM, _always(1), specs, learned, num_worlds=64)
    for name in ("outcome", "partner", "finish_step", "steps"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert (a.outcome != K.RUNNING).all()


def test_a_hook_sees_every_step_and_changes_nothing() -> None:
    """A recorder beside the rollout: each batch's steps before and after, in order, and the
    records bit for bit those of a rollout without one."""
    specs = [GenericEpisodes(NET).draw(np.random.default_rng(k), 6) for k in range(3)]
    learned = controlled_vehicles(specs, N, share=0.5, seed=3)

    class Steps:
        def __init__(self) -> None:
            self.calls: list[tuple[str, int, int]] = []

        def before_step(
            self, world: World, first: int, actions: np.ndarray, controlled: np.ndarray
        ) -> None:
            assert actions.shape == controlled.shape == (world.num_worlds, N)
            rows = min(world.num_worlds, len(specs) - first)
            np.testing.assert_array_equal(controlled[:rows], learned[first : first + rows])
            self.calls.append(("before", first, int(world.state.t.max())))

        def after_step(self, world: World, first: int) -> None:
            self.calls.append(("after", first, int(world.state.t.max())))

    hook = Steps()
    seen = fleet_rollout(NET, SIM, _always(1), specs, learned, num_worlds=2, hook=hook)
    plain = fleet_rollout(NET, SIM, _always(1), specs, learned, num_worlds=2)
    for name in ("outcome", "learned", "partner", "finish_step", "steps"):
        np.testing.assert_array_equal(getattr(seen, name), getattr(plain, name))
    first_batch = int(plain.steps[:2].max())
    assert len(hook.calls) == 2 * (first_batch + int(plain.steps[2]))
    assert hook.calls[:2] == [("before", 0, 0), ("after", 0, 1)]
    assert hook.calls[2 * first_batch] == ("before", 2, 0)


def test_controlled_vehicles_by_count_and_share() -> None:
    specs = [GenericEpisodes(NET).draw(np.random.default_rng(k), 7) for k in range(4)]
    half = controlled_vehicles(specs, N, share=0.5, seed=1)
    assert (half.sum(axis=1) == 4).all()  # 8 vehicles each: half of them
    np.testing.assert_array_equal(half, controlled_vehicles(specs, N, share=0.5, seed=1))
    assert not np.array_equal(half, controlled_vehicles(specs, N, share=0.5, seed=2))
    assert controlled_vehicles(specs, N, share=1.0).sum() == 32
    assert controlled_vehicles(specs, N, count=30).sum() == 32
    for kwargs in ({}, {"count": 1, "share": 0.5}, {"count": -1}, {"share": 1.5}):
        with pytest.raises(ConfigError):
            controlled_vehicles(specs, N, **kwargs)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="need a policy"):
        fleet_rollout(NET, SIM, None, specs, half)


def test_eval_controlled_runs_a_fleet_or_refuses_in_one_line(
    tmp_path: object, capsys: pytest.CaptureFixture[str]
) -> None:
    import json
    from pathlib import Path

    from midas.cli import main
    from tests.learn.scenes import write_must_stop_suite

    suite = write_must_stop_suite(Path(str(tmp_path)) / "suite")
    base = ["eval", "--dataset", "validation", "--datasets-dir", str(suite), "--json", "-"]
    assert main([*base, "--planner", "oracle", "--controlled", "all"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["planner"] == "oracle" and result["episodes"] == 16
    assert result["all"]["vehicles"] == 48 and result["learned"]["vehicles"] == 0
    assert set(result["collisions"]) == {
        "learned-learned", "learned-oracle", "oracle-oracle", "per_100_vehicles"
    }  # fmt: skip
    for extra, message in (
        (["--planner", "car-follower"], "a fleet is driven by a Q-network"),
        (["--planner", "oracle", "--trials", "3"], "--trials: not with --controlled"),
        (["--planner", "oracle", "--epsilon", "0.1"], "--epsilon: not with --controlled"),
    ):
        assert main([*base, *extra, "--controlled", "2"]) == 2, extra
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*base, "--planner", "oracle", "--controlled", "150%"])
