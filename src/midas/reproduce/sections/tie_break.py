"""The rule-based planners under both tie-break rules between the ego and an agent."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from midas.names import TIE_BREAKS, display_name
from midas.reproduce import paper
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import TABLE_SETS, Planning, RunBlocks, RunJob
from midas.reproduce.rows import planner_row
from midas.reproduce.sections import Context
from midas.reproduce.sections.table1 import NOISES
from midas.reproduce.table import Table, set_metric_cells, set_metric_header, with_paper


def run_blocks(policy: Policy, planning: Planning) -> list[RunBlocks]:
    if not policy.rule_based:
        return []
    both = [planning.block(role, planning.trials(policy)) for role in TABLE_SETS]
    return [(RunJob(noise, tie_break="original"), both, {}) for noise in NOISES]


def assemble(context: Context) -> dict[str, Any]:
    ties: dict[str, Any] = {}
    for name, members in context.groups.items():
        if not members[0].rule_based:
            continue
        for mode in TIE_BREAKS:
            for noise in NOISES:
                for role in TABLE_SETS:
                    job = RunJob(noise, tie_break=mode)
                    row = planner_row(members, context.results, job, role)
                    if row is not None:
                        ties.setdefault(name, {}).setdefault(mode, {}).setdefault(
                            f"noise={noise:g}", {}
                        )[role] = row
    return {"tie_break": ties}


def tables(data: Mapping[str, Any]) -> list[Table]:
    t = Table(
        "tie-break",
        "Rule-based planners under both tie-breaks between the ego and an agent (4 trials)",
        ["Planner", "Tie-break", "Noise", *set_metric_header()],
    )
    for name, modes in data["tie_break"].items():
        for mode in TIE_BREAKS:
            for noise, row in modes.get(mode, {}).items():
                t.add([display_name(name), mode, noise.split("=")[1], *set_metric_cells(row)])
        if with_paper(data) and name in paper.TABLE1:
            t.add([display_name(name), "paper", "?", *set_metric_cells(paper.TABLE1[name])])
    return [t]
