"""Seeds trained together against separate runs: environment steps per second of all seeds.

Both sides train the same seeds of one model for the same environment steps with the ``cpu``
preset under the ``steps`` update schedule (so both do the same updates), through ``midas
train``, in the same run of this script:

- **separate**: the runs as ``make learned`` trains them on a 2-core machine, two processes at a
  time with one torch thread each; a pair takes as long as its slower run.
- **together**: one process, ``--seeds``, two torch threads (:mod:`midas.learn.group`).

A run's time is its training loop's (acting and updates, from ``run.json``), not its start, its
data sets' loading, its end-of-run validation or its files. Prints one JSON object (the
throughputs, their ratio and the aim of issue 10: together ≥ 2.5× separate). It also puts the
updates' arithmetic against the machine: the FLOPs of one update of one seed alone (the cpu preset's batch,
:func:`midas.bench.train.update_flops`, the mean over 8 batches of real transitions) times the
updates per second, against the fp32 GEMM peak at two threads measured in the same run (a
member of a group computes an ISAB's padded rows too, so it does somewhat more than that count).

    python benchmarks/group_training.py --model midas --steps 640 [--seeds 0 1 2 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

#: Issue 10: the update throughput of 4 seeds trained together over that of 4 separate runs.
AIM = 2.5
SETTINGS = (
    "update_schedule=steps",
    "updates_per_episode_step=1",  # as measured in RESULTS.md, before the preset's 0.5
    "validate_every=0",
    "validation_episodes=8",
    "checkpoint_every=0",
    "save_replay=false",
)


def cpu_name() -> str:
    """The CPU's model name (/proc/cpuinfo), or the platform's word for it."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def _command(args: argparse.Namespace, out: Path, seeds: list[int], threads: int) -> list[str]:
    chosen = ["--seed", str(seeds[0])] if len(seeds) == 1 else ["--seeds", *map(str, seeds)]
    return [
        sys.executable,
        "-m",
        "midas.cli",
        "train",
        "--model",
        args.model,
        "--preset",
        "cpu",
        "--steps",
        str(args.steps),
        *chosen,
        "--threads",
        str(threads),
        "--datasets-dir",
        args.datasets_dir,
        "--out",
        str(out),
        "--quiet",
        *[word for setting in SETTINGS for word in ("--set", setting)],
    ]


def _record(out: Path, args: argparse.Namespace, seed: int) -> dict[str, Any]:
    record: dict[str, Any] = json.loads(
        (out / f"{args.model}-cpu-seed{seed}" / "run.json").read_text()
    )
    return record


def _flops_per_update(model: str, batch_size: int, samples: int = 8) -> float:
    """Mean FLOPs of one alone update of ``model`` on batches of real transitions."""
    import numpy as np

    from midas.bench.train import bench_learner, collect_transitions, update_flops

    buffer = collect_transitions()
    rng = np.random.default_rng(0)
    learner = bench_learner(model, seed=0)
    counts = [update_flops(learner, buffer.sample(batch_size, rng)) for _ in range(samples)]
    return float(sum(counts) / len(counts))


def _loop_s(record: dict[str, Any]) -> float:
    return float(record["timing"]["acting_s"] + record["timing"]["updates_s"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--model", choices=("mlp", "deepset", "social-attention", "midas"), default="midas"
    )
    parser.add_argument("--steps", type=int, default=640, help="environment steps per seed")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--datasets-dir", default="datasets")
    parser.add_argument("--json", default=None, metavar="PATH", help="also write the result")
    args = parser.parse_args(argv)
    seeds: list[int] = args.seeds
    with tempfile.TemporaryDirectory() as tmp:
        separate_dir, together_dir = Path(tmp) / "separate", Path(tmp) / "together"
        pairs = [seeds[i : i + 2] for i in range(0, len(seeds), 2)]
        separate_s = 0.0
        separate_runs = []
        for pair in pairs:
            procs = [subprocess.Popen(_command(args, separate_dir, [s], threads=1)) for s in pair]
            if any(p.wait() != 0 for p in procs):
                raise SystemExit("a separate run failed")
            times = [_loop_s(_record(separate_dir, args, s)) for s in pair]
            separate_runs += [{"seed": s, "loop_s": t} for s, t in zip(pair, times, strict=True)]
            separate_s += max(times)
        subprocess.run(_command(args, together_dir, seeds, threads=2), check=True)
        records = [_record(together_dir, args, s) for s in seeds]
        # The members' acting is their own; their updates' time is the group's, shared.
        together_s = sum(r["timing"]["acting_s"] for r in records) + float(
            records[0]["timing"]["updates_s"]
        )
        updates = records[0]["counters"]["updates"]
    import torch

    from midas.bench.train import gemm_peak_gflops

    torch.set_num_threads(2)
    peak = gemm_peak_gflops()
    from midas.learn.config import preset

    gflop = _flops_per_update(args.model, preset("cpu", args.model).batch_size) / 1e9
    total_steps = args.steps * len(seeds)
    separate_rate = total_steps / separate_s
    together_rate = total_steps / together_s
    result = {
        "benchmark": "group_training",
        "cpu": cpu_name(),
        "model": args.model,
        "seeds": seeds,
        "env_steps_per_seed": args.steps,
        "updates_per_seed": updates,
        "separate": {
            "runs": separate_runs,
            "loop_s": separate_s,
            "env_steps_per_s": separate_rate,
            "updates_per_s": updates * len(seeds) / separate_s,
            "gflops_per_s": gflop * updates * len(seeds) / separate_s,
        },
        "together": {
            "loop_s": together_s,
            "env_steps_per_s": together_rate,
            "updates_per_s": updates * len(seeds) / together_s,
            "gflops_per_s": gflop * updates * len(seeds) / together_s,
        },
        "gflop_per_update_alone": gflop,
        "gemm_peak_gflops": peak,
        "ratio": together_rate / separate_rate,
        "aim": AIM,
        "met": together_rate / separate_rate >= AIM,
    }
    text = json.dumps(result, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
