"""Replays the viewer's tests share: one busy generic episode, driven by the Oracle and by an
untrained (seeded) Q-network."""

from __future__ import annotations

from functools import cache

import numpy as np

from midas.evaluate.replay import generic_replay
from midas.planners import Oracle
from midas.roads import RoadNetwork, builtin_map
from midas.scenarios import GenericEpisodes
from midas.sim import EpisodeSpec, SimConfig
from midas.viz.html import Replay

#: Seed and size of the episode: 20 agents, several with a finite TTC with the ego.
SEED, AGENTS = 1, 20
SIM = SimConfig(action_noise=0.1)


@cache
def network() -> RoadNetwork:
    return builtin_map()


@cache
def spec() -> EpisodeSpec:
    return GenericEpisodes(network(), SIM).draw(np.random.default_rng(SEED), AGENTS)


@cache
def oracle_replay() -> Replay:
    return generic_replay(network(), SIM, Oracle(), spec(), SEED)


@cache
def q_network_replay() -> Replay:
    import torch

    from midas.learn.networks import make_network
    from midas.learn.planner import QNetworkPlanner

    with torch.random.fork_rng():
        torch.manual_seed(0)
        net = make_network("mlp", SIM.max_agents, SIM.num_features)
    return generic_replay(
        network(), SIM, QNetworkPlanner(net, name="mlp (untrained)"), spec(), SEED
    )


@cache
def fleet_replay() -> Replay:
    """The same episode as a fleet's: half its vehicles always go, the Oracle drives the rest."""
    from midas.evaluate.fleet import controlled_vehicles
    from midas.evaluate.fleet_replay import fleet_replays

    def always_go(obs: np.ndarray, mask: np.ndarray, beta: np.ndarray) -> np.ndarray:
        return np.ones(len(obs), np.int64)

    learned = controlled_vehicles([spec()], SIM.max_agents, share=0.5, seed=0)
    title = "always go · fleet of the generic episode"
    return fleet_replays(network(), SIM, always_go, [spec()], learned, [title], [()])[0]
