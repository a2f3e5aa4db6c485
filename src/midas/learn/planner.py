"""A trained Q-network as a planner: ``midas eval --planner checkpoint:PATH``."""

from __future__ import annotations

import os

import numpy as np
import torch
from numpy.typing import NDArray

from midas.errors import CheckpointError, ConfigError
from midas.learn.checkpoint import check_finite, load_checkpoint
from midas.learn.networks import NUM_ACTIONS, NUM_HEADS, QNetwork, greedy_actions, make_network
from midas.names import HEAD_RULES, MODELS
from midas.sim import kernels as K
from midas.sim.config import OBSERVATION_FIELDS, SimConfig
from midas.sim.world import World


def q_values(
    network: QNetwork,
    world: World,
    device: torch.device,
    worlds: NDArray[np.intp] | None = None,
) -> torch.Tensor:
    """(W, 2, 2) Q-values of the ego observations of ``worlds`` (indices; None: all B), padded
    to their largest row count."""
    obs, mask, beta = world.obs, world.mask, world.ego_beta
    if worlds is not None:
        obs, mask, beta = obs[worlds], mask[worlds], beta[worlds]
    return observation_q_values(network, obs, mask, beta, device)


def observation_q_values(
    network: QNetwork,
    obs: NDArray[np.float32],
    mask: NDArray[np.bool_],
    beta: NDArray[np.floating],
    device: torch.device,
) -> torch.Tensor:
    """(W, 2, 2) Q-values of W observations (obs (W, N, F), mask (W, N), β (W,)), padded to
    their largest row count."""
    n = max(1, int(mask.sum(axis=1).max(initial=0)))
    obs_t = torch.from_numpy(np.ascontiguousarray(obs[:, :n])).to(device)
    mask_t = torch.from_numpy(np.ascontiguousarray(mask[:, :n])).to(device)
    beta_t = torch.from_numpy(beta.astype(np.float32)).to(device)
    with torch.no_grad():
        q: torch.Tensor = network(obs_t, mask_t, beta_t)
    return q


def require_device(device: str) -> None:
    """Raise :class:`ConfigError` for a CUDA device where torch sees none (torch itself would
    fail later with an AssertionError)."""
    if str(device).startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device {device!r} asked for, but torch sees no CUDA device")


def policy_network(
    model: str, num_rows: int, num_features: int, state: object, where: str | os.PathLike[str]
) -> QNetwork:
    """The ``model`` network holding ``state``, for every policy loader (a checkpoint, a shipped
    policy, an export): the state's entries finite floating-point tensors, fitting the network,
    and its Q-values finite on two probe observations (every feature at +1 and at −1, every row
    present: the extremes of the observation space), so that weights finite but so large that
    every real observation overflows are refused too, instead of a policy whose Q-values are all
    inf (and which then always stops).

    Raises:
        CheckpointError: naming ``where`` and what is wrong.
    """
    check_finite(state, "policy", where)  # type: ignore[arg-type]
    assert isinstance(state, dict)
    network = make_network(model, num_rows, num_features)
    try:
        network.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as exc:
        reason = str(exc).strip().split("\n")[-1].strip()[:200]
        raise CheckpointError(
            f"{where}: parameters do not fit a {model} network ({reason})"
        ) from None
    network.eval()
    probe = torch.ones((2, num_rows, num_features))
    probe[1] = -1.0
    with torch.no_grad():
        q = network(probe, torch.ones((2, num_rows), dtype=torch.bool), torch.tensor([1.0, -1.0]))
    if not bool(torch.isfinite(q).all()):
        raise CheckpointError(
            f"{where}: the network's Q-values overflow (NaN or inf) on a probe observation: its "
            "weights are finite but not a usable policy"
        )
    return network


class QNetworkPlanner:
    """Greedy in the average of the two heads (paper eq. 7), or in their minimum
    (``action_heads`` ``min``, :func:`midas.learn.networks.greedy_actions`).

    A :class:`midas.planners.base.QValuedPlanner`: after each :meth:`act`,
    :attr:`last_q_values` holds the network's (B, 2 heads, 2 actions) Q-values of that call.
    """

    needs_observation = True

    def __init__(
        self,
        network: QNetwork,
        name: str = "q-network",
        device: str = "cpu",
        action_heads: str = "mean",
    ) -> None:
        require_device(device)
        greedy_actions(torch.zeros(1, NUM_HEADS, NUM_ACTIONS), action_heads)  # a known rule
        self.action_heads = action_heads
        self.network = network.eval()
        self.name = name
        self.device = torch.device(device)
        #: (B, 2, 2) float32: Q-values (head, action) of the last :meth:`act`; NaN for the
        #: worlds whose episode was not running; None before the first call.
        self.last_q_values: NDArray[np.float32] | None = None

    @classmethod
    def from_checkpoint(
        cls, path: str | os.PathLike[str], sim: SimConfig, device: str = "cpu"
    ) -> QNetworkPlanner:
        """The policy of a checkpoint written by the trainer, for worlds configured by ``sim``.

        Raises:
            CheckpointError: if the file is not a valid checkpoint, its network was trained on
                observations of another shape or other observation settings
                (:data:`midas.sim.config.OBSERVATION_FIELDS`) than ``sim`` gives, or its
                parameters do not fit its model or are not all finite.
        """
        require_device(device)
        data = load_checkpoint(path)
        shape = (data["num_rows"], data["num_features"])
        if shape != (sim.max_agents, sim.num_features):
            raise CheckpointError(
                f"{path}: the network takes observations of {shape[0]} rows × {shape[1]} features, "
                f"the simulator gives {sim.max_agents} × {sim.num_features}"
            )
        trained = data["sim_config"]
        if isinstance(trained, dict):  # checkpoints record it; a field they lack is not checked
            differ = [
                name
                for name in OBSERVATION_FIELDS
                if name in trained and _plain(trained[name]) != _plain(getattr(sim, name))
            ]
            if differ:
                raise CheckpointError(
                    f"{path}: the network was trained on other observation settings "
                    f"({', '.join(f'{n}: {trained[n]!r}, here {getattr(sim, n)!r}' for n in differ)})"
                )
        model = (
            data["train_config"].get("model") if isinstance(data["train_config"], dict) else None
        )
        if model not in MODELS:
            raise CheckpointError(f"{path}: field 'train_config.model' is {model!r}, not a model")
        # The evaluated policy (a Polyak average where the run kept one); older checkpoints hold
        # only the online network.
        state = data.get("policy", data["network"])
        if not isinstance(state, dict):
            raise CheckpointError(f"{path}: field 'policy' is not a state dict")
        for key in ("network", "lagged", "policy"):  # a NaN anywhere: the file is not sound
            if key in data:
                check_finite(data[key], key, path)
        network = policy_network(model, sim.max_agents, sim.num_features, state, path)
        heads = data["train_config"].get("action_heads", "mean")
        if heads not in HEAD_RULES:
            raise CheckpointError(f"{path}: field 'train_config.action_heads' is {heads!r}")
        return cls(network.to(device), name=f"checkpoint:{path}", device=device, action_heads=heads)

    def act(self, world: World) -> NDArray[np.int8]:
        """(B,) greedy ego actions; the network runs on the worlds whose episode is still
        running only (the others' actions, 0, are never applied)."""
        running = np.flatnonzero(world.state.outcome == K.RUNNING)
        actions = np.zeros(world.num_worlds, np.int8)
        scores = np.full((world.num_worlds, NUM_HEADS, NUM_ACTIONS), np.nan, np.float32)
        if running.size:
            q = q_values(self.network, world, self.device, running)
            actions[running] = greedy_actions(q, self.action_heads).cpu().numpy()
            scores[running] = q.float().cpu().numpy()
        self.last_q_values = scores
        return actions

    def act_on(
        self, obs: NDArray[np.float32], mask: NDArray[np.bool_], beta: NDArray[np.floating]
    ) -> NDArray[np.int64]:
        """(M,) greedy actions of M vehicles from their own observations (obs (M, N, F), mask
        (M, N), β (M,)): the network as a fleet's shared policy
        (:func:`midas.evaluate.fleet.fleet_rollout`)."""
        if not len(obs):
            return np.zeros(0, np.int64)
        q = observation_q_values(self.network, obs, mask, beta, self.device)
        return np.asarray(greedy_actions(q, self.action_heads).cpu().numpy(), np.int64)


def _plain(value: object) -> object:
    """A config value comparable across a checkpoint's round trip (a tuple may come back as a
    list)."""
    return tuple(value) if isinstance(value, list | tuple) else value
