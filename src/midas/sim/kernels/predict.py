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


#: Slack (metres) of the culling tests against the reach-grown boxes: rounding in the boxes' sums
#: never culls a pose the contact test would find within the reach.
_CULL_SLACK = 1e-6


@njit(cache=True, inline="always")
def _first_contact(
    c: Constants, rect: bool, horizon: np.ndarray, i: int, i_goes: bool, j: int, j_goes: bool
) -> float:
    """First time k·dt (k = 1..H, seconds) at which vehicles i and j touch, each at its horizon
    pose k if it goes and at pose 0 if it stops; inf if they never do within the horizon."""
    h1 = horizon.shape[1]
    first = h1
    if rect:
        for k in range(1, h1):
            ki = k if i_goes else 0
            kj = k if j_goes else 0
            if contact(
                c,
                True,
                horizon[i, ki, 0],
                horizon[i, ki, 1],
                horizon[i, ki, 2],
                horizon[j, kj, 0],
                horizon[j, kj, 1],
                horizon[j, kj, 2],
            ):
                first = k
                break
    else:
        # Circles: the first k as a minimum over every k, with no early exit, so that the loop
        # compiles without branches (most pairs never touch, and the test is a few flops).
        for k in range(1, h1):
            ki = k if i_goes else 0
            kj = k if j_goes else 0
            touch = contact(
                c,
                False,
                horizon[i, ki, 0],
                horizon[i, ki, 1],
                horizon[i, ki, 2],
                horizon[j, kj, 0],
                horizon[j, kj, 1],
                horizon[j, kj, 2],
            )
            first = min(first, k if touch else h1)
    return first * c.dt if first < h1 else np.inf


@njit(cache=True, inline="always")
def _in_box(x0: float, x1: float, y0: float, y1: float, x: float, y: float) -> bool:
    """Whether (x, y) lies in the box [x0, x1] × [y0, y1] grown by ``_CULL_SLACK``."""
    return x0 - _CULL_SLACK <= x <= x1 + _CULL_SLACK and y0 - _CULL_SLACK <= y <= y1 + _CULL_SLACK


@njit(cache=True, inline="always")
def _stop_weight(
    t01: float, t10: float, nearest: float, threshold: float, priority_i: float, priority_j: float
) -> float:
    """The Oracle's rule for vehicle i against j: τ₁₀ (1e9 for inf) when j is a candidate (its
    nearest TTC within i's threshold) and i must stop for it (τ₀₁ > τ₁₀, or a tie and j has
    priority); −1 otherwise."""
    if nearest > threshold:
        return -1.0
    if t01 > t10 or (t01 == t10 and priority_j < priority_i):
        return t10 if t10 < np.inf else 1e9
    return -1.0


@njit(cache=True, inline="always")
def _pair_tables(st: WorldState, buf: Buffers, c: Constants, b: int, rect: bool) -> None:
    """The TTC tables of every pair of world b whose horizon boxes (``buf.bbox``) meet, with the
    contact test of ``rect`` (:func:`contact`), and the Oracle's rule both ways for each such pair
    (``oracle_stop``, ``stop_weight``); the other entries stay as they were (inf, False, −1).

    A hypothesis in which one vehicle stops is skipped when its pose lies outside the other's
    box (it cannot be in contact).
    """
    active, moving, horizon, ttc = st.active[b], st.moving[b], st.horizon[b], st.ttc[b]
    priority, ttc_threshold = st.priority[b], st.ttc_threshold[b]
    oracle_stop, stop_weight = st.oracle_stop[b], st.stop_weight[b]
    bbox, near = buf.bbox[b], buf.near[b]
    dt = c.dt
    n_slots = horizon.shape[0]
    reach = math.sqrt(c.reach2)
    inf = np.inf
    x0, x1, y0, y1 = bbox[0], bbox[1], bbox[2], bbox[3]
    for i in range(n_slots):
        if not active[i]:
            continue
        xi0, yi0, hi0 = horizon[i, 0, 0], horizon[i, 0, 1], horizon[i, 0, 2]
        # Boxes grown by the full reach on both sides: overlap is necessary for contact. The
        # test runs over the whole row first, without branches (``|``, ``&``), so that it
        # compiles to vector instructions; few pairs pass it.
        x0i, x1i, y0i, y1i = x0[i], x1[i], y0[i], y1[i]
        for j in range(i + 1, n_slots):
            apart = (
                (x1i < x0[j] + reach)
                | (x1[j] < x0i + reach)
                | (y1i < y0[j] + reach)
                | (y1[j] < y0i + reach)
            )
            near[j] = active[j] & (not apart)
        for j in range(i + 1, n_slots):
            if not near[j]:
                continue
            t_ss = inf
            xj0, yj0, hj0 = horizon[j, 0, 0], horizon[j, 0, 1], horizon[j, 0, 2]
            if contact(c, rect, xi0, yi0, hi0, xj0, yj0, hj0):
                t_ss = dt
            t_sg = inf  # i stops, j goes
            if _in_box(x0[j], x1[j], y0[j], y1[j], xi0, yi0):
                t_sg = _first_contact(c, rect, horizon, i, False, j, True)
            t_gs = inf  # i goes, j stops
            if _in_box(x0i, x1i, y0i, y1i, xj0, yj0):
                t_gs = _first_contact(c, rect, horizon, i, True, j, False)
            t_gg = _first_contact(c, rect, horizon, i, True, j, True)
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
            # The same four values seen from i and from j (min is symmetric).
            nearest = min(min(t_cur, t_sg), min(t_gs, t_gg))
            w_ij = _stop_weight(t_sg, t_gs, nearest, ttc_threshold[i], priority[i], priority[j])
            if w_ij >= 0.0:
                oracle_stop[i] = True
                stop_weight[i, j] = w_ij
            w_ji = _stop_weight(t_gs, t_sg, nearest, ttc_threshold[j], priority[j], priority[i])
            if w_ji >= 0.0:
                oracle_stop[j] = True
                stop_weight[j, i] = w_ji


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
            bbox[0, i] = bx0 - reach
            bbox[1, i] = bx1 + reach
            bbox[2, i] = by0 - reach
            bbox[3, i] = by1 + reach
    _fill(ttc.reshape(-1), np.inf)
    _fill(stop_weight.reshape(-1), -1.0)
    for i in range(n_slots):
        oracle_stop[i] = False
    # One copy of the pair scan per footprint shape (see ``contact``).
    if c.shape == CIRCLE:
        _pair_tables(st, buf, c, b, False)
    else:
        _pair_tables(st, buf, c, b, True)
    # The pair scan skips pairs whose TTCs are all inf; such a pair makes j a candidate of i only
    # under a threshold that is not finite, so those vehicles' rows are scanned whole.
    for i in range(n_slots):
        if not active[i] or ttc_threshold[i] < np.inf:
            continue
        for j in range(n_slots):
            if j == i or not active[j]:
                continue
            t01 = ttc[HYP_STOP_GO, i, j]
            t10 = ttc[HYP_GO_STOP, i, j]
            nearest = min(min(ttc[HYP_CURRENT, i, j], t01), min(t10, ttc[HYP_GO_GO, i, j]))
            w = _stop_weight(t01, t10, nearest, ttc_threshold[i], priority[i], priority[j])
            if w >= 0.0:
                oracle_stop[i] = True
                stop_weight[i, j] = w
    st.front_gap[b] = front_gap_world(st, b, 0, c)


@njit(cache=True, inline="always")
def _fill(a: np.ndarray, value: float) -> None:
    """Set every element of the flat array ``a`` to ``value``, writing only those that differ: most
    of the TTC and stop-weight tables already hold it, and cache lines left clean are not written
    back to memory."""
    for k in range(a.shape[0]):
        if a[k] != value:
            a[k] = value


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
