"""The standard suite of data sets, built reproducibly from one seed, and the training mix.

``build_suite(seed, out_dir)`` writes (paper section 4.1 and appendix B):

- ``train-collision``: collision episodes, 200 each with 5, 10, 15, 20 and 25 agents;
- ``train-interaction``: 1536 interaction episodes;
- ``test-interaction``: the other 381 of the 1917 interaction episodes (split stratified by
  setting and variant);
- ``test``: 250 generic episodes and 250 of the test-interaction episodes;
- ``validation``: 100 generic and 100 interaction episodes, both drawn from streams of their own,
  so validation shares no episode with test (the original's validation set was a subset of its
  test set);
- ``fleet-validation`` and ``fleet-test`` (issue 35, for fleets: ``midas eval --controlled``):
  25 and 64 fleet episodes (:mod:`midas.scenarios.fleet`) of each of 10, 15, 20 and 25 requested
  agents, every goal within reach, each from a stream of its own;
- ``manifest.json``: counts, content hashes and file hashes, the seed, the map's hash and the
  versions of the package and its numeric libraries.

Every stream is derived from the seed with ``numpy.random.SeedSequence``, so the same seed gives
the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from midas.errors import ConfigError, DatasetError, MidasError
from midas.io import read_input, write_atomic
from midas.names import DEFAULT_DATASETS_DIR, SUITE_NAMES
from midas.provenance import versions
from midas.roads.network import RoadNetwork
from midas.scenarios.collision import collision_episodes
from midas.scenarios.datasets import (
    Dataset,
    EpisodeRecord,
    dataset_from_bytes,
    dataset_to_bytes,
    load_dataset,
)
from midas.scenarios.fleet import fleet_episodes
from midas.scenarios.generic import GenericEpisodes
from midas.scenarios.interaction import Block, InteractionEpisodes
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.validate import short_repr

SUITE_FORMAT = "midas-suite"
SUITE_VERSION = 1
COLLISION_AGENT_COUNTS: tuple[int, ...] = (5, 10, 15, 20, 25)
#: The validation set's 100 interaction episodes, in the proportions of the paper's 1917 (basic
#: blocks rounded to whole sign patterns).
VALIDATION_COUNTS: Mapping[Block, int] = {
    (1, "essential"): 6,
    (1, "basic"): 14,
    (2, "essential"): 20,
    (2, "basic"): 40,
    (3, "essential"): 4,
    (3, "basic"): 16,
}


@dataclass(frozen=True)
class SuiteSizes:
    """Sizes of the suite (the paper's by default; smaller ones for tests)."""

    collision_per_count: int = 200
    interaction_test: int = 381
    generic_test: int = 250
    interaction_in_test: int = 250
    generic_validation: int = 100
    #: Fleet episodes of each agent count of :data:`~midas.scenarios.fleet.FLEET_AGENT_COUNTS`
    #: in ``fleet-validation`` and ``fleet-test``.
    fleet_validation_per_count: int = 25
    fleet_test_per_count: int = 64
    #: Interaction episodes per (setting, variant) block (None: the paper's 1917).
    interaction_counts: Mapping[Block, int] | None = None
    #: The validation set's interaction episodes per block (None: :data:`VALIDATION_COUNTS`).
    validation_counts: Mapping[Block, int] | None = None

    def __post_init__(self) -> None:
        for name in (
            "collision_per_count",
            "interaction_test",
            "generic_test",
            "interaction_in_test",
            "generic_validation",
            "fleet_validation_per_count",
            "fleet_test_per_count",
        ):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 0:
                raise ConfigError(f"{name} must be a non-negative integer, got {v!r}")
        if self.interaction_in_test > self.interaction_test:
            raise ConfigError("interaction_in_test cannot exceed interaction_test")


def generic_record(network: RoadNetwork, spec: EpisodeSpec, ep_id: str, kind: str) -> EpisodeRecord:
    """The record of a generic or collision episode: labelled by the intersection of the ego's
    second lane (its route is predecessor, intersection lane, successors)."""
    inter = network.intersection_of_lane[spec.ego.route[1]]
    return EpisodeRecord(ep_id, kind, spec, inter, network.intersection(inter).kind)


def _stratified_split(
    keys: Sequence[Any], n_test: int, rng: np.random.Generator
) -> tuple[list[int], list[int]]:
    """Split indices into (train, test) with ``n_test`` test items, proportionally per key."""
    blocks: dict[Any, list[int]] = {}
    for i, key in enumerate(keys):
        blocks.setdefault(key, []).append(i)
    total = len(keys)
    if n_test > total:
        raise ConfigError(f"cannot take {n_test} test episodes out of {total}")
    exact = {k: n_test * len(v) / total for k, v in blocks.items()}
    quota = {k: int(np.floor(x)) for k, x in exact.items()}
    short = n_test - sum(quota.values())
    for k in sorted(blocks, key=lambda k: (-(exact[k] - quota[k]), str(k)))[:short]:
        quota[k] += 1
    train: list[int] = []
    test: list[int] = []
    for key in sorted(blocks, key=str):
        members = [blocks[key][j] for j in rng.permutation(len(blocks[key]))]
        test.extend(members[: quota[key]])
        train.extend(members[quota[key] :])
    return sorted(train), sorted(test)


def _interaction_records(episodes: Sequence[Any], prefix: str) -> list[EpisodeRecord]:
    return [
        EpisodeRecord(
            f"{prefix}-{k:04d}",
            "interaction",
            ep.spec,
            ep.intersection,
            ep.intersection_kind,
            ep.setting,
            ep.variant,
            ep.addon,
        )
        for k, ep in enumerate(episodes)
    ]


#: How many stages :func:`build_suite_datasets` reports: the collision episodes of each agent
#: count, the interaction episodes, the generic ones, the validation interaction episodes, the
#: fleet episodes.
BUILD_STAGES = len(COLLISION_AGENT_COUNTS) + 4


def build_suite_datasets(
    network: RoadNetwork,
    seed: int = 0,
    sim: SimConfig | None = None,
    sizes: SuiteSizes | None = None,
    progress: Callable[[int], object] | None = None,
) -> dict[str, Dataset]:
    """The suite's data sets, in memory (see the module docstring). ``progress``, if given, is
    called with 1 as each of the :data:`BUILD_STAGES` stages ends."""
    sim = sim if sim is not None else SimConfig()
    sizes = sizes if sizes is not None else SuiteSizes()
    if not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    # Children of one SeedSequence: a stream added later leaves the earlier ones' bytes as they
    # were (child k is the same whatever the count spawned).
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(12)]
    generic = GenericEpisodes(network, sim)
    interactions = InteractionEpisodes(network, sim, generic)
    map_hash = network.content_hash()

    def dataset(name: str, records: list[EpisodeRecord]) -> Dataset:
        return Dataset(name, network.name, map_hash, seed, tuple(records))

    # What the map cannot give is refused before any work (the collision episodes take a while).
    val_counts = VALIDATION_COUNTS if sizes.validation_counts is None else sizes.validation_counts
    interactions.check_counts(sizes.interaction_counts)
    interactions.check_counts(val_counts)

    def stage_done() -> None:
        if progress is not None:
            progress(1)

    collision: list[EpisodeRecord] = []
    for stream, n in zip(streams[:5], COLLISION_AGENT_COUNTS, strict=True):
        specs = collision_episodes(generic, stream, n, sizes.collision_per_count)
        collision.extend(
            generic_record(network, s, f"collision-{n:02d}-{k:03d}", "collision")
            for k, s in enumerate(specs)
        )
        stage_done()
    inter = interactions.build(streams[5], sizes.interaction_counts)
    stage_done()
    inter_records = _interaction_records(inter, "interaction")
    train_idx, test_idx = _stratified_split(
        [(r.setting, r.variant) for r in inter_records], sizes.interaction_test, streams[6]
    )
    test_interaction = [inter_records[i] for i in test_idx]
    in_test = sorted(streams[6].permutation(len(test_interaction))[: sizes.interaction_in_test])
    generic_test = [
        generic_record(network, generic.draw(streams[7]), f"generic-test-{k:03d}", "generic")
        for k in range(sizes.generic_test)
    ]
    generic_val = [
        generic_record(network, generic.draw(streams[8]), f"generic-val-{k:03d}", "generic")
        for k in range(sizes.generic_validation)
    ]
    stage_done()
    inter_val = _interaction_records(interactions.build(streams[9], val_counts), "interaction-val")
    stage_done()
    fleet = {
        name: [
            generic_record(network, spec, f"{prefix}-{n:02d}-{k % per_count:03d}", "generic")
            for k, (n, spec) in enumerate(fleet_episodes(generic, stream, per_count))
        ]
        for name, prefix, stream, per_count in (
            ("fleet-validation", "fleet-val", streams[10], sizes.fleet_validation_per_count),
            ("fleet-test", "fleet-test", streams[11], sizes.fleet_test_per_count),
        )
    }
    stage_done()
    return {
        "train-collision": dataset("train-collision", collision),
        "train-interaction": dataset("train-interaction", [inter_records[i] for i in train_idx]),
        "validation": dataset("validation", generic_val + inter_val),
        "test": dataset("test", generic_test + [test_interaction[i] for i in in_test]),
        "test-interaction": dataset("test-interaction", test_interaction),
        **{name: dataset(name, records) for name, records in fleet.items()},
    }


def build_suite(
    out_dir: str | os.PathLike[str] = DEFAULT_DATASETS_DIR,
    seed: int = 0,
    network: RoadNetwork | None = None,
    sizes: SuiteSizes | None = None,
) -> dict[str, Any]:
    """Build the suite and write it to ``out_dir``; returns the manifest.

    Files are written atomically, the manifest last, so a suite whose manifest exists is whole.
    """
    from midas.roads.resolve import builtin_map

    network = network if network is not None else builtin_map()
    return write_suite(out_dir, build_suite_datasets(network, seed, sizes=sizes), seed, network)


def write_suite(
    out_dir: str | os.PathLike[str],
    datasets: Mapping[str, Dataset],
    seed: int,
    network: RoadNetwork,
) -> dict[str, Any]:
    """Write data sets as a suite (gzipped files, then ``manifest.json``); returns the manifest."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Any] = {}
    for name, ds in datasets.items():
        data = dataset_to_bytes(ds, compress=True)
        filename = f"{name}.json.gz"
        write_atomic(out / filename, data)
        kinds: dict[str, int] = {}
        for e in ds.episodes:
            kinds[e.kind] = kinds.get(e.kind, 0) + 1
        files[name] = {
            "file": filename,
            "episodes": len(ds),
            "kinds": kinds,
            "content_hash": ds.content_hash(),
            "file_sha256": hashlib.sha256(data).hexdigest(),
        }
    manifest = {
        "format": SUITE_FORMAT,
        "version": SUITE_VERSION,
        "seed": seed,
        "map": network.name,
        "map_hash": network.content_hash(),
        "versions": versions(("midas", "numpy", "numba")),
        "datasets": files,
    }
    write_atomic(out / "manifest.json", (json.dumps(manifest, indent=1) + "\n").encode())
    return manifest


def suite_files() -> tuple[str, ...]:
    """The files :func:`write_suite` writes for the standard suite, the manifest last."""
    return (*(f"{name}.json.gz" for name in SUITE_NAMES), "manifest.json")


def existing_suite(out_dir: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The manifest of the suite in ``out_dir`` (None when there is none); a manifest that does
    not read as one comes back as ``{}``: something is there, of unknown seed."""
    path = Path(out_dir) / "manifest.json"
    if not path.is_file():
        return None
    try:
        manifest = json.loads(read_input(path, "suite manifest"))
    except (MidasError, UnicodeDecodeError, ValueError, RecursionError):
        return {}
    return manifest if isinstance(manifest, dict) else {}


def load_suite_dataset(
    name_or_path: str,
    network: RoadNetwork,
    datasets_dir: str | os.PathLike[str] = DEFAULT_DATASETS_DIR,
    sim: SimConfig | None = None,
) -> Dataset:
    """A suite data set by name (looked up in ``datasets_dir``) or a data-set file by path."""
    if name_or_path not in SUITE_NAMES:
        if not Path(name_or_path).exists() and not any(c in name_or_path for c in "/\\."):
            raise DatasetError(
                f"{name_or_path!r} is neither a suite data set ({', '.join(SUITE_NAMES)}) nor a "
                "data-set file"
            )
        return load_dataset(name_or_path, network, sim)
    directory = Path(datasets_dir)
    manifest_path = directory / "manifest.json"
    if not manifest_path.is_file():
        raise DatasetError(
            f"no suite in {directory} (missing manifest.json): run `midas datasets build "
            f"--out {directory}` first, or pass a data-set file"
        )
    try:
        manifest = json.loads(read_input(manifest_path, "suite manifest", DatasetError))
        version = manifest.get("version")
        if (
            manifest.get("format") != SUITE_FORMAT
            or type(version) is not int
            or version != SUITE_VERSION
        ):
            raise DatasetError(
                f"{manifest_path}: not a suite manifest of this release (format "
                f"{manifest.get('format')!r}, version {manifest.get('version')!r}; expected "
                f"{SUITE_FORMAT!r}, version {SUITE_VERSION})"
            )
        entries = manifest["datasets"]
        if isinstance(entries, dict) and name_or_path not in entries:
            raise DatasetError(
                f"the suite in {directory} has no data set {name_or_path!r} (an earlier release "
                f"built it): run `midas datasets build --out {directory}` to add it"
            )
        entry = entries[name_or_path]
        filename = entry["file"]
        if not isinstance(filename, str) or Path(filename).name != filename:
            raise DatasetError(
                f"{manifest_path}: field 'datasets.{name_or_path}.file' is not a file name"
            )
    except DatasetError:
        raise  # already names the manifest and the field
    except KeyError as exc:
        raise DatasetError(f"{manifest_path}: malformed manifest (no field {exc})") from None
    except (
        ValueError,  # bad JSON or UTF-8, an integer of too many digits
        TypeError,
        AttributeError,
        RecursionError,
    ) as exc:
        raise DatasetError(f"{manifest_path}: malformed manifest ({exc!r})") from None
    path = directory / filename
    data = read_input(path, "data set", DatasetError)
    if "file_sha256" in entry and hashlib.sha256(data).hexdigest() != entry["file_sha256"]:
        raise DatasetError(f"{path}: its SHA-256 does not match {manifest_path}")
    ds = dataset_from_bytes(data, network, sim, source=str(path))
    if ds.content_hash() != entry.get("content_hash"):
        raise DatasetError(f"{path}: its content hash does not match {manifest_path}")
    if "episodes" in entry and entry["episodes"] != len(ds):
        raise DatasetError(
            f"{path}: {len(ds)} episodes, {manifest_path} says {short_repr(entry['episodes'])}"
        )
    return ds


class TrainingMix:
    """The paper's training mix: 25% generic (drawn on the fly), 25% collision, 50% interaction.

    A collision episode is drawn by first choosing one of the collision sets uniformly (a set: the
    collision episodes with one number of agents, in increasing order), then an episode of it.
    """

    def __init__(
        self,
        generic: GenericEpisodes,
        collision: Dataset,
        interaction: Dataset,
        fractions: tuple[float, float, float] = (0.25, 0.25, 0.5),
    ) -> None:
        if len(fractions) != 3 or any(f < 0 for f in fractions) or abs(sum(fractions) - 1) > 1e-9:
            raise ConfigError(
                f"fractions (generic, collision, interaction) must be ≥ 0 and sum to 1, got {fractions}"
            )
        if fractions[1] > 0 and len(collision) == 0:
            raise ConfigError("the training mix needs collision episodes")
        if fractions[2] > 0 and len(interaction) == 0:
            raise ConfigError("the training mix needs interaction episodes")
        self.generic = generic
        self.fractions = fractions
        self.interaction = interaction.specs
        sets: dict[int, list[EpisodeSpec]] = {}
        for e in collision.episodes:
            sets.setdefault(len(e.spec.agents), []).append(e.spec)
        self.collision_sets = [sets[k] for k in sorted(sets)]

    def draw(self, rng: np.random.Generator) -> tuple[str, EpisodeSpec]:
        """(kind, episode) of the next training episode."""
        u = float(rng.random())
        g, c, _ = self.fractions
        if u < g:
            return "generic", self.generic.draw(rng)
        if u < g + c:
            chosen = self.collision_sets[int(rng.integers(len(self.collision_sets)))]
            return "collision", chosen[int(rng.integers(len(chosen)))]
        return "interaction", self.interaction[int(rng.integers(len(self.interaction)))]
