"""Small hand-made scenes on the built-in map, shared by the simulator and planner tests."""

from __future__ import annotations

import numpy as np

from midas.roads import builtin_map
from midas.sim import AgentSpec, EpisodeSpec, SimConfig, World

NET = builtin_map()

#: A 65 m northbound straight along the east side of the ring (x = 2C).
EAST_STRAIGHT = ("I0", "F5", "F6", "F0")
#: The same road rotated by 90° about the map centre: westbound along the north side.
NORTH_STRAIGHT = ("C0", "B5", "B6", "B0")
#: A route far from both (the west side of the ring), to park an uninvolved ego on.
FAR_AWAY = ("D1", "D7", "D4", "A1")


def make_spec(
    ego: tuple[tuple[str, ...], float, float],
    agents: list[tuple[tuple[str, ...], float, float]] = (),  # type: ignore[assignment]
    ego_priority: float = 0.5,
    seed: int = 0,
) -> EpisodeSpec:
    """Ego (route, start_s, beta) and agents (route, start_s, beta) with ids 1, 2, …"""
    return EpisodeSpec(
        AgentSpec(tuple(ego[0]), float(ego[1]), float(ego[2]), 0),
        tuple(AgentSpec(tuple(r), float(s), float(b), k + 1) for k, (r, s, b) in enumerate(agents)),
        ego_priority,
        seed,
    )


def world_with(spec: EpisodeSpec, config: SimConfig | None = None) -> World:
    """A one-world batch started from ``spec``."""
    world = World(NET, config or SimConfig(), num_worlds=1)
    world.load(0, spec)
    return world


def go(world: World) -> np.ndarray:
    """Ego action 'go' for every world."""
    return np.ones(world.num_worlds, np.int64)


def stop(world: World) -> np.ndarray:
    """Ego action 'stop' for every world."""
    return np.zeros(world.num_worlds, np.int64)


def conflict_point(lane_a: str, lane_b: str) -> tuple[float, float, tuple[float, float]]:
    """Arc lengths on both lanes and the position of the conflict point of two lanes."""
    for cp in NET.conflict_points:
        if {cp.lane_a, cp.lane_b} == {lane_a, lane_b}:
            if cp.lane_a == lane_a:
                return cp.s_a, cp.s_b, cp.point
            return cp.s_b, cp.s_a, cp.point
    raise KeyError((lane_a, lane_b))
