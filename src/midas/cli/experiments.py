"""Experiments: ``reproduce`` the paper's section 4, ``bench`` the simulator and the learning
update."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from midas.cli import common
from midas.cli.options import (
    STDOUT,
    bench_repeats,
    bench_seconds,
    datasets_dir_option,
    force_option,
    json_option,
    map_option,
    model_names,
    non_negative_int,
    positive_int,
    quiet_option,
    seed_option,
    threads_option,
    world_counts,
)
from midas.errors import MidasError
from midas.names import CLAIM_VERDICTS, JOB_BACKENDS, MODELS, PRESETS, REPRODUCE_SPLITS


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "reproduce", help="the paper's section 4: every experiment, table and figure"
    )
    p.add_argument(
        "--budget",
        choices=PRESETS,
        default=None,
        help="train the policies first with this preset (default: use --policies)",
    )
    p.add_argument(
        "--policies",
        nargs="+",
        default=None,
        metavar="POLICY",
        help="one or more of: pretrained (the shipped policies; the default), a directory of "
        "`midas train` runs, a policy made outside the package (sb3:PATH, python:MODULE:NAME "
        "or checkpoint:PATH, each optionally =LABEL; the label defaults to the file's stem), "
        "which joins the experiments as one more planner",
    )
    p.add_argument("--out", default="results", help="report directory (default: %(default)s)")
    p.add_argument(
        "--on",
        choices=REPRODUCE_SPLITS,
        default="test",
        help="the test sets (the paper's experiments, default) or their validation twins "
        "(the validation set and influence episodes of their own seed: where to choose)",
    )
    datasets_dir_option(p)
    map_option(p)
    p.add_argument(
        "--workers",
        type=non_negative_int,
        default=None,
        help="local processes (implies --backend local; default: one per core; 0: this process)",
    )
    p.add_argument(
        "--backend",
        choices=JOB_BACKENDS,
        default="auto",
        help="where the jobs run: Ray tasks (a local instance sized to the machine) or a local "
        "process pool; auto (default): Ray when installed, else the pool",
    )
    p.add_argument(
        "--ray-address", default=None, metavar="ADDR", help="run the jobs on this Ray cluster"
    )
    quiet_option(p, "no progress display")
    force_option(p, "the files of an --out directory that holds no report")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser(
        "compile",
        help="compile the simulator's kernels into Numba's cache (make setup runs it), so that "
        "the first env step of a new process does not wait for them",
    )
    p.set_defaults(func=_cmd_compile)

    p = sub.add_parser("bench", help="throughput benchmarks")
    bench = p.add_subparsers(dest="bench", required=True)
    b = bench.add_parser("sim", help="simulator throughput against highway-env")
    json_option(b, "the measurements")
    b.add_argument(
        "--worlds",
        type=world_counts,
        default=(1, 64, 256),
        help="comma-separated batch sizes (default: 1,64,256)",
    )
    b.add_argument(
        "--seconds",
        type=bench_seconds,
        default=3.0,
        help="seconds measured per configuration (default: 3)",
    )
    b.add_argument(
        "--peer-seconds",
        type=bench_seconds,
        default=10.0,
        help="seconds of highway-env measurement (default: 10)",
    )
    seed_option(b, "seed of the episode pool")
    b.add_argument(
        "--multi-agent",
        action="store_true",
        help="also measure the PettingZoo env, every vehicle an agent (needs the multi extra)",
    )
    force_option(b, "an existing --json file")
    b.set_defaults(func=_cmd_bench_sim)
    b = bench.add_parser("train", help="ms per DQN update: plain eager vs ours, against GEMM peak")
    json_option(b, "the measurements")
    b.add_argument(
        "--models",
        type=model_names,
        default=MODELS,
        help=f"comma-separated models (default: all: {','.join(MODELS)})",
    )
    b.add_argument(
        "--batch", type=positive_int, default=128, help="batch size (default: %(default)s)"
    )
    b.add_argument(
        "--repeats", type=bench_repeats, default=10, help="timed updates (default: %(default)s)"
    )
    threads_option(b, "torch threads")
    b.add_argument("--no-compile", action="store_true", help="skip the torch.compile variant")
    force_option(b, "an existing --json file")
    b.set_defaults(func=_cmd_bench_train)


def _claims_count(results: Path) -> str:
    """How many of the report's claims hold, do not hold, are not resolved ("" without any)."""
    try:
        rows = json.loads(results.read_text())["results"].get("claims") or []
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return ""
    if not rows:
        return ""
    counts = {v: sum(r.get("verdict") == v for r in rows) for v in CLAIM_VERDICTS}
    return ", ".join(f"{n} {v}" for v, n in counts.items())


def _refuse_foreign_directory(out: Path) -> None:
    """A report replaces the files of its directory (index.html, results.json, the tables and
    figures): an existing directory that holds files but neither a report's ``results.json``
    nor its job cache (``cache/``, a run cut off before its report) is not one this command
    wrote, and is refused before any work."""
    from midas.io import read_input
    from midas.reproduce.docs import results_problem

    visible = [p for p in out.iterdir() if not p.name.startswith(".")] if out.is_dir() else []
    if not visible or (out / "cache").is_dir():  # new, empty (a .gitkeep aside), or a report's
        return
    try:
        record = json.loads(read_input(out / "results.json", "results file"))
        if results_problem(record) is None:
            return
    except (MidasError, ValueError, RecursionError):
        pass
    raise MidasError(
        f"--out {out}: holds files but no report of `midas reproduce` (no results.json of one, "
        "no cache/); the report would replace its files: pass --force to, or choose another --out"
    )


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from midas.reproduce.command import reproduce
    from midas.reproduce.jobs import check_ray_address

    common.check_output_dir(args.out)
    if not args.force:
        _refuse_foreign_directory(Path(args.out))
    check_ray_address(args.ray_address)  # before any work (Ray's own retries take minutes)
    out, report = reproduce(
        args.out,
        policies=args.policies,
        budget=args.budget,
        datasets_dir=args.datasets_dir,
        map_path=args.map,
        workers=args.workers,
        backend=args.backend,
        ray_address=args.ray_address,
        progress=not args.quiet,
        on=args.on,
        argv=args.argv,
    )
    print(
        f"wrote {out / 'index.html'}: {len(report.results)} jobs "
        f"({len(report.cached)} from the cache), {len(report.failures)} failed"
    )
    verdicts = _claims_count(out / "results.json")
    if verdicts:
        print(f"the paper's claims ({out / 'claims.md'}): {verdicts}")
    for name in report.rejected:
        print(
            f"  cache entry failed its checksum, set aside and run again: {name}", file=sys.stderr
        )
    for name, failure in report.failures.items():
        print(f"  failed after {failure.tries} tries: {name}: {failure.error}", file=sys.stderr)
    return 1 if report.failures else 0


def _cmd_compile(args: argparse.Namespace) -> int:
    import os

    from midas.envs.warm import compile_kernels

    seconds = compile_kernels()
    print(f"kernels compiled or loaded in {seconds:.1f} s; cache: {os.environ['NUMBA_CACHE_DIR']}")
    return 0


def _cmd_bench_sim(args: argparse.Namespace) -> int:
    from midas.bench.sim import run_sim_benchmark

    common.check_output(args.json, ".json", args.outputs)
    result = run_sim_benchmark(
        worlds=args.worlds,
        seconds=args.seconds,
        seed=args.seed,
        peer_seconds=args.peer_seconds,
        multi_agent=args.multi_agent,
    )
    common.emit_json(args.json, result)
    if args.json == STDOUT:
        return 0
    for r in result["results"]:
        print(
            f"B = {r['worlds']:4d} × {r['agents']} agents: {r['agent_steps_per_s']:>12,.0f} "
            f"agent-steps/s  ({r['world_steps_per_s']:,.0f} world-steps/s)"
        )
    g = result["gym_env"]
    print(f"Gymnasium env (1 world): {g['env_steps_per_s']:,.0f} steps/s")
    v = result["vector_env"]
    print(
        f"Gymnasium vector env ({v['envs']} envs): {v['env_steps_per_s']:,.0f} env-steps/s, "
        f"{100 * v['share_of_world']:.0f} % of the world's"
    )
    v = result["sb3_vec_env"]
    if v is not None:
        print(
            f"SB3 VecEnv ({v['envs']} envs): {v['env_steps_per_s']:,.0f} env-steps/s, "
            f"{100 * v['share_of_world']:.0f} % of the world's"
        )
    if "multi_agent_env" in result:
        m = result["multi_agent_env"]
        print(
            f"PettingZoo env (every vehicle external): {m['agent_steps_per_s']:,.0f} agent-steps/s "
            f"({m['agents_per_step']:.1f} agents per step)"
        )
    peer = result["highway_env"]
    if peer is None:
        print("highway-env not installed (pip install 'midas[peers]') — no peer comparison")
    else:
        print(
            f"highway-env intersection-v0: {peer['env_steps_per_s']:.1f} steps/s, "
            f"{peer['vehicle_seconds_per_s']:.1f} vehicle-s/s; ours "
            f"{result['speedup_vs_highway_env']['batched']:,.0f}× (batched), "
            f"{result['speedup_vs_highway_env']['gym_env']:,.0f}× (one Gymnasium env)"
        )
    return 0


def _cmd_bench_train(args: argparse.Namespace) -> int:
    from midas.bench.train import run_train_benchmark

    common.check_output(args.json, ".json", args.outputs)
    result = run_train_benchmark(
        models=args.models,
        batch=args.batch,
        repeats=args.repeats,
        compile_=not args.no_compile,
        threads=args.threads,
    )
    common.emit_json(args.json, result)
    if args.json == STDOUT:
        return 0
    print(f"fp32 GEMM peak: {result['gemm_peak_gflops']:.1f} GFLOP/s ({result['threads']} threads)")
    for r in result["results"]:
        ms = "failed" if r["ms_per_update"] is None else f"{r['ms_per_update']:8.2f} ms/update"
        rate = "" if r["gflops_per_s"] is None else f"{r['gflops_per_s']:6.1f} GFLOP/s"
        print(f"{r['model']:17s} {r['variant']:10s} {ms}  {rate}  {r.get('note', '')}")
    return 0
