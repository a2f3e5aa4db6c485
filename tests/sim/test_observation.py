"""The ego's observation: rows, mask, frame, feature groups."""

from __future__ import annotations

import math

import numpy as np
import pytest

from midas.scenarios import GenericEpisodes
from midas.sim import FEATURE_GROUPS, SimConfig, World
from tests.sim.scenes import (
    EAST_STRAIGHT,
    NET,
    NORTH_STRAIGHT,
    go,
    make_spec,
    world_with,
)


def _fields(world: World, row: int) -> dict[str, np.ndarray]:
    return {name: world.obs[0, row, sl] for name, sl in world.feature_slices.items()}


def test_ego_row_and_mask() -> None:
    spec = make_spec(
        (EAST_STRAIGHT, 5.0, 0.2), [(EAST_STRAIGHT, 14.0, 0.0), (EAST_STRAIGHT, 45.0, 0.0)]
    )
    world = world_with(spec)
    assert world.mask[0].tolist() == [True, True] + [False] * 24
    assert not world.obs[0, 2:].any()  # padded rows are zero
    ego = _fields(world, 0)
    np.testing.assert_allclose(ego["position"], [0.0, 0.0])
    np.testing.assert_allclose(ego["heading"], [1.0, 0.0])
    v = SimConfig().speed(0.2)
    np.testing.assert_allclose(ego["velocity"], [v / 22.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(ego["ttc"], [1.0, 1.0, 1.0, 1.0])
    # The ego's waypoints lie straight ahead, 1 m apart.
    wp = ego["waypoints"].reshape(-1, 2)
    np.testing.assert_allclose(wp[:, 0] * 25.0, np.arange(1, 11), atol=1e-5)
    np.testing.assert_allclose(wp[:, 1], 0.0, atol=1e-6)
    assert world.ego_beta[0] == pytest.approx(0.2)


def test_agent_ahead_is_straight_ahead_in_the_ego_frame_on_any_road() -> None:
    rows = []
    for route in (EAST_STRAIGHT, NORTH_STRAIGHT):
        world = world_with(make_spec((route, 5.0, 0.0), [(route, 14.0, -0.5)]))
        agent = _fields(world, 1)
        np.testing.assert_allclose(agent["position"], [9.0 / 25.0, 0.0], atol=1e-6)
        np.testing.assert_allclose(agent["heading"], [1.0, 0.0], atol=1e-6)
        dv = SimConfig().speed(-0.5) - SimConfig().speed(0.0)
        np.testing.assert_allclose(agent["velocity"], [dv / 22.0, 0.0], atol=1e-6)
        gap = 9.0 - 2 * SimConfig().footprint_radius
        assert agent["gap"][0] == pytest.approx(math.tanh(gap / 2), abs=1e-6)
        rows.append(world.obs[0, :2].copy())
    # The same scene rotated by 90° about the map centre gives the same observation.
    np.testing.assert_allclose(rows[0], rows[1], atol=1e-5)


def test_rows_are_sorted_nearest_first_and_bounded() -> None:
    gen = GenericEpisodes(NET)
    world = World(NET, num_worlds=16)
    world.reset([gen.draw(np.random.default_rng(s), num_agents=25) for s in range(16)])
    for _ in range(30):
        world.step(go(world))
        assert np.all(np.abs(world.obs) <= 1.0)
        assert world.mask[~world.done, 0].all()  # the ego's row, in every world still running
        for b in range(16):
            n = int(world.mask[b].sum())
            assert world.mask[b, :n].all() and not world.mask[b, n:].any()
            assert not world.obs[b, n:].any()
            pos = world.obs[b, 1:n, world.feature_slices["position"]] * 25.0
            dist = np.hypot(pos[:, 0], pos[:, 1])
            assert np.all(np.diff(dist) >= -1e-4)


def test_agents_beyond_the_range_are_not_observed() -> None:
    radius = SimConfig().footprint_radius
    inside = 5.0 + 10.0 + 2 * radius - 0.01
    outside = 5.0 + 10.0 + 2 * radius + 0.01
    for start, seen in ((inside, True), (outside, False)):
        world = world_with(make_spec((EAST_STRAIGHT, 5.0, 0.0), [(EAST_STRAIGHT, start, 0.0)]))
        assert bool(world.mask[0, 1]) is seen


def test_feature_groups_can_be_switched_off() -> None:
    cfg = SimConfig(features=("position", "ttc"), num_waypoints=3)
    world = world_with(make_spec((EAST_STRAIGHT, 5.0, 0.0), [(EAST_STRAIGHT, 14.0, 0.0)]), cfg)
    assert world.obs.shape[-1] == 6
    assert list(world.feature_slices) == ["position", "ttc"]
    np.testing.assert_allclose(world.obs[0, 1, 0:2], [9.0 / 25.0, 0.0], atol=1e-6)
    full = world_with(make_spec((EAST_STRAIGHT, 5.0, 0.0), [(EAST_STRAIGHT, 14.0, 0.0)]))
    assert full.obs.shape[-1] == SimConfig().num_features == 31
    np.testing.assert_array_equal(full.obs[0, 1, full.feature_slices["ttc"]], world.obs[0, 1, 2:6])
    assert FEATURE_GROUPS[0] == "position"


def test_ttc_features_squash_the_ego_row_of_the_tables() -> None:
    world = world_with(make_spec((EAST_STRAIGHT, 2.0, 0.0), [(EAST_STRAIGHT, 12.0, 0.0)]))
    world.step(go(world))
    ttc = world.state.ttc[0, :, 0, 1]
    expected = np.where(np.isinf(ttc), 1.0, np.tanh(ttc / 2.0))
    np.testing.assert_allclose(world.obs[0, 1, world.feature_slices["ttc"]], expected, rtol=1e-6)
    assert np.isfinite(ttc).any()
