"""A rollout on a shared machine: the simulator's parallel kernels on every core against one thread.

What ``make learned`` meets on two cores: two one-thread training runs share the machine, and
each run's validation (a rollout of the validation episodes) steps the simulator with its
parallel kernels, whose workers wait for each other at every step; with the other core busy,
that wait adds to the work. This measures, in the same run, one planner's
rollout of a data set with the simulator on numba's default threads (one per core) and on one
(:func:`midas.sim.world.set_simulator_threads`, what a training run's ``threads`` and ``--threads``
now set), torch on one thread, each on an idle machine and beside a busy neighbour (a one-thread
torch loop standing in for the other training run); one process per setting, the settings
alternating, and all must give the same records. Prints one JSON object.

    python benchmarks/shared_cores.py --planner pretrained:midas/0 --dataset validation
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from typing import Any

from group_training import cpu_name

#: The neighbour: one torch thread multiplying matrices until it is stopped.
NEIGHBOUR = """
import torch
torch.set_num_threads(1)
a = torch.randn(256, 256)
while True:
    a = torch.tanh(a @ a)
"""


def _measure(args: argparse.Namespace) -> dict[str, Any]:
    """In this process: the simulator on ``args.child`` threads (0: numba's default), torch on
    one; ``args.repeats`` rollouts after a warm-up; their seconds and the records' digest."""
    import hashlib

    import numba
    import numpy as np
    import torch

    from midas.evaluate.runner import rollout
    from midas.learn.pretrained import planner_by_name
    from midas.roads.resolve import builtin_map
    from midas.scenarios.suite import load_suite_dataset
    from midas.sim.config import SimConfig
    from midas.sim.world import set_simulator_threads

    if args.child:
        set_simulator_threads(args.child)
    torch.set_num_threads(1)
    road, sim = builtin_map(), SimConfig()
    specs = load_suite_dataset(args.dataset, road, args.datasets_dir, sim).specs
    planner = planner_by_name(args.planner, sim)
    rollout(road, sim, planner, specs[:16])  # compiled kernels loaded, torch warmed up
    torch.set_num_threads(1)  # the kernels' first run resets the shared OpenMP runtime's count
    seconds, digests = [], set()
    for _ in range(args.repeats):
        start = time.perf_counter()
        records = rollout(road, sim, planner, specs)
        seconds.append(round(time.perf_counter() - start, 3))
        pair = np.stack([records.outcome.astype(np.int64), records.steps])
        digests.add(hashlib.sha256(pair.tobytes()).hexdigest())
    return {
        "simulator_threads": numba.get_num_threads(),
        "torch_threads": torch.get_num_threads(),
        "episodes": len(specs),
        "seconds": seconds,
        "records_sha256": sorted(digests),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planner", default="pretrained:midas/0")
    parser.add_argument("--dataset", default="validation")
    parser.add_argument("--datasets-dir", default="datasets")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=2, help="processes per setting")
    parser.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.rounds < 1:
        parser.error("--repeats and --rounds must be ≥ 1")
    if args.child is not None:
        print(json.dumps(_measure(args)))
        return 0
    rows = []
    for neighbour in (False, True):
        process = (
            subprocess.Popen([sys.executable, "-c", NEIGHBOUR], stdout=subprocess.DEVNULL)
            if neighbour
            else None
        )
        try:
            measured: dict[int, list[dict[str, Any]]] = {0: [], 1: []}
            for _ in range(args.rounds):  # the settings alternate, one process each
                for threads, runs in measured.items():
                    command = [sys.executable, __file__, "--child", str(threads)]
                    command += ["--planner", args.planner, "--dataset", args.dataset]
                    command += ["--datasets-dir", args.datasets_dir]
                    command += ["--repeats", str(args.repeats)]
                    out = subprocess.run(command, check=True, capture_output=True, text=True)
                    runs.append(json.loads(out.stdout))
        finally:
            if process is not None:
                process.kill()
                process.wait()
        for runs in measured.values():
            times = [t for run in runs for t in run["seconds"]]
            rows.append(
                {
                    "neighbour": neighbour,
                    "simulator_threads": runs[0]["simulator_threads"],
                    "torch_threads": runs[0]["torch_threads"],
                    "seconds": times,
                    "median_s": statistics.median(times),
                    "records_sha256": sorted({d for run in runs for d in run["records_sha256"]}),
                }
            )
    median = {(r["neighbour"], r["simulator_threads"] == 1): r["median_s"] for r in rows}
    result = {
        "cpu": cpu_name(),
        "cores": os.cpu_count(),
        "planner": args.planner,
        "dataset": args.dataset,
        "episodes": measured[0][0]["episodes"],
        "rows": rows,
        "same_records": len({d for r in rows for d in r["records_sha256"]}) == 1,
        "busy_default_over_one_thread": round(median[(True, False)] / median[(True, True)], 2),
        "idle_default_over_one_thread": round(median[(False, False)] / median[(False, True)], 2),
    }
    print(json.dumps(result, indent=1))
    return 0 if result["same_records"] else 1


if __name__ == "__main__":
    sys.exit(main())
