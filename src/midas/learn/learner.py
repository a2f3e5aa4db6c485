"""The learner: the online Q-network, its lagged copy, the evaluated policy, Adam and one update.

A :class:`Learner` is the learning half of a training run (:mod:`midas.learn.trainer` acts,
stores, validates and checkpoints around it) and the unit that ``midas bench train`` times. An
update regresses both heads' Q(s, a) on the variant's TD target (:func:`midas.learn.update.
dqn_update`, with the learner options of :class:`~midas.learn.config.TrainConfig`); every
``target_every`` updates the caller has the lagged copies follow softly (:meth:`Learner.follow`),
and after every update the Polyak average that is the evaluated policy, where ``policy_ema``
asks for one (:meth:`Learner.average`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

import torch

from midas.errors import CheckpointError
from midas.learn.attention_fast import EvaluationOrder
from midas.learn.checkpoint import optimizer_state_problem
from midas.learn.config import TrainConfig
from midas.learn.networks import QNetwork, make_network
from midas.learn.replay import Batch
from midas.learn.targets import TDRule
from midas.learn.update import Forward, dqn_update, make_optimizer, soft_update


def _frozen_copy(network: QNetwork, config: TrainConfig, shape: tuple[int, int]) -> QNetwork:
    """A network of the same model holding ``network``'s weights, without gradients."""
    copy = make_network(config.model, *shape, network.evaluation_order)
    copy = copy.to(next(network.parameters()).device)
    copy.load_state_dict(network.state_dict())
    copy.requires_grad_(False)
    return copy


class Learner:
    """Online network, lagged copy, evaluated policy and Adam for ``config``.

    Args:
        config: The run's settings (model, variant, learning rate, learner options, compile).
        num_rows: Observation rows (the simulator's ``max_agents``).
        num_features: Features per row.
        device: Where the networks live.
        plain: The plain implementation, for benchmarks: the attention blocks evaluated as
            written (``evaluation_order="plain"``, :mod:`midas.learn.attention_fast`) and torch's
            default Adam instead of the fused one.

    Attributes:
        net: The online network (trained).
        lagged: Its time-lagged copy (the targets' evaluator).
        policy: The evaluated policy: ``net`` itself, or a Polyak average of its weights.
        optimizer: Adam over ``net``'s parameters.
        lagged_forward, online_next: The forwards on s′ (no gradient), compiled where
            ``config.compile`` asks.
        compile_fallback: Why compiling failed, if it did (training then went on eager).
        optimizer_state: What :meth:`state_dict` saves as the optimizer's state (seeds trained
            together, :class:`midas.learn.group.TrainerGroup`, supply their member's share of
            the group's optimizer).
    """

    def __init__(
        self,
        config: TrainConfig,
        num_rows: int,
        num_features: int,
        device: torch.device | str = "cpu",
        plain: bool = False,
    ) -> None:
        self.config = config
        #: How the updates form their targets, from the run's settings, passed whole.
        self.rule = TDRule.of(config)
        shape = (num_rows, num_features)
        order: EvaluationOrder = "plain" if plain else "fast"
        self.net: QNetwork = make_network(config.model, *shape, order).to(device)
        self.lagged = _frozen_copy(self.net, config, shape)
        self.policy: QNetwork = self.net
        if config.policy_ema > 0:
            self.policy = _frozen_copy(self.net, config, shape)
        self.lagged_forward: Forward = self.lagged
        self.online_next: Forward = self.net
        self.compile_fallback: str | None = None
        if config.compile:
            self.lagged_forward = torch.compile(self.lagged, dynamic=False)
            self.online_next = torch.compile(self.net, dynamic=False)
        self.optimizer: torch.optim.Optimizer = (
            torch.optim.Adam(self.net.parameters(), lr=config.lr)
            if plain
            else make_optimizer(self.net.parameters(), config.lr)
        )
        self.optimizer_state: Callable[[], dict[str, Any]] = self.optimizer.state_dict

    def update(
        self,
        batch: Batch,
        lr: float | None = None,
        no_grad: Callable[[], AbstractContextManager[Any]] = torch.inference_mode,
    ) -> tuple[float, float, torch.Tensor]:
        """One gradient step on ``batch`` at learning rate ``lr`` (default: the config's);
        returns (loss, mean Q(s, a), each transition's TD error |δ|). Where a compiled forward
        fails to compile (before any parameter changed), the learner goes on eager and says why
        on stderr."""
        if lr is not None:
            for group in self.optimizer.param_groups:
                group["lr"] = lr
        try:
            return self._step(batch, no_grad)
        except torch._dynamo.exc.TorchDynamoException as error:
            if self.compile_fallback is not None or not self.config.compile:
                raise
            self.compile_fallback = f"{type(error).__name__}: {str(error).splitlines()[0]}"[:300]
            print(
                f"torch.compile failed, training goes on eager: {self.compile_fallback}",
                file=sys.stderr,
            )
            self.lagged_forward, self.online_next = self.lagged, self.net
            return self._step(batch, no_grad)

    def _step(
        self, batch: Batch, no_grad: Callable[[], AbstractContextManager[Any]]
    ) -> tuple[float, float, torch.Tensor]:
        return dqn_update(
            self.net,
            self.lagged_forward,
            self.optimizer,
            batch,
            self.rule,
            self.config.grad_clip,
            self.net.parameters(),
            no_grad=no_grad,
            online_next=self.online_next,
        )

    def follow(self) -> None:
        """The lagged copy's soft update: lagged ← τ·online + (1 − τ)·lagged."""
        soft_update(self.lagged, self.net, self.config.tau)

    def average(self) -> None:
        """The evaluated policy's Polyak step, policy ← d·policy + (1 − d)·online (nothing
        when the policy is the online network)."""
        if self.policy is not self.net:
            soft_update(self.policy, self.net, 1.0 - self.config.policy_ema)

    def state_dict(self) -> dict[str, Any]:
        """The networks' weights (copied) and the optimizer's state; :meth:`load_state_dict`
        reads it back."""
        return {
            "network": _owned(self.net.state_dict()),
            "lagged": _owned(self.lagged.state_dict()),
            "policy": _owned(self.policy.state_dict()),
            "optimizer": self.optimizer_state(),
        }

    def load_state_dict(self, state: dict[str, Any], source: str = "checkpoint") -> None:
        """Restore what :meth:`state_dict` saved (``source`` names it in errors).

        Raises:
            CheckpointError: if the networks' entries do not fit (names, shapes), or the
                optimizer's state does not fit the parameters (a checkpoint
                of MIDAS from before its heads were stacked: its networks load, its run cannot
                be resumed).
        """
        try:
            self.net.load_state_dict(state["network"])
            self.lagged.load_state_dict(state["lagged"])
            if self.policy is not self.net:
                self.policy.load_state_dict(state["policy"])
        except (RuntimeError, TypeError, AttributeError) as error:  # names or shapes differ
            reason = str(error).strip().split("\n")[-1].strip()[:200]
            raise CheckpointError(
                f"{source}: its networks do not fit a {self.config.model} network ({reason})"
            ) from None
        counters = state.get("counters")
        updates = counters.get("updates") if isinstance(counters, dict) else None
        shapes = [tuple(p.shape) for group in self.optimizer.param_groups for p in group["params"]]
        problem = optimizer_state_problem(shapes, state["optimizer"], updates)
        if problem is not None:
            raise CheckpointError(f"{source}: field 'optimizer': {problem}")
        try:
            self.optimizer.load_state_dict(state["optimizer"])
        except (TypeError, KeyError, AttributeError, IndexError, RuntimeError) as error:
            raise CheckpointError(f"{source}: field 'optimizer' is not an optimizer state") from (
                error
            )
        except ValueError as error:
            raise CheckpointError(
                f"{source}: its optimizer state does not fit this network's parameters "
                f"({error}); the networks load (midas eval), but the run cannot be resumed"
            ) from error


def _owned(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A state dict's tensors copied: a member of a group holds views of the group's stacked
    parameters, and saving a view would save the whole stack."""
    return {name: t.clone() for name, t in state.items()}
