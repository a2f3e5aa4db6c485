"""Scenario generators (generic, collision, interaction), data-set files and the standard suite."""

from midas.names import SUITE_NAMES
from midas.scenarios.collision import collision_episodes
from midas.scenarios.datasets import Dataset, EpisodeRecord, load_dataset, save_dataset
from midas.scenarios.generic import GenericConfig, GenericEpisodes
from midas.scenarios.interaction import PAPER_COUNTS, InteractionEpisode, InteractionEpisodes
from midas.scenarios.sites import ConflictSite, conflict_sites
from midas.scenarios.suite import TrainingMix, build_suite, load_suite_dataset

__all__ = [
    "PAPER_COUNTS",
    "SUITE_NAMES",
    "ConflictSite",
    "Dataset",
    "EpisodeRecord",
    "GenericConfig",
    "GenericEpisodes",
    "InteractionEpisode",
    "InteractionEpisodes",
    "TrainingMix",
    "build_suite",
    "collision_episodes",
    "conflict_sites",
    "load_dataset",
    "load_suite_dataset",
    "save_dataset",
]
