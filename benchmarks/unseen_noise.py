"""Checkpoints on the validation set at an action noise, on noise draws no choice has seen.

A run trained with ``validation_noise`` chose its best checkpoint on trial 0 of the validation
episodes at that noise (the draws ``midas eval --trials 1`` makes). This evaluates checkpoints on
other trials (1, 2, 3 by default: each episode's noise drawn from another seed), so that a
comparison of checkpoint choices is not scored on the draws one of them was chosen on.

    python benchmarks/unseen_noise.py runs/a/best.pt runs/b/best.pt --noise 0.1 --trials 1 2 3

A planner name (``pretrained:midas/1``, ``checkpoint:PATH``) may stand for a checkpoint, so that a
shipped policy is measured in the same run as the candidates.
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="checkpoint files or planner names")
    parser.add_argument("--noise", type=float, default=0.1)
    parser.add_argument("--trials", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--datasets-dir", default="datasets")
    parser.add_argument("--json", help="also write the rows to this file")
    args = parser.parse_args(argv)
    if any(t < 0 for t in args.trials):
        parser.error("--trials must be ≥ 0")
    import torch

    from midas.evaluate.evaluation import EvalOptions, eval_config, trial_specs
    from midas.evaluate.metrics import episode_metrics
    from midas.evaluate.runner import rollout
    from midas.learn.pretrained import planner_by_name
    from midas.roads.resolve import builtin_map
    from midas.scenarios.suite import load_suite_dataset
    from midas.sim.config import SimConfig

    torch.set_num_threads(1)
    road, sim = builtin_map(), SimConfig()
    validation = load_suite_dataset("validation", road, args.datasets_dir, sim)
    options = EvalOptions(trials=max(args.trials) + 1, action_noise=args.noise)
    specs = [spec for t in args.trials for spec in trial_specs(validation, options, t)]
    rows = []
    trials = ", ".join(map(str, args.trials))
    print(f"| Checkpoint | noise {args.noise:g}, trials {trials}: success / collision / timeout |")
    print("|---|---|")
    for path in args.checkpoints:
        name = path if ":" in path else f"checkpoint:{path}"
        planner = planner_by_name(name, sim)
        records = rollout(road, eval_config(sim, options), planner, specs)
        m = episode_metrics(records.outcome, records.steps)
        # Each episode run's outcome (1 success, 2 collision, 3 timeout), in the order of the
        # trials' episodes, so that intervals can be drawn over episodes and seeds.
        outcomes = records.outcome.astype(int).tolist()
        rows.append({"checkpoint": path, "episodes": len(specs), **m, "outcomes": outcomes})
        print(
            f"| {path} | {m['success']:.2f} / {m['collision']:.2f} / {m['timeout']:.2f} |",
            flush=True,
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
