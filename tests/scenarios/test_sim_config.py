"""SimConfig and RewardConfig (midas.sim.config): validation naming the field, and from_dict."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import pytest

from midas.errors import ConfigError
from midas.sim import FEATURE_GROUPS, RewardConfig, SimConfig


def test_defaults_and_derived_values() -> None:
    cfg = SimConfig()
    assert cfg.footprint_radius == pytest.approx(math.sqrt(2))
    assert cfg.collision_distance == pytest.approx(2 * math.sqrt(2) + 1)
    assert cfg.max_speed == pytest.approx(11.0)
    assert cfg.speed(-1.0) == pytest.approx(5.6) and cfg.speed(1.0) == pytest.approx(11.0)
    assert cfg.features == FEATURE_GROUPS
    assert cfg.feature_widths() == {
        "position": 2,
        "velocity": 2,
        "heading": 2,
        "waypoints": 20,
        "ttc": 4,
        "gap": 1,
    }
    assert cfg.num_features == 31
    assert SimConfig(features=("gap", "position")).feature_widths() == {"position": 2, "gap": 1}
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.dt = 0.2  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.1}, "dt"),
        ({"dt": math.nan}, "dt"),
        ({"dt": math.inf}, "dt"),
        ({"vehicle_length": 0.0}, "vehicle_length"),
        ({"observation_range": -1.0}, "observation_range"),
        ({"action_noise": 1.5}, "action_noise"),
        ({"action_noise": -0.1}, "action_noise"),
        ({"action_noise": math.nan}, "action_noise"),
        ({"features": ("position", "colour")}, "features"),
        ({"features": ("position", "position")}, "features"),
        ({"features": ()}, "features"),
        ({"features": ("waypoints",), "num_waypoints": 0}, "num_waypoints"),
        ({"collision_shape": "hexagon"}, "collision_shape"),
        ({"speed_offset": 2.7}, "speed_offset"),  # v(−1) = 0
        ({"speed_offset": 1.0}, "speed_offset"),
        ({"speed_slope": -9.0}, "speed_slope"),
        ({"speed_slope": math.nan}, "speed_slope"),
        ({"max_agents": 1}, "max_agents"),
        ({"max_agents": 65}, "max_agents"),
        ({"max_agents": 26.0}, "max_agents"),
        ({"max_route_lanes": 1}, "max_route_lanes"),
        ({"max_steps": 0}, "max_steps"),
        ({"max_steps": True}, "max_steps"),
        ({"horizon_steps": 2.5}, "horizon_steps"),
        ({"num_waypoints": -1}, "num_waypoints"),
        ({"stalemate_steps": 0}, "stalemate_steps"),
        ({"collision_margin": -1.0}, "collision_margin"),
        ({"goal_tolerance": -0.5}, "goal_tolerance"),
        ({"reward": {"time": (0, 0)}}, "reward"),
    ],
)
def test_bad_values_name_the_field(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        SimConfig(**kwargs)


def test_edge_values_are_accepted() -> None:
    SimConfig(action_noise=0.0)
    SimConfig(action_noise=1.0)
    SimConfig(collision_margin=0.0, goal_tolerance=0.0, num_waypoints=0, features=("position",))
    SimConfig(max_agents=2, max_route_lanes=2)
    SimConfig(max_agents=64)
    SimConfig(speed_offset=2.71)
    SimConfig(collision_shape="rectangle")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"time": (1.0,)}, "reward.time"),
        ({"speed": [0.5, 1.5]}, "reward.speed"),
        ({"timeout": ("a", 1.0)}, "reward.timeout"),
        ({"collision": (math.inf, 0.0)}, "reward.collision"),
        ({"stalemate": (0.0, math.nan)}, "reward.stalemate"),
        ({"follow_weight": -1.0}, "reward.follow_weight"),
        ({"follow_weight": math.nan}, "reward.follow_weight"),
    ],
)
def test_bad_reward_values(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        RewardConfig(**kwargs)


@pytest.mark.parametrize(
    "data",
    [
        {"action_noise": "0.1"},
        {"collision_margin": "1"},
        {"goal_tolerance": "0"},
        {"speed_slope": "2.7"},
        {"speed_offset": "8"},
        {"reward": {"follow_weight": "1"}},
    ],
)
def test_string_values_from_a_config_file(data: dict[str, Any]) -> None:
    with pytest.raises(ConfigError):
        SimConfig.from_dict(data)


# ----------------------------------------------------------------------------- from_dict
def test_from_dict_rejects_unknown_keys() -> None:
    with pytest.raises(
        ConfigError, match=r"unknown simulator setting\(s\) dtt, speed; known: .*dt"
    ):
        SimConfig.from_dict({"dtt": 0.1, "speed": 3})
    with pytest.raises(ConfigError, match=r"unknown reward term\(s\) bonus"):
        SimConfig.from_dict({"reward": {"bonus": [1, 2]}})


def test_from_dict_accepts_nested_reward_lists_and_feature_lists() -> None:
    cfg = SimConfig.from_dict(
        {
            "dt": 0.05,
            "features": ["position", "ttc"],
            "reward": {"time": [-0.1, -0.2], "collision": [-1, -2], "follow_weight": 0.5},
        }
    )
    assert cfg.dt == 0.05
    assert cfg.features == ("position", "ttc")
    assert cfg.reward == RewardConfig(time=(-0.1, -0.2), collision=(-1, -2), follow_weight=0.5)
    assert cfg.reward.speed == RewardConfig().speed  # untouched terms keep their defaults
    assert SimConfig.from_dict({}) == SimConfig()


def test_from_dict_validates_values() -> None:
    with pytest.raises(ConfigError, match="dt"):
        SimConfig.from_dict({"dt": 0})
    with pytest.raises(ConfigError, match=r"reward\.time"):
        SimConfig.from_dict({"reward": {"time": [1, 2, 3]}})


def test_from_dict_round_trips_a_config() -> None:
    cfg = SimConfig(dt=0.2, features=("position", "gap"), reward=RewardConfig(time=(0.0, -1.0)))
    data = dataclasses.asdict(cfg)
    data["features"] = list(data["features"])
    data["reward"] = {k: list(v) if isinstance(v, tuple) else v for k, v in data["reward"].items()}
    assert SimConfig.from_dict(data) == cfg
