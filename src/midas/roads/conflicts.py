"""Conflict points: where two lanes of a map cross or merge, computed from their geometry
(lines and circles intersected in closed form)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from midas.roads.checks import JOIN_TOLERANCE_M
from midas.roads.geometry import Lane


@dataclass(frozen=True)
class ConflictPoint:
    """A point where two lanes cross or merge, computed from their geometry.

    Attributes:
        kind: ``"cross"`` (the centrelines cross inside both lanes) or ``"merge"`` (both lanes end
            at the same point and continue into a common successor).
        lane_a, lane_b: The two lane ids (``lane_a`` < ``lane_b`` in map order).
        s_a, s_b: Arc length of the point along each lane, metres.
        point: (x, y) of the point, metres.
    """

    kind: Literal["cross", "merge"]
    lane_a: str
    s_a: float
    lane_b: str
    s_b: float
    point: tuple[float, float]


def find_conflict_points(lanes: Sequence[Lane]) -> tuple[ConflictPoint, ...]:
    """All points where two of ``lanes`` cross or merge, in the order of their lanes."""
    points: list[ConflictPoint] = []
    n = len(lanes)
    ends = [ln.end for ln in lanes]
    for a in range(n):
        la = lanes[a]
        for b in range(a + 1, n):
            lb = lanes[b]
            if math.hypot(ends[a][0] - ends[b][0], ends[a][1] - ends[b][1]) < JOIN_TOLERANCE_M:
                points.append(ConflictPoint("merge", la.id, la.length, lb.id, lb.length, ends[a]))
                continue
            for p in _curve_intersections(la, lb):
                sa, sb = la.project(p), lb.project(p)
                eps = 1e-6
                if eps < sa < la.length - eps and eps < sb < lb.length - eps:
                    points.append(
                        ConflictPoint("cross", la.id, sa, lb.id, sb, (float(p[0]), float(p[1])))
                    )
    return tuple(points)


def _curve_intersections(a: Lane, b: Lane) -> list[NDArray[np.float64]]:
    """Intersection points of the full curves (lines or circles) carrying lanes ``a`` and ``b``."""
    if a.is_straight and b.is_straight:
        return _line_line(a, b)
    if a.is_straight:
        return _line_circle(a, b)
    if b.is_straight:
        return _line_circle(b, a)
    return _circle_circle(a, b)


def _direction(lane: Lane) -> NDArray[np.float64]:
    return np.array([math.cos(lane.heading), math.sin(lane.heading)])


def _line_line(a: Lane, b: Lane) -> list[NDArray[np.float64]]:
    da, db = _direction(a), _direction(b)
    cross = da[0] * db[1] - da[1] * db[0]
    if abs(cross) < 1e-12:
        return []
    diff = np.asarray(b.start) - np.asarray(a.start)
    t = (diff[0] * db[1] - diff[1] * db[0]) / cross
    return [np.asarray(a.start) + t * da]


def _line_circle(line: Lane, arc: Lane) -> list[NDArray[np.float64]]:
    c = np.asarray(arc.center)
    p0 = np.asarray(line.start)
    d = _direction(line)
    f = p0 - c
    bq = float(np.dot(f, d))
    cq = float(np.dot(f, f)) - arc.radius**2
    disc = bq * bq - cq
    if disc < 0:
        return []
    root = math.sqrt(disc)
    return [p0 + t * d for t in (-bq - root, -bq + root)]


def _circle_circle(a: Lane, b: Lane) -> list[NDArray[np.float64]]:
    ca, cb = np.asarray(a.center), np.asarray(b.center)
    ra, rb = a.radius, b.radius
    d = float(math.hypot(*(cb - ca)))
    if d < 1e-12 or d > ra + rb or d < abs(ra - rb):
        return []
    along = (ra * ra - rb * rb + d * d) / (2 * d)
    h = math.sqrt(max(ra * ra - along * along, 0.0))
    u = (cb - ca) / d
    mid = ca + along * u
    perp = np.array([-u[1], u[0]])
    return [mid + h * perp, mid - h * perp]
