# mypy: disable-error-code="no-untyped-def"
"""Stepping: actions, the stalemate breaker, action noise, motion, goals, collisions, reward terms.

The single-agent step (:func:`step_world`, the ego driven from outside) and the multi-agent step
(:func:`step_vehicles_world`, any set of vehicles driven from outside) share the action noise,
the stalemate breaker, the motion and goals (:func:`_move_vehicles`), the collision rule
(:func:`_mark_collisions`), the removal of vehicles from the world (:func:`_remove_marked`) and
the reward terms. They differ where their episodes do: in the single step the ego's success or
collision ends the episode with the ego (and the vehicle it hit) left in the world, and no
collision is looked for once the ego reached its goal.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from midas.sim.kernels.geometry import collides, route_pose
from midas.sim.kernels.hashing import uniform_hash
from midas.sim.kernels.layout import (
    COLLISION,
    DRIVER_CAR_FOLLOWER,
    EMPTY,
    R_COLLISION,
    R_FOLLOW,
    R_SPEED,
    R_STALEMATE,
    R_TIME,
    R_TIMEOUT,
    RUNNING,
    SUCCESS,
    TIMEOUT,
)
from midas.sim.kernels.predict import front_gap_world

if TYPE_CHECKING:
    from midas.sim.state import Buffers, Constants, WorldState


@njit(cache=True)
def break_stalemates(
    stop_weight: np.ndarray,
    act: np.ndarray,
    active: np.ndarray,
    forced: np.ndarray,
    queue: np.ndarray,
    parent: np.ndarray,
    controlled: np.ndarray | None = None,
) -> None:
    """Force one agent of every cycle of vehicles waiting on each other to go.

    The graph has an edge i → j when vehicle i stands still this step and the Oracle's rule says
    it waits for j (``stop_weight[i, j]`` ≥ 0). Controlled vehicles (the ego; in the multi-agent
    step, every vehicle the caller drives) take part when they stand still, with the edges of the
    Oracle's rule evaluated for them, but are never forced: in each cycle, the source of the
    heaviest edge leaving an Oracle-driven agent (the largest τ₁₀: the most room to go) is forced
    to go and loses its out-edges. Repeat until no cycle is left; a cycle of controlled vehicles
    only is left to them. ``controlled``: (N,) bool; None means the ego (slot 0) only.
    """
    if controlled is None:
        never_forced = np.zeros(act.shape[0], np.bool_)
        never_forced[0] = True
    else:
        never_forced = controlled
    n_slots = act.shape[0]
    for i in range(n_slots):
        forced[i] = False
    for _round in range(n_slots):
        found = False
        for start in range(n_slots):
            if forced[start] or not active[start] or act[start]:
                continue
            # A vehicle that no standing vehicle waits for closes no cycle: skip its search.
            awaited = False
            for j in range(n_slots):
                if stop_weight[j, start] >= 0.0 and not forced[j] and not act[j] and active[j]:
                    awaited = True
                    break
            if not awaited:
                continue
            for v in range(n_slots):
                parent[v] = -2
            head = 0
            tail = 0
            for j in range(n_slots):
                if stop_weight[start, j] >= 0.0 and not forced[j] and not act[j] and active[j]:
                    parent[j] = start
                    queue[tail] = j
                    tail += 1
            closing = -1
            while head < tail:
                u = queue[head]
                head += 1
                if stop_weight[u, start] >= 0.0:
                    closing = u
                    break
                for j in range(n_slots):
                    if (
                        parent[j] == -2
                        and stop_weight[u, j] >= 0.0
                        and not forced[j]
                        and not act[j]
                        and active[j]
                    ):
                        parent[j] = u
                        queue[tail] = j
                        tail += 1
            if closing < 0:
                continue
            # Cycle: start → … → closing → start. Find its heaviest edge leaving an agent.
            best_src = -1
            best_w = -1.0
            if not never_forced[closing]:
                best_src = closing
                best_w = stop_weight[closing, start]
            v = closing
            while v != start:
                p = parent[v]
                if not never_forced[p] and stop_weight[p, v] > best_w:
                    best_w = stop_weight[p, v]
                    best_src = p
                v = p
            if best_src < 0:
                continue
            forced[best_src] = True
            act[best_src] = True
            found = True
            break
        if not found:
            return


@njit(cache=True, inline="always")
def _agent_goes(st: WorldState, c: Constants, b: int, i: int) -> bool:
    """The action of agent i of world b by its driver: the Oracle's (go unless its rule stops it),
    or the Car Follower's (go unless the car ahead on its route is within ``follow_distance``);
    with a reaction delay of d steps, the decision of step t − d (of step 0 while t < d)."""
    if st.driver[b, i] == DRIVER_CAR_FOLLOWER:
        goes = bool(front_gap_world(st, b, i, c) > c.follow_distance)
    else:
        goes = not st.oracle_stop[b, i]
    delay = st.reaction[b, i]
    if delay == 0:
        return goes
    decisions = st.decisions[b, i]
    slots = decisions.shape[0]
    t = st.t[b]
    decisions[t % slots] = goes
    return bool(decisions[max(0, t - delay) % slots])


@njit(cache=True, inline="always")
def _apply_noise(
    seed: np.uint64,
    step: int,
    act: np.ndarray,
    active: np.ndarray,
    controlled: np.ndarray,
    noise: float,
) -> None:
    """Flip each Oracle-driven agent's action with probability ``noise`` (controlled vehicles'
    actions are never flipped)."""
    if noise > 0.0:
        for i in range(act.shape[0]):
            if active[i] and not controlled[i] and uniform_hash(seed, step, i) < noise:
                act[i] = not act[i]


@njit(cache=True, inline="always")
def _advance(st: WorldState, c: Constants, b: int, i: int) -> bool:
    """Move vehicle i of world b by v·dt along its route (across lane joins) and shift its
    go-horizon by one step; whether it has reached its goal (within ``goal_tolerance`` of the
    route's end)."""
    lane_params, dt, goal_tol = c.lane_params, c.dt, c.goal_tolerance
    route_lane, route_start, route_n = st.route_lane[b], st.route_start[b], st.route_n[b]
    s, lane_slot, speed, horizon = st.s[b], st.lane_slot[b], st.speed[b], st.horizon[b]
    h1 = horizon.shape[1]
    n = route_n[i]
    goal = route_start[i, n]
    s_new = min(s[i] + speed[i] * dt, goal)
    s[i] = s_new
    while lane_slot[i] + 1 < n and s_new >= route_start[i, lane_slot[i] + 1]:
        lane_slot[i] += 1
    for k in range(h1 - 1):
        horizon[i, k, 0] = horizon[i, k + 1, 0]
        horizon[i, k, 1] = horizon[i, k + 1, 1]
        horizon[i, k, 2] = horizon[i, k + 1, 2]
    s_end = min(s_new + (h1 - 1) * speed[i] * dt, goal)
    x, y, h, _slot = route_pose(lane_params, route_lane[i], route_start[i], n, lane_slot[i], s_end)
    horizon[i, h1 - 1, 0] = x
    horizon[i, h1 - 1, 1] = y
    horizon[i, h1 - 1, 2] = h
    return bool(s_new >= goal - goal_tol)


@njit(cache=True, inline="always")
def _move_vehicles(
    st: WorldState, c: Constants, b: int, act: np.ndarray, reached: np.ndarray
) -> None:
    """Move every active vehicle of world b that goes this step (``act``: (N,) bool; its
    ``moving`` flag set from it) along its route; mark in ``reached`` ((N,) bool, every slot
    written) the vehicles that reached their goal."""
    active, moving = st.active[b], st.moving[b]
    for i in range(active.shape[0]):
        reached[i] = False
        if not active[i]:
            continue
        moving[i] = act[i]
        if act[i] and _advance(st, c, b, i):
            reached[i] = True


@njit(cache=True, inline="always")
def _touch(c: Constants, horizon: np.ndarray, i: int, j: int) -> bool:
    """Whether the footprints of vehicles i and j (``horizon[:, 0]``: x, y, heading) collide."""
    return collides(
        c,
        horizon[i, 0, 0],
        horizon[i, 0, 1],
        horizon[i, 0, 2],
        horizon[j, 0, 0],
        horizon[j, 0, 1],
        horizon[j, 0, 2],
    )


@njit(cache=True, inline="always")
def _mark_collisions(
    c: Constants, active: np.ndarray, horizon: np.ndarray, hit: np.ndarray, spared: int
) -> bool:
    """The collision rule: mark in ``hit`` ((N,) bool, left as it is elsewhere) both vehicles of
    every pair of active vehicles whose footprints (``horizon[:, 0]``: (N, 3) x, y in metres,
    heading in radians) collide, except the pairs with slot ``spared`` (-1: none): neither of
    those is marked. Whether ``spared`` collides."""
    spared_collides = False
    n_slots = active.shape[0]
    for i in range(n_slots):
        if not active[i]:
            continue
        for j in range(i + 1, n_slots):
            if active[j] and _touch(c, horizon, i, j):
                if i == spared or j == spared:
                    spared_collides = True
                else:
                    hit[i] = True
                    hit[j] = True
    return spared_collides


@njit(cache=True, inline="always")
def _remove_marked(active: np.ndarray, marked: np.ndarray, controlled: np.ndarray) -> int:
    """Take every vehicle marked in ``marked`` ((N,) bool; unmarked after) out of the world: the
    number of them that are Oracle-driven (not ``controlled``, (N,) bool)."""
    oracle_driven = 0
    for i in range(active.shape[0]):
        if marked[i]:
            active[i] = False
            marked[i] = False
            if not controlled[i]:
                oracle_driven += 1
    return oracle_driven


@njit(cache=True, inline="always")
def _record_partners(
    c: Constants, horizon: np.ndarray, marked: np.ndarray, partner: np.ndarray
) -> None:
    """For every vehicle marked in ``marked`` ((N,) bool: just found colliding), the slot of
    the first other marked vehicle whose footprint it touches into ``partner`` ((N,) int)."""
    n_slots = marked.shape[0]
    for i in range(n_slots):
        if not marked[i]:
            continue
        for j in range(n_slots):
            if j != i and marked[j] and _touch(c, horizon, i, j):
                partner[i] = j
                break


@njit(cache=True, inline="always")
def _record_outcome(vehicle_outcome: np.ndarray, marked: np.ndarray, outcome: int) -> None:
    """Set ``outcome`` as the outcome of every vehicle marked in ``marked`` ((N,) bool)."""
    for i in range(marked.shape[0]):
        if marked[i]:
            vehicle_outcome[i] = outcome


@njit(cache=True, inline="always")
def _stands_still(
    i: int,
    act: np.ndarray,
    active: np.ndarray,
    horizon: np.ndarray,
    c: Constants,
) -> bool:
    """Whether vehicle i and every vehicle within its observation range stood still this step."""
    if act[i]:
        return False
    xe, ye = horizon[i, 0, 0], horizon[i, 0, 1]
    rng = c.observation_range + 2.0 * c.radius
    for j in range(act.shape[0]):
        if j != i and active[j] and act[j]:
            dx = horizon[j, 0, 0] - xe
            dy = horizon[j, 0, 1] - ye
            if dx * dx + dy * dy <= rng * rng:
                return False
    return True


@njit(cache=True, inline="always")
def _reward_terms(
    st: WorldState,
    c: Constants,
    b: int,
    i: int,
    went: bool,
    stalemate_count: int,
    collided: bool,
    timed_out: bool,
    out: np.ndarray,
) -> None:
    """The reward terms of vehicle i of world b for this step into ``out`` (zeroed before), with
    its driver type β: time; speed when it went; stalemate after ``stalemate_steps`` standstill
    steps; follow while the car ahead on its route is within range; collision; timeout (the last
    two exclusive)."""
    beta = st.beta[b, i]
    out[R_TIME] = c.time_w * beta + c.time_b
    if went:
        out[R_SPEED] = c.speed_w * beta + c.speed_b
    if stalemate_count >= c.stalemate_steps:
        out[R_STALEMATE] = c.stalemate_w * beta + c.stalemate_b
    gap = front_gap_world(st, b, i, c)
    if gap <= c.follow_reward_range:
        out[R_FOLLOW] = c.follow_weight * (math.tanh(max(gap, 0.0) / 2.0) - 1.0)
    if collided:
        out[R_COLLISION] = c.collision_w * beta + c.collision_b
    elif timed_out:
        out[R_TIMEOUT] = c.timeout_w * beta + c.timeout_b


@njit(cache=True)
def step_world(st: WorldState, buf: Buffers, c: Constants, b: int, ego_action: int) -> None:
    """Advance world b by one step (skipped when its episode is over); fills its reward terms.

    Order: actions (ego given, agents by their drivers), stalemate breaker, action noise, motion along
    the routes, goals, collisions, reward terms, time limit.
    """
    active, horizon = st.active[b], st.horizon[b]
    stop_weight = st.stop_weight[b]
    reward_terms, act = buf.reward_terms[b], buf.action_taken[b]
    forced, removed, queue, parent = buf.forced[b], buf.removed[b], buf.queue[b], buf.parent[b]
    ego_only = c.ego_only
    for q in range(reward_terms.shape[0]):
        reward_terms[q] = 0.0
    if st.outcome[b] != RUNNING:
        return
    n_slots = active.shape[0]
    for i in range(n_slots):
        act[i] = False
        if active[i] and i > 0:
            act[i] = _agent_goes(st, c, b, i)
    act[0] = ego_action != 0
    break_stalemates(stop_weight, act, active, forced, queue, parent, ego_only)
    _apply_noise(st.seed[b], st.t[b], act, active, ego_only, c.action_noise)
    _move_vehicles(st, c, b, act, removed)
    ego_done = bool(removed[0])
    if ego_done:
        # The ego's success ends the episode; it stays in the world (its last observation).
        st.outcome[b] = SUCCESS
        removed[0] = False
    _remove_marked(active, removed, ego_only)
    ego_collision = False
    if not ego_done:
        # The ego's collision ends the episode: the ego and the vehicle it hit stay in the world.
        ego_collision = _mark_collisions(c, active, horizon, removed, 0)
        st.bg_collisions[b] += _remove_marked(active, removed, ego_only)
    st.t[b] += 1
    # Stalemate: the ego and everyone in its observation range stood still this step.
    still = _stands_still(0, act, active, horizon, c)
    st.stalemate_count[b] = st.stalemate_count[b] + 1 if still else 0
    timed_out = not ego_collision and st.outcome[b] == RUNNING and st.t[b] >= c.max_steps
    _reward_terms(
        st, c, b, 0, act[0], st.stalemate_count[b], ego_collision, timed_out, reward_terms
    )
    if ego_collision:
        st.outcome[b] = COLLISION
    elif timed_out:
        st.outcome[b] = TIMEOUT


@njit(cache=True)
def step_vehicles_world(
    st: WorldState,
    buf: Buffers,
    c: Constants,
    b: int,
    actions: np.ndarray,
    controlled: np.ndarray,
    every_vehicle: bool = False,
) -> None:
    """Advance world b by one multi-agent step (skipped when its episode is over).

    Every vehicle with ``controlled[i]`` ((N,) bool) takes ``actions[i]`` ((N,) int, 0 or 1;
    never flipped by noise, never forced by the stalemate breaker); the others act by their
    drivers.
    Then motion; a vehicle reaching its goal leaves the world (outcome success); every vehicle of
    a colliding pair leaves it (outcome collision; Oracle-driven ones count as background
    collisions; each records the slot it hit in ``vehicle_partner``); each controlled vehicle
    that was running gets its reward terms with its own β (:func:`_reward_terms`) and its own
    stalemate count; at the time limit the running ones time out. The world's episode is over
    when no controlled vehicle is running: its outcome is then timeout if one timed out, else
    collision if one collided, else success. With ``every_vehicle`` (a fleet's evaluation) the
    Oracle-driven vehicles count as the controlled ones do: every running vehicle times out at
    the limit, and the episode is over when no vehicle at all is running.
    """
    active, horizon = st.active[b], st.horizon[b]
    stop_weight = st.stop_weight[b]
    vehicle_outcome, vehicle_stalemate = buf.vehicle_outcome[b], buf.vehicle_stalemate[b]
    vehicle_partner = buf.vehicle_partner[b]
    vehicle_reward_terms, act, live = buf.vehicle_reward_terms[b], buf.action_taken[b], buf.live[b]
    forced, removed, queue, parent = buf.forced[b], buf.removed[b], buf.queue[b], buf.parent[b]
    n_slots = active.shape[0]
    for i in range(n_slots):
        for q in range(vehicle_reward_terms.shape[1]):
            vehicle_reward_terms[i, q] = 0.0
    if st.outcome[b] != RUNNING:
        return
    for i in range(n_slots):
        live[i] = controlled[i] and active[i] and vehicle_outcome[i] == RUNNING
        if controlled[i]:
            act[i] = active[i] and actions[i] != 0
        else:
            act[i] = active[i] and _agent_goes(st, c, b, i)
    break_stalemates(stop_weight, act, active, forced, queue, parent, controlled)
    _apply_noise(st.seed[b], st.t[b], act, active, controlled, c.action_noise)
    _move_vehicles(st, c, b, act, removed)
    _record_outcome(vehicle_outcome, removed, SUCCESS)
    _remove_marked(active, removed, controlled)
    _mark_collisions(c, active, horizon, removed, -1)
    _record_partners(c, horizon, removed, vehicle_partner)
    _record_outcome(vehicle_outcome, removed, COLLISION)
    st.bg_collisions[b] += _remove_marked(active, removed, controlled)
    st.t[b] += 1
    limit = st.t[b] >= c.max_steps
    for i in range(n_slots):
        if not live[i]:
            continue
        still = _stands_still(i, act, active, horizon, c)
        vehicle_stalemate[i] = vehicle_stalemate[i] + 1 if still else 0
        timed_out = limit and vehicle_outcome[i] == RUNNING
        _reward_terms(
            st,
            c,
            b,
            i,
            act[i],
            vehicle_stalemate[i],
            vehicle_outcome[i] == COLLISION,
            timed_out,
            vehicle_reward_terms[i],
        )
        if timed_out:
            vehicle_outcome[i] = TIMEOUT
    if every_vehicle and limit:
        for i in range(n_slots):
            if active[i] and vehicle_outcome[i] == RUNNING:
                vehicle_outcome[i] = TIMEOUT
    any_timeout = False
    any_collision = False
    for i in range(n_slots):
        if controlled[i] or (every_vehicle and vehicle_outcome[i] != EMPTY):
            if vehicle_outcome[i] == RUNNING:
                return
            any_timeout = any_timeout or vehicle_outcome[i] == TIMEOUT
            any_collision = any_collision or vehicle_outcome[i] == COLLISION
    if any_timeout:
        st.outcome[b] = TIMEOUT
    elif any_collision:
        st.outcome[b] = COLLISION
    else:
        st.outcome[b] = SUCCESS
