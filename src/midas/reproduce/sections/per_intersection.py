"""Experiment 6 (the paper's table 2): the test set by intersection kind."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from midas.names import INTERSECTION_KINDS, display_name
from midas.reproduce import paper
from midas.reproduce.protocol import RunJob
from midas.reproduce.rows import planner_row
from midas.reproduce.sections import Context
from midas.reproduce.table import Table, cell, with_paper

#: The metrics of the paper's table 2.
METRICS: tuple[str, ...] = ("collision", "timeout", "success")


def assemble(context: Context) -> dict[str, Any]:
    per_kind: dict[str, Any] = {}
    for name, members in context.groups.items():
        for k, kind in enumerate(INTERSECTION_KINDS):
            first = context.results.get(RunJob(0.0).key(members[0].label))
            if first is None:
                continue
            test = first["block"] == first["blocks"].index("test")
            if not np.any(test & (first["intersection_kind"] == k)):
                continue  # no test episode at this kind of intersection
            row = planner_row(members, context.results, RunJob(0.0), "test", kind=k)
            if row is not None:
                per_kind.setdefault(name, {})[kind] = row
    return {"per_intersection": per_kind}


def tables(data: Mapping[str, Any]) -> list[Table]:
    t = Table(
        "per-intersection",
        "Experiment 6 (the paper's table 2): test set, action noise 0, by intersection kind",
        ["Planner", "Intersection", "Source", "Collision (%)", "Timeout (%)", "Success (%)"],
    )
    for name, kinds in data["per_intersection"].items():
        for kind in INTERSECTION_KINDS:
            if kind not in kinds:
                continue
            t.add([display_name(name), kind, "ours", *(cell(kinds[kind][m]) for m in METRICS)])
            paper_row = paper.TABLE2.get(name, {}).get(kind, {}) if with_paper(data) else {}
            if paper_row:
                t.add([display_name(name), kind, "paper", *(cell(paper_row[m]) for m in METRICS)])
    return [t]
