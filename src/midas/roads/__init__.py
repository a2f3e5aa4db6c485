"""Road geometry, the lane graph, routing, map files and the built-in neighbourhood map."""

from midas.roads.geometry import Lane
from midas.roads.mapfile import load_map, map_from_dict, map_to_dict, save_map
from midas.roads.neighborhood import build_neighborhood, builtin_map
from midas.roads.network import ConflictPoint, Intersection, RoadNetwork

__all__ = [
    "ConflictPoint",
    "Intersection",
    "Lane",
    "RoadNetwork",
    "build_neighborhood",
    "builtin_map",
    "load_map",
    "map_from_dict",
    "map_to_dict",
    "save_map",
]
