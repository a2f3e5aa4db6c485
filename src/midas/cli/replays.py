"""The replay pages of ``eval --replay`` (a single ego's, :func:`write_replays`) and of
``eval --controlled ... --replay`` (a fleet's, :mod:`midas.cli.fleet`): the flags checked and
the pages claimed before any work, the files named, the pages and their index written."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from midas.cli import common
from midas.errors import MidasError


def check_replay_flags(args: argparse.Namespace) -> None:
    """Refuse a choice of replays without ``--replay DIR``, or a DIR that cannot be one."""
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
        common.check_output_dir(args.replay)


def claim_replays(args: argparse.Namespace, dataset: Any, trial: int) -> list[int]:
    """The positions of the episodes ``--replay`` writes (none without it), their pages claimed
    as outputs (refused if they exist, without ``--force``) before any work."""
    if args.replay is None:
        return []
    from midas.evaluate.replay import select_episodes

    replayed = select_episodes(dataset, args.replay_episodes, args.replay_count)
    for name in replay_file_names(dataset, replayed, trial):
        args.outputs.claim(Path(args.replay) / name)  # the directory is checked before
    return replayed


def replay_file_names(dataset: Any, indices: list[int], trial: int) -> list[str]:
    """The files ``eval --replay`` writes: one page per chosen episode, then the index."""
    from midas.viz.html import page_name

    suffix = f"-trial{trial}" if trial else ""
    return [page_name(dataset.episodes[k].id, suffix) for k in indices] + ["index.html"]


def write_replays(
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

    trial = args.replay_trial or 0
    replays = dataset_replays(network, sim, planner, dataset, indices, options, trial)
    names = replay_file_names(dataset, indices, trial)[:-1]
    config = eval_config(sim, options)
    save_replays(directory, network, config, f"{planner.name} on {dataset.name}", replays, names)


def save_replays(
    directory: str,
    network: Any,
    config: Any,
    title: str,
    replays: list[Any],
    names: list[str],
) -> None:
    """Write each replay's page as ``names`` says into ``directory`` (made if missing) and an
    index page listing them."""
    from midas.viz.html import save_replay, save_replay_index

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    pages = []
    for name, replay in zip(names, replays, strict=True):
        save_replay(out / name, network, config, replay)
        pages.append((name, replay))
    index = save_replay_index(out, f"{title}: replays", pages)
    print(f"wrote {len(pages)} replay page(s) to {out} ({index.name} lists them)")
