"""Generic episodes: determinism, validity, agent counts, ids, the ego's route and spacing."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.roads import Intersection, Lane, RoadNetwork
from midas.scenarios import GenericConfig, GenericEpisodes
from midas.sim import EpisodeSpec, SimConfig


def draw(episodes: GenericEpisodes, seed: int, num_agents: int | None = None) -> EpisodeSpec:
    return episodes.draw(np.random.default_rng(seed), num_agents)


def start_positions(network: RoadNetwork, spec: EpisodeSpec) -> np.ndarray:
    """(V, 2) start positions of the ego and agents, metres."""
    rows = []
    for v in spec.vehicles:
        x, y, _ = network.route_poses(v.route, v.start_s)
        rows.append((float(x), float(y)))
    return np.array(rows)


# ----------------------------------------------------------------------------- determinism
def test_same_seed_gives_identical_specs(episodes: GenericEpisodes) -> None:
    for seed in range(5):
        assert draw(episodes, seed) == draw(episodes, seed)
    # A sequence of draws from one generator repeats too.
    a, b = np.random.default_rng(42), np.random.default_rng(42)
    assert [episodes.draw(a) for _ in range(4)] == [episodes.draw(b) for _ in range(4)]


def test_same_seed_on_a_fresh_generator_object(neighborhood: RoadNetwork) -> None:
    first, second = GenericEpisodes(neighborhood), GenericEpisodes(neighborhood)
    for seed in (3, 17):
        assert draw(first, seed, 12).to_dict() == draw(second, seed, 12).to_dict()


def test_different_seeds_differ(episodes: GenericEpisodes) -> None:
    specs = [draw(episodes, seed, 5) for seed in range(10)]
    for a, b in itertools.combinations(specs, 2):
        assert a != b
    assert len({s.seed for s in specs}) == 10
    assert len({s.ego.beta for s in specs}) == 10


# ----------------------------------------------------------------------------- validity
@pytest.mark.parametrize("num_agents", [0, 5, 25, None])
def test_every_spec_validates(
    episodes: GenericEpisodes, neighborhood: RoadNetwork, num_agents: int | None
) -> None:
    sim = SimConfig()
    for seed in range(12):
        spec = draw(episodes, seed, num_agents)
        spec.validate(neighborhood, sim)
        assert isinstance(spec.seed, int) and 0 <= spec.seed < 2**63
        for agent in spec.agents:
            assert len(agent.route) <= sim.max_route_lanes
            assert 0.0 <= agent.start_s < neighborhood.lane(agent.route[0]).length
            assert -1.0 <= agent.beta <= 1.0


@pytest.mark.parametrize("num_agents", [0, 5])
def test_small_counts_are_exact(episodes: GenericEpisodes, num_agents: int) -> None:
    for seed in range(10):
        assert len(draw(episodes, seed, num_agents).agents) == num_agents


def test_crowded_count_is_nearly_exact(episodes: GenericEpisodes) -> None:
    counts = [len(draw(episodes, seed, 25).agents) for seed in range(10)]
    assert all(c <= 25 for c in counts)
    assert np.mean(counts) >= 20


def test_default_count_lies_in_the_configured_range(neighborhood: RoadNetwork) -> None:
    episodes = GenericEpisodes(neighborhood, config=GenericConfig(min_agents=3, max_agents=6))
    counts = {len(draw(episodes, seed).agents) for seed in range(30)}
    assert counts <= {3, 4, 5, 6}
    assert len(counts) >= 3  # the count is drawn, not fixed


@pytest.mark.parametrize("num_agents", [0, 1, 7, 25])
def test_agent_ids_are_a_permutation_and_ego_priority_a_half_rank(
    episodes: GenericEpisodes, num_agents: int
) -> None:
    ranks = set()
    for seed in range(10):
        spec = draw(episodes, seed, num_agents)
        n = len(spec.agents)
        assert sorted(a.agent_id for a in spec.agents) == list(range(1, n + 1))
        assert spec.ego.agent_id == 0
        k = spec.ego_priority - 0.5
        assert k == int(k) and 0 <= k <= n
        ranks.add(int(k))
    if num_agents >= 7:
        assert len(ranks) > 1  # the rank is drawn per episode


def test_agent_ids_are_shuffled(episodes: GenericEpisodes) -> None:
    orders = {tuple(a.agent_id for a in draw(episodes, seed, 6).agents) for seed in range(10)}
    assert len(orders) > 1


# ----------------------------------------------------------------------------- the ego
def test_ego_route_crosses_an_intersection(
    episodes: GenericEpisodes, neighborhood: RoadNetwork
) -> None:
    for seed in range(40):
        ego = draw(episodes, seed, 0).ego
        assert len(ego.route) == 4
        neighborhood.check_route(ego.route)
        assert ego.route[1] in neighborhood.intersection_of_lane
        first = neighborhood.lane(ego.route[0])
        assert ego.start_s == pytest.approx(first.length - 2.5, abs=1e-12)
        assert -1.0 <= ego.beta <= 1.0


def test_ego_start_offset_is_configurable(neighborhood: RoadNetwork) -> None:
    near = GenericEpisodes(neighborhood, config=GenericConfig(ego_start_before_end=1.0))
    far = GenericEpisodes(neighborhood, config=GenericConfig(ego_start_before_end=100.0))
    for seed in range(5):
        ego = draw(near, seed, 0).ego
        assert ego.start_s == pytest.approx(neighborhood.lane(ego.route[0]).length - 1.0)
        assert draw(far, seed, 0).ego.start_s == 0.0  # clamped to the lane's start


@pytest.mark.parametrize("kind", ["t-intersection", "roundabout", "corner"])
def test_intersection_kind_filter(neighborhood: RoadNetwork, kind: str) -> None:
    episodes = GenericEpisodes(neighborhood, config=GenericConfig(intersection_kind=kind))
    seen = set()
    for seed in range(20):
        lane = draw(episodes, seed, 3).ego.route[1]
        inter = neighborhood.intersection(neighborhood.intersection_of_lane[lane])
        assert inter.kind == kind
        seen.add(inter.id)
    assert len(seen) == 4  # all four intersections of the kind are drawn


def test_unfiltered_draws_cover_every_kind(
    episodes: GenericEpisodes, neighborhood: RoadNetwork
) -> None:
    kinds = set()
    for seed in range(60):
        lane = draw(episodes, seed, 0).ego.route[1]
        kinds.add(neighborhood.intersection(neighborhood.intersection_of_lane[lane]).kind)
    assert kinds == {"t-intersection", "roundabout", "corner"}


# ----------------------------------------------------------------------------- spacing
@pytest.mark.parametrize("num_agents", [5, 25])
def test_no_two_vehicles_start_closer_than_the_collision_distance(
    episodes: GenericEpisodes, neighborhood: RoadNetwork, num_agents: int
) -> None:
    limit = SimConfig().collision_distance
    assert limit == pytest.approx(2 * math.sqrt(2) + 1)
    for seed in range(10):
        p = start_positions(neighborhood, draw(episodes, seed, num_agents))
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
        np.fill_diagonal(d, np.inf)
        assert d.min() >= limit, seed


def test_agents_start_near_the_ego(episodes: GenericEpisodes, neighborhood: RoadNetwork) -> None:
    """Agents are placed on lanes around the ego's route, not anywhere on the map."""
    for seed in range(5):
        spec = draw(episodes, seed, 10)
        p = start_positions(neighborhood, spec)
        assert np.all(np.hypot(*(p[1:] - p[0]).T) < 120.0)
        # Near: every agent's start lane lies within the lane-set depth of the ego's route.
        reach = set(spec.ego.route)
        for _ in range(episodes.config.max_lane_set_depth + 2):
            reach |= {n for lane in reach for n in neighborhood.successors(lane)}
            reach |= {n for lane in reach for n in neighborhood.predecessors(lane)}
        assert all(a.route[0] in reach for a in spec.agents)


# ----------------------------------------------------------------------------- configuration
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"min_agents": 5, "max_agents": 2}, "min_agents ≤ max_agents"),
        ({"min_agents": -1}, "min_agents"),
        ({"min_agents": 1.5}, "min_agents must be an integer"),
        ({"max_agents": True}, "max_agents must be an integer"),
        ({"extra_lanes": 1.5}, "extra_lanes must be an integer"),
        ({"max_tries": 2.0}, "max_tries must be an integer"),
        ({"ego_start_before_end": float("nan")}, "ego_start_before_end must be a finite"),
        ({"ego_start_before_end": "2.5"}, "ego_start_before_end must be a finite"),
        ({"spawn_horizon_s": float("inf")}, "spawn_horizon_s must be a finite"),
        ({"intersection_kind": "highway"}, "intersection_kind.*'highway'"),
        ({"max_tries": 0}, "max_tries"),
        ({"max_lane_set_depth": 0}, "max_lane_set_depth"),
        ({"ego_start_before_end": -1.0}, "ego_start_before_end"),
        ({"extra_lanes": -1}, "extra_lanes"),
        ({"spawn_horizon_s": 0.0}, "spawn_horizon_s"),
    ],
)
def test_bad_generic_config(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        GenericConfig(**kwargs)  # type: ignore[arg-type]


def test_too_many_agents(neighborhood: RoadNetwork, episodes: GenericEpisodes) -> None:
    with pytest.raises(ConfigError, match="26"):
        episodes.draw(np.random.default_rng(0), 26)
    with pytest.raises(ConfigError, match="num_agents"):
        episodes.draw(np.random.default_rng(0), -1)
    with pytest.raises(ConfigError, match="max_agents 26"):
        GenericEpisodes(neighborhood, config=GenericConfig(max_agents=26))
    with pytest.raises(ConfigError, match="capacity"):
        GenericEpisodes(neighborhood, sim=SimConfig(max_agents=10))
    small = GenericEpisodes(
        neighborhood, sim=SimConfig(max_agents=6), config=GenericConfig(max_agents=5)
    )
    assert len(draw(small, 0, 5).agents) == 5
    with pytest.raises(ConfigError, match=r"\[0, 5\]"):
        draw(small, 0, 6)


def test_map_without_the_requested_kind() -> None:
    lanes = [
        Lane.straight("S0", (5, 0), (15, 0)),
        Lane.arc("K0", (15, 0), (15, 20), (15, 10), "left"),
        Lane.straight("S1", (15, 20), (5, 20)),
        Lane.arc("K1", (5, 20), (5, 0), (5, 10), "left"),
    ]
    succ = {"S0": ["K0"], "K0": ["S1"], "S1": ["K1"], "K1": ["S0"]}
    net = RoadNetwork("oval", lanes, succ, [Intersection("k", "corner", ("K0",))])
    with pytest.raises(ConfigError, match="no intersection of kind 'roundabout'"):
        GenericEpisodes(net, config=GenericConfig(intersection_kind="roundabout"))
    # The corner works, and a few agents fit on the oval.
    episodes = GenericEpisodes(net, config=GenericConfig(max_agents=3))
    spec = draw(episodes, 1, 2)
    spec.validate(net, SimConfig())
    assert spec.ego.route[:2] == ("S0", "K0")
    no_inter = RoadNetwork("bare", lanes, succ)
    with pytest.raises(ConfigError, match="no intersection"):
        GenericEpisodes(no_inter)


@pytest.mark.parametrize("num_agents", [2.5, True, -1, 26, "3"])
def test_a_requested_agent_count_must_be_an_integer_in_range(
    episodes: GenericEpisodes, num_agents: object
) -> None:
    with pytest.raises(ConfigError, match="num_agents must be an integer in"):
        draw(episodes, 0, num_agents)  # type: ignore[arg-type]
