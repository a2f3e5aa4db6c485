"""The command line's vocabulary: value types that refuse a bad value with what is allowed, and
the options several subcommands share, each defined once. Choices, defaults and the names a help
text lists come from :mod:`midas.names`.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from typing import Any

from midas.errors import ConfigError
from midas.names import (
    BUILTIN_MAPS,
    DEFAULT_DATASETS_DIR,
    DEFAULT_MAP,
    DEVICES,
    EXAMPLE_MAPS,
    LOADED_PLANNER_PREFIXES,
    MODELS,
    RULE_PLANNERS,
)
from midas.validate import require_threads

# ----------------------------------------------------------------------------- value types


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 0, got {value}")
    return value


def probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a probability in [0, 1], got {text!r}"
        ) from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability in [0, 1], got {value}")
    return value


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {value}")
    return value


def _at_most(parse: Callable[[str], Any], maximum: float, what: str) -> Callable[[str], Any]:
    """``parse``, then refused above ``maximum`` (``what`` names the unit in the message)."""

    def check(text: str) -> Any:
        value = parse(text)
        if value > maximum:
            raise argparse.ArgumentTypeError(
                f"expected at most {maximum:,g} {what}, got {value:,g}"
            )
        return value

    return check


#: A benchmark's measuring time per configuration (a measurement of a day is a hang to whoever
#: typed it) and its timed repeats.
bench_seconds = _at_most(positive_float, 3600.0, "seconds per measurement")
bench_repeats = _at_most(positive_int, 10_000, "timed repeats")


def driver_type(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a driver type in [-1, 1], got {text!r}"
        ) from None
    if not -1.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a driver type in [-1, 1], got {value}")
    return value


def setting(text: str) -> tuple[str, Any]:
    """``FIELD=VALUE`` with VALUE in JSON (a bare word that is not JSON is taken as a string)."""
    field, sep, value = text.partition("=")
    if not sep or not field:
        raise argparse.ArgumentTypeError(f"expected FIELD=VALUE, got {text!r}")
    try:
        return field.strip(), json.loads(value)
    except (json.JSONDecodeError, RecursionError):
        return field.strip(), value


#: How ``--planner`` names a planner, for its help and its error.
PLANNER_FORMS = (
    ", ".join(RULE_PLANNERS)
    + ", checkpoint:PATH, pretrained:MODEL[/SEED], sb3:PATH or python:MODULE:NAME"
)


def planner_name(text: str) -> str:
    if text in RULE_PLANNERS:
        return text
    for prefix in LOADED_PLANNER_PREFIXES:
        if text.startswith(prefix) and len(text) > len(prefix):
            return text
    raise argparse.ArgumentTypeError(f"expected {PLANNER_FORMS}, got {text!r}")


def episode_names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(","))
    if not all(names):
        raise argparse.ArgumentTypeError(
            f"expected comma-separated episode positions or ids, got {text!r}"
        )
    return names


def model_names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(","))
    bad = [n for n in names if n not in MODELS]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"unknown model(s) {', '.join(bad)}; choose from {', '.join(MODELS)}"
        )
    return names


def world_counts(text: str) -> tuple[int, ...]:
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


# ----------------------------------------------------------------------------- shared options
# Help texts write a default as %(default)s and a list of choices as %(choices)s, so that each
# is typed once, where the option is defined.


def seed_option(p: argparse.ArgumentParser, help: str = "root seed (default: %(default)s)") -> None:
    p.add_argument("--seed", type=non_negative_int, default=0, help=help)


def action_noise_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--action-noise",
        type=probability,
        default=0.0,
        help="probability that an agent's action is flipped each step (default: %(default)s)",
    )


def worlds_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--worlds",
        type=positive_int,
        default=256,
        help="worlds stepped at once (default: %(default)s); results do not depend on it",
    )


def map_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--map",
        default=None,
        metavar="NAME|FILE",
        help=f"a built-in map ({', '.join(BUILTIN_MAPS)}), an example map "
        f"({', '.join(EXAMPLE_MAPS)}) or a map file (default: {DEFAULT_MAP})",
    )


def map_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("map", metavar="NAME|FILE", help="a built-in map or a map file")


def datasets_dir_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--datasets-dir",
        default=DEFAULT_DATASETS_DIR,
        help="where `midas datasets build` wrote the suite (default: %(default)s)",
    )


def device_option(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--device", choices=DEVICES, default="cpu", help=f"{what} (default: %(default)s)"
    )


def thread_count(text: str) -> int:
    """A ``--threads`` value: a positive integer, at most the CPUs this process may use."""
    value = positive_int(text)
    try:
        return require_threads("--threads", value)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--threads ")) from None


def controlled_vehicles(text: str) -> int | str:
    """``--controlled K|all``: a count ≥ 1 of vehicles per world, or ``all``."""
    from midas.learn.config import CONTROLLED_ALL

    if text == CONTROLLED_ALL:
        return CONTROLLED_ALL
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(
            f"expected a count ≥ 1 of vehicles or {CONTROLLED_ALL!r}, got {text!r}"
        )
    return value


def fleet_vehicles(text: str) -> int | str | float:
    """``eval --controlled K|all|P%``: a count ≥ 0 of vehicles per episode, ``all``, or a share
    in percent (``25%``) returned as a fraction."""
    from midas.learn.config import CONTROLLED_ALL

    if text == CONTROLLED_ALL:
        return CONTROLLED_ALL
    try:
        if text.endswith("%"):
            share = float(text[:-1]) / 100.0
            if 0.0 <= share <= 1.0:
                return share
        elif int(text) >= 0:
            return int(text)
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(
        f"expected a count ≥ 0 of vehicles, {CONTROLLED_ALL!r} or a share such as 25%, got {text!r}"
    )


def threads_option(p: argparse.ArgumentParser, help: str) -> None:
    p.add_argument("--threads", type=thread_count, default=None, help=help)


#: ``--json -`` (or ``--json`` alone): the JSON goes to stdout, instead of the text.
STDOUT = "-"


def json_option(p: argparse.ArgumentParser, what: str) -> None:
    """``--json [PATH]``, the same in every command: ``what`` as JSON to the file PATH, or to
    stdout (instead of the text) with ``-`` or no PATH."""
    p.add_argument(
        "--json",
        nargs="?",
        const=STDOUT,
        default=None,
        metavar="PATH",
        help=f"write {what} as JSON to PATH (`-` or no PATH: to stdout, instead of the text)",
    )


def force_option(p: argparse.ArgumentParser, what: str = "an existing output file") -> None:
    """``--force``: replace ``what`` even where this command did not write it
    (:mod:`midas.cli.outputs`)."""
    p.add_argument(
        "--force",
        action="store_true",
        help=f"replace {what} even if this command did not write it (without it, an output "
        "replaces only what the same command wrote there, unchanged since)",
    )


def quiet_option(p: argparse.ArgumentParser, help: str) -> None:
    p.add_argument("--quiet", action="store_true", help=help)


def runs_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run directories of `midas train`")


def generic_episode_options(p: argparse.ArgumentParser) -> None:
    """What ``simulate`` and ``render`` share: generic episodes driven by a rule-based ego."""
    p.add_argument(
        "--ego",
        choices=RULE_PLANNERS,
        default="oracle",
        help="planner driving the ego (default: %(default)s)",
    )
    seed_option(p)
    p.add_argument(
        "--agents",
        type=non_negative_int,
        default=None,
        help="agents per episode, 0–25 (default: uniform in 0–25)",
    )
    action_noise_option(p)
    map_option(p)
