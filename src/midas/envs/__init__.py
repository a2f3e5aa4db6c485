"""Gymnasium (and, later, PettingZoo) adapters. Importing this module registers the env ids:

- ``midas/Neighborhood-v0``: :class:`~midas.envs.gym.NeighborhoodEnv`, with a native vector env
  (``gymnasium.make_vec("midas/Neighborhood-v0", num_envs=B, vectorization_mode="vector_entry_point")``).

``gymnasium.make("midas.envs:midas/Neighborhood-v0")`` imports and registers in one call.
"""

import gymnasium

from midas.envs.gym import NeighborhoodEnv, NeighborhoodVectorEnv

ENV_ID = "midas/Neighborhood-v0"


def register_envs() -> None:
    """Register the project's env ids with Gymnasium (idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="midas.envs.gym:NeighborhoodEnv",
            vector_entry_point="midas.envs.gym:NeighborhoodVectorEnv",
        )


register_envs()

__all__ = ["ENV_ID", "NeighborhoodEnv", "NeighborhoodVectorEnv", "register_envs"]
