"""The agents' drivers (``AgentSpec.driver``, ``AgentSpec.ttc_scale``) on hand-drawn scenes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from midas.errors import SpecError
from midas.sim import AgentSpec, EpisodeSpec, SimConfig, World
from midas.sim import kernels as K
from tests.sim.scenes import (
    EAST_STRAIGHT,
    FAR_AWAY,
    NET,
    conflict_point,
    go,
    make_spec,
    stop,
    world_with,
)

CFG = SimConfig()
V0 = CFG.speed(0.0)  # 8.3 m/s


def _with_agent(spec: EpisodeSpec, k: int, **fields: object) -> EpisodeSpec:
    agents = list(spec.agents)
    agents[k] = dataclasses.replace(agents[k], **fields)  # type: ignore[arg-type]
    return dataclasses.replace(spec, agents=tuple(agents))


def _behind_the_standing_ego(**fields: object) -> World:
    """The ego stands 20 m along the east straight; an agent comes up behind it."""
    spec = make_spec((EAST_STRAIGHT, 20.0, 0.0), [(EAST_STRAIGHT, 1.0, 1.0)])
    return world_with(_with_agent(spec, 0, **fields))


def test_a_car_follower_keeps_its_follow_distance_behind_a_standing_car() -> None:
    world = _behind_the_standing_ego(driver="car-follower")
    st = world.state
    assert st.driver[0, 1] == K.DRIVER_CAR_FOLLOWER and st.ttc_threshold[0, 1] == -1.0
    gaps = []
    for _ in range(60):
        world.step(stop(world))
        assert not st.oracle_stop[0, 1]  # its TTC rule never stops it
        gaps.append(float(np.hypot(*(world.poses()[0, 0, :2] - world.poses()[0, 1, :2]))))
    assert st.outcome[0] == K.RUNNING and st.active[0, 1]
    gap = gaps[-1] - 2.0 * CFG.footprint_radius
    # It stopped at the first step its footprint gap was within the follow distance.
    step = V0 + 2.7 * 1.0
    assert CFG.follow_distance - step * CFG.dt < gap <= CFG.follow_distance
    assert not world.action_taken[0, 1]


def test_a_car_follower_drives_into_a_standing_ego_across_its_path() -> None:
    """The Oracle agent yields to the ego standing in its way at a crossing; the Car Follower,
    which only looks at the car ahead on its own route, runs into it."""
    s_ego, s_agent, _ = conflict_point("B10", "B11")
    ego_route, agent_route = ("B10",), ("B11",)
    spec = make_spec((ego_route, s_ego, 0.0), [(agent_route, max(0.0, s_agent - 15.0), 0.0)])
    outcomes = {}
    for driver in ("oracle", "car-follower"):
        world = world_with(_with_agent(spec, 0, driver=driver))
        for _ in range(60):
            world.step(stop(world))
        outcomes[driver] = int(world.state.outcome[0])
    assert outcomes == {"oracle": K.RUNNING, "car-follower": K.COLLISION}


@pytest.mark.parametrize(("scale", "stops"), [(1.0, False), (2.0, True), (0.0, False)])
def test_the_ttc_scale_scales_the_oracle_threshold(scale: float, stops: bool) -> None:
    """An agent 1.5 s of travel behind a standing car: beyond the threshold 9.2/8.3 = 1.11 s, so
    it still goes; at twice the threshold it already stops; at 0 it yields to no one."""
    d_coll = CFG.collision_distance
    gap = 1.45 * V0 + d_coll
    spec = make_spec((FAR_AWAY, 0.0, 0.0), [(EAST_STRAIGHT, 30.0, 0.0), (EAST_STRAIGHT, 1.0, 0.0)])
    spec = _with_agent(spec, 1, ttc_scale=scale)
    spec = _with_agent(spec, 0, start_s=1.0 + gap)
    world = world_with(spec)
    st = world.state
    assert st.ttc_threshold[0, 2] == pytest.approx(scale * CFG.ttc_travel / V0)
    assert st.ttc_threshold[0, 1] == pytest.approx(CFG.ttc_travel / V0)
    ttc = st.ttc[0, K.HYP_GO_STOP, 2, 1]
    assert ttc == pytest.approx((math.floor((gap - d_coll) / (V0 * CFG.dt)) + 1) * CFG.dt)
    assert CFG.ttc_travel / V0 < ttc <= 2.0 * CFG.ttc_travel / V0
    assert bool(st.oracle_stop[0, 2]) is stops


def test_a_ttc_scale_of_zero_rear_ends_where_the_oracle_follows() -> None:
    for scale, collides in ((1.0, False), (0.0, True)):
        world = _behind_the_standing_ego(ttc_scale=scale)
        for _ in range(60):
            world.step(stop(world))
        assert bool(world.state.outcome[0] == K.COLLISION) is collides


def test_packed_drivers_load_as_load_does() -> None:
    spec = make_spec(
        (FAR_AWAY, 0.0, 0.0),
        [(EAST_STRAIGHT, 1.0, 0.5), (EAST_STRAIGHT, 20.0, -0.5), (EAST_STRAIGHT, 40.0, 0.0)],
    )
    spec = _with_agent(_with_agent(spec, 0, driver="car-follower"), 1, ttc_scale=1.7)
    spec = _with_agent(spec, 2, reaction_steps=2)
    one, many = World(NET, CFG, num_worlds=2), World(NET, CFG, num_worlds=2)
    one.load(1, spec)
    many.load_packed(np.array([1]), np.array([0]), many.pack([spec]))
    for name, value in one.snapshot().items():
        np.testing.assert_array_equal(many.snapshot()[name], value, err_msg=name)
    np.testing.assert_array_equal(one.state.driver[1, :4], [0, 1, 0, 0])
    for _ in range(30):
        one.step(go(one))
        many.step(go(many))
    np.testing.assert_array_equal(one.poses(), many.poses())


def test_a_snapshot_from_before_drivers_restores_every_agent_as_an_oracle() -> None:
    world = _behind_the_standing_ego(driver="car-follower")
    old = {
        k: v for k, v in world.snapshot().items() if k not in ("driver", "reaction", "decisions")
    }
    world.restore(old)
    assert not world.state.driver.any() and not world.state.reaction.any()
    bad = world.snapshot()
    bad["driver"][0, 1] = 7
    with pytest.raises(Exception, match="'driver'"):
        world.restore(bad)


def test_the_multi_agent_step_drives_uncontrolled_car_followers_by_their_rule() -> None:
    world = _behind_the_standing_ego(driver="car-follower")
    controlled = np.zeros((1, CFG.max_agents), np.bool_)
    controlled[0, 0] = True
    actions = np.zeros((1, CFG.max_agents), np.int64)
    for _ in range(60):
        world.step_vehicles(actions, controlled)
    gap = float(np.hypot(*(world.poses()[0, 0, :2] - world.poses()[0, 1, :2])))
    assert world.state.active[0, 1] and gap - 2.0 * CFG.footprint_radius <= CFG.follow_distance


def test_drivers_round_trip_through_files_and_the_defaults_are_not_written() -> None:
    plain = AgentSpec(EAST_STRAIGHT, 1.0, 0.0, 1)
    assert set(plain.to_dict()) == {"route", "start_s", "beta", "agent_id"}
    for agent in (
        dataclasses.replace(plain, driver="car-follower"),
        dataclasses.replace(plain, ttc_scale=0.25),
    ):
        assert AgentSpec.from_dict(agent.to_dict()) == agent


@pytest.mark.parametrize(
    ("who", "fields", "message"),
    [
        ("agent", {"driver": "idm"}, "agent 1: field 'driver' = 'idm' must be one of"),
        ("agent", {"ttc_scale": -0.5}, "agent 1: field 'ttc_scale' = -0.5 must be finite"),
        ("agent", {"ttc_scale": math.inf}, "agent 1: field 'ttc_scale' = inf must be finite"),
        ("agent", {"ttc_scale": "2"}, "agent 1: field 'ttc_scale' must be a number"),
        ("ego", {"driver": "car-follower"}, "ego: it is driven from outside"),
        ("ego", {"ttc_scale": 2.0}, "ego: it is driven from outside"),
    ],
)
def test_bad_drivers_are_refused_naming_the_vehicle(
    who: str, fields: dict[str, object], message: str
) -> None:
    spec = make_spec((FAR_AWAY, 0.0, 0.0), [(EAST_STRAIGHT, 1.0, 0.0)])
    if who == "ego":
        spec = dataclasses.replace(spec, ego=dataclasses.replace(spec.ego, **fields))  # type: ignore[arg-type]
    else:
        spec = _with_agent(spec, 0, **fields)
    with pytest.raises(SpecError, match=message):
        spec.validate(NET, CFG)
    with pytest.raises(SpecError):
        EpisodeSpec.from_dict({**spec.to_dict()}).validate(NET, CFG)


@pytest.mark.parametrize("delay", [1, 3])
def test_a_delayed_agent_acts_on_its_decision_of_delay_steps_before(delay: int) -> None:
    """Behind the standing ego, the Oracle agent without delay stops at some step k; with a
    delay of d steps it goes on until step k + d − 1 and stops at k + d, d steps of travel
    nearer (it stands still afterwards: its decisions since are stops)."""

    def first_stop(world: World) -> tuple[int, float]:
        for t in range(80):
            world.step(stop(world))
            if not world.action_taken[0, 1]:
                return t, float(world.state.s[0, 1])
        raise AssertionError("never stopped")

    prompt = _behind_the_standing_ego()
    delayed = _behind_the_standing_ego(reaction_steps=delay)
    assert delayed.state.reaction[0, 1] == delay
    k, s_prompt = first_stop(prompt)
    k_delayed, s_delayed = first_stop(delayed)
    assert k_delayed == k + delay
    speed = float(prompt.state.speed[0, 1])
    assert s_delayed == pytest.approx(s_prompt + delay * speed * CFG.dt)
    for _ in range(10):
        delayed.step(stop(delayed))
        assert not delayed.action_taken[0, 1] or delayed.state.outcome[0] != K.RUNNING


def test_reaction_delays_are_refused_out_of_range() -> None:
    spec = make_spec((FAR_AWAY, 0.0, 0.0), [(EAST_STRAIGHT, 1.0, 0.0)])
    for bad in (-1, 11, 2.0, True):
        with pytest.raises(SpecError, match="agent 1: field 'reaction_steps'"):
            _with_agent(spec, 0, reaction_steps=bad).validate(NET, CFG)
    ego = dataclasses.replace(spec, ego=dataclasses.replace(spec.ego, reaction_steps=2))
    with pytest.raises(SpecError, match="ego: it is driven from outside"):
        ego.validate(NET, CFG)
    agent = _with_agent(spec, 0, reaction_steps=4).agents[0]
    assert agent.to_dict()["reaction_steps"] == 4
    assert AgentSpec.from_dict(agent.to_dict()) == agent
