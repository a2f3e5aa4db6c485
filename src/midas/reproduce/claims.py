"""The paper's claims, each checked against its intervals: one row per claim with the paper's
figure, ours with its 95 % interval, and a verdict computed from the intervals by the rules of
:mod:`midas.reproduce.verdicts` (*holds*, *does not hold*, *not resolved*).

Rates of steps (experiment 3's go %, fig. 6, experiment 4's agreement, A.1's reward per step)
are pooled per episode and resampled with their episodes (:func:`midas.evaluate.stats.
bootstrap_ratio`): the steps of one episode are never treated as independent samples.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from midas.evaluate.stats import bootstrap_mean, bootstrap_ratio, compare, compare_ratios
from midas.names import INTERSECTION_KINDS, MODELS, display_name
from midas.reproduce import experiments as X
from midas.reproduce import paper
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import BETA_SWEEP, TABLE_SETS, Results, RunJob, ShadowKey
from midas.reproduce.rows import agreement_sums, influence_stack
from midas.reproduce.verdicts import (
    FLAT_WIDTH,
    SUBJECT,
    UNCHANGED_MARGIN,
    VERDICTS,
    Claim,
    ClaimData,
    all_of,
    better,
    ci_text,
    exceeds,
    fewest,
    flat,
    within,
)
from midas.sim.config import SimConfig

__all__ = [
    "VERDICTS",
    "Claim",
    "all_of",
    "better",
    "claims",
    "exceeds",
    "flat",
    "within",
]
#: The paper's bound on the ego's go % in the ambiguous region of experiment 3.
AMBIGUOUS_GO_PCT = 94.0
#: Fig. 6's "small TTC, collision immediate": the first bin of τ₁₁, seconds.
SMALL_TTC_S = 0.25
#: Experiment 4's highly interactive situations: τ₁₀ below this, seconds.
INTERACTIVE_TAU10_S = 1.0
#: A.1's reward per step counts as consistent across densities when all of it lies in a band
#: this wide (a fifth of the reward of a step going at β = 0, 1.5).
REWARD_FLAT_WIDTH = 0.3


def _paper_rank(metric: str, block: str) -> str:
    learned = [m for m in MODELS if m in paper.TABLE1]
    return ", ".join(f"{display_name(m)} {paper.TABLE1[m][block][metric][0]:.2f}" for m in learned)


def table1_claims(data: ClaimData) -> list[Claim]:
    """Table 1: MIDAS has the fewest collisions and the fewest timeouts of the learned models,
    on test and on test-interaction."""
    rivals = [m for m in MODELS if m != SUBJECT]
    out = []
    for metric in ("collision", "timeout"):
        for block in TABLE_SETS:
            found = fewest(data, metric, rivals, 0.0, block)
            if found is None:
                continue
            out.append(
                Claim(
                    f"table1-{metric}-{block}",
                    "Table 1",
                    f"MIDAS has the fewest {metric}s of the learned models on {block} (%)",
                    _paper_rank(metric, block),
                    found[1],
                    found[0],
                )
            )
    return out


def noise_claims(data: ClaimData) -> list[Claim]:
    """Experiment 2: with noise 0.1 on the other agents' actions MIDAS's collision rate is
    unchanged, and lower than the Oracle's, on test and on test-interaction."""
    out = []
    for block in TABLE_SETS:
        clean = data.stack(SUBJECT, 0.0, block)
        noisy = data.stack(SUBJECT, 0.1, block)
        if clean is not None and noisy is not None:
            c = compare(noisy.values["collision"], clean.values["collision"], clean.strata)
            out.append(
                Claim(
                    f"noise-unchanged-{block}",
                    "Exp. 2, fig. 4",
                    f"MIDAS's collision rate on {block} is unchanged under action noise 0.1 "
                    f"(within ±{UNCHANGED_MARGIN:g} points)",
                    "similar collision rates (fig. 4 against fig. 3)",
                    f"noise 0 {ci_text(bootstrap_mean(clean.values['collision'], clean.strata))}; "
                    f"noise 0.1 {ci_text(bootstrap_mean(noisy.values['collision'], noisy.strata))}; "
                    f"difference {ci_text(c.difference)}",
                    within(c.difference),
                )
            )
        found = fewest(data, "collision", ["oracle"], 0.1, block)
        if found is not None:
            out.append(
                Claim(
                    f"noise-beats-oracle-{block}",
                    "Exp. 2, fig. 4",
                    f"under action noise 0.1 MIDAS collides less than the Oracle on {block} (%)",
                    "MIDAS outperforms the Oracle in both settings",
                    found[1],
                    found[0],
                )
            )
    return out


def driver_type_claims(data: ClaimData) -> list[Claim]:
    """Experiment 5 and appendix D.3: MIDAS collides less than every other learned model at
    every ego driver type; its collision and timeout rates are flat across them; it finishes
    sooner as β rises."""
    blocks = [f"beta={b:g}" for b in BETA_SWEEP]
    rivals = [m for m in MODELS if m != SUBJECT]
    out = []
    per_beta = [fewest(data, "collision", rivals, 0.0, b) for b in blocks]
    if all(p is not None for p in per_beta):
        parts = [p for p in per_beta if p is not None]
        out.append(
            Claim(
                "driver-type-safest",
                "Exp. 5, fig. 8a",
                "MIDAS collides less than every other learned model at every ego driver type "
                f"β ∈ {{{', '.join(f'{b:g}' for b in BETA_SWEEP)}}} (%)",
                "consistently safer than all other learned models",
                " | ".join(f"β={b:g}: {v}" for b, (_, v) in zip(BETA_SWEEP, parts, strict=True)),
                all_of([v for v, _ in parts]),
            )
        )
    stacks = [data.stack(SUBJECT, 0.0, b) for b in blocks]
    if all(s is not None for s in stacks):
        found = [s for s in stacks if s is not None]
        for metric, section, words in (
            ("collision", "Exp. 5, fig. 8a", "collision rate almost constant"),
            ("timeout", "App. D.3", "relatively constant timeout rate"),
        ):
            cis = [bootstrap_mean(s.values[metric], s.strata) for s in found]
            out.append(
                Claim(
                    f"driver-type-flat-{metric}",
                    section,
                    f"MIDAS's {metric} rate is flat across the ego driver types "
                    f"(within a {FLAT_WIDTH:g}-point band)",
                    words,
                    "; ".join(
                        f"β={b:g} {ci_text(ci)}" for b, ci in zip(BETA_SWEEP, cis, strict=True)
                    ),
                    flat(cis),
                )
            )
        low, high = found[0], found[-1]
        c = compare(high.values["time_to_finish"], low.values["time_to_finish"], low.strata)
        out.append(
            Claim(
                "driver-type-faster",
                "Exp. 5, fig. 8b",
                f"MIDAS finishes sooner at β = {BETA_SWEEP[-1]:g} than at β = {BETA_SWEEP[0]:g} "
                "(steps)",
                "decreasing time-to-finish as the driver type increases",
                f"β={BETA_SWEEP[0]:g} {ci_text(bootstrap_mean(low.values['time_to_finish'], low.strata))}; "
                f"β={BETA_SWEEP[-1]:g} {ci_text(bootstrap_mean(high.values['time_to_finish'], high.strata))}; "
                f"difference {ci_text(c.difference)}",
                better(c),
            )
        )
    return out


def intersection_claims(data: ClaimData) -> list[Claim]:
    """Experiment 6 and Table 2: MIDAS's collision rate is lower than the other models' at each
    kind of intersection (the other learned models and the Car Follower)."""
    rivals = ["car-follower", *(m for m in MODELS if m != SUBJECT)]
    out = []
    for kind in INTERSECTION_KINDS:
        found = fewest(data, "collision", rivals, 0.0, "test", kind)
        if found is None:
            continue
        ref = paper.TABLE2.get(SUBJECT, {}).get(kind)
        figures = (
            ", ".join(
                f"{display_name(m)} {paper.TABLE2[m][kind]['collision'][0]:.2f}"
                for m in paper.TABLE2
                if kind in paper.TABLE2[m]
            )
            if ref is not None
            else "not in Table 2"
        )
        out.append(
            Claim(
                f"intersection-safest-{kind}",
                "Exp. 6, Table 2",
                f"MIDAS collides less than the other models at {kind}s (test, %)",
                figures,
                found[1],
                found[0],
            )
        )
    return out


def influence_claims(data: ClaimData, dt: float) -> list[Claim]:
    """Experiment 3 (fig. 5), in the interaction window: MIDAS goes at more than 94 % of the
    steps in the ambiguous region, less where the agent comes first, more again where the site
    is clear before it arrives."""
    members = data.groups.get(SUBJECT)
    stack = None if members is None else influence_stack(members, data.results, "window", dt)
    if stack is None:
        return []
    regions = {name: stack.region(name) for name in ("ambiguous", "agent first", "site clear")}
    if any((den.sum(axis=1) == 0).any() for _, den in regions.values()):
        return []
    cis = {name: bootstrap_ratio(*r, stack.shift) for name, r in regions.items()}
    words = "; ".join(f"{name} {ci_text(ci)}" for name, ci in cis.items())
    out = [
        Claim(
            "influence-ambiguous",
            "Exp. 3, fig. 5",
            f"MIDAS goes at more than {AMBIGUOUS_GO_PCT:g} % of the steps where the arrivals "
            "are within 0.3 s of each other (interaction window, %)",
            f"more than {AMBIGUOUS_GO_PCT:g} % (yellow region)",
            f"ambiguous {ci_text(cis['ambiguous'])}",
            exceeds(cis["ambiguous"], AMBIGUOUS_GO_PCT),
        )
    ]
    for claim_id, (x, y), words_claim, paper_words in (
        (
            "influence-agent-first",
            ("agent first", "ambiguous"),
            "MIDAS goes less where the agent comes first by 0.3–1.5 s than where the arrivals "
            "are ambiguous",
            "likely to stop (red region)",
        ),
        (
            "influence-site-clear",
            ("agent first", "site clear"),
            "MIDAS goes more again where the agent comes first by more than 1.5 s (the site "
            "clear) than by 0.3–1.5 s",
            "the likelihood of going back up (green region)",
        ),
    ):
        d = compare_ratios(regions[x], regions[y], stack.shift, same_runs=True)
        out.append(
            Claim(
                claim_id,
                "Exp. 3, fig. 5",
                f"{words_claim} (interaction window, %)",
                paper_words,
                f"{words}; {x} − {y} {ci_text(d)}",
                better(d),
            )
        )
    return out


def _traced_test(result: Mapping[str, Any]) -> tuple[int, NDArray[np.int8]]:
    """How many test episodes a run task traced (trial 0 of block ``test``: the first ones of
    its per-episode arrays) and their kinds."""
    keep = (result["block"] == result["blocks"].index("test")) & (result["trial"] == 0)
    return int(keep.sum()), np.asarray(result["kind"][keep])


def _small_ttc_go(runs: Sequence[Mapping[str, Any]]) -> tuple[Any, Any, Any]:
    """(go steps, steps) (S, E) per run and test episode with an agent in range and τ₁₁ below
    :data:`SMALL_TTC_S`, and the episodes' kinds."""
    count, kinds = _traced_test(runs[0])
    num, den = [], []
    for r in runs:
        counted = (r["in_range"] > 0) & (r["tau11"] < SMALL_TTC_S)
        go, steps = X.episode_sums(r["episode"], counted, r["action"] == 1, count)
        num.append(go[:count])
        den.append(steps[:count])
    return 100.0 * np.stack(num), np.stack(den), kinds


def ttc_claims(data: ClaimData) -> list[Claim]:
    """Experiment 3, fig. 6: at the smallest both-go TTC MIDAS goes less often than the MLP."""
    subject = data.runs(SUBJECT, RunJob(0.0))
    rival = data.runs("mlp", RunJob(0.0))
    if not subject or not rival or any("episode" not in r for r in (*subject, *rival)):
        return []
    x, y = _small_ttc_go(subject), _small_ttc_go(rival)
    if (x[1].sum(axis=1) == 0).any() or (y[1].sum(axis=1) == 0).any():
        return []
    d = compare_ratios(x[:2], y[:2], x[2])
    return [
        Claim(
            "ttc-less-than-mlp",
            "Exp. 3, fig. 6",
            f"where τ₁₁ < {SMALL_TTC_S:g} s with an agent in range, MIDAS goes less often than "
            "the MLP (test, % of steps)",
            "MIDAS less likely to proceed than MLP",
            f"MIDAS {ci_text(bootstrap_ratio(*x))}; MLP {ci_text(bootstrap_ratio(*y))}; "
            f"MIDAS − MLP {ci_text(d)}",
            better(d),
        )
    ]


def agreement_claims(data: ClaimData) -> list[Claim]:
    """Experiment 4: in highly interactive situations MIDAS decides as the Oracle does more
    often than the other learned models."""
    shadows = {m: data.results.get(ShadowKey(m)) if m in data.groups else None for m in MODELS}
    if any(r is None for r in shadows.values()):
        return []
    sums = {m: agreement_sums(r, INTERACTIVE_TAU10_S) for m, r in shadows.items() if r is not None}
    if any((den.sum(axis=1) == 0).any() for _, den, _ in sums.values()):
        return []
    subject = sums[SUBJECT]
    parts = []
    words = [f"MIDAS {ci_text(bootstrap_ratio(*subject))}"]
    for model in MODELS:
        if model == SUBJECT:
            continue
        d = compare_ratios(subject[:2], sums[model][:2], subject[2])
        parts.append(better(d, lower_is_better=False))
        words.append(
            f"{display_name(model)} {ci_text(bootstrap_ratio(*sums[model]))} "
            f"(MIDAS − {display_name(model)} [{d.low:.2f}, {d.high:.2f}])"
        )
    return [
        Claim(
            "agreement-interactive",
            "Exp. 4",
            f"at τ₁₀ < {INTERACTIVE_TAU10_S:g} s (the Oracle drives the test set) MIDAS takes the "
            "Oracle's action more often than the other learned models (% of steps)",
            "decisions made properly in highly interactive situations (figs. 9–10: two "
            "episodes, no rate)",
            "; ".join(words),
            all_of(parts),
        )
    ]


def reward_claims(data: ClaimData, largest: int = 5) -> list[Claim]:
    """Appendix A.1: MIDAS's reward per step is consistent across the number of agents in the
    ego's observation range (each count's mean reward per step in one band)."""
    runs = data.runs(SUBJECT, RunJob(0.0))
    if not runs or any("episode" not in r for r in runs):
        return []
    count, kinds = _traced_test(runs[0])
    cis, labels = [], []
    for k in range(largest + 1):
        sums = []
        for r in runs:
            counted = np.minimum(r["in_range"], largest) == k
            total, steps = X.episode_sums(r["episode"], counted, r["reward"], count)
            sums.append((total[:count], steps[:count]))
        num, den = np.stack([a for a, _ in sums]), np.stack([b for _, b in sums])
        if (den.sum(axis=1) == 0).any():
            continue
        cis.append(bootstrap_ratio(num, den, kinds))
        labels.append(f"{k}+" if k == largest else str(k))
    if len(cis) < 2:
        return []
    return [
        Claim(
            "reward-by-density",
            "App. A.1, fig. 11",
            "MIDAS's mean reward per step is consistent across the agents in its range (all "
            f"counts in a band {REWARD_FLAT_WIDTH:g} wide; test)",
            "consistent across situations of different difficulty (box plot)",
            "; ".join(f"{k} agents {ci_text(ci)}" for k, ci in zip(labels, cis, strict=True)),
            flat(cis, REWARD_FLAT_WIDTH),
        )
    ]


def outside_claims(data: ClaimData) -> list[Claim]:
    """The paper's rankings of MIDAS against the other learned models (Table 1 on both sets,
    experiment 6 at each intersection kind), each again against every policy made outside the
    package (``--policies sb3:…``): rows of their own (the id of the paper's row, then
    ``-vs-LABEL``), so that the paper's rows stay its own."""
    checks = [
        (
            f"table1-{metric}-{block}",
            metric,
            block,
            None,
            f"fewer {metric}s than {{}} on {block} (%)",
        )
        for metric in ("collision", "timeout")
        for block in TABLE_SETS
    ] + [
        (
            f"intersection-safest-{kind}",
            "collision",
            "test",
            kind,
            f"fewer collisions than {{}} at {kind}s (test, %)",
        )
        for kind in INTERSECTION_KINDS
    ]
    out = []
    for label in data.outside:
        for key, metric, block, kind, words in checks:
            found = fewest(data, metric, [label], 0.0, block, kind)
            if found is not None:
                out.append(
                    Claim(
                        f"{key}-vs-{label}",
                        "Table 1" if kind is None else "Exp. 6, Table 2",
                        f"MIDAS has {words.format(label)}",
                        "not in the paper: a policy of --policies",
                        found[1],
                        found[0],
                    )
                )
    return out


def claims(
    policies: Sequence[Policy],
    results: Mapping[str, Any] | Results,
    sim: SimConfig | None = None,
) -> list[dict[str, str]]:
    """Every claim that the jobs' results allow checking, as plain rows (:class:`Claim`); a
    claim whose jobs have not all finished is left out."""
    data = ClaimData(policies, results)
    found = (
        table1_claims(data)
        + noise_claims(data)
        + influence_claims(data, (sim or SimConfig()).dt)
        + ttc_claims(data)
        + agreement_claims(data)
        + driver_type_claims(data)
        + intersection_claims(data)
        + reward_claims(data)
        + outside_claims(data)
    )
    return [asdict(c) for c in found]
