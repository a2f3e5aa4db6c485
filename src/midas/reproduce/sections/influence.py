"""Experiment 3 (fig. 5, under each protocol), go against τ₁₁ (fig. 6) and the reward per step
against the agents in range (appendix A.1): the influence episodes and the traced test set of
the noise-free run."""

from __future__ import annotations

from typing import Any

import numpy as np

from midas.reproduce import experiments as X
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import Planning, RunBlocks, RunJob
from midas.reproduce.rows import INFLUENCE_PROTOCOLS, influence_stack
from midas.reproduce.sections import Context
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
