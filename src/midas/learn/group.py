"""Seeds of one model trained together in one process, their updates vectorized.

Training is update-bound, and at the cpu recipe's batch sizes an update's cost is mostly the
fixed cost of each of its many small operations, not their arithmetic. A :class:`TrainerGroup`
holds its members' networks stacked (one tensor per parameter, with a leading member dimension)
and evaluates every member's update at once through ``torch.func.vmap``: as many operations as
one member's update, each on G times the data, one Adam step for all. Everything else (acting
in the worlds, :class:`~midas.learn.acting.Actor`; the replay buffer and its sampling; the soft
updates, on each member's slice of the stacks; validation, checkpoints, logs) stays each
member's own :class:`~midas.learn.trainer.Trainer`: a member's run directory, files and
resume are those of a run trained alone, and either can continue the other.

What a member computes depends on its own seed only: it acts, stores and samples with its own
streams, and its update sees only its own batch and parameters, so a seed gives the same
parameters whichever seeds it is trained beside (a test checks it). It does not give bit for bit
the parameters of the seed trained alone: the vectorized products sum in another order, and an
ISAB computes its padded rows too (the alone evaluation skips them) and the social attention
is written out (vmap cannot batch the fused kernel; the networks' ``"vectorized"``
:attr:`~midas.learn.networks.QNetwork.evaluation_order`), so the two differ by float rounding,
which training then carries on.

The members' updates must be owed at the same moments: the group needs the ``steps`` update
schedule (``TrainConfig.update_schedule``), under which every seed owes ``num_worlds`` updates
per step of its worlds, whatever its episodes did.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import sys
import time
from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor, nn
from torch.func import functional_call, vmap

from midas.errors import ConfigError
from midas.learn.config import TrainConfig
from midas.learn.networks import QNetwork
from midas.learn.replay import stack_batches
from midas.learn.rundir import print_progress
from midas.learn.targets import TDRule
from midas.learn.trainer import Trainer
from midas.learn.update import make_optimizer, td_loss

Parameters = dict[str, Tensor]


def _stacked(modules: Sequence[nn.Module], requires_grad: bool) -> Parameters:
    """The modules' parameters stacked along a new first dimension; each module's parameters
    become views of their slice, so that what changes the stack changes the modules."""
    members = [dict(m.named_parameters()) for m in modules]
    stacked: Parameters = {
        name: torch.stack([params[name].detach() for params in members]).requires_grad_(
            requires_grad
        )
        for name in members[0]
    }
    for k, module in enumerate(modules):
        for name, p in module.named_parameters():
            p.data = stacked[name].data[k]
    return stacked


def check_group(configs: Sequence[TrainConfig]) -> None:
    """Raise :class:`ConfigError` unless runs of these configs can be trained together: one
    config but for distinct seeds, the ``steps`` update schedule, no ``compile``."""
    if not configs:
        raise ConfigError("a group needs at least one run")
    seeds = [c.seed for c in configs]
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"the seeds of a group must differ, got {seeds}")
    first = configs[0]
    if any(dataclasses.replace(c, seed=first.seed) != first for c in configs[1:]):
        raise ConfigError("the runs of a group must have one config but for their seeds")
    if first.update_schedule != "steps":
        raise ConfigError(
            "seeds trained together need update_schedule 'steps' (every seed owes its "
            f"updates at the same moments), got {first.update_schedule!r}"
        )
    if first.compile:
        raise ConfigError("compile is not available for seeds trained together")


class TrainerGroup:
    """Trains its members (:class:`Trainer` runs of one config but for their seeds, at the
    same step) together; see the module docstring.

    Args:
        trainers: The members, built (or resumed) as usual; their own progress lines are best
            off (``progress=False``): the group prints one for all.
        progress: Print the group's progress line with ETA to stderr.
    """

    def __init__(self, trainers: Sequence[Trainer], progress: bool = True) -> None:
        self.trainers = list(trainers)
        self.progress = progress
        check_group([t.config for t in self.trainers])
        first = self.trainers[0]
        cfg = first.config
        seeds = [t.config.seed for t in self.trainers]
        for t in self.trainers[1:]:
            if t.device != first.device:
                raise ConfigError("the runs of a group must share one device")
            if t.counters != first.counters or t.pending_updates != first.pending_updates:
                raise ConfigError(
                    "the runs of a group must be at the same step: "
                    + ", ".join(
                        f"seed {s} at {t.counters['env_steps']} steps"
                        for s, t in zip(seeds, self.trainers, strict=True)
                    )
                )
        if any(True for _ in first.learner.net.buffers()):
            raise ConfigError(f"{cfg.model}: networks with buffers cannot be trained in a group")
        self.config = cfg
        self.seeds = seeds
        self._forward = _vectorized_forward(first.learner.net)
        self.online = _stacked([t.learner.net for t in self.trainers], requires_grad=True)
        self.lagged = _stacked([t.learner.lagged for t in self.trainers], requires_grad=False)
        self.optimizer = make_optimizer(list(self.online.values()), cfg.lr)
        self._load_optimizer_states()
        for k, t in enumerate(self.trainers):
            t.learner.optimizer_state = functools.partial(self.member_optimizer_state, k)
            t.group_seeds = list(seeds)

    # ------------------------------------------------------------------ optimizer state
    def _load_optimizer_states(self) -> None:
        """The group's Adam state from its members' (resumed runs); none for fresh ones."""
        states = [t.learner.optimizer.state_dict() for t in self.trainers]
        if not any(s["state"] for s in states):
            return
        count = len(self.online)
        steps = set()
        for seed, s in zip(self.seeds, states, strict=True):
            if sorted(s["state"]) != list(range(count)):
                raise ConfigError(f"seed {seed}: its optimizer state does not fit the network")
            steps.add(float(s["state"][0]["step"]))
        if len(steps) != 1:
            raise ConfigError(f"the runs' optimizers have taken different steps: {sorted(steps)}")
        state = {
            i: {
                "step": states[0]["state"][i]["step"].clone(),
                **{
                    key: torch.stack([s["state"][i][key] for s in states])
                    for key in ("exp_avg", "exp_avg_sq")
                },
            }
            for i in range(count)
        }
        self.optimizer.load_state_dict({"state": state, "param_groups": states[0]["param_groups"]})

    def member_optimizer_state(self, k: int) -> dict[str, Any]:
        """Member ``k``'s share of the group's Adam state, laid out as its own Adam's."""
        full = self.optimizer.state_dict()
        state = {
            i: {
                "step": s["step"].clone(),
                "exp_avg": s["exp_avg"][k].clone(),
                "exp_avg_sq": s["exp_avg_sq"][k].clone(),
            }
            for i, s in full["state"].items()
        }
        return {"state": state, "param_groups": copy.deepcopy(full["param_groups"])}

    # ------------------------------------------------------------------ learning
    def update(self) -> None:
        """One update of every member: each samples its own batch; one vectorized step."""
        cfg = self.config
        batches = [t.sample() for t in self.trainers]
        batch = stack_batches(batches)
        for group in self.optimizer.param_groups:
            group["lr"] = cfg.learning_rate(self.trainers[0].counters["env_steps"])
        online = self.online
        frozen = {name: p.detach() for name, p in online.items()}
        losses, q_taken, td_error = td_loss(
            functools.partial(self._forward, online),
            functools.partial(self._forward, self.lagged),
            batch,
            TDRule.of(cfg),
            torch.no_grad,  # vmap's batched tensors do not enter inference mode
            online_next=functools.partial(self._forward, frozen),
        )
        self.optimizer.zero_grad(set_to_none=True)
        losses.sum().backward()  # type: ignore[no-untyped-call]
        if cfg.grad_clip > 0:
            self._clip_gradients(cfg.grad_clip)
        self.optimizer.step()
        q_means = q_taken.detach().mean(dim=(1, 2)).tolist()
        losses_each = losses.detach().tolist()
        for k, (t, loss, q) in enumerate(zip(self.trainers, losses_each, q_means, strict=True)):
            # A member's networks are views of its slice of the stacks: its own soft updates
            # move the group's.
            if t.learned(batches[k], loss, q, td_error[k]):
                t.learner.follow()
            t.learner.average()

    def _clip_gradients(self, max_norm: float) -> None:
        """Each member's gradient scaled to norm ≤ ``max_norm``, as ``clip_grad_norm_`` does
        alone."""
        grads = [p.grad for p in self.online.values() if p.grad is not None]
        G = len(self.trainers)
        norms = torch.stack([g.reshape(G, -1).pow(2).sum(dim=1) for g in grads]).sum(dim=0).sqrt()
        scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
        for g in grads:
            g.mul_(scale.view(G, *([1] * (g.dim() - 1))))

    # ------------------------------------------------------------------ the loop
    def train(self) -> list[dict[str, Any]]:
        """Run every member to ``total_steps``; returns their run records."""
        members = self.trainers
        loops = [t.start_loop() for t in members]
        first = members[0]
        start = time.perf_counter()
        steps_at_start = first.counters["env_steps"]
        last_print = 0.0
        while not first.done():
            for t in members:
                t.act()
            begin = time.perf_counter()
            due = {t.updates_due() for t in members}
            if len(due) != 1:  # the steps schedule owes every member alike
                raise RuntimeError(f"the members of a group owe different updates: {due}")
            for _ in range(due.pop()):
                self.update()
            elapsed = time.perf_counter() - begin  # the group's wall time, shared
            for t, loop in zip(members, loops, strict=True):
                t.after_updates(loop, elapsed)
            now = time.perf_counter()
            if self.progress and now - last_print > 2.0:
                last_print = now
                self._print_progress(now - start, first.counters["env_steps"] - steps_at_start)
        records = [t.finish() for t in members]
        if self.progress:
            print(file=sys.stderr)
        return records

    def _print_progress(self, elapsed: float, done: int) -> None:
        first = self.trainers[0]
        losses = " ".join(f"{t.last_loss:.3f}" for t in self.trainers)
        print_progress(
            f"{self.config.model} seeds {','.join(map(str, self.seeds))}",
            first.counters["env_steps"],
            self.config,
            elapsed,
            done,
            f"{first.counters['updates']} updates each, loss {losses}",
        )


def _vectorized_forward(network: QNetwork) -> Any:
    """``forward(params, obs, mask, beta)``: ``network``'s function evaluated for each member's
    stacked parameters and inputs at once (``torch.func.vmap``)."""
    template = copy.deepcopy(network).to("meta")  # structure only: the stack supplies values
    template.evaluation_order = "vectorized"

    def one(params: Parameters, obs: Tensor, mask: Tensor, beta: Tensor) -> Tensor:
        out: Tensor = functional_call(template, params, (obs, mask, beta))
        return out

    return vmap(one)
