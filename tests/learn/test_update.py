"""One DQN update: the forwards it makes and the modes they run in."""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import Tensor

from midas.bench.train import collect_transitions
from midas.learn.networks import make_network
from midas.learn.replay import Batch
from midas.learn.update import dqn_update, make_optimizer


def _setup(seed: int = 0) -> tuple[torch.nn.Module, torch.nn.Module, Batch]:
    torch.manual_seed(seed)
    net = make_network("deepset", 26, 31)
    lagged = copy.deepcopy(net).requires_grad_(False)
    batch = collect_transitions(count=32, num_worlds=8, seed=seed).sample(
        16, np.random.default_rng(seed)
    )
    return net, lagged, batch


def _update(net: torch.nn.Module, lagged: torch.nn.Module, batch: Batch, **kwargs: object) -> float:
    optimizer = make_optimizer(net.parameters(), 1e-3)
    loss, _ = dqn_update(net, lagged, optimizer, batch, "twin", 0.99, **kwargs)  # type: ignore[arg-type]
    return loss


def test_the_online_forward_on_next_states_may_be_given_apart() -> None:
    net, lagged, batch = _setup()
    reference = copy.deepcopy(net)
    calls: list[tuple[Tensor, bool]] = []

    def online_next(obs: Tensor, mask: Tensor, beta: Tensor) -> Tensor:
        calls.append((obs, torch.is_inference_mode_enabled()))
        out: Tensor = net(obs, mask, beta)
        return out

    loss = _update(net, lagged, batch, online_next=online_next)
    assert len(calls) == 1
    assert calls[0][0] is batch.next_obs and calls[0][1], "on s′, in inference mode"
    assert loss == _update(reference, lagged, batch)
    for a, b in zip(net.parameters(), reference.parameters(), strict=True):
        assert torch.equal(a, b)


def test_the_forwards_on_next_states_may_run_under_no_grad_instead() -> None:
    net, lagged, batch = _setup(1)
    reference = copy.deepcopy(net)
    assert _update(net, lagged, batch, no_grad=torch.no_grad) == _update(reference, lagged, batch)
    for a, b in zip(net.parameters(), reference.parameters(), strict=True):
        assert torch.equal(a, b)
