"""Analytic lane geometry: straights and circular arcs, posed in closed form at any arc length.

A lane is a curve of constant signed curvature κ (1/m; positive turns left, i.e. counter-clockwise,
negative turns right, zero is a straight). Starting at (x₀, y₀) with heading h₀, its pose at arc
length s ∈ [0, length] is

    h(s) = h₀ + κ s
    x(s) = x₀ + (sin h(s) − sin h₀) / κ        (x₀ + s cos h₀ when κ = 0)
    y(s) = y₀ − (cos h(s) − cos h₀) / κ        (y₀ + s sin h₀ when κ = 0)

The same formula is compiled for the simulator's kernels (:func:`lane_pose`), which read the lanes
from the packed table :data:`LANE_PARAMS` layout: one row per lane, columns x₀, y₀, h₀, κ, length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from midas.errors import MapError

#: Columns of the packed lane table (``RoadNetwork.lane_params``), shape (L, 5) float64.
LANE_X0, LANE_Y0, LANE_H0, LANE_KAPPA, LANE_LENGTH = range(5)

#: Curvatures below this magnitude (1/m) are treated as straight lanes.
STRAIGHT_EPS = 1e-12

Turn = Literal["left", "right"]


def wrap_angle(angle: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles (radians) to [−π, π)."""
    a = np.asarray(angle, dtype=np.float64)
    return np.asarray((a + math.pi) % (2.0 * math.pi) - math.pi)


@dataclass(frozen=True)
class Lane:
    """One one-way lane: a straight or a circular arc.

    Attributes:
        id: Lane id, unique in its map (e.g. ``"B10"``).
        start: (x, y) of the lane's first point, metres.
        heading: Heading at the start, radians (0 = +x, counter-clockwise positive).
        curvature: Signed curvature, 1/m: > 0 turns left, < 0 turns right, 0 is straight.
        length: Arc length, metres (> 0).
    """

    id: str
    start: tuple[float, float]
    heading: float
    curvature: float
    length: float

    @classmethod
    def straight(cls, lane_id: str, start: ArrayLike, end: ArrayLike) -> Lane:
        """The straight lane from ``start`` to ``end`` (metres)."""
        p0 = np.asarray(start, dtype=np.float64)
        p1 = np.asarray(end, dtype=np.float64)
        d = p1 - p0
        length = float(math.hypot(d[0], d[1]))
        if length <= 1e-9:
            raise MapError(f"lane {lane_id!r}: a straight lane needs distinct start and end points")
        heading = float(wrap_angle(math.atan2(d[1], d[0])))
        return cls(lane_id, (float(p0[0]), float(p0[1])), heading, 0.0, length)

    @classmethod
    def arc(
        cls, lane_id: str, start: ArrayLike, end: ArrayLike, center: ArrayLike, turn: Turn
    ) -> Lane:
        """The circular arc around ``center`` from ``start`` to ``end``, turning ``left`` or ``right``.

        Raises:
            MapError: if ``start`` and ``end`` are not on one circle around ``center`` or the turn
                direction is unknown.
        """
        if turn not in ("left", "right"):
            raise MapError(f"lane {lane_id!r}: turn must be 'left' or 'right', got {turn!r}")
        p0 = np.asarray(start, dtype=np.float64)
        p1 = np.asarray(end, dtype=np.float64)
        c = np.asarray(center, dtype=np.float64)
        r0 = float(math.hypot(*(p0 - c)))
        r1 = float(math.hypot(*(p1 - c)))
        if r0 <= 1e-6:
            raise MapError(f"lane {lane_id!r}: arc start coincides with its centre")
        if abs(r0 - r1) > 1e-6 * max(1.0, r0):
            raise MapError(
                f"lane {lane_id!r}: start and end are not on one circle around the centre "
                f"(radii {r0:.6f} m and {r1:.6f} m)"
            )
        phi0 = math.atan2(p0[1] - c[1], p0[0] - c[0])
        phi1 = math.atan2(p1[1] - c[1], p1[0] - c[0])
        sign = 1.0 if turn == "left" else -1.0
        sweep = (sign * (phi1 - phi0)) % (2.0 * math.pi)
        if sweep <= 1e-9:
            raise MapError(f"lane {lane_id!r}: arc has zero sweep (start equals end)")
        heading = phi0 + sign * math.pi / 2.0
        heading = float(wrap_angle(heading))
        return cls(lane_id, (float(p0[0]), float(p0[1])), heading, sign / r0, r0 * sweep)

    @property
    def is_straight(self) -> bool:
        """True for a straight lane."""
        return abs(self.curvature) < STRAIGHT_EPS

    @property
    def turn(self) -> Turn | None:
        """``"left"``, ``"right"`` or None for a straight."""
        if self.is_straight:
            return None
        return "left" if self.curvature > 0 else "right"

    @property
    def radius(self) -> float:
        """Turn radius, metres (inf for a straight)."""
        return math.inf if self.is_straight else 1.0 / abs(self.curvature)

    @property
    def center(self) -> tuple[float, float] | None:
        """Centre of the arc's circle (None for a straight)."""
        if self.is_straight:
            return None
        k = self.curvature
        return (
            self.start[0] - math.sin(self.heading) / k,
            self.start[1] + math.cos(self.heading) / k,
        )

    @property
    def end(self) -> tuple[float, float]:
        """(x, y) of the lane's last point, metres."""
        x, y, _ = self.pose_at(self.length)
        return (float(x), float(y))

    @property
    def end_heading(self) -> float:
        """Heading at the lane's end, radians in [−π, π)."""
        return float(wrap_angle(self.heading + self.curvature * self.length))

    def pose_at(
        self, s: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Pose at arc length ``s`` (metres; any shape): x, y (metres) and heading (radians, wrapped)."""
        s_arr = np.asarray(s, dtype=np.float64)
        x0, y0 = self.start
        h0, k = self.heading, self.curvature
        if self.is_straight:
            x = x0 + s_arr * math.cos(h0)
            y = y0 + s_arr * math.sin(h0)
            h = np.full_like(s_arr, h0)
        else:
            h = h0 + k * s_arr
            x = x0 + (np.sin(h) - math.sin(h0)) / k
            y = y0 - (np.cos(h) - math.cos(h0)) / k
        return np.asarray(x), np.asarray(y), wrap_angle(h)

    def project(self, point: ArrayLike) -> float:
        """Arc length of the point of this lane's curve (extended beyond its ends) nearest ``point``.

        For an arc, the value lies in [0, 2π r); for a straight it may be negative or exceed the
        length. Used to locate conflict points on lanes.
        """
        p = np.asarray(point, dtype=np.float64)
        if self.is_straight:
            d = np.array([math.cos(self.heading), math.sin(self.heading)])
            return float(np.dot(p - np.asarray(self.start), d))
        c = self.center
        assert c is not None
        sign = 1.0 if self.curvature > 0 else -1.0
        phi0 = math.atan2(self.start[1] - c[1], self.start[0] - c[0])
        phi = math.atan2(p[1] - c[1], p[0] - c[0])
        return float(((sign * (phi - phi0)) % (2.0 * math.pi)) * self.radius)


@njit(cache=True, inline="always")
def lane_pose(lane_params: NDArray[np.float64], lane: int, s: float) -> tuple[float, float, float]:
    """Compiled pose of ``lane`` (row of the packed table) at arc length ``s``: x, y, heading.

    The heading is not wrapped (callers take its cosine and sine).
    """
    x0 = lane_params[lane, LANE_X0]
    y0 = lane_params[lane, LANE_Y0]
    h0 = lane_params[lane, LANE_H0]
    k = lane_params[lane, LANE_KAPPA]
    if abs(k) < STRAIGHT_EPS:
        return x0 + s * math.cos(h0), y0 + s * math.sin(h0), h0
    h = h0 + k * s
    return x0 + (math.sin(h) - math.sin(h0)) / k, y0 - (math.cos(h) - math.cos(h0)) / k, h
