"""``eval --controlled``: a fleet's evaluation (:mod:`midas.evaluate.fleet`), its printed and
JSON results, and its replay pages (:mod:`midas.evaluate.fleet_replay`)."""

from __future__ import annotations

import argparse
from typing import Any

from midas.cli import common
from midas.cli.options import STDOUT
from midas.cli.replays import check_replay_flags, claim_replays, replay_file_names, save_replays
from midas.errors import MidasError
from midas.reproduce.policies import named_planner

#: ``eval --controlled`` prints its rates by number of agents for at most this many counts (the
#: fleet data sets' four); more go to ``--json`` only.
MAX_PRINTED_GROUPS = 6


def fleet_evaluation(args: argparse.Namespace) -> int:
    """``eval --controlled``: a fleet's evaluation (:mod:`midas.evaluate.fleet`)."""
    from midas.evaluate.fleet import (
        controlled_vehicles,
        fleet_metrics,
        fleet_metrics_by_agents,
        fleet_rollout,
    )
    from midas.learn.config import CONTROLLED_ALL
    from midas.scenarios.suite import load_suite_dataset
    from midas.sim.config import SimConfig

    lone = [
        flag
        for flag, given in (
            ("--trials", args.trials not in (None, 1)),
            ("--ego-beta", args.ego_beta is not None),
            ("--epsilon", args.epsilon > 0),
            ("--records", args.records is not None),
            ("--replay-trial", args.replay_trial is not None),
        )
        if given
    ]
    if lone:
        raise MidasError(
            f"{', '.join(lone)}: not with --controlled (a fleet runs each episode once, every "
            "vehicle with its own β, greedy)"
        )
    check_replay_flags(args)
    network = common.network(args.map)
    sim = SimConfig(action_noise=args.action_noise)
    dataset = load_suite_dataset(args.dataset, network, args.datasets_dir, SimConfig())
    dataset = dataset.with_tie_break(args.tie_break)
    replayed = claim_replays(args, dataset, 0)
    planner = named_planner(args.planner, sim, args.device)
    policy = getattr(planner, "act_on", None)
    if policy is None and args.planner != "oracle":
        raise MidasError(
            f"--planner {args.planner}: a fleet is driven by a Q-network (checkpoint:, "
            "pretrained:) or, for the all-Oracle fleet, by the Oracle"
        )
    common.apply_threads(args.threads)
    specs = dataset.specs
    if policy is None:  # the Oracle drives every vehicle
        learned = controlled_vehicles(specs, sim.max_agents, count=0)
    elif isinstance(args.controlled, float):
        learned = controlled_vehicles(
            specs, sim.max_agents, share=args.controlled, seed=args.controlled_seed
        )
    else:
        count = sim.max_agents if args.controlled == CONTROLLED_ALL else int(args.controlled)
        learned = controlled_vehicles(specs, sim.max_agents, count=count)
    records = fleet_rollout(network, sim, policy, specs, learned, num_worlds=args.worlds)
    name = planner.name if policy is not None else "oracle"
    result = {
        "planner": name,
        "dataset": dataset.name,
        "dataset_hash": dataset.content_hash(),
        "controlled": args.controlled,
        "controlled_seed": args.controlled_seed,
        "action_noise": args.action_noise,
        **fleet_metrics(records, sim.dt),
        "by_agents": fleet_metrics_by_agents(records, specs, sim.dt),
    }
    common.emit_json(args.json, result)
    if args.replay is not None:
        write_fleet_replays(args, network, sim, policy, name, dataset, replayed, learned)
    if args.json == STDOUT:
        return 0
    print(
        f"fleet of {result['planner']} on {result['dataset']} ({result['episodes']} episodes, "
        f"controlled {args.controlled}, action noise {args.action_noise}); per vehicle, "
        "[95 % interval over episodes]"
    )
    for name in ("all", "learned", "oracle"):
        m = result[name]
        rates = (
            "n/a"
            if not m["vehicles"]
            else "  ".join(
                f"{rate} {m[rate]:6.2f}% [{m[rate + '_interval'][0]:.2f}, "
                f"{m[rate + '_interval'][1]:.2f}]"
                for rate in ("success", "collision", "timeout")
            )
        )
        print(f"  {name:8s} {m['vehicles']:6d} vehicles  {rates}")
    c = result["collisions"]
    print(
        f"  vehicles finished per simulated minute: {result['finished_per_minute']:.2f}; "
        f"collisions: learned–learned {c['learned-learned']}, learned–Oracle "
        f"{c['learned-oracle']}, Oracle–Oracle {c['oracle-oracle']} "
        f"({c['per_100_vehicles']:.2f} per 100 vehicles)"
    )
    groups = result["by_agents"]
    if len(groups) > MAX_PRINTED_GROUPS:
        print(f"  by number of agents: {len(groups)} counts, in --json's 'by_agents'")
        return 0
    for n, m in groups.items():
        a = m["all"]
        print(
            f"  {n:>2s} agents: {m['episodes']:4d} episodes, {a['vehicles']:5d} vehicles  "
            f"success {a['success']:6.2f}%  collision {a['collision']:5.2f}%  timeout "
            f"{a['timeout']:5.2f}%  finished/min {m['finished_per_minute']:.2f}"
        )
    return 0


def write_fleet_replays(
    args: argparse.Namespace,
    network: Any,
    sim: Any,
    policy: Any,
    name: str,
    dataset: Any,
    indices: list[int],
    learned: Any,
) -> None:
    """``eval --controlled ... --replay``: one HTML replay page per chosen episode of the fleet
    (:mod:`midas.evaluate.fleet_replay`), and an index page."""
    from midas.evaluate.fleet_replay import fleet_dataset_replays

    if policy is None:
        controlled = "none (the all-Oracle fleet)"
    elif isinstance(args.controlled, float):
        controlled = f"{100 * args.controlled:g}% (seed {args.controlled_seed})"
    else:
        controlled = str(args.controlled)
    replays = fleet_dataset_replays(
        network, sim, policy, name, dataset, indices, learned, controlled
    )
    names = replay_file_names(dataset, indices, 0)[:-1]
    save_replays(args.replay, network, sim, f"fleet of {name} on {dataset.name}", replays, names)
