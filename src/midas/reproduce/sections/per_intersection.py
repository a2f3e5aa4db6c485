"""Experiment 6 (the paper's table 2): the test set by intersection kind."""

from __future__ import annotations

from typing import Any

import numpy as np

from midas.names import INTERSECTION_KINDS
from midas.reproduce.protocol import RunJob
from midas.reproduce.rows import planner_row
from midas.reproduce.sections import Context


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
