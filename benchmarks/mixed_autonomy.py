"""The mixed-autonomy sweep (issue 35): a share of each episode's vehicles driven by one learned
policy, the rest by the Oracle, on the same episodes at every share.

For each share (default 0, 25, 50, 100 %) the vehicles are drawn per episode from one seed
(:func:`midas.evaluate.fleet.controlled_vehicles`), every episode runs until no vehicle runs
(:func:`midas.evaluate.fleet.fleet_rollout`), and the learned and the Oracle vehicles' rates are
reported with their 95 % intervals (episodes the clusters). Writes the rows as JSON and, with
``--figure STEM``, ``STEM.png`` and ``STEM.svg``: collision % of the learned and of the Oracle
vehicles, and success % of all, against the share.

    python benchmarks/mixed_autonomy.py pretrained:midas --dataset validation \\
        --json sweep.json --figure docs/mixed-autonomy
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import time
from typing import Any

from midas.evaluate.fleet import controlled_vehicles, fleet_metrics, fleet_rollout
from midas.io import write_atomic
from midas.provenance import cpu_model, git_commit
from midas.reproduce.policies import named_planner
from midas.roads.resolve import builtin_map
from midas.scenarios.suite import load_suite_dataset
from midas.sim.config import SimConfig


def sweep(
    planner_name: str, dataset_name: str, datasets_dir: str, shares: list[float], seed: int
) -> dict[str, Any]:
    """The sweep's rows, one per share, each :func:`fleet_metrics` of that share."""
    network, sim = builtin_map(), SimConfig()
    dataset = load_suite_dataset(dataset_name, network, datasets_dir, sim)
    planner = named_planner(planner_name, sim)
    policy = getattr(planner, "act_on", None)
    if policy is None:
        raise SystemExit(
            f"{planner_name}: a sweep needs a Q-network policy (checkpoint:, pretrained:)"
        )
    rows = []
    for share in shares:
        start = time.perf_counter()
        learned = controlled_vehicles(dataset.specs, sim.max_agents, share=share, seed=seed)
        records = fleet_rollout(network, sim, policy, dataset.specs, learned)
        rows.append(
            {
                "share": share,
                "seconds": time.perf_counter() - start,
                **fleet_metrics(records, sim.dt),
            }
        )
        m = rows[-1]
        learned_c, oracle_c = (m[g]["collision"] for g in ("learned", "oracle"))
        print(
            f"{100 * share:5.1f} % learned: learned collision {_percent(learned_c)}, Oracle "
            f"collision {_percent(oracle_c)}, success {m['all']['success']:.2f} %",
            file=sys.stderr,
        )
    return {
        "benchmark": "mixed_autonomy",
        "planner": planner.name,
        "dataset": dataset.name,
        "dataset_hash": dataset.content_hash(),
        "seed": seed,
        "cpu": cpu_model(),
        "git_commit": git_commit(),
        "rows": rows,
    }


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f} %"


def figure(result: dict[str, Any], stem: str) -> None:
    """``STEM.png`` and ``STEM.svg`` of the sweep."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.4))
    for group, colour in (("learned", "#c0392b"), ("oracle", "#2c7fb8")):
        points = [r for r in result["rows"] if r[group]["vehicles"]]
        x = [100 * r["share"] for r in points]
        y = [r[group]["collision"] for r in points]
        low = [r[group]["collision"] - r[group]["collision_interval"][0] for r in points]
        high = [r[group]["collision_interval"][1] - r[group]["collision"] for r in points]
        label = "learned vehicles" if group == "learned" else "Oracle vehicles"
        left.errorbar(x, y, yerr=[low, high], marker="o", capsize=3, color=colour, label=label)
    left.set_xlabel("learned vehicles (% of each episode's)")
    left.set_ylabel("collision % (95 % interval)")
    left.legend(frameon=False)
    x = [100 * r["share"] for r in result["rows"]]
    y = [r["all"]["success"] for r in result["rows"]]
    low = [r["all"]["success"] - r["all"]["success_interval"][0] for r in result["rows"]]
    high = [r["all"]["success_interval"][1] - r["all"]["success"] for r in result["rows"]]
    right.errorbar(x, y, yerr=[low, high], marker="o", capsize=3, color="#444444")
    right.set_xlabel("learned vehicles (% of each episode's)")
    right.set_ylabel("success % of all vehicles")
    fig.suptitle(f"{result['planner']} among Oracle drivers, {result['dataset']}", fontsize=10)
    fig.tight_layout()
    for ext in ("png", "svg"):
        buffer = io.BytesIO()
        fig.savefig(buffer, format=ext, dpi=110)
        write_atomic(f"{stem}.{ext}", buffer.getvalue())
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("planner", help="checkpoint:PATH or pretrained:MODEL[/SEED]")
    parser.add_argument("--dataset", default="validation")
    parser.add_argument("--datasets-dir", default="datasets")
    parser.add_argument("--shares", type=float, nargs="+", default=[0.0, 0.25, 0.5, 1.0])
    parser.add_argument("--seed", type=int, default=0, help="seed of the vehicles each share draws")
    parser.add_argument("--json", default=None, metavar="PATH")
    parser.add_argument("--figure", default=None, metavar="STEM")
    args = parser.parse_args(argv)
    result = sweep(args.planner, args.dataset, args.datasets_dir, args.shares, args.seed)
    text = json.dumps(result, indent=1)
    if args.json:
        write_atomic(args.json, (text + "\n").encode())
    else:
        print(text)
    if args.figure:
        figure(result, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
