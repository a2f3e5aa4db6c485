"""Learning: attention blocks, the four Q-networks, twin double-DQN targets, replay, the trainer.

The names below are loaded when first used, so that a module of the package that needs no torch
(the model cards, :mod:`midas.learn.cards`; the settings, :mod:`midas.learn.config`) is
imported without it: ``midas policies list`` reads cards in well under a second.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from midas.names import MODELS, PRESETS

if TYPE_CHECKING:
    from midas.learn.config import TrainConfig, preset
    from midas.learn.networks import QNetwork, greedy_actions, make_network
    from midas.learn.planner import QNetworkPlanner
    from midas.learn.targets import td_targets
    from midas.learn.trainer import Trainer

#: Each lazily loaded name and its module.
_LAZY: dict[str, str] = {
    "TrainConfig": "midas.learn.config",
    "preset": "midas.learn.config",
    "QNetwork": "midas.learn.networks",
    "greedy_actions": "midas.learn.networks",
    "make_network": "midas.learn.networks",
    "QNetworkPlanner": "midas.learn.planner",
    "td_targets": "midas.learn.targets",
    "Trainer": "midas.learn.trainer",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'midas.learn' has no attribute {name!r}")


__all__ = [
    "MODELS",
    "PRESETS",
    "QNetwork",
    "QNetworkPlanner",
    "TrainConfig",
    "Trainer",
    "greedy_actions",
    "make_network",
    "preset",
    "td_targets",
]
