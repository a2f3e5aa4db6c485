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
