"""Validation during training: the evaluated greedy policy on the validation episodes, every
validation's metrics, and the best one so far (whose policy the trainer keeps in ``best.pt``)."""

from __future__ import annotations

from typing import Any

import torch

from midas.evaluate.evaluation import EvalOptions, eval_config, trial_specs
from midas.evaluate.fleet import controlled_vehicles, fleet_rollout, learned_vehicle_metrics
from midas.evaluate.metrics import episode_metrics
from midas.evaluate.runner import rollout
from midas.learn.config import TrainConfig
from midas.learn.fleet import controlled_count
from midas.learn.learner import Learner
from midas.learn.planner import QNetworkPlanner
from midas.roads.network import RoadNetwork
from midas.scenarios.datasets import Dataset
from midas.sim.config import SimConfig
from midas.sim.world import set_simulator_threads
from midas.validate import usable_cpus


def set_run_threads(threads: int) -> None:
    """Give torch and the simulator's parallel kernels the run's ``threads`` (0: leave them).

    Validation runs the parallel kernels: beside another run, more threads than the run's share
    slow it by a third or more. The kernels share the OpenMP runtime with torch and reset its
    thread count when they first run, so the setting is applied again after them. At most one
    per usable CPU (a run resumed on a smaller machine; far more make the thread pools abort).
    """
    if threads:
        threads = min(threads, usable_cpus())
        set_simulator_threads(threads)
        torch.set_num_threads(threads)


def better(new: dict[str, float], old: dict[str, float] | None) -> bool:
    """Whether validation ``new`` beats ``old`` (None: there is none). Success % minus
    collision % decides (a policy that collides is not preferred to one that times out as
    often; close to the original's ``pfmc-2``), averaged with the same at the validation's
    action noise where both have one (``noise_success``, ``noise_collision``), then the shorter
    time."""
    if old is None:
        return True
    both_noisy = "noise_success" in new and "noise_success" in old

    def key(m: dict[str, float]) -> tuple[float, float]:
        score = m["success"] - m["collision"]
        if both_noisy:
            score = (score + m["noise_success"] - m["noise_collision"]) / 2
        return (score, -m["time_to_finish"])

    return key(new) > key(old)


class Validation:
    """A run's validations (see the module docstring).

    Args:
        road: The map.
        sim: The simulator settings (without the training episodes' action noise).
        episodes: The validation episodes.
        config: The run's settings (``action_heads``, ``validation_noise``).

    Attributes:
        history: One entry per validation: the step (``env_steps``), the metrics
            (``validation``, and ``validation_noise`` at the validation's noise) and the
            training episodes' (``training``).
        best: The best validation's metrics (``noise_``-prefixed at the noise) and its step;
            None before the first.
        last: The last validation's step and metrics; None before the first.
    """

    def __init__(
        self, road: RoadNetwork, sim: SimConfig, episodes: Dataset, config: TrainConfig
    ) -> None:
        self.road, self.sim, self.episodes, self.config = road, sim, episodes, config
        self.history: list[dict[str, Any]] = []
        self.best: dict[str, float] | None = None
        self.last: tuple[int, dict[str, float]] | None = None

    def metrics(
        self, learner: Learner, device: torch.device, action_noise: float = 0.0
    ) -> dict[str, float]:
        """Metrics of ``learner``'s evaluated greedy policy on the validation episodes; with
        ``action_noise``, the other agents' actions flipped with that probability, as ``midas
        eval --trials 1 --action-noise`` runs them. A fleet run (``controlled`` > 1) drives its
        k vehicles of each episode, as ``midas eval --controlled k`` does, and its metrics are
        the learned vehicles', each its own episode."""
        planner = QNetworkPlanner(
            learner.policy,
            name="training",
            device=str(device),
            action_heads=self.config.action_heads,
        )
        sim, specs = self.sim, self.episodes.specs
        if action_noise:
            options = EvalOptions(trials=1, action_noise=action_noise)
            sim, specs = eval_config(sim, options), trial_specs(self.episodes, options, 0)
        k = controlled_count(self.config, sim.max_agents)
        if k > 1:  # a fleet validates as a fleet: its k vehicles of each episode, each its own
            learned = controlled_vehicles(specs, sim.max_agents, count=k)
            records = fleet_rollout(self.road, sim, planner.act_on, specs, learned, num_worlds=256)
            learner.net.train()
            return learned_vehicle_metrics(records)
        rec = rollout(self.road, sim, planner, specs, num_worlds=256)
        learner.net.train()
        return episode_metrics(rec.outcome, rec.steps)

    def run(
        self, learner: Learner, device: torch.device, step: int, training: dict[str, float]
    ) -> tuple[dict[str, dict[str, float]], bool]:
        """Validate at environment step ``step`` (``training``: the training episodes'
        metrics, for the history); returns the entry's metrics (``validation``, and
        ``validation_noise`` where the run validates at a noise) and whether it is the best
        so far."""
        metrics = self.metrics(learner, device)
        entry = {"validation": metrics}
        candidate = dict(metrics)
        if self.config.validation_noise:
            noisy = self.metrics(learner, device, self.config.validation_noise)
            entry["validation_noise"] = noisy
            candidate |= {f"noise_{k}": v for k, v in noisy.items()}
        self.last = (step, metrics)
        self.history.append({"env_steps": step, **entry, "training": training})
        if not better(candidate, self.best):
            return entry, False
        self.best = {**candidate, "env_steps": float(step)}
        return entry, True
