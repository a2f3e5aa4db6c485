"""Learning: ``train`` a Q-network, the shipped ``policies`` (list, export, table), ``plot`` the
training curves."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from midas.cli import common
from midas.cli.options import (
    controlled_vehicles,
    datasets_dir_option,
    device_option,
    force_option,
    map_option,
    non_negative_int,
    positive_int,
    quiet_option,
    runs_argument,
    seed_option,
    setting,
    threads_option,
)
from midas.errors import MidasError
from midas.names import MODELS, PRESETS, TD_VARIANTS


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("train", help="train a Q-network with the paper's twin double DQN")
    p.add_argument("--model", choices=MODELS, required=True)
    seed_option(p)
    p.add_argument(
        "--seeds",
        type=non_negative_int,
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
        help="budget and hyper-parameters (default: %(default)s)",
    )
    p.add_argument(
        "--steps", type=positive_int, default=None, help="override the preset's environment steps"
    )
    p.add_argument(
        "--variant",
        choices=TD_VARIANTS,
        default="twin",
        help="TD target: %(choices)s (default: %(default)s, the paper's eq. 6)",
    )
    p.add_argument(
        "--out", default="runs", help="parent of the run directory (default: %(default)s)"
    )
    p.add_argument("--name", default=None, help="run name (default: MODEL-PRESET-seedS)")
    p.add_argument("--resume", action="store_true", help="continue the run from its last.pt")
    p.add_argument(
        "--controlled",
        type=controlled_vehicles,
        default=1,
        metavar="K|all",
        help="vehicles of each world the network drives, one policy shared: 1 (the ego, the "
        "paper; default), K (the ego and K − 1 agents) or all; a fleet run is named "
        "MODEL-PRESET-fleetK-seedS",
    )
    device_option(p, "torch device")
    datasets_dir_option(p)
    map_option(p)
    threads_option(p, "torch threads (default: the preset's)")
    p.add_argument(
        "--compile",
        action="store_true",
        help="torch.compile the forwards on s' (no gradient): faster updates after a compile",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        type=setting,
        metavar="FIELD=VALUE",
        help="override one training setting of the preset (a TrainConfig field; VALUE in JSON, "
        "e.g. --set n_step=3 --set consistent_bellman=true); repeatable",
    )
    quiet_option(p, "no progress line")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("policies", help="the pretrained policies shipped with the package")
    pol = p.add_subparsers(dest="policies", required=True)
    q = pol.add_parser("list", help="the shipped policies and their scores")
    q.set_defaults(func=_cmd_policies_list)
    q = pol.add_parser(
        "export", help="evaluate training runs' best policies and write them as shipped policies"
    )
    runs_argument(q)
    q.add_argument(
        "--out", default=None, help="where to write (default: the package's policy directory)"
    )
    datasets_dir_option(q)
    threads_option(q, "threads of the simulator and torch (default: one per core)")
    force_option(q, "files of a policy's name in --out that are not a policy")
    q.set_defaults(func=_cmd_policies_export)
    q = pol.add_parser(
        "rescore",
        help="evaluate the policies again and write each episode's outcome into the cards that "
        "lack it (cards of an older export); refuses where a score differs from its card",
    )
    q.add_argument("--dir", default=None, help="policy directory (default: the package's)")
    datasets_dir_option(q)
    threads_option(q, "threads of the simulator and torch (default: one per core)")
    q.set_defaults(func=_cmd_policies_rescore)
    q = pol.add_parser("table", help="the Markdown table of the shipped policies' scores")
    q.add_argument("--dir", default=None, help="policy directory (default: the package's)")
    q.set_defaults(func=_cmd_policies_table)

    p = sub.add_parser("plot", help="figures from training runs")
    plot = p.add_subparsers(dest="plot", required=True)
    q = plot.add_parser(
        "curves", help="validation rates and training return against steps, mean ± std over seeds"
    )
    runs_argument(q)
    q.add_argument(
        "--out", default="curves", help="output path without suffix: writes .png and .svg"
    )
    force_option(q, "existing --out .png and .svg files")
    q.set_defaults(func=_cmd_plot_curves)


def _cmd_train(args: argparse.Namespace) -> int:
    from midas.learn.config import preset  # no torch: a bad setting is refused at once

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
        if args.controlled != 1:
            config = config.with_settings({"controlled": args.controlled})
        if args.set:
            flagged = sorted(
                {"model", "seed", "variant", "total_steps", "threads", "compile", "controlled"}
                & set(dict(args.set))
            )
            if flagged:
                raise MidasError(
                    f"--set {', '.join(flagged)}: set by a flag of its own (--model, --seed, "
                    "--variant, --steps, --threads, --compile, --controlled), which also names "
                    "the run"
                )
            config = config.with_settings(dict(args.set))
        fleet = "" if args.controlled == 1 else f"-fleet{args.controlled}"
        name = args.name or f"{args.model}-{args.preset}{variant}{fleet}-seed{seed}"
        if Path(name).name != name or name in ("", ".", "..") or name.startswith("."):
            raise MidasError(
                f"--name {name!r}: a run name is one directory name inside --out (no '/', "
                "no leading '.')"
            )
        common.check_output_dir(args.out)
        run_dir = Path(args.out) / name
        if not args.resume and (run_dir / "last.pt").exists():
            raise MidasError(
                f"{run_dir} already holds a run; pass --resume to continue it or --name"
            )
        if not args.resume and run_dir.is_dir() and any(run_dir.iterdir()):
            raise MidasError(
                f"{run_dir} holds files but no run (no last.pt); a run is written into a new "
                "or empty directory: choose another --name or --out"
            )
        configs.append(config)
        run_dirs.append(run_dir)
    from midas.learn.acting import TrainingSets
    from midas.learn.group import TrainerGroup, check_group
    from midas.learn.rundir import read_last_checkpoint
    from midas.learn.trainer import Trainer, check_training_memory
    from midas.sim.config import SimConfig

    if args.seeds is not None:
        check_group(configs)  # before any run directory is made
    check_training_memory(configs, SimConfig())  # before the data sets are read
    # A resumed run's last.pt is read and checked before the data sets are, too: at once.
    checkpoints = [
        read_last_checkpoint(run_dir, config, SimConfig()) if args.resume else None
        for config, run_dir in zip(configs, run_dirs, strict=True)
    ]
    sets = TrainingSets.load(args.datasets_dir, common.network(args.map))
    trainers = [
        Trainer(
            config,
            run_dir,
            sets,
            device=args.device,
            resume=args.resume,
            progress=not args.quiet and args.seeds is None,
            checkpoint=checkpoint,
        )
        for config, run_dir, checkpoint in zip(configs, run_dirs, checkpoints, strict=True)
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
    from midas.learn.cards import card_policy, list_policies

    cards = list_policies(fleet=None)
    if not cards:
        print("no pretrained policies are shipped with this installation")
        return 0
    width = max(len(f"pretrained:{card_policy(c)}/{c['seed']}") for c in cards)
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
        name = f"pretrained:{card_policy(c)}/{c['seed']}"
        print(f"{name:{width}s} {c['best_env_steps']:>6d}  " + "  ".join(cells))
    return 0


def _cmd_policies_export(args: argparse.Namespace) -> int:
    from midas.learn.cards import POLICY_DIR, card_policy

    out = Path(args.out) if args.out else POLICY_DIR
    common.check_output_dir(str(out))
    _check_export_targets(args.runs, out, args.force)  # before torch is loaded: at once
    from midas.learn.pretrained import export_policy

    common.apply_threads(args.threads)  # torch is loaded (midas.learn.pretrained imports it)
    for run in args.runs:
        card = export_policy(run, datasets_dir=args.datasets_dir, directory=out)
        test = card["scores"]["test@0.0"]
        print(
            f"{run} → {out}/{card_policy(card)}-seed{card['seed']}: test success "
            f"{test['success']:.1f}%, "
            f"collision {test['collision']:.1f}%, timeout {test['timeout']:.1f}%"
        )
    return 0


def _check_export_targets(runs: list[str], out: Path, force: bool) -> None:
    """Before any work: two runs of one model and seed would write the same policy files, the
    second replacing the first; and the files of a policy's name in ``out`` are replaced only
    where they are that policy (its model card reads, of that model and seed), unless
    ``force``. A run whose record does not read is left to the export, which names its
    problem."""
    from midas.io import read_input
    from midas.learn.cards import FLEET_SUFFIX, card_policy, is_fleet_config, policy_stem, read_card

    seen: dict[tuple[str, object], str] = {}
    for run in runs:
        try:
            config = json.loads(read_input(Path(run) / "run.json", "run record"))["config"]
            fleet = FLEET_SUFFIX if is_fleet_config(config) else ""
            key = (str(config["model"]) + fleet, config["seed"])
        except (MidasError, ValueError, KeyError, TypeError, RecursionError, AttributeError):
            continue
        if key in seen:
            raise MidasError(
                f"{seen[key]} and {run} are both runs of {key[0]} seed {key[1]}: each would be "
                f"exported as {key[0]}-seed{key[1]}, the second replacing the first"
            )
        seen[key] = run
        if force or not isinstance(key[1], int):
            continue
        stem = out / policy_stem(key[0], key[1])
        present = [
            p for p in (stem.with_suffix(".pt"), Path(f"{stem}.check.json.gz")) if p.exists()
        ]
        card = stem.with_suffix(".json")
        if not card.exists() and not present:
            continue
        try:
            theirs = read_card(card)
            if (card_policy(theirs), theirs["seed"]) == key:
                continue
        except MidasError:
            pass
        what = (
            f"{card}: exists and is not the model card of {key[0]} seed {key[1]}"
            if card.exists()
            else f"{present[0]}: exists without its model card {card.name}"
        )
        raise MidasError(
            f"{what}; the export would replace files it did not write: pass --force to, or "
            "choose another --out"
        )


def _cmd_policies_rescore(args: argparse.Namespace) -> int:
    from midas.learn.cards import POLICY_DIR
    from midas.learn.pretrained import rescore_policies

    common.apply_threads(args.threads)
    changed = rescore_policies(args.dir or POLICY_DIR, args.datasets_dir)
    for path in changed:
        print(f"wrote the per-episode outcomes into {path}")
    if not changed:
        print("every card holds its per-episode outcomes already")
    return 0


def _cmd_policies_table(args: argparse.Namespace) -> int:
    from midas.learn.cards import POLICY_DIR, list_policies, results_table

    directory = Path(args.dir or POLICY_DIR)
    if not directory.is_dir():
        raise MidasError(f"--dir {directory}: not a directory of model cards")
    cards = list_policies(directory)
    if not cards:
        raise MidasError(f"--dir {directory}: holds no model card (*-seed*.json)")
    print(results_table(cards))
    return 0


def _cmd_plot_curves(args: argparse.Namespace) -> int:
    from midas.viz.curves import plot_curves

    for suffix in (".png", ".svg"):
        common.check_output(args.out + suffix, suffix, args.outputs)
    for path in plot_curves(args.runs, args.out):
        print(f"wrote {path}")
    return 0
