# mypy: disable-error-code="no-untyped-def"
"""Prediction: the go-horizons, the TTC tables of the four hypotheses, the Oracle's decisions and
the gap to the car ahead."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from midas.sim.kernels.geometry import contact, route_pose
from midas.sim.kernels.layout import CIRCLE, HYP_CURRENT, HYP_GO_GO, HYP_GO_STOP, HYP_STOP_GO

if TYPE_CHECKING:
    from midas.sim.state import Buffers, Constants, WorldState


@njit(cache=True)
def fill_horizon_world(st: WorldState, c: Constants, b: int) -> None:
    """Compute the go-hypothesis horizon of every vehicle of world b from scratch: its pose at
    s + k·v·dt, k = 0..H."""
    lane_params = c.lane_params
    dt = c.dt
    route_lane, route_start, route_n = st.route_lane[b], st.route_start[b], st.route_n[b]
    s, lane_slot, speed = st.s[b], st.lane_slot[b], st.speed[b]
    active, horizon = st.active[b], st.horizon[b]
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


@njit(cache=True, inline="always")
def _pair_tables(st: WorldState, buf: Buffers, c: Constants, b: int, rect: bool) -> None:
    """The TTC tables of every pair of world b whose horizon boxes (``buf.bbox``) meet, with the
    contact test of ``rect`` (:func:`contact`); the other entries stay inf."""
    active, moving, horizon, ttc = st.active[b], st.moving[b], st.horizon[b], st.ttc[b]
    bbox = buf.bbox[b]
    dt = c.dt
    n_slots, h1, _ = horizon.shape
    reach = math.sqrt(c.reach2)
    inf = np.inf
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
            if contact(c, rect, xi0, yi0, hi0, xj0, yj0, hj0):
                t_ss = dt
            t_sg = inf  # i stops, j goes
            t_gs = inf  # i goes, j stops
            t_gg = inf
            for k in range(1, h1):
                xi, yi, hi = horizon[i, k, 0], horizon[i, k, 1], horizon[i, k, 2]
                xj, yj, hj = horizon[j, k, 0], horizon[j, k, 1], horizon[j, k, 2]
                if t_sg == inf and contact(c, rect, xi0, yi0, hi0, xj, yj, hj):
                    t_sg = k * dt
                if t_gs == inf and contact(c, rect, xi, yi, hi, xj0, yj0, hj0):
                    t_gs = k * dt
                if t_gg == inf and contact(c, rect, xi, yi, hi, xj, yj, hj):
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


@njit(cache=True)
def predict_world(st: WorldState, buf: Buffers, c: Constants, b: int) -> None:
    """World b's TTC tables for all ordered pairs, the Oracle's decision for every vehicle and the
    gap from the ego to the car ahead (``st.front_gap[b]``).

    ``ttc[hyp, i, j]`` (seconds, inf when no collision within the horizon) is the first time at
    which i's and j's footprints collide if i follows the hypothesis's first action and j its
    second. ``oracle_stop[i]`` is True iff some candidate j (a TTC within i's threshold) has
    τ₀₁ > τ₁₀, or τ₀₁ = τ₁₀ and j has priority (a smaller ``priority`` value).
    ``stop_weight[i, j]`` is τ₁₀ when i stops because of j and −1 otherwise (the stalemate
    breaker's graph).
    """
    active, horizon = st.active[b], st.horizon[b]
    priority, ttc_threshold = st.priority[b], st.ttc_threshold[b]
    ttc, oracle_stop, stop_weight = st.ttc[b], st.oracle_stop[b], st.stop_weight[b]
    bbox = buf.bbox[b]
    n_slots, h1, _ = horizon.shape
    reach = math.sqrt(c.reach2)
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
    # One copy of the pair scan per footprint shape (see ``contact``).
    if c.shape == CIRCLE:
        _pair_tables(st, buf, c, b, False)
    else:
        _pair_tables(st, buf, c, b, True)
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
    st.front_gap[b] = front_gap_world(st, b, 0, c)


@njit(cache=True)
def front_gap_world(st: WorldState, b: int, i: int, c: Constants) -> float:
    """Footprint gap (metres) from vehicle i of world b to the nearest vehicle ahead on i's route.

    A vehicle is ahead if its current lane is one of the lanes of i's route from i's current lane
    on (within ``front_lookahead`` metres) and it is farther along that route than i. inf if none.
    """
    route_lane, route_start, route_n = st.route_lane[b], st.route_start[b], st.route_n[b]
    lane_slot, s, active, horizon = st.lane_slot[b], st.s[b], st.active[b], st.horizon[b]
    lookahead = c.front_lookahead
    radius = c.radius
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
