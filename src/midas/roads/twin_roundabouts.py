"""The built-in ``twin-roundabouts`` map: two roundabouts side by side, six T-intersections, four
corners.

The map is two neighbourhoods (:mod:`midas.roads.neighborhood`, built of the pieces of
:mod:`midas.roads.quarters`) side by side and overlapping,
merged into one: the western square keeps its western, southern and northern quarters, the eastern
square its southern, eastern and northern ones. The eastern square is shifted by
``EAST_OFFSET`` = 2 (C − 23) + 13 ≈ 75.7 m, so that the two roundabouts' facing spokes are joined
by a 13 m straight (as long as a spoke), and the ring road runs on along the southern and northern
sides from one square's T-intersection to the other's by straights of ``EAST_OFFSET`` − 42 ≈
33.7 m (the neighbourhood's ring road has 36.3 m between a T-intersection and a corner). It spans
[0, EAST_OFFSET + 2C] × [0, 2C] (about 184 m × 109 m) and has 150 lanes: 6 T-intersections, 2
roundabouts of 4 spokes each (8 roundabout intersections) and 4 corners. Every piece has the
neighbourhood's geometry, so its roads, turns and conflict sites are of the same sizes and its
routes of similar lengths, but traffic now crosses from one roundabout to the other and the
T-intersections outnumber the corners.

Lane ids: the western square keeps the neighbourhood's ids (roundabout ``E*``, T-intersections
``D*`` t1 west, ``H*`` t2 south, ``B*`` t4 north; corners ``A*`` turn1 north-west, ``G*`` turn3
south-west). The eastern square keeps them where the western one has none (``F*`` t3 east, ``I*``
turn4 south-east, ``C*`` turn2 north-east) and renames the rest: roundabout ``R*`` (for ``E*``),
``J*`` t5 south (for ``H*``), ``K*`` t6 north (for ``B*``). The links are ``M0`` (eastbound) and
``M1`` (westbound) between the roundabouts, ``S0`` / ``S1`` along the southern side and ``N0`` /
``N1`` along the northern side. Roundabout intersections: ``r1``–``r4`` on the western roundabout
(west, south, east, north spoke), ``r5``–``r8`` on the eastern one, in the same order.
"""

from __future__ import annotations

from midas.roads.geometry import Lane
from midas.roads.intersections import Intersection
from midas.roads.mapfile import settled
from midas.roads.network import RoadNetwork
from midas.roads.quarters import CENTER, STEM, STRAIGHT, T_DEPTH, Piece, quarter_pieces

#: Offset of the eastern square from the western one, metres (x): the outer ends of the two facing
#: spokes (C − 23 from each roundabout's centre) are a spoke's length apart.
EAST_OFFSET = 2.0 * (CENTER - T_DEPTH - STEM) + STRAIGHT
#: Quarters (0 west, 1 south, 2 east, 3 north) whose T-intersection and corner each square keeps.
#: Both squares keep all four roundabout spokes.
_WEST_T = (0, 1, 3)
_WEST_CORNERS = (0, 1)  # north-west, south-west
_EAST_T = (1, 2, 3)
_EAST_CORNERS = (2, 3)  # south-east, north-east
#: Renamed lane letters of the eastern square.
_EAST_LETTERS = {"E": "R", "H": "J", "B": "K"}
#: Renamed intersections of the eastern square.
_EAST_INTERSECTIONS = {"r1": "r5", "r2": "r6", "r3": "r7", "r4": "r8", "t2": "t5", "t4": "t6"}
#: The links, each (id, from lane, to lane): the link is the straight from the end of the first to
#: the start of the second, which continues it. Ids are those of the merged map.
_LINKS: tuple[tuple[str, str, str], ...] = (
    ("M0", "E4", "R1"),  # western roundabout's east spoke → eastern's west spoke
    ("M1", "R0", "E5"),
    ("S0", "H0", "J5"),  # outer ring lane, southern side, eastbound
    ("S1", "J4", "H1"),  # inner ring lane, southern side, westbound
    ("N0", "K0", "B5"),  # outer ring lane, northern side, westbound
    ("N1", "B4", "K1"),  # inner ring lane, northern side, eastbound
)
#: Lane order of the map: by letter as the neighbourhood orders them, then number.
_ORDER = "ERBKDFHJACGIMSN"


def _east_id(lane_id: str) -> str:
    return _EAST_LETTERS.get(lane_id[0], lane_id[0]) + lane_id[1:]


def _translated(lane: Lane, lane_id: str, dx: float) -> Lane:
    """``lane`` shifted by ``dx`` along x, built from its points as a map file builds it."""
    start = (lane.start[0] + dx, lane.start[1])
    end = (lane.end[0] + dx, lane.end[1])
    if lane.is_straight:
        return Lane.straight(lane_id, start, end)
    center, turn = lane.center, lane.turn
    assert center is not None and turn is not None
    return Lane.arc(lane_id, start, end, (center[0] + dx, center[1]), turn)


def _eastern(piece: Piece) -> Piece:
    """``piece`` moved into the eastern square: shifted by ``EAST_OFFSET``, lanes and its
    intersection renamed."""
    inter = piece.intersection
    return Piece(
        Intersection(
            _EAST_INTERSECTIONS.get(inter.id, inter.id),
            inter.kind,
            tuple(_east_id(i) for i in inter.lanes),
        ),
        tuple(_translated(ln, _east_id(ln.id), EAST_OFFSET) for ln in piece.lanes),
        {_east_id(k): tuple(_east_id(n) for n in v) for k, v in piece.successors.items()},
    )


def _square(
    t_quarters: tuple[int, ...], corner_quarters: tuple[int, ...], east: bool
) -> list[Piece]:
    """The pieces one square keeps: every roundabout spoke, and the T-intersections and corners
    of the quarters named."""
    pieces: list[Piece] = []
    for q in range(4):
        spoke, t_box, corner = quarter_pieces(q)
        chosen = [spoke]
        if q in t_quarters:
            chosen.append(t_box)
        if q in corner_quarters:
            chosen.append(corner)
        pieces.extend(_eastern(piece) if east else piece for piece in chosen)
    return pieces


def build_twin_roundabouts() -> RoadNetwork:
    """Build the ``twin-roundabouts`` map (150 lanes, 18 intersections)."""
    pieces = _square(_WEST_T, _WEST_CORNERS, east=False) + _square(
        _EAST_T, _EAST_CORNERS, east=True
    )
    lanes = {lane.id: lane for piece in pieces for lane in piece.lanes}
    successors = {k: v for piece in pieces for k, v in piece.successors.items()}
    for link_id, before, after in _LINKS:
        lanes[link_id] = Lane.straight(link_id, lanes[before].end, lanes[after].start)
        # The lane before the link continued into a piece that this map leaves out.
        successors[before] = (link_id,)
        successors[link_id] = (after,)

    def key(lane_id: str) -> tuple[int, int]:
        return (_ORDER.index(lane_id[0]), int(lane_id[1:]))

    intersections = sorted(
        (piece.intersection for piece in pieces),
        key=lambda it: (
            it.kind != "t-intersection",
            it.id.rstrip("0123456789"),
            int(it.id[len(it.id.rstrip("0123456789")) :]),
        ),
    )
    network = RoadNetwork(
        "twin-roundabouts", [lanes[i] for i in sorted(lanes, key=key)], successors, intersections
    )
    # As its map file loads back, so that a file copy of the map is the same map (same hash).
    return settled(network)
