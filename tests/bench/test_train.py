"""Tests of the learning-update benchmark."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from midas.bench.train import bench_learner, collect_transitions, pad_rows, run_train_benchmark
from midas.errors import ConfigError


def test_a_tiny_run_returns_the_documented_keys_with_positive_numbers() -> None:
    threads = torch.get_num_threads()
    result = run_train_benchmark(models=("mlp",), batch=8, repeats=1, compile_=False, threads=1)

    assert set(result) == {"results", "gemm_peak_gflops", "threads", "transitions"}
    assert result["gemm_peak_gflops"] > 0
    assert result["threads"] == 1  # though the simulator's kernels reset torch's thread count
    assert torch.get_num_threads() == threads
    assert result["transitions"] >= 2000
    assert [(r["model"], r["variant"]) for r in result["results"]] == [
        ("mlp", "eager"),
        ("mlp", "optimized"),
    ]
    for row in result["results"]:
        assert set(row) == {
            "model",
            "batch",
            "variant",
            "ms_per_update",
            "gflops_per_s",
            "gflop_per_update",
            "rows",
        }
        assert row["batch"] == 8
        for key in ("ms_per_update", "gflops_per_s", "gflop_per_update", "rows"):
            assert math.isfinite(row[key]) and row[key] > 0, key
    eager, optimized = result["results"]
    assert eager["rows"] == 26
    assert optimized["rows"] < 26  # the ego observes a few agents, not 25


def test_unknown_model_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="unknown models"):
        run_train_benchmark(models=("transformer",), repeats=1, compile_=False)


def test_collected_transitions_are_the_worlds_observations() -> None:
    buffer = collect_transitions(count=100, num_worlds=8, seed=1)
    assert len(buffer) == 104  # 13 steps of 8 worlds
    present = buffer.mask.sum(axis=1)
    assert (present >= 1).all() and buffer.mask[:, 0].all()
    assert not buffer.obs[~buffer.mask].any(), "padded rows are zero"
    going_on = buffer.terminated[:8] == 0  # these worlds keep their episode after step 0
    np.testing.assert_array_equal(buffer.obs[8:16][going_on], buffer.next_obs[:8][going_on])
    batch = buffer.sample(16, np.random.default_rng(0))
    padded = pad_rows(batch, 26)
    assert padded.obs.shape == (16, 26, buffer.obs.shape[2])
    assert torch.equal(padded.obs[:, : batch.obs.shape[1]], batch.obs)
    assert not padded.mask[:, batch.obs.shape[1] :].any()


@pytest.mark.parametrize("model", ["midas", "social-attention"])
def test_the_plain_and_the_optimized_update_compute_the_same(model: str) -> None:
    """Same weights, same batch: the same Q-values and gradients (to rounding; the key
    projections' biases, whose gradient is zero by the softmax's shift invariance, get none in
    ours and rounding noise in the plain order)."""
    buffer = collect_transitions(count=64, num_worlds=8, seed=2)
    batch = buffer.sample(16, np.random.default_rng(0))
    plain, ours = bench_learner(model, seed=3, plain=True), bench_learner(model, seed=3)
    for a, b in zip(plain.net.parameters(), ours.net.parameters(), strict=True):
        assert torch.equal(a, b)
    with torch.no_grad():
        q_plain = plain.net(batch.obs, batch.mask, batch.beta)
        torch.testing.assert_close(ours.net(batch.obs, batch.mask, batch.beta), q_plain)
    plain.update(pad_rows(batch, 26))
    ours.update(batch)
    for (name, a), b in zip(plain.net.named_parameters(), ours.net.parameters(), strict=True):
        assert a.grad is not None, name
        grad = torch.zeros_like(b) if b.grad is None else b.grad
        torch.testing.assert_close(grad, a.grad, atol=1e-5, rtol=1e-3, msg=name)
