"""Experiment 5: the test set with the ego's driver type β fixed (once each)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from midas.reproduce.figures import Figures, sweep_figures
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import BETA_SWEEP, Planning, RunBlocks, RunJob
from midas.reproduce.sections import Context, sweep_rows
from midas.reproduce.table import Table, sweep_table


def beta_block(beta: float) -> str:
    """The name of the block of driver type ``beta``."""
    return f"beta={beta:g}"


def run_blocks(policy: Policy, planning: Planning) -> list[RunBlocks]:
    blocks = [
        {**planning.block("test", 1, ego_beta=beta), "name": beta_block(beta)}
        for beta in BETA_SWEEP
    ]
    return [(RunJob(0.0), blocks, {})]


def assemble(context: Context) -> dict[str, Any]:
    return {"driver_type": sweep_rows(context, BETA_SWEEP, lambda _: RunJob(0.0), beta_block)}


#: The title of its table and the caption, x label and title of its figure.
TITLE = "Experiment 5: test set with the ego's driver type β fixed"
CAPTION = "Fig. 8 / appendix D.3: test set against the ego's driver type β"
LABELS = ("ego driver type β", "Driver-type sweep (test)")


def tables(data: Mapping[str, Any]) -> list[Table]:
    return [sweep_table("driver-type", TITLE, "β", data["driver_type"])]


def figures(data: Mapping[str, Any]) -> Figures:
    return sweep_figures("fig8-driver-type", CAPTION, data["driver_type"], BETA_SWEEP, LABELS)
