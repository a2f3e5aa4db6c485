"""The Car Follower keeps its distance to the car ahead on its route and ignores the rest."""

from __future__ import annotations

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.planners import CarFollower, make_planner
from midas.sim import SimConfig
from midas.sim import kernels as K
from tests.sim.scenes import EAST_STRAIGHT, NET, make_spec, world_with

RADIUS = SimConfig().footprint_radius


@pytest.mark.parametrize(("gap", "expected"), [(3.0, 0), (3.7, 0), (3.8, 1), (8.0, 1)])
def test_stops_iff_the_car_ahead_is_within_the_follow_distance(gap: float, expected: int) -> None:
    centre = gap + 2 * RADIUS
    world = world_with(make_spec((EAST_STRAIGHT, 5.0, 0.0), [(EAST_STRAIGHT, 5.0 + centre, 0.0)]))
    assert world.state.front_gap[0] == pytest.approx(gap)
    assert CarFollower().act(world)[0] == expected


def test_ignores_cars_behind_and_on_other_routes() -> None:
    behind = (EAST_STRAIGHT, 1.0, 0.0)
    opposite = (("F1", "F7", "F4"), 10.0, 0.0)  # southbound, 4 m to the side
    world = world_with(make_spec((EAST_STRAIGHT, 5.0, 0.0), [behind, opposite]))
    assert world.state.front_gap[0] == np.inf
    assert CarFollower().act(world)[0] == 1


def test_follows_a_slow_car_without_collision() -> None:
    world = world_with(make_spec((EAST_STRAIGHT, 0.0, 1.0), [(EAST_STRAIGHT, 12.0, -1.0)]))
    follower = CarFollower()
    while not world.done[0]:
        world.step(follower.act(world))
    assert world.state.outcome[0] != K.COLLISION
    assert NET.route_length(EAST_STRAIGHT) > 0


def test_make_planner_rejects_unknown_names() -> None:
    assert make_planner("car-follower").name == "car-follower"
    with pytest.raises(ConfigError, match="oracle, car-follower"):
        make_planner("autopilot")
