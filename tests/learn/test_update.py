"""One DQN update: the forwards it makes and the modes they run in."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import torch
from torch import Tensor

from midas.bench.train import collect_transitions
from midas.learn.networks import make_network
from midas.learn.replay import Batch
from midas.learn.update import dqn_update, make_optimizer, soft_update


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
    loss, _, _ = dqn_update(net, lagged, optimizer, batch, "twin", **kwargs)  # type: ignore[arg-type]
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


def test_soft_update_by_hand() -> None:
    target, source = torch.nn.Linear(2, 1), torch.nn.Linear(2, 1)
    with torch.no_grad():
        target.weight.copy_(torch.tensor([[1.0, 2.0]]))
        target.bias.fill_(4.0)
        source.weight.copy_(torch.tensor([[3.0, -2.0]]))
        source.bias.fill_(0.0)
    soft_update(target, source, 0.25)  # 0.25 · source + 0.75 · target
    assert torch.equal(target.weight, torch.tensor([[1.5, 1.0]]))
    assert torch.equal(target.bias, torch.tensor([3.0]))
    assert torch.equal(source.weight, torch.tensor([[3.0, -2.0]]))


def test_huber_loss_bounds_the_gradient_of_a_large_error() -> None:
    """On a batch whose targets are far off, the Huber loss is linear in the error (each head's
    smooth L1 with δ = 1), the squared loss quadratic."""
    net, lagged, batch = _setup(2)
    huber, mse = copy.deepcopy(net), copy.deepcopy(net)
    far = dataclasses.replace(batch, reward=batch.reward + 1000.0)
    loss_huber, _, _ = dqn_update(
        huber, lagged, make_optimizer(huber.parameters(), 0.0), far, "dqn", loss="huber"
    )
    loss_mse, _, _ = dqn_update(mse, lagged, make_optimizer(mse.parameters(), 0.0), far, "dqn")
    assert 2 * 900 < loss_huber < 2 * 1100
    assert loss_mse > 2 * 900**2
