"""Varied traffic: the agents of an episode redrawn (``midas.scenarios.traffic``)."""

from __future__ import annotations

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.roads import builtin_map
from midas.scenarios.generic import GenericEpisodes
from midas.scenarios.traffic import TrafficVariety
from midas.sim import EpisodeSpec, SimConfig

NET = builtin_map()


def _spec(seed: int = 0) -> EpisodeSpec:
    spec = GenericEpisodes(NET).draw(np.random.default_rng(seed))
    assert len(spec.agents) >= 3
    return spec


def test_the_defaults_vary_nothing() -> None:
    variety = TrafficVariety()
    assert not variety.varies
    spec = _spec()
    redrawn = variety.apply(spec, np.random.default_rng(0))
    assert redrawn == spec


def test_each_agent_is_redrawn_from_three_uniform_draws_of_its_own() -> None:
    """Hand-computed: the draws of the generator, three per agent in order; a Car Follower where
    the first is below the probability, else an Oracle driver at low + (high − low)·second; the
    delay low + ⌊third·(high − low + 1)⌋ either way."""
    spec = _spec()
    variety = TrafficVariety(car_followers=0.3, ttc_scale=(0.5, 2.0), reaction_steps=(1, 4))
    redrawn = variety.apply(spec, np.random.default_rng(7))
    draws = np.random.default_rng(7).random((len(spec.agents), 3))
    for before, after, (u, v, w) in zip(spec.agents, redrawn.agents, draws, strict=True):
        assert after.reaction_steps == 1 + int(w * 4)
        assert (after.route, after.start_s, after.beta, after.agent_id) == (
            before.route,
            before.start_s,
            before.beta,
            before.agent_id,
        )
        if u < 0.3:
            assert (after.driver, after.ttc_scale) == ("car-follower", 1.0)
        else:
            assert after.driver == "oracle"
            assert after.ttc_scale == pytest.approx(0.5 + 1.5 * v)
    assert redrawn.ego == spec.ego and redrawn.seed == spec.seed
    assert redrawn.ego_priority == spec.ego_priority
    redrawn.validate(NET, SimConfig())


def test_an_agents_scale_does_not_depend_on_the_follower_probability() -> None:
    spec = _spec(1)
    plain = TrafficVariety(ttc_scale=(0.5, 2.0)).apply(spec, np.random.default_rng(3))
    mixed = TrafficVariety(0.5, (0.5, 2.0)).apply(spec, np.random.default_rng(3))
    kept = [(a, b) for a, b in zip(plain.agents, mixed.agents, strict=True) if b.driver == "oracle"]
    assert kept and all(a.ttc_scale == b.ttc_scale for a, b in kept)
    assert any(b.driver == "car-follower" for b in mixed.agents)
    every = TrafficVariety(1.0).apply(spec, np.random.default_rng(3))
    assert all(a.driver == "car-follower" for a in every.agents)
    assert all(a.reaction_steps == 0 for a in every.agents)
    slow = TrafficVariety(reaction_steps=(3, 3)).apply(spec, np.random.default_rng(3))
    assert all(a.reaction_steps == 3 and a.ttc_scale == 1.0 for a in slow.agents)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"car_followers": 1.5}, "car_followers must be a number in"),
        ({"ttc_scale": (2.0, 1.0)}, "ttc_scale must be a pair"),
        ({"ttc_scale": (-1.0, 1.0)}, "ttc_scale must be a pair"),
        ({"ttc_scale": (1.0,)}, "ttc_scale must be a pair"),
        ({"ttc_scale": [1.0, 2.0]}, "ttc_scale must be a pair"),
        ({"reaction_steps": (0, 11)}, "reaction_steps must be a pair"),
        ({"reaction_steps": (2, 1)}, "reaction_steps must be a pair"),
        ({"reaction_steps": (0.0, 1.0)}, "reaction_steps must be a pair"),
    ],
)
def test_bad_settings_are_refused(fields: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        TrafficVariety(**fields)  # type: ignore[arg-type]
