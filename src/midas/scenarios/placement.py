"""Compiled checks of the generic generator's placements (see :mod:`midas.scenarios.generic`)."""

from __future__ import annotations

import numpy as np
from numba import njit

from midas.roads.geometry import lane_pose
from midas.sim.kernels import route_pose


@njit(cache=True)
def start_is_clear(
    lane_params: np.ndarray,
    lane: int,
    s0: float,
    placed_go: np.ndarray,
    placed_lane: np.ndarray,
    count: int,
    joined: np.ndarray,
    collision_distance: float,
    follow_centre: float,
) -> bool:
    """No collision with a placed vehicle, nor within the follow distance on a joined lane."""
    x0, y0, _ = lane_pose(lane_params, lane, s0)
    for m in range(count):
        dx = placed_go[m, 0, 0] - x0
        dy = placed_go[m, 0, 1] - y0
        d = np.sqrt(dx * dx + dy * dy)
        if d < collision_distance:
            return False
        if d < follow_centre and joined[lane, placed_lane[m]]:
            return False
    return True


@njit(cache=True)
def go_horizon(
    lane_params: np.ndarray,
    route_lane: np.ndarray,
    route_start: np.ndarray,
    s0: float,
    step: float,
    out: np.ndarray,
) -> None:
    """Positions at s0 + k·step, k = 0..len(out) − 1, along a route (clamped at its end)."""
    n = route_lane.shape[0]
    goal = route_start[n]
    slot = 0
    for k in range(out.shape[0]):
        s = min(s0 + k * step, float(goal))
        x, y, _h, slot = route_pose(lane_params, route_lane, route_start, n, slot, s)
        out[k, 0] = x
        out[k, 1] = y


@njit(cache=True)
def conflict_free(
    go: np.ndarray,
    threshold: float,
    placed_go: np.ndarray,
    placed_threshold: np.ndarray,
    count: int,
    collision_distance: float,
    dt: float,
) -> bool:
    """No collision under (stop, go), (go, stop) or (go, go) sooner than either TTC threshold."""
    d2 = collision_distance * collision_distance
    steps = go.shape[0] - 1
    for m in range(count):
        limit = max(threshold, placed_threshold[m])
        for k in range(1, steps + 1):
            if k * dt >= limit:
                break
            for a, b in ((0, k), (k, 0), (k, k)):
                dx = go[a, 0] - placed_go[m, b, 0]
                dy = go[a, 1] - placed_go[m, b, 1]
                if dx * dx + dy * dy < d2:
                    return False
    return True
