"""Experiment 3 (the influence curve, in the interaction window) under both tie-break rules.

``midas reproduce`` runs the influence episodes under the suite's tie-break (``uniform``: in a
tie the ego has priority over the agent half the time); the authors' rule (``original``) gives
the ego priority in nearly every sparse episode. This prints each planner's go % in the paper's
three regions under both, with the intervals of ``midas reproduce`` (one run per planner: the
episodes resampled, stratified by shift). A diagnostic: it chooses nothing.

    python benchmarks/influence_tie_break.py oracle pretrained:midas/0 ... [--seed 0]
"""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("planners", nargs="+", help="planner names, as midas eval --planner")
    parser.add_argument("--seed", type=int, default=0, help="influence episodes' seed (0: test's)")
    args = parser.parse_args(argv)
    import torch

    from midas.names import TIE_BREAKS
    from midas.reproduce.experiments import INFLUENCE_REGIONS, InfluenceStack, influence_entry
    from midas.reproduce.tasks import run_task
    from midas.sim.config import SimConfig

    torch.set_num_threads(1)
    print("| Planner | Tie-break | " + " | ".join(INFLUENCE_REGIONS) + " |")
    print("|---|---|" + "---|" * len(INFLUENCE_REGIONS))
    for planner in args.planners:
        for mode in TIE_BREAKS:
            block = {"name": "influence", "influence": args.seed, "trials": 1}
            r = run_task({"planner": planner, "tie_break": mode, "blocks": [block]})
            stack = InfluenceStack(
                r["window_go_steps"][None].astype(float),
                r["window_length"][None].astype(float),
                r["shift"],
                SimConfig().dt,
            )
            regions = influence_entry(stack)["regions"]
            cells = [
                "no episode"
                if regions[name] is None
                else f"{regions[name]['mean']:.1f} [{regions[name]['interval'][0]:.1f}, "
                f"{regions[name]['interval'][1]:.1f}]"
                for name in INFLUENCE_REGIONS
            ]
            print(f"| {planner} | {mode} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
