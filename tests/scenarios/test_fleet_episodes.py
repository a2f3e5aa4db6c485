"""Fleet episodes: generic episodes of fixed agent counts, every agent's goal within reach."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.roads import builtin_map
from midas.scenarios.fleet import (
    FLEET_AGENT_COUNTS,
    default_reach_s,
    fleet_episodes,
    reachable_route,
)
from midas.scenarios.generic import GenericEpisodes
from midas.sim.config import SimConfig

NET = builtin_map()
SIM = SimConfig()


def _free_flow_s(route: tuple[str, ...], start_s: float, beta: float) -> float:
    return (sum(NET.lane(lane).length for lane in route) - start_s) / SIM.speed(beta)


def test_a_route_is_cut_after_its_last_lane_within_reach() -> None:
    generic = GenericEpisodes(NET, SIM)
    spec = generic.draw(np.random.default_rng(4), 12)
    agent = max(spec.agents, key=lambda a: len(a.route))
    lengths = [NET.lane(lane).length for lane in agent.route]
    speed = SIM.speed(agent.beta)
    # By hand: the time to each lane's end, then the reach that keeps exactly two lanes.
    ends = (np.cumsum(lengths) - agent.start_s) / speed
    assert len(agent.route) >= 3
    reach = float(ends[1] + ends[2]) / 2
    cut = reachable_route(NET, SIM, agent, reach)
    assert cut.route == agent.route[:2]
    assert dataclasses.replace(cut, route=agent.route) == agent
    # Every lane within reach: nothing cut; no lane's end within reach: the first lane kept.
    assert reachable_route(NET, SIM, agent, float(ends[-1]) + 1.0) == agent
    assert reachable_route(NET, SIM, agent, 1e-6).route == agent.route[:1]


def test_fleet_episodes_counts_reach_and_determinism() -> None:
    generic = GenericEpisodes(NET, SIM)
    reach = default_reach_s(SIM)
    assert reach == pytest.approx(10.0)  # half of the 200 steps of 0.1 s
    pairs = fleet_episodes(generic, np.random.default_rng(7), 3)
    assert [n for n, _ in pairs] == [n for n in FLEET_AGENT_COUNTS for _ in range(3)]
    plain = np.random.default_rng(7)
    for n, spec in pairs:
        spec.validate(NET, SIM)
        assert len(spec.agents) <= n
        generic_spec = generic.draw(plain, n)  # the same draws, uncut
        assert spec.ego == generic_spec.ego and spec.seed == generic_spec.seed
        for agent, whole in zip(spec.agents, generic_spec.agents, strict=True):
            assert whole.route[: len(agent.route)] == agent.route
            first_lane_s = _free_flow_s(agent.route[:1], agent.start_s, agent.beta)
            assert _free_flow_s(agent.route, agent.start_s, agent.beta) <= max(reach, first_lane_s)
    again = fleet_episodes(generic, np.random.default_rng(7), 3)
    assert [s.to_dict() for _, s in again] == [s.to_dict() for _, s in pairs]


def test_fleet_episodes_refuse_bad_sizes() -> None:
    generic = GenericEpisodes(NET, SIM)
    with pytest.raises(ConfigError, match="per_count"):
        fleet_episodes(generic, np.random.default_rng(0), -1)
    with pytest.raises(ConfigError, match="reach_s"):
        fleet_episodes(generic, np.random.default_rng(0), 1, reach_s=0.0)
