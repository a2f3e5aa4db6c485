"""Where planners collide on the validation set: episode kind and the ego's last actions.

For each planner and action noise, every validation episode is run once (trial 0, as ``midas eval
--trials 1``), and each collision is classified by the kind of its episode (the validation set is
100 generic episodes, then 100 interaction episodes; the mean number of agents of each kind is
reported too) and by the ego's action at its last step
(go: the ego drove into the conflict; stop: it was standing when hit) and over its last 5 steps.
A diagnostic, on the validation set only: it chooses nothing.

    python benchmarks/collision_modes.py oracle pretrained:midas/0 pretrained:midas/1 ...
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np


def collision_modes(planner_name: str, noise: float, datasets_dir: str) -> dict[str, Any]:
    """One planner's collisions on the validation set at ``noise``."""
    from midas.evaluate.evaluation import EvalOptions, eval_config, trial_specs
    from midas.evaluate.runner import rollout
    from midas.learn.pretrained import planner_by_name
    from midas.roads.resolve import builtin_map
    from midas.scenarios.suite import load_suite_dataset
    from midas.sim.config import SimConfig

    road, sim = builtin_map(), SimConfig()
    validation = load_suite_dataset("validation", road, datasets_dir, sim)
    options = EvalOptions(trials=1, action_noise=noise)
    records = rollout(
        road,
        eval_config(sim, options),
        planner_by_name(planner_name, sim),
        trial_specs(validation, options, 0),
    )
    kinds = [ep.kind for ep in validation.episodes]
    kind_of = np.array(kinds)
    collided = np.flatnonzero(records.outcome == 2)
    last = [int(records.ego_actions[e, records.steps[e] - 1]) for e in collided]
    go_last5 = [
        int((records.ego_actions[e, max(0, records.steps[e] - 5) : records.steps[e]] == 1).sum())
        for e in collided
    ]
    by_kind = {k: int(sum(kinds[e] == k for e in collided)) for k in sorted(set(kinds))}
    return {
        "planner": planner_name,
        "action_noise": noise,
        "episodes": len(kinds),
        "episodes_by_kind": {k: kinds.count(k) for k in sorted(set(kinds))},
        "agents_by_kind": {
            k: round(float(records.num_agents[kind_of == k].mean()), 2) for k in sorted(set(kinds))
        },
        "collisions": len(collided),
        "collisions_by_kind": by_kind,
        "last_action_go": int(sum(last)),
        "go_steps_in_last_5": np.bincount(go_last5, minlength=6).tolist(),
        "episode_indices": collided.tolist(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("planners", nargs="+", help="planner names, as midas eval --planner")
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.1])
    parser.add_argument("--datasets-dir", default="datasets")
    parser.add_argument("--json", help="also write the records to this file")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    results = []
    print("| Planner | Noise | Collisions | by kind | last action go | go steps in last 5 (0–5) |")
    print("|---|---|---|---|---|---|")
    for name in args.planners:
        for noise in args.noise:
            r = collision_modes(name, noise, args.datasets_dir)
            results.append(r)
            kinds = ", ".join(f"{k} {n}" for k, n in r["collisions_by_kind"].items())
            print(
                f"| {name} | {noise:g} | {r['collisions']} / {r['episodes']} | {kinds} | "
                f"{r['last_action_go']} | {r['go_steps_in_last_5']} |",
                flush=True,
            )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
