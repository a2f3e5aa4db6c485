"""The built-in ``neighborhood`` map (4 T-intersections, 4 corners and a central roundabout).

It reproduces the map of the original implementation, built from its constants rather than from a
table of coordinates, and without its 1 cm gaps between lanes: its four quarters
(:func:`midas.roads.quarters.quarter_pieces`), each the western one rotated about the map centre.
Lane ids follow the original (see :mod:`midas.roads.quarters`).

Every built-in map by name: :func:`midas.roads.resolve.builtin_map`.
"""

from __future__ import annotations

from midas.roads.network import RoadNetwork
from midas.roads.quarters import (
    CENTER,
    DX1,
    DX2,
    DY1,
    DY2,
    EXTENT,
    HALF_ROAD,
    R_LEFT,
    R_RIGHT,
    R_ROUNDABOUT,
    STEM,
    STRAIGHT,
    T_DEPTH,
    T_HALF,
    Piece,
    quarter_pieces,
)

__all__ = [
    "CENTER",
    "DX1",
    "DX2",
    "DY1",
    "DY2",
    "EXTENT",
    "HALF_ROAD",
    "R_LEFT",
    "R_RIGHT",
    "R_ROUNDABOUT",
    "STEM",
    "STRAIGHT",
    "T_DEPTH",
    "T_HALF",
    "Piece",
    "build_neighborhood",
    "quarter_pieces",
]


def build_neighborhood() -> RoadNetwork:
    """Build the ``neighborhood`` map (96 lanes, 12 intersections) from its constants."""
    pieces = [piece for q in range(4) for piece in quarter_pieces(q)]
    lanes = {lane.id: lane for piece in pieces for lane in piece.lanes}
    successors = {k: v for piece in pieces for k, v in piece.successors.items()}

    def key(lane_id: str) -> tuple[int, int]:
        return ("EBDFHACGI".index(lane_id[0]), int(lane_id[1:]))

    intersections = sorted(
        (piece.intersection for piece in pieces),
        key=lambda it: (it.kind != "t-intersection", it.id),
    )
    return RoadNetwork(
        "neighborhood", [lanes[i] for i in sorted(lanes, key=key)], successors, intersections
    )
