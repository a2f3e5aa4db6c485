"""Episodes: ``simulate`` and ``render`` generic episodes with a rule-based ego, ``datasets
build`` the standard suite, ``eval`` a planner on a data set."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from midas.cli import common
from midas.cli.fleet import fleet_evaluation
from midas.cli.options import (
    STDOUT,
    action_noise_option,
    datasets_dir_option,
    device_option,
    driver_type,
    episode_names,
    fleet_vehicles,
    force_option,
    generic_episode_options,
    json_option,
    map_option,
    non_negative_int,
    planner_name,
    positive_float,
    positive_int,
    probability,
    quiet_option,
    seed_option,
    threads_option,
    worlds_option,
)
from midas.cli.replays import check_replay_flags, claim_replays, write_replays
from midas.errors import MidasError
from midas.names import (
    DEFAULT_DATASETS_DIR,
    INTERSECTION_KINDS,
    RULE_PLANNERS,
    SUITE_NAMES,
    TIE_BREAKS,
)
from midas.reproduce.policies import named_planner


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("simulate", help="run generic episodes with a rule-based ego")
    generic_episode_options(p)
    p.add_argument(
        "--episodes",
        type=positive_int,
        default=1000,
        help="episodes to run (default: %(default)s)",
    )
    worlds_option(p)
    p.add_argument(
        "--intersection-kind",
        choices=INTERSECTION_KINDS,
        default=None,
        help="only episodes whose ego crosses this kind of intersection",
    )
    json_option(p, "the summary")
    quiet_option(p, "no progress bar")
    force_option(p, "an existing --json file")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser(
        "render", help="write a GIF or an HTML replay page (--format html) of one generic episode"
    )
    generic_episode_options(p)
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
        type=positive_float,
        default=10.0,
        help="frames per second of the GIF, or of the page at speed 1× (default: 10)",
    )
    p.add_argument(
        "--view",
        choices=("map", "ego"),
        default="map",
        help="whole map or a window around the ego; in a page, the view it opens in "
        "(default: %(default)s)",
    )
    force_option(p, "an existing --out file")
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("datasets", help="the standard suite of episode data sets")
    ds = p.add_subparsers(dest="datasets", required=True)
    b = ds.add_parser("build", help="build the suite reproducibly from a seed")
    seed_option(b)
    b.add_argument(
        "--out", default=DEFAULT_DATASETS_DIR, help="output directory (default: %(default)s)"
    )
    b.add_argument(
        "--force",
        action="store_true",
        help="replace a suite already in --out (without it, only an identical rebuild may)",
    )
    map_option(b)
    quiet_option(b, "no progress bar")
    b.set_defaults(func=_cmd_datasets_build)

    p = sub.add_parser("eval", help="evaluate a planner on a data set (Table-1 rows)")
    p.add_argument(
        "--planner",
        type=planner_name,
        required=True,
        help=f"{', '.join(RULE_PLANNERS)}, checkpoint:PATH (a trained policy), "
        "pretrained:MODEL[/SEED] (a shipped one: `midas policies list`), sb3:PATH (a "
        "Stable-Baselines3 model trained on the env) or python:MODULE:NAME (NAME(sim_config) "
        "gives a planner or a policy over the env's observation)",
    )
    device_option(p, "device of a checkpoint's network")
    p.add_argument(
        "--dataset",
        required=True,
        help=f"suite name ({', '.join(SUITE_NAMES)}) or a data-set file",
    )
    datasets_dir_option(p)
    p.add_argument(
        "--trials",
        type=positive_int,
        default=None,
        help="trials, each episode run once per trial with seeds of its own (default: 4 with "
        "action noise or ε, else 1: without them a deterministic planner's trials differ only "
        "where the world draws, ties, and the Oracle's 4 trials on test are identical)",
    )
    action_noise_option(p)
    p.add_argument(
        "--ego-beta",
        type=driver_type,
        default=None,
        help="override the ego's driver type β in [−1, 1]",
    )
    p.add_argument(
        "--epsilon",
        type=probability,
        default=0.0,
        help="the ego's exploration probability (default: %(default)s)",
    )
    worlds_option(p)
    threads_option(
        p, "threads of the simulator and of a learned planner's torch (default: one per core)"
    )
    p.add_argument(
        "--tie-break",
        choices=TIE_BREAKS,
        default="uniform",
        help="ego-agent ties: uniform (the ego's rank drawn among the agents', the default) or "
        "original (the authors' rule: the ego nearly always has priority)",
    )
    map_option(p)
    json_option(p, "the result")
    quiet_option(p, "no progress bar")
    p.add_argument(
        "--records", default=None, metavar="PATH", help="write the per-episode records as CSV"
    )
    p.add_argument(
        "--replay",
        default=None,
        metavar="DIR",
        help="also write an HTML replay page of chosen episodes (--replay-episodes or "
        "--replay-count; default: the first) into DIR, with an index.html; with --controlled, "
        "each page follows the episode's last vehicle to finish",
    )
    chosen = p.add_mutually_exclusive_group()
    chosen.add_argument(
        "--replay-episodes",
        type=episode_names,
        default=None,
        metavar="LIST",
        help="comma-separated episodes to replay, each by its position in the data set (from "
        "0) or its id, e.g. 0,5,7",
    )
    chosen.add_argument(
        "--replay-count",
        type=positive_int,
        default=None,
        metavar="N",
        help="replay the data set's first N episodes",
    )
    p.add_argument(
        "--replay-trial",
        type=non_negative_int,
        default=None,
        metavar="T",
        help="the trial replayed (default: 0), as the evaluation ran it (not with "
        "--controlled: a fleet runs one trial)",
    )
    p.add_argument(
        "--controlled",
        type=fleet_vehicles,
        default=None,
        metavar="K|all|P%",
        help="a fleet: the planner (a Q-network, or the Oracle for the all-Oracle fleet) drives "
        "the first K vehicles of each episode, all of them, or a share P%% drawn per episode; "
        "every vehicle's own outcome, vehicles finished per minute, collisions by driver pair",
    )
    p.add_argument(
        "--controlled-seed",
        type=non_negative_int,
        default=0,
        help="seed of the vehicles a share --controlled P%% draws (default: %(default)s)",
    )
    force_option(p, "existing --json, --records files and --replay pages")
    p.set_defaults(func=_cmd_eval)


def _cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from midas.evaluate.metrics import summarize
    from midas.evaluate.runner import require_episode_runs, rollout
    from midas.planners.base import make_planner
    from midas.scenarios.generic import GenericConfig, GenericEpisodes
    from midas.sim.config import SimConfig

    common.check_output(args.json, ".json", args.outputs)
    network = common.network(args.map)
    sim = SimConfig(action_noise=args.action_noise)
    generic = GenericConfig(intersection_kind=args.intersection_kind)
    gen = GenericEpisodes(network, sim, generic)
    require_episode_runs(args.episodes, sim, "generic episodes")
    rng = np.random.default_rng(args.seed)
    episodes = [gen.draw(rng, args.agents) for _ in range(args.episodes)]
    planner = make_planner(args.ego)
    with common.progress_bar(len(episodes), "episodes", args.quiet) as progress:
        rec = rollout(network, sim, planner, episodes, num_worlds=args.worlds, progress=progress)
    summary = summarize(rec.outcome, rec.steps, rec.num_agents, rec.bg_collisions)
    summary = {"ego": args.ego, "seed": args.seed, "action_noise": args.action_noise, **summary}
    common.emit_json(args.json, summary)
    if args.json == STDOUT:
        return 0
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
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    import numpy as np

    from midas.planners.base import make_planner
    from midas.scenarios.generic import GenericEpisodes
    from midas.sim.config import SimConfig
    from midas.sim.world import OUTCOMES, World
    from midas.viz.gif import MAX_FPS, MIN_FPS, save_gif
    from midas.viz.render import Renderer

    out = args.out if args.out is not None else f"episode.{args.format}"
    suffix = f".{args.format}"
    given = Path(out).suffix.lower()
    other = {".gif": "gif", ".html": "html"}.get(given)
    if other is not None and given != suffix:
        raise MidasError(
            f"{out}: --format {args.format} writes {suffix} files; name the output *{suffix}, "
            f"or pass --format {other}"
        )
    common.check_output(out, suffix, args.outputs)
    if not MIN_FPS <= args.fps <= MAX_FPS:
        raise MidasError(f"--fps must lie in [{MIN_FPS}, {MAX_FPS}], got {args.fps}")
    network = common.network(args.map)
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
    from midas.scenarios.generic import long_routes
    from midas.scenarios.suite import (
        BUILD_STAGES,
        build_suite_datasets,
        existing_suite,
        suite_files,
        write_suite,
    )

    common.check_output_dir(args.out)
    network = common.network(args.map)
    for warning in long_routes(network):
        print(f"midas datasets build: warning: {warning}", file=sys.stderr)
    existing = existing_suite(args.out)
    foreign = [name for name in suite_files() if (Path(args.out) / name).exists()]
    if existing is None and foreign and not args.force:
        # Files of a suite's names, but no manifest: not a suite this command wrote.
        raise MidasError(
            f"{args.out} holds {', '.join(foreign)} but no suite manifest; the build would "
            "replace them: pass --force to, or choose another --out"
        )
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
    with common.progress_bar(BUILD_STAGES, "stages", args.quiet) as progress:
        datasets = build_suite_datasets(network, args.seed, progress=progress)
    if existing is not None and not args.force:
        entries = existing.get("datasets")
        old = {
            name: entry.get("content_hash")
            for name, entry in (entries.items() if isinstance(entries, dict) else ())
            if isinstance(entry, dict)
        }
        # A data set the old manifest lacks (an earlier release's suite) is added, not changed.
        changed = sorted(
            n for n, ds in datasets.items() if n in old and old[n] != ds.content_hash()
        )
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

    common.check_output(args.json, ".json", args.outputs)
    common.check_output(args.records, ".csv", args.outputs)
    if args.controlled is not None:
        return fleet_evaluation(args)
    if args.trials is None:
        args.trials = 4 if args.action_noise > 0 or args.epsilon > 0 else 1
    check_replay_flags(args)
    if args.replay is not None and (args.replay_trial or 0) >= args.trials:
        raise MidasError(
            f"--replay-trial {args.replay_trial}: the evaluation runs trials 0–"
            f"{args.trials - 1} (--trials {args.trials})"
        )
    network = common.network(args.map)
    sim = SimConfig()
    dataset = load_suite_dataset(args.dataset, network, args.datasets_dir, sim)
    dataset = dataset.with_tie_break(args.tie_break)
    replayed = claim_replays(args, dataset, args.replay_trial or 0)
    options = EvalOptions(
        trials=args.trials,
        action_noise=args.action_noise,
        ego_beta=args.ego_beta,
        epsilon=args.epsilon,
        num_worlds=args.worlds,
    )
    planner = named_planner(args.planner, sim, args.device)
    common.apply_threads(args.threads)
    with common.progress_bar(len(dataset) * args.trials, "episodes", args.quiet) as progress:
        evaluation = evaluate(network, sim, planner, dataset, options, progress=progress)
    result = {**evaluation.result(), "tie_break": args.tie_break}
    common.emit_json(args.json, result)
    if args.records:
        evaluation.save_records(args.records)
    if args.replay is not None:
        write_replays(args.replay, network, sim, planner, dataset, replayed, options, args)
    if args.json != STDOUT:
        _print_evaluation(result)
    return 0


def _print_evaluation(result: dict[str, Any]) -> None:
    print(
        f"{result['planner']} on {result['dataset']} ({result['episodes']} episodes, "
        f"{result['trials']} trials, action noise {result['action_noise']}, "
        f"tie-break {result['tie_break']}, "
        f"hash {result['dataset_hash'][:12]})"
    )
    print("mean over trials, [95 % interval over episodes]")
    names = ("time-to-finish", "collision %", "timeout %", "success %")
    print(f"{'':16s} " + " ".join(f"{n:>22s}" for n in names))

    def row(label: str, m: dict[str, Any]) -> str:
        cells = [
            f"{m[k]['mean']:6.2f} [{m[k]['interval'][0]:6.2f}, {m[k]['interval'][1]:6.2f}]"
            for k in ("time_to_finish", "collision", "timeout", "success")
        ]
        return f"{label:16s} " + " ".join(f"{c:>22s}" for c in cells)

    print(row("all", result))
    for kind, m in result["by_intersection"].items():
        print(row(kind, m))
