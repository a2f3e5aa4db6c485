"""The TTC tables and the Oracle rule, on hand-drawn scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from midas.planners import Oracle
from midas.sim import SimConfig, World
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

V0 = SimConfig().speed(0.0)  # 8.3 m/s
D_COLL = SimConfig().collision_distance


def test_ttc_closed_form_for_a_follower_and_its_leader() -> None:
    gap = 10.0
    spec = make_spec(
        (FAR_AWAY, 0.0, 0.0), [(EAST_STRAIGHT, 2.0, 0.0), (EAST_STRAIGHT, 2.0 + gap, 0.0)]
    )
    world = world_with(spec)
    ttc = world.state.ttc[0]
    follower, leader = 1, 2
    # Follower goes into the stopped leader: first k with gap − k·v·dt < d_coll.
    k = math.floor((gap - D_COLL) / (V0 * 0.1)) + 1
    assert ttc[K.HYP_GO_STOP, follower, leader] == pytest.approx(k * 0.1)
    assert ttc[K.HYP_STOP_GO, leader, follower] == pytest.approx(k * 0.1)
    for hyp in (K.HYP_STOP_GO, K.HYP_GO_GO, K.HYP_CURRENT):
        assert ttc[hyp, follower, leader] == np.inf
    assert ttc[K.HYP_GO_STOP, leader, follower] == np.inf
    # Both are candidates of each other (0.8 s ≤ 9.2/8.3 s); the follower stops, the leader goes.
    assert world.state.oracle_stop[0, follower]
    assert not world.state.oracle_stop[0, leader]
    # Vehicles far apart have no finite TTC.
    assert np.all(ttc[:, 0, 1:3] == np.inf)


def test_follower_behind_a_stopped_car_stops_and_never_hits_it() -> None:
    spec = make_spec((EAST_STRAIGHT, 20.0, 0.0), [(EAST_STRAIGHT, 1.0, 1.0)])
    world = world_with(spec)
    for _ in range(150):
        world.step(stop(world))
    st = world.state
    assert st.outcome[0] == K.TIMEOUT or st.outcome[0] == K.RUNNING
    assert st.active[0, 1]
    assert st.s[0, 1] < st.s[0, 0]
    assert not world.action_taken[0, 1]  # waiting behind the ego
    gap = np.hypot(*(world.poses()[0, 0, :2] - world.poses()[0, 1, :2]))
    assert gap >= D_COLL


def test_a_car_does_not_stop_for_one_behind_it() -> None:
    spec = make_spec((EAST_STRAIGHT, 0.0, 1.0), [(EAST_STRAIGHT, 12.0, -1.0)])
    world = world_with(spec)
    while not world.done[0]:
        assert not world.state.oracle_stop[0, 1]
        world.step(go(world))
        if not world.done[0]:
            assert world.action_taken[0, 1]


def _crossing_scene(offset_b: float = 0.0, beta_b: float = 0.0) -> World:
    """Agents 1 and 2 turn left across each other inside t4 and arrive together."""
    s1, s2, _ = conflict_point("B10", "B11")
    back = 12.0
    a = (("B3", "B10", "B0"), NET.lane("B3").length + s1 - back, 0.0)
    b = (("B5", "B11", "B2"), NET.lane("B5").length + s2 - back - offset_b, beta_b)
    return world_with(make_spec((FAR_AWAY, 0.0, 0.0), [a, b]))


def test_two_agents_arriving_together_exactly_one_yields_and_nobody_collides() -> None:
    world = _crossing_scene()
    first_decision = None
    for _ in range(120):
        stops = world.state.oracle_stop[0, 1:3].copy()
        if first_decision is None and stops.any():
            first_decision = stops
        world.step(go(world))
    assert first_decision is not None
    assert first_decision.sum() == 1
    assert world.state.bg_collisions[0] == 0
    assert not world.state.active[0, 1:3].any()  # both reached their goals


def test_the_crossing_scene_is_a_real_conflict() -> None:
    # When the first agent yields, both going would collide within the horizon.
    world = _crossing_scene()
    while not world.state.oracle_stop[0, 1:3].any():
        world.step(go(world))
    assert world.state.ttc[0, K.HYP_GO_GO, 1, 2] < np.inf


def _symmetric_pair(priority: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Two vehicles on perpendicular straight paths that reach the crossing at the same time."""
    h = 20
    v, dt = 8.0, 0.1
    horizon = np.zeros((2, h + 1, 3))
    k = np.arange(h + 1)
    horizon[0, :, 0] = -10.0 + k * v * dt
    horizon[1, :, 1] = -10.0 + k * v * dt
    horizon[1, :, 2] = math.pi / 2
    world = World(NET, SimConfig(max_agents=2, horizon_steps=h))
    st = world.state
    st.horizon[0] = horizon
    st.active[0] = st.moving[0] = True
    st.priority[0] = priority
    st.ttc_threshold[0] = 9.2 / v
    K.predict_world(st, world._buffers, world._constants, 0)
    ttc, stop = st.ttc[0], st.oracle_stop[0]
    return ttc, stop


def test_ties_go_to_priority() -> None:
    ttc, stop = _symmetric_pair((1.0, 2.0))
    assert ttc[K.HYP_STOP_GO, 0, 1] == ttc[K.HYP_GO_STOP, 0, 1]  # a genuine tie
    assert ttc[K.HYP_GO_GO, 0, 1] < np.inf
    np.testing.assert_array_equal(stop, [False, True])  # smaller value has priority
    _, stop = _symmetric_pair((3.0, 2.5))
    np.testing.assert_array_equal(stop, [True, False])


def test_ego_priority_decides_ties_with_the_ego() -> None:
    s1, s2, _ = conflict_point("B10", "B11")
    back = 12.0
    ego = (("B3", "B10", "B0"), NET.lane("B3").length + s1 - back, 0.0)
    agent = (("B5", "B11", "B2"), NET.lane("B5").length + s2 - back, 0.0)
    decisions = []
    for ego_priority in (0.5, 1.5):
        world = world_with(make_spec(ego, [agent], ego_priority=ego_priority))
        oracle = Oracle()
        while not world.state.oracle_stop[0, :2].any() and not world.done[0]:
            world.step(oracle.act(world))
        decisions.append(world.state.oracle_stop[0, :2].copy())
    for d in decisions:
        assert d.sum() == 1
    t = world.state.ttc[0]
    assert t[K.HYP_STOP_GO, 0, 1] == t[K.HYP_GO_STOP, 0, 1]  # the scene is a genuine tie
    # The ego yields exactly when it ranks after the agent.
    np.testing.assert_array_equal(decisions[0], [False, True])
    np.testing.assert_array_equal(decisions[1], [True, False])


def test_stalemate_breaker_forces_the_heaviest_edge_of_a_cycle() -> None:
    n = 5
    w = np.full((n, n), -1.0)
    w[1, 2], w[2, 3], w[3, 1] = 0.5, 1.5, 0.7  # a cycle 1 → 2 → 3 → 1
    w[4, 1] = 2.0  # 4 waits on the cycle but is not part of it
    act = np.zeros(n, np.bool_)
    active = np.ones(n, np.bool_)
    forced = np.zeros(n, np.bool_)
    K.break_stalemates(w, act, active, forced, np.zeros(n, np.int64), np.zeros(n, np.int64))
    np.testing.assert_array_equal(forced, [False, False, True, False, False])
    np.testing.assert_array_equal(act, forced)


def test_stalemate_breaker_leaves_chains_alone_and_never_forces_the_ego() -> None:
    n = 4
    w = np.full((n, n), -1.0)
    w[1, 2], w[2, 3] = 1.0, 1.0  # a chain
    act = np.zeros(n, np.bool_)
    forced = np.zeros(n, np.bool_)
    scratch = (np.zeros(n, np.int64), np.zeros(n, np.int64))
    K.break_stalemates(w, act, np.ones(n, np.bool_), forced, *scratch)
    assert not forced.any() and not act.any()
    # Close the chain through the standing ego with its heaviest edge: an agent is forced.
    w[3, 0], w[0, 1] = 1.5, 9.0
    K.break_stalemates(w, act, np.ones(n, np.bool_), forced, *scratch)
    np.testing.assert_array_equal(forced, [False, False, False, True])
    # A moving ego is not waiting: no cycle.
    act[:] = [True, False, False, False]
    K.break_stalemates(w, act, np.ones(n, np.bool_), forced, *scratch)
    assert not forced.any()
