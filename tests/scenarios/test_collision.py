"""Collision episodes really collide when the ego always goes; the Oracle avoids most."""

from __future__ import annotations

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.evaluate import rollout
from midas.planners import Oracle
from midas.roads import builtin_map
from midas.scenarios.collision import always_go_outcomes, collision_episodes
from midas.scenarios.generic import GenericEpisodes
from midas.sim import SimConfig
from midas.sim import kernels as K

NET = builtin_map()


def test_collision_episodes_collide_and_the_oracle_avoids_them() -> None:
    gen = GenericEpisodes(NET)
    specs = collision_episodes(gen, np.random.default_rng(0), num_agents=10, count=24, batch=64)
    assert len(specs) == 24
    assert all(len(s.agents) == 10 for s in specs)
    assert np.all(always_go_outcomes(gen, specs) == K.COLLISION)
    oracle = rollout(NET, SimConfig(), Oracle(), specs)
    assert np.mean(oracle.outcome == K.COLLISION) <= 0.1


def test_collision_episodes_are_deterministic() -> None:
    gen = GenericEpisodes(NET)
    a = collision_episodes(gen, np.random.default_rng(5), 5, 6, batch=32)
    b = collision_episodes(gen, np.random.default_rng(5), 5, 6, batch=32)
    assert a == b


def test_bad_counts() -> None:
    gen = GenericEpisodes(NET)
    with pytest.raises(ConfigError):
        collision_episodes(gen, np.random.default_rng(0), 5, -1)
    with pytest.raises(ConfigError, match="only 0 of 5"):
        collision_episodes(gen, np.random.default_rng(0), 0, 5, batch=8, max_candidates=8)
