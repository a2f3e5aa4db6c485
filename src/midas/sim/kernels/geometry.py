# mypy: disable-error-code="no-untyped-def"
"""Poses along routes and the footprints' contact test, compiled."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from midas.roads.geometry import lane_pose
from midas.sim.kernels.layout import CIRCLE

if TYPE_CHECKING:
    from midas.sim.state import Constants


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
def contact(
    c: Constants,
    rect: bool,
    x1: float,
    y1: float,
    h1: float,
    x2: float,
    y2: float,
    h2: float,
) -> bool:
    """Whether two footprints at these poses collide: the circle test, or with ``rect`` the
    oriented-rectangle test. Given a constant ``rect`` in a loop, the circle test compiles without
    the rectangle's cos and sin (which the compiler would otherwise hoist and run regardless)."""
    dx = x2 - x1
    dy = y2 - y1
    if dx * dx + dy * dy >= c.reach2:
        return False
    if not rect:
        return True
    return _rect_overlap(x1, y1, h1, x2, y2, h2, c.half_length, c.half_width)


@njit(cache=True, inline="always")
def collides(
    c: Constants, x1: float, y1: float, h1: float, x2: float, y2: float, h2: float
) -> bool:
    """Whether two footprints at these poses collide (circle or oriented-rectangle test, by
    ``c.shape``)."""
    return contact(c, c.shape != CIRCLE, x1, y1, h1, x2, y2, h2)
