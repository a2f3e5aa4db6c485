"""Robustness beyond the paper: the test set against the action noise on the other agents."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from midas.reproduce.figures import Figures, sweep_figures
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import NOISE_SWEEP, Planning, RunBlocks, RunJob
from midas.reproduce.sections import Context, sweep_rows
from midas.reproduce.table import Table, sweep_table


def run_blocks(policy: Policy, planning: Planning) -> list[RunBlocks]:
    test = [planning.block("test", planning.trials(policy))]
    return [(RunJob(noise), test, {}) for noise in NOISE_SWEEP]


def assemble(context: Context) -> dict[str, Any]:
    return {"noise_sweep": sweep_rows(context, NOISE_SWEEP, RunJob, lambda _: "test")}


#: The title of its table and the caption, x label and title of its figure.
TITLE = "Robustness beyond the paper: test set, action noise p on the other agents"
CAPTION = "Robustness: test set against the action noise of the other agents"
LABELS = ("action noise p", "Action-noise sweep (test)")


def tables(data: Mapping[str, Any]) -> list[Table]:
    return [sweep_table("noise-sweep", TITLE, "Noise", data["noise_sweep"])]


def figures(data: Mapping[str, Any]) -> Figures:
    return sweep_figures("noise-sweep", CAPTION, data["noise_sweep"], NOISE_SWEEP, LABELS)
