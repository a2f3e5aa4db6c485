"""The building blocks of the built-in maps: the neighbourhood's constants and its quarters.

The ``neighborhood`` map (:mod:`midas.roads.neighborhood`) has a four-fold rotational symmetry
about its centre (C, C): its western quarter (T-intersection t1, the north-west corner turn1 and
the western spoke of the roundabout, r1), rotated by 90°, 180° and 270° counter-clockwise, gives
the southern, eastern and northern quarters. :func:`quarter_pieces` builds one quarter as three
pieces (a roundabout spoke, a T-intersection, a corner); the built-in maps are made of them.

Every road is a pair of one-way lanes whose centrelines are 4 m apart; traffic drives on the right.
Lane ids follow the original implementation: roundabout lanes ``E0``–``E23``; T-intersection lanes
``D*`` (t1, west), ``H*`` (t2, south), ``F*`` (t3, east), ``B*`` (t4, north); corner lanes ``A*``
(turn1, north-west), ``G*`` (turn3, south-west), ``I*`` (turn4, south-east), ``C*`` (turn2,
north-east).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from midas.roads.geometry import Lane, Turn
from midas.roads.intersections import Intersection, IntersectionKind

#: Half the distance between the centrelines of a road's two opposing lanes, metres.
HALF_ROAD = 2.0
#: Radius of right turns and of the roundabout's entry and exit curves, metres.
R_RIGHT = 6.0
#: Radius of left turns at T-intersections and corners, metres.
R_LEFT = 10.0
#: Radius of the roundabout, metres.
R_ROUNDABOUT = 14.0
#: Length of ordinary approach and exit straights (and the roundabout spokes), metres.
STRAIGHT = 13.0
#: Length of the stem road between a T-intersection and the roundabout spoke, metres.
STEM = 13.0

# Derived constants (names of the original's map constants).
#: Vertical offset of the tangent point of an entry curve and the roundabout, from each circle.
DY1 = (HALF_ROAD + R_RIGHT) * R_RIGHT / (R_RIGHT + R_ROUNDABOUT)
DY2 = (HALF_ROAD + R_RIGHT) * R_ROUNDABOUT / (R_RIGHT + R_ROUNDABOUT)
DX1 = math.sqrt(R_RIGHT**2 - DY1**2)
DX2 = math.sqrt(R_ROUNDABOUT**2 - DY2**2)
#: Half the width of a T-intersection box and of the ring road's approach to it.
T_HALF = HALF_ROAD + R_RIGHT
#: Depth of a T-intersection box (the outer ring lane to the stem road's start).
T_DEPTH = 2 * HALF_ROAD + R_RIGHT
#: Map centre: both coordinates of the roundabout's centre, metres (= 54.3303…).
CENTER = T_DEPTH + STEM + STRAIGHT + DX1 + DX2
#: Outer extent of the map: it spans [0, 2C] in x and y.
EXTENT = 2 * CENTER

_T_LETTERS = "DHFB"  # quarter q = 0..3: west, south, east, north
_CORNER_LETTERS = "AGIC"  # north-west, south-west, south-east, north-east
_CORNER_NAMES = ("turn1", "turn3", "turn4", "turn2")
_T_NAMES = ("t1", "t2", "t3", "t4")
_ROUNDABOUT_NAMES = ("r1", "r2", "r3", "r4")


def _name(role: str, index: int, quarter: int) -> str:
    q = quarter % 4
    if role == "T":
        return f"{_T_LETTERS[q]}{index}"
    if role == "K":
        return f"{_CORNER_LETTERS[q]}{index}"
    # Roundabout: index 0/1 spokes, 8/9 exit/entry curves, 16/17 circle arcs; each quarter adds 2.
    return f"E{index + 2 * q}"


# The western quarter. Each lane: (role, index, kind, start, end, centre, turn, successors), where a
# successor is (role, index, quarter offset). Points are (x, y) with y given relative to C by
# the helper below.
def _western_quarter() -> list[
    tuple[
        str,
        int,
        str,
        tuple[float, float],
        tuple[float, float],
        tuple[float, float] | None,
        Turn | None,
        list[tuple[str, int, int]],
    ]
]:
    c = CENTER
    w = HALF_ROAD
    x_spoke_out = T_DEPTH + STEM  # 23: the roundabout spoke's outer end
    x_spoke_in = x_spoke_out + STRAIGHT  # 36: where the spoke meets the entry and exit curves
    x_ring_out, x_ring_in = 0.0, 2 * w  # the ring road: outer lane (southbound), inner (northbound)
    x_t = T_DEPTH  # 10: where the stem road leaves the T box
    y_far = T_HALF + STRAIGHT  # 21: distance from C of the far ends of the T's approaches
    top = EXTENT
    y_corner = top - T_DEPTH  # 98.66: where the corner curves start on the ring's west side
    x_corner_end = c - y_far  # 33.33: far end of the corner's eastbound and westbound straights
    return [
        # Roundabout, western spoke (r1).
        ("E", 0, "straight", (x_spoke_in, c + w), (x_spoke_out, c + w), None, None, [("T", 3, 0)]),
        ("E", 1, "straight", (x_spoke_out, c - w), (x_spoke_in, c - w), None, None, [("E", 9, 0)]),
        (
            "E",
            8,
            "arc",
            (c - DX2, c + DY2),
            (x_spoke_in, c + w),
            (x_spoke_in, c + w + R_RIGHT),
            "right",
            [("E", 0, 0)],
        ),
        (
            "E",
            9,
            "arc",
            (x_spoke_in, c - w),
            (c - DX2, c - DY2),
            (x_spoke_in, c - w - R_RIGHT),
            "right",
            [("E", 17, 0)],
        ),
        ("E", 16, "arc", (c - DX2, c + DY2), (c - DX2, c - DY2), (c, c), "left", [("E", 17, 0)]),
        (
            "E",
            17,
            "arc",
            (c - DX2, c - DY2),
            (c - DY2, c - DX2),
            (c, c),
            "left",
            [("E", 8, 1), ("E", 16, 1)],
        ),
        # T-intersection t1.
        (
            "T",
            0,
            "straight",
            (x_ring_out, c - T_HALF),
            (x_ring_out, c - y_far),
            None,
            None,
            [("K", 3, 1)],
        ),
        (
            "T",
            1,
            "straight",
            (x_ring_in, c - y_far),
            (x_ring_in, c - T_HALF),
            None,
            None,
            [("T", 7, 0), ("T", 8, 0)],
        ),
        ("T", 2, "straight", (x_t, c - w), (x_spoke_out, c - w), None, None, [("E", 1, 0)]),
        (
            "T",
            3,
            "straight",
            (x_spoke_out, c + w),
            (x_t, c + w),
            None,
            None,
            [("T", 9, 0), ("T", 10, 0)],
        ),
        (
            "T",
            4,
            "straight",
            (x_ring_in, c + T_HALF),
            (x_ring_in, c + y_far),
            None,
            None,
            [("K", 1, 0)],
        ),
        (
            "T",
            5,
            "straight",
            (x_ring_out, c + y_far),
            (x_ring_out, c + T_HALF),
            None,
            None,
            [("T", 6, 0), ("T", 11, 0)],
        ),
        (
            "T",
            6,
            "straight",
            (x_ring_out, c + T_HALF),
            (x_ring_out, c - T_HALF),
            None,
            None,
            [("T", 0, 0)],
        ),
        (
            "T",
            7,
            "straight",
            (x_ring_in, c - T_HALF),
            (x_ring_in, c + T_HALF),
            None,
            None,
            [("T", 4, 0)],
        ),
        (
            "T",
            8,
            "arc",
            (x_ring_in, c - T_HALF),
            (x_t, c - w),
            (x_t, c - T_HALF),
            "right",
            [("T", 2, 0)],
        ),
        (
            "T",
            9,
            "arc",
            (x_t, c + w),
            (x_ring_in, c + T_HALF),
            (x_t, c + T_HALF),
            "right",
            [("T", 4, 0)],
        ),
        (
            "T",
            10,
            "arc",
            (x_t, c + w),
            (x_ring_out, c - T_HALF),
            (x_t, c - T_HALF),
            "left",
            [("T", 0, 0)],
        ),
        (
            "T",
            11,
            "arc",
            (x_ring_out, c + T_HALF),
            (x_t, c - w),
            (x_t, c + T_HALF),
            "left",
            [("T", 2, 0)],
        ),
        # Corner turn1 (north-west).
        (
            "K",
            0,
            "straight",
            (x_ring_out, y_corner),
            (x_ring_out, c + y_far),
            None,
            None,
            [("T", 5, 0)],
        ),
        (
            "K",
            1,
            "straight",
            (x_ring_in, c + y_far),
            (x_ring_in, y_corner),
            None,
            None,
            [("K", 4, 0)],
        ),
        (
            "K",
            2,
            "straight",
            (x_t, top - 2 * w),
            (x_corner_end, top - 2 * w),
            None,
            None,
            [("T", 1, -1)],
        ),
        ("K", 3, "straight", (x_corner_end, top), (x_t, top), None, None, [("K", 5, 0)]),
        (
            "K",
            4,
            "arc",
            (x_ring_in, y_corner),
            (x_t, top - 2 * w),
            (x_t, y_corner),
            "right",
            [("K", 2, 0)],
        ),
        ("K", 5, "arc", (x_t, top), (x_ring_out, y_corner), (x_t, y_corner), "left", [("K", 0, 0)]),
    ]


def _rotate(p: tuple[float, float], quarter: int) -> tuple[float, float]:
    """Rotate ``p`` by ``quarter`` × 90° counter-clockwise about the map centre."""
    x, y = p[0] - CENTER, p[1] - CENTER
    for _ in range(quarter % 4):
        x, y = -y, x
    return (CENTER + x, CENTER + y)


@dataclass(frozen=True)
class Piece:
    """One piece of a quarter of the neighbourhood, with its lanes and their successors.

    Attributes:
        intersection: The piece's intersection, named as in the neighbourhood (``t1``, ``r1``,
            ``turn1``, …); its lanes are those of the piece that lie inside it.
        lanes: Every lane of the piece (a spoke of the roundabout also has its two straights and
            the ring arc to the next spoke; a T-intersection its approach and exit straights; a
            corner its two straights on either side).
        successors: Per lane of the piece, the ids of its successors (some in other pieces).
    """

    intersection: Intersection
    lanes: tuple[Lane, ...]
    successors: dict[str, tuple[str, ...]]


def quarter_pieces(quarter: int) -> tuple[Piece, Piece, Piece]:
    """The roundabout spoke, the T-intersection and the corner of one quarter of the map.

    Quarter 0 is the western one (T-intersection t1, corner turn1, spoke r1); quarter q is it
    rotated by q × 90° counter-clockwise about the map centre (1 south, 2 east, 3 north).
    """
    roles: dict[str, tuple[list[Lane], dict[str, tuple[str, ...]]]] = {
        role: ([], {}) for role in ("E", "T", "K")
    }
    for role, index, kind, start, end, center, turn, succ in _western_quarter():
        lane_id = _name(role, index, quarter)
        p0, p1 = _rotate(start, quarter), _rotate(end, quarter)
        if kind == "straight":
            lane = Lane.straight(lane_id, p0, p1)
        else:
            assert center is not None and turn is not None
            lane = Lane.arc(lane_id, p0, p1, _rotate(center, quarter), turn)
        lanes, successors = roles[role]
        lanes.append(lane)
        successors[lane_id] = tuple(_name(r, i, quarter + dq) for r, i, dq in succ)
    q = quarter % 4
    members: dict[str, tuple[str, IntersectionKind, tuple[int, ...]]] = {
        "E": (_ROUNDABOUT_NAMES[q], "roundabout", (8, 9, 16)),
        "T": (_T_NAMES[q], "t-intersection", tuple(range(6, 12))),
        "K": (_CORNER_NAMES[q], "corner", (4, 5)),
    }
    pieces = []
    for role in ("E", "T", "K"):
        name, kind, inside = members[role]
        inter = Intersection(name, kind, tuple(_name(role, i, q) for i in inside))
        lanes, successors = roles[role]
        pieces.append(Piece(inter, tuple(lanes), successors))
    return pieces[0], pieces[1], pieces[2]
