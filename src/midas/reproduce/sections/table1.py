"""Table 1 and experiment 2 (figs. 3 and 4): per planner, data set and action noise 0 and 0.1;
the learned rows again under the authors' evaluation protocol (ε = 0.01)."""

from __future__ import annotations

from typing import Any

from midas.reproduce.policies import Policy
from midas.reproduce.protocol import PAPER_EPSILON, TABLE_SETS, Planning, RunBlocks, RunJob
from midas.reproduce.rows import planner_row
from midas.reproduce.sections import Context

#: The noise levels of Table 1 (0) and experiment 2 (0.1).
NOISES: tuple[float, ...] = (0.0, 0.1)


def run_blocks(policy: Policy, planning: Planning) -> list[RunBlocks]:
    trials = planning.trials(policy)
    both = [planning.block(role, trials) for role in TABLE_SETS]
    out: list[RunBlocks] = [(RunJob(noise), both, {}) for noise in NOISES]
    if not policy.rule_based:
        out.append((RunJob(0.0, PAPER_EPSILON), both, {}))
    return out


def assemble(context: Context) -> dict[str, Any]:
    table: dict[str, Any] = {}
    for name, members in context.groups.items():
        for noise in NOISES:
            for role in TABLE_SETS:
                row = planner_row(members, context.results, RunJob(noise), role)
                if row is not None:
                    table.setdefault(name, {}).setdefault(f"noise={noise:g}", {})[role] = row
    explored: dict[str, Any] = {}
    for name, members in context.groups.items():
        if members[0].rule_based:
            continue
        for role in TABLE_SETS:
            row = planner_row(members, context.results, RunJob(0.0, PAPER_EPSILON), role)
            if row is not None:
                explored.setdefault(name, {})[role] = row
    return {"table1": table, "table1_epsilon": explored}
