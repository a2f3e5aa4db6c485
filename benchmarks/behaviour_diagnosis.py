"""Where and why planners collide under action noise, and how a learned ego's Q-values answer the
both-go TTC: a diagnostic on the validation set (it chooses nothing).

For each planner, every validation episode is run ``--trials`` times (trial seeds as ``midas
eval --trials``) with Bernoulli noise ``--noise`` on the other agents' actions, every step traced
with the whole scene. Each collision is classified by

- the ego's last action: *went* (it drove into the conflict) or *standing* (it was hit);
- where the ego stood: inside a junction (its lane at the last step belongs to an intersection:
  T-intersection, roundabout or corner) or on an approach;
- whether an agent in range had a both-go TTC τ₁₁ below ``--small-ttc`` seconds in the last 5
  steps (the collision was foreseeable by the TTC tables).

For a planner with Q-values (a learned policy), every step with an agent in range is binned by
its smallest τ₁₁ (the bins of fig. 6) and reports the mean Q(go) − Q(stop) of the mean over the
heads, and the % of the steps it went.

A learned planner's name may end in ``@min``: the same policy choosing by the heads' minimum
(``TrainConfig.action_heads`` ``min``) instead of their mean, without retraining.

    python benchmarks/behaviour_diagnosis.py oracle pretrained:midas/0 pretrained:midas/0@min ...
        [--noise 0.1] [--trials 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from typing import Any

import numpy as np

LAST_STEPS = 5


def _junction_lanes(network: Any) -> set[str]:
    return {lane for inter in network.intersections for lane in inter.lanes}


def _lane_at(network: Any, route: tuple[str, ...], s: float) -> str:
    """The lane of ``route`` at arc length ``s``."""
    ends = np.cumsum([network.lane(lane).length for lane in route])
    return route[min(int(np.searchsorted(ends, s, side="right")), len(route) - 1)]


def _planner(name: str, sim: Any) -> Any:
    from midas.learn.pretrained import planner_by_name

    base, _, heads = name.partition("@")
    planner = planner_by_name(base, sim)
    if heads:
        planner.action_heads = heads
    return planner


def diagnose(
    planner_name: str, noise: float, trials: int, small_ttc: float, datasets_dir: str
) -> dict[str, Any]:
    """One planner's collisions and Q-gap profile on the validation set."""
    import dataclasses

    from midas.evaluate.evaluation import trial_seed
    from midas.evaluate.trace import trace
    from midas.reproduce.experiments import TTC_BINS
    from midas.roads.resolve import builtin_map
    from midas.scenarios.suite import load_suite_dataset
    from midas.sim.config import SimConfig

    road, sim = builtin_map(), dataclasses.replace(SimConfig(), action_noise=noise)
    validation = load_suite_dataset("validation", road, datasets_dir, sim)
    specs = [
        dataclasses.replace(ep.spec, seed=trial_seed(ep.spec.seed, t))
        for t in range(trials)
        for ep in validation.episodes
    ]
    kinds = [ep.kind for _ in range(trials) for ep in validation.episodes]
    tr = trace(road, sim, _planner(planner_name, sim), specs, num_worlds=1024, scenes=True)
    junction = _junction_lanes(road)
    rows: dict[str, int] = {}
    collided = np.flatnonzero(tr.outcome == 2)
    for e in collided:
        steps = np.flatnonzero(tr.episode == e)
        last = steps[-1]
        went = bool(tr.action[last] == 1)
        inside = _lane_at(road, specs[e].ego.route, float(tr.ego_s[last])) in junction
        recent = steps[-LAST_STEPS:]
        foreseen = bool(np.any((tr.in_range[recent] > 0) & (tr.tau11[recent] < small_ttc)))
        key = (
            f"{'went' if went else 'standing'}, {'in a junction' if inside else 'approach'}, "
            f"{'τ₁₁ small' if foreseen else 'τ₁₁ not small'}, {kinds[e]}"
        )
        rows[key] = rows.get(key, 0) + 1
    out: dict[str, Any] = {
        "planner": planner_name,
        "action_noise": noise,
        "episode_runs": len(specs),
        "collisions": int(collided.size),
        "standing": int(sum(n for k, n in rows.items() if k.startswith("standing"))),
        "standing_in_junction": int(
            sum(n for k, n in rows.items() if k.startswith("standing, in a junction"))
        ),
        "modes": dict(sorted(rows.items(), key=lambda kv: -kv[1])),
    }
    scene = tr.scene
    if scene is not None and scene.q_values is not None:
        q = scene.q_values.mean(axis=1)  # (S, 2): the heads' mean
        gap = q[:, 1] - q[:, 0]
        near = tr.in_range > 0
        profile = []
        for lo, hi in itertools.pairwise(TTC_BINS):
            inside = near & (tr.tau11 >= lo) & ((tr.tau11 < hi) if np.isfinite(hi) else True)
            profile.append(
                {
                    "tau11_s": [lo, hi],
                    "steps": int(inside.sum()),
                    "q_go_minus_stop": float(gap[inside].mean()) if inside.any() else None,
                    "go_pct": float(100 * np.mean(tr.action[inside] == 1))
                    if inside.any()
                    else None,
                }
            )
        out["q_gap_by_tau11"] = profile
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("planners", nargs="+", help="planner names, as midas eval --planner")
    parser.add_argument("--noise", type=float, default=0.1)
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--small-ttc", type=float, default=0.5, help="seconds (default 0.5)")
    parser.add_argument("--datasets-dir", default="datasets")
    parser.add_argument("--json", help="also write the records to this file")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    results = []
    for name in args.planners:
        r = diagnose(name, args.noise, args.trials, args.small_ttc, args.datasets_dir)
        results.append(r)
        print(
            f"## {name}, noise {args.noise:g}: {r['collisions']} collisions in "
            f"{r['episode_runs']} episode runs; the ego standing in {r['standing']} "
            f"({r['standing_in_junction']} inside a junction)"
        )
        for mode, n in r["modes"].items():
            print(f"- {n}: {mode}")
        for row in r.get("q_gap_by_tau11", []):
            lo, hi = row["tau11_s"]
            gap = "—" if row["q_go_minus_stop"] is None else f"{row['q_go_minus_stop']:+.3f}"
            go = "—" if row["go_pct"] is None else f"{row['go_pct']:.1f}"
            print(
                f"  τ₁₁ [{lo:g}, {hi:g}) s: {row['steps']} steps, Q(go) − Q(stop) {gap}, go {go} %"
            )
        sys.stdout.flush()
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
