"""Robustness beyond the paper: the test set against the action noise on the other agents."""

from __future__ import annotations

from typing import Any

from midas.reproduce.policies import Policy
from midas.reproduce.protocol import NOISE_SWEEP, Planning, RunBlocks, RunJob
from midas.reproduce.rows import planner_row
from midas.reproduce.sections import Context


def run_blocks(policy: Policy, planning: Planning) -> list[RunBlocks]:
    test = [planning.block("test", planning.trials(policy))]
    return [(RunJob(noise), test, {}) for noise in NOISE_SWEEP]


def assemble(context: Context) -> dict[str, Any]:
    sweep: dict[str, Any] = {}
    for name, members in context.groups.items():
        for noise in NOISE_SWEEP:
            row = planner_row(members, context.results, RunJob(noise), "test")
            if row is not None:
                sweep.setdefault(name, {})[f"{noise:g}"] = row
    return {"noise_sweep": sweep}
