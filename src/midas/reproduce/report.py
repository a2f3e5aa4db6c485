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
from midas.names import DEFAULT_MAP, INTERSECTION_KINDS, MODELS, TIE_BREAKS, display_name
from midas.reproduce import paper
from midas.reproduce.experiments import INFLUENCE_REGIONS
from midas.reproduce.figures import METRIC_TITLES, figures
from midas.reproduce.protocol import IMAGE_KEYS, PAPER_EPSILON, TABLE_SETS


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
    the claims table first where ``data["claims"]`` holds its rows); on the validation twins
    (``data["split"]``) every title says so."""
    out = _tables(data)
    if data.get("split") == "validation":
        for t in out:
            t.title += VALIDATION_TWIN_NOTE
    return out


#: What a table on the validation twins says of its roles.
VALIDATION_TWIN_NOTE = (
    " — VALIDATION TWIN: 'test' is the validation set, 'test-interaction' its interaction "
    "episodes, the influence episodes of their own seed"
)


def _tables(data: Mapping[str, Any]) -> list[Table]:
    out = [claims_table(data["claims"])] if data.get("claims") else []
    metrics = list(METRIC_TITLES)
    # The paper's rows are of its own map: on another one they are left out.
    with_paper = data.get("map", DEFAULT_MAP) == DEFAULT_MAP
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
            ["Planner", "Source"]
            + [f"{s}: {METRIC_TITLES[m]}" for s in TABLE_SETS for m in metrics],
        )
        for name, rows in data["table1"].items():
            row = rows.get(f"noise={noise}")
            if row is None:
                continue
            cells = [_cell(row.get(s, {}).get(m)) for s in TABLE_SETS for m in metrics]
            runs = max(row[s]["runs"] for s in TABLE_SETS if s in row)
            t.add(
                [
                    display_name(name),
                    f"ours ({runs} seeds)"
                    if name in MODELS
                    else f"ours ({runs} trial{'' if runs == 1 else 's'})",
                    *cells,
                ]
            )
            explored = data.get("table1_epsilon", {}).get(name)
            if noise == "0" and explored:
                t.add(
                    [
                        display_name(name),
                        f"ours, ε = {PAPER_EPSILON:g}",
                        *(_cell(explored.get(s, {}).get(m)) for s in TABLE_SETS for m in metrics),
                    ]
                )
            if noise == "0" and with_paper and name in paper.TABLE1:
                ref = paper.TABLE1[name]
                t.add(
                    [
                        display_name(name),
                        "paper",
                        *(_cell(ref[s][m]) for s in TABLE_SETS for m in metrics),
                    ]
                )
        out.append(t)
    t = Table(
        "tie-break",
        "Rule-based planners under both tie-breaks between the ego and an agent (4 trials)",
        ["Planner", "Tie-break", "Noise"]
        + [f"{s}: {METRIC_TITLES[m]}" for s in TABLE_SETS for m in metrics],
    )
    for name, modes in data["tie_break"].items():
        for mode in TIE_BREAKS:
            for noise, row in modes.get(mode, {}).items():
                t.add(
                    [display_name(name), mode, noise.split("=")[1]]
                    + [_cell(row.get(s, {}).get(m)) for s in TABLE_SETS for m in metrics]
                )
        if with_paper and name in paper.TABLE1:
            ref = paper.TABLE1[name]
            t.add(
                [display_name(name), "paper", "?"]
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
                    display_name(name),
                    kind,
                    "ours",
                    *(_cell(row[m]) for m in ("collision", "timeout", "success")),
                ]
            )
            paper_row = paper.TABLE2.get(name, {}).get(kind, {}) if with_paper else {}
            if paper_row:
                t.add(
                    [
                        display_name(name),
                        kind,
                        "paper",
                        *(_cell(paper_row[m]) for m in ("collision", "timeout", "success")),
                    ]
                )
    out.append(t)
    t = Table(
        "noise-sweep",
        "Robustness beyond the paper: test set, action noise p on the other agents",
        ["Planner", "Noise", *(METRIC_TITLES[m] for m in metrics)],
    )
    for name, by_noise in data["noise_sweep"].items():
        for noise, row in by_noise.items():
            t.add([display_name(name), noise, *(_cell(row[m]) for m in metrics)])
    out.append(t)
    t = Table(
        "driver-type",
        "Experiment 5: test set with the ego's driver type β fixed",
        ["Planner", "β", *(METRIC_TITLES[m] for m in metrics)],
    )
    for name, by_beta in data["driver_type"].items():
        for beta, row in by_beta.items():
            t.add([display_name(name), beta, *(_cell(row[m]) for m in metrics)])
    out.append(t)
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
    out.append(t)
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
    out.append(t)
    return out


def _bracket(interval: Sequence[float] | None) -> str:
    return "" if interval is None else f" [{interval[0]:.1f}, {interval[1]:.1f}]"


def _region_cell(region: Mapping[str, Any] | None) -> str:
    if region is None:
        return "no episode"
    low, high = region["interval"]
    return f"{region['mean']:.1f} [{low:.1f}, {high:.1f}]"


def _thresholds(data: Mapping[str, Any]) -> list[float]:
    for entry in data["agreement"].values():
        return list(entry["threshold_s"])
    return []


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

    plain = {k: v for k, v in data.items() if k not in IMAGE_KEYS}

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
