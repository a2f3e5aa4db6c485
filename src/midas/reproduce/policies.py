"""The planners of the experiments, and the one dispatch from a planner's name to a planner.

:func:`named_planner` is what ``midas eval`` and the jobs of ``midas reproduce`` drive: a
rule-based planner without importing torch, a loaded one (:data:`midas.names.
LOADED_PLANNER_PREFIXES`) through :func:`midas.learn.pretrained.planner_by_name`. It lives above
``learn`` (whose package imports torch), where both the commands and the reproduce pipeline
reach it.

:func:`chosen_policies` reads ``midas reproduce --policies``: one or more of ``pretrained`` (the
shipped policies), a directory of ``midas train`` runs (their best checkpoints), and policies
made outside the package (:data:`OUTSIDE_PREFIXES`: ``sb3:PATH``, ``python:MODULE:NAME``,
``checkpoint:PATH``, each optionally ``=LABEL``), each of which joins the experiments as one
more planner under its own label.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from midas.errors import ConfigError
from midas.io import read_input
from midas.names import LOADED_PLANNER_PREFIXES, MODELS, RULE_PLANNERS

if TYPE_CHECKING:
    from midas.planners.base import Planner
    from midas.sim.config import SimConfig


def named_planner(name: str, sim: SimConfig, device: str = "cpu") -> Planner:
    """A planner by name: a rule-based one (:data:`midas.names.RULE_PLANNERS`), or one loaded
    from a file or a module (``checkpoint:``, ``pretrained:``, ``sb3:``, ``python:``,
    :func:`midas.learn.pretrained.planner_by_name`); torch is imported only for the latter.

    Raises:
        ConfigError: for an unknown name.
        CheckpointError: for a policy that does not load.
    """
    if name.startswith(LOADED_PLANNER_PREFIXES):
        from midas.learn.pretrained import planner_by_name

        return planner_by_name(name, sim, device=device)
    from midas.planners.base import make_planner

    return make_planner(name)


@dataclass(frozen=True)
class Policy:
    """A planner of the experiments: a rule-based one (``seed`` None), a seed of a learned
    model, or a policy made outside the package (``outside``: ``model`` is its label, ``seed``
    None), which runs as one more planner of its own.

    Attributes:
        model: The rule-based planner's name, the learned model, or the outside policy's label.
        seed: The learned model's training seed; None otherwise.
        planner: Its name for :func:`named_planner` (``pretrained:midas/2``, ``sb3:PATH``, …).
        sha256: The content hash of its weights or module file ("" for a rule-based one): an
            input of its jobs, so that a changed file is never served a stale cached result.
        outside: Whether it was made outside the package (:data:`OUTSIDE_PREFIXES`).
    """

    model: str
    seed: int | None
    planner: str
    sha256: str = ""
    outside: bool = False

    @property
    def label(self) -> str:
        return self.model if self.seed is None else f"{self.model}-{self.seed}"

    @property
    def rule_based(self) -> bool:
        return self.seed is None and not self.outside


def rule_policies() -> list[Policy]:
    return [Policy(name, None, name) for name in RULE_PLANNERS]


def pretrained_policies() -> list[Policy]:
    """The shipped policies (``pretrained:MODEL/SEED``)."""
    from midas.learn.cards import list_policies

    return [
        Policy(
            c["model"], int(c["seed"]), f"pretrained:{c['model']}/{c['seed']}", c["weights_sha256"]
        )
        for c in list_policies()
    ]


def run_policies(runs_dir: str | os.PathLike[str]) -> list[Policy]:
    """The best checkpoints of the finished training runs under ``runs_dir`` (each directory
    with a ``run.json`` and a ``best.pt``; ``checkpoint:PATH``).

    Raises:
        ConfigError: if ``runs_dir`` holds no finished run, or a run's record is unreadable.
    """
    root = Path(runs_dir)
    if not root.is_dir():
        raise ConfigError(f"--policies {str(root)!r}: not a directory of training runs")
    policies = []
    for record_path in sorted(root.glob("*/run.json")):
        best = record_path.parent / "best.pt"
        if not best.is_file():
            continue
        try:
            config = json.loads(read_input(record_path, "run record", ConfigError))["config"]
            model, seed = str(config["model"]), int(config["seed"])
        except ConfigError:
            raise
        except (ValueError, KeyError, TypeError, RecursionError) as exc:
            raise ConfigError(f"{record_path}: not the record of a training run ({exc})") from None
        if model not in MODELS:
            raise ConfigError(f"{record_path}: unknown model {model!r}")
        digest = hashlib.sha256(best.read_bytes()).hexdigest()
        policies.append(Policy(model, seed, f"checkpoint:{best}", digest))
    if not policies:
        raise ConfigError(f"--policies {str(root)!r}: no finished run (run.json and best.pt)")
    labels = [p.label for p in policies]
    if len(set(labels)) != len(labels):
        dup = sorted({x for x in labels if labels.count(x) > 1})
        raise ConfigError(f"--policies {str(root)!r}: more than one run of {', '.join(dup)}")
    return sorted(policies, key=lambda p: (MODELS.index(p.model), p.seed))


#: How a policy made outside the package begins in ``--policies`` (:func:`outside_policy`).
OUTSIDE_PREFIXES: tuple[str, ...] = ("sb3:", "python:", "checkpoint:")
#: A policy's label: it names its rows, its jobs and its entry in the provenance.
_LABEL = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]*$")
#: The labels of the learned models' seeds (``midas-2``), which an outside policy may not take.
_SEED_LABEL = re.compile(rf"^(?:{'|'.join(map(re.escape, MODELS))})-\d+$")


def outside_policy(value: str) -> Policy:
    """The policy made outside the package that a ``--policies`` value names: ``sb3:PATH`` (a
    Stable-Baselines3 zip), ``python:MODULE:NAME`` (MODULE importable or a ``.py`` file) or
    ``checkpoint:PATH`` (a network of ``midas train``), then optionally ``=LABEL``: its label
    (default: the file's stem). Its hash is the file's SHA-256 (for ``python:``, the module
    file's: what that module imports is not hashed). Paths are made absolute, so that every
    worker reads the same file.

    Raises:
        ConfigError: for another prefix, a missing file or module, or a label that is not a
            plain name or is taken by a planner of the experiments.
    """
    where = f"--policies {value}"
    name, label = value, None
    head, sep, tail = value.rpartition("=")
    if sep and head and _LABEL.match(tail):
        name, label = head, tail
    prefix = next((p for p in OUTSIDE_PREFIXES if name.startswith(p)), None)
    if prefix is None:
        raise ConfigError(
            f"{where}: unknown prefix; give pretrained, a directory of midas train runs, or a "
            f"policy made outside the package: sb3:PATH, python:MODULE:NAME or checkpoint:PATH "
            "(each optionally =LABEL)"
        )
    rest = name[len(prefix) :]
    planner = f"{prefix}{Path(rest).resolve()}" if rest else name
    file = Path(rest)
    if prefix == "python:":
        module, colon, attribute = rest.rpartition(":")
        if not colon or not module or not attribute:
            raise ConfigError(f"{where}: expected python:MODULE:NAME (or python:FILE.py:NAME)")
        file = Path(module)
        planner = f"python:{file.resolve()}:{attribute}"
        if not module.endswith(".py"):
            try:
                spec = importlib.util.find_spec(module)
            except (ImportError, ValueError):
                spec = None
            if spec is None or not spec.origin or not Path(spec.origin).is_file():
                raise ConfigError(f"{where}: no module {module!r} with a file to import")
            file, planner = Path(spec.origin), name
    if not file.is_file():
        raise ConfigError(f"{where}: no such file {str(file)!r}")
    label = label or file.stem
    if not _LABEL.match(label):
        raise ConfigError(
            f"{where}: {label!r} cannot label a planner; give one with =LABEL (letters, digits, "
            "'.', '_', '+', '-')"
        )
    if label in RULE_PLANNERS or label in MODELS or _SEED_LABEL.match(label):
        raise ConfigError(
            f"{where}: the label {label!r} is a planner of the experiments'; give another with "
            "=LABEL"
        )
    return Policy(label, None, planner, hashlib.sha256(file.read_bytes()).hexdigest(), True)


@dataclass(frozen=True)
class PolicyValues:
    """What ``--policies`` names (:func:`read_policy_values`).

    Attributes:
        pretrained: Whether the shipped policies are among them.
        runs_dirs: The directories of ``midas train`` runs, in the order given.
        outside: The policies made outside the package, in the order given.
    """

    pretrained: bool
    runs_dirs: tuple[Path, ...]
    outside: tuple[Policy, ...]

    def learned(self) -> list[Policy]:
        """The seeds of the learned models: the shipped ones, then each directory's runs.

        Raises:
            ConfigError: if a directory holds no finished run, or two seeds share a label.
        """
        found = (pretrained_policies() if self.pretrained else []) + [
            p for runs in self.runs_dirs for p in run_policies(runs)
        ]
        return unique_labels(found)


def read_policy_values(values: Sequence[str]) -> PolicyValues:
    """The ``--policies`` values: each ``pretrained``, a directory of ``midas train`` runs, or a
    policy made outside the package (:func:`outside_policy`).

    Raises:
        ConfigError: for a value that is none of these, or two outside policies of one label.
    """
    runs_dirs, outside = [], []
    for value in values:
        if value == "pretrained":
            continue
        if value.startswith(OUTSIDE_PREFIXES) or (":" in value and not Path(value).is_dir()):
            outside.append(outside_policy(value))
        elif Path(value).is_dir():
            runs_dirs.append(Path(value))
        else:
            raise ConfigError(f"--policies {value!r}: not a directory of training runs")
    unique_labels(outside)
    return PolicyValues("pretrained" in values, tuple(runs_dirs), tuple(outside))


def unique_labels(policies: Sequence[Policy]) -> list[Policy]:
    """``policies``, refused where two share a label (their rows, jobs and cache entries would
    be one).

    Raises:
        ConfigError: naming the label and both policies.
    """
    seen: dict[str, Policy] = {}
    for p in policies:
        if p.label in seen:
            raise ConfigError(
                f"--policies: two policies labelled {p.label!r} ({seen[p.label].planner} and "
                f"{p.planner}); give one another label with =LABEL, or leave one out"
            )
        seen[p.label] = p
    return list(policies)
