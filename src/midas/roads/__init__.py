"""Road geometry, the lane graph, routing, map files and the built-in maps."""

from midas.roads.conflicts import ConflictPoint
from midas.roads.geometry import Lane
from midas.roads.intersections import Intersection
from midas.roads.mapfile import (
    MapCheck,
    check_map_dict,
    check_map_file,
    load_map,
    map_from_dict,
    map_to_dict,
    save_map,
)
from midas.roads.neighborhood import build_neighborhood
from midas.roads.network import RoadNetwork
from midas.roads.resolve import builtin_map, check_map, resolve_map
from midas.roads.twin_roundabouts import build_twin_roundabouts

__all__ = [
    "ConflictPoint",
    "Intersection",
    "Lane",
    "MapCheck",
    "RoadNetwork",
    "build_neighborhood",
    "build_twin_roundabouts",
    "builtin_map",
    "check_map",
    "check_map_dict",
    "check_map_file",
    "load_map",
    "map_from_dict",
    "map_to_dict",
    "resolve_map",
    "save_map",
]
