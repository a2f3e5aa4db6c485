"""A saved Adam state that a resumed run would take without a word is refused
(:func:`midas.learn.checkpoint.optimizer_state_problem`)."""

from __future__ import annotations

import torch

from midas.learn.checkpoint import optimizer_state_problem


def _adam_after_a_step() -> torch.optim.Adam:
    net = torch.nn.Linear(3, 2)
    adam = torch.optim.Adam(net.parameters())
    net(torch.ones(1, 3)).sum().backward()
    adam.step()
    return adam


def _shapes(adam: torch.optim.Optimizer) -> list[tuple[int, ...]]:
    return [tuple(p.shape) for group in adam.param_groups for p in group["params"]]


def test_an_emptied_state_after_updates_is_refused() -> None:
    adam = _adam_after_a_step()
    saved = adam.state_dict()
    assert optimizer_state_problem(_shapes(adam), saved, updates=1) is None
    emptied = {**saved, "state": {}}
    assert optimizer_state_problem(_shapes(adam), emptied, updates=447) == (
        "no moments, after 447 updates (the state was emptied)"
    )
    # Before the first update Adam has no moments yet.
    fresh = torch.optim.Adam(torch.nn.Linear(3, 2).parameters())
    assert optimizer_state_problem(_shapes(fresh), fresh.state_dict(), updates=0) is None
