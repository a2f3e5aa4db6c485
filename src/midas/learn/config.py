"""Training configuration and the presets ``paper``, ``cpu`` and ``smoke``."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from midas.errors import ConfigError
from midas.names import HEAD_RULES, MODELS, PRESETS, TD_VARIANTS
from midas.scenarios.traffic import TrafficVariety, require_scale_range, require_step_range
from midas.validate import (
    is_finite_number,
    require_bool,
    require_int,
    require_number,
    require_positive,
)

LOSSES: tuple[str, ...] = ("mse", "huber")
SCHEDULES: tuple[str, ...] = ("episodes", "steps")


#: The most gradient updates per environment step a run may owe (high-replay-ratio studies of
#: DQN go to a few dozen; a million per step hung a smoke run).
MAX_UPDATES_PER_STEP = 128
#: The longest n-step return: the default episode limit (``SimConfig.max_steps``).
MAX_N_STEP = 200
#: ``controlled``: every vehicle of a training episode is driven by the network.
CONTROLLED_ALL = "all"


@dataclass(frozen=True)
class TrainConfig:
    """Settings of one training run (defaults: the paper's appendix C.2).

    Attributes:
        model: Q-network: mlp, deepset, social-attention or midas.
        seed: Root seed of the run (networks, exploration, replay sampling, episodes).
        variant: TD target: twin (the paper's eq. 6), double, clipped or dqn.
        gamma: Discount γ.
        lr: Adam learning rate.
        batch_size: Transitions per update.
        buffer_size: Replay capacity, transitions.
        total_steps: Environment steps (ego transitions) to collect.
        num_worlds: Worlds acting in parallel.
        updates_per_episode_step: Gradient updates per environment step (paper: 1), owed as
            ``update_schedule`` says; at most :data:`MAX_UPDATES_PER_STEP`.
        update_schedule: When the updates are owed: ``episodes`` (the paper: when an episode
            ends, as many as it had steps, times ``updates_per_episode_step``) or ``steps``
            (after every step of the worlds, ``num_worlds`` × ``updates_per_episode_step``, once
            more than ``learning_starts`` transitions are sure to be stored, whatever the
            episodes did). The same number of updates over a run; ``steps`` owes every seed
            the same updates at the same time, which training seeds together
            (:mod:`midas.learn.group`) needs.
        learning_starts: Updates begin once the buffer holds more than this many transitions.
        target_every: Soft-update the lagged copies every this many updates.
        tau: Soft-update rate: lagged ← τ·current + (1 − τ)·lagged, in (0, 1].
        eps_start: ε at step 0.
        eps_end: ε in the limit.
        eps_decay_steps: ε = end + (start − end)·exp(−t / decay_steps), t in environment steps.
        mix: Fractions of generic, collision and interaction training episodes.
        validate_every: Evaluate on the validation set every this many environment steps (0: only
            at the end); the best checkpoint (success % − collision %, then time) is kept.
        validation_episodes: At most this many episodes of the validation set are used, spread
            evenly over it so that generic and interaction episodes both count (0, or a count
            at least the set's size: all of them; so a preset's count also runs on a smaller
            suite).
        validation_noise: Each validation also runs the validation episodes with the other
            agents' actions flipped with this probability (as ``midas eval --action-noise``),
            and the best checkpoint is chosen on the mean of the two validations' success %
            − collision %, so that a policy that only works beside Oracle drivers is not
            preferred (0: noise-free validation alone, as the paper).
        checkpoint_every: Write ``last.pt`` every this many environment steps (0: only at the end).
        save_replay: Include the replay buffer in checkpoints (needed for an exact resume).
        grad_clip: Clip the gradient norm to this (0: no clipping; the paper does not clip).
        loss: Regression loss of Q(s, a) on its target: mse (the paper) or huber (quadratic
            within 1 of the target, linear beyond).
        n_step: Rewards per transition: n-step returns bootstrapped with γⁿ (the paper: 1); at
            most :data:`MAX_N_STEP`.
            Episodes that end inside the window give shorter returns; a termination never
            bootstraps, a time limit does.
        consistent_bellman: Bootstrap a transition whose next observation equals its
            observation from the lagged value of the action taken (Bellemare et al.'s consistent
            operator, :mod:`midas.learn.targets`), so that standing still with nothing moving
            is valued at r/(1 − γ). The paper: off.
        repeat_fixed_point: With ``consistent_bellman``, a repeat's target is the operator's
            fixed point r/(1 − γᵐ) (the value of standing still for good in a view that never
            changes) instead of a bootstrap from Q̄(s, a), which reaches it only after some
            1/(1 − γ) target updates. Off: the operator as published.
        advantage_learning: α of Bellemare et al.'s advantage-learning operator (AAAI 2016):
            every target loses α·(maxₐ′ Q̄(s, a′) − Q̄(s, a)), the lagged copy's gap between the
            greedy action and the one taken, so that at the fixed point every action gap is
            1/(1 − α) times the optimal one and the greedy policy is unchanged
            (:mod:`midas.learn.targets`; one more lagged forward per update). 0: the paper.
        policy_ema: The evaluated policy (validation, ``best.pt``, ``final.pt``) is a Polyak
            average of the online weights, policy ← d·policy + (1 − d)·online after every
            update, with this decay d (0: the online network itself, the paper). Acting during
            training stays with the online network.
        policy_worlds: Worlds (of ``num_worlds``) in which the evaluated policy acts greedily
            during training, without exploration, so that what it does wrong when nothing
            perturbs it (a stall: standing still for good in an unchanging view) is in the replay
            buffer and paid for; the other worlds act ε-greedily with the online network (0: all
            of them, the paper).
        explore_repeat: Mean length, in steps, of an exploratory action (Dabney et al.'s
            εz-greedy, ICLR 2021): a world that starts exploring (with probability ε) draws a
            random action and keeps it for a geometric number of steps with this mean, so that
            exploration stands still or drives on for a while instead of flickering between the
            two (1: one step, the paper's ε-greedy).
        action_heads: How the two heads choose the action, in training and in the trained
            policy (:data:`midas.names.HEAD_RULES`): ``mean`` (the paper's eq. 7) or ``min``
            (the action of the heads' minimum: go only where both heads value going).
        junction_stop_penalty: A training-only reward term: each step at which the ego, inside a
            junction, stops costs this much (:mod:`midas.learn.shaping`; 0: none, the paper's
            reward). Validation and evaluation keep the paper's reward.
        car_follower_agents: Varied traffic in training (:mod:`midas.scenarios.traffic`): the
            probability that each other agent of a training episode is a Car Follower, which
            yields to no one and stops only for the car ahead on its route. Validation keeps
            the data set's Oracle drivers. 0: the paper's traffic.
        agent_ttc_scale: Varied traffic in training: (low, high), each Oracle agent of a training
            episode has its TTC threshold scaled by a factor drawn uniformly in it (above 1 more
            cautious, below 1 bolder). The draws come from a stream of their own, so the
            training episodes themselves are the same as without. (1, 1): the paper's traffic.
        agent_reaction_steps: Varied traffic in training: (low, high), each other agent of a
            training episode acts on its decision of a number of steps before, drawn uniformly
            among the integers low … high (at most ``MAX_REACTION_STEPS``, 1 s). (0, 0): the
            paper's traffic.
        controlled: The vehicles of each training world that the network drives, one policy
            shared (:mod:`midas.learn.fleet`): 1 (the ego alone, the paper), a count k (the
            first k vehicles of each episode: the ego and k − 1 agents, fewer where the episode
            holds fewer) or ``"all"``; each acts from its own observation with its own β and
            reward, its transitions into the one replay buffer; the others keep their drivers.
            ``total_steps`` and the update schedule count world steps, as with one ego. The
            validation drives the same k vehicles of each validation episode.
        action_noise: Probability that each other agent's action is flipped at each step of a
            training episode (the simulator's ``action_noise``), so that the ego learns beside
            drivers that do not always follow the Oracle; every training episode then draws
            its own noise seed from the run's episode stream. Validation runs without it.
            0: the paper, whose noise is a test-time perturbation only.
        priority_alpha: α of proportional prioritized replay (Schaul et al., ICLR 2016): a
            transition is drawn with probability ∝ (|δ| + 10⁻³)^α, δ its TD error at its last
            update, so that rare, badly predicted transitions (a collision among thousands of
            uneventful steps) are learned from more often; each loss is weighted by its
            importance-sampling weight (:class:`~midas.learn.replay.PrioritizedReplayBuffer`).
            0: uniform drawing, the paper.
        priority_beta: With ``priority_alpha``, the importance-sampling exponent β at step 0;
            it rises linearly to 1 at ``total_steps`` (Schaul et al.'s annealing).
        lr_warmup_steps: The learning rate rises linearly from 0 over this many environment
            steps (0: none).
        lr_end: After the warm-up the learning rate follows a cosine from ``lr`` down to
            ``lr_end``·``lr`` at ``total_steps`` (1: constant, the paper).
        threads: torch intra-op threads and the simulator's parallel kernels' (0: their defaults).
        compile: Run the two forwards on s′ of each update (the lagged network's and the online
            network's, without gradient) through ``torch.compile``, one compile per batch row
            count: MIDAS updates 5–11% faster on 2 cores, after tens of seconds of compiling. The
            forward on s and the backward stay eager (inductor's CPU code for them is slower).
            Where compiling fails, training goes on eager and ``run.json`` says why.
    """

    model: str = "midas"
    seed: int = 0
    variant: str = "twin"
    gamma: float = 0.99
    lr: float = 2e-5
    batch_size: int = 128
    buffer_size: int = 200_000
    total_steps: int = 200_000
    num_worlds: int = 16
    updates_per_episode_step: float = 1.0
    update_schedule: str = "episodes"
    learning_starts: int = 128
    target_every: int = 100
    tau: float = 0.2
    eps_start: float = 1.0
    eps_end: float = 0.01
    eps_decay_steps: float = 500.0
    mix: tuple[float, float, float] = (0.25, 0.25, 0.5)
    validate_every: int = 10_000
    validation_episodes: int = 0
    validation_noise: float = 0.0
    checkpoint_every: int = 10_000
    save_replay: bool = True
    grad_clip: float = 0.0
    loss: str = "mse"
    n_step: int = 1
    consistent_bellman: bool = False
    repeat_fixed_point: bool = False
    advantage_learning: float = 0.0
    policy_ema: float = 0.0
    policy_worlds: int = 0
    explore_repeat: float = 1.0
    action_heads: str = "mean"
    junction_stop_penalty: float = 0.0
    car_follower_agents: float = 0.0
    agent_ttc_scale: tuple[float, float] = (1.0, 1.0)
    agent_reaction_steps: tuple[int, int] = (0, 0)
    controlled: int | str = 1
    action_noise: float = 0.0
    priority_alpha: float = 0.0
    priority_beta: float = 0.4
    lr_warmup_steps: int = 0
    lr_end: float = 1.0
    threads: int = 0
    compile: bool = False

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ConfigError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")
        if self.variant not in TD_VARIANTS:
            raise ConfigError(
                f"variant must be one of {', '.join(TD_VARIANTS)}, got {self.variant!r}"
            )
        ints = {
            "seed": 0,
            "batch_size": 1,
            "buffer_size": 1,
            "total_steps": 1,
            "num_worlds": 1,
            "learning_starts": 0,
            "target_every": 1,
            "validate_every": 0,
            "validation_episodes": 0,
            "checkpoint_every": 0,
            "threads": 0,
            "n_step": 1,
            "policy_worlds": 0,
            "lr_warmup_steps": 0,
        }
        for name, low in ints.items():
            require_int(name, getattr(self, name), low)
        bounds: tuple[tuple[str, float, float], ...] = (
            ("gamma", 0.0, 1.0),
            ("tau", 0.0, 1.0),
            ("eps_start", 0.0, 1.0),
            ("eps_end", 0.0, 1.0),
            ("lr_end", 0.0, 1.0),
            ("action_noise", 0.0, 1.0),
            ("car_follower_agents", 0.0, 1.0),
            ("priority_alpha", 0.0, 1.0),
            ("priority_beta", 0.0, 1.0),
            ("validation_noise", 0.0, 1.0),
        )
        for name, lo, hi in bounds:
            require_number(name, getattr(self, name), lo, hi)
        if self.tau == 0.0:
            raise ConfigError("tau must lie in (0, 1]: at 0 the lagged network never moves")
        if self.n_step > MAX_N_STEP:
            raise ConfigError(
                f"n_step must be at most {MAX_N_STEP} (the episode limit, SimConfig.max_steps: a "
                f"longer return never bootstraps), got {self.n_step}"
            )
        for name in ("policy_ema", "advantage_learning"):
            if require_number(name, getattr(self, name), 0.0) >= 1.0:
                raise ConfigError(f"{name} must lie in [0, 1), got {getattr(self, name)!r}")
        require_number("explore_repeat", self.explore_repeat, 1.0)
        require_number("junction_stop_penalty", self.junction_stop_penalty, 0.0)
        if self.batch_size > self.buffer_size:
            raise ConfigError(
                f"batch_size ({self.batch_size}) must be at most buffer_size ({self.buffer_size}): "
                "a batch is drawn from the buffer"
            )
        if self.learning_starts >= self.total_steps:
            raise ConfigError(
                f"learning_starts ({self.learning_starts}) must be below total_steps "
                f"({self.total_steps}): the run would end before its first update"
            )
        if self.policy_worlds > self.num_worlds:
            raise ConfigError(
                f"policy_worlds must be at most num_worlds ({self.num_worlds}), "
                f"got {self.policy_worlds}"
            )
        if self.repeat_fixed_point and not self.consistent_bellman:
            raise ConfigError("repeat_fixed_point needs consistent_bellman")
        if self.update_schedule not in SCHEDULES:
            raise ConfigError(
                f"update_schedule must be one of {', '.join(SCHEDULES)}, "
                f"got {self.update_schedule!r}"
            )
        if self.action_heads not in HEAD_RULES:
            raise ConfigError(
                f"action_heads must be one of {', '.join(HEAD_RULES)}, got {self.action_heads!r}"
            )
        if self.loss not in LOSSES:
            raise ConfigError(f"loss must be one of {', '.join(LOSSES)}, got {self.loss!r}")
        for name in ("lr", "eps_decay_steps", "updates_per_episode_step"):
            require_positive(name, getattr(self, name))
        if self.updates_per_episode_step > MAX_UPDATES_PER_STEP:
            raise ConfigError(
                f"updates_per_episode_step must be at most {MAX_UPDATES_PER_STEP} (beyond the "
                "replay ratios DQN is run at, a run that does not end), got "
                f"{self.updates_per_episode_step:g}"
            )
        for name in ("save_replay", "compile", "consistent_bellman", "repeat_fixed_point"):
            require_bool(name, getattr(self, name))
        require_number("grad_clip", self.grad_clip, 0.0)
        mix = self.mix
        if (
            not isinstance(mix, tuple)
            or len(mix) != 3
            or not all(is_finite_number(f) and f >= 0 for f in mix)
            or abs(sum(mix) - 1) > 1e-9
        ):
            raise ConfigError(f"mix must be three fractions ≥ 0 that sum to 1, got {mix!r}")
        if self.controlled != CONTROLLED_ALL and (
            type(self.controlled) is not int or self.controlled < 1
        ):
            raise ConfigError(
                f"controlled must be a count ≥ 1 of vehicles or {CONTROLLED_ALL!r}, "
                f"got {self.controlled!r}"
            )
        require_scale_range("agent_ttc_scale", self.agent_ttc_scale)
        require_step_range("agent_reaction_steps", self.agent_reaction_steps)

    def traffic_variety(self) -> TrafficVariety:
        """The varied traffic of the training episodes (``car_follower_agents``,
        ``agent_ttc_scale``, ``agent_reaction_steps``)."""
        return TrafficVariety(
            self.car_follower_agents, self.agent_ttc_scale, self.agent_reaction_steps
        )

    def epsilon(self, step: int) -> float:
        """Exploration rate after ``step`` environment steps."""
        return self.eps_end + (self.eps_start - self.eps_end) * math.exp(
            -step / self.eps_decay_steps
        )

    def learning_rate(self, step: int) -> float:
        """Learning rate after ``step`` environment steps: linear warm-up, then a cosine from
        ``lr`` to ``lr_end``·``lr`` at ``total_steps`` (constant when ``lr_end`` is 1)."""
        if step < self.lr_warmup_steps:
            return self.lr * (step + 1) / self.lr_warmup_steps
        if self.lr_end == 1.0:
            return self.lr
        span = max(1, self.total_steps - self.lr_warmup_steps)
        progress = min(1.0, (step - self.lr_warmup_steps) / span)
        scale = self.lr_end + (1.0 - self.lr_end) * 0.5 * (1.0 + math.cos(math.pi * progress))
        return self.lr * scale

    def priority_exponent(self, step: int) -> float:
        """Prioritized replay's importance-sampling exponent β after ``step`` environment steps:
        ``priority_beta`` rising linearly to 1 at ``total_steps``."""
        progress = min(1.0, step / self.total_steps)
        return self.priority_beta + (1.0 - self.priority_beta) * progress

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (for run records and checkpoints)."""
        d = dataclasses.asdict(self)
        for name in _TUPLE_FIELDS:
            d[name] = list(getattr(self, name))
        return d

    def with_settings(self, settings: dict[str, Any]) -> TrainConfig:
        """This config with the fields in ``settings`` replaced (unknown names are an error;
        the values are validated as any config's)."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(settings) - names)
        if unknown:
            raise ConfigError(
                f"unknown training setting(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}"
            )
        return dataclasses.replace(self, **_tuples(settings))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(f"unknown training setting(s): {', '.join(unknown)}")
        return cls(**_tuples(data))


#: The fields held as tuples, written as lists in files and settings.
_TUPLE_FIELDS: tuple[str, ...] = ("mix", "agent_ttc_scale", "agent_reaction_steps")


def _tuples(values: dict[str, Any]) -> dict[str, Any]:
    """``values`` with the lists of ``_TUPLE_FIELDS`` as tuples."""
    out = dict(values)
    for name in _TUPLE_FIELDS:
        if isinstance(out.get(name), list):
            out[name] = tuple(out[name])
    return out


def preset(name: str, model: str, seed: int = 0, **overrides: Any) -> TrainConfig:
    """The preset ``name`` for ``model``.

    - ``paper``: the appendix hyper-parameters: 200k environment steps, batch 128, Adam 2e-5,
      buffer 200k, soft target updates τ = 0.2 every 100 updates, ε from 1 to 0.01 over the first
      500 steps, validation every 10k steps. A GPU job.
    - ``cpu``: a budget for 2 CPU cores (its cost: docs/results.md): 192k environment steps
      with a tenth of an update per step (19.2k updates), batch 64, Adam 3e-4 (a larger step to
      learn in fewer updates), buffer 200k (every transition of the run kept), ε decaying over
      2k steps; the consistent Bellman operator on repeated observations (greedy policies
      stalled for good where standing still leaves the view unchanged) and a Polyak average of
      the online weights (decay 0.995) as the evaluated policy; εz-greedy exploration (runs of
      mean 5 steps); validation on all 200 validation episodes every 4k steps, the best kept.
      Chosen on the validation set from the ablation rows in ``benchmarks/ABLATIONS.md``
      (``benchmarks/ablation.py``), which record what each change measured.
    - ``smoke``: seconds, for tests: 600 steps, batch 16, 4 worlds, no validation until the end.
    """
    if name == "paper":
        cfg = TrainConfig(model=model, seed=seed)
    elif name == "cpu":
        cfg = TrainConfig(
            model=model,
            seed=seed,
            lr=3e-4,
            batch_size=64,
            buffer_size=200_000,
            total_steps=192_000,
            updates_per_episode_step=0.1,
            num_worlds=16,
            eps_decay_steps=2_000.0,
            validate_every=4_000,
            validation_episodes=0,
            checkpoint_every=16_000,
            threads=2,
            consistent_bellman=True,
            policy_ema=0.995,
            explore_repeat=5.0,
        )
    elif name == "smoke":
        cfg = TrainConfig(
            model=model,
            seed=seed,
            lr=1e-3,
            batch_size=16,
            buffer_size=5_000,
            total_steps=600,
            num_worlds=4,
            learning_starts=32,
            target_every=20,
            eps_decay_steps=200.0,
            validate_every=0,
            validation_episodes=16,
            checkpoint_every=0,
            threads=1,
        )
    else:
        raise ConfigError(f"unknown preset {name!r}; choose one of: {', '.join(PRESETS)}")
    return dataclasses.replace(cfg, **overrides) if overrides else cfg
