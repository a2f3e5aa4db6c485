"""Scenario generators: episodes to start worlds from."""

from midas.scenarios.generic import GenericConfig, GenericEpisodes

__all__ = ["GenericConfig", "GenericEpisodes"]
