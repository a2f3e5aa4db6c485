"""The training-only reward terms against hand-computed cases."""

from __future__ import annotations

import numpy as np

from midas.learn.shaping import ego_in_junction, junction_lanes, junction_stop_penalty
from midas.roads import builtin_map


def test_a_stop_inside_a_junction_costs_the_penalty_and_nothing_else_does() -> None:
    network = builtin_map()
    junction = junction_lanes(network)
    inside = {lane for inter in network.intersections for lane in inter.lanes}
    ids = [lane.id for lane in network.lanes]
    j = next(i for i, lane in enumerate(ids) if lane in inside)
    a = next(i for i, lane in enumerate(ids) if lane not in inside)
    assert junction[j] and not junction[a] and junction.sum() == len(inside)
    # three worlds, the ego's route [approach, junction lane]: on the junction lane (slot 1),
    # on the approach (slot 0), on the junction lane again
    route_lane = np.zeros((3, 2, 2), np.int32)
    route_lane[:, 0] = [a, j]
    lane_slot = np.array([[1, 0], [0, 0], [1, 0]], np.int32)
    in_junction = ego_in_junction(route_lane, lane_slot, junction)
    assert in_junction.tolist() == [True, False, True]
    # stop inside: −0.5; stop on the approach: 0; go inside: 0
    term = junction_stop_penalty(in_junction, np.array([0, 0, 1]), 0.5)
    assert term.tolist() == [-0.5, 0.0, 0.0]
