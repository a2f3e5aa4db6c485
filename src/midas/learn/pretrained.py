"""Pretrained policies shipped with the package: ``midas eval --planner pretrained:midas/2``.

This module finds, loads, exports, rescores and checks them, and names every planner
(:func:`planner_by_name`); their model cards are read, validated and scored by
:mod:`midas.learn.cards`.

Each policy is three files in ``midas/learn/pretrained/``, named ``<model>-seed<S>``:

- ``.pt``: the evaluated policy's weights only (a state dict of tensors, loaded with
  ``weights_only=True``; no optimizer, no replay);
- ``.json``: its model card (format ``midas-policy-card``): model, seed, the training recipe
  (the full :class:`~midas.learn.config.TrainConfig`), the commit it was trained at, the hashes of
  the data sets it was trained and chosen on, its validation and test rows, the SHA-256 of the
  weights file, the run's validation history (the training curves; cards exported before it
  was recorded lack it), and the outcomes and lengths of its check episodes;
- ``.check.json.gz``: those check episodes (a data-set file: a few validation episodes spread
  over the set), which the test suite re-evaluates to prove that the shipped weights still score
  what the card says.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
from pathlib import Path
from typing import Any

import torch

from midas.errors import CheckpointError
from midas.io import read_input, write_atomic
from midas.learn.cards import (
    CARD_FORMAT,
    CARD_METRICS,
    CARD_ROWS,
    CARD_VERSION,
    FLEET_CARD_ROWS,
    FLEET_SUFFIX,
    POLICY_DIR,
    card_action_heads,
    card_fleet_scores,
    card_policy,
    card_scores,
    is_fleet_config,
    list_policies,
    policy_stem,
    read_card,
)
from midas.learn.checkpoint import load_checkpoint, load_tensors
from midas.learn.networks import QNetwork
from midas.learn.planner import QNetworkPlanner, policy_network, require_device
from midas.names import DEFAULT_DATASETS_DIR, MODELS
from midas.planners.base import Planner, make_planner
from midas.sim.config import SimConfig
from midas.validate import is_finite_number

_NAME = re.compile(r"^(?P<policy>[a-z-]+)(?:/(?P<seed>\d+))?$")
#: The names a shipped policy may have before its seed: each model, and each model's fleet.
POLICY_NAMES: tuple[str, ...] = (*MODELS, *(m + FLEET_SUFFIX for m in MODELS))


def parse_policy_name(text: str) -> tuple[str, int]:
    """``midas`` → ("midas", 0); ``midas/2`` → ("midas", 2); ``midas-fleet`` → ("midas-fleet",
    0): the policy (a model, or a model's fleet) and the seed."""
    match = _NAME.match(text)
    if match is None or match["policy"] not in POLICY_NAMES:
        raise CheckpointError(
            f"unknown pretrained policy {text!r}: expected NAME or NAME/SEED with NAME a model "
            f"({', '.join(MODELS)}) or a model's fleet (MODEL{FLEET_SUFFIX})"
        )
    return match["policy"], int(match["seed"] or 0)


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def load_policy(
    policy: str, seed: int = 0, directory: str | os.PathLike[str] = POLICY_DIR
) -> tuple[QNetwork, dict[str, Any]]:
    """The shipped policy ``policy``/``seed`` (``policy`` a model, or a model's fleet) and its
    card.

    Raises:
        CheckpointError: if it is not shipped, its card is of another policy, or its weights do
            not match the card's hash or the network.
    """
    stem = Path(directory) / policy_stem(policy, seed)
    card_path, weights_path = stem.with_suffix(".json"), stem.with_suffix(".pt")
    if not card_path.is_file() or not weights_path.is_file():
        shipped = ", ".join(
            f"{card_policy(c)}/{c['seed']}" for c in list_policies(directory, fleet=None)
        )
        raise CheckpointError(f"no pretrained policy {policy}/{seed}; shipped: {shipped or 'none'}")
    card = read_card(card_path)
    if (card_policy(card), card["seed"]) != (policy, seed):
        raise CheckpointError(
            f"{card_path}: the card of {card_policy(card)}/{card['seed']}, not of {policy}/{seed}"
        )
    model = str(card["model"])
    data = weights_path.read_bytes()
    if _sha256(data) != card.get("weights_sha256"):
        raise CheckpointError(f"{weights_path}: its contents do not match the card's SHA-256")
    state = load_tensors(io.BytesIO(data), weights_path, "policy's weights")
    network = policy_network(
        model, int(card["num_rows"]), int(card["num_features"]), state, weights_path
    )
    return network, card


#: Check episodes per shipped policy: validation episodes spread over the set.
CHECK_EPISODES = 24


def pretrained_planner(name: str, sim: SimConfig, device: str = "cpu") -> QNetworkPlanner:
    """The planner of a shipped policy, ``MODEL`` (seed 0) or ``MODEL/SEED``.

    Raises:
        CheckpointError: if it is not shipped, is damaged, or takes observations of another
            shape than ``sim`` gives.
    """
    require_device(device)
    policy, seed = parse_policy_name(name)
    network, card = load_policy(policy, seed)
    shape = (int(card["num_rows"]), int(card["num_features"]))
    if shape != (sim.max_agents, sim.num_features):
        raise CheckpointError(
            f"pretrained:{name} takes observations of {shape[0]} rows × {shape[1]} features, "
            f"the simulator gives {sim.max_agents} × {sim.num_features}"
        )
    return QNetworkPlanner(
        network.to(device),
        name=f"pretrained:{policy}/{seed}",
        device=device,
        action_heads=card_action_heads(card),
    )


def planner_by_name(name: str, sim: SimConfig, device: str = "cpu") -> Planner:
    """A planner by name: a rule-based one (:data:`midas.names.RULE_PLANNERS`),
    ``checkpoint:PATH`` for a network trained by ``midas train``, ``pretrained:MODEL[/SEED]``
    for a shipped one, or one made outside the package (:mod:`midas.envs.outside`):
    ``sb3:PATH`` (a Stable-Baselines3 model) or ``python:MODULE:NAME``.

    Raises:
        ConfigError: for an unknown name.
        CheckpointError: for a checkpoint or shipped policy that does not load.
    """
    kind, _, rest = name.partition(":")
    if kind == "pretrained" and rest:
        return pretrained_planner(rest, sim, device=device)
    if kind == "checkpoint" and rest:
        return QNetworkPlanner.from_checkpoint(rest, sim, device=device)
    if kind == "sb3" and rest:
        from midas.envs.outside import sb3_planner

        planner: Planner = sb3_planner(rest, sim, device=device)
        return planner
    if kind == "python" and rest:
        from midas.envs.outside import python_planner

        made: Planner = python_planner(rest, sim)
        return made
    return make_planner(name)


def rescore_policies(
    directory: str | os.PathLike[str] = POLICY_DIR,
    datasets_dir: str | os.PathLike[str] = DEFAULT_DATASETS_DIR,
) -> list[str]:
    """Evaluate every policy in ``directory`` again on :data:`~midas.learn.cards.CARD_ROWS` and
    write the per-episode outcomes and lengths into the cards that lack them (a card of an older
    export); returns the cards changed. Nothing is written unless each row's metrics are the
    card's.

    Raises:
        CheckpointError: if a policy scores otherwise than its card says (the policy, the data
            sets or the simulator changed).
    """
    from midas.roads.resolve import builtin_map
    from midas.scenarios.suite import load_suite_dataset

    changed = []
    for card in list_policies(directory, fleet=None):
        if all("outcomes" in row for row in card["scores"].values()):
            continue
        network, _ = load_policy(card_policy(card), card["seed"], directory)
        sim = SimConfig.from_dict(card["sim_config"])
        planner = QNetworkPlanner(
            network,
            name=f"pretrained:{card_policy(card)}/{card['seed']}",
            action_heads=card_action_heads(card),
        )
        road = builtin_map()
        datasets = {n: load_suite_dataset(n, road, datasets_dir, sim) for n, _ in CARD_ROWS}
        scores = card_scores(planner, sim, datasets)
        stem = Path(directory) / policy_stem(card_policy(card), card["seed"])
        for key, row in scores.items():
            old = card["scores"].get(key, {})
            if any(old.get(k) != row[k] for k in ("dataset_hash", *CARD_METRICS)):
                raise CheckpointError(
                    f"{stem}.json: {key} scores {[row[k] for k in CARD_METRICS]} now, the card says "
                    f"{[old.get(k) for k in CARD_METRICS]}: the policy, the data sets or the "
                    "simulator changed"
                )
        card["scores"] = scores
        write_atomic(stem.with_suffix(".json"), (json.dumps(card, indent=1) + "\n").encode())
        changed.append(str(stem.with_suffix(".json")))
    return changed


def run_record_problem(record: Any) -> str | None:
    """The first field of a training run's ``run.json`` that an export reads and that is
    missing or malformed; None when every one is."""
    if not isinstance(record, dict):
        return f"the record is {type(record).__name__}, not an object"
    counters = record.get("counters")
    if not isinstance(counters, dict) or type(counters.get("env_steps")) is not int:
        return "field 'counters.env_steps' is missing or not an integer"
    timing = record.get("timing")
    for key in ("acting_s", "updates_s", "validation_s"):
        value = timing.get(key) if isinstance(timing, dict) else None
        if not is_finite_number(value) or value < 0:  # type: ignore[operator]
            return f"field 'timing.{key}' is missing or not a number ≥ 0"
    history = record.get("history")
    if not isinstance(history, list) or not all(isinstance(h, dict) for h in history):
        return "field 'history' is missing or not a list of objects"
    return None


def export_policy(
    run_dir: str | os.PathLike[str],
    datasets_dir: str | os.PathLike[str] = DEFAULT_DATASETS_DIR,
    directory: str | os.PathLike[str] = POLICY_DIR,
) -> dict[str, Any]:
    """Evaluate the best policy of a training run and write it as a shipped policy.

    Reads ``run_dir/best.pt`` and ``run_dir/run.json``; evaluates the policy (1 trial) on every
    row of :data:`~midas.learn.cards.CARD_ROWS` and on its check episodes (as the single ego),
    a fleet run's policy also as a fleet on :data:`~midas.learn.cards.FLEET_CARD_ROWS` (the card's
    ``fleet_scores``; its files named ``MODEL-fleet-seedS``); writes the weights, the card and the
    check episodes into ``directory``; returns the card.
    """
    from midas.evaluate.runner import rollout
    from midas.learn.trainer import spread_indices
    from midas.roads.resolve import builtin_map
    from midas.scenarios.datasets import dataset_to_bytes
    from midas.scenarios.suite import load_suite_dataset
    from midas.sim.config import SimConfig

    run = Path(run_dir)
    data = load_checkpoint(run / "best.pt")
    try:
        record = json.loads(read_input(run / "run.json", "run record", CheckpointError))
    except (ValueError, RecursionError) as exc:
        raise CheckpointError(f"{run / 'run.json'}: not a finished run's record ({exc})") from None
    problem = run_record_problem(record)
    if problem is not None:  # before the evaluation, not after it
        raise CheckpointError(f"{run / 'run.json'}: not a finished run's record: {problem}")
    config = data["train_config"]
    model, seed = str(config["model"]), int(config["seed"])
    state = data.get("policy", data["network"])  # the evaluated policy
    network = policy_network(
        model, int(data["num_rows"]), int(data["num_features"]), state, run / "best.pt"
    )
    planner = QNetworkPlanner(
        network,
        name=f"checkpoint:{run / 'best.pt'}",
        action_heads=str(config.get("action_heads", "mean")),
    )
    sim = SimConfig.from_dict(data["sim_config"])
    road = builtin_map()
    fleet = is_fleet_config(config)
    names = {name for name, _ in CARD_ROWS} | (set(FLEET_CARD_ROWS) if fleet else set())
    datasets = {name: load_suite_dataset(name, road, datasets_dir, sim) for name in sorted(names)}
    scores = card_scores(planner, sim, datasets)
    fleet_scores = card_fleet_scores(planner, sim, datasets) if fleet else None
    validation = datasets["validation"]
    check = validation.subset("check", spread_indices(len(validation), CHECK_EPISODES))
    rec = rollout(road, sim, planner, check.specs)

    buffer = io.BytesIO()
    torch.save({k: v.detach().clone().contiguous() for k, v in state.items()}, buffer)
    weights = buffer.getvalue()
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    stem = out / policy_stem(model + (FLEET_SUFFIX if fleet else ""), seed)
    card = {
        "format": CARD_FORMAT,
        "version": CARD_VERSION,
        "model": model,
        "seed": seed,
        "num_rows": int(data["num_rows"]),
        "num_features": int(data["num_features"]),
        "parameters": sum(int(v.numel()) for v in state.values()),
        "weights_sha256": _sha256(weights),
        "train_config": config,
        "sim_config": data["sim_config"],
        "best_env_steps": int(data["counters"]["env_steps"]),
        "trained_env_steps": int(record["counters"]["env_steps"]),
        "git_commit": record.get("git_commit"),
        "versions": record.get("versions", {}),
        "train_wall_s": sum(record["timing"][k] for k in ("acting_s", "updates_s", "validation_s")),
        "dataset_hashes": data.get("dataset_hashes", {}),
        "scores": scores,
        **({"fleet_scores": fleet_scores} if fleet_scores is not None else {}),
        "history": record["history"],
        "check": {
            "outcome": [int(v) for v in rec.outcome],
            "steps": [int(v) for v in rec.steps],
        },
    }
    write_atomic(stem.with_suffix(".pt"), weights)
    write_atomic(Path(f"{stem}.check.json.gz"), dataset_to_bytes(check, compress=True))
    text = json.dumps(card, indent=1) + "\n"
    write_atomic(stem.with_suffix(".json"), text.encode())
    written: dict[str, Any] = json.loads(text)  # as it reads back (tuples become lists)
    return written


def check_policy(
    policy: str, seed: int = 0, directory: str | os.PathLike[str] = POLICY_DIR
) -> tuple[list[int], list[int], dict[str, Any]]:
    """Re-evaluate a shipped policy on its check episodes (as the single ego, a fleet policy
    too): (outcomes, lengths, card); a policy is intact when they equal the card's ``check``."""
    from midas.evaluate.runner import rollout
    from midas.roads.resolve import builtin_map
    from midas.scenarios.datasets import load_dataset
    from midas.sim.config import SimConfig

    network, card = load_policy(policy, seed, directory)
    sim = SimConfig.from_dict(card["sim_config"])
    road = builtin_map()
    stem = Path(directory) / policy_stem(policy, seed)
    episodes = load_dataset(Path(f"{stem}.check.json.gz"), road, sim)
    rec = rollout(
        road, sim, QNetworkPlanner(network, action_heads=card_action_heads(card)), episodes.specs
    )
    return [int(v) for v in rec.outcome], [int(v) for v in rec.steps], card
