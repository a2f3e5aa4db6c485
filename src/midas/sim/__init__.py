"""The batched simulator: episode specs, world state and step, TTC prediction, reward, observation."""

from midas.sim.config import FEATURE_GROUPS, REWARD_TERMS, RewardConfig, SimConfig
from midas.sim.spec import AgentSpec, EpisodeSpec
from midas.sim.state import WorldState
from midas.sim.world import OUTCOMES, World

__all__ = [
    "FEATURE_GROUPS",
    "OUTCOMES",
    "REWARD_TERMS",
    "AgentSpec",
    "EpisodeSpec",
    "RewardConfig",
    "SimConfig",
    "World",
    "WorldState",
]
