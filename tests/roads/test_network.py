"""The lane graph: routing, route poses, conflict points and the network's own validation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from midas.errors import MapError
from midas.roads import Intersection, Lane, RoadNetwork
from midas.roads.geometry import wrap_angle
from midas.roads.neighborhood import CENTER as C


def angle_gap(a: object, b: object) -> np.ndarray:
    return np.abs(wrap_angle(np.asarray(a) - np.asarray(b)))


def all_pairs_route_lengths(network: RoadNetwork) -> np.ndarray:
    """Floyd–Warshall, independent of ``shortest_route``: [i, j] = length driven from the start of
    lane i to the end of lane j."""
    n = len(network.lanes)
    lengths = np.array([ln.length for ln in network.lanes])
    d = np.full((n, n), np.inf)
    np.fill_diagonal(d, 0.0)
    for i, nexts in enumerate(network.successor_index):
        for j in nexts:
            d[i, j] = min(d[i, j], lengths[j])
    for k in range(n):
        d = np.minimum(d, d[:, k : k + 1] + d[k : k + 1, :])
    return lengths[:, None] + d


# ----------------------------------------------------------------------------- routing
def test_shortest_route_matches_brute_force_for_every_pair(neighborhood: RoadNetwork) -> None:
    best = all_pairs_route_lengths(neighborhood)
    for a, b in itertools.product(neighborhood.lanes, repeat=2):
        route = neighborhood.shortest_route(a.id, b.id)
        assert route[0] == a.id and route[-1] == b.id
        neighborhood.check_route(route)
        length = neighborhood.route_length(route)
        i, j = neighborhood.index[a.id], neighborhood.index[b.id]
        assert length == pytest.approx(best[i, j], abs=1e-9), (a.id, b.id)
        assert len(set(route)) == len(route), "a shortest route never repeats a lane"


@pytest.mark.parametrize(
    ("start", "goal", "alternatives"),
    [
        # North-west inner ring to the north-east corner's southbound lane: straight through t4,
        # or down into the roundabout and back up the north stem.
        (
            "A1",
            "C2",
            [
                ("A1", "A4", "A2", "B1", "B7", "B4", "C1", "C4", "C2"),
                ("A1", "A4", "A2", "B1", "B8", "B2", "E7", "E15", "E23", "E16", "E17",
                 "E18", "E19", "E20", "E21", "E14", "E6", "B3", "B9", "B4", "C1", "C4", "C2"),
            ],
        ),
        # From the west spoke to the east spoke: through the roundabout (south side), or out via
        # t1 and around the southern outer ring.
        (
            "E1",
            "E4",
            [
                ("E1", "E9", "E17", "E18", "E19", "E12", "E4"),
                ("E1", "E9", "E17", "E18", "E19", "E20", "E21", "E22", "E23", "E16", "E17",
                 "E18", "E19", "E12", "E4"),
            ],
        ),
        # Left turn at t1 versus a loop over the north-west corner and back.
        (
            "D3",
            "D0",
            [
                ("D3", "D10", "D0"),
                ("D3", "D9", "D4", "A1", "A4", "A2", "B1", "B8", "B2", "E7", "E15", "E23",
                 "E8", "E0", "D3", "D10", "D0"),
            ],
        ),
    ],
)  # fmt: skip
def test_shortest_route_is_never_longer_than_hand_enumerated_alternatives(
    neighborhood: RoadNetwork, start: str, goal: str, alternatives: list[tuple[str, ...]]
) -> None:
    route = neighborhood.shortest_route(start, goal)
    length = neighborhood.route_length(route)
    for alt in alternatives:
        neighborhood.check_route(alt)  # the alternative is itself a valid route
        assert alt[0] == start and alt[-1] == goal
        assert length <= neighborhood.route_length(alt) + 1e-9
    assert route == alternatives[0]  # the first alternative is the shortest


def test_route_from_a_lane_to_itself_is_that_lane(neighborhood: RoadNetwork) -> None:
    for lane in neighborhood.lanes:
        assert neighborhood.shortest_route(lane.id, lane.id) == (lane.id,)


def test_shortest_route_is_deterministic(neighborhood: RoadNetwork) -> None:
    from midas.roads import build_neighborhood

    other = build_neighborhood()
    pairs = [("A1", "I2"), ("E0", "F4"), ("G3", "B5"), ("H2", "D5"), ("C0", "E14")]
    for a, b in pairs:
        first = neighborhood.shortest_route(a, b)
        assert all(neighborhood.shortest_route(a, b) == first for _ in range(3))
        assert other.shortest_route(a, b) == first


def test_shortest_route_rejects_unknown_lanes(neighborhood: RoadNetwork) -> None:
    with pytest.raises(MapError, match="'Z1'"):
        neighborhood.shortest_route("Z1", "E0")
    with pytest.raises(MapError, match="'Z2'"):
        neighborhood.shortest_route("E0", "Z2")


def test_check_route_errors(neighborhood: RoadNetwork) -> None:
    neighborhood.check_route(("B1", "B7", "B4"))
    with pytest.raises(MapError, match="at least one lane"):
        neighborhood.check_route(())
    with pytest.raises(MapError, match="'Q0'"):
        neighborhood.check_route(("B1", "Q0"))
    with pytest.raises(MapError, match=r"'B4' does not follow lane 'B1'"):
        neighborhood.check_route(("B1", "B4"))


def test_route_length_is_the_sum_of_lane_lengths(neighborhood: RoadNetwork) -> None:
    route = ("B1", "B8", "B2", "E7")
    assert neighborhood.route_length(route) == pytest.approx(13 + 3 * math.pi + 13 + 13)


def test_successors_and_predecessors_are_inverse(neighborhood: RoadNetwork) -> None:
    for lane in neighborhood.lanes:
        for nxt in neighborhood.successors(lane.id):
            assert lane.id in neighborhood.predecessors(nxt)
        for prv in neighborhood.predecessors(lane.id):
            assert lane.id in neighborhood.successors(prv)
    assert set(neighborhood.predecessors("B0")) == {"B6", "B10"}
    assert set(neighborhood.successors("B1")) == {"B7", "B8"}


def test_lane_lookup_errors(neighborhood: RoadNetwork) -> None:
    assert neighborhood.lane("E5").id == "E5"
    with pytest.raises(MapError, match=r"'neighborhood' has no lane 'nope'"):
        neighborhood.lane("nope")


# ----------------------------------------------------------------------------- route poses
def test_route_poses_across_a_join_equal_the_per_lane_poses(neighborhood: RoadNetwork) -> None:
    route = ("B1", "B8", "B2", "E7", "E15")
    lanes = [neighborhood.lane(i) for i in route]
    offsets = np.concatenate([[0.0], np.cumsum([ln.length for ln in lanes])])
    for k, lane in enumerate(lanes):
        local = np.array([0.0, 1e-9, 0.25, 0.5, 0.75, 1.0 - 1e-12]) * lane.length
        x, y, h = neighborhood.route_poses(route, offsets[k] + local)
        ex, ey, eh = lane.pose_at(local)
        np.testing.assert_allclose(x, ex, atol=1e-9)
        np.testing.assert_allclose(y, ey, atol=1e-9)
        assert np.all(angle_gap(h, eh) < 1e-9)
    # Exactly at a join, both lanes give the same pose.
    for k in range(1, len(lanes)):
        x, y, h = neighborhood.route_poses(route, offsets[k])
        px, py, ph = lanes[k - 1].pose_at(lanes[k - 1].length)
        assert math.hypot(float(x - px), float(y - py)) < 1e-9
        assert angle_gap(h, ph) < 1e-9


def test_route_poses_clamps_and_keeps_shapes(neighborhood: RoadNetwork) -> None:
    route = ("E1", "E9", "E17")
    total = neighborhood.route_length(route)
    x, y, h = neighborhood.route_poses(route, np.array([[-5.0, 0.0], [total, total + 7.0]]))
    assert x.shape == y.shape == h.shape == (2, 2)
    start, end = neighborhood.lane("E1").start, neighborhood.lane("E17").end
    np.testing.assert_allclose([x[0, 0], y[0, 0]], start, atol=1e-12)
    np.testing.assert_allclose([x[0, 1], y[0, 1]], start, atol=1e-12)
    np.testing.assert_allclose([x[1, 0], y[1, 0]], end, atol=1e-9)
    np.testing.assert_allclose([x[1, 1], y[1, 1]], end, atol=1e-9)
    xs, ys, _hs = neighborhood.route_poses(route, 3.0)
    assert np.shape(xs) == ()
    np.testing.assert_allclose([xs, ys], [23.0 + 3.0, C - 2.0], atol=1e-12)


@st.composite
def random_routes(draw: st.DrawFn) -> tuple[str, ...]:
    from midas.roads import builtin_map

    net = builtin_map()
    lane = draw(st.sampled_from([ln.id for ln in net.lanes]))
    route = [lane]
    for _ in range(draw(st.integers(1, 8))):
        route.append(draw(st.sampled_from(net.successors(route[-1]))))
    return tuple(route)


@settings(max_examples=50, deadline=None)
@given(random_routes())
def test_route_poses_are_continuous_along_random_routes(route: tuple[str, ...]) -> None:
    from midas.roads import builtin_map

    net = builtin_map()
    ds = 0.01
    s = np.arange(0.0, net.route_length(route), ds)
    x, y, h = net.route_poses(route, s)
    step = np.hypot(np.diff(x), np.diff(y))
    assert np.all(step <= ds + 1e-9)
    assert np.all(step >= ds * (1 - 1e-5))  # never stalls: s is arc length
    assert np.all(np.abs(wrap_angle(np.diff(h))) <= ds / 6.0 + 1e-9)  # tightest radius is 6 m


# ----------------------------------------------------------------------------- conflict points
T_LETTERS = {"t1": "D", "t2": "H", "t3": "F", "t4": "B"}


def t_crossing_point(t: str) -> tuple[float, float]:
    """Where the two left turns and the inner straight of a T cross: (C, 2C − 4) for t4, rotated."""
    return {"t4": (C, 2 * C - 4), "t1": (4.0, C), "t2": (C, 4.0), "t3": (2 * C - 4, C)}[t]


def by_pair(network: RoadNetwork) -> dict[tuple[str, str], object]:
    return {(cp.lane_a, cp.lane_b): cp for cp in network.conflict_points}


def test_t4_conflict_points(neighborhood: RoadNetwork) -> None:
    cps = {
        (cp.kind, cp.lane_a, cp.lane_b): cp
        for cp in neighborhood.conflict_points
        if cp.lane_a.startswith("B") and cp.lane_b.startswith("B")
    }
    assert set(cps) == {
        ("merge", "B6", "B10"),
        ("merge", "B7", "B9"),
        ("merge", "B8", "B11"),
        ("cross", "B7", "B10"),
        ("cross", "B7", "B11"),
        ("cross", "B10", "B11"),
    }
    merges_into = {"B0": ("B6", "B10"), "B4": ("B7", "B9"), "B2": ("B8", "B11")}
    for target, (a, b) in merges_into.items():
        cp = cps[("merge", a, b)]
        np.testing.assert_allclose(cp.point, neighborhood.lane(target).start, atol=1e-9)
        assert set(neighborhood.predecessors(target)) == {a, b}
        assert cp.s_a == pytest.approx(neighborhood.lane(a).length)
        assert cp.s_b == pytest.approx(neighborhood.lane(b).length)
    for a, b in [("B7", "B10"), ("B7", "B11"), ("B10", "B11")]:
        np.testing.assert_allclose(cps[("cross", a, b)].point, (C, 2 * C - 4), atol=1e-9)
    # Closed forms: 8 m along B7; atan(6/8)·10 along B10; (π/2 − atan(6/8))·10 along B11.
    assert cps[("cross", "B7", "B10")].s_a == pytest.approx(8.0, abs=1e-9)
    assert cps[("cross", "B7", "B10")].s_b == pytest.approx(10 * math.atan2(6, 8), abs=1e-9)
    assert cps[("cross", "B10", "B11")].s_b == pytest.approx(
        10 * (math.pi / 2 - math.atan2(6, 8)), abs=1e-9
    )


@pytest.mark.parametrize("t", ["t1", "t2", "t3", "t4"])
def test_every_t_intersection_has_three_merges_and_three_crossings(
    neighborhood: RoadNetwork, t: str
) -> None:
    g = T_LETTERS[t]
    members = set(neighborhood.intersection(t).lanes)
    cps = [cp for cp in neighborhood.conflict_points if {cp.lane_a, cp.lane_b} & members]
    assert all({cp.lane_a, cp.lane_b} <= members for cp in cps)
    got = {(cp.kind, cp.lane_a, cp.lane_b) for cp in cps}
    assert got == {
        ("merge", f"{g}6", f"{g}10"),
        ("merge", f"{g}7", f"{g}9"),
        ("merge", f"{g}8", f"{g}11"),
        ("cross", f"{g}7", f"{g}10"),
        ("cross", f"{g}7", f"{g}11"),
        ("cross", f"{g}10", f"{g}11"),
    }
    for cp in cps:
        if cp.kind == "cross":
            np.testing.assert_allclose(cp.point, t_crossing_point(t), atol=1e-9)


def test_roundabout_merges(neighborhood: RoadNetwork) -> None:
    cps = by_pair(neighborhood)
    for entry, arc, target in [
        ("E9", "E16", "E17"),
        ("E11", "E18", "E19"),
        ("E13", "E20", "E21"),
        ("E15", "E22", "E23"),
    ]:
        cp = cps[(entry, arc)]
        assert cp.kind == "merge"  # type: ignore[attr-defined]
        np.testing.assert_allclose(cp.point, neighborhood.lane(target).start, atol=1e-9)  # type: ignore[attr-defined]
        assert set(neighborhood.predecessors(target)) == {entry, arc}
    roundabout = [
        cp for cp in neighborhood.conflict_points if cp.lane_a[0] == "E" or cp.lane_b[0] == "E"
    ]
    assert len(roundabout) == 4 and all(cp.kind == "merge" for cp in roundabout)


def test_no_conflict_points_at_corners_and_28_in_all(neighborhood: RoadNetwork) -> None:
    corner_lanes = {
        lane_id for it in neighborhood.intersections if it.kind == "corner" for lane_id in it.lanes
    }
    assert len(corner_lanes) == 8
    for cp in neighborhood.conflict_points:
        assert cp.lane_a[0] not in "ACGI" and cp.lane_b[0] not in "ACGI", cp
    assert len(neighborhood.conflict_points) == 4 * 6 + 4


def test_conflict_points_lie_on_both_lanes(neighborhood: RoadNetwork) -> None:
    for cp in neighborhood.conflict_points:
        la, lb = neighborhood.lane(cp.lane_a), neighborhood.lane(cp.lane_b)
        assert neighborhood.index[cp.lane_a] < neighborhood.index[cp.lane_b]
        for lane, s in ((la, cp.s_a), (lb, cp.s_b)):
            assert 0.0 < s <= lane.length + 1e-12
            x, y, _ = lane.pose_at(s)
            assert math.hypot(float(x) - cp.point[0], float(y) - cp.point[1]) < 1e-9, cp
        if cp.kind == "merge":
            assert cp.s_a == pytest.approx(la.length) and cp.s_b == pytest.approx(lb.length)
            assert set(neighborhood.successors(la.id)) & set(neighborhood.successors(lb.id))
        else:
            assert cp.s_a < la.length and cp.s_b < lb.length


def test_every_merge_of_the_lane_graph_is_a_conflict_point(neighborhood: RoadNetwork) -> None:
    pairs = {(cp.lane_a, cp.lane_b) for cp in neighborhood.conflict_points if cp.kind == "merge"}
    expected = set()
    for lane in neighborhood.lanes:
        preds = sorted(neighborhood.predecessors(lane.id), key=neighborhood.index.__getitem__)
        expected.update(itertools.combinations(preds, 2))
    assert pairs == expected


def test_no_crossing_is_missed(neighborhood: RoadNetwork) -> None:
    """Brute force: lanes whose interiors come within 0.1 m of each other have a conflict point.

    Samples are 0.05 m apart; 1.5 m at each lane end are left out, where lanes meet at joins,
    diverges and merges (tangent curves stay closer than 0.1 m for about a metre).
    """
    samples = []
    for lane in neighborhood.lanes:
        s = np.arange(1.5, lane.length - 1.5, 0.05)
        x, y, _ = lane.pose_at(s)
        samples.append(np.stack([x, y], axis=1))
    boxes = np.array([[*p.min(axis=0), *p.max(axis=0)] for p in samples])
    known = {frozenset((cp.lane_a, cp.lane_b)) for cp in neighborhood.conflict_points}
    close = set()
    n = len(samples)
    for a in range(n):
        for b in range(a + 1, n):
            if np.any(boxes[a, :2] > boxes[b, 2:] + 0.1) or np.any(
                boxes[b, :2] > boxes[a, 2:] + 0.1
            ):
                continue
            pa, pb = samples[a], samples[b]
            d = np.hypot(pa[:, None, 0] - pb[None, :, 0], pa[:, None, 1] - pb[None, :, 1])
            if d.min() < 0.1:
                close.add(frozenset((neighborhood.lanes[a].id, neighborhood.lanes[b].id)))
    crossings = {
        frozenset((cp.lane_a, cp.lane_b))
        for cp in neighborhood.conflict_points
        if cp.kind == "cross"
    }
    assert close <= known
    assert crossings <= close  # and every crossing found geometrically is real


# ----------------------------------------------------------------------------- validation
def square_loop() -> list[Lane]:
    return [
        Lane.straight("S0", (5, 0), (15, 0)),
        Lane.arc("K0", (15, 0), (20, 5), (15, 5), "left"),
        Lane.straight("S1", (20, 5), (20, 15)),
        Lane.arc("K1", (20, 15), (15, 20), (15, 15), "left"),
        Lane.straight("S2", (15, 20), (5, 20)),
        Lane.arc("K2", (5, 20), (0, 15), (5, 15), "left"),
        Lane.straight("S3", (0, 15), (0, 5)),
        Lane.arc("K3", (0, 5), (5, 0), (5, 5), "left"),
    ]


LOOP_SUCC = {"S0": ["K0"], "K0": ["S1"], "S1": ["K1"], "K1": ["S2"], "S2": ["K2"], "K2": ["S3"],
             "S3": ["K3"], "K3": ["S0"]}  # fmt: skip


def test_small_loop_is_valid_and_routes_around() -> None:
    net = RoadNetwork("loop", square_loop(), LOOP_SUCC, [Intersection("k", "corner", ("K0",))])
    assert net.shortest_route("S1", "S0") == ("S1", "K1", "S2", "K2", "S3", "K3", "S0")
    assert net.route_length(net.shortest_route("S0", "K3")) == pytest.approx(40 + 10 * math.pi)
    assert net.conflict_points == ()


@pytest.mark.parametrize(
    ("lanes", "successors", "intersections", "match"),
    [
        ([], {}, [], "has no lanes"),
        ([*square_loop(), Lane.straight("S0", (5, 0), (15, 0))], LOOP_SUCC, [], "'S0' is defined twice"),
        (square_loop(), {**LOOP_SUCC, "X": ["S0"]}, [], "'X', which is not a lane"),
        (square_loop(), {**LOOP_SUCC, "S0": ["K0", "K0"]}, [], "'S0': a successor is listed twice"),
        (square_loop(), {**LOOP_SUCC, "S0": ["K9"]}, [], "'S0': successor 'K9'"),
        (square_loop(), {**LOOP_SUCC, "S0": ["S1"]}, [], r"'S0': its end is .* from the start of its successor 'S1'"),
        (square_loop(), LOOP_SUCC, [Intersection("k", "corner", ("K0",)), Intersection("k", "corner", ("K1",))], "'k' is defined twice"),
        (square_loop(), LOOP_SUCC, [Intersection("k", "corner", ("K0",)), Intersection("j", "corner", ("K0",))], "'K0' belongs to two intersections"),
        (square_loop(), LOOP_SUCC, [Intersection("k", "clover", ("K0",))], "kind 'clover'"),  # type: ignore[arg-type]
        (square_loop(), LOOP_SUCC, [Intersection("k", "corner", ("K7",))], "'k': lane 'K7'"),
        (square_loop(), {**LOOP_SUCC, "K3": []}, [], "'K3' is a dead end: it has no successor"),
        ([*square_loop(), Lane.straight("X", (-5, 0), (5, 0))], {**LOOP_SUCC, "X": ["S0"]}, [], "'X' is unreachable"),
        ([*square_loop(), Lane.straight("Y", (15, 0), (25, 0))], {**LOOP_SUCC, "S0": ["K0", "Y"]}, [], "'Y' is a dead end"),
    ],
)  # fmt: skip
def test_network_validation_errors(
    lanes: list[Lane],
    successors: dict[str, list[str]],
    intersections: list[Intersection],
    match: str,
) -> None:
    with pytest.raises(MapError, match=match):
        RoadNetwork("bad", lanes, successors, intersections)


def test_network_rejects_non_positive_lengths() -> None:
    lanes = square_loop()
    lanes[0] = Lane("S0", (5.0, 0.0), 0.0, 0.0, -10.0)
    with pytest.raises(MapError, match="'S0': length must be positive"):
        RoadNetwork("bad", lanes, LOOP_SUCC)
    lanes[0] = Lane("S0", (5.0, 0.0), 0.0, 0.0, math.nan)
    with pytest.raises(MapError, match="'S0': length must be positive"):
        RoadNetwork("bad", lanes, LOOP_SUCC)
