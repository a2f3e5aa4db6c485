# mypy: disable-error-code="no-untyped-def"
"""Compiled kernels of the batched world: prediction, TTC tables, the Oracle, stepping, observation.

Every kernel works on one world at a time (``*_world`` functions) and a driver loops over the
worlds, in parallel (``prange``) for large batches and serially for small ones. Worlds never read
each other's state, so world b of a batch evolves exactly as it would alone.

State layout (B worlds, N vehicle slots with the ego in slot 0, R route lanes, H horizon steps):
see :class:`midas.sim.world.WorldState`.

The single-agent step (:func:`step_world`, the ego driven from outside) and the multi-agent step
(:func:`step_vehicles_world`, any set of vehicles driven from outside) share the action noise,
the stalemate breaker, the motion and the reward terms; :func:`observe_world` observes from any
slot.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, prange

from midas.roads.geometry import lane_pose

CIRCLE = 0
RECTANGLE = 1

# Hypotheses of the TTC tables, first axis of ``ttc``: (i, j) = (current, current),
# (stop, go) = τ₀₁, (go, stop) = τ₁₀, (go, go).
HYP_CURRENT, HYP_STOP_GO, HYP_GO_STOP, HYP_GO_GO = 0, 1, 2, 3

# Reward term columns (order of midas.sim.config.REWARD_TERMS).
R_TIME, R_SPEED, R_TIMEOUT, R_STALEMATE, R_COLLISION, R_FOLLOW = range(6)

# Outcomes (EMPTY: no episode loaded in the world; over, but neither terminated nor truncated).
RUNNING, SUCCESS, COLLISION, TIMEOUT, EMPTY = 0, 1, 2, 3, 4

# Geometry parameters (``geom`` array): shape, reach², half length, half width, footprint radius.
G_SHAPE, G_REACH2, G_HALF_L, G_HALF_W, G_RADIUS = range(5)

# Scalar parameters (``params`` array).
(
    P_DT,
    P_MAX_STEPS,
    P_GOAL_TOL,
    P_NOISE,
    P_OBS_RANGE,
    P_STALEMATE_STEPS,
    P_FOLLOW_RANGE,
    P_FOLLOW_WEIGHT,
    P_LOOKAHEAD,
    P_W_TIME,
    P_B_TIME,
    P_W_SPEED,
    P_B_SPEED,
    P_W_TIMEOUT,
    P_B_TIMEOUT,
    P_W_STALE,
    P_B_STALE,
    P_W_COLL,
    P_B_COLL,
    P_POS_SCALE,
    P_VEL_SCALE,
    P_WP_SPACING,
) = range(22)
NUM_PARAMS = 22

# Feature group offsets (``feat_off`` array; −1 when a group is off).
F_POS, F_VEL, F_HEAD, F_WP, F_TTC, F_GAP = range(6)


# --------------------------------------------------------------------------- primitives
@njit(cache=True, inline="always")
def route_pose(
    lane_params: np.ndarray,
    route_lane: np.ndarray,
    route_start: np.ndarray,
    n_lanes: int,
    slot: int,
    s: float,
) -> tuple[float, float, float, int]:
    """Pose on a route at route arc length ``s`` ≥ the start of lane ``slot``: x, y, heading, slot."""
    while slot + 1 < n_lanes and s >= route_start[slot + 1]:
        slot += 1
    x, y, h = lane_pose(lane_params, route_lane[slot], s - route_start[slot])
    return x, y, h, slot


@njit(cache=True, inline="always")
def _rect_overlap(
    x1: float, y1: float, h1: float, x2: float, y2: float, h2: float, a: float, b: float
) -> bool:
    """Separating-axis test of two a×b half-extent rectangles (a along the heading)."""
    dx = x2 - x1
    dy = y2 - y1
    c1, s1 = math.cos(h1), math.sin(h1)
    c2, s2 = math.cos(h2), math.sin(h2)
    for axis in range(4):
        if axis == 0:
            nx, ny = c1, s1
        elif axis == 1:
            nx, ny = -s1, c1
        elif axis == 2:
            nx, ny = c2, s2
        else:
            nx, ny = -s2, c2
        r1 = a * abs(c1 * nx + s1 * ny) + b * abs(-s1 * nx + c1 * ny)
        r2 = a * abs(c2 * nx + s2 * ny) + b * abs(-s2 * nx + c2 * ny)
        if abs(dx * nx + dy * ny) > r1 + r2:
            return False
    return True


@njit(cache=True, inline="always")
def collides(
    geom: np.ndarray, x1: float, y1: float, h1: float, x2: float, y2: float, h2: float
) -> bool:
    """Whether two footprints at these poses collide (circle or oriented-rectangle test)."""
    dx = x2 - x1
    dy = y2 - y1
    if dx * dx + dy * dy >= geom[G_REACH2]:
        return False
    if geom[G_SHAPE] == CIRCLE:
        return True
    return _rect_overlap(x1, y1, h1, x2, y2, h2, geom[G_HALF_L], geom[G_HALF_W])


@njit(cache=True, inline="always")
def uniform_hash(seed: np.uint64, step: int, slot: int) -> float:
    """A uniform draw in [0, 1) fixed by (seed, step, slot): splitmix64 of the combined counter."""
    z = seed ^ (np.uint64(step) * np.uint64(0x9E3779B97F4A7C15))
    z = z ^ (np.uint64(slot) * np.uint64(0xD1B54A32D192ED03))
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def uniform_hash_batch(seed: np.ndarray, step: np.ndarray, slot: int, out: np.ndarray) -> None:
    """``out[b] = uniform_hash(seed[b], step[b], slot)`` for every world b."""
    for b in range(seed.shape[0]):
        out[b] = uniform_hash(seed[b], step[b], slot)


# --------------------------------------------------------------------------- horizon
@njit(cache=True)
def fill_horizon_world(
    lane_params: np.ndarray,
    route_lane: np.ndarray,
    route_start: np.ndarray,
    route_n: np.ndarray,
    s: np.ndarray,
    lane_slot: np.ndarray,
    speed: np.ndarray,
    active: np.ndarray,
    horizon: np.ndarray,
    dt: float,
) -> None:
    """Compute every vehicle's go-hypothesis horizon from scratch: pose at s + k·v·dt, k = 0..H."""
    n_slots, h1, _ = horizon.shape
    for i in range(n_slots):
        if not active[i]:
            continue
        n = route_n[i]
        goal = route_start[i, n]
        slot = lane_slot[i]
        for k in range(h1):
            sk = min(s[i] + k * speed[i] * dt, goal)
            x, y, h, slot = route_pose(lane_params, route_lane[i], route_start[i], n, slot, sk)
            horizon[i, k, 0] = x
            horizon[i, k, 1] = y
            horizon[i, k, 2] = h


# --------------------------------------------------------------------------- prediction + Oracle
@njit(cache=True)
def predict_world(
    active: np.ndarray,
    moving: np.ndarray,
    horizon: np.ndarray,
    priority: np.ndarray,
    ttc_threshold: np.ndarray,
    geom: np.ndarray,
    dt: float,
    ttc: np.ndarray,
    oracle_stop: np.ndarray,
    stop_weight: np.ndarray,
    bbox: np.ndarray,
) -> None:
    """TTC tables for all ordered pairs and the Oracle's decision for every vehicle.

    ``ttc[hyp, i, j]`` (seconds, inf when no collision within the horizon) is the first time at
    which i's and j's footprints collide if i follows the hypothesis's first action and j its
    second. ``oracle_stop[i]`` is True iff some candidate j (a TTC within i's threshold) has
    τ₀₁ > τ₁₀, or τ₀₁ = τ₁₀ and j has priority (a smaller ``priority`` value).
    ``stop_weight[i, j]`` is τ₁₀ when i stops because of j and −1 otherwise (the stalemate
    breaker's graph).
    """
    n_slots, h1, _ = horizon.shape
    reach = math.sqrt(geom[G_REACH2])
    for i in range(n_slots):
        if active[i]:
            bx0 = bx1 = horizon[i, 0, 0]
            by0 = by1 = horizon[i, 0, 1]
            for k in range(1, h1):
                bx0 = min(bx0, horizon[i, k, 0])
                bx1 = max(bx1, horizon[i, k, 0])
                by0 = min(by0, horizon[i, k, 1])
                by1 = max(by1, horizon[i, k, 1])
            bbox[i, 0] = bx0 - reach
            bbox[i, 1] = bx1 + reach
            bbox[i, 2] = by0 - reach
            bbox[i, 3] = by1 + reach
    inf = np.inf
    for i in range(n_slots):
        for j in range(n_slots):
            for q in range(4):
                ttc[q, i, j] = inf
    for i in range(n_slots):
        if not active[i]:
            continue
        for j in range(i + 1, n_slots):
            if not active[j]:
                continue
            # Boxes grown by the full reach on both sides: overlap is necessary for contact.
            if (
                bbox[i, 1] < bbox[j, 0] + reach
                or bbox[j, 1] < bbox[i, 0] + reach
                or bbox[i, 3] < bbox[j, 2] + reach
                or bbox[j, 3] < bbox[i, 2] + reach
            ):
                continue
            xi0, yi0, hi0 = horizon[i, 0, 0], horizon[i, 0, 1], horizon[i, 0, 2]
            xj0, yj0, hj0 = horizon[j, 0, 0], horizon[j, 0, 1], horizon[j, 0, 2]
            t_ss = inf
            if collides(geom, xi0, yi0, hi0, xj0, yj0, hj0):
                t_ss = dt
            t_sg = inf  # i stops, j goes
            t_gs = inf  # i goes, j stops
            t_gg = inf
            for k in range(1, h1):
                xi, yi, hi = horizon[i, k, 0], horizon[i, k, 1], horizon[i, k, 2]
                xj, yj, hj = horizon[j, k, 0], horizon[j, k, 1], horizon[j, k, 2]
                if t_sg == inf and collides(geom, xi0, yi0, hi0, xj, yj, hj):
                    t_sg = k * dt
                if t_gs == inf and collides(geom, xi, yi, hi, xj0, yj0, hj0):
                    t_gs = k * dt
                if t_gg == inf and collides(geom, xi, yi, hi, xj, yj, hj):
                    t_gg = k * dt
                if t_sg < inf and t_gs < inf and t_gg < inf:
                    break
            if moving[i]:  # noqa: SIM108 (kept explicit: the four hypotheses)
                t_cur = t_gg if moving[j] else t_gs
            else:
                t_cur = t_sg if moving[j] else t_ss
            ttc[HYP_CURRENT, i, j] = t_cur
            ttc[HYP_CURRENT, j, i] = t_cur
            ttc[HYP_STOP_GO, i, j] = t_sg
            ttc[HYP_GO_STOP, j, i] = t_sg
            ttc[HYP_GO_STOP, i, j] = t_gs
            ttc[HYP_STOP_GO, j, i] = t_gs
            ttc[HYP_GO_GO, i, j] = t_gg
            ttc[HYP_GO_GO, j, i] = t_gg
    for i in range(n_slots):
        stop = False
        for j in range(n_slots):
            stop_weight[i, j] = -1.0
        if active[i]:
            thr = ttc_threshold[i]
            for j in range(n_slots):
                if j == i or not active[j]:
                    continue
                t01 = ttc[HYP_STOP_GO, i, j]
                t10 = ttc[HYP_GO_STOP, i, j]
                nearest = min(min(ttc[HYP_CURRENT, i, j], t01), min(t10, ttc[HYP_GO_GO, i, j]))
                if nearest > thr:
                    continue
                if t01 > t10 or (t01 == t10 and priority[j] < priority[i]):
                    stop = True
                    stop_weight[i, j] = t10 if t10 < inf else 1e9
        oracle_stop[i] = stop


@njit(cache=True)
def front_gap_world(
    route_lane: np.ndarray,
    route_start: np.ndarray,
    route_n: np.ndarray,
    lane_slot: np.ndarray,
    s: np.ndarray,
    active: np.ndarray,
    horizon: np.ndarray,
    i: int,
    lookahead: float,
    radius: float,
) -> float:
    """Footprint gap (metres) from vehicle i to the nearest vehicle ahead on i's own route.

    A vehicle is ahead if its current lane is one of the lanes of i's route from i's current lane
    on (within ``lookahead`` metres) and it is farther along that route than i. inf if none.
    """
    best = np.inf
    n_slots = active.shape[0]
    xi, yi = horizon[i, 0, 0], horizon[i, 0, 1]
    for j in range(n_slots):
        if j == i or not active[j]:
            continue
        lane_j = route_lane[j, lane_slot[j]]
        local_j = s[j] - route_start[j, lane_slot[j]]
        for m in range(lane_slot[i], route_n[i]):
            if route_start[i, m] - s[i] > lookahead:
                break
            if route_lane[i, m] == lane_j:
                if route_start[i, m] + local_j > s[i]:
                    dx = horizon[j, 0, 0] - xi
                    dy = horizon[j, 0, 1] - yi
                    gap = math.sqrt(dx * dx + dy * dy) - 2.0 * radius
                    best = min(best, gap)
                break
    return best


@njit(cache=True)
def _break_stalemates(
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
def _advance(
    i: int,
    lane_params: np.ndarray,
    route_lane: np.ndarray,
    route_start: np.ndarray,
    route_n: np.ndarray,
    s: np.ndarray,
    lane_slot: np.ndarray,
    speed: np.ndarray,
    horizon: np.ndarray,
    dt: float,
    goal_tol: float,
) -> bool:
    """Move vehicle i by v·dt along its route (across lane joins) and shift its go-horizon by one
    step; whether it has reached its goal (within ``goal_tol`` of the route's end)."""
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
def _stands_still(
    i: int,
    act: np.ndarray,
    active: np.ndarray,
    horizon: np.ndarray,
    geom: np.ndarray,
    params: np.ndarray,
) -> bool:
    """Whether vehicle i and every vehicle within its observation range stood still this step."""
    if act[i]:
        return False
    xe, ye = horizon[i, 0, 0], horizon[i, 0, 1]
    rng = params[P_OBS_RANGE] + 2.0 * geom[G_RADIUS]
    for j in range(act.shape[0]):
        if j != i and active[j] and act[j]:
            dx = horizon[j, 0, 0] - xe
            dy = horizon[j, 0, 1] - ye
            if dx * dx + dy * dy <= rng * rng:
                return False
    return True


@njit(cache=True, inline="always")
def _reward_terms(
    i: int,
    beta: float,
    went: bool,
    stalemate_count: int,
    collided: bool,
    timed_out: bool,
    route_lane: np.ndarray,
    route_start: np.ndarray,
    route_n: np.ndarray,
    lane_slot: np.ndarray,
    s: np.ndarray,
    active: np.ndarray,
    horizon: np.ndarray,
    geom: np.ndarray,
    params: np.ndarray,
    out: np.ndarray,
) -> None:
    """Vehicle i's reward terms of this step into ``out`` (zeroed before), with its driver type β:
    time; speed when it went; stalemate after ``stalemate_steps`` standstill steps; follow while the
    car ahead on its route is within range; collision; timeout (the last two exclusive)."""
    out[R_TIME] = params[P_W_TIME] * beta + params[P_B_TIME]
    if went:
        out[R_SPEED] = params[P_W_SPEED] * beta + params[P_B_SPEED]
    if stalemate_count >= params[P_STALEMATE_STEPS]:
        out[R_STALEMATE] = params[P_W_STALE] * beta + params[P_B_STALE]
    gap = front_gap_world(
        route_lane,
        route_start,
        route_n,
        lane_slot,
        s,
        active,
        horizon,
        i,
        params[P_LOOKAHEAD],
        geom[G_RADIUS],
    )
    if gap <= params[P_FOLLOW_RANGE]:
        out[R_FOLLOW] = params[P_FOLLOW_WEIGHT] * (math.tanh(max(gap, 0.0) / 2.0) - 1.0)
    if collided:
        out[R_COLLISION] = params[P_W_COLL] * beta + params[P_B_COLL]
    elif timed_out:
        out[R_TIMEOUT] = params[P_W_TIMEOUT] * beta + params[P_B_TIMEOUT]


@njit(cache=True)
def step_world(
    ego_action: int,
    lane_params: np.ndarray,
    route_lane: np.ndarray,
    route_start: np.ndarray,
    route_n: np.ndarray,
    s: np.ndarray,
    lane_slot: np.ndarray,
    speed: np.ndarray,
    beta_ego: float,
    active: np.ndarray,
    moving: np.ndarray,
    horizon: np.ndarray,
    oracle_stop: np.ndarray,
    stop_weight: np.ndarray,
    seed: np.uint64,
    t: np.ndarray,
    outcome: np.ndarray,
    bg_collisions: np.ndarray,
    stalemate_count: np.ndarray,
    reward_terms: np.ndarray,
    action_taken: np.ndarray,
    ego_only: np.ndarray,
    forced: np.ndarray,
    removed: np.ndarray,
    queue: np.ndarray,
    parent: np.ndarray,
    geom: np.ndarray,
    params: np.ndarray,
) -> None:
    """Advance one world by one step (skipped when its episode is over); fills ``reward_terms``.

    Order: actions (ego given, agents by the Oracle), stalemate breaker, action noise, motion along
    the routes, goals, collisions, reward terms, time limit. ``t``, ``outcome``, ``bg_collisions``
    and ``stalemate_count`` are length-1 views into the batch arrays; ``ego_only`` is the (N,)
    mask of slot 0.
    """
    for q in range(reward_terms.shape[0]):
        reward_terms[q] = 0.0
    if outcome[0] != RUNNING:
        return
    n_slots = active.shape[0]
    act = action_taken
    for i in range(n_slots):
        act[i] = False
        if active[i]:
            act[i] = not oracle_stop[i]
    act[0] = ego_action != 0
    _break_stalemates(stop_weight, act, active, forced, queue, parent, ego_only)
    _apply_noise(seed, t[0], act, active, ego_only, params[P_NOISE])
    dt = params[P_DT]
    goal_tol = params[P_GOAL_TOL]
    ego_done = False
    for i in range(n_slots):
        removed[i] = False
        if not active[i]:
            continue
        moving[i] = act[i]
        if not act[i]:
            continue
        if _advance(
            i,
            lane_params,
            route_lane,
            route_start,
            route_n,
            s,
            lane_slot,
            speed,
            horizon,
            dt,
            goal_tol,
        ):
            if i == 0:
                ego_done = True
                outcome[0] = SUCCESS
            else:
                removed[i] = True
    for i in range(1, n_slots):
        if removed[i]:
            active[i] = False
            removed[i] = False
    ego_collision = False
    if not ego_done:
        for i in range(n_slots):
            if not active[i]:
                continue
            for j in range(i + 1, n_slots):
                if not active[j]:
                    continue
                if collides(
                    geom,
                    horizon[i, 0, 0],
                    horizon[i, 0, 1],
                    horizon[i, 0, 2],
                    horizon[j, 0, 0],
                    horizon[j, 0, 1],
                    horizon[j, 0, 2],
                ):
                    if i == 0:
                        ego_collision = True
                    else:
                        removed[i] = True
                        removed[j] = True
        for i in range(1, n_slots):
            if removed[i]:
                active[i] = False
                bg_collisions[0] += 1
    t[0] += 1
    # Stalemate: the ego and everyone in its observation range stood still this step.
    still = _stands_still(0, act, active, horizon, geom, params)
    stalemate_count[0] = stalemate_count[0] + 1 if still else 0
    timed_out = not ego_collision and outcome[0] == RUNNING and t[0] >= params[P_MAX_STEPS]
    _reward_terms(
        0,
        beta_ego,
        act[0],
        stalemate_count[0],
        ego_collision,
        timed_out,
        route_lane,
        route_start,
        route_n,
        lane_slot,
        s,
        active,
        horizon,
        geom,
        params,
        reward_terms,
    )
    if ego_collision:
        outcome[0] = COLLISION
    elif timed_out:
        outcome[0] = TIMEOUT


@njit(cache=True)
def step_vehicles_world(
    actions: np.ndarray,
    controlled: np.ndarray,
    lane_params: np.ndarray,
    route_lane: np.ndarray,
    route_start: np.ndarray,
    route_n: np.ndarray,
    s: np.ndarray,
    lane_slot: np.ndarray,
    speed: np.ndarray,
    beta: np.ndarray,
    active: np.ndarray,
    moving: np.ndarray,
    horizon: np.ndarray,
    oracle_stop: np.ndarray,
    stop_weight: np.ndarray,
    seed: np.uint64,
    t: np.ndarray,
    outcome: np.ndarray,
    bg_collisions: np.ndarray,
    vehicle_outcome: np.ndarray,
    vehicle_stalemate: np.ndarray,
    vehicle_reward_terms: np.ndarray,
    action_taken: np.ndarray,
    live: np.ndarray,
    forced: np.ndarray,
    removed: np.ndarray,
    queue: np.ndarray,
    parent: np.ndarray,
    geom: np.ndarray,
    params: np.ndarray,
) -> None:
    """Advance one world by one multi-agent step (skipped when its episode is over).

    Every vehicle with ``controlled[i]`` takes ``actions[i]`` (never flipped by noise, never forced
    by the stalemate breaker); the others act by the Oracle. Then motion; a vehicle reaching its
    goal leaves the world (outcome success); every vehicle of a colliding pair leaves it (outcome
    collision; Oracle-driven ones count as background collisions); each controlled vehicle that
    was running gets its reward terms with its own β (:func:`_reward_terms`) and its own stalemate
    count; at the time limit the running ones time out. The world's episode is over when no
    controlled vehicle is running: ``outcome`` is then timeout if one timed out, else collision if
    one collided, else success. ``t``, ``outcome`` and ``bg_collisions`` are length-1 views.
    """
    n_slots = active.shape[0]
    for i in range(n_slots):
        for q in range(vehicle_reward_terms.shape[1]):
            vehicle_reward_terms[i, q] = 0.0
    if outcome[0] != RUNNING:
        return
    act = action_taken
    for i in range(n_slots):
        live[i] = controlled[i] and active[i] and vehicle_outcome[i] == RUNNING
        if controlled[i]:
            act[i] = active[i] and actions[i] != 0
        else:
            act[i] = active[i] and not oracle_stop[i]
    _break_stalemates(stop_weight, act, active, forced, queue, parent, controlled)
    _apply_noise(seed, t[0], act, active, controlled, params[P_NOISE])
    dt = params[P_DT]
    goal_tol = params[P_GOAL_TOL]
    for i in range(n_slots):
        removed[i] = False
        if not active[i]:
            continue
        moving[i] = act[i]
        if act[i] and _advance(
            i,
            lane_params,
            route_lane,
            route_start,
            route_n,
            s,
            lane_slot,
            speed,
            horizon,
            dt,
            goal_tol,
        ):
            vehicle_outcome[i] = SUCCESS
            removed[i] = True
    for i in range(n_slots):
        if removed[i]:
            active[i] = False
            removed[i] = False
    for i in range(n_slots):
        if not active[i]:
            continue
        for j in range(i + 1, n_slots):
            if active[j] and collides(
                geom,
                horizon[i, 0, 0],
                horizon[i, 0, 1],
                horizon[i, 0, 2],
                horizon[j, 0, 0],
                horizon[j, 0, 1],
                horizon[j, 0, 2],
            ):
                removed[i] = True
                removed[j] = True
    for i in range(n_slots):
        if removed[i]:
            active[i] = False
            vehicle_outcome[i] = COLLISION
            if not controlled[i]:
                bg_collisions[0] += 1
    t[0] += 1
    limit = t[0] >= params[P_MAX_STEPS]
    for i in range(n_slots):
        if not live[i]:
            continue
        still = _stands_still(i, act, active, horizon, geom, params)
        vehicle_stalemate[i] = vehicle_stalemate[i] + 1 if still else 0
        timed_out = limit and vehicle_outcome[i] == RUNNING
        _reward_terms(
            i,
            beta[i],
            act[i],
            vehicle_stalemate[i],
            vehicle_outcome[i] == COLLISION,
            timed_out,
            route_lane,
            route_start,
            route_n,
            lane_slot,
            s,
            active,
            horizon,
            geom,
            params,
            vehicle_reward_terms[i],
        )
        if timed_out:
            vehicle_outcome[i] = TIMEOUT
    any_timeout = False
    any_collision = False
    for i in range(n_slots):
        if controlled[i]:
            if vehicle_outcome[i] == RUNNING:
                return
            any_timeout = any_timeout or vehicle_outcome[i] == TIMEOUT
            any_collision = any_collision or vehicle_outcome[i] == COLLISION
    if any_timeout:
        outcome[0] = TIMEOUT
    elif any_collision:
        outcome[0] = COLLISION
    else:
        outcome[0] = SUCCESS


# --------------------------------------------------------------------------- observation
@njit(cache=True)
def observe_world(
    lane_params: np.ndarray,
    route_lane: np.ndarray,
    route_start: np.ndarray,
    route_n: np.ndarray,
    s: np.ndarray,
    lane_slot: np.ndarray,
    speed: np.ndarray,
    active: np.ndarray,
    moving: np.ndarray,
    horizon: np.ndarray,
    ttc: np.ndarray,
    geom: np.ndarray,
    params: np.ndarray,
    feat_off: np.ndarray,
    num_waypoints: int,
    ego: int,
    obs: np.ndarray,
    mask: np.ndarray,
    order: np.ndarray,
    dist: np.ndarray,
) -> None:
    """The observation of vehicle ``ego`` (slot 0 for the ego; any slot in the multi-agent env):
    rows of that vehicle (row 0) and the other vehicles in its range, nearest first.

    Features are in that vehicle's frame (x forward, y left), scaled and clipped to [−1, 1]; their
    groups are :data:`midas.sim.config.FEATURE_GROUPS` (the columns of each:
    ``World.feature_slices``).
    """
    n_slots = active.shape[0]
    n_feat = obs.shape[1]
    for r in range(n_slots):
        mask[r] = False
        for f in range(n_feat):
            obs[r, f] = 0.0
    radius = geom[G_RADIUS]
    xe, ye, he = horizon[ego, 0, 0], horizon[ego, 0, 1], horizon[ego, 0, 2]
    ce, se = math.cos(he), math.sin(he)
    ve = speed[ego] if moving[ego] else 0.0
    vex, vey = ve * ce, ve * se
    rng = params[P_OBS_RANGE] + 2.0 * radius
    count = 0
    for j in range(n_slots):
        if j == ego or not active[j]:
            continue
        dx = horizon[j, 0, 0] - xe
        dy = horizon[j, 0, 1] - ye
        d = math.sqrt(dx * dx + dy * dy)
        if d <= rng:
            # Insertion sort by distance, then by slot.
            pos = count
            while pos > 0 and dist[pos - 1] > d:
                dist[pos] = dist[pos - 1]
                order[pos] = order[pos - 1]
                pos -= 1
            dist[pos] = d
            order[pos] = j
            count += 1
    pscale = params[P_POS_SCALE]
    vscale = params[P_VEL_SCALE]
    spacing = params[P_WP_SPACING]
    for r in range(count + 1):
        j = ego if r == 0 else order[r - 1]
        mask[r] = True
        xj, yj, hj = horizon[j, 0, 0], horizon[j, 0, 1], horizon[j, 0, 2]
        if feat_off[F_POS] >= 0:
            dx, dy = xj - xe, yj - ye
            obs[r, feat_off[F_POS]] = _clip1((ce * dx + se * dy) / pscale)
            obs[r, feat_off[F_POS] + 1] = _clip1((-se * dx + ce * dy) / pscale)
        if feat_off[F_VEL] >= 0:
            vj = speed[j] if moving[j] else 0.0
            if j == ego:
                rvx, rvy = vex, vey  # the observer's own velocity
            else:
                rvx, rvy = vj * math.cos(hj) - vex, vj * math.sin(hj) - vey
            obs[r, feat_off[F_VEL]] = _clip1((ce * rvx + se * rvy) / vscale)
            obs[r, feat_off[F_VEL] + 1] = _clip1((-se * rvx + ce * rvy) / vscale)
        if feat_off[F_HEAD] >= 0:
            obs[r, feat_off[F_HEAD]] = math.cos(hj - he)
            obs[r, feat_off[F_HEAD] + 1] = math.sin(hj - he)
        if feat_off[F_WP] >= 0:
            n = route_n[j]
            goal = route_start[j, n]
            slot = lane_slot[j]
            for k in range(num_waypoints):
                sk = min(s[j] + (k + 1) * spacing, goal)
                x, y, _h, slot = route_pose(lane_params, route_lane[j], route_start[j], n, slot, sk)
                dx, dy = x - xe, y - ye
                obs[r, feat_off[F_WP] + 2 * k] = _clip1((ce * dx + se * dy) / pscale)
                obs[r, feat_off[F_WP] + 2 * k + 1] = _clip1((-se * dx + ce * dy) / pscale)
        if feat_off[F_TTC] >= 0:
            for q in range(4):
                tau = ttc[q, ego, j] if j != ego else np.inf
                obs[r, feat_off[F_TTC] + q] = 1.0 if tau == np.inf else math.tanh(tau / 2.0)
        if feat_off[F_GAP] >= 0 and j != ego:
            obs[r, feat_off[F_GAP]] = math.tanh((dist[r - 1] - 2.0 * radius) / 2.0)


@njit(cache=True, inline="always")
def _clip1(v: float) -> float:
    return min(1.0, max(-1.0, v))


# --------------------------------------------------------------------------- batch drivers
def _make_drivers(parallel: bool):
    loop = prange if parallel else range

    def predict_batch(
        which,
        lane_params,
        route_lane,
        route_start,
        route_n,
        s,
        lane_slot,
        active,
        moving,
        horizon,
        priority,
        ttc_threshold,
        geom,
        dt,
        ttc,
        oracle_stop,
        stop_weight,
        bbox,
        front_gap,
        lookahead,
    ):
        for b in loop(which.shape[0]):
            if not which[b]:
                continue
            predict_world(
                active[b],
                moving[b],
                horizon[b],
                priority[b],
                ttc_threshold[b],
                geom,
                dt,
                ttc[b],
                oracle_stop[b],
                stop_weight[b],
                bbox[b],
            )
            front_gap[b] = front_gap_world(
                route_lane[b],
                route_start[b],
                route_n[b],
                lane_slot[b],
                s[b],
                active[b],
                horizon[b],
                0,
                lookahead,
                geom[G_RADIUS],
            )

    def step_batch(
        ego_action,
        lane_params,
        route_lane,
        route_start,
        route_n,
        s,
        lane_slot,
        speed,
        beta,
        active,
        moving,
        horizon,
        oracle_stop,
        stop_weight,
        seed,
        t,
        outcome,
        bg_collisions,
        stalemate_count,
        reward_terms,
        action_taken,
        ego_only,
        forced,
        removed,
        queue,
        parent,
        geom,
        params,
    ):
        for b in loop(ego_action.shape[0]):
            step_world(
                ego_action[b],
                lane_params,
                route_lane[b],
                route_start[b],
                route_n[b],
                s[b],
                lane_slot[b],
                speed[b],
                beta[b, 0],
                active[b],
                moving[b],
                horizon[b],
                oracle_stop[b],
                stop_weight[b],
                seed[b],
                t[b : b + 1],
                outcome[b : b + 1],
                bg_collisions[b : b + 1],
                stalemate_count[b : b + 1],
                reward_terms[b],
                action_taken[b],
                ego_only,
                forced[b],
                removed[b],
                queue[b],
                parent[b],
                geom,
                params,
            )

    def observe_batch(
        which,
        lane_params,
        route_lane,
        route_start,
        route_n,
        s,
        lane_slot,
        speed,
        active,
        moving,
        horizon,
        ttc,
        geom,
        params,
        feat_off,
        num_waypoints,
        obs,
        mask,
        order,
        dist,
    ):
        for b in loop(which.shape[0]):
            if not which[b]:
                continue
            observe_world(
                lane_params,
                route_lane[b],
                route_start[b],
                route_n[b],
                s[b],
                lane_slot[b],
                speed[b],
                active[b],
                moving[b],
                horizon[b],
                ttc[b],
                geom,
                params,
                feat_off,
                num_waypoints,
                0,
                obs[b],
                mask[b],
                order[b],
                dist[b],
            )

    def step_vehicles_batch(
        actions,
        controlled,
        lane_params,
        route_lane,
        route_start,
        route_n,
        s,
        lane_slot,
        speed,
        beta,
        active,
        moving,
        horizon,
        oracle_stop,
        stop_weight,
        seed,
        t,
        outcome,
        bg_collisions,
        vehicle_outcome,
        vehicle_stalemate,
        vehicle_reward_terms,
        action_taken,
        live,
        forced,
        removed,
        queue,
        parent,
        geom,
        params,
    ):
        for b in loop(actions.shape[0]):
            step_vehicles_world(
                actions[b],
                controlled[b],
                lane_params,
                route_lane[b],
                route_start[b],
                route_n[b],
                s[b],
                lane_slot[b],
                speed[b],
                beta[b],
                active[b],
                moving[b],
                horizon[b],
                oracle_stop[b],
                stop_weight[b],
                seed[b],
                t[b : b + 1],
                outcome[b : b + 1],
                bg_collisions[b : b + 1],
                vehicle_outcome[b],
                vehicle_stalemate[b],
                vehicle_reward_terms[b],
                action_taken[b],
                live[b],
                forced[b],
                removed[b],
                queue[b],
                parent[b],
                geom,
                params,
            )

    def observe_vehicles_batch(
        observers,
        lane_params,
        route_lane,
        route_start,
        route_n,
        s,
        lane_slot,
        speed,
        active,
        moving,
        horizon,
        ttc,
        geom,
        params,
        feat_off,
        num_waypoints,
        obs,
        mask,
        order,
        dist,
    ):
        for b in loop(observers.shape[0]):
            for m in range(observers.shape[1]):
                e = observers[b, m]
                if e < 0:
                    obs[b, m] = 0.0
                    mask[b, m] = False
                    continue
                observe_world(
                    lane_params,
                    route_lane[b],
                    route_start[b],
                    route_n[b],
                    s[b],
                    lane_slot[b],
                    speed[b],
                    active[b],
                    moving[b],
                    horizon[b],
                    ttc[b],
                    geom,
                    params,
                    feat_off,
                    num_waypoints,
                    e,
                    obs[b, m],
                    mask[b, m],
                    order[b],
                    dist[b],
                )

    def jit(fn: Any) -> Any:
        return njit(cache=True, parallel=parallel)(fn)

    return (
        jit(predict_batch),
        jit(step_batch),
        jit(observe_batch),
        jit(step_vehicles_batch),
        jit(observe_vehicles_batch),
    )


(
    predict_serial,
    step_serial,
    observe_serial,
    step_vehicles_serial,
    observe_vehicles_serial,
) = _make_drivers(False)
(
    predict_parallel,
    step_parallel,
    observe_parallel,
    step_vehicles_parallel,
    observe_vehicles_parallel,
) = _make_drivers(True)
