"""Run the simulator benchmark and compare it with the performance budget (``TARGETS``).

Prints one JSON object: the benchmark's result and, for each target, the measured value and
whether it is met. highway-env is measured in the same run, as the baseline of the speed-up.

    python benchmarks/sim_targets.py [--seconds 3]
"""

from __future__ import annotations

import argparse
import json

from midas.bench.sim import run_sim_benchmark

TARGETS = {
    "agent_steps_per_s_at_256_worlds": 1_000_000.0,
    "gym_env_steps_per_s": 2_000.0,
    "speedup_vs_highway_env": 1_000.0,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args()
    result = run_sim_benchmark(seconds=args.seconds)
    at_256 = next(r for r in result["results"] if r["worlds"] == 256)
    measured = {
        "agent_steps_per_s_at_256_worlds": at_256["agent_steps_per_s"],
        "gym_env_steps_per_s": result["gym_env"]["env_steps_per_s"],
        "speedup_vs_highway_env": (
            result["speedup_vs_highway_env"]["batched"] if result["highway_env"] else None
        ),
    }
    checks = {
        name: {
            "target": target,
            "measured": measured[name],
            "met": None if measured[name] is None else measured[name] >= target,
        }
        for name, target in TARGETS.items()
    }
    print(json.dumps({"targets": checks, "benchmark": result}, indent=1))


if __name__ == "__main__":
    main()
