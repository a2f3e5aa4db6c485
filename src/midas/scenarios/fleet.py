"""Fleet episodes: generic episodes crowded with 10–25 agents, every vehicle's goal within reach.

A fleet evaluation (:mod:`midas.evaluate.fleet`) counts every vehicle's own outcome, so an
agent whose route its driver cannot finish in the episode's time limit times out whoever
drives: in the generic episodes an agent's route runs on two lanes past the ego's
neighbourhood, and 6.7 % of the validation set's vehicles would need more than the 20 s limit
at their own desired speed without a single stop. A fleet episode is a generic episode
(:class:`~midas.scenarios.generic.GenericEpisodes`, same placement) with a fixed number of
requested agents whose every agent's route is cut at the end of its last lane that the agent
reaches, driving at its desired speed from the start, within ``reach_s`` seconds (at least its
first lane is kept); the ego's route is the generic one (its start lane, its intersection lane,
two successors). Chosen where the issue is silent: ``reach_s`` is half the time limit (10 s of
20 s), so that a vehicle that waits at its junction as long again still finishes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from midas.errors import ConfigError
from midas.roads.network import RoadNetwork
from midas.scenarios.generic import GenericEpisodes
from midas.sim.config import SimConfig
from midas.sim.spec import AgentSpec, EpisodeSpec

#: The requested agents of the suite's fleet episodes, as many episodes of each.
FLEET_AGENT_COUNTS: tuple[int, ...] = (10, 15, 20, 25)


def default_reach_s(sim: SimConfig) -> float:
    """Half the episode's time limit, seconds: how far ahead a fleet episode's goals lie."""
    return 0.5 * sim.max_steps * sim.dt


def reachable_route(
    network: RoadNetwork, sim: SimConfig, agent: AgentSpec, reach_s: float
) -> AgentSpec:
    """``agent`` with its route cut after the last lane whose end it reaches within ``reach_s``
    seconds at its desired speed (its first lane always kept)."""
    budget = reach_s * sim.speed(agent.beta) + agent.start_s
    end = 0.0
    keep = 1
    for k, lane_id in enumerate(agent.route):
        end += network.lane(lane_id).length
        if end > budget and k > 0:
            break
        keep = k + 1
    return dataclasses.replace(agent, route=agent.route[:keep])


def fleet_episode(
    generic: GenericEpisodes, rng: np.random.Generator, num_agents: int, reach_s: float
) -> EpisodeSpec:
    """One fleet episode: a generic episode of ``num_agents`` requested agents (fewer where the
    neighbourhood is full), each agent's route cut to what it reaches in ``reach_s`` s."""
    spec = generic.draw(rng, num_agents)
    agents = tuple(reachable_route(generic.network, generic.sim, a, reach_s) for a in spec.agents)
    return dataclasses.replace(spec, agents=agents)


def fleet_episodes(
    generic: GenericEpisodes,
    rng: np.random.Generator,
    per_count: int,
    agent_counts: Sequence[int] = FLEET_AGENT_COUNTS,
    reach_s: float | None = None,
) -> list[tuple[int, EpisodeSpec]]:
    """``per_count`` fleet episodes of each requested agent count, in order of the counts:
    (requested agents, episode) pairs; ``reach_s`` defaults to :func:`default_reach_s`.

    Raises:
        ConfigError: for a negative ``per_count`` or a ``reach_s`` that is not positive.
    """
    reach = default_reach_s(generic.sim) if reach_s is None else reach_s
    if per_count < 0:
        raise ConfigError(f"per_count must be ≥ 0, got {per_count}")
    if not reach > 0:
        raise ConfigError(f"reach_s must be positive, got {reach}")
    return [
        (n, fleet_episode(generic, rng, n, reach)) for n in agent_counts for _ in range(per_count)
    ]
