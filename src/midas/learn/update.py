"""One gradient step of the twin-network DQN variants."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from contextlib import AbstractContextManager
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from midas.learn.replay import Batch
from midas.learn.targets import TDRule, td_targets

Forward = Callable[[Tensor, Tensor, Tensor], Tensor]


def make_optimizer(parameters: Iterable[Tensor], lr: float) -> torch.optim.Adam:
    """The learners' Adam: the fused implementation (one kernel for all parameters, several
    times faster than the for-loop on CPUs: ``benchmarks/RESULTS.md``)."""
    return torch.optim.Adam(parameters, lr=lr, fused=True)


def soft_update(target: torch.nn.Module, source: torch.nn.Module, rate: float) -> None:
    """target ← rate·source + (1 − rate)·target, parameter by parameter (the lagged copies'
    soft update with rate τ; the policy's Polyak average with rate 1 − decay)."""
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters(), strict=True):
            t.lerp_(s, rate)


def taken_values(q: Tensor, action: Tensor) -> Tensor:
    """Each head's Q(s, a) of the action taken: q (..., heads, actions), action (...) int64 →
    (..., heads); the leading dimensions are the batch's (and a group's members')."""
    index = action[..., None, None].expand(*action.shape, q.shape[-2], 1)
    return q.gather(-1, index)[..., 0]


def regression_loss(q_taken: Tensor, y: Tensor, loss: str, weight: Tensor | None = None) -> Tensor:
    """Each head's mean ``loss`` (mse or huber) of Q(s, a) against its target over the batch,
    summed over the heads: q_taken and y (B, heads) → a scalar, or (G, B, heads) → (G,), one
    loss per member of a group (:mod:`midas.learn.group`). With ``weight`` (B,) or (G, B) each
    transition's loss counts that much in the mean (prioritized replay's importance sampling)."""
    regression = F.mse_loss if loss == "mse" else F.smooth_l1_loss
    if weight is not None:
        per_transition = regression(q_taken, y, reduction="none") * weight[..., None]
        return per_transition.mean(dim=-2).sum(dim=-1)
    if q_taken.dim() == 2:
        return regression(q_taken[:, 0], y[:, 0]) + regression(q_taken[:, 1], y[:, 1])
    return regression(q_taken, y, reduction="none").mean(dim=-2).sum(dim=-1)


def td_loss(
    online: Forward,
    lagged: Forward,
    batch: Batch,
    rule: TDRule,
    no_grad: Callable[[], AbstractContextManager[Any]] = torch.inference_mode,
    online_next: Forward | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """The regression of both heads' Q(s, a) on ``rule``'s target: (loss, Q(s, a), |δ|), the
    last each transition's TD error |y − Q(s, a)| averaged over the heads (B,), without gradient.

    ``online`` and ``lagged`` map (obs, mask, beta) to Q-values (B, 2, 2); they may be compiled
    forwards of the networks. ``online_next`` (default ``online``) is the online network's forward
    on s′, which needs no gradient (a forward compiled for inference, say). ``rule.loss`` is mse
    or huber, each transition's weighted by ``batch.weight`` where it has one; each transition
    bootstraps with its own ``batch.discount`` (γᵐ), and with ``rule.consistent_bellman`` its
    repeats by the consistent operator, to its fixed point with ``rule.repeat_fixed_point``, and
    with ``rule.advantage_learning`` α > 0 every target loses α times the lagged copy's action
    gap at s, which costs one more lagged forward, on s
    (:func:`midas.learn.targets.td_targets`). The forwards on s′ run under
    ``no_grad``: inference mode (no autograd bookkeeping at all), or ``torch.no_grad`` for tools
    that cannot follow inference tensors (``FlopCounterMode``).

    A group's batch (every field with a leading member dimension G, the forwards mapping it to
    (G, B, 2, 2)) gives one loss per member (G,), Q(s, a) (G, B, 2) and |δ| (G, B).
    """
    q = online(batch.obs, batch.mask, batch.beta)
    q_taken = taken_values(q, batch.action)
    with no_grad():
        q_next_lagged = lagged(batch.next_obs, batch.next_mask, batch.beta)
        # Only the double-Q variants pick the next action with the current parameters.
        needs_online = rule.variant in ("twin", "double")
        if needs_online:
            forward = online if online_next is None else online_next
            q_next = forward(batch.next_obs, batch.next_mask, batch.beta)
        else:
            q_next = q_next_lagged
        heads, actions = q.shape[-2:]
        q_lagged = None
        if rule.advantage_learning > 0.0:
            q_lagged = lagged(batch.obs, batch.mask, batch.beta).reshape(-1, heads, actions)

        def flat(x: Tensor) -> Tensor:  # one batch of transitions (a no-op for one network)
            return x.reshape(-1, *x.shape[batch.action.dim() :])

        y = td_targets(
            rule,
            flat(q_next).view(-1, heads, actions),
            flat(q_next_lagged).view(-1, heads, actions),
            flat(batch.reward),
            flat(batch.terminated),
            flat(batch.discount),
            flat(batch.repeat) if rule.consistent_bellman else None,
            flat(batch.action),
            q_lagged,
        ).view(q_taken.shape)
    y = y.clone()  # an ordinary tensor (the loss keeps its target for the backward pass)
    td_error = (y - q_taken.detach()).abs().mean(dim=-1)
    return regression_loss(q_taken, y, rule.loss, batch.weight), q_taken, td_error


def dqn_update(
    online: Forward,
    lagged: Forward,
    optimizer: torch.optim.Optimizer,
    batch: Batch,
    rule: TDRule,
    grad_clip: float = 0.0,
    parameters: Iterable[torch.nn.Parameter] = (),
    no_grad: Callable[[], AbstractContextManager[Any]] = torch.inference_mode,
    online_next: Forward | None = None,
) -> tuple[float, float, Tensor]:
    """One gradient step of :func:`td_loss` (the arguments are its own); returns (loss, mean
    Q(s, a), each transition's |δ|). ``parameters`` are clipped to ``grad_clip`` (norm) when it
    is > 0."""
    value, q_taken, td_error = td_loss(online, lagged, batch, rule, no_grad, online_next)
    optimizer.zero_grad(set_to_none=True)
    value.backward()  # type: ignore[no-untyped-call]
    if grad_clip > 0:
        torch.nn.utils.clip_grad_norm_(list(parameters), grad_clip)
    optimizer.step()
    return float(value.detach()), float(q_taken.detach().mean()), td_error
