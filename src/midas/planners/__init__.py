"""Rule-based planners for the ego: the TTC Oracle and the Car Follower."""

from midas.planners.base import Planner, QValuedPlanner, last_q_values, make_planner
from midas.planners.car_follower import CarFollower
from midas.planners.oracle import Oracle

__all__ = ["CarFollower", "Oracle", "Planner", "QValuedPlanner", "last_q_values", "make_planner"]
