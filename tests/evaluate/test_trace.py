"""Step traces: the same episodes as a rollout, shadows that never act, the TTCs faced."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.evaluate import rollout
from midas.evaluate.trace import trace
from midas.planners import CarFollower, Oracle
from midas.roads import builtin_map
from midas.scenarios.generic import GenericEpisodes
from midas.sim import AgentSpec, EpisodeSpec, SimConfig
from midas.sim import kernels as K

NET = builtin_map()
SIM = dataclasses.replace(SimConfig(), action_noise=0.1)


@pytest.fixture(scope="module")
def specs() -> list[EpisodeSpec]:
    gen = GenericEpisodes(NET)
    rng = np.random.default_rng(4)
    return [gen.draw(rng, num_agents=10) for _ in range(20)]


def test_a_trace_is_the_rollout_step_by_step(specs: list[EpisodeSpec]) -> None:
    """Outcomes, lengths and every ego action equal the rollout's, in fewer worlds than
    episodes (worlds take the next episode when one ends)."""
    ref = rollout(NET, SIM, CarFollower(), specs, num_worlds=7)
    tr = trace(NET, SIM, CarFollower(), specs, shadows=[Oracle()], num_worlds=7)
    np.testing.assert_array_equal(tr.outcome, ref.outcome)
    lengths = np.bincount(tr.episode, minlength=len(specs))
    np.testing.assert_array_equal(lengths, ref.steps)
    for e in range(len(specs)):
        rows = tr.episode == e
        np.testing.assert_array_equal(tr.t[rows], np.arange(ref.steps[e]))
        np.testing.assert_array_equal(tr.action[rows], ref.ego_actions[e, : ref.steps[e]])
    assert tr.shadow_actions.shape == (1, len(tr.t))
    # The Oracle's shadow decides otherwise than the Car Follower somewhere, but never acts.
    assert np.any(tr.shadow_actions[0] != tr.action)
    # TTCs only where an agent is in range; a collision ends within the horizon.
    assert np.all(np.isinf(tr.tau10[tr.in_range == 0]))
    assert np.all(np.isinf(tr.tau11[tr.in_range == 0]))
    assert np.any(np.isfinite(tr.tau11)) and np.all(tr.tau11 >= 0)
    np.testing.assert_array_equal(
        np.bincount(tr.episode, weights=tr.in_range, minlength=len(specs)) / ref.steps,
        ref.agents_in_range_mean,
    )


def test_a_shadow_of_the_driver_agrees_everywhere(specs: list[EpisodeSpec]) -> None:
    tr = trace(NET, SIM, Oracle(), specs[:6], shadows=[Oracle(), CarFollower()], num_worlds=3)
    np.testing.assert_array_equal(tr.shadow_actions[0], tr.action)


def test_the_ego_alone_faces_no_ttc_and_collects_its_rewards() -> None:
    spec = EpisodeSpec(AgentSpec(("I0", "F5", "F6", "F0"), 30.0, 0.0, 0), (), 0.5, 1)
    tr = trace(NET, SimConfig(), Oracle(), [spec])
    assert tr.outcome.tolist() == [K.SUCCESS]
    assert np.all(np.isinf(tr.tau10)) and np.all(tr.in_range == 0)
    assert np.all(tr.action == 1)
    assert np.all(np.isfinite(tr.reward))
    with pytest.raises(ConfigError, match="no episodes"):
        trace(NET, SimConfig(), Oracle(), [])
