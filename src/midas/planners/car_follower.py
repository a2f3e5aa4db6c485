"""The Car Follower baseline: keep a minimum distance to the car ahead, ignore everyone else."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from midas.sim.world import World


class CarFollower:
    """Goes unless a vehicle ahead on the ego's own route is within ``SimConfig.follow_distance``.

    The distance is the gap between footprints (centre distance minus both circumscribed radii),
    3.76 m by default (1 m plus 0.3 × 9.2 m, the original's follow distance).
    """

    name = "car-follower"
    needs_observation = False

    def act(self, world: World) -> NDArray[np.int8]:
        """(B,) ego actions."""
        return np.asarray(world.state.front_gap > world.config.follow_distance, dtype=np.int8)
