"""The paper's claims, each checked against its intervals: one row per claim with the paper's
figure, ours with its 95 % interval, and a verdict computed from the intervals.

A verdict is one of :data:`VERDICTS`: *holds* where the intervals support the claim, *does not
hold* where they contradict it, *not resolved* where they do neither at this many seeds and
episodes. The rules (each a function below, tested on constructed data):

- "X has fewer collisions than Y" (:func:`better`): the interval of mean(X) − mean(Y) from the
  paired bootstrap (:func:`midas.evaluate.stats.compare`) lies below 0: holds; above 0: does not
  hold; it contains 0: not resolved.
- "X has the fewest of all" (:func:`all_of`): holds where X is resolved better than every other
  planner, does not hold where any other is resolved better than X, else not resolved.
- "unchanged" (:func:`within`): the difference's interval lies inside ±``UNCHANGED_MARGIN``
  points: holds; wholly outside it: does not hold; else not resolved.
- "flat across driver types" (:func:`flat`): every value's interval inside one band of
  ``FLAT_WIDTH`` points: holds; two values surely further apart than that: does not hold.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal

from midas.evaluate.stats import Comparison, Interval, bootstrap_mean, compare
from midas.names import INTERSECTION_KINDS, MODEL_DISPLAY_NAMES, MODELS, RULE_PLANNER_DISPLAY_NAMES
from midas.reproduce import paper
from midas.reproduce.pipeline import (
    BETA_SWEEP,
    TABLE_SETS,
    EpisodeStack,
    Policy,
    episode_stack,
    model_groups,
)

Verdict = Literal["holds", "does not hold", "not resolved"]
VERDICTS: tuple[Verdict, ...] = ("holds", "does not hold", "not resolved")
#: A rate counts as unchanged within this many percentage points (about the paper's own std of
#: MIDAS's test collision rate, 0.66).
UNCHANGED_MARGIN = 0.5
#: A rate counts as flat across the driver types when all of it lies in a band this wide,
#: percentage points.
FLAT_WIDTH = 1.0
_SUBJECT = "midas"


@dataclass(frozen=True)
class Claim:
    """One row of the claims table.

    Attributes:
        id: A short stable key (``table1-collision-test``).
        section: Where the paper makes the claim.
        claim: The claim in a few words.
        paper: The paper's figure.
        ours: Ours, each value with its 95 % interval.
        verdict: One of :data:`VERDICTS`.
    """

    id: str
    section: str
    claim: str
    paper: str
    ours: str
    verdict: Verdict


def better(comparison: Comparison, lower_is_better: bool = True) -> Verdict:
    """Whether X (the comparison's first planner) is better than Y."""
    if comparison.difference.high < 0:
        return "holds" if lower_is_better else "does not hold"
    if comparison.difference.low > 0:
        return "does not hold" if lower_is_better else "holds"
    return "not resolved"


def all_of(verdicts: Sequence[Verdict]) -> Verdict:
    """A claim made of parts: holds where every part holds, does not hold where any does not."""
    if not verdicts:
        raise ValueError("a claim needs at least one part")
    if "does not hold" in verdicts:
        return "does not hold"
    return "holds" if all(v == "holds" for v in verdicts) else "not resolved"


def within(difference: Interval, margin: float = UNCHANGED_MARGIN) -> Verdict:
    """Whether a difference is within ±``margin``."""
    if -margin <= difference.low and difference.high <= margin:
        return "holds"
    if difference.low > margin or difference.high < -margin:
        return "does not hold"
    return "not resolved"


def flat(intervals: Sequence[Interval], width: float = FLAT_WIDTH) -> Verdict:
    """Whether the values lie in one band ``width`` wide."""
    if max(ci.high for ci in intervals) - min(ci.low for ci in intervals) <= width:
        return "holds"
    if max(ci.low for ci in intervals) - min(ci.high for ci in intervals) > width:
        return "does not hold"
    return "not resolved"


def _ci(ci: Interval) -> str:
    return f"{ci.estimate:.2f} [{ci.low:.2f}, {ci.high:.2f}]"


def _name(model: str) -> str:
    return MODEL_DISPLAY_NAMES.get(model) or RULE_PLANNER_DISPLAY_NAMES.get(model, model)


class _Data:
    """The per-episode stacks of every planner, looked up by planner, job and block."""

    def __init__(self, policies: Sequence[Policy], results: Mapping[str, Any]) -> None:
        self.groups = model_groups(policies)
        self.results = results

    def stack(
        self, planner: str, noise: float, block: str, kind: str | None = None
    ) -> EpisodeStack | None:
        members = self.groups.get(planner)
        if members is None:
            return None
        k = None if kind is None else INTERSECTION_KINDS.index(kind)
        return episode_stack(members, self.results, f"run/{{label}}/noise={noise:g}", block, k)


def _fewest(
    data: _Data,
    metric: str,
    rivals: Sequence[str],
    noise: float,
    block: str,
    kind: str | None = None,
) -> tuple[Verdict, str] | None:
    """MIDAS against each rival on ``metric`` (lower is better): the verdict and our figures."""
    subject = data.stack(_SUBJECT, noise, block, kind)
    others = {r: data.stack(r, noise, block, kind) for r in rivals}
    if subject is None or any(s is None for s in others.values()):
        return None
    parts, words = [], [f"MIDAS {_ci(bootstrap_mean(subject.values[metric], subject.strata))}"]
    for rival, stack in others.items():
        assert stack is not None
        c = compare(subject.values[metric], stack.values[metric], subject.strata)
        parts.append(better(c))
        words.append(
            f"{_name(rival)} {_ci(bootstrap_mean(stack.values[metric], stack.strata))} "
            f"(MIDAS − {_name(rival)} [{c.difference.low:.2f}, {c.difference.high:.2f}])"
        )
    return all_of(parts), "; ".join(words)


def _paper_rank(metric: str, block: str) -> str:
    learned = [m for m in MODELS if m in paper.TABLE1]
    return ", ".join(f"{_name(m)} {paper.TABLE1[m][block][metric][0]:.2f}" for m in learned)


def table1_claims(data: _Data) -> list[Claim]:
    """Table 1: MIDAS has the fewest collisions and the fewest timeouts of the learned models,
    on test and on test-interaction."""
    rivals = [m for m in MODELS if m != _SUBJECT]
    out = []
    for metric in ("collision", "timeout"):
        for block in TABLE_SETS:
            found = _fewest(data, metric, rivals, 0.0, block)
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


def noise_claims(data: _Data) -> list[Claim]:
    """Experiment 2: with noise 0.1 on the other agents' actions MIDAS's collision rate is
    unchanged, and lower than the Oracle's, on test and on test-interaction."""
    out = []
    for block in TABLE_SETS:
        clean = data.stack(_SUBJECT, 0.0, block)
        noisy = data.stack(_SUBJECT, 0.1, block)
        if clean is not None and noisy is not None:
            c = compare(noisy.values["collision"], clean.values["collision"], clean.strata)
            out.append(
                Claim(
                    f"noise-unchanged-{block}",
                    "Exp. 2, fig. 4",
                    f"MIDAS's collision rate on {block} is unchanged under action noise 0.1 "
                    f"(within ±{UNCHANGED_MARGIN:g} points)",
                    "similar collision rates (fig. 4 against fig. 3)",
                    f"noise 0 {_ci(bootstrap_mean(clean.values['collision'], clean.strata))}; "
                    f"noise 0.1 {_ci(bootstrap_mean(noisy.values['collision'], noisy.strata))}; "
                    f"difference {_ci(c.difference)}",
                    within(c.difference),
                )
            )
        found = _fewest(data, "collision", ["oracle"], 0.1, block)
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


def driver_type_claims(data: _Data) -> list[Claim]:
    """Experiment 5 and appendix D.3: MIDAS collides less than every other learned model at
    every ego driver type; its collision and timeout rates are flat across them; it finishes
    sooner as β rises."""
    blocks = [f"beta={b:g}" for b in BETA_SWEEP]
    rivals = [m for m in MODELS if m != _SUBJECT]
    out = []
    per_beta = [_fewest(data, "collision", rivals, 0.0, b) for b in blocks]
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
    stacks = [data.stack(_SUBJECT, 0.0, b) for b in blocks]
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
                    "; ".join(f"β={b:g} {_ci(ci)}" for b, ci in zip(BETA_SWEEP, cis, strict=True)),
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
                f"β={BETA_SWEEP[0]:g} {_ci(bootstrap_mean(low.values['time_to_finish'], low.strata))}; "
                f"β={BETA_SWEEP[-1]:g} {_ci(bootstrap_mean(high.values['time_to_finish'], high.strata))}; "
                f"difference {_ci(c.difference)}",
                better(c),
            )
        )
    return out


def intersection_claims(data: _Data) -> list[Claim]:
    """Experiment 6 and Table 2: MIDAS's collision rate is lower than the other models' at each
    kind of intersection (the other learned models and the Car Follower)."""
    rivals = ["car-follower", *(m for m in MODELS if m != _SUBJECT)]
    out = []
    for kind in INTERSECTION_KINDS:
        found = _fewest(data, "collision", rivals, 0.0, "test", kind)
        if found is None:
            continue
        ref = paper.TABLE2.get(_SUBJECT, {}).get(kind)
        figures = (
            ", ".join(
                f"{_name(m)} {paper.TABLE2[m][kind]['collision'][0]:.2f}"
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


def claims(policies: Sequence[Policy], results: Mapping[str, Any]) -> list[dict[str, str]]:
    """Every claim that the jobs' results allow checking, as plain rows (:class:`Claim`); a
    claim whose jobs have not all finished is left out."""
    data = _Data(policies, results)
    found = (
        table1_claims(data)
        + noise_claims(data)
        + driver_type_claims(data)
        + intersection_claims(data)
    )
    return [asdict(c) for c in found]
