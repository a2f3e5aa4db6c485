"""The planner protocol: a policy for the ego of every world of a batch."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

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


@runtime_checkable
class QValuedPlanner(Planner, Protocol):
    """A planner that scores both actions (a Q-network); rule-based planners have no scores.

    After each :meth:`act`, ``last_q_values`` holds its Q-values of that call: (B, H, 2)
    float32, H heads × 2 actions (0 stop, 1 go), NaN for the worlds it did not score (episodes
    not running); None before the first call.
    """

    last_q_values: NDArray[np.float32] | None


def last_q_values(planner: Planner, num_worlds: int) -> NDArray[np.float32] | None:
    """The Q-values ``planner`` computed in its last :meth:`Planner.act`, (B, H, 2) float32, or
    None for a planner without Q-values (:class:`QValuedPlanner`).

    Raises:
        ConfigError: if a planner's ``last_q_values`` is missing after a call or is not
            (num_worlds, H, 2).
    """
    if not isinstance(planner, QValuedPlanner):
        return None
    q = planner.last_q_values
    if q is None:
        raise ConfigError(f"planner {planner.name!r} has no Q-values of its last act()")
    q = np.asarray(q, dtype=np.float32)
    if q.ndim != 3 or q.shape[0] != num_worlds or q.shape[2] != 2:
        raise ConfigError(
            f"planner {planner.name!r}: last_q_values must be (B = {num_worlds}, heads, 2), "
            f"got {q.shape}"
        )
    return q


def make_planner(name: str) -> Planner:
    """The planner called ``name`` (one of :data:`midas.names.RULE_PLANNERS`)."""
    from midas.planners.car_follower import CarFollower
    from midas.planners.oracle import Oracle

    if name == "oracle":
        return Oracle()
    if name == "car-follower":
        return CarFollower()
    raise ConfigError(f"unknown planner {name!r}; choose one of: {', '.join(RULE_PLANNERS)}")
