"""Model cards of the shipped policies (format ``midas-policy-card``): reading and validating a
card, the rows it scores (:data:`CARD_ROWS`) and how it is scored, the per-episode values of a
row and the Table-1 rows drawn from a set of cards. :mod:`midas.learn.pretrained` loads and
exports the policies the cards describe."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

from midas.errors import CheckpointError
from midas.io import read_input
from midas.names import HEAD_RULES, MODEL_DISPLAY_NAMES, MODELS
from midas.planners.base import Planner
from midas.sim.config import SimConfig
from midas.validate import is_finite_number, is_version, short_repr

#: Where the package's shipped policies are (weights, model card and check episodes each).
POLICY_DIR = Path(__file__).resolve().parent / "pretrained"

CARD_FORMAT = "midas-policy-card"
CARD_VERSION = 1


#: A fleet policy (trained with ``controlled`` other than 1, issue 35) is named after its model
#: with this suffix: ``pretrained:midas-fleet``, files ``midas-fleet-seed0.*``.
FLEET_SUFFIX = "-fleet"


def policy_stem(policy: str, seed: int) -> str:
    """File name stem of a shipped policy (``policy``: a model, or a model and
    :data:`FLEET_SUFFIX`)."""
    return f"{policy}-seed{seed}"


def is_fleet_config(train_config: dict[str, Any]) -> bool:
    """Whether a run of this training configuration drove a fleet (``controlled`` not 1)."""
    return bool(train_config.get("controlled", 1) != 1)


def card_policy(card: dict[str, Any]) -> str:
    """A card's policy name without the seed: its model, with :data:`FLEET_SUFFIX` for a
    fleet."""
    return str(card["model"]) + (FLEET_SUFFIX if is_fleet_config(card["train_config"]) else "")


def list_policies(
    directory: str | os.PathLike[str] = POLICY_DIR, fleet: bool | None = False
) -> list[dict[str, Any]]:
    """The model cards of the shipped policies, by model (the paper's order), then single-ego
    before fleet, then seed: the single-ego ones (``fleet`` False, the paper's Table 1), the
    fleet ones (True) or all (None)."""
    cards = [read_card(p) for p in sorted(Path(directory).glob("*-seed*.json"))]
    if fleet is not None:
        cards = [c for c in cards if is_fleet_config(c["train_config"]) == fleet]
    order = {m: k for k, m in enumerate(MODELS)}
    return sorted(
        cards,
        key=lambda c: (
            order.get(c["model"], len(order)),
            is_fleet_config(c["train_config"]),
            c["seed"],
        ),
    )


def read_card(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A model card, checked for its format and version."""
    p = Path(path)
    text = read_input(p, "policy card", CheckpointError)
    try:
        card = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise CheckpointError(f"{p}: not a readable model card ({exc})") from None
    if not isinstance(card, dict) or card.get("format") != CARD_FORMAT:
        raise CheckpointError(f"{p}: not a MIDAS model card (field 'format')")
    if not is_version(card.get("version"), (CARD_VERSION,)):
        raise CheckpointError(
            f"{p}: model card version {card.get('version')!r}; this release reads {CARD_VERSION}"
        )
    problem = card_problem(card)
    if problem is not None:
        raise CheckpointError(f"{p}: not a valid model card: {problem}")
    return card


#: The largest observation a card may describe: a world holds at most 64 vehicles
#: (``SimConfig.max_agents``), and no feature layout comes near the bound on features.
_MAX_ROWS, _MAX_FEATURES = 64, 4096


def card_problem(card: dict[str, Any]) -> str | None:
    """The first field of a model card (format and version already checked) that is missing or
    not what the readers of cards take (``policies list``/``table``, the loaders, the docs):
    None when every one is."""

    def integer(value: Any, low: int, high: int) -> bool:
        return type(value) is int and low <= value <= high

    def rate(value: Any) -> bool:
        return is_finite_number(value) and 0.0 <= value <= 100.0

    checks: list[tuple[str, bool]] = [
        ("model", card.get("model") in MODELS),
        ("seed", integer(card.get("seed"), 0, 2**32 - 1)),
        ("num_rows", integer(card.get("num_rows"), 2, _MAX_ROWS)),
        ("num_features", integer(card.get("num_features"), 1, _MAX_FEATURES)),
        (
            "weights_sha256",
            isinstance(card.get("weights_sha256"), str)
            and re.fullmatch(r"[0-9a-f]{64}", card["weights_sha256"]) is not None,
        ),
        ("train_config", isinstance(card.get("train_config"), dict)),
        ("sim_config", isinstance(card.get("sim_config"), dict)),
        ("scores", isinstance(card.get("scores"), dict) and bool(card["scores"])),
        (
            "check",
            "check" not in card
            or (
                isinstance(card["check"], dict)
                and all(
                    isinstance(card["check"].get(k), list)
                    and all(type(v) is int for v in card["check"][k])
                    for k in ("outcome", "steps")
                )
            ),
        ),
        (
            "history",
            isinstance(card.get("history", []), list)
            and all(
                isinstance(h, dict) and type(h.get("env_steps")) is int
                for h in card.get("history", [])
            ),
        ),
    ]
    for name, ok in checks:
        if not ok:
            return f"field {name!r} is missing or malformed ({short_repr(card.get(name))})"
    fleet = card.get("fleet_scores", {})
    if not isinstance(fleet, dict) or not all(
        isinstance(row, dict)
        and all(row.get(m) is None or rate(row[m]) for m in ("success", "collision", "timeout"))
        for row in fleet.values()
    ):
        return "field 'fleet_scores' must map rows to objects of rates in [0, 100]"
    for key, row in card["scores"].items():
        if not isinstance(row, dict):
            return f"field 'scores.{key}' is not an object"
        for metric in ("success", "collision", "timeout"):
            if not rate(row.get(metric)):
                return (
                    f"field 'scores.{key}.{metric}' must be a rate in [0, 100], got "
                    f"{short_repr(row.get(metric))}"
                )
        ttf = row.get("time_to_finish")
        if ttf is not None and not (is_finite_number(ttf) and ttf >= 0):
            return f"field 'scores.{key}.time_to_finish' must be a number ≥ 0 or null"
    return None


#: The rows on a model card: (data set, action noise).
CARD_ROWS: tuple[tuple[str, float], ...] = (
    ("validation", 0.0),
    ("validation", 0.1),
    ("test", 0.0),
    ("test", 0.1),
    ("test-interaction", 0.0),
    ("test-interaction", 0.1),
)


def card_action_heads(card: dict[str, Any]) -> str:
    """How a shipped policy chooses between its heads (its run's ``action_heads``; cards of
    runs from before the field: the paper's mean).

    Raises:
        CheckpointError: for a rule that is not one of :data:`midas.names.HEAD_RULES`.
    """
    heads = card.get("train_config", {}).get("action_heads", "mean")
    if heads not in HEAD_RULES:
        raise CheckpointError(
            f"card of {card.get('model')}/{card.get('seed')}: action_heads {heads!r} is not one "
            f"of {', '.join(HEAD_RULES)}"
        )
    return str(heads)


#: How a card row writes each episode's outcome (one letter per episode, in the data set's order).
OUTCOME_LETTERS: dict[str, str] = {"success": "s", "collision": "c", "timeout": "t"}
#: The metrics of a card row, each the mean over the row's episodes.
CARD_METRICS = ("success", "collision", "timeout", "time_to_finish")


def card_scores(planner: Planner, sim: SimConfig, datasets: dict[str, Any]) -> dict[str, Any]:
    """A card's ``scores``: for each row of :data:`CARD_ROWS` (1 trial) its data set's hash, the
    four metrics, and each episode's outcome (``outcomes``, :data:`OUTCOME_LETTERS`) and length
    in steps (``lengths``, space-separated), from which :func:`results_table` draws intervals."""
    from midas.evaluate.evaluation import EvalOptions, evaluate
    from midas.roads.resolve import builtin_map

    road = builtin_map()
    scores: dict[str, Any] = {}
    for name, noise in CARD_ROWS:
        evaluation = evaluate(
            road, sim, planner, datasets[name], EvalOptions(trials=1, action_noise=noise)
        )
        row = evaluation.result()
        scores[f"{name}@{noise}"] = {
            "dataset_hash": row["dataset_hash"],
            **{k: row[k]["mean"] for k in CARD_METRICS},
            "outcomes": "".join(OUTCOME_LETTERS[r["outcome"]] for r in evaluation.records),
            "lengths": " ".join(str(r["length"]) for r in evaluation.records),
        }
    return scores


#: The fleet rows on the card of a fleet policy: data sets driven with every vehicle learned.
FLEET_CARD_ROWS: tuple[str, ...] = ("fleet-validation", "fleet-test", "test-interaction")


def card_fleet_scores(planner: Any, sim: SimConfig, datasets: dict[str, Any]) -> dict[str, Any]:
    """A fleet card's ``fleet_scores``: for each data set of :data:`FLEET_CARD_ROWS`, every
    vehicle driven by ``planner`` (its ``act_on``), the per-vehicle success, collision and
    timeout % with their 95 % intervals, the vehicles finished per simulated minute, the
    collisions per 100 vehicles, and the rates of each number of agents
    (:func:`midas.evaluate.fleet.fleet_metrics`)."""
    from midas.evaluate.fleet import (
        controlled_vehicles,
        fleet_metrics,
        fleet_metrics_by_agents,
        fleet_rollout,
    )
    from midas.roads.resolve import builtin_map

    road = builtin_map()
    rates = ("success", "collision", "timeout")
    scores: dict[str, Any] = {}
    for name in FLEET_CARD_ROWS:
        dataset = datasets[name]
        specs = dataset.specs
        learned = controlled_vehicles(specs, sim.max_agents, count=sim.max_agents)
        records = fleet_rollout(road, sim, planner.act_on, specs, learned)
        every = fleet_metrics(records, sim.dt)
        scores[f"{name}@all"] = {
            "dataset_hash": dataset.content_hash(),
            "vehicles": every["all"]["vehicles"],
            **{k: every["all"][k] for k in rates},
            **{f"{k}_interval": every["all"][f"{k}_interval"] for k in rates},
            "finished_per_minute": every["finished_per_minute"],
            "collisions_per_100_vehicles": every["collisions"]["per_100_vehicles"],
            "by_agents": {
                n: {
                    "vehicles": m["all"]["vehicles"],
                    **{k: m["all"][k] for k in rates},
                    "finished_per_minute": m["finished_per_minute"],
                }
                for n, m in fleet_metrics_by_agents(records, specs, sim.dt).items()
            },
        }
    return scores


def card_episode_values(row: dict[str, Any], where: str) -> dict[str, Any] | None:
    """The per-episode metrics of a card row ((E,) arrays, :func:`per_episode_metrics`), or
    None for a row without them (a card written before they were recorded).

    Raises:
        CheckpointError: if the outcomes or lengths are malformed or disagree with each other.
    """
    import numpy as np

    from midas.evaluate.metrics import per_episode_metrics
    from midas.sim import kernels as K

    if "outcomes" not in row:
        return None
    outcomes, lengths = row.get("outcomes"), row.get("lengths")
    codes = {"s": K.SUCCESS, "c": K.COLLISION, "t": K.TIMEOUT}
    if not isinstance(outcomes, str) or not isinstance(lengths, str) or set(outcomes) - set(codes):
        raise CheckpointError(f"{where}: 'outcomes' must be letters s, c, t and 'lengths' a string")
    try:
        steps = [int(x) for x in lengths.split()]
    except ValueError:
        raise CheckpointError(f"{where}: 'lengths' must be integers") from None
    if len(steps) != len(outcomes) or not outcomes:
        raise CheckpointError(
            f"{where}: {len(outcomes)} outcomes and {len(steps)} lengths; expected one of each "
            "per episode"
        )
    outcome = np.array([[codes[c] for c in outcomes]])
    return per_episode_metrics(outcome, np.array([steps]))


def results_table(cards: list[dict[str, Any]], datasets: tuple[str, ...] | None = None) -> str:
    """Table-1 rows of the given cards: mean ± sample std over each model's seeds, per data set
    (``datasets``; None: every one of :data:`CARD_ROWS`) and action noise, and the 95 % interval
    that resamples the seeds and, within each, the episodes
    (:func:`midas.evaluate.metrics.metric_intervals`; where every card of the row holds its
    per-episode outcomes). The validation rows of docs/results.md are this table of the shipped
    policies."""
    import statistics

    import numpy as np

    from midas.evaluate.metrics import metric_intervals

    lines = [
        "| Model | Data set | Action noise | Seeds | Time-to-finish (steps) | Collision % "
        "| Timeout % | Success % |",
        "|---|---|---|---|---|---|---|---|",
    ]
    metrics = ("time_to_finish", "collision", "timeout", "success")

    def cell(values: list[float | None], interval: Any = None) -> str:
        known = [v for v in values if v is not None]
        if len(known) < len(values):  # a card without it (its schema allows null)
            return "n/a"
        std = statistics.stdev(known) if len(known) > 1 else 0.0
        text = f"{statistics.fmean(known):.2f} ± {std:.2f}"
        return text + (f" [{interval.low:.2f}, {interval.high:.2f}]" if interval else "")

    for model, fleet in ((m, f) for m in MODELS for f in (False, True)):
        group = [
            c for c in cards if c["model"] == model and is_fleet_config(c["train_config"]) == fleet
        ]
        label = MODEL_DISPLAY_NAMES[model] + (" fleet" if fleet else "")
        for name, noise in CARD_ROWS:
            if datasets is not None and name not in datasets:
                continue
            key = f"{name}@{noise}"
            found = [c for c in group if key in c["scores"]]
            if not found:
                continue
            rows = [c["scores"][key] for c in found]
            per_seed = [
                card_episode_values(c["scores"][key], f"{card_policy(c)}/{c['seed']} {key}")
                for c in found
            ]
            intervals: dict[str, Any] = {}
            if (
                all(v is not None for v in per_seed)
                and len({len(v["success"]) for v in per_seed if v}) == 1
            ):
                stacked = {m: np.stack([v[m] for v in per_seed if v is not None]) for m in metrics}
                intervals = metric_intervals(stacked)
            cells = " | ".join(cell([r.get(m) for r in rows], intervals.get(m)) for m in metrics)
            lines.append(f"| {label} | {name} | {noise:g} | {len(rows)} | {cells} |")
    return "\n".join(lines)
