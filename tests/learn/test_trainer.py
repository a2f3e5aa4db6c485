"""The trainer: learning a trivially learnable case, determinism, exact resume, checkpoints."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numba
import numpy as np
import pytest
import torch

from midas.cli import main
from midas.errors import CheckpointError, ConfigError, TrainingError
from midas.evaluate import rollout
from midas.learn import QNetworkPlanner, Trainer, preset
from midas.learn.acting import TrainingSets
from midas.learn.checkpoint import load_checkpoint, save_checkpoint
from midas.learn.replay import PrioritizedReplayBuffer
from midas.learn.trainer import spread_indices
from midas.learn.validation import better
from midas.sim import SimConfig
from midas.sim import kernels as K
from midas.sim.world import World
from tests.learn.scenes import NET, alone_record


def _config(**overrides: object) -> object:
    settings: dict[str, object] = {"seed": 3, "mix": (0.0, 0.0, 1.0), "total_steps": 400}
    return preset("smoke", "mlp", **(settings | overrides))


def _train(run_dir: Path, suite: Path, **overrides: object) -> Trainer:
    trainer = Trainer(
        _config(**overrides), run_dir, TrainingSets.load(suite), progress=False, tensorboard=False
    )  # type: ignore[arg-type]
    trainer.train()
    return trainer


def _resumed(run_dir: Path, suite: Path, **overrides: object) -> Trainer:
    return Trainer(
        _config(**overrides),  # type: ignore[arg-type]
        run_dir,
        TrainingSets.load(suite),
        resume=True,
        progress=False,
        tensorboard=False,
    )


def _params(trainer: Trainer) -> list[torch.Tensor]:
    return [p.detach().clone() for p in trainer.learner.net.parameters()]


def test_learns_to_drive_when_driving_is_always_right(tmp_path: Path, suite: Path) -> None:
    trainer = _train(tmp_path / "run", suite)
    record = json.loads((tmp_path / "run" / "run.json").read_text())
    assert record["final_validation"]["success"] == 100.0
    assert record["counters"]["updates"] > 100
    assert record["dataset_hashes"]["validation"]
    timing = record["timing"]
    assert {"acting_s", "updates_s", "updates_fraction", "sampling_fraction"} <= set(timing)
    assert 0 < timing["sampling_s"] < timing["updates_s"]  # sampling is part of the updates
    assert timing["acting_fraction"] + timing["updates_fraction"] <= 1.0
    for name in ("last.pt", "best.pt", "final.pt"):
        assert (tmp_path / "run" / name).is_file()
    planner = QNetworkPlanner.from_checkpoint(tmp_path / "run" / "final.pt", SimConfig())
    rec = rollout(
        NET, SimConfig(), planner, [e.spec for e in [alone_record(200), alone_record(201)]]
    )
    assert np.all(rec.outcome == K.SUCCESS)
    assert trainer.counters["env_steps"] == 400


def test_same_seed_same_parameters(tmp_path: Path, suite: Path) -> None:
    a = _params(_train(tmp_path / "a", suite))
    b = _params(_train(tmp_path / "b", suite))
    for x, y in zip(a, b, strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    c = _params(_train(tmp_path / "c", suite, seed=4))
    assert any(not torch.equal(x, y) for x, y in zip(a, c, strict=True))


def test_stopped_and_resumed_equals_uninterrupted(tmp_path: Path, suite: Path) -> None:
    whole = _train(tmp_path / "whole", suite)
    _train(tmp_path / "split", suite, total_steps=200)
    resumed = _resumed(tmp_path / "split", suite)
    resumed.train()
    assert resumed.counters == whole.counters
    for x, y in zip(_params(whole), _params(resumed), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    with pytest.raises(CheckpointError, match="different settings"):
        _resumed(tmp_path / "split", suite, lr=0.5)


def test_resume_refuses_more_updates_than_its_steps_earn(tmp_path: Path, suite: Path) -> None:
    _train(tmp_path / "run", suite, total_steps=200)
    state = load_checkpoint(tmp_path / "run" / "last.pt")
    earned = state["counters"]["env_steps"] * state["train_config"]["updates_per_episode_step"]
    assert state["counters"]["updates"] + state["pending_updates"] <= earned + 1
    for pending in (10**40, earned + 2.0):  # 10**40 pending updates ran on for ever
        hostile = {k: v for k, v in state.items() if k not in ("format", "version")}
        save_checkpoint({**hostile, "pending_updates": pending}, tmp_path / "run" / "last.pt")
        with pytest.raises(CheckpointError, match="environment steps earn"):
            _resumed(tmp_path / "run", suite)


def test_a_damaged_last_pt_is_refused_before_the_run_is_built(
    tmp_path: Path,
    suite: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Issue 33: the checkpoint of ``--resume`` is read and checked before the networks, the
    replay buffer and the worlds are made (a refusal then comes at once)."""
    _train(tmp_path / "run", suite, total_steps=200)
    state = load_checkpoint(tmp_path / "run" / "last.pt")
    hostile = {k: v for k, v in state.items() if k not in ("format", "version")}
    hostile["counters"] = {**state["counters"], "env_steps": state["counters"]["env_steps"] + 1}
    save_checkpoint(hostile, tmp_path / "run" / "last.pt")

    def not_yet(*args: object, **kwargs: object) -> None:
        raise AssertionError("the learner was built before the checkpoint was checked")

    monkeypatch.setattr("midas.learn.trainer.Learner", not_yet)
    with pytest.raises(CheckpointError, match="must be a multiple of"):
        _resumed(tmp_path / "run", suite)
    # `midas train --resume` reads it before the data sets: a missing suite is not the error.
    argv = ["train", "--model", "mlp", "--preset", "smoke", "--seed", "3", "--steps", "400"]
    argv += ["--set", "mix=[0.0,0.0,1.0]", "--out", str(tmp_path), "--name", "run", "--resume"]
    assert main([*argv, "--datasets-dir", str(tmp_path / "no-suite")]) == 2
    assert "counters.env_steps" in capsys.readouterr().err


def test_a_run_keeps_the_simulator_to_its_threads(tmp_path: Path, suite: Path) -> None:
    """``threads``: torch's and the simulator's parallel kernels' (validation runs them: beside
    another run on a small machine, more threads than the run's share slow it by a third or
    more). The parameters do not depend on it."""
    before = (torch.get_num_threads(), numba.get_num_threads())
    try:
        one = _train(tmp_path / "one", suite, threads=1)
        assert (torch.get_num_threads(), numba.get_num_threads()) == (1, 1)
    finally:
        torch.set_num_threads(before[0])
        numba.set_num_threads(before[1])
    default = _train(tmp_path / "default", suite)
    for x, y in zip(_params(one), _params(default), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)


def test_bad_checkpoints_fail_clearly(tmp_path: Path, suite: Path) -> None:
    _train(tmp_path / "run", suite, total_steps=40)
    good = tmp_path / "run" / "final.pt"
    data = load_checkpoint(good)
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match=r"truncated\.pt: not a readable checkpoint"):
        load_checkpoint(truncated)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=r"garbage\.pt"):
        load_checkpoint(garbage)
    old = tmp_path / "old.pt"
    torch.save({**data, "version": 0}, old)
    with pytest.raises(CheckpointError, match="version 0"):
        load_checkpoint(old)
    partial = tmp_path / "partial.pt"
    torch.save({k: v for k, v in data.items() if k != "network"}, partial)
    with pytest.raises(CheckpointError, match="lacks field"):
        load_checkpoint(partial)
    with pytest.raises(CheckpointError, match="cannot read the checkpoint file: no such file"):
        load_checkpoint(tmp_path / "missing.pt")
    other = tmp_path / "other-sim.pt"
    save_checkpoint(
        {k: v for k, v in data.items() if k not in ("format", "version")} | {"num_features": 7},
        other,
    )
    with pytest.raises(CheckpointError, match="7 features"):
        QNetworkPlanner.from_checkpoint(other, SimConfig())
    wrong = tmp_path / "wrong-model.pt"
    cfg = dict(data["train_config"], model="midas")
    save_checkpoint(
        {k: v for k, v in data.items() if k not in ("format", "version")} | {"train_config": cfg},
        wrong,
    )
    with pytest.raises(CheckpointError, match="do not fit a midas network"):
        QNetworkPlanner.from_checkpoint(wrong, SimConfig())
    # An optimizer state laid out for other parameters (as MIDAS's before its heads were stacked).
    last = tmp_path / "run" / "last.pt"
    state = load_checkpoint(last)
    optimizer = state["optimizer"]
    optimizer["param_groups"][0]["params"] = optimizer["param_groups"][0]["params"][:-1]
    save_checkpoint({k: v for k, v in state.items() if k not in ("format", "version")}, last)
    with pytest.raises(CheckpointError, match="optimizer state does not fit"):
        _resumed(tmp_path / "run", suite, total_steps=40)


def test_train_and_eval_from_the_command_line(
    tmp_path: Path, suite: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "train",
        "--model",
        "deepset",
        "--preset",
        "smoke",
        "--steps",
        "80",
        "--seed",
        "1",
        "--out",
        str(tmp_path),
        "--datasets-dir",
        str(suite),
        "--quiet",
    ]
    assert main(argv) == 0
    assert "best validation" in capsys.readouterr().out
    run = tmp_path / "deepset-smoke-seed1"
    assert (run / "run.json").is_file() and (run / "tb").is_dir()
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run / "tb"), size_guidance={"tensors": 0}).Reload()
    tags = events.Tags()
    assert {"perf/env_steps_per_s", "perf/updates_per_s", "validation/success"} <= set(
        tags["scalars"]
    )
    assert "config/text_summary" in tags["tensors"]  # the settings, as a table
    # The HPARAMS tab: the settings with the best and the final validation.
    assert {"hparam/best_success", "hparam/final_success"} <= set(tags["scalars"])
    assert "_hparams_/session_start_info" in events.PluginTagToContent("hparams")
    assert main(argv) == 2  # the run exists: --resume or another --name
    assert "--resume" in capsys.readouterr().err
    assert main([*argv[:6], "160", *argv[7:], "--resume"]) == 0
    assert json.loads((run / "run.json").read_text())["counters"]["env_steps"] == 160
    out = tmp_path / "eval.json"
    assert (
        main(
            [
                "eval",
                "--planner",
                f"checkpoint:{run / 'best.pt'}",
                "--dataset",
                "validation",
                "--datasets-dir",
                str(suite),
                "--trials",
                "1",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    assert json.loads(out.read_text())["planner"].startswith("checkpoint:")
    one = tmp_path / "eval-one-thread.json"
    before = (torch.get_num_threads(), numba.get_num_threads())
    try:
        eval_argv = ["eval", "--planner", f"checkpoint:{run / 'best.pt'}", "--dataset"]
        eval_argv += ["validation", "--datasets-dir", str(suite), "--trials", "1"]
        assert main([*eval_argv, "--threads", "1", "--json", str(one)]) == 0
        assert (torch.get_num_threads(), numba.get_num_threads()) == (1, 1)
    finally:
        torch.set_num_threads(before[0])
        numba.set_num_threads(before[1])
    assert one.read_text() == out.read_text()  # the same result on one thread
    assert (
        main(
            [
                "eval",
                "--planner",
                f"checkpoint:{tmp_path / 'nope.pt'}",
                "--dataset",
                "validation",
                "--datasets-dir",
                str(suite),
            ]
        )
        == 2
    )


def test_bad_training_settings() -> None:
    with pytest.raises(ConfigError, match="model"):
        preset("smoke", "transformer")
    with pytest.raises(ConfigError, match="preset"):
        preset("huge", "mlp")
    with pytest.raises(ConfigError, match="variant"):
        preset("smoke", "mlp", variant="quadruple")
    with pytest.raises(ConfigError, match="mix"):
        preset("smoke", "mlp", mix=(0.5, 0.5, 0.5))
    with pytest.raises(ConfigError, match="compile must be true or false"):
        preset("smoke", "mlp", compile="yes")


def test_validation_subsets_spread_over_the_set() -> None:
    assert spread_indices(10, 3) == [0, 3, 6]
    half = spread_indices(200, 100)  # the suite's validation set: 100 generic, then interaction
    assert len(set(half)) == 100 and sum(i < 100 for i in half) == 50
    assert spread_indices(5, 0) == spread_indices(5, 9) == [0, 1, 2, 3, 4]


def test_the_best_checkpoint_is_success_minus_collision_then_time() -> None:
    def m(success: float, collision: float, ttf: float) -> dict[str, float]:
        return {"success": success, "collision": collision, "timeout": 0.0, "time_to_finish": ttf}

    assert better(m(80, 0, 90), None)
    assert better(m(80, 0, 90), m(85, 10, 60))  # 80 beats 75, though it times out more
    assert not better(m(85, 10, 60), m(80, 0, 90))
    assert better(m(80, 5, 60), m(80, 5, 61)) and not better(m(80, 5, 61), m(80, 5, 60))
    # With a noisy validation the two scores are averaged: (80 + 60) / 2 = 70 beats
    # (85 + 50) / 2 = 67.5, though the first is worse without noise.
    noisy = {"noise_success": 70.0, "noise_collision": 10.0}
    noisier = {"noise_success": 60.0, "noise_collision": 10.0}
    assert better(m(80, 0, 90) | noisy, m(90, 5, 60) | noisier)
    assert not better(m(90, 5, 60) | noisier, m(80, 0, 90) | noisy)
    # A record without a noisy validation (a run resumed with the option changed): noise-free.
    assert not better(m(80, 0, 90) | noisy, m(90, 5, 60))


def test_compiled_forwards_on_next_states_still_learn(tmp_path: Path, suite: Path) -> None:
    trainer = _train(tmp_path / "compiled", suite, compile=True)
    assert isinstance(trainer.learner.online_next, torch._dynamo.eval_frame.OptimizedModule)
    assert trainer.counters["updates"] > 100
    record = json.loads((tmp_path / "compiled" / "run.json").read_text())
    assert record["compile_fallback"] is None
    assert record["config"]["compile"] is True
    assert record["final_validation"]["success"] == 100.0


def test_a_failed_compile_goes_on_eager_and_says_why(
    tmp_path: Path, suite: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken_compile(_module: object, **_kwargs: object) -> object:
        def forward(*_args: object) -> None:
            raise torch._dynamo.exc.TorchDynamoException("no compiler here\nmore detail")

        return forward

    eager = _params(_train(tmp_path / "eager", suite))
    monkeypatch.setattr(torch, "compile", broken_compile)
    fell_back = _train(tmp_path / "fell-back", suite, compile=True)
    assert fell_back.counters["updates"] > 100
    record = json.loads((tmp_path / "fell-back" / "run.json").read_text())
    assert record["compile_fallback"] == "TorchDynamoException: no compiler here"
    for x, y in zip(eager, _params(fell_back), strict=True):  # it failed before changing anything
        torch.testing.assert_close(x, y, rtol=0, atol=0)


EVERY_OPTION = {
    "n_step": 3,
    "consistent_bellman": True,
    "policy_ema": 0.9,
    "lr_warmup_steps": 60,
    "lr_end": 0.2,
    "loss": "huber",
    "update_schedule": "steps",
    "explore_repeat": 4.0,
    "advantage_learning": 0.5,
    "action_noise": 0.1,
    "priority_alpha": 0.6,
    "validation_noise": 0.1,
    "action_heads": "min",
    "junction_stop_penalty": 0.5,
    "car_follower_agents": 0.2,
    "agent_ttc_scale": (0.5, 2.0),
    "agent_reaction_steps": (0, 4),
    "mix": (0.5, 0.0, 0.5),  # generic episodes have agents for the varied traffic
}


class _KilledError(Exception):
    """The run stops here, as if its process were killed."""

    pass


def _killed_at(step: int, run_dir: Path, suite: Path, **overrides: object) -> None:
    """Train until the checkpoint at ``step`` is written, then stop as a killed run would."""
    trainer = Trainer(
        _config(checkpoint_every=step, **overrides),  # type: ignore[arg-type]
        run_dir,
        TrainingSets.load(suite),
        progress=False,
        tensorboard=False,
    )
    after_updates = trainer.after_updates

    def then_die(loop: object, updates_s: float) -> None:
        after_updates(loop, updates_s)  # type: ignore[arg-type]
        if trainer.counters["env_steps"] >= step:
            raise _KilledError

    trainer.after_updates = then_die  # type: ignore[method-assign]
    with pytest.raises(_KilledError):
        trainer.train()


def test_every_learner_option_same_seed_same_parameters_and_exact_resume(
    tmp_path: Path, suite: Path
) -> None:
    whole = _train(tmp_path / "whole", suite, **EVERY_OPTION)
    again = _train(tmp_path / "again", suite, **EVERY_OPTION)
    for x, y in zip(_params(whole), _params(again), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    # Killed after its checkpoint at step 200 and resumed (the same total_steps: the cosine of
    # the learning rate spans the run).
    _killed_at(200, tmp_path / "split", suite, **EVERY_OPTION)
    resumed = _resumed(tmp_path / "split", suite, **EVERY_OPTION)
    assert resumed.counters["env_steps"] == 200 and resumed.counters["updates"] > 0
    resumed.train()
    assert resumed.counters == whole.counters
    for a, b in (
        (whole.learner.net, resumed.learner.net),
        (whole.learner.policy, resumed.learner.policy),
    ):
        for x, y in zip(a.parameters(), b.parameters(), strict=True):
            torch.testing.assert_close(x, y, rtol=0, atol=0)
    # The evaluated policy is the average, not the online network; best.pt carries it.
    assert whole.learner.policy is not whole.learner.net
    assert any(
        not torch.equal(x, y)
        for x, y in zip(_params(whole), whole.learner.policy.parameters(), strict=True)
    )
    best = load_checkpoint(tmp_path / "whole" / "best.pt")
    assert set(best["policy"]) == set(best["network"])
    record = json.loads((tmp_path / "whole" / "run.json").read_text())
    assert [h["env_steps"] for h in record["history"]] == [400]
    assert record["history"][0]["validation"] == record["final_validation"]
    assert {"success", "return"} <= set(record["history"][0]["training"])
    assert record["final_validation"]["success"] == 100.0


def test_the_policy_average_follows_the_online_weights(tmp_path: Path, suite: Path) -> None:
    """policy ← d·policy + (1 − d)·online after every update: one update by hand."""
    trainer = Trainer(
        _config(policy_ema=0.75, learning_starts=0),  # type: ignore[arg-type]
        tmp_path / "run",
        TrainingSets.load(suite),
        progress=False,
        tensorboard=False,
    )
    with torch.no_grad():
        for p in trainer.learner.policy.parameters():
            p.fill_(1.0)
    for _ in range(3):
        trainer.act()
    trainer._update()
    for avg, cur in zip(
        trainer.learner.policy.parameters(), trainer.learner.net.parameters(), strict=True
    ):
        torch.testing.assert_close(avg, 0.75 + 0.25 * cur.detach())


def test_learning_rate_schedule_by_hand() -> None:
    cfg = preset("smoke", "mlp", lr=1.0, total_steps=110, lr_warmup_steps=10, lr_end=0.1)
    assert cfg.learning_rate(0) == pytest.approx(0.1)
    assert cfg.learning_rate(9) == pytest.approx(1.0)
    assert cfg.learning_rate(10) == pytest.approx(1.0)
    assert cfg.learning_rate(60) == pytest.approx(0.1 + 0.9 * 0.5)
    assert cfg.learning_rate(110) == pytest.approx(0.1)
    assert cfg.learning_rate(500) == pytest.approx(0.1)
    constant = preset("smoke", "mlp", lr=0.5)
    assert {constant.learning_rate(s) for s in (0, 100, 10**6)} == {0.5}


def test_priority_exponent_by_hand() -> None:
    cfg = preset("smoke", "mlp", total_steps=200, priority_alpha=0.6, priority_beta=0.4)
    assert cfg.priority_exponent(0) == pytest.approx(0.4)
    assert cfg.priority_exponent(100) == pytest.approx(0.7)
    assert cfg.priority_exponent(200) == cfg.priority_exponent(10**6) == pytest.approx(1.0)


def test_prioritized_replay_learns_from_its_td_errors(tmp_path: Path, suite: Path) -> None:
    """The run's buffer is prioritized; every transition an update drew carries the priority
    (|δ| + 0.001)^α of its TD error, so the priorities are no longer all the first one's."""
    trainer = _train(tmp_path / "per", suite, priority_alpha=0.6)
    buffer = trainer.buffer
    assert isinstance(buffer, PrioritizedReplayBuffer) and trainer.counters["updates"] > 0
    priority = buffer.priority[: len(buffer)]
    assert len(np.unique(priority)) > len(priority) // 2
    assert buffer.max_priority >= priority.max()
    batch = trainer.sample()
    assert batch.weight is not None and float(batch.weight.max()) == 1.0
    loss, q_mean, td_error = trainer.learner.update(batch)
    trainer.learned(batch, loss, q_mean, td_error)
    assert batch.index is not None
    last = {int(i): float(e) for i, e in zip(batch.index, td_error, strict=True)}
    np.testing.assert_allclose(
        buffer.priority[list(last)], (np.array(list(last.values())) + 1e-3) ** 0.6, rtol=1e-6
    )
    assert not isinstance(_train(tmp_path / "uniform", suite).buffer, PrioritizedReplayBuffer)


def test_bad_learner_options() -> None:
    for settings, message in (
        ({"n_step": 0}, "n_step"),
        ({"policy_ema": 1.0}, "policy_ema"),
        ({"advantage_learning": 1.0}, "advantage_learning"),
        ({"advantage_learning": True}, "advantage_learning"),
        ({"lr_end": 1.5}, "lr_end"),
        ({"loss": "l1"}, "loss"),
        ({"consistent_bellman": 1}, "consistent_bellman"),
        ({"lr_warmup_steps": -1}, "lr_warmup_steps"),
        ({"update_schedule": "updates"}, "update_schedule"),
        ({"priority_alpha": -0.1}, "priority_alpha"),
        ({"priority_alpha": 1.5}, "priority_alpha"),
        ({"priority_beta": 2.0}, "priority_beta"),
    ):
        with pytest.raises(ConfigError, match=message):
            preset("smoke", "mlp").with_settings(settings)
    with pytest.raises(ConfigError, match="unknown training setting"):
        preset("smoke", "mlp").with_settings({"n_steps": 3})


def test_learns_to_stop_where_going_always_collides(tmp_path: Path, must_stop_suite: Path) -> None:
    from midas.planners import Oracle
    from midas.scenarios.suite import load_suite_dataset

    validation = load_suite_dataset("validation", NET, must_stop_suite)
    oracle = rollout(NET, SimConfig(), Oracle(), validation.specs)
    assert np.all(oracle.outcome == K.SUCCESS)  # stopping at the right time gets through
    trainer = Trainer(
        preset(
            "smoke",
            "mlp",
            seed=0,
            mix=(0.0, 1.0, 0.0),
            total_steps=1200,
            consistent_bellman=True,
        ),
        tmp_path / "run",
        TrainingSets.load(must_stop_suite),
        progress=False,
        tensorboard=False,
    )
    final = trainer.train()["final_validation"]
    # An ego that always goes collides in all of them; the learned one stops in time.
    assert final["collision"] <= 25.0 and final["success"] >= 50.0, final


def test_settings_from_the_command_line(
    tmp_path: Path, suite: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["train", "--model", "mlp", "--preset", "smoke", "--steps", "40", "--quiet"]
    argv += ["--out", str(tmp_path), "--datasets-dir", str(suite)]
    sets = ["--set", "consistent_bellman=true", "--set", "loss=huber", "--set", "policy_ema=0.5"]
    assert main([*argv, *sets]) == 0
    config = json.loads((tmp_path / "mlp-smoke-seed0" / "run.json").read_text())["config"]
    assert (config["consistent_bellman"], config["loss"], config["policy_ema"]) == (
        True,
        "huber",
        0.5,
    )
    capsys.readouterr()
    for bad, message in (
        ("n_steps=3", "unknown training setting"),
        ("policy_ema=2", "policy_ema"),
        ("consistent_bellman=yes", "consistent_bellman"),
    ):
        assert main([*argv, "--name", "bad", "--set", bad]) == 2
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*argv, "--set", "novalue"])
    assert main(["policies", "list"]) == 0


def test_exploratory_actions_are_kept_for_their_drawn_runs(tmp_path: Path, suite: Path) -> None:
    """εz-greedy by hand: with ε = 1 each world draws a random action and a geometric run
    length when its run is over, and keeps that action for the run; the draws replayed from a
    copy of the exploration stream give every action taken."""
    trainer = Trainer(
        _config(explore_repeat=3.0, eps_start=1.0, eps_end=1.0),  # type: ignore[arg-type]
        tmp_path / "run",
        TrainingSets.load(suite),
        progress=False,
        tensorboard=False,
    )
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = trainer.rngs["exploration"].bit_generator.state
    left, action = np.zeros(4, np.int64), np.zeros(4, np.int64)
    taken, expected, lengths = [], [], []
    for _ in range(30):
        assert not trainer.actor.world.done.any()
        rng.random(4)  # everyone explores (ε = 1)
        coin = rng.integers(0, 2, size=4)
        runs = rng.geometric(1 / 3.0, size=4)
        for b in range(4):
            if left[b] == 0:
                left[b], action[b] = runs[b], coin[b]
                lengths.append(int(runs[b]))
        expected.append(action.copy())
        left -= 1
        trainer.act()
        taken.append(trainer.buffer.action[trainer.buffer.cursor - 4 : trainer.buffer.cursor])
        if trainer.actor.world.done.any():
            break
    np.testing.assert_array_equal(np.array(taken), np.array(expected))
    assert np.mean(lengths) > 1.5, "runs longer than one step"
    np.testing.assert_array_equal(trainer.actor.explore_left, left)
    with pytest.raises(ConfigError, match="explore_repeat"):
        _config(explore_repeat=0.5)
    with pytest.raises(ConfigError, match="explore_repeat"):
        _config(explore_repeat=float("inf"))


def test_training_episodes_carry_the_action_noise_and_validation_does_not(
    tmp_path: Path, suite: Path
) -> None:
    """With ``action_noise`` each training episode gets a fresh noise seed from the episode
    stream (after its draw from the mix), and the training worlds flip the other agents'
    actions as a world built with that noise does; the validation's simulator keeps none."""
    trainer = Trainer(
        _config(action_noise=0.5, mix=(1.0, 0.0, 0.0)),  # type: ignore[arg-type]
        tmp_path / "run",
        TrainingSets.load(suite),
        progress=False,
        tensorboard=False,
    )
    assert trainer.sim.action_noise == 0.0
    cfg = trainer.config
    stream = np.random.default_rng(np.random.SeedSequence(cfg.seed).spawn(4)[0])
    specs = []
    for b in range(cfg.num_worlds):
        _, spec = trainer.actor.mix.draw(stream)
        seed = int(stream.integers(0, 2**64 - 1, dtype=np.uint64, endpoint=True))
        assert trainer.actor.world.state.seed[b] == seed != spec.seed
        specs.append(dataclasses.replace(spec, seed=seed))
    noisy = World(NET, SimConfig(action_noise=0.5), num_worlds=cfg.num_worlds)
    calm = World(NET, SimConfig(), num_worlds=cfg.num_worlds)
    for b, spec in enumerate(specs):
        noisy.load(b, spec)
        calm.load(b, spec)
    actions = np.ones(cfg.num_worlds, np.int64)
    for _ in range(10):
        for world in (trainer.actor.world, noisy, calm):
            world.step(actions)
    np.testing.assert_array_equal(trainer.actor.world.state.s, noisy.state.s)
    assert not np.array_equal(trainer.actor.world.state.s, calm.state.s), "the noise moved someone"
    with pytest.raises(ConfigError, match="action_noise"):
        _config(action_noise=1.5)


def test_a_noisy_validation_is_the_evaluation_at_that_noise_and_counts_in_the_choice(
    tmp_path: Path, suite: Path
) -> None:
    """``validation_noise``: each validation also runs the validation episodes as ``midas eval
    --trials 1 --action-noise`` does; the history holds both, the best record both scores."""
    from midas.evaluate.evaluation import EvalOptions, evaluate

    trainer = _train(tmp_path / "run", suite, validation_noise=0.3, validate_every=200)
    assert trainer.sim.action_noise == 0.0
    assert [h["env_steps"] for h in trainer.validation.history] == [200, 400]
    assert all({"validation", "validation_noise"} <= set(h) for h in trainer.validation.history)
    planner = QNetworkPlanner(trainer.learner.policy, name="final")
    noisy = evaluate(
        NET, SimConfig(), planner, trainer.validation.episodes, EvalOptions(action_noise=0.3)
    )
    noisy_metrics = noisy.result()
    last = trainer.validation.history[-1]["validation_noise"]
    for key in ("success", "collision", "timeout"):
        assert last[key] == pytest.approx(noisy_metrics[key]["mean"])
    assert trainer.validation.metrics(trainer.learner, trainer.device, 0.3) == last
    assert (
        trainer.validation.metrics(trainer.learner, trainer.device)
        == trainer.validation.history[-1]["validation"]
    )
    assert trainer.validation.best is not None and "noise_success" in trainer.validation.best
    with pytest.raises(ConfigError, match="validation_noise"):
        _config(validation_noise=-0.1)


def test_policy_worlds_act_greedily_with_the_evaluated_policy(tmp_path: Path, suite: Path) -> None:
    """With ε = 1 every other world acts at random; the last ``policy_worlds`` take the
    evaluated policy's greedy action (a network of its own here, as with ``policy_ema``)."""
    from midas.learn.networks import greedy_actions

    trainer = Trainer(
        _config(policy_worlds=2, policy_ema=0.5, eps_start=1.0, eps_end=1.0),  # type: ignore[arg-type]
        tmp_path / "run",
        TrainingSets.load(suite),
        progress=False,
        tensorboard=False,
    )
    with torch.no_grad():  # make the evaluated policy differ from the online network: always stop
        for p in trainer.learner.policy.parameters():
            p.zero_()
        trainer.learner.policy.heads[0][-1].bias.copy_(torch.tensor([1.0, 0.0]))
        trainer.learner.policy.heads[1][-1].bias.copy_(torch.tensor([1.0, 0.0]))
    actions = []
    for _ in range(30):
        trainer.act()
        actions.append(trainer.buffer.action[trainer.buffer.cursor - 4 : trainer.buffer.cursor])
    taken = np.array(actions)  # (steps, 4 worlds), while no episode ended
    assert np.all(taken[:, 2:] == 0), "the policy worlds follow the policy: stop"
    assert 0 < taken[:, :2].mean() < 1, "the others explore"
    q = trainer.learner.policy(
        torch.from_numpy(trainer.buffer.obs[:4]),
        torch.from_numpy(trainer.buffer.mask[:4]),
        torch.from_numpy(trainer.buffer.beta[:4]),
    )
    assert greedy_actions(q).tolist() == [0, 0, 0, 0]
    with pytest.raises(ConfigError, match="policy_worlds"):
        _config(policy_worlds=5)


def _rewritten(data: dict[str, object], path: Path, **changes: object) -> Path:
    """``data`` (a loaded checkpoint) written again to ``path`` with ``changes``."""
    save_checkpoint(
        {k: v for k, v in data.items() if k not in ("format", "version")} | changes, path
    )
    return path


def test_untrustworthy_checkpoints_are_refused(tmp_path: Path, suite: Path) -> None:
    """Issue 13: a flipped byte, NaN weights, other observation settings, an unknown model, and
    worlds or a replay buffer out of range never pass as a policy or a resumable run."""
    _train(tmp_path / "run", suite, total_steps=40)
    final = tmp_path / "run" / "final.pt"
    data = load_checkpoint(final)
    assert data["version"] == 4
    # A flipped byte inside the weights: the checksum catches it (torch would not).
    raw = bytearray(final.read_bytes())
    flipped = tmp_path / "flipped.pt"
    raw[len(raw) // 2] ^= 0x40
    flipped.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match=r"checksum mismatch|not a readable"):
        load_checkpoint(flipped)
    # A checkpoint of version 2 (the dict itself, no checksum) still loads.
    v2 = tmp_path / "v2.pt"
    torch.save({**data, "version": 2}, v2)
    assert load_checkpoint(v2)["version"] == 2
    nan_policy = {k: torch.full_like(v, math.nan) for k, v in data["policy"].items()}
    nan = _rewritten(data, tmp_path / "nan.pt", policy=nan_policy)
    with pytest.raises(CheckpointError, match="non-finite"):
        QNetworkPlanner.from_checkpoint(nan, SimConfig())
    with pytest.raises(CheckpointError, match=r"observation settings.*position_scale"):
        QNetworkPlanner.from_checkpoint(final, SimConfig(position_scale=30.0))
    QNetworkPlanner.from_checkpoint(final, SimConfig(action_noise=0.1))  # not an observation one
    unknown = _rewritten(
        data, tmp_path / "unknown.pt", train_config=dict(data["train_config"], model="gpt")
    )
    with pytest.raises(CheckpointError, match="'gpt', not a model"):
        QNetworkPlanner.from_checkpoint(unknown, SimConfig())
    # Resuming: worlds whose route indices leave the map, a replay buffer with action 2, NaN
    # weights. Each is refused before anything runs; last.pt stays as it was.
    last = tmp_path / "run" / "last.pt"
    good = last.read_bytes()
    state = load_checkpoint(last)
    world = dict(state["world"])
    world["route_lane"] = world["route_lane"].clone().fill_(10_000)
    replay = dict(state["replay"])
    replay["action"] = replay["action"].clone().fill_(2)
    for changes, message in (
        ({"world": world}, "saved worlds: snapshot field 'route_lane' outside the map"),
        ({"replay": replay}, "'action' holds actions other than 0 and 1"),
        ({"network": nan_policy}, r"network entry .* non-finite"),
    ):
        _rewritten(state, last, **changes)
        before = last.read_bytes()
        with pytest.raises(CheckpointError, match=message):
            _resumed(tmp_path / "run", suite, total_steps=80)
        assert last.read_bytes() == before
    last.write_bytes(good)
    # Stale temporary files of an interrupted write are removed when the run starts again.
    stale = tmp_path / "run" / ".last.pt.0123456789ab.tmp"
    stale.write_bytes(b"half a checkpoint")
    keep = tmp_path / "run" / "notes.tmp"
    keep.write_bytes(b"the user's")
    _resumed(tmp_path / "run", suite, total_steps=80)
    assert not stale.exists() and keep.exists()


def test_a_diverging_run_stops_and_keeps_its_last_good_checkpoint(
    tmp_path: Path, suite: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = tmp_path / "run"
    trainer = Trainer(
        _config(checkpoint_every=100),  # type: ignore[arg-type]
        run,
        TrainingSets.load(suite),
        progress=False,
        tensorboard=False,
    )
    update = trainer.learner.update
    calls = {"n": 0}

    def diverging(*args: object, **kwargs: object) -> tuple[float, float, torch.Tensor]:
        loss, q, td_error = update(*args, **kwargs)  # type: ignore[arg-type]
        calls["n"] += 1
        return (math.nan if trainer.counters["env_steps"] > 200 else loss, q, td_error)

    monkeypatch.setattr(trainer.learner, "update", diverging)
    with pytest.raises(TrainingError, match=r"diverged at step \d+: the loss of update \d+ is nan"):
        trainer.train()
    assert calls["n"] > 0
    kept = load_checkpoint(run / "last.pt")
    assert 100 <= kept["counters"]["env_steps"] <= 200
    assert all(bool(torch.isfinite(v).all()) for v in kept["network"].values())
    assert not (run / "run.json").exists()
    # Parameters that went non-finite without a NaN loss are caught before a checkpoint.
    with torch.no_grad():
        next(trainer.learner.net.parameters()).fill_(math.inf)
    with pytest.raises(TrainingError, match="online network's parameter"):
        trainer.save()


class _Arbitrary:
    """An object a checkpoint must not hold (unpickling it would run code)."""


def test_a_checkpoint_holding_objects_is_refused_without_torchs_advice(tmp_path: Path) -> None:
    evil = tmp_path / "evil.pt"
    torch.save({"format": "midas-checkpoint", "version": 2, "x": _Arbitrary()}, evil)
    with pytest.raises(CheckpointError, match="objects other than tensors") as caught:
        load_checkpoint(evil)
    assert "weights_only" not in str(caught.value)


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is present")
def test_a_planner_on_a_missing_gpu_is_a_clear_error() -> None:
    from midas.learn.networks import make_network

    net = make_network("mlp", SimConfig().max_agents, SimConfig().num_features)
    with pytest.raises(ConfigError, match="no CUDA device"):
        QNetworkPlanner(net, device="cuda")
    assert (
        main(["eval", "--planner", "pretrained:mlp", "--dataset", "test", "--device", "cuda"]) == 2
    )


def test_every_restored_part_of_a_checkpoint_is_checked(tmp_path: Path, suite: Path) -> None:
    """Issue 13: the counters, the episodes under way, the logs, the random states, the n-step
    windows, the replay buffer's sizes and discounts, and the networks' dtypes and shapes are
    checked before a resume or an evaluation uses them: a CheckpointError naming the field,
    never a traceback or a value quietly converted."""
    _train(tmp_path / "run", suite, total_steps=40)
    last = tmp_path / "run" / "last.pt"
    state = load_checkpoint(last)
    episodes, nstep, replay = dict(state["episodes"]), dict(state["nstep"]), dict(state["replay"])
    network = dict(state["network"])
    first = next(iter(network))
    cases: list[tuple[dict[str, object], str]] = [
        ({"counters": {**state["counters"], "env_steps": -100}}, "'counters'"),
        ({"counters": {**state["counters"], "env_steps": 30.5}}, "'counters'"),
        ({"episodes": {**episodes, "kind": ["generic"]}}, "'episodes.kind'"),
        ({"episodes": {**episodes, "kind": ["corner"] * len(episodes["kind"])}}, "'episodes.kind'"),
        (
            {"episodes": {**episodes, "length": torch.zeros(9, dtype=torch.int64)}},
            "'episodes.length'",
        ),
        ({"history": 5}, "'history'"),
        ({"timing": 3}, "'timing'"),
        ({"torch_rng": torch.zeros(10, dtype=torch.uint8)}, "'torch_rng'"),
        ({"rng": {**state["rng"], "episodes": {"bit_generator": "MT19937"}}}, "'rng.episodes'"),
        (
            {"nstep": {**nstep, "action": nstep["action"].clone().fill_(7)}},
            "n-step windows' action",
        ),
        ({"nstep": {**nstep, "length": nstep["length"].clone().fill_(99)}}, "start or length"),
        ({"nstep": {**nstep, "obs": nstep["obs"].clone().fill_(math.nan)}}, "obs holds NaN"),
        ({"replay": {**replay, "size": float(replay["size"])}}, "replay size must be an integer"),
        ({"replay": {**replay, "discount": replay["discount"].clone().fill_(7.0)}}, "'discount'"),
        ({"world": {**state["world"], "speed": [1.0]}}, "'world'"),
        ({"world": {**state["world"], "seed": state["world"]["seed"].double()}}, "'world.seed'"),
        ({"sim_config": {**state["sim_config"], "dt": 0.2}}, "other simulator settings (dt)"),
        ({"sim_config": "x"}, "field 'sim_config' must be an object"),
        ({"train_config": {**state["train_config"], "gamma": "x"}}, "field 'train_config'"),
        ({"network": {**network, first: torch.zeros(3, 3)}}, "do not fit a mlp network"),
        ({"network": {**network, first: network[first].long()}}, "dtype torch.int64"),
    ]
    for changes, message in cases:
        _rewritten(state, last, **changes)
        with pytest.raises(CheckpointError, match=re.escape(message)):
            _resumed(tmp_path / "run", suite, total_steps=80)
    # As a policy (the last case above is on file): an integer network (load_state_dict would convert it) or a file of text.
    with pytest.raises(CheckpointError, match=r"dtype torch\.int64"):
        QNetworkPlanner.from_checkpoint(last, SimConfig())
    text = tmp_path / "text.pt"
    text.write_bytes(b"hello")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(text)
    torch.save({"format": "midas-checkpoint", "version": True}, text)
    with pytest.raises(CheckpointError, match="checkpoint version True"):
        load_checkpoint(text)


def test_the_head_rule_is_the_trained_policys(tmp_path: Path, suite: Path) -> None:
    """``action_heads`` ``min`` acts on the heads' minimum in training and travels with the
    checkpoint into the planner; an unknown rule is refused."""
    from midas.learn.planner import QNetworkPlanner
    from midas.sim.config import SimConfig

    _train(tmp_path / "run", suite, action_heads="min")
    planner = QNetworkPlanner.from_checkpoint(tmp_path / "run" / "best.pt", SimConfig())
    assert planner.action_heads == "min"
    with pytest.raises(ConfigError, match="action_heads must be one of mean, min"):
        _config(action_heads="max")
    with pytest.raises(ConfigError, match="junction_stop_penalty"):
        _config(junction_stop_penalty=-1.0)
    with pytest.raises(ConfigError, match="action_heads must be one of mean, min"):
        QNetworkPlanner(planner.network, action_heads="max")


def test_the_junction_stop_penalty_reaches_the_replay_buffer(tmp_path: Path, suite: Path) -> None:
    """A training step's stored reward is the simulator's plus the junction-stop term of the
    state before the step."""
    from midas.learn.shaping import ego_in_junction, junction_stop_penalty

    trainer = Trainer(
        _config(junction_stop_penalty=0.75, eps_start=1.0, eps_end=1.0),  # type: ignore[arg-type]
        tmp_path / "run",
        TrainingSets.load(suite),
        progress=False,
        tensorboard=False,
    )
    seen = 0
    for _ in range(60):
        st = trainer.actor.world.state
        inside = ego_in_junction(st.route_lane, st.lane_slot, trainer.actor.junction).copy()
        trainer.act()
        rows = slice(trainer.buffer.cursor - 4, trainer.buffer.cursor)
        actions = trainer.buffer.action[rows]
        term = junction_stop_penalty(inside, actions, 0.75)
        np.testing.assert_allclose(trainer.buffer.reward[rows], trainer.actor.world.reward + term)
        seen += int((term != 0).sum())
        if trainer.actor.world.done.any():
            break
    assert seen > 0, "some exploratory stop inside a junction"


def test_varied_traffic_redraws_the_agents_of_the_same_training_episodes(
    tmp_path: Path, suite: Path
) -> None:
    """``car_follower_agents`` and ``agent_ttc_scale`` draw each training episode's agents from a
    stream of their own (the last of the run's seed sequence), world by world as the episodes
    start: the episodes are those of the paper's traffic, their agents redrawn as hand-derived
    here; the paper's traffic has no such stream."""
    from midas.scenarios.traffic import TrafficVariety

    generic = {"mix": (1.0, 0.0, 0.0)}  # generic episodes, drawn with agents
    plain = Trainer(
        _config(**generic),  # type: ignore[arg-type]
        tmp_path / "plain",
        TrainingSets.load(suite),
        progress=False,
        tensorboard=False,
    )
    varied = Trainer(
        _config(
            car_follower_agents=0.4,
            agent_ttc_scale=(0.5, 2.0),
            agent_reaction_steps=(0, 3),
            **generic,
        ),  # type: ignore[arg-type]
        tmp_path / "varied",
        TrainingSets.load(suite),
        progress=False,
        tensorboard=False,
    )
    assert "traffic" not in plain.rngs and "traffic" in varied.rngs
    a, b = plain.actor.world.state, varied.actor.world.state
    for name in ("route_lane", "s", "beta", "agent_id", "active", "priority"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert not a.driver.any()
    sim = plain.sim
    rng = np.random.default_rng(np.random.SeedSequence(3).spawn(5)[4])
    followers = 0
    for w in range(varied.config.num_worlds):
        n = int(b.num_agents[w])
        if n == 0:
            continue
        draws = rng.random((n, 3))
        follower = draws[:, 0] < 0.4
        followers += int(follower.sum())
        np.testing.assert_array_equal(b.driver[w, 1 : n + 1], follower.astype(np.int8))
        scale = 0.5 + 1.5 * draws[:, 1]
        expected = np.where(follower, -1.0, scale * sim.ttc_travel / b.speed[w, 1 : n + 1])
        np.testing.assert_allclose(b.ttc_threshold[w, 1 : n + 1], expected, rtol=1e-12)
        np.testing.assert_array_equal(b.reaction[w, 1 : n + 1], (draws[:, 2] * 4).astype(np.int8))
    assert followers > 0
    assert varied.actor.traffic == TrafficVariety(0.4, (0.5, 2.0), (0, 3))
    assert not a.reaction.any()
    with pytest.raises(ConfigError, match="agent_ttc_scale must be a pair"):
        _config(agent_ttc_scale=(2.0, 1.0))
    with pytest.raises(ConfigError, match="car_follower_agents"):
        _config(car_follower_agents=-0.1)


def _damaged_optimizer(saved: dict, name: str, value: object) -> dict:  # type: ignore[type-arg]
    """A copy of an Adam state with parameter 0's ``name`` replaced (None: filled with NaN)."""
    state = {k: dict(v) for k, v in saved["state"].items()}
    state[0][name] = torch.full_like(state[0][name], math.nan) if value is None else value
    return {**saved, "state": state}


def test_resume_without_last_pt_says_why_and_what_to_do(tmp_path: Path, suite: Path) -> None:
    """Issue 33, class 6: a full disk left best.pt without last.pt; --resume said only "no such
    checkpoint file"."""
    _train(tmp_path / "run", suite)
    (tmp_path / "run" / "last.pt").unlink()
    with pytest.raises(CheckpointError) as error:
        _resumed(tmp_path / "run", suite)
    message = str(error.value)
    assert "last.pt: no such checkpoint, so the run cannot resume" in message
    assert "(best.pt, final.pt present: was the disk full?)" in message
    assert "start it again without --resume" in message


def test_resume_refuses_episodes_and_random_states_it_cannot_continue(
    tmp_path: Path, suite: Path
) -> None:
    """Issue 33, class 3: a negative episode length (the run went on and wrote a final.pt its own
    loader refused), a recent episode of an unknown outcome, a torch generator state of the
    right shape that torch refuses when set (all zeros), and an Adam moment of another shape than
    its parameter's (the resumed run segfaulted), not finite, or a negative step are refused by
    the resume checks."""
    _train(tmp_path / "run", suite)
    last = tmp_path / "run" / "last.pt"
    state = {k: v for k, v in load_checkpoint(last).items() if k not in ("format", "version")}
    episodes = state["episodes"]
    assert state["optimizer"]["state"], "some update was made"
    for damage, message in (
        ({"episodes": {**episodes, "length": episodes["length"] - 1000}}, "episodes.length"),
        ({"recent": [[9, 3, "interaction", 0.0]]}, "field 'recent'"),
        ({"recent": [[1, -3, "interaction", 0.0]]}, "field 'recent'"),
        ({"torch_rng": torch.zeros_like(state["torch_rng"])}, "torch_rng"),
        (
            {"optimizer": _damaged_optimizer(state["optimizer"], "exp_avg", torch.zeros(3))},
            "field 'optimizer': parameter 0's exp_avg is not a tensor of its shape",
        ),
        (
            {"optimizer": _damaged_optimizer(state["optimizer"], "exp_avg_sq", None)},
            "exp_avg_sq holds NaN",
        ),
        (
            {"optimizer": _damaged_optimizer(state["optimizer"], "step", torch.tensor(-1.0))},
            "step is not a finite number",
        ),
        (
            {"world": {k: v for k, v in state["world"].items() if k != "seed"}},
            "the saved worlds lack field 'seed'",
        ),
        (
            {"rng": {**state["rng"], "replay": {"bit_generator": "PCG64", "state": 5}}},
            "field 'rng.replay' is not a state of a PCG64 generator",
        ),
    ):
        save_checkpoint({**state, **damage}, last)
        with pytest.raises(CheckpointError, match=message):
            _resumed(tmp_path / "run", suite)
