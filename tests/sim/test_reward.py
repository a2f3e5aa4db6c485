"""Reward terms against hand-computed values."""

from __future__ import annotations

import math

import pytest

from midas.sim import REWARD_TERMS, RewardConfig, SimConfig
from tests.sim.scenes import EAST_STRAIGHT, go, make_spec, stop, world_with

T = {name: k for k, name in enumerate(REWARD_TERMS)}
BETA = 0.4


def test_time_and_speed_terms_while_driving_alone() -> None:
    world = world_with(make_spec((EAST_STRAIGHT, 0.0, BETA)))
    for _ in range(5):
        world.step(go(world))
        terms = world.reward_terms[0]
        assert terms[T["time"]] == pytest.approx(-0.05 * BETA - 0.15)
        assert terms[T["speed"]] == pytest.approx(0.5 * BETA + 1.5)
        for name in ("timeout", "stalemate", "collision", "follow"):
            assert terms[T[name]] == 0.0
        assert world.reward[0] == pytest.approx(terms.sum())


def test_stalemate_after_standing_still_and_timeout_at_the_limit() -> None:
    cfg = SimConfig(max_steps=8, stalemate_steps=4)
    world = world_with(make_spec((EAST_STRAIGHT, 0.0, BETA)), cfg)
    for step in range(1, 9):
        world.step(stop(world))
        terms = world.reward_terms[0]
        assert terms[T["speed"]] == 0.0
        expected_stalemate = -0.5 * BETA - 1.5 if step >= 4 else 0.0
        assert terms[T["stalemate"]] == pytest.approx(expected_stalemate)
        expected_timeout = -5 * BETA - 20 if step == 8 else 0.0
        assert terms[T["timeout"]] == pytest.approx(expected_timeout)


def test_no_stalemate_while_a_neighbour_moves() -> None:
    # An agent passes on the opposite lane, 4 m to the side, while the ego waits.
    passing = (("F7", "F4", "I1"), 16.0 + 6.0, 0.0)
    world = world_with(make_spec((EAST_STRAIGHT, 25.0, BETA), [passing]))
    for _ in range(8):
        world.step(stop(world))
        assert world.action_taken[0, 1]
        assert world.mask[0, 1]  # in the ego's observation range
        assert world.reward_terms[0, T["stalemate"]] == 0.0


def test_collision_and_follow_terms() -> None:
    beta = 1.0
    world = world_with(make_spec((EAST_STRAIGHT, 0.0, beta), [(EAST_STRAIGHT, 14.0, -1.0)]))
    radius = SimConfig().footprint_radius
    while not world.done[0]:
        world.step(go(world))
        poses = world.poses()[0]
        gap = math.hypot(*(poses[1, :2] - poses[0, :2])) - 2 * radius
        follow = world.reward_terms[0, T["follow"]]
        if gap <= 10.0:
            assert follow == pytest.approx(math.tanh(max(gap, 0.0) / 2) - 1)
        else:
            assert follow == 0.0
        if world.done[0]:
            assert world.reward_terms[0, T["collision"]] == pytest.approx(-5 * beta - 45)
        else:
            assert world.reward_terms[0, T["collision"]] == 0.0


def test_custom_coefficients_are_used() -> None:
    cfg = SimConfig(reward=RewardConfig(time=(1.0, 2.0), speed=(0.0, 0.0)))
    world = world_with(make_spec((EAST_STRAIGHT, 0.0, BETA)), cfg)
    world.step(go(world))
    assert world.reward_terms[0, T["time"]] == pytest.approx(BETA + 2.0)
    assert world.reward_terms[0, T["speed"]] == 0.0
    assert world.reward[0] == pytest.approx(world.reward_terms[0].sum())
