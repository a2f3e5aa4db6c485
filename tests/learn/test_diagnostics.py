"""The diagnostic scripts of ``benchmarks/``: collision modes and evaluation on unseen noise."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import ModuleType

import pytest

from midas.learn import Trainer, preset
from midas.learn.acting import TrainingSets

ROOT = Path(__file__).resolve().parents[2]


def _script(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_collision_modes_are_the_evaluations_collisions(must_stop_suite: Path) -> None:
    """The Car Follower does not yield to crossing traffic: it collides in these episodes, in
    exactly the episodes ``evaluate`` finds, driving (its last action go)."""
    from midas.evaluate.evaluation import EvalOptions, evaluate
    from midas.planners import CarFollower
    from midas.scenarios.suite import load_suite_dataset
    from midas.sim import SimConfig
    from tests.learn.scenes import NET

    modes = _script("collision_modes").collision_modes("car-follower", 0.0, str(must_stop_suite))
    validation = load_suite_dataset("validation", NET, must_stop_suite)
    result = evaluate(NET, SimConfig(), CarFollower(), validation, EvalOptions(trials=1))
    collided = [i for i, r in enumerate(result.records) if r["outcome"] == "collision"]
    assert modes["episodes"] == 16 and modes["episodes_by_kind"] == {"collision": 16}
    assert modes["agents_by_kind"] == {"collision": 2.0}
    assert modes["episode_indices"] == collided and modes["collisions"] > 0
    assert modes["collisions_by_kind"] == {"collision": len(collided)}
    assert sum(modes["go_steps_in_last_5"]) == modes["collisions"] == modes["last_action_go"]


def test_unseen_noise_trial_0_is_the_trainers_noisy_validation(
    tmp_path: Path, must_stop_suite: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Trial 0 holds the draws a ``validation_noise`` run chose on; trials 1… others."""
    config = preset("smoke", "mlp", seed=1, total_steps=200, mix=(0.0, 0.0, 1.0))
    suite = must_stop_suite
    trainer = Trainer(config, tmp_path / "run", TrainingSets.load(suite), progress=False)
    trainer.train()
    out = tmp_path / "rows.json"
    script = _script("unseen_noise")
    checkpoint = str(tmp_path / "run" / "final.pt")
    args = [checkpoint, "--noise", "0.5", "--datasets-dir", str(suite), "--json", str(out)]
    assert script.main([*args, "--trials", "0"]) == 0
    (row,) = json.loads(out.read_text())
    noisy = trainer.validation.metrics(trainer.learner, trainer.device, 0.5)
    assert row["episodes"] == 16
    assert (
        {k: row[k] for k in noisy}
        == noisy
        != trainer.validation.metrics(trainer.learner, trainer.device)
    )
    assert script.main([*args, "--trials", "1", "2"]) == 0
    assert json.loads(out.read_text())[0]["episodes"] == 32
    assert "| " + checkpoint in capsys.readouterr().out
    with pytest.raises(SystemExit):
        script.main([checkpoint, "--trials", "-1"])
