"""Learning: attention blocks, the four Q-networks, twin double-DQN targets, replay, the trainer."""

from midas.learn.config import TrainConfig, preset
from midas.learn.networks import QNetwork, greedy_actions, make_network
from midas.learn.planner import QNetworkPlanner
from midas.learn.targets import td_targets
from midas.learn.trainer import Trainer
from midas.names import MODELS, PRESETS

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
