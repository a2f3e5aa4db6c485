"""The report's tables: the :class:`Table` record (CSV, Markdown, HTML) and the cells and columns
that the experiments' tables (:mod:`midas.reproduce.sections`) share."""

from __future__ import annotations

import csv
import html
import io
from collections.abc import Mapping, Sequence
from typing import Any

from midas.names import DEFAULT_MAP, display_name
from midas.reproduce.protocol import TABLE_SETS

#: How the report titles the metrics.
METRIC_TITLES = {
    "time_to_finish": "Time-to-finish (steps)",
    "collision": "Collision (%)",
    "timeout": "Timeout (%)",
    "success": "Success (%)",
}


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


def cell(entry: Mapping[str, Any] | tuple[float, float] | None) -> str:
    """A metric's cell: ``mean ± std`` (with its interval ``[low, high]`` where the entry has
    one); empty for None. ``entry``: a row's metric (``mean``, ``std``, ``interval``) or the
    paper's ``(mean, std)``."""
    if entry is None:
        return ""
    mean, std = (entry["mean"], entry["std"]) if isinstance(entry, Mapping) else entry
    text = f"{mean:.2f} ± {std:.2f}"
    if isinstance(entry, Mapping) and "interval" in entry:
        low, high = entry["interval"]
        text += f" [{low:.2f}, {high:.2f}]"
    return text


def with_paper(data: Mapping[str, Any]) -> bool:
    """Whether the tables give the paper's rows: the paper's rows are of its own map, so on
    another one they are left out."""
    return bool(data.get("map", DEFAULT_MAP) == DEFAULT_MAP)


def set_metric_header() -> list[str]:
    """The columns of every metric on each data set of Table 1 (``SET: METRIC``)."""
    return [f"{s}: {METRIC_TITLES[m]}" for s in TABLE_SETS for m in METRIC_TITLES]


def set_metric_cells(row: Mapping[str, Any]) -> list[str]:
    """A row's cells under :func:`set_metric_header` (``row``: data set → metric → entry)."""
    return [cell(row.get(s, {}).get(m)) for s in TABLE_SETS for m in METRIC_TITLES]


def sweep_table(
    name: str, title: str, column: str, series: Mapping[str, Mapping[str, Any]]
) -> Table:
    """A table of a sweep: a row per planner and value swept (``series``: planner → value →
    its row of metrics), the value under ``column``."""
    t = Table(name, title, ["Planner", column, *METRIC_TITLES.values()])
    for planner, by_value in series.items():
        for value, row in by_value.items():
            t.add([display_name(planner), value, *(cell(row[m]) for m in METRIC_TITLES)])
    return t
