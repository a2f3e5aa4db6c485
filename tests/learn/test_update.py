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
from midas.learn.targets import TDRule
from midas.learn.update import (
    dqn_update,
    make_optimizer,
    regression_loss,
    soft_update,
    taken_values,
    td_loss,
)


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
    loss, _, _ = dqn_update(net, lagged, optimizer, batch, TDRule("twin"), **kwargs)  # type: ignore[arg-type]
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
        huber, lagged, make_optimizer(huber.parameters(), 0.0), far, TDRule("dqn", loss="huber")
    )
    loss_mse, _, _ = dqn_update(
        mse, lagged, make_optimizer(mse.parameters(), 0.0), far, TDRule("dqn")
    )
    assert 2 * 900 < loss_huber < 2 * 1100
    assert loss_mse > 2 * 900**2


def test_weighted_regression_loss_by_hand() -> None:
    """Two transitions of squared errors (1, 4) and (9, 0) in the two heads, weights 1 and 0.5:
    each head's weighted mean (1·1 + 0.5·9)/2 = 2.75 and (1·4 + 0)/2 = 2, summed 4.75; all
    weights 1 give the unweighted loss."""
    q = torch.tensor([[1.0, 2.0], [3.0, 0.0]])
    y = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    assert float(regression_loss(q, y, "mse", torch.tensor([1.0, 0.5]))) == 4.75
    ones = regression_loss(q, y, "mse", torch.ones(2))
    assert float(ones) == float(regression_loss(q, y, "mse")) == 7.0
    # A group's (G, B, heads) with weights (G, B): one loss per member.
    grouped = regression_loss(
        torch.stack([q, 2 * q]), torch.zeros(2, 2, 2), "mse", torch.ones(2, 2)
    )
    assert grouped.tolist() == [7.0, 28.0]


def test_td_errors_are_each_transitions_mean_absolute_error_over_the_heads() -> None:
    """Every transition terminal: each head's target is the reward, so |δ| is the mean over the
    heads of |r − Q(s, a)|; weights 0 make the loss 0 and leave the errors as they are."""
    net, lagged, batch = _setup(3)
    ended = dataclasses.replace(batch, terminated=torch.ones_like(batch.terminated))
    _, q_taken, td_error = td_loss(net, lagged, ended, TDRule("twin"))
    with torch.no_grad():
        q = net(batch.obs, batch.mask, batch.beta)
    by_hand = (batch.reward[:, None] - taken_values(q, batch.action)).abs().mean(dim=1)
    torch.testing.assert_close(td_error, by_hand)
    assert td_error.shape == (len(batch.action),) and not td_error.requires_grad
    unweighted = dataclasses.replace(ended, weight=torch.zeros(16))
    zero, _, same = td_loss(net, lagged, unweighted, TDRule("twin"))
    assert float(zero.detach()) == 0.0
    torch.testing.assert_close(same, td_error, rtol=0, atol=0)
    assert q_taken.shape == (16, 2)
