"""Gymnasium and PettingZoo adapters.

``import midas`` registers the Gymnasium env ids (:func:`register_envs`), with string entry points,
so that neither the simulator (Numba) nor torch is imported before an env is made:

- ``midas/Neighborhood-v0``: :class:`~midas.envs.gym.NeighborhoodEnv`, with a native vector env
  (``gymnasium.make_vec("midas/Neighborhood-v0", num_envs=B, vectorization_mode="vector_entry_point")``);
  ``gymnasium.make("midas/Neighborhood-v0", episodes="test-interaction")`` plays the episodes of
  a data set, in order (``make_vec`` takes ``episodes=`` too and deals them round robin to its
  sub-envs).

The PettingZoo env (PettingZoo has no registry) is :class:`~midas.envs.multi.NeighborhoodParallelEnv`,
also made by ``midas.envs.multi.parallel_env(...)``; it needs the ``multi`` extra
(``pip install 'midas[multi]'``). The classes named here are imported on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium

if TYPE_CHECKING:
    from midas.envs.gym import NeighborhoodEnv, NeighborhoodVectorEnv
    from midas.envs.multi import NeighborhoodParallelEnv

ENV_ID = "midas/Neighborhood-v0"


def register_envs() -> None:
    """Register the project's env ids with Gymnasium (idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="midas.envs.gym:NeighborhoodEnv",
            vector_entry_point="midas.envs.gym:NeighborhoodVectorEnv",
        )


def __getattr__(name: str) -> Any:
    if name in ("NeighborhoodEnv", "NeighborhoodVectorEnv"):
        from midas.envs import gym

        return getattr(gym, name)
    if name == "NeighborhoodParallelEnv":
        from midas.envs import multi

        return multi.NeighborhoodParallelEnv
    raise AttributeError(f"module 'midas.envs' has no attribute {name!r}")


register_envs()

__all__ = [
    "ENV_ID",
    "NeighborhoodEnv",
    "NeighborhoodParallelEnv",
    "NeighborhoodVectorEnv",
    "register_envs",
]
