"""The ``midas`` command line: thin wrappers over library functions.

Subcommands:
    simulate        Run generic episodes with a rule-based ego; print outcome rates.
    render          Write a GIF or an HTML replay page of one generic episode.
    datasets build  Build the standard suite of episode data sets from a seed.
    eval            Evaluate a planner on a data set: Table-1 rows, JSON, per-episode records,
                    HTML replay pages (--replay).
    train           Train a Q-network (mlp, deepset, social-attention, midas).
    bench sim       Simulator throughput (JSON with --json), highway-env measured in the same run.
    bench train     Milliseconds per DQN update of each network, plain eager vs ours.
    map show        Draw a map: lane ids and directions, intersections, conflict points.
    map check       Validate a map file, listing every problem; summarize a valid one.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from midas.errors import MidasError
from midas.io import write_atomic
from midas.names import (
    BUILTIN_MAPS,
    DEFAULT_DATASETS_DIR,
    DEVICES,
    INTERSECTION_KINDS,
    MODELS,
    PRESETS,
    RULE_PLANNERS,
    TD_VARIANTS,
    TIE_BREAKS,
)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _setting(text: str) -> tuple[str, Any]:
    """``FIELD=VALUE`` with VALUE in JSON (a bare word that is not JSON is taken as a string)."""
    field, sep, value = text.partition("=")
    if not sep or not field:
        raise argparse.ArgumentTypeError(f"expected FIELD=VALUE, got {text!r}")
    try:
        return field.strip(), json.loads(value)
    except (json.JSONDecodeError, RecursionError):
        return field.strip(), value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 0, got {value}")
    return value


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a probability in [0, 1], got {text!r}"
        ) from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability in [0, 1], got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {value}")
    return value


def _beta(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a driver type in [-1, 1], got {text!r}"
        ) from None
    if not -1.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a driver type in [-1, 1], got {value}")
    return value


def _planner_name(text: str) -> str:
    if text in ("oracle", "car-follower"):
        return text
    for prefix in ("checkpoint:", "pretrained:"):
        if text.startswith(prefix) and len(text) > len(prefix):
            return text
    raise argparse.ArgumentTypeError(
        f"expected oracle, car-follower, checkpoint:PATH or pretrained:MODEL[/SEED], got {text!r}"
    )


def _episode_names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(","))
    if not all(names):
        raise argparse.ArgumentTypeError(
            f"expected comma-separated episode positions or ids, got {text!r}"
        )
    return names


def _model_names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(","))
    bad = [n for n in names if n not in MODELS]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"unknown model(s) {', '.join(bad)}; choose from {', '.join(MODELS)}"
        )
    return names


def _world_counts(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated positive integers, got {text!r}"
        ) from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated positive integers, got {text!r}"
        )
    return values


def _check_output(path: str | None, suffix: str | None = None) -> None:
    """Fail before any work when an output file cannot be written: its directory is missing or
    read-only, the path is a directory or an existing file that cannot be replaced, or (with
    ``suffix``) its extension names another format than the one written."""
    if path is None:
        return
    target = Path(path)
    if not target.resolve().parent.is_dir():
        raise MidasError(f"{path}: directory {target.parent} does not exist")
    if target.is_dir():
        raise MidasError(f"{path}: is a directory; give a file name")
    if target.exists() and not target.is_file():
        raise MidasError(f"{path}: exists and is not a regular file")
    if not os.access(target.resolve().parent, os.W_OK | os.X_OK):
        raise MidasError(f"{path}: directory {target.parent} is not writable")
    if suffix is not None and target.suffix.lower() != suffix:
        raise MidasError(f"{path}: this command writes {suffix} files; name the output *{suffix}")


def _check_output_dir(path: str) -> None:
    """Fail before any work when ``path`` cannot be an output directory (an existing file, or a
    place where it cannot be made or written)."""
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise MidasError(f"{path}: exists and is not a directory")
    existing = target
    while not existing.exists():
        existing = existing.parent
    if not os.access(existing.resolve(), os.W_OK | os.X_OK):
        raise MidasError(f"{path}: {existing} is not writable")


def _network(map_name_or_path: str | None) -> Any:
    from midas.roads.resolve import resolve_map

    return resolve_map(map_name_or_path)


def _cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from midas.evaluate.metrics import summarize
    from midas.evaluate.runner import rollout
    from midas.planners.base import make_planner
    from midas.scenarios.generic import GenericConfig, GenericEpisodes
    from midas.sim.config import SimConfig

    _check_output(args.json)
    network = _network(args.map)
    sim = SimConfig(action_noise=args.action_noise)
    generic = GenericConfig(intersection_kind=args.intersection_kind)
    gen = GenericEpisodes(network, sim, generic)
    rng = np.random.default_rng(args.seed)
    episodes = [gen.draw(rng, args.agents) for _ in range(args.episodes)]
    planner = make_planner(args.ego)
    rec = rollout(network, sim, planner, episodes, num_worlds=args.worlds)
    summary = summarize(rec.outcome, rec.steps, rec.num_agents, rec.bg_collisions)
    summary = {"ego": args.ego, "seed": args.seed, "action_noise": args.action_noise, **summary}
    print(
        f"{args.episodes} generic episodes, ego = {args.ego}, seed = {args.seed}, "
        f"action noise = {args.action_noise}, mean agents = {summary['mean_agents']:.2f}"
    )
    print(
        f"success {summary['success']:.2f}%  collision {summary['collision']:.2f}%  "
        f"timeout {summary['timeout']:.2f}%  time-to-finish {summary['time_to_finish']:.2f} steps"
    )
    print(
        f"background collisions: {summary['background_collisions_per_episode']:.3f} agents per "
        f"episode ({summary['background_collision_agent_pct']:.3f}% of agents)"
    )
    if args.json:
        write_atomic(args.json, (json.dumps(summary, indent=2) + "\n").encode())
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    import numpy as np

    from midas.planners.base import make_planner
    from midas.scenarios.generic import GenericEpisodes
    from midas.sim.config import SimConfig
    from midas.sim.world import OUTCOMES, World
    from midas.viz.render import MAX_FPS, MIN_FPS, Renderer, save_gif

    out = args.out if args.out is not None else f"episode.{args.format}"
    suffix = f".{args.format}"
    given = Path(out).suffix.lower()
    other = {".gif": "gif", ".html": "html"}.get(given)
    if other is not None and given != suffix:
        raise MidasError(
            f"{out}: --format {args.format} writes {suffix} files; name the output *{suffix}, "
            f"or pass --format {other}"
        )
    _check_output(out, suffix)
    if not MIN_FPS <= args.fps <= MAX_FPS:
        raise MidasError(f"--fps must lie in [{MIN_FPS}, {MAX_FPS}], got {args.fps}")
    network = _network(args.map)
    sim = SimConfig(action_noise=args.action_noise)
    spec = GenericEpisodes(network, sim).draw(np.random.default_rng(args.seed), args.agents)
    planner = make_planner(args.ego)
    if args.format == "html":
        from midas.evaluate.replay import generic_replay
        from midas.viz.html import save_replay

        replay = generic_replay(network, sim, planner, spec, args.seed)
        save_replay(out, network, sim, replay, fps=args.fps, follow_ego=args.view == "ego")
        print(f"wrote {out}: {replay.num_steps + 1} frames, outcome {replay.outcome}")
        return 0
    world = World(network, sim, num_worlds=1)
    world.load(0, spec)
    renderer = Renderer(network, sim)
    frames = [renderer.frame(world, 0, view=args.view)]
    while not world.done[0]:
        world.step(planner.act(world), observe=False)
        frames.append(renderer.frame(world, 0, view=args.view))
    save_gif(frames, out, fps=args.fps)
    print(f"wrote {out}: {len(frames)} frames, outcome {OUTCOMES[int(world.state.outcome[0])]}")
    return 0


def _cmd_datasets_build(args: argparse.Namespace) -> int:
    from midas.scenarios.suite import build_suite_datasets, existing_suite, write_suite

    _check_output_dir(args.out)
    network = _network(args.map)
    existing = existing_suite(args.out)
    # An existing suite is refused before any work unless the rebuild is of the same seed and
    # map, and then after it unless it would write the same data sets: nothing is lost.
    origin = (args.seed, network.content_hash())
    if (
        existing is not None
        and not args.force
        and (existing.get("seed"), existing.get("map_hash")) != origin
    ):
        raise MidasError(
            f"{args.out} holds a suite of seed {existing.get('seed')!r}, map "
            f"{existing.get('map')!r}; pass --force to replace it, or choose another --out"
        )
    datasets = build_suite_datasets(network, args.seed)
    if existing is not None and not args.force:
        entries = existing.get("datasets")
        old = {
            name: entry.get("content_hash")
            for name, entry in (entries.items() if isinstance(entries, dict) else ())
            if isinstance(entry, dict)
        }
        changed = sorted(n for n, ds in datasets.items() if old.get(n) != ds.content_hash())
        if changed:
            raise MidasError(
                f"{args.out} holds a suite of seed {args.seed} whose data sets differ from this "
                f"build's ({', '.join(changed)}; another release made them); pass --force to "
                "replace it, or choose another --out"
            )
    manifest = write_suite(args.out, datasets, args.seed, network)
    print(f"wrote the suite (seed {args.seed}) to {args.out}:")
    for name, entry in manifest["datasets"].items():
        kinds = ", ".join(f"{n} {k}" for k, n in entry["kinds"].items())
        print(
            f"  {name:18s} {entry['episodes']:5d} episodes ({kinds})  {entry['content_hash'][:12]}"
        )
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from midas.evaluate.evaluation import EvalOptions, evaluate
    from midas.scenarios.suite import load_suite_dataset
    from midas.sim.config import SimConfig

    _check_output(args.json)
    _check_output(args.records)
    replay_flags = [
        flag
        for flag, value in (
            ("--replay-episodes", args.replay_episodes),
            ("--replay-count", args.replay_count),
            ("--replay-trial", args.replay_trial),
        )
        if value is not None
    ]
    if args.replay is None and replay_flags:
        raise MidasError(f"{', '.join(replay_flags)}: give --replay DIR too (where to write)")
    if args.replay is not None:
        _check_output_dir(args.replay)
        if (args.replay_trial or 0) >= args.trials:
            raise MidasError(
                f"--replay-trial {args.replay_trial}: the evaluation runs trials 0–"
                f"{args.trials - 1} (--trials {args.trials})"
            )
    network = _network(args.map)
    sim = SimConfig()
    dataset = load_suite_dataset(args.dataset, network, args.datasets_dir, sim)
    dataset = dataset.with_tie_break(args.tie_break)
    replayed: list[int] = []
    if args.replay is not None:
        from midas.evaluate.replay import select_episodes

        replayed = select_episodes(dataset, args.replay_episodes, args.replay_count)
    options = EvalOptions(
        trials=args.trials,
        action_noise=args.action_noise,
        ego_beta=args.ego_beta,
        epsilon=args.epsilon,
        num_worlds=args.worlds,
    )
    planner = _planner(args.planner, sim, args.device)
    evaluation = evaluate(network, sim, planner, dataset, options)
    result = {**evaluation.result(), "tie_break": args.tie_break}
    print(
        f"{result['planner']} on {result['dataset']} ({result['episodes']} episodes, "
        f"{result['trials']} trials, action noise {result['action_noise']}, "
        f"tie-break {result['tie_break']}, "
        f"hash {result['dataset_hash'][:12]})"
    )
    header = f"{'':16s} {'time-to-finish':>16s} {'collision %':>14s} {'timeout %':>14s} {'success %':>14s}"
    print(header)

    def row(label: str, m: dict[str, Any]) -> str:
        cells = [
            f"{m[k]['mean']:7.2f} ± {m[k]['std']:5.2f}"
            for k in ("time_to_finish", "collision", "timeout", "success")
        ]
        return f"{label:16s} " + " ".join(f"{c:>14s}" for c in cells)

    print(row("all", result))
    for kind, m in result["by_intersection"].items():
        print(row(kind, m))
    if args.json:
        write_atomic(args.json, (json.dumps(result, indent=2) + "\n").encode())
    if args.records:
        evaluation.save_records(args.records)
    if args.replay is not None:
        _write_replays(args.replay, network, sim, planner, dataset, replayed, options, args)
    return 0


def _write_replays(
    directory: str,
    network: Any,
    sim: Any,
    planner: Any,
    dataset: Any,
    indices: list[int],
    options: Any,
    args: argparse.Namespace,
) -> None:
    """``eval --replay``: one HTML replay page per chosen episode, and an index page."""
    from midas.evaluate.evaluation import eval_config
    from midas.evaluate.replay import dataset_replays
    from midas.viz.html import page_name, save_replay, save_replay_index

    trial = args.replay_trial or 0
    replays = dataset_replays(network, sim, planner, dataset, indices, options, trial)
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    config = eval_config(sim, options)
    suffix = f"-trial{trial}" if trial else ""
    pages = []
    for k, replay in zip(indices, replays, strict=True):
        name = page_name(dataset.episodes[k].id, suffix)
        save_replay(out / name, network, config, replay)
        pages.append((name, replay))
    index = save_replay_index(out, f"{planner.name} on {dataset.name}: replays", pages)
    print(f"wrote {len(pages)} replay page(s) to {out} ({index.name} lists them)")


def _planner(name: str, sim: Any, device: str = "cpu") -> Any:
    """A planner by name (:func:`midas.learn.pretrained.planner_by_name`); rule-based ones
    without importing torch."""
    if name.startswith(("checkpoint:", "pretrained:")):
        from midas.learn.pretrained import planner_by_name

        return planner_by_name(name, sim, device=device)
    from midas.planners.base import make_planner

    return make_planner(name)


def _cmd_train(args: argparse.Namespace) -> int:
    from midas.learn.config import preset
    from midas.learn.group import TrainerGroup, check_group
    from midas.learn.trainer import Trainer

    seeds = [args.seed] if args.seeds is None else args.seeds
    if args.seeds is not None and args.name is not None:
        raise MidasError("--name names one run; with --seeds every run is named MODEL-PRESET-seedS")
    variant = "" if args.variant == "twin" else f"-{args.variant}"
    configs, run_dirs = [], []
    for seed in seeds:
        config = preset(args.preset, args.model, seed=seed, variant=args.variant)
        if args.steps is not None:
            config = dataclasses.replace(config, total_steps=args.steps)
        if args.threads is not None:
            config = dataclasses.replace(config, threads=args.threads)
        if args.compile:
            config = dataclasses.replace(config, compile=True)
        if args.set:
            config = config.with_settings(dict(args.set))
        name = args.name or f"{args.model}-{args.preset}{variant}-seed{seed}"
        if Path(name).name != name or name in ("", ".", "..") or name.startswith("."):
            raise MidasError(
                f"--name {name!r}: a run name is one directory name inside --out (no '/', "
                "no leading '.')"
            )
        _check_output_dir(args.out)
        run_dir = Path(args.out) / name
        if not args.resume and (run_dir / "last.pt").exists():
            raise MidasError(
                f"{run_dir} already holds a run; pass --resume to continue it or --name"
            )
        configs.append(config)
        run_dirs.append(run_dir)
    if args.seeds is not None:
        check_group(configs)  # before any run directory is made
    network = _network(args.map)
    trainers = [
        Trainer(
            config,
            run_dir,
            network=network,
            datasets_dir=args.datasets_dir,
            device=args.device,
            resume=args.resume,
            progress=not args.quiet and args.seeds is None,
        )
        for config, run_dir in zip(configs, run_dirs, strict=True)
    ]
    if args.seeds is None:
        records = [trainers[0].train()]
    else:
        records = TrainerGroup(trainers, progress=not args.quiet).train()
    for record, run_dir in zip(records, run_dirs, strict=True):
        best = record["best_validation"]
        timing = record["timing"]
        print(
            f"{run_dir.name}: {record['counters']['env_steps']} steps, "
            f"{record['counters']['updates']} updates ({timing['updates_per_s']:.1f}/s; acting "
            f"{100 * timing['acting_fraction']:.0f}% / updates "
            f"{100 * timing['updates_fraction']:.0f}% of the time); best validation: success "
            f"{best['success']:.1f}%, collision {best['collision']:.1f}%, timeout "
            f"{best['timeout']:.1f}% at step {int(best['env_steps'])}; checkpoints in {run_dir}"
        )
    return 0


def _cmd_policies_list(args: argparse.Namespace) -> int:
    from midas.learn.pretrained import list_policies

    cards = list_policies()
    if not cards:
        print("no pretrained policies are shipped with this installation")
        return 0
    width = max(len(f"pretrained:{c['model']}/{c['seed']}") for c in cards)
    print(f"{'policy':{width}s} {'steps':>6s}  success / collision / timeout (%), 1 trial, noise 0")
    print(f"{'':{width}s} {'':6s}  {'validation':>20s}  {'test':>20s}  {'test-interaction':>20s}")
    for c in cards:
        cells = []
        for name in ("validation", "test", "test-interaction"):
            row = c["scores"].get(f"{name}@0.0")
            cells.append(
                "n/a".rjust(20)
                if row is None
                else f"{row['success']:6.1f} /{row['collision']:5.1f} /{row['timeout']:5.1f}"
            )
        name = f"pretrained:{c['model']}/{c['seed']}"
        print(f"{name:{width}s} {c['best_env_steps']:>6d}  " + "  ".join(cells))
    return 0


def _cmd_policies_export(args: argparse.Namespace) -> int:
    from midas.learn.pretrained import POLICY_DIR, export_policy

    out = Path(args.out) if args.out else POLICY_DIR
    for run in args.runs:
        card = export_policy(run, datasets_dir=args.datasets_dir, directory=out)
        test = card["scores"]["test@0.0"]
        print(
            f"{run} → {out}/{card['model']}-seed{card['seed']}: test success {test['success']:.1f}%, "
            f"collision {test['collision']:.1f}%, timeout {test['timeout']:.1f}%"
        )
    return 0


def _cmd_policies_table(args: argparse.Namespace) -> int:
    from midas.learn.pretrained import POLICY_DIR, list_policies, results_table

    print(results_table(list_policies(args.dir or POLICY_DIR)))
    return 0


def _cmd_plot_curves(args: argparse.Namespace) -> int:
    from midas.viz.curves import plot_curves

    for path in plot_curves(args.runs, args.out):
        print(f"wrote {path}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from midas.reproduce.command import reproduce

    out, report = reproduce(
        args.out,
        policies=args.policies,
        budget=args.budget,
        datasets_dir=args.datasets_dir,
        map_path=args.map,
        workers=args.workers,
        backend="ray" if args.ray or args.ray_address else "local",
        ray_address=args.ray_address,
        progress=not args.quiet,
        argv=args.argv,
    )
    print(
        f"wrote {out / 'index.html'}: {len(report.results)} jobs "
        f"({len(report.cached)} from the cache), {len(report.failures)} failed"
    )
    for name, failure in report.failures.items():
        print(f"  failed after {failure.tries} tries: {name}: {failure.error}", file=sys.stderr)
    return 1 if report.failures else 0


def _cmd_bench_sim(args: argparse.Namespace) -> int:
    from midas.bench.sim import run_sim_benchmark

    result = run_sim_benchmark(
        worlds=args.worlds,
        seconds=args.seconds,
        seed=args.seed,
        peer_seconds=args.peer_seconds,
        multi_agent=args.multi_agent,
    )
    if args.json:
        print(json.dumps(result))
        return 0
    for r in result["results"]:
        print(
            f"B = {r['worlds']:4d} × {r['agents']} agents: {r['agent_steps_per_s']:>12,.0f} "
            f"agent-steps/s  ({r['world_steps_per_s']:,.0f} world-steps/s)"
        )
    g = result["gym_env"]
    print(f"Gymnasium env (1 world): {g['env_steps_per_s']:,.0f} steps/s")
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

    result = run_train_benchmark(
        models=args.models,
        batch=args.batch,
        repeats=args.repeats,
        compile_=not args.no_compile,
        threads=args.threads,
    )
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"fp32 GEMM peak: {result['gemm_peak_gflops']:.1f} GFLOP/s ({result['threads']} threads)")
    for r in result["results"]:
        ms = "failed" if r["ms_per_update"] is None else f"{r['ms_per_update']:8.2f} ms/update"
        rate = "" if r["gflops_per_s"] is None else f"{r['gflops_per_s']:6.1f} GFLOP/s"
        print(f"{r['model']:17s} {r['variant']:10s} {ms}  {rate}  {r.get('note', '')}")
    return 0


def _cmd_map_show(args: argparse.Namespace) -> int:
    from midas.viz.mapview import save_map_png

    _check_output(args.out, ".png")  # before any work, when given
    network = _network(args.map)
    out = args.out
    if out is None:
        out = f"{network.name}.png"
        _check_output(out, ".png")
    width, height = save_map_png(network, out, args.width)
    print(f"wrote {out}: {network.name}, {width} × {height} px")
    return 0


def _cmd_map_check(args: argparse.Namespace) -> int:
    from midas.roads.resolve import check_map
    from midas.scenarios.interaction import conflict_sites

    check = check_map(args.map)
    network = check.network
    if network is None:
        count = len(check.problems)
        print(f"{check.source}: {count} problem{'s' * (count != 1)}")
        for problem in check.problems:
            print(f"  - {problem}")
        return 1
    kinds: list[str] = [it.kind for it in network.intersections]
    points: list[str] = [cp.kind for cp in network.conflict_points]
    sites = conflict_sites(network)
    arcs = sum(not lane.is_straight for lane in network.lanes)
    print(f"ok: {args.map}: map {network.name!r}, content hash {network.content_hash()[:12]}")
    print(f"  lanes: {len(network.lanes)} ({len(network.lanes) - arcs} straight, {arcs} arcs)")
    print(
        f"  intersections: {len(kinds)} ("
        + ", ".join(f"{kinds.count(k)} {k}" for k in INTERSECTION_KINDS)
        + ")"
    )
    print(
        f"  conflict points: {len(points)} ({points.count('cross')} cross, "
        f"{points.count('merge')} merge)"
    )
    three = sum(len(site.lanes) == 3 for site in sites)
    print(f"  interaction sites: {len(sites)} ({three} with three lanes)")
    if not sites:
        print(
            "  note: no interaction site (lanes of one T-intersection or roundabout that cross or "
            "merge): `midas datasets build` cannot build the suite's interaction episodes here"
        )
    elif not three:
        print(
            "  note: no three-lane site: `midas datasets build` cannot build the suite's "
            "setting-3 interaction episodes here"
        )
    return 0


def _map_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--map",
        default=None,
        metavar="NAME|FILE",
        help=f"a built-in map ({', '.join(BUILTIN_MAPS)}) or a map file (default: neighborhood)",
    )


def _datasets_dir_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--datasets-dir",
        default=DEFAULT_DATASETS_DIR,
        help=f"where `midas datasets build` wrote the suite (default: {DEFAULT_DATASETS_DIR})",
    )


def _device_option(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--device", choices=DEVICES, default="cpu", help=f"{what} (default: cpu)")


def build_parser() -> argparse.ArgumentParser:
    """The ``midas`` argument parser."""
    parser = argparse.ArgumentParser(prog="midas", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    def rules(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--ego",
            choices=RULE_PLANNERS,
            default="oracle",
            help="planner driving the ego (default: oracle)",
        )
        p.add_argument("--seed", type=_non_negative_int, default=0, help="root seed (default: 0)")
        p.add_argument(
            "--agents",
            type=_non_negative_int,
            default=None,
            help="agents per episode, 0–25 (default: uniform in 0–25)",
        )
        p.add_argument(
            "--action-noise",
            type=_probability,
            default=0.0,
            help="probability that an agent's action is flipped each step (default: 0)",
        )
        _map_option(p)

    p = sub.add_parser("simulate", help="run generic episodes with a rule-based ego")
    rules(p)
    p.add_argument(
        "--episodes", type=_positive_int, default=1000, help="episodes to run (default: 1000)"
    )
    p.add_argument(
        "--worlds",
        type=_positive_int,
        default=256,
        help="worlds stepped at once (default: 256); results do not depend on it",
    )
    p.add_argument(
        "--intersection-kind",
        choices=INTERSECTION_KINDS,
        default=None,
        help="only episodes whose ego crosses this kind of intersection",
    )
    p.add_argument("--json", default=None, metavar="PATH", help="also write the summary as JSON")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser(
        "render", help="write a GIF or an HTML replay page (--format html) of one generic episode"
    )
    rules(p)
    p.add_argument(
        "--format",
        choices=("gif", "html"),
        default="gif",
        help="gif (default) or html: a self-contained page to play, pause, step and scrub",
    )
    p.add_argument(
        "--out",
        default=None,
        help="file to write, its suffix the format's (default: episode.gif or episode.html)",
    )
    p.add_argument(
        "--fps",
        type=_positive_float,
        default=10.0,
        help="frames per second of the GIF, or of the page at speed 1× (default: 10)",
    )
    p.add_argument(
        "--view",
        choices=("map", "ego"),
        default="map",
        help="whole map or a window around the ego; in a page, the view it opens in (default: map)",
    )
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("datasets", help="the standard suite of episode data sets")
    ds = p.add_subparsers(dest="datasets", required=True)
    b = ds.add_parser("build", help="build the suite reproducibly from a seed")
    b.add_argument("--seed", type=_non_negative_int, default=0, help="root seed (default: 0)")
    b.add_argument(
        "--out", default=DEFAULT_DATASETS_DIR, help="output directory (default: datasets)"
    )
    b.add_argument(
        "--force",
        action="store_true",
        help="replace a suite already in --out (without it, only an identical rebuild may)",
    )
    _map_option(b)
    b.set_defaults(func=_cmd_datasets_build)

    p = sub.add_parser("eval", help="evaluate a planner on a data set (Table-1 rows)")
    p.add_argument(
        "--planner",
        type=_planner_name,
        required=True,
        help="oracle, car-follower, checkpoint:PATH (a trained policy), or pretrained:MODEL[/SEED] "
        "(a shipped one: `midas policies list`)",
    )
    _device_option(p, "device of a checkpoint's network")
    p.add_argument(
        "--dataset",
        required=True,
        help="suite name (test, test-interaction, validation, train-collision, "
        "train-interaction) or a data-set file",
    )
    _datasets_dir_option(p)
    p.add_argument("--trials", type=_positive_int, default=4, help="trials (default: 4)")
    p.add_argument(
        "--action-noise",
        type=_probability,
        default=0.0,
        help="probability that an agent's action is flipped each step (default: 0)",
    )
    p.add_argument(
        "--ego-beta", type=_beta, default=None, help="override the ego's driver type β in [−1, 1]"
    )
    p.add_argument(
        "--epsilon",
        type=_probability,
        default=0.0,
        help="the ego's exploration probability (default: 0)",
    )
    p.add_argument("--worlds", type=_positive_int, default=256, help="worlds stepped at once")
    p.add_argument(
        "--tie-break",
        choices=TIE_BREAKS,
        default="uniform",
        help="ego-agent ties: uniform (the ego's rank drawn among the agents', the default) or "
        "original (the authors' rule: the ego nearly always has priority)",
    )
    _map_option(p)
    p.add_argument("--json", default=None, metavar="PATH", help="write the result as JSON")
    p.add_argument(
        "--records", default=None, metavar="PATH", help="write the per-episode records as CSV"
    )
    p.add_argument(
        "--replay",
        default=None,
        metavar="DIR",
        help="also write an HTML replay page of chosen episodes (--replay-episodes or "
        "--replay-count; default: the first) into DIR, with an index.html",
    )
    chosen = p.add_mutually_exclusive_group()
    chosen.add_argument(
        "--replay-episodes",
        type=_episode_names,
        default=None,
        metavar="LIST",
        help="comma-separated episodes to replay, each by its position in the data set (from "
        "0) or its id, e.g. 0,5,7",
    )
    chosen.add_argument(
        "--replay-count",
        type=_positive_int,
        default=None,
        metavar="N",
        help="replay the data set's first N episodes",
    )
    p.add_argument(
        "--replay-trial",
        type=_non_negative_int,
        default=None,
        metavar="T",
        help="the trial replayed (default: 0), as the evaluation ran it",
    )
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("train", help="train a Q-network with the paper's twin double DQN")
    p.add_argument("--model", choices=MODELS, required=True)
    p.add_argument("--seed", type=_non_negative_int, default=0, help="root seed (default: 0)")
    p.add_argument(
        "--seeds",
        type=_non_negative_int,
        nargs="+",
        default=None,
        metavar="SEED",
        help="train these seeds together in one process, their updates vectorized (one run "
        "directory each; needs --set update_schedule=steps); instead of --seed",
    )
    p.add_argument(
        "--preset",
        choices=PRESETS,
        default="cpu",
        help="budget and hyper-parameters (default: cpu)",
    )
    p.add_argument(
        "--steps", type=_positive_int, default=None, help="override the preset's environment steps"
    )
    p.add_argument(
        "--variant",
        choices=TD_VARIANTS,
        default="twin",
        help="TD target: twin (the paper's eq. 6), double, clipped or dqn (default: twin)",
    )
    p.add_argument("--out", default="runs", help="parent of the run directory (default: runs)")
    p.add_argument("--name", default=None, help="run name (default: MODEL-PRESET-seedS)")
    p.add_argument("--resume", action="store_true", help="continue the run from its last.pt")
    _device_option(p, "torch device")
    _datasets_dir_option(p)
    _map_option(p)
    p.add_argument(
        "--threads", type=_positive_int, default=None, help="torch threads (default: the preset's)"
    )
    p.add_argument(
        "--compile",
        action="store_true",
        help="torch.compile the forwards on s' (no gradient): faster updates after a compile",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        type=_setting,
        metavar="FIELD=VALUE",
        help="override one training setting of the preset (a TrainConfig field; VALUE in JSON, "
        "e.g. --set n_step=3 --set consistent_bellman=true); repeatable",
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("policies", help="the pretrained policies shipped with the package")
    pol = p.add_subparsers(dest="policies", required=True)
    q = pol.add_parser("list", help="the shipped policies and their scores")
    q.set_defaults(func=_cmd_policies_list)
    q = pol.add_parser(
        "export", help="evaluate training runs' best policies and write them as shipped policies"
    )
    q.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run directories of `midas train`")
    q.add_argument(
        "--out", default=None, help="where to write (default: the package's policy directory)"
    )
    _datasets_dir_option(q)
    q.set_defaults(func=_cmd_policies_export)
    q = pol.add_parser("table", help="the Markdown table of the shipped policies' scores")
    q.add_argument("--dir", default=None, help="policy directory (default: the package's)")
    q.set_defaults(func=_cmd_policies_table)

    p = sub.add_parser("plot", help="figures from training runs")
    plot = p.add_subparsers(dest="plot", required=True)
    q = plot.add_parser(
        "curves", help="validation rates and training return against steps, mean ± std over seeds"
    )
    q.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run directories of `midas train`")
    q.add_argument(
        "--out", default="curves", help="output path without suffix: writes .png and .svg"
    )
    q.set_defaults(func=_cmd_plot_curves)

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
        default="pretrained",
        metavar="pretrained|RUNS_DIR",
        help="the shipped policies (default) or a directory of `midas train` runs",
    )
    p.add_argument("--out", default="results", help="report directory (default: results)")
    _datasets_dir_option(p)
    _map_option(p)
    p.add_argument(
        "--workers",
        type=_non_negative_int,
        default=None,
        help="local processes (default: one per core; 0: in this process)",
    )
    p.add_argument("--ray", action="store_true", help="run the jobs as Ray tasks (local Ray)")
    p.add_argument(
        "--ray-address", default=None, metavar="ADDR", help="run them on this Ray cluster"
    )
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("bench", help="throughput benchmarks")
    bench = p.add_subparsers(dest="bench", required=True)
    b = bench.add_parser("sim", help="simulator throughput against highway-env")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument(
        "--worlds",
        type=_world_counts,
        default=(1, 64, 256),
        help="comma-separated batch sizes (default: 1,64,256)",
    )
    b.add_argument(
        "--seconds",
        type=_positive_float,
        default=3.0,
        help="seconds measured per configuration (default: 3)",
    )
    b.add_argument(
        "--peer-seconds",
        type=_positive_float,
        default=10.0,
        help="seconds of highway-env measurement (default: 10)",
    )
    b.add_argument("--seed", type=_non_negative_int, default=0, help="seed of the episode pool")
    b.add_argument(
        "--multi-agent",
        action="store_true",
        help="also measure the PettingZoo env, every vehicle an agent (needs the multi extra)",
    )
    b.set_defaults(func=_cmd_bench_sim)
    b = bench.add_parser("train", help="ms per DQN update: plain eager vs ours, against GEMM peak")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument(
        "--models",
        type=_model_names,
        default=MODELS,
        help="comma-separated models (default: all four)",
    )
    b.add_argument("--batch", type=_positive_int, default=128, help="batch size (default: 128)")
    b.add_argument("--repeats", type=_positive_int, default=10, help="timed updates (default: 10)")
    b.add_argument("--threads", type=_positive_int, default=None, help="torch threads")
    b.add_argument("--no-compile", action="store_true", help="skip the torch.compile variant")
    b.set_defaults(func=_cmd_bench_train)

    p = sub.add_parser("map", help="road maps: draw one, check one")
    maps = p.add_subparsers(dest="map_command", required=True)
    q = maps.add_parser(
        "show", help="draw a map: lane ids and directions, intersections, conflict points"
    )
    q.add_argument("map", metavar="NAME|FILE", help="a built-in map or a map file")
    q.add_argument("--out", default=None, help="PNG to write (default: <map name>.png)")
    q.add_argument(
        "--width", type=_positive_int, default=2400, help="image width, pixels (default: 2400)"
    )
    q.set_defaults(func=_cmd_map_show)
    q = maps.add_parser(
        "check", help="validate a map, listing every problem (exit status 1 if there is any)"
    )
    q.add_argument("map", metavar="NAME|FILE", help="a built-in map or a map file")
    q.set_defaults(func=_cmd_map_check)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``midas`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # recorded by reports
    try:
        code: int = args.func(args)
    except MidasError as exc:
        print(f"midas {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return code


if __name__ == "__main__":
    raise SystemExit(main())
