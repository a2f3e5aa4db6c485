"""Experiment 4 (fig. 7, appendix D.2): the Oracle drives the test set and each learned model's
seeds shadow it; agreement in highly interactive situations and two typical episodes."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from midas.evaluate.stats import bootstrap_ratio
from midas.names import MODELS, display_name
from midas.reproduce import experiments as X
from midas.reproduce.figures import Figures, style
from midas.reproduce.jobs import Job
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import FRAMES_KEY, TASKS, Planning, ShadowKey
from midas.reproduce.rows import agreement_sums
from midas.reproduce.sections import Context
from midas.reproduce.table import Table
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


def tables(data: Mapping[str, Any]) -> list[Table]:
    t = Table(
        "agreement",
        "Experiment 4: % of the Oracle ego's steps with τ₁₀ below a threshold at which the model "
        "would take the Oracle's action (mean ± std over seeds [95 % interval, seeds and "
        "episodes resampled]; the steps in parentheses)",
        [
            "Model",
            *(f"τ₁₀ < {x:g} s" if math.isfinite(x) else "all steps" for x in _thresholds(data)),
        ],
    )
    for model, entry in data["agreement"].items():
        t.add(
            [display_name(model)]
            + [
                f"{m:.1f} ± {s:.1f}{_bracket(ci)} ({n})"
                for m, s, ci, n in zip(
                    entry["agree_pct"],
                    entry["agree_pct_std"],
                    entry.get("agree_pct_interval") or [None] * len(entry["steps"]),
                    entry["steps"],
                    strict=True,
                )
            ]
        )
    return [t]


def _bracket(interval: Sequence[float] | None) -> str:
    return "" if interval is None else f" [{interval[0]:.1f}, {interval[1]:.1f}]"


def _thresholds(data: Mapping[str, Any]) -> list[float]:
    for entry in data["agreement"].values():
        return list(entry["threshold_s"])
    return []


def figures(data: Mapping[str, Any]) -> Figures:
    out: Figures = {}
    if data["agreement"]:
        out["fig7-interactive"] = (
            "Experiment 4: agreement with the Oracle in highly interactive situations",
            _agreement_figure(data),
        )
    model = _illustrated_model(data)
    if model is not None:
        out["fig7-episodes"] = (
            "Fig. 7 / appendix D.2: a car-following and a left-turn episode where "
            f"{display_name(model)} differs from the Oracle",
            _episodes_figure(data, model),
        )
    return out


def _agreement_figure(data: Mapping[str, Any]) -> Any:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    for model, entry in data["agreement"].items():
        finite = [i for i, x in enumerate(entry["threshold_s"]) if math.isfinite(x)]
        every = [i for i, x in enumerate(entry["threshold_s"]) if not math.isfinite(x)]
        (line, *_) = ax.errorbar(
            [entry["threshold_s"][i] for i in finite],
            [entry["agree_pct"][i] for i in finite],
            yerr=[entry["agree_pct_std"][i] for i in finite],
            marker="o",
            capsize=3,
            label=display_name(model),
        )
        if every:  # all steps: a point of its own, not a threshold on the same curve
            ax.errorbar(
                [4.0] * len(every),
                [entry["agree_pct"][i] for i in every],
                yerr=[entry["agree_pct_std"][i] for i in every],
                marker="s",
                linestyle="none",
                capsize=3,
                color=line.get_color(),
            )
    ax.set_xlabel("τ₁₀ threshold (s; the squares at 4: all steps)")
    ax.set_ylabel("agrees with the Oracle (% of steps)")
    ax.set_title("Experiment 4: highly interactive situations")
    ax.legend(fontsize=8)
    style(ax)
    return fig


def _illustrated_model(data: Mapping[str, Any]) -> str | None:
    """The model whose typical episodes are drawn: MIDAS, else the first one with any."""
    typical: Mapping[str, list[Any]] = data["typical_episodes"]
    if typical.get("midas"):
        return "midas"
    return next((m for m, episodes in typical.items() if episodes), None)


def _episodes_figure(data: Mapping[str, Any], model: str) -> Any:
    """Fig. 7 / appendix D.2: per typical episode, a strip of frames of the ego's view around
    its decisive moment (the Oracle drives), and beneath it the Oracle's and the model's actions
    with τ₁₀ over the episode, the frames' times marked."""
    import matplotlib.pyplot as plt

    episodes: list[dict[str, Any]] = data["typical_episodes"][model]
    frames = data.get(FRAMES_KEY, {}).get(model)
    count = 0 if frames is None or frames.ndim != 5 else frames.shape[1]
    columns = max(1, count)
    fig = plt.figure(figsize=(13, 4.6 * len(episodes)), constrained_layout=True)
    rows = fig.subfigures(len(episodes), 1, squeeze=False)[:, 0]
    dt = 0.1
    for sub, (row, ep) in zip(rows, enumerate(episodes), strict=True):
        grid = sub.add_gridspec(2, columns, height_ratios=[1.0, 0.9])
        for col in range(count):
            ax = sub.add_subplot(grid[0, col])
            ax.imshow(frames[row, col])
            ax.set_axis_off()
            step = ep["frame_steps"][col]
            where = ep["t"].index(step) if step in ep["t"] else None
            acts = (
                ""
                if where is None
                else f"\nOracle {'go' if ep['oracle'][where] else 'stop'}, "
                f"{display_name(model)} {'go' if ep['model'][where] else 'stop'}"
            )
            ax.set_title(f"t = {step * dt:.1f} s{acts}", fontsize=10)
        ax = sub.add_subplot(grid[1, :])
        t = np.asarray(ep["t"]) * dt
        ax.step(t, np.asarray(ep["oracle"]) + 0.04, where="post", color="tab:blue", label="Oracle")
        ax.step(
            t,
            np.asarray(ep["model"]) - 0.04,
            where="post",
            color="tab:red",
            label=display_name(model),
        )
        tau = np.asarray(ep["tau10"], np.float64)
        ax.plot(t, np.where(np.isfinite(tau), tau, np.nan), color="tab:green", label="τ₁₀ (s)")
        for step in ep["frame_steps"][:count]:
            ax.axvline(step * dt, color="0.6", linestyle=":", linewidth=1)
        ax.set_xlabel("time (s)", fontsize=10)
        ax.tick_params(labelsize=9)
        ax.legend(fontsize=9, loc="upper right")
        style(ax)
        sub.suptitle(
            f"{ep['role']}, episode {ep['episode']}: actions (0 stop, 1 go) and τ₁₀; "
            "the frames' times dotted",
            fontsize=11,
        )
    fig.suptitle(
        f"Typical episodes where {display_name(model)} differs from the Oracle (the Oracle "
        "drives; ego cyan, agents blue)",
        fontsize=12,
    )
    return fig
