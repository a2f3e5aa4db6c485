"""The claims' verdicts as functions of intervals, on constructed data: a claim that holds, one
that does not, one not resolved; and the claim rows from constructed job results."""

from __future__ import annotations

import numpy as np
import pytest

from midas.evaluate.stats import Comparison, Interval
from midas.names import MODELS
from midas.reproduce import claims as C
from midas.reproduce.pipeline import Policy
from midas.sim import kernels as K


def _diff(low: float, high: float) -> Comparison:
    return Comparison(Interval((low + high) / 2, low, high), Interval(0.5, 0.0, 1.0))


def test_better_reads_the_difference_interval() -> None:
    assert C.better(_diff(-0.9, -0.1)) == "holds"
    assert C.better(_diff(0.1, 0.9)) == "does not hold"
    assert C.better(_diff(-0.2, 0.3)) == "not resolved"
    assert C.better(_diff(0.1, 0.9), lower_is_better=False) == "holds"


def test_all_of_needs_every_part() -> None:
    assert C.all_of(["holds", "holds"]) == "holds"
    assert C.all_of(["holds", "not resolved"]) == "not resolved"
    assert C.all_of(["holds", "not resolved", "does not hold"]) == "does not hold"
    with pytest.raises(ValueError):
        C.all_of([])


def test_within_is_an_equivalence_test() -> None:
    assert C.within(Interval(0.1, -0.3, 0.4), margin=0.5) == "holds"
    assert C.within(Interval(3.3, 2.5, 4.2), margin=0.5) == "does not hold"
    assert C.within(Interval(-2.0, -2.5, -0.6), margin=0.5) == "does not hold"
    assert C.within(Interval(0.3, -0.2, 0.9), margin=0.5) == "not resolved"


def test_flat_reads_the_band_of_all_intervals() -> None:
    band = [Interval(0.5, 0.3, 0.7), Interval(0.6, 0.4, 0.9), Interval(0.2, 0.0, 0.5)]
    assert C.flat(band, width=1.0) == "holds"
    apart = [Interval(0.5, 0.3, 0.7), Interval(2.5, 2.0, 3.0)]
    assert C.flat(apart, width=1.0) == "does not hold"
    unclear = [Interval(0.5, 0.0, 1.0), Interval(1.2, 0.8, 1.6)]
    assert C.flat(unclear, width=1.0) == "not resolved"


def _run(collide: np.ndarray, kinds: np.ndarray) -> dict:
    """A run's result: one trial of blocks test and test-interaction (the same outcomes)."""
    n = len(collide)
    outcome = np.where(collide, K.COLLISION, K.SUCCESS).astype(np.int8)
    return {
        "blocks": ["test", "test-interaction"],
        "block": np.repeat([0, 1], n).astype(np.int16),
        "trial": np.zeros(2 * n, np.int16),
        "kind": np.tile(kinds, 2).astype(np.int8),
        "intersection_kind": np.zeros(2 * n, np.int8),
        "outcome": np.tile(outcome, 2),
        "length": np.full(2 * n, 60, np.int64),
    }


def test_table1_claims_from_constructed_results() -> None:
    rng = np.random.default_rng(0)
    n = 800
    kinds = np.arange(n) % 3
    rate = {"midas": 0.01, "mlp": 0.08, "deepset": 0.011, "social-attention": 0.08}
    policies, results = [], {}
    for model in MODELS:
        for seed in range(4):
            p = Policy(model, seed, f"pretrained:{model}/{seed}")
            policies.append(p)
            results[f"run/{p.label}/noise=0"] = _run(rng.random(n) < rate[model], kinds)
    rows = {r["id"]: r for r in C.claims(policies, results)}
    collision = rows["table1-collision-test"]
    assert collision["verdict"] == "not resolved"  # DeepSet's 1.1 % is not told apart from 1.0
    assert "MIDAS − DeepSet" in collision["ours"] and collision["paper"].startswith("MLP 2.82")
    assert rows["table1-timeout-test"]["verdict"] == "not resolved"  # no timeouts at all
    # Without DeepSet MIDAS is resolved safer than both others.
    rate["deepset"] = 0.08
    for seed in range(4):
        results[f"run/deepset-{seed}/noise=0"] = _run(rng.random(n) < 0.08, kinds)
    rows = {r["id"]: r for r in C.claims(policies, results)}
    assert rows["table1-collision-test-interaction"]["verdict"] == "holds"
    # And where MIDAS is the one that collides, the claim does not hold.
    for seed in range(4):
        results[f"run/midas-{seed}/noise=0"] = _run(rng.random(n) < 0.2, kinds)
    rows = {r["id"]: r for r in C.claims(policies, results)}
    assert rows["table1-collision-test"]["verdict"] == "does not hold"
    assert set(r["verdict"] for r in rows.values()) <= set(C.VERDICTS)


def test_exceeds_reads_the_interval_against_the_bound() -> None:
    assert C.exceeds(Interval(96.0, 95.0, 97.0), 94.0) == "holds"
    assert C.exceeds(Interval(90.0, 88.0, 92.0), 94.0) == "does not hold"
    assert C.exceeds(Interval(94.5, 93.0, 96.0), 94.0) == "not resolved"


def _influence_run(go_pct: dict[int, float], sites: int, rng: np.random.Generator) -> dict:
    """A run with only the influence block: ``sites`` episodes per shift, each of 40 window
    steps going with probability go_pct[shift] / 100 (and 100 steps in all)."""
    shifts = np.repeat(list(go_pct), sites)
    window = np.full(shifts.size, 40, np.int64)
    go = rng.binomial(40, [go_pct[int(k)] / 100 for k in shifts])
    n = shifts.size
    return {
        "blocks": ["influence"],
        "block": np.zeros(n, np.int16),
        "trial": np.zeros(n, np.int16),
        "kind": np.zeros(n, np.int8),
        "intersection_kind": np.zeros(n, np.int8),
        "shift": shifts.astype(np.int64),
        "window_go_steps": go,
        "window_length": window,
        "go_steps": go + 60,
        "length": window + 60,
        "outcome": np.full(n, K.SUCCESS, np.int8),
    }


def test_influence_claims_from_constructed_results() -> None:
    rng = np.random.default_rng(1)
    # shift 0: ambiguous; −10 (the agent first by 1 s): agent first; −20 (by 2 s): site clear
    policies = [Policy("midas", s, f"pretrained:midas/{s}") for s in range(4)]

    def rows(go_pct: dict[int, float]) -> dict[str, dict]:
        results = {f"run/midas-{s}/noise=0": _influence_run(go_pct, 60, rng) for s in range(4)}
        return {r["id"]: r for r in C.claims(policies, results)}

    paper_shape = rows({0: 98.0, -10: 50.0, -20: 99.0})
    assert paper_shape["influence-ambiguous"]["verdict"] == "holds"
    assert paper_shape["influence-agent-first"]["verdict"] == "holds"
    assert paper_shape["influence-site-clear"]["verdict"] == "holds"
    inverted = rows({0: 80.0, -10: 95.0, -20: 80.0})
    assert inverted["influence-ambiguous"]["verdict"] == "does not hold"
    assert inverted["influence-agent-first"]["verdict"] == "does not hold"
    assert inverted["influence-site-clear"]["verdict"] == "does not hold"
    flat = rows({0: 94.0, -10: 94.0, -20: 94.0})
    assert {flat[k]["verdict"] for k in flat if k.startswith("influence")} == {"not resolved"}


def _shadow(agree: float, episodes: int, rng: np.random.Generator) -> dict:
    """A shadow job of 4 seeds: 10 steps per episode with τ₁₀ < 1 s (the others far), the model
    taking the Oracle's action at each with probability ``agree``."""
    steps = 20
    episode = np.repeat(np.arange(episodes), steps)
    tau10 = np.tile(np.r_[np.full(10, 0.5), np.full(10, 3.0)], episodes)
    action = rng.integers(0, 2, episode.size).astype(np.int8)
    same = rng.random((4, episode.size)) < agree
    return {
        "episode": episode,
        "tau10": tau10,
        "action": action,
        "shadow_actions": np.where(same, action, 1 - action).astype(np.int8),
        "episode_ids": [f"e{e}" for e in range(episodes)],
        "episode_kinds": ["generic", "interaction"] * (episodes // 2),
    }


def test_agreement_claims_from_constructed_results() -> None:
    rng = np.random.default_rng(2)
    policies = [Policy(m, s, f"pretrained:{m}/{s}") for m in MODELS for s in range(4)]

    def verdict(midas: float, others: float) -> str:
        results = {
            f"shadow/{m}": _shadow(midas if m == "midas" else others, 200, rng) for m in MODELS
        }
        (row,) = [r for r in C.claims(policies, results) if r["id"] == "agreement-interactive"]
        return row["verdict"]

    assert verdict(0.9, 0.5) == "holds"
    assert verdict(0.3, 0.5) == "does not hold"
    assert verdict(0.5, 0.5) == "not resolved"
