"""TD targets of the twin-network DQN variants (paper section 3.1, eq. 6 and the baselines).

All variants see Q-values (B, 2 heads, 2 actions) of the next observation from the current
parameters (``q_next``) and from their time-lagged copies (``q_next_lagged``), and return the
target of each head (B, 2):

- ``dqn``: each head's own lagged maximum, maxₐ Q̄ᵢ(s′, a).
- ``double``: each head's lagged copy evaluates that head's current greedy action,
  Q̄ᵢ(s′, argmaxₐ Qᵢ(s′, a)) (double Q-learning with a lagged evaluator).
- ``clipped``: the minimum over heads of the lagged maxima, minᵢ maxₐ Q̄ᵢ(s′, a), for both heads.
- ``twin`` (the paper's eq. 6): each head's current greedy action is evaluated by the *other*
  head's lagged copy and the minimum is taken, min_{i≠j} Q̄ᵢ(s′, argmaxₐ Qⱼ(s′, a)), for both.

y = r + γ (1 − terminated) · next. Truncation (the time limit) is not termination: the target
bootstraps through it, and the timeout penalty is part of r. For an n-step transition r is the
discounted sum of its m ≤ n rewards and γ becomes γᵐ (the ``discount`` of each transition).

The consistent Bellman operator (Bellemare et al., "Increasing the Action Gap", AAAI 2016)
changes one case: a transition whose next observation is its observation (a *repeat*: the ego
stood still and nothing in its view moved) bootstraps from the lagged value of the action it
took, Q̄(s, a), instead of the variant's next value. Standing still alone is then worth
r/(1 − γ), not almost V(s), which widens the action gap exactly where a greedy policy stalls.
For ``twin`` and ``clipped`` that value is the minimum over the lagged heads, minᵢ Q̄ᵢ(s, a).
Bootstrapped so, a repeat's value reaches that fixed point only after some 1/(1 − γ) target
updates; with ``fixed_point`` its target is the fixed point itself, r/(1 − γᵐ) for a transition
of m rewards summing to r (the value of keeping the action for good in a view that never
changes), unless the transition terminates.

Advantage learning (the same paper's operator 𝒯_AL, all transitions) widens every action gap:
the target of (s, a) loses α times the lagged copy's advantage of the greedy action over a,
y − α·(maxₐ′ Q̄ᵢ(s, a′) − Q̄ᵢ(s, a)), per head, with 0 ≤ α < 1. The greedy action's target is
unchanged and every other action's falls by α times its gap, so at the fixed point the gaps are
1/(1 − α) times the optimal ones (Bellemare et al., theorem 1: the greedy policy stays optimal).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from midas.errors import ConfigError
from midas.names import TD_VARIANTS


def next_values(variant: str, q_next: Tensor, q_next_lagged: Tensor) -> Tensor:
    """The value of the next observation for each head (B, 2), by ``variant``."""
    if variant == "dqn":
        return q_next_lagged.max(dim=2).values
    if variant == "double":
        a = q_next.argmax(dim=2, keepdim=True)  # (B, 2, 1): each head's greedy action
        return q_next_lagged.gather(2, a)[..., 0]
    if variant == "clipped":
        best = q_next_lagged.max(dim=2).values.min(dim=1, keepdim=True).values
        return best.expand(-1, 2)
    if variant == "twin":
        a = q_next.argmax(dim=2)  # (B, 2)
        # Head 0's lagged copy evaluates head 1's action and vice versa.
        cross = q_next_lagged.gather(2, a.flip(1)[..., None])[..., 0]
        return cross.min(dim=1, keepdim=True).values.expand(-1, 2)
    raise ConfigError(f"unknown TD variant {variant!r}; choose one of: {', '.join(TD_VARIANTS)}")


def repeat_values(variant: str, q_next_lagged: Tensor, action: Tensor) -> Tensor:
    """The consistent operator's value of a repeat (B, 2): the lagged value of the action taken
    (``action`` (B,) int64), per head; for ``twin`` and ``clipped`` the minimum over the heads."""
    taken = q_next_lagged.gather(2, action[:, None, None].expand(-1, 2, 1))[..., 0]
    if variant in ("twin", "clipped"):
        return taken.min(dim=1, keepdim=True).values.expand(-1, 2)
    return taken


@dataclass(frozen=True)
class TDRule:
    """How a TD update forms its target and regresses on it: passed whole from the run's
    settings (:meth:`of` a :class:`~midas.learn.config.TrainConfig`) through the learner to
    :func:`midas.learn.update.td_loss` and :func:`td_targets`, so that a new option is a field
    here and its use, not an argument threaded through every call.

    Attributes:
        variant: The TD target (:data:`TD_VARIANTS`).
        loss: The regression loss, ``mse`` or ``huber``.
        consistent_bellman: Repeats (the action taken again) bootstrap by the consistent operator.
        repeat_fixed_point: ... to its fixed point (with ``consistent_bellman``).
        advantage_learning: α ≥ 0: each target loses α times the lagged copy's action gap at s.
    """

    variant: str = "twin"
    loss: str = "mse"
    consistent_bellman: bool = False
    repeat_fixed_point: bool = False
    advantage_learning: float = 0.0

    @classmethod
    def of(cls, config: Any) -> TDRule:
        """The rule of a run's settings (any object with these fields: a ``TrainConfig``)."""
        return cls(**{f.name: getattr(config, f.name) for f in dataclasses.fields(cls)})


def td_targets(
    rule: TDRule,
    q_next: Tensor,
    q_next_lagged: Tensor,
    reward: Tensor,
    terminated: Tensor,
    discount: float | Tensor,
    repeat: Tensor | None = None,
    action: Tensor | None = None,
    q_lagged: Tensor | None = None,
) -> Tensor:
    """y (B, 2) = r + γ (1 − terminated) · next value, one target per head (no gradient), by
    ``rule``'s variant.

    ``discount`` is γ, or each transition's γᵐ (B,). With ``rule.consistent_bellman``,
    ``repeat`` (B,) bool and ``action`` (B,) int64, the repeats bootstrap by the consistent
    operator, or with ``rule.repeat_fixed_point`` take its fixed point as their target. With
    ``rule.advantage_learning`` α > 0, ``q_lagged`` (B, 2, 2) the lagged copies' Q-values of the
    observation itself and ``action`` the actions taken, each head's target loses
    α·(maxₐ′ Q̄ᵢ(s, a′) − Q̄ᵢ(s, a)) (module docstring).
    """
    variant, fixed_point = rule.variant, rule.repeat_fixed_point
    advantage_learning = rule.advantage_learning
    if not rule.consistent_bellman:
        repeat = None
    with torch.no_grad():
        nxt = next_values(variant, q_next, q_next_lagged)
        if repeat is not None and not fixed_point:
            if action is None:
                raise ConfigError("the consistent operator needs the actions taken")
            consistent = repeat_values(variant, q_next_lagged, action)
            nxt = torch.where(repeat[:, None], consistent, nxt)
        keep = (1.0 - terminated.to(nxt.dtype))[:, None]
        if isinstance(discount, Tensor):
            discount = discount[:, None]
        y = reward[:, None] + discount * keep * nxt
        if repeat is not None and fixed_point:
            still = (repeat & (terminated == 0))[:, None]
            y = torch.where(still, reward[:, None] / (1.0 - discount), y)
        if advantage_learning > 0.0:
            if q_lagged is None or action is None:
                raise ConfigError(
                    "advantage learning needs the lagged Q-values of s and the actions taken"
                )
            taken = q_lagged.gather(2, action[:, None, None].expand(-1, 2, 1))[..., 0]
            y = y - advantage_learning * (q_lagged.max(dim=2).values - taken)
        return y
