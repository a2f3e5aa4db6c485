"""Learning-update throughput: one twin double-DQN update of each Q-network, three ways.

An update is what :meth:`midas.learn.trainer.Trainer._update` does for the paper's ``twin``
variant on a batch of 128 transitions: the online network's forward on s (with gradient); the
lagged copy's and the online network's forwards on s′ (no gradient); the twin TD target; the two
heads' MSE losses; backward; one Adam step.

The batches are real: ~2000 ego transitions recorded from 64 worlds of generic episodes
(0–25 agents) with Oracle traffic and an Oracle ego, sampled with a seeded generator. Because the
ego observes only the agents within ``SimConfig.observation_range``, most rows of a 26-row
observation are padding.

Variants, each on the same batches and from the same initial weights:

- ``eager``: the plain implementation: every batch padded to all N = 26 rows, as in the paper;
  attention blocks evaluated as written (keys projected, ``scaled_dot_product_attention``);
  torch's default (for-loop) Adam; glibc's default allocator settings.
- ``optimized``: the trainer's: each batch padded only to its largest present row count (what
  :meth:`midas.learn.replay.ReplayBuffer.sample` does); attention in the cheaper order with a
  CPU-friendly score layout (:mod:`midas.learn.attention_fast`); fused Adam; freed memory kept for
  reuse (:mod:`midas.learn.memory`). The same function: the same weights give the same Q-values.
- ``compiled``: ``optimized`` with the two forwards on s′ (no gradient) through
  :func:`torch.compile`; the forward on s and its backward stay eager, because on CPUs inductor's
  code for them is slower than eager (``benchmarks/RESULTS.md`` has the measurement). Each row
  count is compiled on its own (``dynamic=False``; the dynamic-shape code that a recompile would
  otherwise switch to was slower still). If compiling fails or takes longer than
  the limit, the row carries a ``note``.

FLOPs are those :class:`torch.utils.flop_counter.FlopCounterMode` counts in one update of the
variant's own implementation (forward and backward: matrix products and attention, not
normalisation, activations or Adam; ours does fewer for the same function),
with CPU flash attention counted as torch counts the other attention kernels.
``gemm_peak_gflops`` is the best fp32 :func:`torch.matmul` rate on square matrices at the same
thread count, measured in the same run, so that GFLOP/s read as a fraction of what the machine does.
"""

from __future__ import annotations

import math
import signal
import statistics
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from types import FrameType
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.flop_counter import FlopCounterMode, sdpa_backward_flop_count, sdpa_flop_count

from midas.errors import ConfigError
from midas.learn.config import TrainConfig
from midas.learn.learner import Learner
from midas.learn.memory import keep_freed_memory
from midas.learn.replay import Batch, ReplayBuffer
from midas.names import MODELS
from midas.planners.oracle import Oracle
from midas.roads.resolve import builtin_map
from midas.scenarios.generic import GenericEpisodes
from midas.sim.config import SimConfig
from midas.sim.world import World
from midas.validate import require_memory

#: The ways each network's update is run (the module's docstring), the plain one first.
UPDATE_VARIANTS: tuple[str, ...] = ("eager", "optimized", "compiled")
#: Seconds the compiled variant may spend compiling (its warm-up) before it is given up.
COMPILE_LIMIT_S = 120.0
_WARMUP = 3


def collect_transitions(count: int = 2000, num_worlds: int = 64, seed: int = 0) -> ReplayBuffer:
    """At least ``count`` ego transitions of Oracle driving in generic episodes.

    Each step of the ``num_worlds`` worlds adds one transition per world (o, mask, β, a, r, o′,
    mask′, terminated); a finished episode is replaced by a new draw right after its last step.
    """
    network, sim = builtin_map(), SimConfig()
    episodes = GenericEpisodes(network, sim)
    rng = np.random.default_rng(seed)
    world = World(network, sim, num_worlds=num_worlds)
    world.reset([episodes.draw(rng) for _ in range(num_worlds)], validate=False)
    steps = math.ceil(count / num_worlds)
    buffer = ReplayBuffer(steps * num_worlds, sim.max_agents, sim.num_features)
    gamma = TrainConfig().gamma
    oracle = Oracle()
    for _ in range(steps):
        obs, mask = world.obs.copy(), world.mask.copy()
        beta = world.ego_beta.astype(np.float32)
        action = oracle.act(world).astype(np.int64)
        world.step(action)
        buffer.add(
            obs, mask, beta, action, world.reward, world.obs, world.mask, world.terminated, gamma
        )
        for b in np.flatnonzero(world.done):
            world.load(int(b), episodes.draw(rng), validate=False)
    return buffer


def pad_rows(batch: Batch, num_rows: int) -> Batch:
    """``batch`` with its observations padded by absent, all-zero rows to ``num_rows``."""
    extra = num_rows - batch.obs.shape[1]
    if extra < 0:
        raise ConfigError(f"cannot pad {batch.obs.shape[1]} rows down to {num_rows}")
    return Batch(
        obs=F.pad(batch.obs, (0, 0, 0, extra)),
        mask=F.pad(batch.mask, (0, extra)),
        beta=batch.beta,
        action=batch.action,
        reward=batch.reward,
        next_obs=F.pad(batch.next_obs, (0, 0, 0, extra)),
        next_mask=F.pad(batch.next_mask, (0, extra)),
        terminated=batch.terminated,
        discount=batch.discount,
        repeat=batch.repeat,
    )


def bench_learner(model: str, seed: int, compile_: bool = False, plain: bool = False) -> Learner:
    """The learner that ``midas bench train`` times: ``model`` with the paper's settings (twin
    double-DQN, no learner options), its initial weights drawn from ``seed`` (the same for every
    variant).

    Args:
        compile_: Run the forwards on s′ (the lagged network's and the online network's, both
            without gradient) through :func:`torch.compile`.
        plain: The plain implementation: attention blocks evaluated as written
            (``evaluation_order="plain"``, :mod:`midas.learn.attention_fast`) and torch's
            default Adam; otherwise the trainer's (:func:`midas.learn.update.make_optimizer`).
    """
    sim = SimConfig()
    torch.manual_seed(seed)
    return Learner(
        TrainConfig(model=model, compile=compile_), sim.max_agents, sim.num_features, plain=plain
    )


def _cpu_flash_attention_flops(q: Any, k: Any, v: Any, *args: Any, **kwargs: Any) -> int:
    return int(sdpa_flop_count(q, k, v))  # type: ignore[no-untyped-call]


def _cpu_flash_attention_backward_flops(
    grad_out: Any, q: Any, k: Any, v: Any, *args: Any, **kwargs: Any
) -> int:
    return int(sdpa_backward_flop_count(grad_out, q, k, v))  # type: ignore[no-untyped-call]


_ATTENTION_FLOPS = {
    torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: _cpu_flash_attention_flops,
    torch.ops.aten._scaled_dot_product_flash_attention_for_cpu_backward: (
        _cpu_flash_attention_backward_flops
    ),
}


def update_flops(learner: Learner, batch: Batch) -> int:
    """FLOPs of one update on ``batch`` (forward and backward; the update is applied)."""
    with FlopCounterMode(display=False, custom_mapping=_ATTENTION_FLOPS) as counter:
        learner.update(batch, no_grad=torch.no_grad)  # the counter cannot follow inference tensors
    return int(counter.get_total_flops())


class _CompileTimeoutError(Exception):
    """Compiling ran past :data:`COMPILE_LIMIT_S`."""


@contextmanager
def _time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`_CompileTimeoutError` in the block after ``seconds`` (main thread on Unix only;
    elsewhere no limit)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(
        signal, "setitimer"
    ):
        yield
        return

    def expire(_signum: int, _frame: FrameType | None) -> None:
        raise _CompileTimeoutError(f"compiling took longer than {seconds:.0f} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _time_updates(learner: Learner, batches: Sequence[Batch]) -> list[float]:
    """Seconds of each update, in order."""
    times = []
    for batch in batches:
        start = time.perf_counter()
        learner.update(batch)
        times.append(time.perf_counter() - start)
    return times


def measure_variant(
    model: str,
    variant: str,
    warmup: Sequence[Batch],
    timed: Sequence[Batch],
    flops: Callable[[Batch], int],
    seed: int = 0,
) -> dict[str, Any]:
    """One row of the table: warm up on ``warmup``, then time one update per batch of ``timed``.

    ``ms_per_update`` is the median over the timed updates (robust to a busy machine);
    ``gflops_per_s`` divides their mean FLOPs (``flops`` of each batch) by it; ``rows`` is their
    mean padded row count.
    """
    row: dict[str, Any] = {
        "model": model,
        "batch": int(timed[0].obs.shape[0]),
        "variant": variant,
        "rows": statistics.fmean(b.obs.shape[1] for b in timed),
    }
    learner = bench_learner(model, seed, compile_=variant == "compiled", plain=variant == "eager")
    if variant == "compiled":
        start = time.perf_counter()
        try:
            with _time_limit(COMPILE_LIMIT_S):
                for batch in warmup:
                    learner.update(batch)
            failed = learner.compile_fallback  # the learner went on eager: not a compiled row
        except Exception as error:
            # The cause of a backend failure follows its first line; keep the gist of it all.
            message = " ".join(line.strip() for line in str(error).splitlines() if line.strip())
            failed = f"{type(error).__name__}: {message}"
        if failed is not None:
            torch._dynamo.reset()
            row.update(ms_per_update=None, gflops_per_s=None, note=failed[:600])
            return row
        row["compile_s"] = time.perf_counter() - start
    else:
        for batch in warmup:
            learner.update(batch)
    seconds = statistics.median(_time_updates(learner, timed))
    mean_flops = statistics.fmean(flops(b) for b in timed)
    row.update(
        ms_per_update=1e3 * seconds,
        gflops_per_s=mean_flops / seconds / 1e9,
        gflop_per_update=mean_flops / 1e9,
    )
    if variant == "compiled":
        torch._dynamo.reset()
    return row


def gemm_peak_gflops(sizes: Sequence[int] = (512, 1024, 2048), repeats: int = 3) -> float:
    """Best fp32 GFLOP/s of ``torch.matmul`` on n×n matrices over ``sizes``, at the current
    thread count."""
    best = 0.0
    g = torch.Generator().manual_seed(0)
    for n in sizes:
        a, b = torch.randn(n, n, generator=g), torch.randn(n, n, generator=g)
        torch.matmul(a, b)
        for _ in range(repeats):
            start = time.perf_counter()
            torch.matmul(a, b)
            best = max(best, 2 * n**3 / (time.perf_counter() - start) / 1e9)
    return best


def run_train_benchmark(
    models: Sequence[str] = MODELS,
    batch: int = 128,
    repeats: int = 10,
    seed: int = 0,
    compile_: bool = True,
    threads: int | None = None,
) -> dict[str, Any]:
    """The full benchmark as one JSON-ready dict (see the module docstring).

    Args:
        models: Networks to measure (names of :data:`midas.learn.networks.MODELS`).
        batch: Transitions per update.
        repeats: Timed updates per model and variant (after 3 warm-up updates, plus one per
            row count the timed batches have that the warm-up ones lack, so nothing compiles
            while timed).
        seed: Seeds the episodes, the batch sampling and the weights.
        compile_: Include the ``compiled`` variant.
        threads: torch threads for the timed part (default: as set before the call); the
            previous count is restored afterwards.

    Returns:
        ``{"results": [{"model", "batch", "variant", "ms_per_update", "gflops_per_s", "rows",
        "gflop_per_update", and "compile_s" or "note" for compiled}], "gemm_peak_gflops",
        "threads", "transitions"}``. Where compiling failed or ran past
        :data:`COMPILE_LIMIT_S`, the row's timings are None and its ``note`` says why.
    """
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        raise ConfigError(f"unknown models {unknown}; choose from: {', '.join(MODELS)}")
    if batch < 1 or repeats < 1:
        raise ConfigError(f"batch and repeats must be positive, got {batch} and {repeats}")
    sim = SimConfig()
    # The timed batches are drawn before timing (each two observations of N rows of F features,
    # float32, with their masks): refused where the machine could not hold them.
    per_transition = 2 * sim.max_agents * (4 * sim.num_features + 1)
    require_memory(
        f"{repeats + 3:,} batches of {batch:,} transitions", (repeats + 3) * batch * per_transition
    )
    previous_threads = torch.get_num_threads()
    try:
        buffer = collect_transitions(seed=seed)
        # The first launch of the simulator's parallel kernels (numba's OpenMP layer) resets the
        # OpenMP thread count that torch shares, so the count is set after collecting.
        torch.set_num_threads(threads if threads is not None else previous_threads)
        rng = np.random.default_rng(seed)
        num_rows = sim.max_agents
        variants = UPDATE_VARIANTS if compile_ else UPDATE_VARIANTS[:2]
        samples = {}
        for model in models:
            timed = [buffer.sample(batch, rng) for _ in range(repeats)]
            warmup = [buffer.sample(batch, rng) for _ in range(_WARMUP)]
            widths = {b.obs.shape[1] for b in warmup}
            warmup += [b for b in timed if b.obs.shape[1] not in widths]
            samples[model] = (warmup, timed)
        rows: dict[tuple[str, str], dict[str, Any]] = {}
        # Every plain row first, on the allocator as the process found it; then ours, on the
        # trainer's allocator settings (which cannot be undone to glibc's adaptive defaults).
        for variant in variants:
            if variant != "eager":
                keep_freed_memory()
            for model in models:
                warmup, timed = samples[model]
                flops = _flops_by_width(model, seed, plain=variant == "eager")
                shaped = [_padded_for(variant, b, num_rows) for b in (*warmup, *timed)]
                rows[model, variant] = measure_variant(
                    model, variant, shaped[: len(warmup)], shaped[len(warmup) :], flops, seed
                )
        results = [rows[model, variant] for model in models for variant in variants]
        return {
            "results": results,
            "gemm_peak_gflops": gemm_peak_gflops(),
            "threads": torch.get_num_threads(),
            "transitions": len(buffer),
        }
    finally:
        torch.set_num_threads(previous_threads)


def _padded_for(variant: str, batch: Batch, num_rows: int) -> Batch:
    """The batch as ``variant`` sees it: all rows for ``eager``, trimmed otherwise."""
    return pad_rows(batch, num_rows) if variant == "eager" else batch


def _flops_by_width(model: str, seed: int, plain: bool) -> Callable[[Batch], int]:
    """FLOPs of one update of ``model`` (the plain implementation or ours) on a batch, counted
    once per (batch size, row count)."""
    learner = bench_learner(model, seed, plain=plain)
    cache: dict[tuple[int, int], int] = {}

    def flops(batch: Batch) -> int:
        key = (int(batch.obs.shape[0]), int(batch.obs.shape[1]))
        if key not in cache:
            cache[key] = update_flops(learner, batch)
        return cache[key]

    return flops


def format_table(result: dict[str, Any]) -> str:
    """The results as a Markdown table, with the GEMM peak and thread count below it."""
    lines = [
        "| model | variant | rows | ms / update | GFLOP / update | GFLOP/s | % of GEMM peak | note |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    peak = result["gemm_peak_gflops"]
    for r in result["results"]:
        if r["ms_per_update"] is None:
            timing = "– | – | – | –"
        else:
            timing = (
                f"{r['ms_per_update']:.2f} | {r['gflop_per_update']:.3f} | "
                f"{r['gflops_per_s']:.1f} | {100 * r['gflops_per_s'] / peak:.1f}"
            )
        note = r.get("note", f"compiled in {r['compile_s']:.0f} s" if "compile_s" in r else "")
        lines.append(f"| {r['model']} | {r['variant']} | {r['rows']:.1f} | {timing} | {note} |")
    lines.append(f"\nfp32 GEMM peak {peak:.1f} GFLOP/s with {result['threads']} threads.")
    return "\n".join(lines)


def main() -> None:
    """Run the full benchmark and print it as JSON, then as a table."""
    import json

    result = run_train_benchmark()
    print(json.dumps(result, indent=1))
    print(format_table(result))


if __name__ == "__main__":
    main()
