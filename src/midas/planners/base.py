"""The planner protocol: a policy for the ego of every world of a batch."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.names import RULE_PLANNERS
from midas.sim.world import World


class Planner(Protocol):
    """Chooses the ego's action in every world from the world's state before the step."""

    name: str
    #: Whether :meth:`act` reads the world's observation buffers (the world then computes them).
    needs_observation: bool

    def act(self, world: World) -> NDArray[np.int8]:
        """(B,) ego actions, 0 = stop, 1 = go."""
        ...


def make_planner(name: str) -> Planner:
    """The planner called ``name`` (one of :data:`midas.names.RULE_PLANNERS`)."""
    from midas.planners.car_follower import CarFollower
    from midas.planners.oracle import Oracle

    if name == "oracle":
        return Oracle()
    if name == "car-follower":
        return CarFollower()
    raise ConfigError(f"unknown planner {name!r}; choose one of: {', '.join(RULE_PLANNERS)}")
