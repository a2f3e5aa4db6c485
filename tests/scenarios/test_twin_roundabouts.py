"""The scenario builders on the second built-in map: generic episodes, interaction sites, the suite."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from midas.errors import DatasetError
from midas.evaluate.runner import rollout
from midas.names import SUITE_NAMES
from midas.planners import make_planner
from midas.roads import RoadNetwork, builtin_map
from midas.scenarios import GenericEpisodes, collision_episodes, conflict_sites
from midas.scenarios.collision import always_go_outcomes
from midas.scenarios.suite import SuiteSizes, build_suite, load_suite_dataset
from midas.sim import kernels as K
from midas.sim.config import SimConfig

# No collision episodes: their search rolls out batches of 256 candidates, the slow part; they are
# tested on their own below, with small batches.
TINY = SuiteSizes(
    collision_per_count=0,
    interaction_test=6,
    generic_test=3,
    interaction_in_test=3,
    generic_validation=2,
    fleet_validation_per_count=1,
    fleet_test_per_count=1,
    interaction_counts={
        (1, "essential"): 2,
        (1, "basic"): 2,
        (2, "essential"): 2,
        (2, "basic"): 2,
        (3, "essential"): 2,
        (3, "basic"): 4,
    },
    validation_counts={(1, "essential"): 1, (3, "essential"): 1},
)


@pytest.fixture(scope="module")
def twin() -> RoadNetwork:
    return builtin_map("twin-roundabouts")


def test_sites_cover_every_t_intersection_and_roundabout(twin: RoadNetwork) -> None:
    sites = conflict_sites(twin)
    with_sites = {site.intersection for site in sites}
    wanted = {it.id for it in twin.intersections if it.kind != "corner"}
    assert with_sites == wanted
    three = {site.intersection for site in sites if len(site.lanes) == 3}
    assert three == {f"t{i}" for i in range(1, 7)}


def test_generic_episodes_run_on_it(twin: RoadNetwork) -> None:
    sim = SimConfig()
    gen = GenericEpisodes(twin, sim)
    rng = np.random.default_rng(3)
    specs = [gen.draw(rng, 6) for _ in range(8)]
    egos = {spec.ego.route[1] for spec in specs}
    assert all(lane in twin.intersection_of_lane for lane in egos)
    for spec in specs:
        twin.check_route(spec.ego.route)
    rec = rollout(twin, sim, make_planner("oracle"), specs, num_worlds=8)
    assert rec.outcome.shape == (8,) and set(rec.outcome.tolist()) <= {1, 2, 3}
    assert (rec.outcome == 1).sum() >= 6  # the Oracle ego nearly always gets through


def test_collision_episodes_are_found_on_it(twin: RoadNetwork) -> None:
    gen = GenericEpisodes(twin)
    specs = collision_episodes(gen, np.random.default_rng(1), 20, 3, batch=16)
    assert len(specs) == 3 and all(len(spec.agents) <= 20 for spec in specs)
    assert (always_go_outcomes(gen, specs) == K.COLLISION).all()


def test_the_suite_builds_and_loads(twin: RoadNetwork, tmp_path: Path) -> None:
    manifest = build_suite(tmp_path, seed=5, network=twin, sizes=TINY)
    assert manifest["map"] == "twin-roundabouts" and manifest["map_hash"] == twin.content_hash()
    counts = {name: entry["episodes"] for name, entry in manifest["datasets"].items()}
    assert manifest["seed"] == 5
    assert counts == {
        "train-collision": 0,
        "train-interaction": 14 - 6,
        "validation": 2 + 2,
        "test": 3 + 3,
        "test-interaction": 6,
        "fleet-validation": 4,
        "fleet-test": 4,
    }
    names = {it.id for it in twin.intersections}
    for name in SUITE_NAMES:
        ds = load_suite_dataset(name, twin, tmp_path)
        assert {e.intersection for e in ds.episodes} <= names
    # The suite belongs to this map alone: against the neighborhood it does not load.
    with pytest.raises(DatasetError, match="map"):
        load_suite_dataset("test", builtin_map(), tmp_path)
