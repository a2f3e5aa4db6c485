"""The built-in maps by name (:func:`builtin_map`), and the map a command names: a built-in map,
a map file, or an example map shipped with the package (:func:`resolve_map`).

Every command's ``--map`` and ``midas map show`` / ``midas map check`` take any of them: a
built-in map's name first, then an existing file, then an example map's name
(:data:`midas.names.EXAMPLE_MAPS`, files of ``midas/roads/maps``); a bare word that is none of
them is refused with the list of names.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from functools import cache
from pathlib import Path

from midas.errors import MapError
from midas.names import BUILTIN_MAPS, DEFAULT_MAP, EXAMPLE_MAPS
from midas.roads.mapfile import MapCheck, check_map_dict, check_map_file, load_map, map_to_dict
from midas.roads.neighborhood import build_neighborhood
from midas.roads.network import RoadNetwork
from midas.roads.twin_roundabouts import build_twin_roundabouts

#: The builder of each built-in map, in the order of :data:`midas.names.BUILTIN_MAPS`.
BUILDERS: dict[str, Callable[[], RoadNetwork]] = {
    "neighborhood": build_neighborhood,
    "twin-roundabouts": build_twin_roundabouts,
}


def builtin_map(name: str = DEFAULT_MAP) -> RoadNetwork:
    """A built-in map by name, built once per process (the same object on every call).

    Raises:
        MapError: for a name that is not one of :data:`midas.names.BUILTIN_MAPS`.
    """
    if name not in BUILDERS:
        raise MapError(
            f"unknown built-in map {name!r}; the built-in maps are: {', '.join(BUILTIN_MAPS)}"
        )
    return _built(name)


@cache
def _built(name: str) -> RoadNetwork:
    # Cached by name alone, so that builtin_map() and builtin_map("neighborhood") are one object.
    return BUILDERS[name]()


def example_map_path(name: str) -> Path:
    """The file of the example map ``name`` (one of :data:`midas.names.EXAMPLE_MAPS`), inside
    the installed package.

    Raises:
        MapError: for a name that is not an example map's.
    """
    if name not in EXAMPLE_MAPS:
        raise MapError(
            f"unknown example map {name!r}; the example maps are: {', '.join(EXAMPLE_MAPS)}"
        )
    return Path(__file__).resolve().parent / "maps" / f"{name}.json"


def resolve_map(name_or_path: str | os.PathLike[str] | None = None) -> RoadNetwork:
    """The map a ``--map`` argument names: None for the default, a built-in map's name, or the
    path of a map file (loaded and validated).

    Raises:
        MapError: for a file that is not a valid map, or a name that is neither a built-in map nor
            an existing file.
    """
    if name_or_path is None:
        return builtin_map()
    text = os.fspath(name_or_path)
    if text in BUILDERS:
        return builtin_map(text)
    if text in EXAMPLE_MAPS and not Path(text).exists():
        return load_map(example_map_path(text))
    unknown = _unknown_name(text)
    if unknown is not None:
        raise MapError(unknown)
    return load_map(text)


def check_map(name_or_path: str | os.PathLike[str]) -> MapCheck:
    """Check a built-in map (in its file form, as a copy of it would be checked) or a map file,
    listing every problem (:func:`midas.roads.mapfile.check_map_file`)."""
    text = os.fspath(name_or_path)
    if text in BUILDERS:
        return check_map_dict(map_to_dict(builtin_map(text)), source=text)
    if text in EXAMPLE_MAPS and not Path(text).exists():
        return check_map_file(example_map_path(text))
    unknown = _unknown_name(text)
    if unknown is not None:
        return MapCheck(text, (unknown,), None)
    return check_map_file(text)


def _unknown_name(text: str) -> str | None:
    """The problem of a map argument that is a bare word, neither a built-in map nor a file."""
    path = Path(text)
    if path.exists() or path.suffix or len(path.parts) != 1:
        return None
    return (
        f"unknown map {text!r}: neither a built-in map ({', '.join(BUILTIN_MAPS)}), an example "
        f"map ({', '.join(EXAMPLE_MAPS)}) nor a map file"
    )
