"""Episode data-set files: a versioned, hashed, validated JSON format (optionally gzipped).

Format (``"format": "midas-episodes"``, ``"version": 1``)::

    {
      "format": "midas-episodes",
      "version": 1,
      "name": "test",
      "map": "neighborhood",
      "map_hash": "<sha256 of the map's canonical form>",
      "seed": 0,
      "episodes": [
        {"id": "generic-0007", "kind": "generic", "intersection": "t4",
         "intersection_kind": "t-intersection", "setting": null, "variant": null, "addon": false,
         "spec": {"ego": {"route": ["B3", "B10", "B0", "A3"], "start_s": 10.5, "beta": 0.3,
                          "agent_id": 0},
                  "agents": [...], "ego_priority": 3.5, "seed": 1234}},
        ...
      ],
      "content_hash": "<sha256 of the canonical JSON of the episodes>"
    }

``kind`` is ``generic``, ``collision`` or ``interaction``; ``setting`` (1–3), ``variant``
(``essential`` or ``basic``) and ``addon`` describe interaction episodes. A path ending in ``.gz``
is gzip-compressed (with a zero timestamp, so the same content gives the same bytes). Loading
checks the format, version, every field of every record, the episodes against the map (lanes,
joined routes, start offsets, β, ids), and the content hash; an error names the file, the record
and the field.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import os
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from midas.errors import ConfigError, DatasetError, MapError, MidasError, SpecError
from midas.io import MAX_DECOMPRESSED_BYTES, read_input, write_atomic
from midas.names import INTERACTION_VARIANTS, INTERSECTION_KINDS, TIE_BREAKS
from midas.roads.network import RoadNetwork
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import World
from midas.validate import is_version, short_repr

DATASET_FORMAT = "midas-episodes"
DATASET_VERSION = 1
EPISODE_KINDS: tuple[str, ...] = ("generic", "collision", "interaction")
#: Stream of the episode seed's draws of the ``original`` tie-break (apart from the episode's).
_TIE_BREAK_STREAM = 0x71E


@dataclass(frozen=True)
class EpisodeRecord:
    """One episode of a data set, with what it is.

    Attributes:
        id: Unique within its data set.
        kind: ``generic``, ``collision`` or ``interaction``.
        spec: The episode.
        intersection: The intersection the ego's route crosses (where the interaction happens).
        intersection_kind: Its kind.
        setting: Interaction setting 1–3 (None otherwise).
        variant: ``essential`` (simultaneous arrival) or ``basic`` (perturbed), interaction only.
        addon: Whether extra generic agents were added (interaction only; False otherwise).
    """

    id: str
    kind: str
    spec: EpisodeSpec
    intersection: str
    intersection_kind: str
    setting: int | None = None
    variant: str | None = None
    addon: bool = False

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form."""
        return {
            "id": self.id,
            "kind": self.kind,
            "intersection": self.intersection,
            "intersection_kind": self.intersection_kind,
            "setting": self.setting,
            "variant": self.variant,
            "addon": self.addon,
            "spec": self.spec.to_dict(),
        }


def with_tie_break(spec: EpisodeSpec, mode: str) -> EpisodeSpec:
    """``spec`` under tie-break ``mode`` (:data:`midas.names.TIE_BREAKS`).

    ``uniform`` is the episode as built (the ego's rank drawn among the agents'). ``original``
    re-ranks the ego as the authors' implementation did: a pseudo-id P uniform in 0 … 25 (drawn
    from the episode's seed), and agent k yields to the ego in a tie iff k < P, so that in
    sparse episodes the ego nearly always has priority. Our ranks give the ego priority over the
    agents whose ids exceed its rank, and the ids are a random permutation, so the ego is ranked
    to outrank as many agents, min(n, max(P − 1, 0)) of its n: the ones with the largest ids.

    Raises:
        ConfigError: for an unknown mode.
    """
    if mode == "uniform":
        return spec
    if mode != "original":
        raise ConfigError(f"tie-break must be one of {', '.join(TIE_BREAKS)}, got {mode!r}")
    n = len(spec.agents)
    pseudo_id = int(np.random.default_rng([spec.seed, _TIE_BREAK_STREAM]).integers(0, 26))
    outranked = min(n, max(pseudo_id - 1, 0))
    return replace(spec, ego_priority=n - outranked + 0.5)


@dataclass(frozen=True)
class Dataset:
    """A named list of episodes on one map."""

    name: str
    map_name: str
    map_hash: str
    seed: int
    episodes: tuple[EpisodeRecord, ...]

    def __len__(self) -> int:
        return len(self.episodes)

    @property
    def specs(self) -> list[EpisodeSpec]:
        """The episodes' specs, in order."""
        return [e.spec for e in self.episodes]

    def with_tie_break(self, mode: str) -> Dataset:
        """The data set with every episode under tie-break ``mode`` (:func:`with_tie_break`)."""
        if mode == "uniform":
            return self
        episodes = tuple(replace(r, spec=with_tie_break(r.spec, mode)) for r in self.episodes)
        return replace(self, episodes=episodes)

    def content_hash(self) -> str:
        """SHA-256 of the canonical JSON of the episodes (independent of name and compression)."""
        return _episodes_hash([e.to_dict() for e in self.episodes])

    def subset(self, name: str, indices: Sequence[int]) -> Dataset:
        """A data set of the episodes at ``indices``."""
        return Dataset(
            name, self.map_name, self.map_hash, self.seed, tuple(self.episodes[i] for i in indices)
        )


def _episodes_hash(records: list[dict[str, Any]]) -> str:
    payload = json.dumps(records, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(payload.encode()).hexdigest()


def dataset_to_bytes(dataset: Dataset, compress: bool) -> bytes:
    """The file bytes of ``dataset`` (deterministic: same content, same bytes)."""
    records = [e.to_dict() for e in dataset.episodes]
    doc = {
        "format": DATASET_FORMAT,
        "version": DATASET_VERSION,
        "name": dataset.name,
        "map": dataset.map_name,
        "map_hash": dataset.map_hash,
        "seed": dataset.seed,
        "episodes": records,
        "content_hash": _episodes_hash(records),
    }
    text = json.dumps(doc, separators=(",", ":")).encode()
    if not compress:
        return text
    buffer = io.BytesIO()
    with gzip.GzipFile(fileobj=buffer, mode="wb", mtime=0, filename="") as gz:
        gz.write(text)
    return buffer.getvalue()


def save_dataset(dataset: Dataset, path: str | os.PathLike[str]) -> None:
    """Write ``dataset`` atomically; gzip-compressed when ``path`` ends in ``.gz``."""
    try:
        write_atomic(path, dataset_to_bytes(dataset, str(path).endswith(".gz")))
    except MidasError as exc:
        raise DatasetError(str(exc)) from None


def _field(rec: dict[str, Any], name: str, types: type | tuple[type, ...], where: str) -> Any:
    if name not in rec:
        raise DatasetError(f"{where}: missing field {name!r}")
    value = rec[name]
    if not isinstance(value, types) or (isinstance(value, bool) and bool not in _as_tuple(types)):
        raise DatasetError(f"{where}: field {name!r} has the wrong type ({type(value).__name__})")
    return value


def _as_tuple(types: type | tuple[type, ...]) -> tuple[type, ...]:
    return types if isinstance(types, tuple) else (types,)


def _record(
    rec: Any, position: int, network: RoadNetwork, sim: SimConfig, source: str
) -> EpisodeRecord:
    where = f"{source}: episode {position}"
    if not isinstance(rec, dict):
        raise DatasetError(f"{where}: expected an object")
    ep_id = _field(rec, "id", str, where)
    where = f"{source}: episode {position} ({ep_id!r})"
    kind = _field(rec, "kind", str, where)
    if kind not in EPISODE_KINDS:
        raise DatasetError(f"{where}: field 'kind' must be one of {', '.join(EPISODE_KINDS)}")
    intersection = _field(rec, "intersection", str, where)
    ikind = _field(rec, "intersection_kind", str, where)
    if ikind not in INTERSECTION_KINDS:
        raise DatasetError(
            f"{where}: field 'intersection_kind' must be one of {', '.join(INTERSECTION_KINDS)}"
        )
    setting = _field(rec, "setting", (int, type(None)), where)
    if setting is not None and setting not in (1, 2, 3):
        raise DatasetError(f"{where}: field 'setting' must be 1, 2, 3 or null")
    variant = _field(rec, "variant", (str, type(None)), where)
    if variant is not None and variant not in INTERACTION_VARIANTS:
        raise DatasetError(
            f"{where}: field 'variant' must be one of {', '.join(INTERACTION_VARIANTS)} or null"
        )
    addon = _field(rec, "addon", bool, where)
    if kind == "interaction" and (setting is None or variant is None):
        raise DatasetError(f"{where}: an interaction episode needs its 'setting' and 'variant'")
    if kind != "interaction" and (setting is not None or variant is not None or addon):
        raise DatasetError(
            f"{where}: 'setting', 'variant' and 'addon' describe interaction episodes; this one "
            f"is of kind {kind!r} (they must be null, null and false)"
        )
    spec_data = _field(rec, "spec", dict, where)
    try:
        spec = EpisodeSpec.from_dict(spec_data)
        spec.validate(network, sim)
    except SpecError as exc:
        raise DatasetError(f"{where}: field 'spec': {exc}") from None
    _check_labels(intersection, ikind, spec, network, where)
    return EpisodeRecord(ep_id, kind, spec, intersection, ikind, setting, variant, addon)


def _check_labels(
    intersection: str,
    intersection_kind: str,
    spec: EpisodeSpec,
    network: RoadNetwork,
    where: str,
) -> None:
    """Refuse an intersection label that contradicts the map or the ego's route (results are
    reported by it)."""
    try:
        inter = network.intersection(intersection)
    except MapError:
        raise DatasetError(
            f"{where}: field 'intersection': map {network.name!r} has no intersection "
            f"{intersection!r}"
        ) from None
    if intersection_kind != inter.kind:
        raise DatasetError(
            f"{where}: field 'intersection_kind' is {intersection_kind!r}, but intersection "
            f"{intersection!r} of map {network.name!r} is a {inter.kind}"
        )
    if not set(spec.ego.route) & set(inter.lanes):
        raise DatasetError(
            f"{where}: field 'intersection': the ego's route does not cross intersection "
            f"{intersection!r}"
        )


def dataset_from_bytes(
    data: bytes, network: RoadNetwork, sim: SimConfig | None = None, source: str = "<dataset>"
) -> Dataset:
    """Parse and validate data-set bytes (gzip detected by its magic number)."""
    sim = sim if sim is not None else SimConfig()
    if data[:2] == b"\x1f\x8b":
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(data)) as gz:
                data = gz.read(MAX_DECOMPRESSED_BYTES + 1)
        except (OSError, EOFError, zlib.error) as exc:
            raise DatasetError(f"{source}: corrupt or truncated gzip data ({exc})") from None
        if len(data) > MAX_DECOMPRESSED_BYTES:
            raise DatasetError(
                f"{source}: decompresses to more than {MAX_DECOMPRESSED_BYTES:,} bytes; a data "
                "set is at most that"
            )
    try:
        doc = json.loads(data)
    except (ValueError, RecursionError) as exc:  # also an integer of too many digits
        raise DatasetError(
            f"{source}: not valid JSON, the file is corrupt or truncated ({exc})"
        ) from None
    if not isinstance(doc, dict):
        raise DatasetError(f"{source}: the top level must be a JSON object")
    if doc.get("format") != DATASET_FORMAT:
        raise DatasetError(
            f"{source}: field 'format' must be {DATASET_FORMAT!r}, got {doc.get('format')!r}"
        )
    if not is_version(doc.get("version"), (DATASET_VERSION,)):
        raise DatasetError(
            f"{source}: unsupported data-set version {short_repr(doc.get('version'))} "
            f"(this release reads version {DATASET_VERSION})"
        )
    where = source
    name = _field(doc, "name", str, where)
    map_name = _field(doc, "map", str, where)
    map_hash = _field(doc, "map_hash", str, where)
    seed = _field(doc, "seed", int, where)
    raw = _field(doc, "episodes", list, where)
    expected = _field(doc, "content_hash", str, where)
    if map_hash != network.content_hash():
        raise DatasetError(
            f"{source}: made for map {map_name!r} with hash {map_hash[:12]}…, but the map given is "
            f"{network.name!r} with hash {network.content_hash()[:12]}…"
        )
    if _episodes_hash(raw) != expected:
        raise DatasetError(
            f"{source}: content hash mismatch: the episodes were edited or corrupted"
        )
    episodes = tuple(_record(rec, k, network, sim, source) for k, rec in enumerate(raw))
    ids = [e.id for e in episodes]
    if len(set(ids)) != len(ids):
        raise DatasetError(f"{source}: episode ids are not unique")
    _check_start_contacts(episodes, network, sim, source)
    return Dataset(name, map_name, map_hash, seed, episodes)


def _check_start_contacts(
    episodes: Sequence[EpisodeRecord], network: RoadNetwork, sim: SimConfig, source: str
) -> None:
    """Refuse an episode two of whose vehicles start on top of each other (they would collide
    at the first step: a result of nothing); checked in one compiled pass."""
    if not episodes:
        return
    world = World(network, sim, num_worlds=1)
    found = world.start_contacts(world.pack([e.spec for e in episodes], validate=False))
    bad = np.flatnonzero(found[:, 0] >= 0)
    if bad.size:
        e = int(bad[0])
        spec = episodes[e].spec
        who = ["the ego" if k == 0 else f"agent {spec.vehicles[k].agent_id}" for k in found[e]]
        raise DatasetError(
            f"{source}: episode {episodes[e].id!r}: {who[0]} and {who[1]} overlap where they "
            f"start (footprints touching: they would collide at once)"
            + (f"; {bad.size - 1} more episodes too" if bad.size > 1 else "")
        )


def load_dataset(
    path: str | os.PathLike[str], network: RoadNetwork, sim: SimConfig | None = None
) -> Dataset:
    """Load and validate a data-set file (see the module docstring)."""
    p = Path(path)
    data = read_input(p, "data set", DatasetError)
    return dataset_from_bytes(data, network, sim, source=str(p))
