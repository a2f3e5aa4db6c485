"""Experiment 3 (fig. 5, under each protocol), go against τ₁₁ (fig. 6) and the reward per step
against the agents in range (appendix A.1): the influence episodes and the traced test set of
the noise-free run."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from midas.names import display_name
from midas.reproduce import experiments as X
from midas.reproduce.experiments import INFLUENCE_REGION_BOUNDS, INFLUENCE_REGIONS
from midas.reproduce.figures import Figures, style
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import Planning, RunBlocks, RunJob
from midas.reproduce.rows import INFLUENCE_PROTOCOLS, influence_stack
from midas.reproduce.sections import Context
from midas.reproduce.table import Table
from midas.viz.curves import mean_std_over_runs


def run_blocks(policy: Policy, planning: Planning) -> list[RunBlocks]:
    return [(RunJob(0.0), [dict(planning.influence)], {"trace_block": "test"})]


def assemble(context: Context) -> dict[str, Any]:
    influence: dict[str, Any] = {}
    go_ttc: dict[str, Any] = {}
    rewards: dict[str, Any] = {}
    for name, members in context.groups.items():
        for protocol in INFLUENCE_PROTOCOLS:
            stack = influence_stack(members, context.results, protocol, context.sim.dt)
            if stack is not None:
                influence.setdefault(name, {})[protocol] = X.influence_entry(stack)
        ttc_rows, reward_in, reward_r, traced = [], [], [], []
        for p in members:
            r = context.results.get(RunJob(0.0).key(p.label))
            if r is None or "episode" not in r:
                continue
            traced.append(p.label)
            near = r["in_range"] > 0
            ttc_rows.append(X.go_by_ttc(r["tau11"][near], r["action"][near]))
            reward_in.append(r["in_range"])
            reward_r.append(r["reward"])
        if ttc_rows:
            go_ttc[name] = {
                **ttc_rows[0],
                "go_pct": mean_std_over_runs([t["go_pct"] for t in ttc_rows])[0],
                "steps": np.sum([t["steps"] for t in ttc_rows], axis=0).tolist(),
            }
            # The paper's box plot is of one seed (the first); beside it, all seeds pooled.
            rewards[name] = {
                "one seed": X.reward_by_agents(reward_in[0], reward_r[0]),
                "pooled": X.reward_by_agents(np.concatenate(reward_in), np.concatenate(reward_r)),
                "seed": traced[0],
                "runs": len(traced),
            }
    return {"influence": influence, "go_by_ttc": go_ttc, "reward_by_agents": rewards}


def tables(data: Mapping[str, Any]) -> list[Table]:
    t = Table(
        "influence",
        "Experiment 3: % of the steps the ego goes, by the paper's regions of the agent's lead "
        "(each episode's steps in its interaction window, or all of them; mean over the "
        "region's episodes [95 % interval, seeds and episodes resampled])",
        ["Planner", "Steps", *INFLUENCE_REGIONS],
    )
    for name, protocols in data["influence"].items():
        for protocol, entry in protocols.items():
            t.add(
                [
                    display_name(name),
                    protocol,
                    *(_region_cell(entry["regions"].get(r)) for r in INFLUENCE_REGIONS),
                ]
            )
    return [t]


def _region_cell(region: Mapping[str, Any] | None) -> str:
    if region is None:
        return "no episode"
    low, high = region["interval"]
    return f"{region['mean']:.1f} [{low:.1f}, {high:.1f}]"


def figures(data: Mapping[str, Any]) -> Figures:
    out: Figures = {}
    if data["influence"]:
        out["fig5-6-influence"] = (
            "Figs. 5 and 6: how the ego answers the agent's lead and the both-go TTC",
            _influence_figure(data),
        )
    if data["reward_by_agents"]:
        out["a1-reward-by-agents"] = (
            "Appendix A.1: reward per step against the agents in range",
            _reward_figure(data),
        )
    return out


def _influence_figure(data: Mapping[str, Any]) -> Any:
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4), constrained_layout=True)
    colors = {"ambiguous": "gold", "agent first": "tomato", "site clear": "mediumseagreen"}
    x = np.zeros(0)
    for name, protocols in data["influence"].items():
        line = None
        for protocol, entry in protocols.items():
            x = np.asarray(entry["precedes_s"])
            (line,) = ax.plot(
                x,
                entry["go_pct"],
                linestyle="-" if protocol == "window" else ":",
                color=None if line is None else line.get_color(),
                label=display_name(name) if line is None else None,
            )
    if x.size:
        for region, (lo, hi) in INFLUENCE_REGION_BOUNDS.items():
            lo, hi = max(lo, float(x.min())), min(hi, float(x.max()))
            if lo < hi:
                ax.axvspan(lo, hi, color=colors[region], alpha=0.2, label=region)
    ax.set_xlabel("agent precedes the ego by (s)")
    ax.set_ylabel("ego goes (% of steps)")
    ax.set_title("Experiment 3: influence (fig. 5; solid: interaction window, dotted: all steps)")
    ax.legend(fontsize=7)
    style(ax)
    for name, entry in data["go_by_ttc"].items():
        centers = [
            (lo + hi) / 2 if math.isfinite(hi) else lo + 0.125
            for lo, hi in zip(entry["lower"], entry["upper"], strict=True)
        ]
        bx.plot(centers, entry["go_pct"], marker="o", label=display_name(name))
    bx.set_xlabel("smallest τ₁₁ with an agent in range (s; last point: none within 2 s)")
    bx.set_ylabel("ego goes (% of steps)")
    bx.set_title("Go against the both-go TTC (fig. 6)")
    bx.legend(fontsize=7)
    style(bx)
    return fig


def _reward_figure(data: Mapping[str, Any]) -> Any:
    """Appendix A.1: a box per count of agents in range, whiskers at the 0.5th / 99.5th
    percentiles; the top row one seed (as the paper), the bottom row every seed pooled."""
    import matplotlib.pyplot as plt

    names = list(data["reward_by_agents"])
    rows = ("one seed", "pooled")
    columns = max(1, len(names))
    fig, axes = plt.subplots(
        len(rows),
        columns,
        figsize=(3.2 * columns, 3.4 * len(rows)),
        sharey=True,
        squeeze=False,
        constrained_layout=True,
    )
    for i, version in enumerate(rows):
        for ax, name in zip(axes[i], names, strict=False):
            entry = data["reward_by_agents"][name]
            groups = entry[version]
            stats = [
                {
                    "label": k,
                    "whislo": g["whisker_low"],
                    "q1": g["q1"],
                    "med": g["median"],
                    "q3": g["q3"],
                    "whishi": g["whisker_high"],
                    "mean": g["mean"],
                    "fliers": [],
                }
                for k, g in groups.items()
            ]
            ax.bxp(stats, showmeans=True)
            which = entry["seed"] if i == 0 else f"{entry['runs']} runs pooled"
            ax.set_title(f"{display_name(name)} ({which})", fontsize=9)
            ax.set_xlabel("agents in range")
            style(ax)
        axes[i, 0].set_ylabel("reward per step")
    fig.suptitle(
        "Appendix A.1: reward per step against the agents in range (test, noise 0; whiskers "
        "at the 0.5th and 99.5th percentiles)"
    )
    return fig
