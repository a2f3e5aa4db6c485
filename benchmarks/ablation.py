"""Learner ablations on the validation set: rows of TrainConfig settings × seeds.

Each row is the ``cpu`` preset's learner before these ablations (:data:`BASE`) with some
settings replaced; every (row, seed) run is trained (two
at a time by default, one torch thread each) into ``OUT/<row>-<model>-seed<S>/`` and its final
policy and its best checkpoint are evaluated on the whole validation set (200 episodes, 1 trial,
action noise 0 and 0.1). Runs that finished before are not trained again (their ``run.json``
exists), so the script can be stopped and started again. Results go to ``OUT/results.jsonl``
(one JSON object per run) and a Markdown table of means over seeds to stdout. The test sets are
never touched: choices are made on these rows.

    python benchmarks/ablation.py --model mlp --seeds 0 1 --rows base consistent ... --out ablate
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import sys
from pathlib import Path
from typing import Any

import numpy as np

#: The base of every row: the ``cpu`` preset as it was before these ablations chose its learner
#: options (the paper's learner, 12k environment steps at one update each; validation on 100
#: episodes spread over the set). Everything the preset has gained since is pinned off here, so
#: that every recorded row reproduces.
BASE: dict[str, Any] = {
    "total_steps": 12_000,
    "updates_per_episode_step": 1.0,
    "consistent_bellman": False,
    "policy_ema": 0.0,
    "explore_repeat": 1.0,
    "validation_episodes": 100,
}
#: Named rows: settings over :data:`BASE`.
ROWS: dict[str, dict[str, Any]] = {
    "base": {},
    "consistent": {"consistent_bellman": True},
    "ema": {"policy_ema": 0.995},
    "consistent+ema": {"consistent_bellman": True, "policy_ema": 0.995},
    "nstep3": {"n_step": 3},
    "consistent+nstep3": {"consistent_bellman": True, "n_step": 3},
    "consistent+ema+nstep3": {"consistent_bellman": True, "policy_ema": 0.995, "n_step": 3},
    "consistent+ema+cosine": {"consistent_bellman": True, "policy_ema": 0.995, "lr_end": 0.1},
    "consistent+ema+huber": {"consistent_bellman": True, "policy_ema": 0.995, "loss": "huber"},
    "consistent+ema+target25": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "target_every": 25,
    },
    "consistent+ema+batch128": {"consistent_bellman": True, "policy_ema": 0.995, "batch_size": 128},
    "consistent+ema+updates2": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "updates_per_episode_step": 2.0,
    },
    "consistent+ema+lr1e-4": {"consistent_bellman": True, "policy_ema": 0.995, "lr": 1e-4},
    "consistent+ema+gamma0.95": {"consistent_bellman": True, "policy_ema": 0.995, "gamma": 0.95},
    "consistent+ema+24k": {"consistent_bellman": True, "policy_ema": 0.995, "total_steps": 24_000},
    "consistent+ema+24k+ez5": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "total_steps": 24_000,
        "explore_repeat": 5.0,
    },
    "consistent+ema+24k+ez5+noise0.1": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "total_steps": 24_000,
        "explore_repeat": 5.0,
        "action_noise": 0.1,
    },
    "consistent+ema+24k+ez5+per0.6": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "total_steps": 24_000,
        "explore_repeat": 5.0,
        "priority_alpha": 0.6,
        "priority_beta": 0.4,
    },
    "consistent+ema+24k+ez5+valnoise0.1": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "total_steps": 24_000,
        "explore_repeat": 5.0,
        "validation_noise": 0.1,
    },
    "consistent+ema+24k+lr1e-4": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "total_steps": 24_000,
        "lr": 1e-4,
    },
    "consistent+ema+steps": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "update_schedule": "steps",
    },
    "consistent+ema+ez5": {"consistent_bellman": True, "policy_ema": 0.995, "explore_repeat": 5.0},
    "consistent+ema+ez10": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "explore_repeat": 10.0,
    },
    "consistent+ema0.999": {"consistent_bellman": True, "policy_ema": 0.999},
    "consistent+ema+al0.5": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "advantage_learning": 0.5,
    },
    "consistent+ema+al0.9": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "advantage_learning": 0.9,
    },
    "consistent+ema+policy4": {"consistent_bellman": True, "policy_ema": 0.995, "policy_worlds": 4},
    "consistent+policy4": {"consistent_bellman": True, "policy_worlds": 4},
    "ema+policy4": {"policy_ema": 0.995, "policy_worlds": 4},
    "fixedpoint+ema": {"consistent_bellman": True, "repeat_fixed_point": True, "policy_ema": 0.995},
    "consistent+ema+2xdata": {
        "consistent_bellman": True,
        "policy_ema": 0.995,
        "total_steps": 24_000,
        "updates_per_episode_step": 0.5,
        "eps_decay_steps": 4_000.0,
    },
}


def _train_and_evaluate(job: tuple[str, str, int, str, str, dict[str, Any]]) -> dict[str, Any]:
    row, model, seed, out, datasets, settings = job
    import torch

    from midas.evaluate.evaluation import EvalOptions, evaluate
    from midas.learn.acting import TrainingSets
    from midas.learn.config import preset
    from midas.learn.planner import QNetworkPlanner
    from midas.learn.trainer import Trainer
    from midas.roads.resolve import builtin_map
    from midas.scenarios.suite import load_suite_dataset
    from midas.sim.config import SimConfig

    torch.set_num_threads(1)
    run_dir = Path(out) / f"{row}-{model}-seed{seed}"
    config = preset("cpu", model, seed=seed, threads=1).with_settings(BASE | settings)
    if not (run_dir / "run.json").is_file():
        resume = (run_dir / "last.pt").is_file()
        sets = TrainingSets.load(datasets)
        Trainer(config, run_dir, sets, resume=resume, progress=False).train()
    record = json.loads((run_dir / "run.json").read_text())
    road, sim = builtin_map(), SimConfig()
    validation = load_suite_dataset("validation", road, datasets, sim)
    result: dict[str, Any] = {
        "row": row,
        "model": model,
        "seed": seed,
        "settings": settings,
        "updates_per_s": record["timing"]["updates_per_s"],
        "wall_s": sum(record["timing"][k] for k in ("acting_s", "updates_s", "validation_s")),
        "best_step": record["best_validation"]["env_steps"],
    }
    for which in ("final", "best"):
        planner = QNetworkPlanner.from_checkpoint(run_dir / f"{which}.pt", sim)
        for noise in (0.0, 0.1):
            options = EvalOptions(trials=1, action_noise=noise)
            m = evaluate(road, sim, planner, validation, options).result()
            result[f"{which}@{noise}"] = {
                k: m[k]["mean"] for k in ("success", "collision", "timeout", "time_to_finish")
            }
    return result


def _table(results: list[dict[str, Any]], rows: list[str]) -> str:
    lines = [
        "| Row | Seeds | Final: success / collision / timeout | Best: success / collision / "
        "timeout | Best, noise 0.1: collision | updates/s |",
        "|---|---|---|---|---|---|",
    ]

    def cell(rs: list[dict[str, Any]], key: str, field: str) -> str:
        v = np.array([r[key][field] for r in rs])
        return f"{v.mean():.1f} ± {v.std(ddof=1) if len(v) > 1 else 0:.1f}"

    for row in rows:
        rs = [r for r in results if r["row"] == row]
        if not rs:
            continue
        final = " / ".join(cell(rs, "final@0.0", f) for f in ("success", "collision", "timeout"))
        best = " / ".join(cell(rs, "best@0.0", f) for f in ("success", "collision", "timeout"))
        ups = np.mean([r["updates_per_s"] for r in rs])
        lines.append(
            f"| {row} | {len(rs)} | {final} | {best} | {cell(rs, 'best@0.1', 'collision')} "
            f"| {ups:.1f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="mlp")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS))
    parser.add_argument("--out", default="ablation")
    parser.add_argument("--datasets-dir", default="datasets")
    parser.add_argument("--processes", type=int, default=2)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        (row, args.model, seed, str(out), args.datasets_dir, ROWS[row])
        for row in args.rows
        for seed in args.seeds
    ]
    results_file = out / "results.jsonl"
    done = {}
    if results_file.is_file():
        for line in results_file.read_text().splitlines():
            r = json.loads(line)
            done[(r["row"], r["model"], r["seed"])] = r
    todo = [j for j in jobs if (j[0], j[1], j[2]) not in done]
    ctx = mp.get_context("spawn")
    with ctx.Pool(args.processes) as pool:
        for result in pool.imap_unordered(_train_and_evaluate, todo):
            done[(result["row"], result["model"], result["seed"])] = result
            with results_file.open("a") as fh:
                fh.write(json.dumps(result) + "\n")
            print(
                f"{result['row']} {result['model']} seed {result['seed']}: "
                f"best {result['best@0.0']}",
                file=sys.stderr,
                flush=True,
            )
    results = [done[(j[0], j[1], j[2])] for j in jobs]
    print(
        f"{args.model}, cpu preset + row settings, validation (200 episodes), "
        f"CPU: {platform.processor() or platform.machine()}"
    )
    print(_table(results, args.rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
