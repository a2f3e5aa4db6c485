"""The planners of the experiments and the commands by name: one dispatch, rule-based planners
without torch."""

from __future__ import annotations

import subprocess
import sys

import pytest

from midas.errors import ConfigError
from midas.reproduce.policies import named_planner
from midas.sim.config import SimConfig


def test_a_rule_based_planner_is_made_without_importing_torch() -> None:
    made = "named_planner('car-follower', SimConfig()).name"
    lines = [
        "import sys",
        "from midas.reproduce.policies import named_planner",
        "from midas.sim.config import SimConfig",
        f"print({made}, 'torch' in sys.modules)",
    ]
    done = subprocess.run(
        [sys.executable, "-c", "\n".join(lines)], capture_output=True, text=True, check=True
    )
    assert done.stdout.split() == ["car-follower", "False"]


def test_a_loaded_planner_and_an_unknown_name() -> None:
    assert named_planner("pretrained:mlp/1", SimConfig()).name == "pretrained:mlp/1"
    with pytest.raises(ConfigError, match="unknown planner"):
        named_planner("teleport", SimConfig())
