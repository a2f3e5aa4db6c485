"""Varied traffic: the agents of an episode given other drivers than the paper's.

Every data set's agents are the paper's Oracle drivers, all with one TTC threshold
(``ttc_travel / v``). :class:`TrafficVariety` redraws each agent of an episode: with probability
``car_followers`` it becomes a Car Follower (it yields to no one and stops only for the car ahead
on its route), otherwise it stays an Oracle driver whose threshold is scaled by a factor drawn
uniformly in ``ttc_scale`` (above 1 a more cautious driver, below 1 a bolder one); either kind
acts on its decision of a number of steps before, drawn uniformly among the integers of
``reaction_steps`` (a driver slow to react). It is a training option
(``TrainConfig.car_follower_agents``, ``agent_ttc_scale``, ``agent_reaction_steps``): the
behaviour experiments' perturbation, Bernoulli noise on the agents' actions, stays unseen in
training. The routes, starts, driver types and ids of the episode are kept.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from midas.errors import ConfigError
from midas.sim.spec import MAX_REACTION_STEPS, EpisodeSpec
from midas.validate import is_finite_number, require_number


def require_scale_range(name: str, value: object) -> tuple[float, float]:
    """``value``, if it is a pair (low, high) of finite numbers with 0 ≤ low ≤ high."""
    if (
        not isinstance(value, tuple)
        or len(value) != 2
        or not all(is_finite_number(v) and v >= 0 for v in value)
        or value[0] > value[1]
    ):
        raise ConfigError(
            f"{name} must be a pair (low, high) of finite numbers with 0 ≤ low ≤ high, "
            f"got {value!r}"
        )
    return float(value[0]), float(value[1])


def require_step_range(name: str, value: object) -> tuple[int, int]:
    """``value``, if it is a pair (low, high) of integers with 0 ≤ low ≤ high ≤
    ``MAX_REACTION_STEPS``."""
    if (
        not isinstance(value, tuple)
        or len(value) != 2
        or not all(type(v) is int for v in value)
        or not 0 <= value[0] <= value[1] <= MAX_REACTION_STEPS
    ):
        raise ConfigError(
            f"{name} must be a pair (low, high) of integers with 0 ≤ low ≤ high ≤ "
            f"{MAX_REACTION_STEPS}, got {value!r}"
        )
    return value[0], value[1]


@dataclass(frozen=True)
class TrafficVariety:
    """How the agents of an episode are redrawn (the defaults change nothing).

    Attributes:
        car_followers: Probability that each agent is a Car Follower.
        ttc_scale: (low, high): each Oracle agent's threshold scale is drawn uniformly in it.
        reaction_steps: (low, high): each agent's reaction delay, steps, drawn uniformly among
            the integers low … high.
    """

    car_followers: float = 0.0
    ttc_scale: tuple[float, float] = (1.0, 1.0)
    reaction_steps: tuple[int, int] = (0, 0)

    def __post_init__(self) -> None:
        require_number("car_followers", self.car_followers, 0.0, 1.0)
        require_scale_range("ttc_scale", self.ttc_scale)
        require_step_range("reaction_steps", self.reaction_steps)

    @property
    def varies(self) -> bool:
        """Whether :meth:`apply` changes any episode."""
        return (
            self.car_followers > 0.0
            or self.ttc_scale != (1.0, 1.0)
            or self.reaction_steps != (0, 0)
        )

    def apply(self, spec: EpisodeSpec, rng: np.random.Generator) -> EpisodeSpec:
        """``spec`` with its agents redrawn from ``rng``: three uniform draws per agent, in the
        agents' order (whether it is a Car Follower, its scale, its delay), whatever the
        settings, so that the draws of one agent do not depend on another's outcome. The delay
        is ``low + ⌊u · (high − low + 1)⌋``."""
        if not spec.agents:
            return spec
        draws = rng.random((len(spec.agents), 3))
        low, high = self.ttc_scale
        first, last = self.reaction_steps
        agents = []
        for agent, (u_driver, u_scale, u_delay) in zip(spec.agents, draws, strict=True):
            delay = min(last, first + int(u_delay * (last - first + 1)))
            if u_driver < self.car_followers:
                driver, scale = "car-follower", 1.0
            else:
                driver, scale = "oracle", low + (high - low) * float(u_scale)
            agents.append(
                dataclasses.replace(agent, driver=driver, ttc_scale=scale, reaction_steps=delay)
            )
        return dataclasses.replace(spec, agents=tuple(agents))
