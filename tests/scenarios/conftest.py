"""Shared fixtures of the scenario tests."""

from __future__ import annotations

import pytest

from midas.roads import RoadNetwork, builtin_map
from midas.scenarios import GenericEpisodes


@pytest.fixture(scope="session")
def neighborhood() -> RoadNetwork:
    """The built-in ``neighborhood`` map."""
    return builtin_map()


@pytest.fixture(scope="session")
def episodes(neighborhood: RoadNetwork) -> GenericEpisodes:
    """The generic episode generator with default settings."""
    return GenericEpisodes(neighborhood)
