"""Collision episodes: generic episodes in which an ego that always goes collides.

An ego that never stops hits at least one agent of each of these episodes, so a policy must stop
at the right time to survive them. They are found by batched rollouts of generic episodes with a
fixed agent count: candidates are drawn in order from one generator stream, rolled out in batches,
and the colliding ones kept in candidate order until the requested count is reached.
"""

from __future__ import annotations

import numpy as np

from midas.errors import ConfigError
from midas.scenarios.generic import GenericEpisodes
from midas.sim import kernels as K
from midas.sim.spec import EpisodeSpec
from midas.sim.world import World


def always_go_outcomes(generic: GenericEpisodes, specs: list[EpisodeSpec]) -> np.ndarray:
    """(E,) outcome of each episode when the ego always goes (1 success, 2 collision, 3 timeout)."""
    world = World(generic.network, generic.sim, num_worlds=len(specs))
    world.reset(specs, validate=False)
    go = np.ones(len(specs), np.int64)
    while not world.done.all():
        world.step(go, observe=False)
    return world.state.outcome.copy()


def collision_episodes(
    generic: GenericEpisodes,
    rng: np.random.Generator,
    num_agents: int,
    count: int,
    batch: int = 256,
    max_candidates: int = 200_000,
) -> list[EpisodeSpec]:
    """``count`` generic episodes with ``num_agents`` agents where an always-go ego collides.

    Raises:
        ConfigError: for a bad count, or if ``max_candidates`` draws do not yield enough.
    """
    if count < 0 or batch < 1:
        raise ConfigError(f"count must be ≥ 0 and batch ≥ 1, got {count} and {batch}")
    found: list[EpisodeSpec] = []
    drawn = 0
    while len(found) < count:
        if drawn >= max_candidates:
            raise ConfigError(
                f"only {len(found)} of {count} collision episodes with {num_agents} agents in "
                f"{drawn} candidates"
            )
        candidates = [generic.draw(rng, num_agents) for _ in range(batch)]
        drawn += batch
        outcomes = always_go_outcomes(generic, candidates)
        found.extend(c for c, o in zip(candidates, outcomes, strict=True) if o == K.COLLISION)
    return found[:count]
