"""Strict checks of user values: a bool is not a number, a float is not an integer, a number is
finite, nothing is converted (issue 13's "lax" inputs)."""

from __future__ import annotations

import math

import pytest

from midas.errors import ConfigError
from midas.evaluate.evaluation import EvalOptions
from midas.scenarios.generic import GenericConfig
from midas.sim.config import SimConfig
from midas.validate import require_bool, require_int, require_number, require_positive


def test_the_validators_refuse_what_is_not_exactly_asked_for() -> None:
    assert require_int("n", 3, 1, 5) == 3
    assert require_number("x", 2, 0.0, 3.0) == 2.0 and isinstance(require_number("x", 2), float)
    assert require_positive("x", 0.5) == 0.5
    assert require_bool("b", False) is False
    for check, value, message in (
        (lambda v: require_int("n", v), True, "n must be an integer, got True"),
        (lambda v: require_int("n", v), 1.0, "n must be an integer, got 1.0"),
        (lambda v: require_int("n", v), "1", "n must be an integer, got '1'"),
        (lambda v: require_int("n", v, 1, 5), 6, r"n must be an integer in \[1, 5\], got 6"),
        (lambda v: require_number("x", v), True, "finite number, got True"),
        (lambda v: require_number("x", v), "0.5", "finite number, got '0.5'"),
        (lambda v: require_number("x", v), math.nan, "finite number, got nan"),
        (lambda v: require_number("x", v), math.inf, "finite number, got inf"),
        (lambda v: require_number("x", v, high=1.0), 1.5, r"in \[−∞, 1.0\]"),
        (lambda v: require_positive("x", v), 0, "positive number, got 0"),
        (lambda v: require_bool("b", v), 1, "true or false, got 1"),
    ):
        with pytest.raises(ConfigError, match=message):
            check(value)


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: SimConfig(dt=True), "dt"),
        (lambda: SimConfig(max_steps=200.0), "max_steps"),
        (lambda: SimConfig(num_waypoints=True), "num_waypoints"),
        (lambda: SimConfig(observation_range=math.inf), "observation_range"),
        (lambda: EvalOptions(trials=True), "trials"),
        (lambda: EvalOptions(trials=2.0), "trials"),
        (lambda: EvalOptions(action_noise=math.nan), "action_noise"),
        (lambda: EvalOptions(ego_beta="0.5"), "ego_beta"),
        (lambda: EvalOptions(num_worlds=False), "num_worlds"),
        # Counts too large for the arrays they size (or for the kernels' float copies).
        (lambda: SimConfig(max_steps=10**400), "max_steps"),
        (lambda: SimConfig(horizon_steps=10**6), "horizon_steps"),
        (lambda: EvalOptions(num_worlds=10**400), "num_worlds"),
        (lambda: GenericConfig(max_agents=10**400), "max_agents"),
        (lambda: GenericConfig(max_agents=64), "max_agents"),
        # Issue 33, class 5: extremes that made the geometry meaningless (a step of 1e308 s:
        # success at step 1; a vehicle of 1e308 m: no collision ever).
        (lambda: SimConfig(dt=1e308), "dt must be at most 1"),
        (lambda: SimConfig(goal_tolerance=1e308), "goal_tolerance must be at most 50"),
        (lambda: SimConfig(vehicle_length=1e308), "vehicle_length must be at most 50"),
        (lambda: SimConfig(observation_range=1e9), "observation_range must be at most"),
        (lambda: SimConfig(speed_offset=1e6), "every speed at most 100 m/s"),
    ],
)
def test_configs_refuse_lax_values(make: object, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        make()  # type: ignore[operator]


def test_what_a_machine_cannot_hold_is_refused_before_allocating() -> None:
    """Issue 33, class 1: sizes that would need more memory than the machine has are refused
    with the memory they need (before: numpy's _ArrayMemoryError traceback, or a crash)."""
    from midas.learn.nstep import NStepWindows
    from midas.learn.replay import ReplayBuffer
    from midas.roads import builtin_map
    from midas.sim import World
    from midas.validate import memory_bytes, require_memory

    if memory_bytes() is None:
        pytest.skip("no /proc/meminfo here")
    with pytest.raises(ConfigError, match=r"100,000,000 worlds needs [\d,.]+ GiB, more than"):
        World(builtin_map(), SimConfig(), num_worlds=100_000_000)
    with pytest.raises(ConfigError, match="replay buffer of 1,000,000,000,000 transitions needs"):
        ReplayBuffer(10**12, 26, 31)
    with pytest.raises(ConfigError, match="n-step windows of 100,000,000 worlds needs"):
        NStepWindows(3, 0.99, 100_000_000, 26, 31)
    require_memory("a small thing", 1 << 20)  # fits
    total, available = memory_bytes() or (0, 0)
    assert 0 < available <= total
