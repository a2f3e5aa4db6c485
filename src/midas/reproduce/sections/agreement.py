"""Experiment 4 (fig. 7, appendix D.2): the Oracle drives the test set and each learned model's
seeds shadow it; agreement in highly interactive situations and two typical episodes."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from midas.evaluate.stats import bootstrap_ratio
from midas.names import MODELS
from midas.reproduce import experiments as X
from midas.reproduce.jobs import Job
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import FRAMES_KEY, TASKS, Planning, ShadowKey
from midas.reproduce.rows import agreement_sums
from midas.reproduce.sections import Context
from midas.viz.curves import mean_std_over_runs


def _seeds(policies: Sequence[Policy]) -> dict[str, list[Policy]]:
    """Each learned model with seeds among ``policies`` → its seeds, in the paper's order."""
    learned = [p for p in policies if p.seed is not None]
    seeds = {m: [p for p in learned if p.model == m] for m in MODELS}
    return {m: s for m, s in seeds.items() if s}


def jobs(policies: Sequence[Policy], planning: Planning) -> list[Job]:
    out = []
    for model, seeds in _seeds(policies).items():
        config = {
            **planning.common,
            "driver": "oracle",
            "shadows": [p.planner for p in seeds],
            "dataset": planning.sets["test"],
            "tie_break": "uniform",
        }
        own = {**planning.inputs, **{f"policy:{p.label}": p.sha256 for p in seeds}}
        out.append(Job(ShadowKey(model).name, f"{TASKS}:shadow_task", config, own))
    return out


def assemble(context: Context) -> dict[str, Any]:
    agree: dict[str, Any] = {}
    typical: dict[str, Any] = {}
    frames: dict[str, NDArray[np.uint8]] = {}
    for model in _seeds(context.policies):
        r = context.results.get(ShadowKey(model))
        if r is None:
            continue
        per_seed = [X.agreement(r["tau10"], r["action"], row) for row in r["shadow_actions"]]
        mean, std = mean_std_over_runs([a["agree_pct"] for a in per_seed])
        intervals: list[list[float] | None] = []
        for below in per_seed[0]["threshold_s"]:
            num, den, kinds = agreement_sums(r, below)
            if (den.sum(axis=1) == 0).any():
                intervals.append(None)
                continue
            ci = bootstrap_ratio(num, den, kinds)
            intervals.append([ci.low, ci.high])
        agree[model] = {
            "threshold_s": per_seed[0]["threshold_s"],
            "agree_pct": mean,
            "agree_pct_std": std,
            "agree_pct_interval": intervals,
            "steps": per_seed[0]["steps"],
        }
        typical[model] = [_typical(r, pick) for pick in r["illustrations"]]
        frames[model] = np.asarray(r["frames"], np.uint8)
    return {"agreement": agree, "typical_episodes": typical, FRAMES_KEY: frames}


def _typical(result: Any, pick: Any) -> dict[str, Any]:
    """One typical episode of a shadow job's result, as the report draws it."""
    rows = result["episode"] == pick["episode"]
    return {
        "role": pick["role"],
        "episode": result["episode_ids"][pick["episode"]],
        "t": result["t"][rows].tolist(),
        "oracle": result["action"][rows].tolist(),
        "model": result["shadow_actions"][0][rows].tolist(),
        "tau10": [float(x) for x in result["tau10"][rows]],
        "front_gap": [float(x) for x in result["front_gap"][rows]],
        "frame_steps": list(pick["frame_steps"]),
    }
