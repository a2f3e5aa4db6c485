"""How a claim's verdict is read from its intervals (the rules of :mod:`midas.reproduce.claims`),
and the per-episode data of the planners that the claims compare.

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
- "more than 94 %" (:func:`exceeds`): the interval lies above the bound: holds; below it: does
  not hold; it contains the bound: not resolved.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, cast

from midas.evaluate.stats import Comparison, Interval, bootstrap_mean, compare
from midas.names import CLAIM_VERDICTS, INTERSECTION_KINDS, display_name
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import Results, RunJob
from midas.reproduce.rows import EpisodeStack, episode_stack, model_groups

#: The planner whose claims the paper makes.
SUBJECT = "midas"
Verdict = Literal["holds", "does not hold", "not resolved"]
VERDICTS = cast(tuple[Verdict, ...], CLAIM_VERDICTS)
#: A rate counts as unchanged within this many percentage points (about the paper's own std of
#: MIDAS's test collision rate, 0.66).
UNCHANGED_MARGIN = 0.5
#: A rate counts as flat across the driver types when all of it lies in a band this wide,
#: percentage points.
FLAT_WIDTH = 1.0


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


def better(comparison: Comparison | Interval, lower_is_better: bool = True) -> Verdict:
    """Whether X (the comparison's first planner) is better than Y, from the comparison or the
    interval of X − Y."""
    difference = comparison.difference if isinstance(comparison, Comparison) else comparison
    if difference.high < 0:
        return "holds" if lower_is_better else "does not hold"
    if difference.low > 0:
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


def exceeds(interval: Interval, bound: float) -> Verdict:
    """Whether a value is above ``bound``."""
    if interval.low > bound:
        return "holds"
    if interval.high < bound:
        return "does not hold"
    return "not resolved"


def ci_text(ci: Interval) -> str:
    """An estimate with its interval, as the claims write it."""
    return f"{ci.estimate:.2f} [{ci.low:.2f}, {ci.high:.2f}]"


class ClaimData:
    """The per-episode stacks of every planner, looked up by planner, job and block."""

    def __init__(self, policies: Sequence[Policy], results: Mapping[str, Any] | Results) -> None:
        self.groups = model_groups(policies)
        self.outside = [p.label for p in policies if p.outside]
        self.results = Results.of(results)

    def runs(self, planner: str, job: RunJob) -> list[Mapping[str, Any]]:
        """The finished results of ``job`` of ``planner``'s runs (none unless all of them
        finished)."""
        members = self.groups.get(planner, [])
        found = [self.results.get(job.key(p.label)) for p in members]
        return [r for r in found if r is not None] if all(r is not None for r in found) else []

    def stack(
        self, planner: str, noise: float, block: str, kind: str | None = None
    ) -> EpisodeStack | None:
        members = self.groups.get(planner)
        if members is None:
            return None
        k = None if kind is None else INTERSECTION_KINDS.index(kind)
        return episode_stack(members, self.results, RunJob(noise), block, k)


def fewest(
    data: ClaimData,
    metric: str,
    rivals: Sequence[str],
    noise: float,
    block: str,
    kind: str | None = None,
) -> tuple[Verdict, str] | None:
    """MIDAS against each rival on ``metric`` (lower is better): the verdict and our figures."""
    subject = data.stack(SUBJECT, noise, block, kind)
    others = {r: data.stack(r, noise, block, kind) for r in rivals}
    if subject is None or any(s is None for s in others.values()):
        return None
    parts, words = [], [f"MIDAS {ci_text(bootstrap_mean(subject.values[metric], subject.strata))}"]
    for rival, stack in others.items():
        assert stack is not None
        c = compare(subject.values[metric], stack.values[metric], subject.strata)
        parts.append(better(c))
        words.append(
            f"{display_name(rival)} {ci_text(bootstrap_mean(stack.values[metric], stack.strata))} "
            f"(MIDAS − {display_name(rival)} [{c.difference.low:.2f}, {c.difference.high:.2f}])"
        )
    return all_of(parts), "; ".join(words)
