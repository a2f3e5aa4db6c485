"""The experiments of ``midas reproduce``, one module each, in the order of the report.

Each module gives what it adds to the run: ``run_blocks(policy, planning)``, the blocks it
needs of a planner's run jobs (:data:`midas.reproduce.protocol.RunBlocks`; the experiments that
read one run job share it), ``jobs(policies, planning)``, jobs of its own, and
``assemble(context)``, its sections of the report's data, read through typed keys; and what it
adds to the report, from that data: ``tables(data)``, its tables
(:class:`midas.reproduce.table.Table`), and ``figures(data)``, its figures drawn
(:data:`midas.reproduce.figures.Figures`). Any of them may be missing.
:data:`midas.reproduce.pipeline.SECTIONS` lists the modules, in the order of ``results.json``
and of the report's page (each section's tables, then its figures): adding an experiment is one
new module and one entry there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from midas.reproduce.policies import Policy
from midas.reproduce.protocol import Results, RunJob
from midas.reproduce.rows import planner_row
from midas.sim.config import SimConfig


@dataclass(frozen=True)
class Context:
    """What an experiment's assembly reads.

    Attributes:
        policies: Every planner of the run.
        groups: Planner name → its policies (:func:`midas.reproduce.rows.model_groups`).
        results: The jobs' results, by typed key.
        sim: The simulator's settings (its step, for experiment 3).
    """

    policies: Sequence[Policy]
    groups: dict[str, list[Policy]]
    results: Results
    sim: SimConfig


def sweep_rows(
    context: Context,
    values: Sequence[float],
    job: Callable[[float], RunJob],
    block: Callable[[float], str],
) -> dict[str, dict[str, Any]]:
    """Each planner's rows over a sweep (``planner → f"{value:g}" → row``): the row of the run
    job ``job(value)``'s block ``block(value)``, where the planner has one."""
    sweep: dict[str, dict[str, Any]] = {}
    for name, members in context.groups.items():
        for value in values:
            row = planner_row(members, context.results, job(value), block(value))
            if row is not None:
                sweep.setdefault(name, {})[f"{value:g}"] = row
    return sweep
