"""A candidate recipe against the baseline, per model, with intervals over seeds and episodes.

Reads the rows of ``benchmarks/unseen_noise.py --json`` (each with every episode run's outcome)
and compares, for each model, the candidate's runs (one per seed) with the baseline's on the same
episode runs: the collision rate's difference (candidate − baseline, points) with its 95 %
bootstrap interval (runs resampled apart, episodes together: :func:`midas.evaluate.stats.compare`),
and the same over all models pooled (runs drawn from the pool of every model's seeds).

    python benchmarks/seed_intervals.py scores.json \\
        --baseline 'pretrained:{model}/{seed}' --candidate 'runs/{model}-cpu-rd-seed{seed}/best.pt'
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

COLLISION = 2


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scores", help="the JSON rows of benchmarks/unseen_noise.py")
    parser.add_argument("--baseline", required=True, help="checkpoint name, {model} and {seed}")
    parser.add_argument("--candidate", required=True, help="checkpoint name, {model} and {seed}")
    parser.add_argument(
        "--models", nargs="+", default=["mlp", "deepset", "social-attention", "midas"]
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    args = parser.parse_args(argv)
    from midas.evaluate.stats import compare

    with open(args.scores) as fh:
        rows = {row["checkpoint"]: row for row in json.load(fh)}

    def collisions(pattern: str, model: str) -> np.ndarray:
        names = [pattern.format(model=model, seed=s) for s in args.seeds]
        missing = [n for n in names if n not in rows or "outcomes" not in rows[n]]
        if missing:
            parser.error(f"no outcomes for {', '.join(missing)} in {args.scores}")
        return np.array([np.array(rows[n]["outcomes"]) == COLLISION for n in names], np.float64)

    print("| model | baseline collisions % | candidate | difference [95 % interval] |")
    print("|---|---|---|---|")
    pooled_x, pooled_y = [], []
    for model in args.models:
        y, x = collisions(args.baseline, model), collisions(args.candidate, model)
        pooled_x.append(x)
        pooled_y.append(y)
        c = compare(100 * x, 100 * y)
        d = c.difference
        print(
            f"| {model} | {100 * y.mean():.2f} | {100 * x.mean():.2f} | "
            f"{d.estimate:+.2f} [{d.low:+.2f}, {d.high:+.2f}] |"
        )
    c = compare(100 * np.concatenate(pooled_x), 100 * np.concatenate(pooled_y))
    d = c.difference
    print(
        f"| all (runs pooled) | {100 * np.concatenate(pooled_y).mean():.2f} | "
        f"{100 * np.concatenate(pooled_x).mean():.2f} | {d.estimate:+.2f} [{d.low:+.2f}, "
        f"{d.high:+.2f}] |"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
