"""Training-only reward terms, added to the simulator's reward of the ego in training episodes
(never in validation or evaluation: the metrics stay the paper's).

- :func:`junction_stop_penalty`: a stop inside a junction costs ``TrainConfig.
  junction_stop_penalty`` a step, so that an ego that has entered a junction clears it rather
  than wait there, where drivers that do not yield run into it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from midas.roads.network import RoadNetwork


def junction_lanes(network: RoadNetwork) -> NDArray[np.bool_]:
    """(L,) bool: which of the network's lanes (by index) lie inside an intersection."""
    inside = {lane for inter in network.intersections for lane in inter.lanes}
    return np.array([lane.id in inside for lane in network.lanes], np.bool_)


def ego_in_junction(
    route_lane: NDArray[np.int32], lane_slot: NDArray[np.int32], junction: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """(B,) whether each world's ego is on a junction lane, from the state's ``route_lane``
    (B, N, R) and ``lane_slot`` (B, N) and :func:`junction_lanes`."""
    B = route_lane.shape[0]
    lane = route_lane[np.arange(B), 0, lane_slot[:, 0]]
    return np.asarray(junction[lane], np.bool_)


def junction_stop_penalty(
    in_junction: NDArray[np.bool_], actions: NDArray[np.int64], penalty: float
) -> NDArray[np.float64]:
    """(B,) the reward term of each world's step: −``penalty`` where the ego, inside a junction
    before the step, stopped."""
    return np.where(in_junction & (np.asarray(actions) == 0), -float(penalty), 0.0)
