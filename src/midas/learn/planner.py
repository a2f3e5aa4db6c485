"""A trained Q-network as a planner: ``midas eval --planner checkpoint:PATH``."""

from __future__ import annotations

import os

import numpy as np
import torch
from numpy.typing import NDArray

from midas.errors import CheckpointError
from midas.learn.checkpoint import load_checkpoint
from midas.learn.networks import QNetwork, greedy_actions, make_network
from midas.sim.config import SimConfig
from midas.sim.world import World


def q_values(network: QNetwork, world: World, device: torch.device) -> torch.Tensor:
    """(B, 2, 2) Q-values of every world's ego observation, padded to the largest row count."""
    n = max(1, int(world.mask.sum(axis=1).max()))
    obs = torch.from_numpy(world.obs[:, :n]).to(device)
    mask = torch.from_numpy(np.ascontiguousarray(world.mask[:, :n])).to(device)
    beta = torch.from_numpy(world.ego_beta.astype(np.float32)).to(device)
    with torch.no_grad():
        q: torch.Tensor = network(obs, mask, beta)
    return q


class QNetworkPlanner:
    """Greedy in the average of the two heads (paper eq. 7)."""

    needs_observation = True

    def __init__(self, network: QNetwork, name: str = "q-network", device: str = "cpu") -> None:
        self.network = network.eval()
        self.name = name
        self.device = torch.device(device)

    @classmethod
    def from_checkpoint(
        cls, path: str | os.PathLike[str], sim: SimConfig, device: str = "cpu"
    ) -> QNetworkPlanner:
        """The policy of a checkpoint written by the trainer, for worlds configured by ``sim``.

        Raises:
            CheckpointError: if the file is not a valid checkpoint, or its network was trained on
                observations of another shape than ``sim`` gives.
        """
        data = load_checkpoint(path)
        shape = (int(data["num_rows"]), int(data["num_features"]))
        if shape != (sim.max_agents, sim.num_features):
            raise CheckpointError(
                f"{path}: the network takes observations of {shape[0]} rows × {shape[1]} features, "
                f"the simulator gives {sim.max_agents} × {sim.num_features}"
            )
        model = data["train_config"]["model"]
        network = make_network(model, int(data["num_rows"]), int(data["num_features"]))
        try:
            # The evaluated policy (a Polyak average where the run kept one); older checkpoints
            # hold only the online network.
            network.load_state_dict(data.get("policy", data["network"]))
        except RuntimeError as exc:
            raise CheckpointError(
                f"{path}: parameters do not fit a {model} network ({exc})"
            ) from None
        return cls(network.to(device), name=f"checkpoint:{path}", device=device)

    def act(self, world: World) -> NDArray[np.int8]:
        """(B,) greedy ego actions."""
        q = q_values(self.network, world, self.device)
        return greedy_actions(q).cpu().numpy().astype(np.int8)
