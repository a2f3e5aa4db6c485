"""The figures of ``midas reproduce``'s report, drawn with matplotlib from
:func:`midas.reproduce.pipeline.assemble`'s data (:func:`figures`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from midas.names import display_name
from midas.reproduce.experiments import INFLUENCE_REGION_BOUNDS
from midas.reproduce.protocol import (
    BETA_SWEEP,
    FRAMES_KEY,
    MAP_IMAGE_KEY,
    NOISE_SWEEP,
    SETTINGS_FRAMES_KEY,
    TABLE_SETS,
)

#: How the report titles the metrics.
METRIC_TITLES = {
    "time_to_finish": "Time-to-finish (steps)",
    "collision": "Collision (%)",
    "timeout": "Timeout (%)",
    "success": "Success (%)",
}


def _style(ax: Any) -> None:
    ax.grid(alpha=0.3)
    ax.spines[["top", "right"]].set_visible(False)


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
            _style(ax)
    fig.suptitle(f"Per-seed spread, action noise {noise} (rule-based: one box of its mean)")
    return fig


def _sweep_figure(
    series: Mapping[str, Mapping[str, Any]], xs: Sequence[float], xlabel: str, title: str
) -> Any:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    for ax, metric in zip(axes, ("collision", "timeout", "time_to_finish"), strict=True):
        for name, by_x in series.items():
            keys = [f"{x:g}" for x in xs if f"{x:g}" in by_x]
            if not keys:
                continue
            m = [by_x[k][metric]["mean"] for k in keys]
            s = [by_x[k][metric]["std"] for k in keys]
            ax.errorbar(
                [float(k) for k in keys], m, yerr=s, marker="o", capsize=3, label=display_name(name)
            )
        ax.set_xlabel(xlabel)
        ax.set_title(METRIC_TITLES[metric])
        _style(ax)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    return fig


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
    _style(ax)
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
    _style(bx)
    return fig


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
    _style(ax)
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
        _style(ax)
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
            _style(ax)
        axes[i, 0].set_ylabel("reward per step")
    fig.suptitle(
        "Appendix A.1: reward per step against the agents in range (test, noise 0; whiskers "
        "at the 0.5th and 99.5th percentiles)"
    )
    return fig


def _map_figure(image: Any) -> Any:
    """§4.1, fig. 1: the map, as ``midas map show`` draws it."""
    import matplotlib.pyplot as plt

    height, width = image.shape[:2]
    fig, ax = plt.subplots(figsize=(10, 10 * height / width), constrained_layout=True)
    ax.imshow(image)
    ax.set_axis_off()
    return fig


def _settings_figure(data: Mapping[str, Any]) -> Any:
    """Appendix B.1: per interaction setting, its episode at the start and where the vehicles
    meet when the ego always goes."""
    import matplotlib.pyplot as plt

    settings = data["interaction_settings"]
    frames = data[SETTINGS_FRAMES_KEY]
    fig, axes = plt.subplots(
        2,
        len(settings),
        figsize=(max(7.0, 4.2 * len(settings)), 8.6),
        squeeze=False,
        constrained_layout=True,
    )
    words = {
        1: "the ego and agent 1 arrive together",
        2: "as 1, agent 2 following agent 1",
        3: "the ego and agents 1, 2 arrive together",
    }
    for col, entry in enumerate(settings):
        for row in range(2):
            ax = axes[row, col]
            ax.imshow(frames[col, row])
            ax.set_axis_off()
            step = entry["frame_steps"][row]
            when = "start" if row == 0 else "closest approach, ego always going"
            ax.set_title(
                f"Setting {entry['setting']}: {words.get(entry['setting'], '')}\n"
                f"{entry['episode']}, t = {step * 0.1:.1f} s ({when})"
                if row == 0
                else f"t = {step * 0.1:.1f} s ({when})",
                fontsize=10,
            )
    fig.suptitle("Appendix B.1: the interaction settings (test-interaction; ego cyan)", fontsize=12)
    return fig


def figures(data: Mapping[str, Any]) -> dict[str, tuple[str, Any]]:
    """Figure name → (caption, matplotlib figure)."""
    out: dict[str, tuple[str, Any]] = {}
    if data.get(MAP_IMAGE_KEY) is not None:
        out["fig1-map"] = (
            "§4.1, fig. 1: the map of the experiments (lanes, intersections by kind, conflict "
            "points), as midas map show draws it",
            _map_figure(data[MAP_IMAGE_KEY]),
        )
    if data.get("interaction_settings") and data.get(SETTINGS_FRAMES_KEY) is not None:
        out["b1-interaction-settings"] = (
            "Appendix B.1: the three interaction settings of the interaction data sets",
            _settings_figure(data),
        )
    if data["table1"]:
        out["fig3-boxplots"] = (
            "Fig. 3: collision, timeout and time-to-finish, per seed (test, test-interaction)",
            _box_figure(data, "0"),
        )
        out["fig4-boxplots-noise"] = (
            "Fig. 4: the same with action noise 0.1 on the other agents",
            _box_figure(data, "0.1"),
        )
    if data["noise_sweep"]:
        out["noise-sweep"] = (
            "Robustness: test set against the action noise of the other agents",
            _sweep_figure(
                data["noise_sweep"], NOISE_SWEEP, "action noise p", "Action-noise sweep (test)"
            ),
        )
    if data["driver_type"]:
        out["fig8-driver-type"] = (
            "Fig. 8 / appendix D.3: test set against the ego's driver type β",
            _sweep_figure(
                data["driver_type"], BETA_SWEEP, "ego driver type β", "Driver-type sweep (test)"
            ),
        )
    if data["influence"]:
        out["fig5-6-influence"] = (
            "Figs. 5 and 6: how the ego answers the agent's lead and the both-go TTC",
            _influence_figure(data),
        )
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
    if data["reward_by_agents"]:
        out["a1-reward-by-agents"] = (
            "Appendix A.1: reward per step against the agents in range",
            _reward_figure(data),
        )
    return out
