"""Interaction episodes: sites, counts, determinism, validity, rollout timing, real interactions."""

from __future__ import annotations

import collections
import itertools
import math

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.planners import Oracle
from midas.roads import RoadNetwork
from midas.scenarios import GenericEpisodes
from midas.scenarios.interaction import (
    ARRIVAL_STEPS,
    BETA_BINS,
    PAPER_COUNTS,
    START_MARGIN_M,
    THREE_WAY_ORDERINGS,
    InteractionEpisode,
    InteractionEpisodes,
)
from midas.scenarios.sites import conflict_sites
from midas.sim import AgentSpec, SimConfig, World
from midas.sim import kernels as K

SIM = SimConfig()
SMALL = {(1, "essential"): 6, (1, "basic"): 4, (2, "basic"): 2, (3, "basic"): 4}


@pytest.fixture(scope="module")
def generator(neighborhood: RoadNetwork) -> InteractionEpisodes:
    return InteractionEpisodes(neighborhood)


@pytest.fixture(scope="module")
def full(generator: InteractionEpisodes) -> list[InteractionEpisode]:
    """The default (paper-sized) build with seed 0."""
    return generator.build(np.random.default_rng(0))


@pytest.fixture(scope="module")
def arrivals(generator: InteractionEpisodes, full: list[InteractionEpisode]) -> np.ndarray:
    return generator.nominal_arrivals(full)


def interacting(episode: InteractionEpisode) -> list[AgentSpec]:
    by_id = {a.agent_id: a for a in episode.spec.agents}
    return [by_id[i] for i in episode.interacting]


def site_lane(
    generator: InteractionEpisodes, episode: InteractionEpisode, vehicle: AgentSpec
) -> str:
    lanes = generator._site_by_id[episode.site].lanes
    (lane,) = [lane for lane in vehicle.route if lane in lanes]
    return lane


def beta_bin(beta: float) -> int:
    for i, (low, high) in enumerate(BETA_BINS):
        if low <= beta < high or (i == len(BETA_BINS) - 1 and beta == high):
            return i
    raise AssertionError(f"β = {beta} lies in no bin")


# ----------------------------------------------------------------------------- sites
def test_sites_of_the_neighbourhood_map(neighborhood: RoadNetwork) -> None:
    sites = conflict_sites(neighborhood)
    assert sites == conflict_sites(neighborhood)
    assert len({s.id for s in sites}) == len(sites) == 20
    two = [s for s in sites if len(s.lanes) == 2]
    three = [s for s in sites if len(s.lanes) == 3]
    assert len(two) == 16 and len(three) == 4
    assert all(s.kind == "merge" for s in two) and all(s.kind == "cross" for s in three)
    per_inter = collections.Counter((s.intersection, len(s.lanes)) for s in sites)
    for inter in neighborhood.intersections:
        if inter.kind == "t-intersection":
            assert per_inter[(inter.id, 2)] == 3 and per_inter[(inter.id, 3)] == 1
        elif inter.kind == "roundabout":
            assert per_inter[(inter.id, 2)] == 1 and per_inter[(inter.id, 3)] == 0
        else:
            assert per_inter[(inter.id, 2)] == per_inter[(inter.id, 3)] == 0
    assert sites[0].intersection == "t1" and sites[-1].intersection == "r4"
    assert "t4:B7+B10+B11" in {s.id for s in sites}
    for site in sites:
        assert site.intersection_kind == neighborhood.intersection(site.intersection).kind
        assert site.id == f"{site.intersection}:{'+'.join(site.lanes)}"
        for lane_id, s in zip(site.lanes, site.s, strict=True):
            assert neighborhood.intersection_of_lane[lane_id] == site.intersection
            x, y, _ = neighborhood.lane(lane_id).pose_at(s)
            assert math.hypot(float(x) - site.point[0], float(y) - site.point[1]) < 1e-6


# ----------------------------------------------------------------------------- counts
def test_default_build_has_the_papers_counts(full: list[InteractionEpisode]) -> None:
    assert len(full) == 1917 == sum(PAPER_COUNTS.values())
    counts = collections.Counter((e.setting, e.variant) for e in full)
    assert counts == collections.Counter(PAPER_COUNTS)
    assert [(e.setting, e.variant) for e in full] == sorted(
        ((e.setting, e.variant) for e in full), key=lambda b: (b[0], b[1] != "essential")
    )
    for e in full:
        assert len(e.interacting) == (1 if e.setting == 1 else 2)
        assert len(e.arrival_offsets) == len(e.interacting)


def test_every_site_is_used_about_equally(
    generator: InteractionEpisodes, full: list[InteractionEpisode]
) -> None:
    for setting in (1, 2, 3):
        used = collections.Counter(e.site for e in full if e.setting == setting)
        sites = [s.id for s in generator.sites if setting < 3 or len(s.lanes) == 3]
        assert set(used) == set(sites)
        assert max(used.values()) - min(used.values()) <= 4, used
    for e in full:
        site = generator._site_by_id[e.site]
        assert (e.intersection, e.intersection_kind) == (site.intersection, site.intersection_kind)


def test_small_counts_build_just_those_blocks(generator: InteractionEpisodes) -> None:
    episodes = generator.build(np.random.default_rng(5), SMALL)
    assert collections.Counter((e.setting, e.variant) for e in episodes) == collections.Counter(
        SMALL
    )
    basic1 = [e.arrival_offsets[0] for e in episodes if (e.setting, e.variant) == (1, "basic")]
    assert sorted(np.sign(basic1)) == [-1, -1, 1, 1]
    basic3 = [e.arrival_offsets for e in episodes if e.setting == 3]
    assert sorted(tuple(np.sign(k)) for k in basic3) == list(itertools.product((-1, 1), repeat=2))
    assert generator.build(np.random.default_rng(5), {}) == []


@pytest.mark.parametrize(
    ("counts", "named"),
    [
        ({(1, "essential"): -1}, "(1, 'essential')"),
        ({(4, "essential"): 3}, "(4, 'essential')"),
        ({"setting1": 3}, "'setting1'"),
        ({(1, "basic"): 3}, "(1, 'basic')"),
        ({(3, "basic"): 6}, "(3, 'basic')"),
        ({(2, "essential"): 2.0}, "(2, 'essential')"),
        ({(2, "essential"): True}, "(2, 'essential')"),
    ],
)
def test_bad_counts_raise_config_error_naming_the_block(
    generator: InteractionEpisodes, counts: dict, named: str
) -> None:
    with pytest.raises(ConfigError, match=named.replace("(", r"\(").replace(")", r"\)")):
        generator.build(np.random.default_rng(0), counts)


def test_generic_generator_must_share_map_and_config(neighborhood: RoadNetwork) -> None:
    other = GenericEpisodes(neighborhood, SimConfig(dt=0.05))
    with pytest.raises(ConfigError, match="same map and SimConfig"):
        InteractionEpisodes(neighborhood, SIM, other)


# ----------------------------------------------------------------------------- determinism
def test_same_seed_same_episodes_different_seed_differs(generator: InteractionEpisodes) -> None:
    a = generator.build(np.random.default_rng(11), SMALL)
    b = generator.build(np.random.default_rng(11), SMALL)
    c = generator.build(np.random.default_rng(12), SMALL)
    assert a == b
    assert [e.spec.to_dict() for e in a] == [e.spec.to_dict() for e in b]
    assert a != c
    assert {e.spec.ego.beta for e in a}.isdisjoint({e.spec.ego.beta for e in c})


# ----------------------------------------------------------------------------- validity
def test_every_spec_validates(neighborhood: RoadNetwork, full: list[InteractionEpisode]) -> None:
    for e in full:
        e.spec.validate(neighborhood, SIM)
        assert len(e.spec.agents) <= SIM.max_agents - 1


def test_routes_pass_the_site_with_two_lanes_after_it(
    neighborhood: RoadNetwork, generator: InteractionEpisodes, full: list[InteractionEpisode]
) -> None:
    for e in full:
        vehicles = [e.spec.ego, *interacting(e)]
        lanes = [site_lane(generator, e, v) for v in vehicles]
        for v, lane in zip(vehicles, lanes, strict=True):
            assert v.route[-3] == lane
            assert v.start_s >= START_MARGIN_M
        if e.setting == 2:
            b, c = interacting(e)
            assert c.route == b.route and c.start_s < b.start_s
            assert lanes[0] != lanes[1]
        else:
            assert len(set(lanes)) == len(lanes)


def test_setting3_orderings_put_the_ego_on_each_site_lane(
    generator: InteractionEpisodes, full: list[InteractionEpisode]
) -> None:
    seen = set()
    for e in full:
        if e.setting != 3:
            continue
        lanes = generator._site_by_id[e.site].lanes
        order = tuple(
            lanes.index(site_lane(generator, e, v)) for v in (e.spec.ego, *interacting(e))
        )
        assert order in THREE_WAY_ORDERINGS
        seen.add(order)
    assert seen == set(THREE_WAY_ORDERINGS)


def test_platoon_follower_sits_at_the_follow_distance(
    neighborhood: RoadNetwork, full: list[InteractionEpisode]
) -> None:
    for e in (e for e in full if e.setting == 2):
        b, c = interacting(e)
        xb, yb, _ = neighborhood.route_poses(b.route, b.start_s)
        xc, yc, _ = neighborhood.route_poses(c.route, c.start_s)
        gap = math.hypot(float(xb - xc), float(yb - yc)) - 2.0 * SIM.footprint_radius
        assert SIM.follow_distance <= gap < SIM.follow_distance + 0.01


def test_beta_bins_are_respected_and_enumerated(full: list[InteractionEpisode]) -> None:
    for setting in (1, 2, 3):
        episodes = [e for e in full if e.setting == setting]
        combos = collections.Counter(
            tuple(beta_bin(v.beta) for v in (e.spec.ego, *interacting(e))) for e in episodes
        )
        n = 2 if setting == 1 else 3
        assert set(combos) == set(itertools.product(range(3), repeat=n))
        for e in episodes:
            assert all(-1.0 <= v.beta <= 1.0 for v in e.spec.vehicles)


def test_about_half_get_5_to_20_addon_agents(full: list[InteractionEpisode]) -> None:
    for block in PAPER_COUNTS:
        episodes = [e for e in full if (e.setting, e.variant) == block]
        addons = [e for e in episodes if e.addon]
        assert len(addons) == math.ceil(len(episodes) / 2)
        for e in episodes:
            extra = len(e.spec.agents) - len(e.interacting)
            assert 5 <= extra <= 20 if e.addon else extra == 0
        # Add-ons are not tied to the sign of the perturbation.
        if block[1] == "basic":
            late = [e.addon for e in episodes if e.arrival_offsets[0] > 0]
            assert 0.3 < np.mean(late) < 0.7


def test_agent_ids_are_drawn(full: list[InteractionEpisode]) -> None:
    firsts = collections.Counter(e.interacting[0] for e in full if e.addon)
    assert len(firsts) > 10
    for e in full:
        ids = [a.agent_id for a in e.spec.agents]
        assert sorted(ids) == list(range(1, len(ids) + 1))


# ----------------------------------------------------------------------------- timing
def test_arrivals_coincide_by_rollout(full: list[InteractionEpisode], arrivals: np.ndarray) -> None:
    assert arrivals.shape == (len(full), 3)
    assert np.all(arrivals[:, 0] == ARRIVAL_STEPS)
    for e, arr in zip(full, arrivals, strict=True):
        delta_b = arr[1] - arr[0]
        assert e.arrival_offsets[0] == delta_b
        if e.variant == "essential":
            assert delta_b == 0
        else:
            assert 2 <= abs(delta_b) <= 4
        if e.setting == 1:
            assert arr[2] == -1
        elif e.setting == 3:
            delta_c = arr[2] - arr[0]
            assert e.arrival_offsets[1] == delta_c
            assert delta_c == 0 if e.variant == "essential" else 2 <= abs(delta_c) <= 4
        else:  # C is placed behind B, not timed: its offset is whatever that place gives.
            assert arr[2] >= 0 and e.arrival_offsets[1] == arr[2] - arr[0]
    basic = [e.arrival_offsets[0] for e in full if e.variant == "basic"]
    assert set(basic) == {-4, -3, -2, 2, 3, 4}
    assert sum(k < 0 for k in basic) == sum(k > 0 for k in basic)


def test_build_fails_when_the_rollout_disagrees(
    generator: InteractionEpisodes, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = generator.nominal_arrivals

    def late_agent(episodes: list[InteractionEpisode]) -> np.ndarray:
        arr = real(episodes)
        arr[:, 1] += 1
        return arr

    monkeypatch.setattr(generator, "nominal_arrivals", late_agent)
    with pytest.raises(RuntimeError, match="arrival steps"):
        generator.build(np.random.default_rng(0), {(1, "essential"): 2})


# ----------------------------------------------------------------------------- interactions
def outcomes(network: RoadNetwork, episodes: list[InteractionEpisode], oracle: bool) -> np.ndarray:
    world = World(network, SIM, num_worlds=len(episodes), parallel=False)
    world.reset([e.spec for e in episodes])
    go = np.ones(len(episodes), np.int64)
    for _ in range(SIM.max_steps):
        if np.all(world.done):
            break
        action = Oracle().act(world).astype(np.int64) if oracle else go
        world.step(action, observe=False)
    return world.state.outcome.copy()


def test_oracle_ego_negotiates_where_an_always_go_ego_collides(
    neighborhood: RoadNetwork, full: list[InteractionEpisode]
) -> None:
    plain = [e for e in full if (e.setting, e.variant, e.addon) == (1, "essential", False)]
    with_oracle = outcomes(neighborhood, plain, oracle=True)
    always_go = outcomes(neighborhood, plain, oracle=False)
    assert np.all(with_oracle == K.SUCCESS)
    assert np.count_nonzero(always_go == K.COLLISION) >= 5


def test_a_map_without_a_site_for_the_interactions_is_refused_by_name() -> None:
    """Issue 13: a valid map whose intersections are all corners (no T-intersection, no
    roundabout) gets a MapError naming the map, not a traceback from deep in the builder."""
    from midas.errors import MapError
    from midas.roads import builtin_map
    from midas.roads.mapfile import map_from_dict, map_to_dict
    from midas.scenarios.interaction import InteractionEpisodes

    doc = {k: v for k, v in map_to_dict(builtin_map()).items() if k != "content_hash"}
    for inter in doc["intersections"]:
        inter["kind"] = "corner"
    corners = map_from_dict(doc)
    sim = SimConfig()
    episodes = InteractionEpisodes(corners, sim, GenericEpisodes(corners, sim))
    with pytest.raises(MapError, match="no site for the interaction episodes"):
        episodes.build(np.random.default_rng(0))
