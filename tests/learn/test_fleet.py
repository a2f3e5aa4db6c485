"""A fleet (issue 35): one Q-network drives k vehicles of every training world."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from midas.cli import main
from midas.errors import CheckpointError, ConfigError
from midas.learn import Trainer, preset
from midas.learn.acting import Actor, TrainingSets
from midas.learn.checkpoint import load_checkpoint, save_checkpoint
from midas.learn.fleet import FleetActor
from midas.scenarios.collision import collision_episodes
from midas.scenarios.generic import GenericEpisodes
from midas.sim import EpisodeSpec, SimConfig
from midas.sim import kernels as K
from midas.sim.world import World
from tests.learn.scenes import NET

SIM = SimConfig()


def _two_vehicle_scene() -> EpisodeSpec:
    """The ego and one agent on crossing paths: an always-go ego collides with it."""
    return collision_episodes(GenericEpisodes(NET), np.random.default_rng(5), 1, 1)[0]


def _swapped(spec: EpisodeSpec) -> EpisodeSpec:
    """The same scene with the agent as the ego (and the ego as the agent, its id and rank)."""
    agent = spec.agents[0]
    return EpisodeSpec(
        dataclasses.replace(agent, agent_id=0),
        (dataclasses.replace(spec.ego, agent_id=agent.agent_id),),
        spec.ego_priority,
        spec.seed,
    )


def _single_ego_run(spec: EpisodeSpec, policy: Any) -> list[dict[str, Any]]:
    """Step a single-ego world with the ego acting by ``policy(t)``: each step's transition of
    the ego and the action the other vehicle took."""
    world = World(NET, SIM, num_worlds=1)
    world.load(0, spec)
    steps = []
    for t in range(SIM.max_steps):
        if world.done[0]:
            break
        obs, mask = world.obs[0].copy(), world.mask[0].copy()
        world.step(np.array([policy(t)]))
        steps.append(
            {
                "obs": obs,
                "mask": mask,
                "reward": float(world.reward[0]),
                "terms": world.reward_terms[0].copy(),
                "outcome": int(world.state.outcome[0]),
                "next_obs": world.obs[0].copy(),
                "next_mask": world.mask[0].copy(),
                "other": int(world.action_taken[0, 1]),
            }
        )
    return steps


def _fleet_run(spec: EpisodeSpec, actions: list[tuple[int, int]], slot: int) -> list[dict]:
    """Step a world of ``spec`` with both vehicles controlled, taking ``actions[t]``: each step's
    transition of vehicle ``slot``, while it runs."""
    world = World(NET, SIM, num_worlds=1)
    world.load(0, spec)
    controlled = np.array([[True, True] + [False] * (SIM.max_agents - 2)])
    vehicles = np.array([[slot]])
    obs = np.zeros((1, 1, SIM.max_agents, SIM.num_features), np.float32)
    mask = np.zeros((1, 1, SIM.max_agents), np.bool_)
    steps = []
    for a in actions:
        if world.vehicle_outcome[0, slot] != K.RUNNING:
            break
        world.observe_vehicles(vehicles, obs, mask)
        before, before_mask = obs[0, 0].copy(), mask[0, 0].copy()
        act = np.zeros((1, SIM.max_agents), np.int64)
        act[0, :2] = a
        world.step_vehicles(act, controlled)
        world.observe_vehicles(vehicles, obs, mask)
        steps.append(
            {
                "obs": before,
                "mask": before_mask,
                "reward": float(world.vehicle_reward_terms[0, slot].sum()),
                "terms": world.vehicle_reward_terms[0, slot].copy(),
                "outcome": int(world.vehicle_outcome[0, slot]),
                "next_obs": obs[0, 0].copy(),
                "next_mask": mask[0, 0].copy(),
            }
        )
    return steps


@pytest.mark.parametrize("vehicle", [0, 1])
def test_each_controlled_vehicles_transition_is_the_single_egos(vehicle: int) -> None:
    """Two controlled vehicles of one world: each one's transitions (observation, reward terms,
    next observation, outcome) equal what the single-ego step gives that vehicle as the ego of
    the same scene, the other vehicle taking the action its Oracle took there."""
    scene = _two_vehicle_scene()
    go_always = lambda t: 1  # noqa: E731
    hesitant = lambda t: int(t >= 8)  # noqa: E731
    policy = go_always if vehicle == 0 else hesitant
    single = _single_ego_run(scene if vehicle == 0 else _swapped(scene), policy)
    pairs = [
        (policy(t), s["other"]) if vehicle == 0 else (s["other"], policy(t))
        for t, s in enumerate(single)
    ]
    fleet = _fleet_run(scene, pairs, vehicle)
    assert len(fleet) == len(single) > 5
    for t, (mine, theirs) in enumerate(zip(fleet, single, strict=True)):
        for name in ("obs", "mask", "terms", "outcome"):
            np.testing.assert_array_equal(mine[name], theirs[name], err_msg=f"{name} at {t}")
        if theirs["outcome"] == K.RUNNING:  # a vehicle that left observes a world without it
            np.testing.assert_array_equal(mine["next_obs"], theirs["next_obs"])
    # By hand: the first step's time term, and its speed term where the vehicle went, each
    # w·β + b with the vehicle's own β.
    beta = (scene.ego if vehicle == 0 else scene.agents[0]).beta
    (time_w, time_b), (speed_w, speed_b) = SIM.reward.time, SIM.reward.speed
    assert fleet[0]["terms"][K.R_TIME] == pytest.approx(time_w * beta + time_b)
    assert fleet[0]["terms"][K.R_SPEED] == pytest.approx((speed_w * beta + speed_b) * policy(0))
    assert fleet[0]["reward"] == pytest.approx(fleet[0]["terms"].sum())
    assert fleet[-1]["outcome"] in (K.SUCCESS, K.COLLISION, K.TIMEOUT)


def _config(**overrides: object) -> Any:
    settings: dict[str, object] = {
        "seed": 3,
        "mix": (0.0, 0.0, 1.0),
        "total_steps": 240,
        "controlled": 2,
        "checkpoint_every": 120,
    }
    return preset("smoke", "mlp", **(settings | overrides))


def _trainer(run_dir: Path, suite: Path, resume: bool = False, **overrides: object) -> Trainer:
    return Trainer(
        _config(**overrides),
        run_dir,
        TrainingSets.load(suite),
        resume=resume,
        progress=False,
        tensorboard=False,
    )


def _params(trainer: Trainer) -> list[torch.Tensor]:
    return [p.detach().clone() for p in trainer.learner.net.parameters()]


def test_a_fleet_run_learns_from_every_controlled_vehicle(
    tmp_path: Path, must_stop_suite: Path
) -> None:
    trainer = _trainer(tmp_path / "run", must_stop_suite)
    assert isinstance(trainer.actor, FleetActor) and trainer.actor.k == 2
    trainer.train()
    # Each world step gives a transition of each running controlled vehicle: more than the
    # steps' count, at most two per world step.
    stored = len(trainer.buffer)
    assert trainer.counters["env_steps"] < stored <= 2 * trainer.counters["env_steps"]
    assert trainer.counters["episodes"] > 0
    # It validates as a fleet: its two vehicles of each validation episode, each its own.
    from midas.evaluate.fleet import controlled_vehicles, fleet_rollout, learned_vehicle_metrics
    from midas.learn.planner import QNetworkPlanner

    policy = QNetworkPlanner(trainer.learner.policy, action_heads=trainer.config.action_heads)
    specs = trainer.validation.episodes.specs
    learned = controlled_vehicles(specs, SIM.max_agents, count=2)
    expected = learned_vehicle_metrics(fleet_rollout(NET, SIM, policy.act_on, specs, learned))
    assert trainer.validation.history[-1]["validation"] == expected
    again = _trainer(tmp_path / "again", must_stop_suite)
    again.train()
    for x, y in zip(_params(trainer), _params(again), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)


def test_a_fleet_run_resumes_as_if_uninterrupted(tmp_path: Path, must_stop_suite: Path) -> None:
    whole = _trainer(tmp_path / "whole", must_stop_suite, controlled="all")
    whole.train()
    _trainer(tmp_path / "split", must_stop_suite, controlled="all", total_steps=120).train()
    resumed = _trainer(tmp_path / "split", must_stop_suite, resume=True, controlled="all")
    resumed.train()
    assert resumed.counters == whole.counters
    for x, y in zip(_params(whole), _params(resumed), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    # A damaged fleet state is refused by name.
    last = tmp_path / "split" / "last.pt"
    data = load_checkpoint(last)
    data["fleet"]["vehicles"][0, 0] = 99
    save_checkpoint(data, last)
    with pytest.raises(CheckpointError, match=r"fleet\.vehicles"):
        _trainer(tmp_path / "split", must_stop_suite, resume=True, controlled="all")
    del data["fleet"]
    save_checkpoint(data, last)
    with pytest.raises(CheckpointError, match="lacks field 'fleet'"):
        _trainer(tmp_path / "split", must_stop_suite, resume=True, controlled="all")


def test_one_controlled_vehicle_is_the_single_egos_run(tmp_path: Path, suite: Path) -> None:
    """k = 1 is the plain actor, its run the one without the field: bit for bit."""
    plain = preset("smoke", "mlp", seed=3, mix=(0.0, 0.0, 1.0), total_steps=200)
    assert plain.controlled == 1
    runs = []
    for name, config in (("plain", plain), ("one", dataclasses.replace(plain, controlled=1))):
        trainer = Trainer(config, tmp_path / name, TrainingSets.load(suite), progress=False)
        assert type(trainer.actor) is Actor
        trainer.train()
        runs.append(_params(trainer))
    for x, y in zip(*runs, strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)


def test_controlled_values_are_checked(tmp_path: Path, must_stop_suite: Path) -> None:
    for bad in (0, -1, "some", 1.5, True):
        with pytest.raises(ConfigError, match="controlled must be a count"):
            _config(controlled=bad)
    with pytest.raises(ConfigError, match=r"at most the vehicles a world holds"):
        _trainer(tmp_path / "big", must_stop_suite, controlled=SIM.max_agents + 1)
    argv = ["train", "--model", "mlp", "--preset", "smoke", "--out", str(tmp_path)]
    with pytest.raises(SystemExit):
        main([*argv, "--controlled", "0"])
    assert main([*argv, "--controlled", "2", "--set", "controlled=3"]) == 2
