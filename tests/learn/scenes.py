"""Small scenes for the learners' tests: the ego alone on a straight road (going is always
right), and two-agent episodes in which going always collides."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from midas.roads import builtin_map
from midas.scenarios.datasets import Dataset, EpisodeRecord
from midas.scenarios.suite import write_suite
from midas.sim import AgentSpec, EpisodeSpec

NET = builtin_map()
ROUTES = [("I0", "F5", "F6", "F0"), ("C0", "B5", "B6", "B0"), ("G2", "D1", "D7", "D4")]


def alone_record(k: int) -> EpisodeRecord:
    """The ego alone on a straight road: going is always right."""
    route = ROUTES[k % len(ROUTES)]
    spec = EpisodeSpec(AgentSpec(route, 30.0 + k % 5, -0.5 + 0.1 * (k % 10), 0), (), 0.5, k)
    inter = NET.intersection_of_lane[route[2]]
    kind = NET.intersection(inter).kind
    return EpisodeRecord(f"alone-{k:03d}", "interaction", spec, inter, kind, 1, "essential")


def collision_record(k: int) -> EpisodeRecord:
    """``alone_record(k)`` labelled as a collision-set episode."""
    return dataclasses.replace(
        alone_record(k), id=f"collision-05-{k:03d}", kind="collision", setting=None, variant=None
    )


def write_alone_suite(out: Path) -> Path:
    """A training suite of ``alone_record`` episodes (3 collision-kind, 30 interaction-kind)
    and 12 validation episodes, written to ``out``."""

    def ds(name: str, records: list[EpisodeRecord]) -> Dataset:
        return Dataset(name, NET.name, NET.content_hash(), 0, tuple(records))

    collision = [collision_record(k) for k in range(3)]
    write_suite(
        out,
        {
            "train-collision": ds("train-collision", collision),
            "train-interaction": ds("train-interaction", [alone_record(k) for k in range(30)]),
            "validation": ds("validation", [alone_record(100 + k) for k in range(12)]),
        },
        0,
        NET,
    )
    return out


def write_must_stop_suite(out: Path) -> Path:
    """Episodes with 2 agents in which an ego that always goes collides (and the Oracle ego
    succeeds): 44 to train on, 16 others to validate on, written to ``out``."""
    from midas.scenarios.collision import collision_episodes
    from midas.scenarios.generic import GenericEpisodes
    from midas.scenarios.suite import generic_record

    specs = collision_episodes(GenericEpisodes(NET), np.random.default_rng(0), 2, 60)
    records = [
        generic_record(NET, s, f"collision-02-{k:03d}", "collision") for k, s in enumerate(specs)
    ]

    def ds(name: str, chosen: list[EpisodeRecord]) -> Dataset:
        return Dataset(name, NET.name, NET.content_hash(), 0, tuple(chosen))

    write_suite(
        out,
        {
            "train-collision": ds("train-collision", records[:44]),
            "train-interaction": ds("train-interaction", records[:44]),
            "validation": ds("validation", records[44:]),
        },
        0,
        NET,
    )
    return out
