"""Learning: attention blocks, the four Q-networks, twin double-DQN targets, replay, the trainer."""

from midas.learn.config import PRESETS, TrainConfig, preset
from midas.learn.networks import MODELS, QNetwork, greedy_actions, make_network
from midas.learn.planner import QNetworkPlanner
from midas.learn.targets import VARIANTS, td_targets
from midas.learn.trainer import Trainer

__all__ = [
    "MODELS",
    "PRESETS",
    "VARIANTS",
    "QNetwork",
    "QNetworkPlanner",
    "TrainConfig",
    "Trainer",
    "greedy_actions",
    "make_network",
    "preset",
    "td_targets",
]
