"""Seeds trained together: the same seed alike whoever it is trained beside, close to it trained
alone, exact resume, one member's files, the steps schedule, bad groups, the command line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from midas.cli import main
from midas.errors import ConfigError
from midas.learn import Trainer, preset
from midas.learn.acting import TrainingSets
from midas.learn.checkpoint import load_checkpoint
from midas.learn.config import TrainConfig
from midas.learn.group import TrainerGroup, check_group
from midas.learn.replay import PrioritizedReplayBuffer
from midas.names import MODELS

OPTIONS = {
    "consistent_bellman": True,
    "policy_ema": 0.9,
    "grad_clip": 5.0,
    "advantage_learning": 0.5,
}


def _config(model: str = "mlp", seed: int = 0, **overrides: object) -> TrainConfig:
    settings: dict[str, object] = {
        "mix": (0.0, 0.0, 1.0),
        "total_steps": 120,
        "update_schedule": "steps",
        **OPTIONS,
    }
    return preset("smoke", model, seed=seed, **(settings | overrides))


def _trainer(run_dir: Path, suite: Path, config: TrainConfig, resume: bool = False) -> Trainer:
    return Trainer(
        config, run_dir, TrainingSets.load(suite), resume=resume, progress=False, tensorboard=False
    )


def _group(
    root: Path, suite: Path, seeds: list[int], resume: bool = False, **overrides: object
) -> TrainerGroup:
    trainers = [
        _trainer(root / f"seed{s}", suite, _config(seed=s, **overrides), resume) for s in seeds
    ]
    return TrainerGroup(trainers, progress=False)


def _params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


@pytest.mark.parametrize("model", MODELS)
def test_a_seed_trains_alike_whoever_it_is_trained_beside(
    tmp_path: Path, suite: Path, model: str
) -> None:
    first = _group(tmp_path / "a", suite, [0, 1], model=model, total_steps=40)
    second = _group(tmp_path / "b", suite, [2, 0], model=model, total_steps=40)
    first.train()
    second.train()
    a, b = first.trainers[0], second.trainers[1]
    assert a.counters == b.counters and a.counters["updates"] > 0
    for x, y in zip(
        _params(a.learner.net) + _params(a.learner.policy),
        _params(b.learner.net) + _params(b.learner.policy),
        strict=True,
    ):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    # ... and the members differ from each other.
    assert any(
        not torch.equal(x, y)
        for x, y in zip(_params(a.learner.net), _params(first.trainers[1].learner.net), strict=True)
    )


def _priorities(trainer: Trainer) -> np.ndarray:
    assert isinstance(trainer.buffer, PrioritizedReplayBuffer)
    return trainer.buffer.priority


def test_prioritized_members_train_alike_whoever_they_are_trained_beside(
    tmp_path: Path, suite: Path
) -> None:
    """Each member's priorities come from its own TD errors (its slice of the group's)."""
    first = _group(tmp_path / "a", suite, [0, 1], total_steps=60, priority_alpha=0.6)
    second = _group(tmp_path / "b", suite, [2, 0], total_steps=60, priority_alpha=0.6)
    first.train()
    second.train()
    a, b = first.trainers[0], second.trainers[1]
    assert a.counters == b.counters and a.counters["updates"] > 0
    np.testing.assert_array_equal(_priorities(a), _priorities(b))
    assert not np.array_equal(_priorities(a), _priorities(first.trainers[1]))
    for x, y in zip(_params(a.learner.net), _params(b.learner.net), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)


def _flat(module: torch.nn.Module) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1) for p in module.parameters()])


@pytest.mark.parametrize("model", MODELS)
def test_a_member_is_the_seed_trained_alone_up_to_rounding(
    tmp_path: Path, suite: Path, model: str
) -> None:
    """40 steps: 40 updates (owed from step 36 on) from the same batches. Adam turns rounding
    in near-zero gradients into steps of up to lr, so the whole change of the parameters is
    compared: the two runs' changes agree to 1 %."""
    alone = _trainer(tmp_path / "alone", suite, _config(model, 0, total_steps=40))
    start = _flat(alone.learner.net)
    alone.train()
    group = _group(tmp_path / "group", suite, [0, 1], model=model, total_steps=40)
    torch.testing.assert_close(_flat(group.trainers[0].learner.net), start, rtol=0, atol=0)
    group.train()
    member = group.trainers[0]
    assert member.counters == alone.counters and alone.counters["updates"] == 40
    for a, b in (
        (member.learner.net, alone.learner.net),
        (member.learner.lagged, alone.learner.lagged),
    ):
        change = _flat(b) - start
        assert change.norm() > 0
        assert (_flat(a) - _flat(b)).norm() < 0.01 * change.norm()


def test_stopped_and_resumed_group_equals_uninterrupted(tmp_path: Path, suite: Path) -> None:
    whole = _group(tmp_path / "whole", suite, [0, 1])
    whole.train()
    _group(tmp_path / "split", suite, [0, 1], total_steps=60).train()
    resumed = _group(tmp_path / "split", suite, [0, 1], resume=True)
    resumed.train()
    for w, r in zip(whole.trainers, resumed.trainers, strict=True):
        assert w.counters == r.counters
        for x, y in zip(
            _params(w.learner.net) + _params(w.learner.policy),
            _params(r.learner.net) + _params(r.learner.policy),
            strict=True,
        ):
            torch.testing.assert_close(x, y, rtol=0, atol=0)
    # A member's run goes on alone from where the group left it.
    alone = _trainer(tmp_path / "split" / "seed1", suite, _config(seed=1, total_steps=160), True)
    alone.train()
    assert alone.counters["env_steps"] == 160


def test_a_members_files_are_its_own(tmp_path: Path, suite: Path) -> None:
    group = _group(tmp_path, suite, [3, 5])
    records = group.train()
    assert [r["trained_with_seeds"] for r in records] == [[3, 5], [3, 5]]
    for trainer in group.trainers:
        data = load_checkpoint(trainer.run_dir / "last.pt")
        for name, p in trainer.learner.net.named_parameters():
            saved = data["network"][name]
            assert saved.shape == p.shape  # one member's, not the stack
            assert saved.untyped_storage().nbytes() == saved.numel() * saved.element_size()
            torch.testing.assert_close(saved, p.detach(), rtol=0, atol=0)
        state = data["optimizer"]["state"]
        assert len(state) == len(list(trainer.learner.net.parameters()))
        for i, p in enumerate(trainer.learner.net.parameters()):
            assert state[i]["exp_avg"].shape == p.shape
            assert float(state[i]["step"]) == trainer.counters["updates"]


def test_the_steps_schedule_owes_num_worlds_updates_per_step(tmp_path: Path, suite: Path) -> None:
    """Smoke: 4 worlds, learning starts above 32 stored transitions; a 3-step window holds back
    2 steps of each world, so updates are owed from the 11th step (44 > 32 + 8) on."""
    for n_step, first_due in ((1, 9), (3, 11)):
        cfg = _config(n_step=n_step, total_steps=80)
        trainer = _trainer(tmp_path / f"n{n_step}", suite, cfg)
        due = []
        for _ in range(14):
            trainer.act()
            due.append(trainer.updates_due())
            for _ in range(due[-1]):
                trainer.count_update()
        start = first_due - 1
        assert due[:start] == [0] * start
        assert due[start:] == [4 * first_due] + [4] * (13 - start)


def test_bad_groups_fail_clearly(tmp_path: Path, suite: Path) -> None:
    with pytest.raises(ConfigError, match="update_schedule 'steps'"):
        check_group([_config(seed=0, update_schedule="episodes")])
    with pytest.raises(ConfigError, match="must differ"):
        check_group([_config(seed=1), _config(seed=1)])
    with pytest.raises(ConfigError, match="one config but for their seeds"):
        check_group([_config(seed=0), _config(seed=1, lr=0.5)])
    with pytest.raises(ConfigError, match="compile"):
        check_group([dataclasses.replace(_config(seed=0), compile=True)])
    with pytest.raises(ConfigError, match="at least one"):
        check_group([])
    _group(tmp_path / "short", suite, [0], total_steps=40).train()
    behind = _trainer(tmp_path / "short" / "seed0", suite, _config(seed=0), resume=True)
    fresh = _trainer(tmp_path / "fresh", suite, _config(seed=1))
    with pytest.raises(ConfigError, match="same step"):
        TrainerGroup([behind, fresh])


def test_seeds_together_from_the_command_line(
    tmp_path: Path, suite: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "train",
        "--model",
        "deepset",
        "--preset",
        "smoke",
        "--steps",
        "60",
        "--seeds",
        "0",
        "2",
        "--out",
        str(tmp_path),
        "--datasets-dir",
        str(suite),
        "--quiet",
    ]
    assert main(argv) == 2  # the smoke preset owes updates when episodes end
    assert "update_schedule" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing written
    assert main([*argv, "--set", "update_schedule=steps"]) == 0
    out = capsys.readouterr().out
    for seed in (0, 2):
        run = tmp_path / f"deepset-smoke-seed{seed}"
        assert f"{run.name}: 60 steps" in out
        assert json.loads((run / "run.json").read_text())["trained_with_seeds"] == [0, 2]
    assert main([*argv, "--set", "update_schedule=steps", "--name", "x"]) == 2
    assert "--name" in capsys.readouterr().err
