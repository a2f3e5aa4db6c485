"""The shapes of a top-down scene, in map coordinates (metres): lane centrelines as polylines,
the square of the ``"map"`` view, the convex hull of an intersection's lanes and vehicles'
oriented footprints and front wedges."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from midas.roads.geometry import Lane

#: Margin around the map's lanes in the ``"map"`` view, metres.
MAP_MARGIN_M = 4.0
#: Arc-length spacing of the samples of curved lanes, metres.
_ARC_STEP_M = 0.25


def lane_polyline(lane: Lane, s_from: float = 0.0) -> NDArray[np.float64]:
    """Points of ``lane``'s centreline from arc length ``s_from`` to its end, (P, 2) metres.

    Straights are sampled at their two ends; arcs every ``_ARC_STEP_M`` metres (at least 8 points).
    """
    s0 = min(max(s_from, 0.0), lane.length)
    span = lane.length - s0
    n = 2 if lane.is_straight else max(8, math.ceil(span / _ARC_STEP_M) + 1)
    x, y, _ = lane.pose_at(np.linspace(s0, lane.length, n))
    return np.stack([x, y], axis=-1)


def map_limits(
    lane_lines: Sequence[NDArray[np.float64]],
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The square ((x0, x1), (y0, y1)) of the ``"map"`` view, metres: the lanes' bounding box
    (of their (P, 2) centreline points) squared about its centre, with a margin."""
    pts = np.concatenate(lane_lines)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2.0
    half = float((hi - lo).max()) / 2.0 + MAP_MARGIN_M
    return (
        (float(centre[0]) - half, float(centre[0]) + half),
        (float(centre[1]) - half, float(centre[1]) + half),
    )


def convex_hull(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Convex hull of (P, 2) points, counter-clockwise, (Q, 2) (Andrew's monotone chain)."""
    pts = np.unique(points, axis=0)
    if len(pts) < 3:
        return pts

    def cross(o: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[NDArray[np.float64]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[NDArray[np.float64]] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def vehicle_corners(poses: NDArray[np.float64], length: float, width: float) -> NDArray[np.float64]:
    """Corners of oriented vehicle rectangles, counter-clockwise from the rear right.

    Args:
        poses: (M, 3) x, y (metres) and heading (radians) of the vehicle centres.
        length: Footprint length, metres.
        width: Footprint width, metres.

    Returns:
        (M, 4, 2) corner coordinates, metres.
    """
    return _oriented(
        poses, np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]), length, width
    )


def _oriented(
    poses: NDArray[np.float64], local: NDArray[np.float64], length: float, width: float
) -> NDArray[np.float64]:
    """Body-frame points ``local`` (K, 2), in units of (length, width), placed at ``poses`` (M, 3)."""
    c = np.cos(poses[:, 2])[:, None]
    s = np.sin(poses[:, 2])[:, None]
    lx = local[None, :, 0] * length
    ly = local[None, :, 1] * width
    x = poses[:, 0:1] + c * lx - s * ly
    y = poses[:, 1:2] + s * lx + c * ly
    return np.stack([x, y], axis=-1)


#: Front wedge of a vehicle, in units of (length, width) of the body frame.
_FRONT_WEDGE = np.array([[0.44, 0.0], [0.12, 0.28], [0.12, -0.28]])


def front_wedges(poses: NDArray[np.float64], length: float, width: float) -> NDArray[np.float64]:
    """The wedges that mark vehicles' fronts, (M, 3, 2) metres, for (M, 3) poses (x, y metres,
    heading radians) of footprints ``length`` × ``width`` metres."""
    return _oriented(poses, _FRONT_WEDGE, length, width)
