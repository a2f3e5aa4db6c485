"""The influence episodes of experiment 3: one lane pair per site, the agent's arrival shifted."""

from __future__ import annotations

import collections
import dataclasses

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.roads import RoadNetwork
from midas.scenarios.influence import (
    INFLUENCE_EGO_ARRIVAL,
    InfluenceEpisode,
    influence_arrivals,
    influence_episodes,
)
from midas.scenarios.interaction import InteractionEpisodes
from midas.sim import SimConfig

SHIFTS = (-30, -3, 0, 2, 30)


@pytest.fixture(scope="module")
def generator(neighborhood: RoadNetwork) -> InteractionEpisodes:
    return InteractionEpisodes(neighborhood)


@pytest.fixture(scope="module")
def episodes(generator: InteractionEpisodes) -> list[InfluenceEpisode]:
    return influence_episodes(generator, np.random.default_rng(3), SHIFTS)


def test_every_site_with_every_shift(
    generator: InteractionEpisodes, episodes: list[InfluenceEpisode]
) -> None:
    assert len(episodes) == len(generator.sites) * len(SHIFTS)
    by_site = collections.defaultdict(list)
    for ep in episodes:
        by_site[ep.site].append(ep)
    assert set(by_site) == {s.id for s in generator.sites}
    for site in generator.sites:
        group = by_site[site.id]
        assert [ep.shift for ep in group] == list(SHIFTS)
        assert {ep.intersection_kind for ep in group} == {site.intersection_kind}
        # The ego and B on two lanes of the site, the same for every shift.
        (lanes,) = {ep.lanes for ep in group}
        assert lanes[0] != lanes[1] and set(lanes) <= set(site.lanes)
        assert lanes[0] in group[0].spec.ego.route and lanes[1] in group[0].spec.agents[0].route
        # Shifts change B's start only: the ego, the ids, the rank and the seed stay.
        first = group[0].spec
        for ep in group[1:]:
            assert ep.spec.ego == first.ego and ep.spec.seed == first.seed
            assert ep.spec.ego_priority == first.ego_priority
            assert dataclasses.replace(ep.spec.agents[0], start_s=0.0) == dataclasses.replace(
                first.agents[0], start_s=0.0
            )


def test_arrivals_measured_alone_are_the_designed_ones(
    generator: InteractionEpisodes, episodes: list[InfluenceEpisode]
) -> None:
    """Driving alone and always going, the ego reaches the site at step 40 and B at 40 + shift,
    at the nominal speed of β = 0 (8.3 m/s)."""
    arrivals = influence_arrivals(generator, episodes)
    assert np.all(arrivals[:, 0] == INFLUENCE_EGO_ARRIVAL)
    np.testing.assert_array_equal(arrivals[:, 1] - arrivals[:, 0], [ep.shift for ep in episodes])
    speed = SimConfig().speed(0.0)
    assert {ep.spec.ego.beta for ep in episodes} == {0.0} and speed == pytest.approx(8.3)
    for ep in episodes:
        ep.spec.validate(generator.network, generator.sim)
        assert len(ep.spec.agents) == 1


def test_same_seed_same_episodes(generator: InteractionEpisodes) -> None:
    a = influence_episodes(generator, np.random.default_rng(5), (0, 4))
    b = influence_episodes(generator, np.random.default_rng(5), (0, 4))
    assert [e.spec for e in a] == [e.spec for e in b]


def test_bad_shifts_are_refused(generator: InteractionEpisodes) -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ConfigError, match="shifts"):
        influence_episodes(generator, rng, (-INFLUENCE_EGO_ARRIVAL,))  # B would start at the site
    with pytest.raises(ConfigError, match="shifts"):
        influence_episodes(generator, rng, ())
    with pytest.raises(ConfigError, match="shifts"):
        influence_episodes(generator, rng, (0.5,))  # type: ignore[arg-type]
