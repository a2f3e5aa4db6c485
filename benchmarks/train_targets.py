"""Run the learning-update benchmark and compare it with its performance aim (issue: learning).

Prints one JSON object: the benchmark's result and, for each target, the measured value and
whether it is met. The plain implementation is measured in the same run, as the baseline.

    python benchmarks/train_targets.py [--threads 2] [--compile]
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from midas.bench.train import run_train_benchmark

#: A twin double-DQN update of MIDAS on a batch of 128, in ms (the plain eager implementation:
#: about 255 ms on 2 cores by the paper's network).
MIDAS_MS_PER_UPDATE = 100.0
#: The same aim as a speed-up over the plain implementation measured in the same run (255 / 100),
#: which does not move with the machine's speed from one hour to the next.
MIDAS_SPEEDUP = 255.0 / MIDAS_MS_PER_UPDATE


def _ms(result: dict[str, Any], model: str, variant: str) -> float | None:
    row = next(
        (r for r in result["results"] if r["model"] == model and r["variant"] == variant), None
    )
    return None if row is None else row["ms_per_update"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--compile", action="store_true", help="also measure torch.compile")
    args = parser.parse_args()
    result = run_train_benchmark(threads=args.threads, compile_=args.compile)
    fastest = min(
        (ms for v in ("optimized", "compiled") if (ms := _ms(result, "midas", v)) is not None),
        default=None,
    )
    checks: dict[str, dict[str, Any]] = {
        "midas_ms_per_update": {
            "target": MIDAS_MS_PER_UPDATE,
            "measured": fastest,
            "met": None if fastest is None else fastest <= MIDAS_MS_PER_UPDATE,
        }
    }
    plain = _ms(result, "midas", "eager")
    speedup = None if plain is None or fastest is None else plain / fastest
    checks["midas_speedup_over_plain_vs_aim"] = {
        "target": MIDAS_SPEEDUP,
        "measured": speedup,
        "met": None if speedup is None else speedup >= MIDAS_SPEEDUP,
    }
    for model in sorted({r["model"] for r in result["results"]}):
        plain, ours = _ms(result, model, "eager"), _ms(result, model, "optimized")
        speedup = None if plain is None or ours is None else plain / ours
        checks[f"{model}_speedup_over_plain"] = {
            "target": 1.0,
            "measured": speedup,
            "met": None if speedup is None else speedup > 1.0,
        }
    print(json.dumps({"targets": checks, "benchmark": result}, indent=1))


if __name__ == "__main__":
    main()
