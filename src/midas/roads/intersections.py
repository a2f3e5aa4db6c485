"""The map's named intersections: groups of lanes where traffic meets, each of a known kind."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

IntersectionKind = Literal["t-intersection", "roundabout", "corner"]


@dataclass(frozen=True)
class Intersection:
    """A named group of lanes where traffic meets.

    Attributes:
        id: Name, e.g. ``"t4"``, ``"r2"``, ``"turn1"``.
        kind: ``"t-intersection"``, ``"roundabout"`` or ``"corner"``.
        lanes: Ids of the lanes inside the intersection.
    """

    id: str
    kind: IntersectionKind
    lanes: tuple[str, ...]
