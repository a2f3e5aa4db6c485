"""The ``midas`` command line: thin wrappers over library functions.

Subcommands, by module:
    :mod:`~midas.cli.episodes`
        simulate        Run generic episodes with a rule-based ego; print outcome rates.
        render          Write a GIF or an HTML replay page of one generic episode.
        datasets build  Build the standard suite of episode data sets from a seed.
        eval            Evaluate a planner on a data set: Table-1 rows, JSON, per-episode
                        records, HTML replay pages (--replay).
    :mod:`~midas.cli.learning`
        train           Train a Q-network (:data:`midas.names.MODELS`).
        policies        The shipped policies: list, export (from training runs), table.
        plot curves     Validation rates and training return against steps.
    :mod:`~midas.cli.experiments`
        reproduce       The paper's section 4: every experiment, table and figure.
        bench sim       Simulator throughput (JSON with --json), highway-env measured in the
                        same run.
        bench train     Milliseconds per DQN update of each network, plain eager vs ours.
    :mod:`~midas.cli.maps`
        map show        Draw a map: lane ids and directions, intersections, conflict points.
        map check       Validate a map file, listing every problem; summarize a valid one.

Options that several subcommands take are defined once (:mod:`midas.cli.options`), their
choices and defaults read from :mod:`midas.names`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from midas.cli import common, episodes, experiments, learning, maps
from midas.cli.outputs import CommandOutputs
from midas.errors import MidasError
from midas.provenance import versions


class _PlainHelp(argparse.HelpFormatter):
    """Help text without the docstrings' markup: the backticks around names and commands."""

    def _format_text(self, text: str) -> str:
        return super()._format_text(text.replace("`", ""))

    def _expand_help(self, action: argparse.Action) -> str:
        return super()._expand_help(action).replace("`", "")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose help is plain text (its subcommands' parsers too)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _PlainHelp)
        super().__init__(*args, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    """The ``midas`` argument parser."""
    parser = _Parser(prog="midas", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--version", action="version", version=f"midas {versions(('midas',))['midas']}"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for module in (episodes, learning, experiments, maps):
        module.add_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``midas`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # recorded by reports
    args.outputs = CommandOutputs(command_name(args), force=bool(getattr(args, "force", False)))
    try:
        common.refuse_outputs_over_inputs(args)
        code: int = args.func(args)
    except MidasError as exc:
        print(f"midas {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Outputs are written atomically at the end: nothing half-written is left behind.
        print(f"midas {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        args.outputs.record()  # what it wrote, even before a failure, it may replace again
    return code


def command_name(args: argparse.Namespace) -> str:
    """The command of parsed arguments as a user types it (``eval``, ``map show``): the name
    of its function (``_cmd_map_show``)."""
    return str(args.func.__name__).removeprefix("_cmd_").replace("_", " ")
