"""The report of ``midas reproduce``: every table as CSV and Markdown, every figure as PNG and
SVG, and one self-contained ``index.html`` (no network access) that holds them, each with the
command and the data hashes that produced it.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from midas.io import write_atomic
from midas.names import (
    INTERSECTION_KINDS,
    MODEL_DISPLAY_NAMES,
    RULE_PLANNER_DISPLAY_NAMES,
    RULE_PLANNERS,
    TIE_BREAKS,
)
from midas.reproduce import paper
from midas.reproduce.experiments import INFLUENCE_REGION_BOUNDS, INFLUENCE_REGIONS
from midas.reproduce.pipeline import BETA_SWEEP, FRAMES_KEY, NOISE_SWEEP, TABLE_SETS

_METRIC_TITLES = {
    "time_to_finish": "Time-to-finish (steps)",
    "collision": "Collision (%)",
    "timeout": "Timeout (%)",
    "success": "Success (%)",
}


def display(name: str) -> str:
    """How tables and figures name a planner."""
    return MODEL_DISPLAY_NAMES.get(name, RULE_PLANNER_DISPLAY_NAMES.get(name, name))


def _cell(entry: Mapping[str, Any] | tuple[float, float] | None) -> str:
    if entry is None:
        return ""
    mean, std = (entry["mean"], entry["std"]) if isinstance(entry, Mapping) else entry
    text = f"{mean:.2f} ± {std:.2f}"
    if isinstance(entry, Mapping) and "interval" in entry:
        low, high = entry["interval"]
        text += f" [{low:.2f}, {high:.2f}]"
    return text


class Table:
    """A table: a header and rows of strings, written as CSV and Markdown."""

    def __init__(self, name: str, title: str, header: Sequence[str]) -> None:
        self.name, self.title, self.header = name, title, list(header)
        self.rows: list[list[str]] = []

    def add(self, row: Sequence[Any]) -> None:
        self.rows.append([str(x) for x in row])

    def csv(self) -> str:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(self.header)
        writer.writerows(self.rows)
        return buffer.getvalue()

    def markdown(self) -> str:
        lines = ["| " + " | ".join(self.header) + " |", "|" + "---|" * len(self.header)]
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        return "\n".join(lines) + "\n"

    def html(self) -> str:
        head = "".join(f"<th>{html.escape(h)}</th>" for h in self.header)
        body = "".join(
            "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in self.rows
        )
        return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


# ---------------------------------------------------------------------------------- tables
def claims_table(rows: Sequence[Mapping[str, str]]) -> Table:
    """The claims table (:mod:`midas.reproduce.claims`)."""
    t = Table(
        "claims",
        "The paper's claims against ours: each value with its 95 % interval (seeds and episodes "
        "resampled), the verdict computed from the intervals",
        ["Claim", "Where", "The paper", "Ours", "Verdict"],
    )
    for row in rows:
        t.add([row["claim"], row["section"], row["paper"], row["ours"], row["verdict"]])
    return t


def tables(data: Mapping[str, Any]) -> list[Table]:
    """Every table of the report from :func:`midas.reproduce.pipeline.assemble`'s data (with
    the claims table first where ``data["claims"]`` holds its rows)."""
    out = [claims_table(data["claims"])] if data.get("claims") else []
    metrics = list(_METRIC_TITLES)
    for noise in ("0", "0.1"):
        t = Table(
            f"table1-noise-{noise}",
            f"Table 1{'' if noise == '0' else ', experiment 2'}: test and test-interaction, "
            f"action noise {noise} on the other agents (rule-based: mean ± std over 4 trials; "
            "learned: over seeds)",
            ["Planner", "Source"]
            + [f"{s}: {_METRIC_TITLES[m]}" for s in TABLE_SETS for m in metrics],
        )
        for name, rows in data["table1"].items():
            row = rows.get(f"noise={noise}")
            if row is None:
                continue
            cells = [_cell(row.get(s, {}).get(m)) for s in TABLE_SETS for m in metrics]
            runs = max(row[s]["runs"] for s in TABLE_SETS if s in row)
            t.add(
                [
                    display(name),
                    f"ours ({runs} {'seeds' if name not in RULE_PLANNERS else 'trials'})",
                    *cells,
                ]
            )
            if noise == "0" and name in paper.TABLE1:
                ref = paper.TABLE1[name]
                t.add(
                    [
                        display(name),
                        "paper",
                        *(_cell(ref[s][m]) for s in TABLE_SETS for m in metrics),
                    ]
                )
        out.append(t)
    t = Table(
        "tie-break",
        "Rule-based planners under both tie-breaks between the ego and an agent (4 trials)",
        ["Planner", "Tie-break", "Noise"]
        + [f"{s}: {_METRIC_TITLES[m]}" for s in TABLE_SETS for m in metrics],
    )
    for name, modes in data["tie_break"].items():
        for mode in TIE_BREAKS:
            for noise, row in modes.get(mode, {}).items():
                t.add(
                    [display(name), mode, noise.split("=")[1]]
                    + [_cell(row.get(s, {}).get(m)) for s in TABLE_SETS for m in metrics]
                )
        if name in paper.TABLE1:
            ref = paper.TABLE1[name]
            t.add(
                [display(name), "paper", "?"]
                + [_cell(ref[s][m]) for s in TABLE_SETS for m in metrics]
            )
    out.append(t)
    t = Table(
        "per-intersection",
        "Experiment 6 (the paper's table 2): test set, action noise 0, by intersection kind",
        ["Planner", "Intersection", "Source", "Collision (%)", "Timeout (%)", "Success (%)"],
    )
    for name, kinds in data["per_intersection"].items():
        for kind in INTERSECTION_KINDS:
            if kind not in kinds:
                continue
            row = kinds[kind]
            t.add(
                [
                    display(name),
                    kind,
                    "ours",
                    *(_cell(row[m]) for m in ("collision", "timeout", "success")),
                ]
            )
            paper_row = paper.TABLE2.get(name, {}).get(kind, {})
            if paper_row:
                t.add(
                    [
                        display(name),
                        kind,
                        "paper",
                        *(_cell(paper_row[m]) for m in ("collision", "timeout", "success")),
                    ]
                )
    out.append(t)
    t = Table(
        "noise-sweep",
        "Robustness beyond the paper: test set, action noise p on the other agents",
        ["Planner", "Noise", *(_METRIC_TITLES[m] for m in metrics)],
    )
    for name, by_noise in data["noise_sweep"].items():
        for noise, row in by_noise.items():
            t.add([display(name), noise, *(_cell(row[m]) for m in metrics)])
    out.append(t)
    t = Table(
        "driver-type",
        "Experiment 5: test set with the ego's driver type β fixed",
        ["Planner", "β", *(_METRIC_TITLES[m] for m in metrics)],
    )
    for name, by_beta in data["driver_type"].items():
        for beta, row in by_beta.items():
            t.add([display(name), beta, *(_cell(row[m]) for m in metrics)])
    out.append(t)
    t = Table(
        "influence",
        "Experiment 3: % of steps the ego goes, by the paper's regions of the agent's lead",
        ["Planner", *INFLUENCE_REGIONS],
    )
    for name, entry in data["influence"].items():
        t.add([display(name), *(f"{entry['regions'][r]:.1f}" for r in INFLUENCE_REGIONS)])
    out.append(t)
    t = Table(
        "agreement",
        "Experiment 4: % of the Oracle ego's steps with τ₁₀ below a threshold at which the model "
        "would take the Oracle's action (mean ± std over seeds; steps in brackets)",
        [
            "Model",
            *(f"τ₁₀ < {x:g} s" if math.isfinite(x) else "all steps" for x in _thresholds(data)),
        ],
    )
    for model, entry in data["agreement"].items():
        t.add(
            [display(model)]
            + [
                f"{m:.1f} ± {s:.1f} ({n})"
                for m, s, n in zip(
                    entry["agree_pct"], entry["agree_pct_std"], entry["steps"], strict=True
                )
            ]
        )
    out.append(t)
    return out


def _thresholds(data: Mapping[str, Any]) -> list[float]:
    for entry in data["agreement"].values():
        return list(entry["threshold_s"])
    return []


# ---------------------------------------------------------------------------------- figures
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
            ax.boxplot(values, tick_labels=[display(n) for n in names], showmeans=True)
            ax.set_title(f"{role}: {_METRIC_TITLES[metric]}")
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
                [float(k) for k in keys], m, yerr=s, marker="o", capsize=3, label=display(name)
            )
        ax.set_xlabel(xlabel)
        ax.set_title(_METRIC_TITLES[metric])
        _style(ax)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    return fig


def _influence_figure(data: Mapping[str, Any]) -> Any:
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4), constrained_layout=True)
    colors = {"ambiguous": "gold", "agent first": "tomato", "site clear": "mediumseagreen"}
    for name, entry in data["influence"].items():
        x = np.asarray(entry["precedes_s"])
        ax.plot(x, entry["go_pct"], label=display(name))
    if data["influence"]:
        x = np.asarray(next(iter(data["influence"].values()))["precedes_s"])
        for region, (lo, hi) in INFLUENCE_REGION_BOUNDS.items():
            lo, hi = max(lo, float(x.min())), min(hi, float(x.max()))
            if lo < hi:
                ax.axvspan(lo, hi, color=colors[region], alpha=0.2, label=region)
    ax.set_xlabel("agent precedes the ego by (s)")
    ax.set_ylabel("ego goes (% of steps)")
    ax.set_title("Experiment 3: influence (fig. 5)")
    ax.legend(fontsize=7)
    _style(ax)
    for name, entry in data["go_by_ttc"].items():
        centers = [
            (lo + hi) / 2 if math.isfinite(hi) else lo + 0.125
            for lo, hi in zip(entry["lower"], entry["upper"], strict=True)
        ]
        bx.plot(centers, entry["go_pct"], marker="o", label=display(name))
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
            label=display(model),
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
    """Fig. 7 / appendix D.2: per typical episode, frames of the ego's view (the Oracle drives)
    and the Oracle's and the model's actions with τ₁₀ over time, the frames' times marked."""
    import matplotlib.pyplot as plt

    episodes: list[dict[str, Any]] = data["typical_episodes"][model]
    frames = data.get(FRAMES_KEY, {}).get(model)
    count = 0 if frames is None or frames.ndim != 5 else frames.shape[1]
    fig = plt.figure(figsize=(2.6 * count + 6.5, 3.2 * len(episodes)), constrained_layout=True)
    grid = fig.add_gridspec(len(episodes), count + 1, width_ratios=[1.0] * count + [2.5])
    dt = 0.1
    for row, ep in enumerate(episodes):
        for col in range(count):
            ax = fig.add_subplot(grid[row, col])
            ax.imshow(frames[row, col])
            ax.set_axis_off()
            ax.set_title(f"t = {ep['frame_steps'][col] * dt:.1f} s", fontsize=9)
        ax = fig.add_subplot(grid[row, count])
        t = np.asarray(ep["t"]) * dt
        ax.step(t, np.asarray(ep["oracle"]) + 0.04, where="post", color="tab:blue", label="Oracle")
        ax.step(
            t, np.asarray(ep["model"]) - 0.04, where="post", color="tab:red", label=display(model)
        )
        tau = np.asarray(ep["tau10"], np.float64)
        ax.plot(t, np.where(np.isfinite(tau), tau, np.nan), color="tab:green", label="τ₁₀ (s)")
        for step in ep["frame_steps"][:count]:
            ax.axvline(step * dt, color="0.6", linestyle=":", linewidth=1)
        ax.set_xlabel("time (s)")
        ax.set_title(f"{ep['role']}, episode {ep['episode']}: actions (0 stop, 1 go) and τ₁₀")
        ax.legend(fontsize=7)
        _style(ax)
    fig.suptitle(
        f"Typical episodes where {display(model)} differs from the Oracle (the Oracle drives; "
        "ego cyan, agents blue)"
    )
    return fig


def _reward_figure(data: Mapping[str, Any]) -> Any:
    import matplotlib.pyplot as plt

    names = list(data["reward_by_agents"])
    fig, axes = plt.subplots(
        1,
        max(1, len(names)),
        figsize=(3.2 * max(1, len(names)), 3.6),
        sharey=True,
        constrained_layout=True,
    )
    for ax, name in zip(np.atleast_1d(axes), names, strict=False):
        groups = data["reward_by_agents"][name]
        stats = [
            {
                "label": k,
                "whislo": g["p5"],
                "q1": g["q1"],
                "med": g["median"],
                "q3": g["q3"],
                "whishi": g["p95"],
                "mean": g["mean"],
                "fliers": [],
            }
            for k, g in groups.items()
        ]
        ax.bxp(stats, showmeans=True)
        ax.set_title(display(name))
        ax.set_xlabel("agents in range")
        _style(ax)
    np.atleast_1d(axes)[0].set_ylabel("reward per step")
    fig.suptitle("Appendix A.1: reward per step against the agents in range (test, noise 0)")
    return fig


def figures(data: Mapping[str, Any]) -> dict[str, tuple[str, Any]]:
    """Figure name → (caption, matplotlib figure)."""
    out: dict[str, tuple[str, Any]] = {}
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
            f"{display(model)} differs from the Oracle",
            _episodes_figure(data, model),
        )
    if data["reward_by_agents"]:
        out["a1-reward-by-agents"] = (
            "Appendix A.1: reward per step against the agents in range",
            _reward_figure(data),
        )
    return out


# ---------------------------------------------------------------------------------- writing
def write_report(
    out_dir: str | Path,
    data: Mapping[str, Any],
    provenance: Mapping[str, Any],
    extra_figures: Mapping[str, str] | None = None,
) -> list[Path]:
    """Write the tables, figures, ``results.json`` and ``index.html`` into ``out_dir``.

    Args:
        out_dir: The report's directory (made if missing).
        data: :func:`midas.reproduce.pipeline.assemble`'s output.
        provenance: The command, the data and policy hashes, versions, timings.
        extra_figures: Name → caption of figures already written into ``out_dir`` as
            ``NAME.png`` / ``NAME.svg`` (the training curves).

    Returns:
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def put(name: str, data_bytes: bytes) -> None:
        write_atomic(out / name, data_bytes)
        written.append(out / name)

    plain = {k: v for k, v in data.items() if k != FRAMES_KEY}

    put(
        "results.json",
        (
            json.dumps(
                {"provenance": provenance, "results": plain},
                indent=1,
                default=_json_default,
            )
            + "\n"
        ).encode(),
    )
    table_list = tables(data)
    for t in table_list:
        put(f"{t.name}.csv", t.csv().encode())
        put(f"{t.name}.md", (f"**{t.title}**\n\n" + t.markdown()).encode())
    captions: dict[str, str] = {}
    for name, (caption, fig) in figures(data).items():
        for ext in ("png", "svg"):
            buffer = io.BytesIO()
            fig.savefig(buffer, format=ext, dpi=110)
            put(f"{name}.{ext}", buffer.getvalue())
        plt.close(fig)
        captions[name] = caption
    for name, caption in (extra_figures or {}).items():
        if (out / f"{name}.svg").is_file():
            captions[name] = caption
    put("index.html", _page(table_list, captions, provenance, out).encode())
    return written


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON: {type(value).__name__}")


def _page(
    table_list: Sequence[Table],
    captions: Mapping[str, str],
    provenance: Mapping[str, Any],
    out: Path,
) -> str:
    """One page, every figure inlined as SVG (no file or network access needed to view it)."""
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>MIDAS: results</title>",
        "<style>body{font-family:sans-serif;max-width:1300px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:1em 0;font-size:13px}td,th{border:1px solid #ccc;"
        "padding:3px 6px;text-align:right}th{background:#f3f3f3}figure{margin:2em 0}"
        "figure img{max-width:100%;height:auto}pre{background:#f6f6f6;padding:1em;"
        "overflow-x:auto;font-size:12px}</style></head><body>",
        "<h1>MIDAS: the paper's section 4, reproduced</h1>",
        f"<p>Command: <code>{html.escape(str(provenance.get('command', '')))}</code></p>",
    ]
    claims = [t for t in table_list if t.name == "claims"]
    for t in claims:
        parts.append(f"<h2 id='claims'>{html.escape(t.title)}</h2>{t.html()}")
        parts.append("<p><a href='claims.csv'>CSV</a> · <a href='claims.md'>Markdown</a></p>")
    for name, caption in captions.items():
        # Each figure embedded whole as a data URI: the page needs no other file, and the
        # figures' SVG ids cannot collide.
        svg = base64.b64encode((out / f"{name}.svg").read_bytes()).decode()
        parts.append(
            f"<figure id='{html.escape(name)}'><img alt='{html.escape(caption)}' "
            f"src='data:image/svg+xml;base64,{svg}'><figcaption>{html.escape(caption)} "
            f"(<a href='{html.escape(name)}.png'>PNG</a>, <a href='{html.escape(name)}.svg'>SVG</a>)"
            "</figcaption></figure>"
        )
    for t in table_list:
        if t.name == "claims":
            continue
        parts.append(f"<h2 id='{html.escape(t.name)}'>{html.escape(t.title)}</h2>{t.html()}")
        parts.append(f"<p><a href='{t.name}.csv'>CSV</a> · <a href='{t.name}.md'>Markdown</a></p>")
    parts.append(
        "<h2>Provenance</h2><pre>"
        + html.escape(json.dumps(provenance, indent=1, default=_json_default))
        + "</pre>"
    )
    parts.append("</body></html>")
    return "\n".join(parts)
