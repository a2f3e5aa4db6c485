"""Tests of the highway-env throughput measurement."""

import math
import sys

import pytest

from midas.bench.highway import highway_env_available, measure_highway_intersection
from midas.errors import ConfigError


def test_measure_highway_intersection_returns_sane_positive_numbers() -> None:
    pytest.importorskip("highway_env")
    result = measure_highway_intersection(seconds=0.5)

    assert result is not None
    assert set(result) == {
        "env_steps_per_s",
        "mean_vehicles",
        "sim_seconds_per_step",
        "vehicle_seconds_per_s",
        "steps",
        "wall_s",
        "highway_env_version",
    }
    numbers = [v for k, v in result.items() if k != "highway_env_version"]
    assert all(math.isfinite(value) and value > 0 for value in numbers)
    assert result["steps"] >= 20
    assert result["wall_s"] >= 0.5
    assert result["env_steps_per_s"] == pytest.approx(result["steps"] / result["wall_s"])
    # intersection-v0 defaults: 15 Hz physics, 1 Hz decisions, so one env step is 1 s.
    assert result["sim_seconds_per_step"] == pytest.approx(1.0)
    assert result["mean_vehicles"] >= 1  # the ego is always on the road
    assert result["vehicle_seconds_per_s"] == pytest.approx(
        result["env_steps_per_s"] * result["mean_vehicles"] * result["sim_seconds_per_step"]
    )
    major, minor = (int(p) for p in result["highway_env_version"].split(".")[:2])
    assert (major, minor) >= (1, 10)


def test_measure_highway_intersection_returns_none_without_highway_env(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "highway_env", None)

    assert not highway_env_available()
    assert measure_highway_intersection(seconds=0.5) is None


@pytest.mark.parametrize("seconds", [0.0, -1.0, math.nan])
def test_measure_highway_intersection_rejects_non_positive_seconds(seconds: float) -> None:
    with pytest.raises(ConfigError, match="seconds must be positive"):
        measure_highway_intersection(seconds=seconds)
