"""Replays of fleet episodes: the episode the rollout ran, followed by its last vehicle to finish,
on hand-built scenes."""

from __future__ import annotations

import dataclasses
from functools import cache
from typing import cast

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.evaluate.fleet import FleetRecords, controlled_vehicles, fleet_rollout
from midas.evaluate.fleet_replay import fleet_replays, followed_vehicle
from midas.evaluate.runner import observation_reach
from midas.evaluate.trace import SCENE_HYPOTHESIS_INDEX
from midas.scenarios.generic import GenericEpisodes
from midas.sim import SimConfig
from midas.sim import kernels as K
from midas.sim.spec import AgentSpec, EpisodeSpec
from midas.sim.world import OUTCOMES, World
from midas.viz.html import Replay, replay_data
from midas.viz.shapes import lane_polyline
from tests.evaluate.test_fleet import _always, _crossing
from tests.learn.scenes import NET
from tests.viz.replays import oracle_replay

SIM = SimConfig()
N = SIM.max_agents


@cache
def _specs() -> tuple[EpisodeSpec, ...]:
    """The crossing (two vehicles) and three generic episodes of six agents."""
    generic = [GenericEpisodes(NET).draw(np.random.default_rng(k), 6) for k in range(3)]
    return (cast(EpisodeSpec, _crossing()), *generic)


def _learned() -> np.ndarray:
    return controlled_vehicles(_specs(), N, share=0.5, seed=3)


@cache
def _run() -> tuple[FleetRecords, list[Replay]]:
    specs, learned = _specs(), _learned()
    records = fleet_rollout(NET, SIM, _always(1), specs, learned, num_worlds=2)
    titles = [f"episode {e}" for e in range(len(specs))]
    infos = [[("episode", str(e))] for e in range(len(specs))]
    return records, fleet_replays(NET, SIM, _always(1), specs, learned, titles, infos)


def test_a_replay_is_the_episode_the_rollout_ran() -> None:
    records, replays = _run()
    specs, learned = _specs(), _learned()
    assert len(replays) == len(specs)
    followed_elsewhere = 0
    for e, (replay, spec) in enumerate(zip(replays, specs, strict=True)):
        f = followed_vehicle(records.outcome[e], records.learned[e], records.finish_step[e])
        followed_elsewhere += f != 0
        vehicles = len(spec.vehicles)
        assert replay.num_steps == records.steps[e]
        # The followed vehicle is the last to finish, in slot 0 with its id and its route.
        assert records.finish_step[e, f] == records.steps[e] == records.finish_step[e].max()
        assert replay.agent_id[0] == spec.vehicles[f].agent_id
        assert replay.ego_route == spec.vehicles[f].route
        assert replay.outcome == OUTCOMES[int(records.outcome[e, f])]
        info = dict(replay.info)
        driver = "learned" if learned[e, f] else "Oracle"
        assert info["followed"] == (
            f"vehicle id {spec.vehicles[f].agent_id}, the last to finish ({driver})"
        )
        assert info["episode"] == str(e) and info["steps"] == str(records.steps[e])
        assert info["learned"] == f"{int(learned[e].sum())} of {vehicles}"
        counts = {
            name: int((records.outcome[e, :vehicles] == code).sum())
            for name, code in (("success", 1), ("collision", 2), ("timeout", 3))
        }
        assert info["vehicles"] == ", ".join(f"{k} {v}" for k, v in counts.items())
        # Every slot is the same vehicle throughout: ids, learned flags, presence.
        ids = sorted(v.agent_id for v in spec.vehicles)
        assert sorted(replay.agent_id[replay.agent_id >= 0].tolist()) == ids
        assert replay.learned is not None
        slot_of = {v.agent_id: i for i, v in enumerate(spec.vehicles)}
        for k, a in enumerate(replay.agent_id.tolist()):
            if a >= 0:
                assert replay.learned[k] == learned[e, slot_of[a]]
        assert replay.active[:, 0].all() and (replay.active[0] == (replay.agent_id >= 0)).all()
        np.testing.assert_allclose(replay.poses[0, 0, :2], _start(spec.vehicles[f]), atol=1e-6)
        # A learned vehicle's action strip is the policy's (always go), an Oracle's what it did.
        if learned[e, f]:
            assert (replay.ego_action == 1).all()
        np.testing.assert_array_equal(replay.ego_action, replay.executed[:, 0])
        replay.validate(NET)
    assert followed_elsewhere >= 1  # the slots were permuted somewhere


def _start(vehicle: AgentSpec) -> np.ndarray:
    """Where a vehicle starts: x, y, metres."""
    return lane_polyline(NET.lane(vehicle.route[0]), vehicle.start_s)[0]


def test_the_followed_vehicle_s_ttcs_range_and_reward_are_its_own() -> None:
    """Against what a second recorder reads of the same run: the followed vehicle's row of the
    world's TTC table, its reward terms and the vehicles within its reach, slots permuted."""
    records, replays = _run()
    specs, learned = _specs(), _learned()
    # A learned vehicle, not the ego, with neighbours on a collision course.
    e = next(
        k
        for k, r in enumerate(replays)
        if r.agent_id[0] != 0
        and r.learned is not None
        and r.learned[0]
        and np.isfinite(r.ttc).any()
    )
    f = followed_vehicle(records.outcome[e], records.learned[e], records.finish_step[e])

    class Row:
        def __init__(self) -> None:
            self.ttc: list[np.ndarray] = []
            self.reward: list[float] = []
            self.poses: list[np.ndarray] = []
            self.active: list[np.ndarray] = []

        def before_step(
            self, world: World, first: int, actions: np.ndarray, controlled: np.ndarray
        ) -> None:
            st = world.state
            self.ttc.append(st.ttc[0, SCENE_HYPOTHESIS_INDEX, f].copy())
            self.poses.append(st.horizon[0, :, 0, :2].copy())
            self.active.append(st.active[0].copy())

        def after_step(self, world: World, first: int) -> None:
            self.reward.append(float(world.vehicle_reward_terms[0, f].sum()))

    row = Row()
    fleet_rollout(NET, SIM, _always(1), [specs[e]], learned[e : e + 1], num_worlds=1, hook=row)
    replay = replays[e]
    order = np.array([f, *(j for j in range(N) if j != f)])
    ttc = np.stack(row.ttc)[:, :, order]
    active = np.stack(row.active)[:, order]
    others = active.copy()
    others[:, 0] = False
    np.testing.assert_array_equal(replay.ttc, np.where(others[:, None], ttc, np.inf))
    np.testing.assert_array_equal(replay.reward, row.reward)
    assert np.isfinite(replay.ttc).any() and (replay.reward != 0).all()
    d = np.hypot(*(np.stack(row.poses) - np.stack(row.poses)[:, f : f + 1]).transpose(2, 0, 1))
    near = (d <= observation_reach(SIM)) & np.stack(row.active)
    near[:, f] = False
    np.testing.assert_array_equal(replay.near, near[:, order])


def test_the_followed_vehicle_finishes_last_learned_first_then_lowest_slot() -> None:
    E = K.EMPTY
    outcome = np.array([1, 2, 2, 3, E], np.int8)
    finish = np.array([40, 90, 90, 60, -1])
    assert followed_vehicle(outcome, np.array([0, 0, 0, 0, 0], bool), finish) == 1
    assert followed_vehicle(outcome, np.array([1, 0, 1, 0, 0], bool), finish) == 2
    assert followed_vehicle(outcome, np.array([0, 1, 1, 1, 0], bool), finish) == 1
    with pytest.raises(ConfigError, match="none to follow"):
        followed_vehicle(np.full(3, E, np.int8), np.zeros(3, bool), np.full(3, -1))


def test_an_all_oracle_fleet_has_no_learned_vehicle() -> None:
    spec = _crossing()
    nobody = controlled_vehicles([spec], N, count=0)
    (replay,) = fleet_replays(NET, SIM, None, [spec], nobody, ["oracle"], [()])
    assert replay.learned is not None and not replay.learned.any()
    assert dict(replay.info)["learned"] == "0 of 2"
    assert (replay.reward == 0).all()  # the world rewards only the vehicles a policy drives


def test_only_a_fleet_s_page_holds_learned_vehicles() -> None:
    _, replays = _run()
    data = replay_data(NET, SIM, replays[1])
    assert data["learned"] == replays[1].learned.tolist()  # type: ignore[union-attr]
    assert data["colours"]["learned"] and len(data["learned"]) == N
    single = replay_data(NET, SIM, oracle_replay())
    assert "learned" not in single and "learned" not in single["colours"]
    with pytest.raises(ConfigError, match="'learned' must be an"):
        dataclasses.replace(replays[1], learned=np.zeros(3, bool)).validate()
    with pytest.raises(ConfigError, match="'learned' must be an"):
        dataclasses.replace(replays[1], learned=np.zeros(N, np.int8)).validate()


def test_one_title_info_and_mask_row_per_episode() -> None:
    specs, learned = list(_specs()[:2]), _learned()[:2]
    with pytest.raises(ConfigError, match="one title and one info per episode"):
        fleet_replays(NET, SIM, _always(1), specs, learned, ["a"], [(), ()])
    with pytest.raises(ConfigError, match=r"learned must be an \(2, 26\) bool array"):
        fleet_replays(NET, SIM, _always(1), specs, learned[:1], ["a", "b"], [(), ()])
