"""The multi-agent env's throughput measurement and ``midas bench sim --multi-agent``."""

from __future__ import annotations

import json

import pytest

from midas.bench.sim import _episode_pool, measure_multi_agent_env
from midas.cli import main


def test_measure_multi_agent_env_counts_the_agents_that_act() -> None:
    result = measure_multi_agent_env(_episode_pool(2, seed=0), seconds=0.05)
    assert result["steps"] >= 10 and result["wall_s"] >= 0.05
    # Every vehicle of the pool's 26-vehicle episodes acts until it leaves.
    assert 1.0 < result["agents_per_step"] <= 26.0
    assert result["agent_steps_per_s"] == pytest.approx(
        result["agents_per_step"] * result["steps"] / result["wall_s"]
    )


def test_bench_sim_multi_agent_flag(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "sim", "--worlds", "1", "--seconds", "0.05", "--peer-seconds", "0.1"]
    assert main([*argv, "--json", "--multi-agent"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["multi_agent_env"]["agent_steps_per_s"] > 0
    assert main([*argv, "--json"]) == 0
    assert "multi_agent_env" not in json.loads(capsys.readouterr().out)
    assert main([*argv, "--multi-agent"]) == 0
    assert "PettingZoo env (every vehicle external)" in capsys.readouterr().out
