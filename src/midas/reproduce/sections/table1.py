"""Table 1 and experiment 2 (figs. 3 and 4): per planner, data set and action noise 0 and 0.1;
the learned rows again under the authors' evaluation protocol (ε = 0.01)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from midas.names import MODELS, display_name
from midas.reproduce import paper
from midas.reproduce.figures import Figures, style
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import PAPER_EPSILON, TABLE_SETS, Planning, RunBlocks, RunJob
from midas.reproduce.rows import planner_row
from midas.reproduce.sections import Context
from midas.reproduce.table import (
    METRIC_TITLES,
    Table,
    set_metric_cells,
    set_metric_header,
    with_paper,
)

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


def tables(data: Mapping[str, Any]) -> list[Table]:
    out = []
    for noise in ("0", "0.1"):
        t = Table(
            f"table1-noise-{noise}",
            f"Table 1{'' if noise == '0' else ', experiment 2'}: test and test-interaction, "
            f"action noise {noise} on the other agents (rule-based: mean ± std over 4 trials; "
            "learned: over seeds, greedy"
            + (
                f"; rows ε = {PAPER_EPSILON:g}: a random action at 1 % of the steps, as the "
                "authors evaluated)"
                if noise == "0"
                else ")"
            ),
            ["Planner", "Source", *set_metric_header()],
        )
        for name, rows in data["table1"].items():
            row = rows.get(f"noise={noise}")
            if row is None:
                continue
            runs = max(row[s]["runs"] for s in TABLE_SETS if s in row)
            t.add(
                [
                    display_name(name),
                    f"ours ({runs} seeds)"
                    if name in MODELS
                    else f"ours ({runs} trial{'' if runs == 1 else 's'})",
                    *set_metric_cells(row),
                ]
            )
            explored = data.get("table1_epsilon", {}).get(name)
            if noise == "0" and explored:
                t.add(
                    [
                        display_name(name),
                        f"ours, ε = {PAPER_EPSILON:g}",
                        *set_metric_cells(explored),
                    ]
                )
            if noise == "0" and with_paper(data) and name in paper.TABLE1:
                t.add([display_name(name), "paper", *set_metric_cells(paper.TABLE1[name])])
        out.append(t)
    return out


def figures(data: Mapping[str, Any]) -> Figures:
    if not data["table1"]:
        return {}
    return {
        "fig3-boxplots": (
            "Fig. 3: collision, timeout and time-to-finish, per seed (test, test-interaction)",
            _box_figure(data, "0"),
        ),
        "fig4-boxplots-noise": (
            "Fig. 4: the same with action noise 0.1 on the other agents",
            _box_figure(data, "0.1"),
        ),
    }


def _box_figure(data: Mapping[str, Any], noise: str) -> Any:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    names = [n for n, rows in data["table1"].items() if f"noise={noise}" in rows]
    for i, role in enumerate(TABLE_SETS):
        for j, metric in enumerate(("collision", "timeout", "time_to_finish")):
            ax = axes[i, j]
            values = []
            for n in names:
                entry = data["table1"][n][f"noise={noise}"].get(role, {}).get(metric)
                v = entry.get("values") if entry else None
                values.append(v if v else [entry["mean"]] if entry else [math.nan])
            ax.boxplot(values, tick_labels=[display_name(n) for n in names], showmeans=True)
            ax.set_title(f"{role}: {METRIC_TITLES[metric]}")
            ax.tick_params(axis="x", rotation=30)
            style(ax)
    fig.suptitle(f"Per-seed spread, action noise {noise} (rule-based: one box of its mean)")
    return fig
