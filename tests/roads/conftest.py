"""Shared fixtures of the road tests: the built-in map and a tiny hand-made loop map."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from midas.roads import RoadNetwork, builtin_map


@pytest.fixture(scope="session")
def neighborhood() -> RoadNetwork:
    """The built-in ``neighborhood`` map."""
    return builtin_map()


# A rounded square, driven counter-clockwise: four 10 m straights joined by four left quarter
# circles of radius 5 m (a loop of straights with right-angle corners would fail the heading check).
_LOOP: dict[str, Any] = {
    "format": "midas-map",
    "version": 1,
    "name": "loop",
    "lanes": [
        {"id": "S0", "shape": "straight", "start": [5.0, 0.0], "end": [15.0, 0.0], "successors": ["K0"]},
        {"id": "K0", "shape": "arc", "start": [15.0, 0.0], "end": [20.0, 5.0], "center": [15.0, 5.0], "turn": "left", "successors": ["S1"]},
        {"id": "S1", "shape": "straight", "start": [20.0, 5.0], "end": [20.0, 15.0], "successors": ["K1"]},
        {"id": "K1", "shape": "arc", "start": [20.0, 15.0], "end": [15.0, 20.0], "center": [15.0, 15.0], "turn": "left", "successors": ["S2"]},
        {"id": "S2", "shape": "straight", "start": [15.0, 20.0], "end": [5.0, 20.0], "successors": ["K2"]},
        {"id": "K2", "shape": "arc", "start": [5.0, 20.0], "end": [0.0, 15.0], "center": [5.0, 15.0], "turn": "left", "successors": ["S3"]},
        {"id": "S3", "shape": "straight", "start": [0.0, 15.0], "end": [0.0, 5.0], "successors": ["K3"]},
        {"id": "K3", "shape": "arc", "start": [0.0, 5.0], "end": [5.0, 0.0], "center": [5.0, 5.0], "turn": "left", "successors": ["S0"]},
    ],
    "intersections": [{"id": "k0", "kind": "corner", "lanes": ["K0"]}],
}  # fmt: skip


@pytest.fixture
def loop_dict() -> dict[str, Any]:
    """A fresh copy of the tiny loop map's file form (no content hash), safe to edit."""
    return copy.deepcopy(_LOOP)
