# mypy: disable-error-code="no-untyped-def"
"""Observation: the rows of one vehicle and its neighbours, in its frame (:func:`observe_world`
observes from any slot)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from midas.sim.kernels.geometry import route_pose
from midas.sim.kernels.layout import F_GAP, F_HEAD, F_POS, F_TTC, F_VEL, F_WP

if TYPE_CHECKING:
    from midas.sim.state import Buffers, Constants, WorldState


@njit(cache=True)
def observe_world(
    st: WorldState,
    buf: Buffers,
    c: Constants,
    b: int,
    ego: int,
    obs: np.ndarray,
    mask: np.ndarray,
) -> None:
    """The observation of vehicle ``ego`` of world b (slot 0 for the ego; any slot in the
    multi-agent env) into ``obs`` ((N, F) float32) and ``mask`` ((N,) bool): rows of that vehicle
    (row 0) and the other vehicles in its range, nearest first.

    Each observed vehicle's route waypoints are computed in the map's frame once per scene
    (``buf.waypoints``) and then turned into the observer's frame: the caller clears
    ``buf.waypoints_ready[b]`` (:func:`new_scene`) whenever world b has changed since its last
    observation; the many observers of one scene (a fleet's) share them.

    Features are in that vehicle's frame (x forward, y left), scaled and clipped to [−1, 1]; their
    groups are :data:`midas.sim.config.FEATURE_GROUPS` (the columns of each:
    ``World.feature_slices``).
    """
    lane_params = c.lane_params
    feat_off, num_waypoints = c.feat_off, c.num_waypoints
    route_lane, route_start, route_n = st.route_lane[b], st.route_start[b], st.route_n[b]
    s, lane_slot, speed = st.s[b], st.lane_slot[b], st.speed[b]
    active, moving, horizon, ttc = st.active[b], st.moving[b], st.horizon[b], st.ttc[b]
    order, dist = buf.order[b], buf.dist[b]
    waypoints, ready = buf.waypoints[b], buf.waypoints_ready[b]
    n_slots = active.shape[0]
    n_feat = obs.shape[1]
    radius = c.radius
    xe, ye, he = horizon[ego, 0, 0], horizon[ego, 0, 1], horizon[ego, 0, 2]
    ce, se = math.cos(he), math.sin(he)
    ve = speed[ego] if moving[ego] else 0.0
    vex, vey = ve * ce, ve * se
    rng = c.observation_range + 2.0 * radius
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
    # Rows 1 … count are written whole below, row 0 but for its gap; the rest are zeros.
    for r in range(count + 1, n_slots):
        mask[r] = False
        for f in range(n_feat):
            obs[r, f] = 0.0
    if feat_off[F_GAP] >= 0:
        obs[0, feat_off[F_GAP]] = 0.0
    pscale = c.position_scale
    vscale = c.velocity_scale
    spacing = c.waypoint_spacing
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
            if not ready[j]:
                n = route_n[j]
                goal = route_start[j, n]
                slot = lane_slot[j]
                for k in range(num_waypoints):
                    sk = min(s[j] + (k + 1) * spacing, goal)
                    x, y, _h, slot = route_pose(
                        lane_params, route_lane[j], route_start[j], n, slot, sk
                    )
                    waypoints[j, k, 0] = x
                    waypoints[j, k, 1] = y
                ready[j] = True
            for k in range(num_waypoints):
                dx, dy = waypoints[j, k, 0] - xe, waypoints[j, k, 1] - ye
                obs[r, feat_off[F_WP] + 2 * k] = _clip1((ce * dx + se * dy) / pscale)
                obs[r, feat_off[F_WP] + 2 * k + 1] = _clip1((-se * dx + ce * dy) / pscale)
        if feat_off[F_TTC] >= 0:
            for q in range(4):
                tau = ttc[q, ego, j] if j != ego else np.inf
                obs[r, feat_off[F_TTC] + q] = 1.0 if tau == np.inf else math.tanh(tau / 2.0)
        if feat_off[F_GAP] >= 0 and j != ego:
            obs[r, feat_off[F_GAP]] = math.tanh((dist[r - 1] - 2.0 * radius) / 2.0)


@njit(cache=True)
def new_scene(buf: Buffers, b: int) -> None:
    """Forget the waypoints that observations of world b computed (it has changed since)."""
    buf.waypoints_ready[b] = False


@njit(cache=True, inline="always")
def _clip1(v: float) -> float:
    return min(1.0, max(-1.0, v))
