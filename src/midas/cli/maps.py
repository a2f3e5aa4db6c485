"""Maps: ``map show`` draws one, ``map check`` validates one."""

from __future__ import annotations

import argparse
import re

from midas.cli import common
from midas.cli.options import force_option, map_argument, positive_int
from midas.names import INTERSECTION_KINDS


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("map", help="road maps: draw one, check one")
    maps = p.add_subparsers(dest="map_command", required=True)
    q = maps.add_parser(
        "show", help="draw a map: lane ids and directions, intersections, conflict points"
    )
    map_argument(q)
    q.add_argument(
        "--out",
        default=None,
        help="PNG to write (default: <map name>.png in the current directory, the name's "
        "characters other than letters, digits, '-', '_' and '.' replaced by '_')",
    )
    q.add_argument(
        "--width",
        type=positive_int,
        default=2400,
        help="image width, pixels (default: %(default)s)",
    )
    force_option(q, "an existing --out file")
    q.set_defaults(func=_cmd_map_show)
    q = maps.add_parser(
        "check", help="validate a map, listing every problem (exit status 1 if there is any)"
    )
    map_argument(q)
    q.set_defaults(func=_cmd_map_check)


def _cmd_map_show(args: argparse.Namespace) -> int:
    from midas.viz.mapview import save_map_png

    common.check_output(args.out, ".png", args.outputs)  # before any work, when given
    network = common.network(args.map)
    out = args.out
    if out is None:
        out = f"{file_name(network.name)}.png"
        common.check_output(out, ".png", args.outputs)
    width, height = save_map_png(network, out, args.width)
    print(f"wrote {out}: {network.name}, {width} × {height} px")
    return 0


def file_name(name: str) -> str:
    """``name`` as a file name in the current directory: every character other than an ASCII
    letter, digit, ``-``, ``_`` or ``.`` replaced by ``_``, leading dots dropped (a map named
    ``../victim`` gives ``_victim``, ``/etc/x`` gives ``_etc_x``: never a path elsewhere);
    ``map`` when nothing is left."""
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", name).lstrip(".")
    return safe or "map"


def _cmd_map_check(args: argparse.Namespace) -> int:
    from midas.roads.resolve import check_map
    from midas.scenarios.generic import long_routes
    from midas.scenarios.sites import conflict_sites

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
    for warning in long_routes(network):
        print(f"  warning: {warning}")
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
