"""The report of ``midas reproduce``: every table as CSV and Markdown, every figure as PNG and
SVG, and one self-contained ``index.html`` (no network access) that holds them, each with the
command and the data hashes that produced it.

Each experiment makes its own tables and figures (:mod:`midas.reproduce.sections`); the page
holds the claims table and §4.1's map first, then each section's tables and figures in the
order of :data:`midas.reproduce.pipeline.SECTIONS`, then the training curves.
"""

from __future__ import annotations

import base64
import html
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from midas.io import write_atomic
from midas.reproduce.figures import Figures, map_figure
from midas.reproduce.pipeline import SECTIONS
from midas.reproduce.protocol import IMAGE_KEYS, MAP_IMAGE_KEY
from midas.reproduce.table import Table

#: What a table on the validation twins says of its roles.
VALIDATION_TWIN_NOTE = (
    " — VALIDATION TWIN: 'test' is the validation set, 'test-interaction' its interaction "
    "episodes, the influence episodes of their own seed"
)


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
    """Every table of the report from :func:`midas.reproduce.pipeline.assemble`'s data, in the
    page's order: the claims table first where ``data["claims"]`` holds its rows, then each
    experiment's (:data:`~midas.reproduce.pipeline.SECTIONS`); on the validation twins
    (``data["split"]``) every title says so."""
    return [t for part in _tables_by_part(data) for t in part]


def _tables_by_part(data: Mapping[str, Any]) -> list[list[Table]]:
    """The tables of the page's head (the claims), then of each section in turn."""
    parts = [[claims_table(data["claims"])] if data.get("claims") else []]
    parts += [getattr(section, "tables", _no_tables)(data) for section in SECTIONS]
    if data.get("split") == "validation":
        for t in (t for part in parts for t in part):
            t.title += VALIDATION_TWIN_NOTE
    return parts


def _figures_by_part(data: Mapping[str, Any]) -> list[Figures]:
    """The figures of the page's head (§4.1's map), then of each section in turn, drawn."""
    head: Figures = {}
    if data.get(MAP_IMAGE_KEY) is not None:
        head["fig1-map"] = (
            "§4.1, fig. 1: the map of the experiments (lanes, intersections by kind, conflict "
            "points), as midas map show draws it",
            map_figure(data[MAP_IMAGE_KEY]),
        )
    return [head, *(getattr(section, "figures", _no_figures)(data) for section in SECTIONS)]


def _no_tables(data: Mapping[str, Any]) -> list[Table]:
    return []


def _no_figures(data: Mapping[str, Any]) -> Figures:
    return {}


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
    page: list[Table | tuple[str, str]] = []  # a table, or a figure's name and caption
    for part_tables, part_figures in zip(
        _tables_by_part(data), _figures_by_part(data), strict=True
    ):
        for t in part_tables:
            put(f"{t.name}.csv", t.csv().encode())
            put(f"{t.name}.md", (f"**{t.title}**\n\n" + t.markdown()).encode())
            page.append(t)
        for name, (caption, fig) in part_figures.items():
            for ext in ("png", "svg"):
                buffer = io.BytesIO()
                fig.savefig(buffer, format=ext, dpi=110)
                put(f"{name}.{ext}", buffer.getvalue())
            plt.close(fig)
            page.append((name, caption))
    for name, caption in (extra_figures or {}).items():
        if (out / f"{name}.svg").is_file():
            page.append((name, caption))
    put("index.html", _page(page, provenance, out).encode())
    return written


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON: {type(value).__name__}")


def _page(page: Sequence[Table | tuple[str, str]], provenance: Mapping[str, Any], out: Path) -> str:
    """One page of the tables and figures in the order of ``page`` (a table, or a figure's name
    and caption), every figure inlined as SVG (no file or network access needed to view it)."""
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
    for entry in page:
        if isinstance(entry, Table):
            name = entry.name
            title = html.escape(entry.title)
            parts.append(f"<h2 id='{html.escape(name)}'>{title}</h2>{entry.html()}")
            parts.append(f"<p><a href='{name}.csv'>CSV</a> · <a href='{name}.md'>Markdown</a></p>")
            continue
        name, caption = entry
        # Each figure embedded whole as a data URI: the page needs no other file, and the
        # figures' SVG ids cannot collide.
        svg = base64.b64encode((out / f"{name}.svg").read_bytes()).decode()
        parts.append(
            f"<figure id='{html.escape(name)}'><img alt='{html.escape(caption)}' "
            f"src='data:image/svg+xml;base64,{svg}'><figcaption>{html.escape(caption)} "
            f"(<a href='{html.escape(name)}.png'>PNG</a>, <a href='{html.escape(name)}.svg'>SVG</a>)"
            "</figcaption></figure>"
        )
    parts.append(
        "<h2>Provenance</h2><pre>"
        + html.escape(json.dumps(provenance, indent=1, default=_json_default))
        + "</pre>"
    )
    parts.append("</body></html>")
    return "\n".join(parts)
