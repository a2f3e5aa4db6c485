"""Lane geometry against closed forms, the compiled pose kernel, and properties of random arcs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from midas.errors import MapError
from midas.roads import Lane, RoadNetwork
from midas.roads.geometry import (
    LANE_H0,
    LANE_KAPPA,
    LANE_LENGTH,
    LANE_X0,
    LANE_Y0,
    lane_pose,
    wrap_angle,
)


def angle_gap(a: float | np.ndarray, b: float | np.ndarray) -> np.ndarray:
    """|a − b| of two angles, wrapped to [0, π]."""
    return np.abs(wrap_angle(np.asarray(a) - np.asarray(b)))


def on_circle(center: tuple[float, float], r: float, angle: float) -> tuple[float, float]:
    return (center[0] + r * math.cos(angle), center[1] + r * math.sin(angle))


# ----------------------------------------------------------------------------- wrap_angle
def test_wrap_angle_range_and_identity() -> None:
    a = np.linspace(-20.0, 20.0, 4001)
    w = wrap_angle(a)
    assert np.all(w >= -math.pi) and np.all(w < math.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    assert float(wrap_angle(math.pi)) == pytest.approx(-math.pi)
    assert float(wrap_angle(0.3)) == pytest.approx(0.3)


# ----------------------------------------------------------------------------- straights
@pytest.mark.parametrize(
    ("start", "end"),
    [((0.0, 0.0), (10.0, 0.0)), ((3.0, -2.0), (-5.0, 4.0)), ((1.0, 1.0), (1.0, -7.5))],
)
def test_straight_pose_is_start_plus_s_times_direction(
    start: tuple[float, float], end: tuple[float, float]
) -> None:
    lane = Lane.straight("s", start, end)
    d = np.subtract(end, start)
    length = float(np.hypot(*d))
    u = d / length
    assert lane.length == pytest.approx(length, abs=1e-12)
    assert lane.is_straight and lane.turn is None and lane.center is None
    assert lane.radius == math.inf and lane.curvature == 0.0
    s = np.linspace(0.0, length, 17)
    x, y, h = lane.pose_at(s)
    np.testing.assert_allclose(x, start[0] + s * u[0], atol=1e-12)
    np.testing.assert_allclose(y, start[1] + s * u[1], atol=1e-12)
    assert np.all(angle_gap(h, math.atan2(u[1], u[0])) < 1e-12)
    np.testing.assert_allclose(lane.end, end, atol=1e-12)
    assert angle_gap(lane.end_heading, math.atan2(u[1], u[0])) < 1e-12


def test_straight_rejects_coincident_points() -> None:
    with pytest.raises(MapError, match="'dup'"):
        Lane.straight("dup", (1.0, 2.0), (1.0, 2.0))


def test_pose_at_keeps_the_shape_of_s() -> None:
    lane = Lane.arc("a", (6.0, 0.0), (0.0, 6.0), (0.0, 0.0), "left")
    for shape in [(), (3,), (2, 4)]:
        s = np.full(shape, 1.0)
        x, y, h = lane.pose_at(s)
        assert np.shape(x) == np.shape(y) == np.shape(h) == shape
    x, y, h = Lane.straight("s", (0, 0), (1, 0)).pose_at(np.zeros((2, 3)))
    assert np.shape(x) == np.shape(y) == np.shape(h) == (2, 3)


# ----------------------------------------------------------------------------- arcs
@pytest.mark.parametrize(
    ("center", "r", "a0", "sweep", "turn"),
    [
        ((0.0, 0.0), 6.0, -math.pi / 2, math.pi / 2, "left"),
        ((10.0, -3.0), 14.0, 2.0, 0.8231, "left"),
        ((46.33, 98.661), 6.0, math.pi / 2, math.pi / 2, "right"),
        ((-7.0, 5.0), 2.5, 3.0, 5.5, "right"),  # more than a half turn, across ±π
        ((1.0, 2.0), 30.0, -3.1, 4.0, "left"),
    ],
)
def test_arc_closed_forms(
    center: tuple[float, float], r: float, a0: float, sweep: float, turn: str
) -> None:
    sign = 1.0 if turn == "left" else -1.0
    a1 = a0 + sign * sweep
    start, end = on_circle(center, r, a0), on_circle(center, r, a1)
    lane = Lane.arc("arc", start, end, center, turn)  # type: ignore[arg-type]

    assert lane.length == pytest.approx(r * sweep, rel=1e-12, abs=1e-12)
    assert lane.radius == pytest.approx(r, rel=1e-12)
    assert lane.curvature == pytest.approx(sign / r, rel=1e-12)
    assert lane.turn == turn and not lane.is_straight
    np.testing.assert_allclose(lane.center, center, atol=1e-9)
    np.testing.assert_allclose(lane.start, start, atol=1e-12)
    np.testing.assert_allclose(lane.end, end, atol=1e-9)
    assert angle_gap(lane.heading, a0 + sign * math.pi / 2) < 1e-12
    assert angle_gap(lane.end_heading, a1 + sign * math.pi / 2) < 1e-9
    assert -math.pi <= lane.end_heading < math.pi

    s = np.linspace(0.0, lane.length, 201)
    x, y, h = lane.pose_at(s)
    np.testing.assert_allclose(np.hypot(x - center[0], y - center[1]), r, atol=1e-9)
    # The polar angle advances by s / r in the turn's sense.
    polar = np.arctan2(y - center[1], x - center[0])
    assert np.all(angle_gap(polar, a0 + sign * s / r) < 1e-9)
    # The heading is the tangent: compare with a central difference of positions.
    eps = 1e-5
    xp, yp, _ = lane.pose_at(s + eps)
    xm, ym, _ = lane.pose_at(s - eps)
    tangent = np.arctan2(yp - ym, xp - xm)
    assert np.all(angle_gap(h, tangent) < 1e-6)
    speed = np.hypot(xp - xm, yp - ym) / (2 * eps)
    np.testing.assert_allclose(speed, 1.0, atol=1e-6)  # s is arc length
    assert np.all(h >= -math.pi) and np.all(h < math.pi)


def test_arc_rejects_points_not_on_one_circle() -> None:
    with pytest.raises(MapError, match=r"'bad'.*not on one circle"):
        Lane.arc("bad", (6.0, 0.0), (0.0, 6.01), (0.0, 0.0), "left")


@pytest.mark.parametrize("turn", ["up", "LEFT", "", None, "straight"])
def test_arc_rejects_unknown_turn_names(turn: object) -> None:
    with pytest.raises(MapError, match=r"'arc7'.*turn"):
        Lane.arc("arc7", (6.0, 0.0), (0.0, 6.0), (0.0, 0.0), turn)  # type: ignore[arg-type]


def test_arc_rejects_start_at_centre_and_zero_sweep() -> None:
    with pytest.raises(MapError, match="'c'"):
        Lane.arc("c", (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), "left")
    with pytest.raises(MapError, match=r"'z'.*zero sweep"):
        Lane.arc("z", (6.0, 0.0), (6.0, 0.0), (0.0, 0.0), "right")


def test_left_and_right_arcs_between_the_same_points_are_complementary() -> None:
    start, end, c = (6.0, 0.0), (0.0, 6.0), (0.0, 0.0)
    left = Lane.arc("l", start, end, c, "left")
    right = Lane.arc("r", start, end, c, "right")
    assert left.length == pytest.approx(6.0 * math.pi / 2)
    assert right.length == pytest.approx(6.0 * 3 * math.pi / 2)
    assert left.length + right.length == pytest.approx(2 * math.pi * 6.0)


def test_project_inverts_pose_at() -> None:
    arc = Lane.arc("a", (14.0, 0.0), (-14.0, 0.0), (0.0, 0.0), "right")
    straight = Lane.straight("s", (2.0, 1.0), (12.0, 1.0))
    for lane in (arc, straight):
        for s in np.linspace(0.0, lane.length * 0.999, 9):
            x, y, _ = lane.pose_at(s)
            assert lane.project((float(x), float(y))) == pytest.approx(s, abs=1e-9)
    assert straight.project((0.0, 5.0)) == pytest.approx(-2.0)
    assert straight.project((20.0, -3.0)) == pytest.approx(18.0)


# ----------------------------------------------------------------------------- compiled kernel
def test_lane_params_table_layout(neighborhood: RoadNetwork) -> None:
    table = neighborhood.lane_params
    assert table.shape == (len(neighborhood.lanes), 5) and table.dtype == np.float64
    assert not table.flags.writeable
    for i, lane in enumerate(neighborhood.lanes):
        assert table[i, LANE_X0] == lane.start[0] and table[i, LANE_Y0] == lane.start[1]
        assert table[i, LANE_H0] == lane.heading and table[i, LANE_KAPPA] == lane.curvature
        assert table[i, LANE_LENGTH] == lane.length


def test_compiled_lane_pose_agrees_with_pose_at_on_every_builtin_lane(
    neighborhood: RoadNetwork,
) -> None:
    table = neighborhood.lane_params
    for i, lane in enumerate(neighborhood.lanes):
        for frac in (0.0, 0.1, 1 / 3, 0.5, 0.9, 1.0):
            s = frac * lane.length
            x, y, h = lane_pose(table, i, s)
            ex, ey, eh = lane.pose_at(s)
            assert x == pytest.approx(float(ex), abs=1e-12), lane.id
            assert y == pytest.approx(float(ey), abs=1e-12), lane.id
            assert angle_gap(h, eh) < 1e-12, lane.id


# ----------------------------------------------------------------------------- properties
@st.composite
def random_arcs(draw: st.DrawFn) -> tuple[Lane, tuple[float, float], float, float, float]:
    cx = draw(st.floats(-100.0, 100.0))
    cy = draw(st.floats(-100.0, 100.0))
    r = draw(st.floats(1.0, 50.0))
    a0 = draw(st.floats(-math.pi, math.pi))
    sweep = draw(st.floats(0.01, 2 * math.pi - 0.01))
    turn = draw(st.sampled_from(["left", "right"]))
    sign = 1.0 if turn == "left" else -1.0
    lane = Lane.arc(
        "p", on_circle((cx, cy), r, a0), on_circle((cx, cy), r, a0 + sign * sweep), (cx, cy), turn
    )
    return lane, (cx, cy), r, sweep, sign


@settings(max_examples=50, deadline=None)
@given(random_arcs())
def test_random_arc_length_radius_and_centre(
    arc: tuple[Lane, tuple[float, float], float, float, float],
) -> None:
    lane, center, r, sweep, sign = arc
    assert lane.length == pytest.approx(r * sweep, rel=1e-9)
    assert lane.curvature == pytest.approx(sign / r, rel=1e-12)
    np.testing.assert_allclose(lane.center, center, atol=1e-9)
    x, y, _ = lane.pose_at(np.linspace(0.0, lane.length, 101))
    np.testing.assert_allclose(np.hypot(x - center[0], y - center[1]), r, rtol=1e-12, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(random_arcs())
def test_random_arc_pose_is_continuous_and_heading_derivative_is_curvature(
    arc: tuple[Lane, tuple[float, float], float, float, float],
) -> None:
    lane, _, _, _, _ = arc
    ds = lane.length / 1000
    s = np.linspace(0.0, lane.length, 1001)
    x, y, h = lane.pose_at(s)
    # Continuity: consecutive poses ds apart move by at most ds (a chord) and turn by κ·ds.
    step = np.hypot(np.diff(x), np.diff(y))
    assert np.all(step <= ds * (1 + 1e-9) + 1e-12)
    assert np.all(step >= ds * (1 - 0.5 * (ds * lane.curvature) ** 2) - 1e-9)
    dh = wrap_angle(np.diff(h))
    np.testing.assert_allclose(dh, lane.curvature * ds, atol=1e-9)
    # Heading derivative by central difference equals the curvature.
    eps = 1e-4
    _, _, hp = lane.pose_at(s + eps)
    _, _, hm = lane.pose_at(s - eps)
    np.testing.assert_allclose(wrap_angle(hp - hm) / (2 * eps), lane.curvature, rtol=1e-6)


@settings(max_examples=50, deadline=None)
@given(
    st.floats(-100, 100),
    st.floats(-100, 100),
    st.floats(0.5, 80.0),
    st.floats(-math.pi, math.pi),
)
def test_random_straight_pose(x0: float, y0: float, length: float, heading: float) -> None:
    end = (x0 + length * math.cos(heading), y0 + length * math.sin(heading))
    lane = Lane.straight("p", (x0, y0), end)
    assert lane.length == pytest.approx(length, rel=1e-9)
    s = np.linspace(0.0, lane.length, 11)
    x, y, h = lane.pose_at(s)
    np.testing.assert_allclose(np.hypot(x - x0, y - y0), s, atol=1e-9)
    assert np.all(angle_gap(h, heading) < 1e-9)
    np.testing.assert_allclose(lane.end, end, atol=1e-9)
