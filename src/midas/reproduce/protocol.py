"""The protocol of the experiments of ``midas reproduce``: their settings (the noise and driver
types swept, the trials, the data sets of each split), the jobs by typed key and their results
read through those keys.

:func:`midas.reproduce.pipeline.plan` names every job by its key's ``name`` and the experiments
read the results back by the same keys (:class:`Results`), so that a job's name is spelled in one
place. A key that no job of the run has is an error naming the job (:class:`MissingResultError`),
never an empty table; a job that ran and failed leaves its gap.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from midas.errors import MidasError
from midas.names import TIE_BREAKS
from midas.reproduce.policies import Policy

TASKS = "midas.reproduce.tasks"
#: Action noise on the other agents: Table 1 (0), experiment 2 (0.1) and the sweep beyond it.
NOISE_SWEEP: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.3)
#: The ego's driver types of experiment 5.
BETA_SWEEP: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: Trials of the rule-based planners (the paper's 4); a learned policy runs once per seed.
RULE_TRIALS = 4
#: Seed of the influence episodes (of their validation twin: :data:`SPLITS`).
INFLUENCE_SEED = 0
#: Key of :func:`assemble`'s output that holds images, not plain data: the illustrations' frames.
FRAMES_KEY = "illustration_frames"
#: The same for appendix B.1's interaction settings, and for the map of §4.1.
SETTINGS_FRAMES_KEY = "settings_frames"
MAP_IMAGE_KEY = "map_image"
#: The keys of images, kept out of ``results.json``.
IMAGE_KEYS: tuple[str, ...] = (FRAMES_KEY, SETTINGS_FRAMES_KEY, MAP_IMAGE_KEY)
#: The data sets of Table 1.
TABLE_SETS: tuple[str, ...] = ("test", "test-interaction")
#: Per ``--on`` split (:data:`midas.names.REPRODUCE_SPLITS`): the data set of each role of
#: :data:`TABLE_SETS` (``NAME:KIND``: only that kind of its episodes) and the seed of the
#: influence episodes. The validation twin: the validation set for ``test``, its interaction
#: episodes for ``test-interaction``, influence episodes of their own seed.
SPLITS: dict[str, tuple[dict[str, str], int]] = {
    "test": ({"test": "test", "test-interaction": "test-interaction"}, INFLUENCE_SEED),
    "validation": (
        {"test": "validation", "test-interaction": "validation:interaction"},
        INFLUENCE_SEED + 1,
    ),
}
#: The exploration of the authors' evaluation (a random action at 1 % of the steps): Table 1's
#: learned rows are given under it too, beside the greedy ones.
PAPER_EPSILON = 0.01


def dataset_name(spec: str) -> str:
    """The suite's data set of a role's ``NAME`` or ``NAME:KIND`` (:data:`SPLITS`)."""
    return spec.partition(":")[0]


@dataclass(frozen=True)
class RunJob:
    """A run task of every planner (:func:`midas.reproduce.tasks.run_task`), each planner's
    one its :meth:`key`.

    Attributes:
        noise: Action noise on the other agents.
        epsilon: The ego's exploration probability (0: greedy).
        tie_break: The ego-agent tie-break (:data:`midas.names.TIE_BREAKS`).
    """

    noise: float
    epsilon: float = 0.0
    tie_break: str = "uniform"

    def key(self, label: str) -> RunKey:
        """The job of the planner labelled ``label``."""
        return RunKey(label, self)

    @classmethod
    def parse(cls, template: str) -> RunJob:
        """The run job a name template spells (``run/{label}/noise=0.1[/epsilon=E]
        [/tie-break=MODE]``).

        Raises:
            MissingResultError: for a template that names no run job.
        """
        match = _RUN_TEMPLATE.match(template)
        if match is None or (match["tie_break"] or "uniform") not in TIE_BREAKS:
            raise MissingResultError(f"{template!r} names no run job (run/{{label}}/noise=P…)")
        return cls(
            float(match["noise"]), float(match["epsilon"] or 0.0), match["tie_break"] or "uniform"
        )


_RUN_TEMPLATE = re.compile(
    r"^run/\{label\}/noise=(?P<noise>[0-9.e-]+)(?:/epsilon=(?P<epsilon>[0-9.e-]+))?"
    r"(?:/tie-break=(?P<tie_break>[a-z]+))?$"
)


@dataclass(frozen=True)
class RunKey:
    """One planner's run job (:class:`RunJob`)."""

    label: str
    job: RunJob

    @property
    def name(self) -> str:
        job = self.job
        name = f"run/{self.label}/noise={job.noise:g}"
        if job.epsilon:
            name += f"/epsilon={job.epsilon:g}"
        if job.tie_break != "uniform":
            name += f"/tie-break={job.tie_break}"
        return name


@dataclass(frozen=True)
class ShadowKey:
    """Experiment 4's job of one learned model: the Oracle drives, its seeds shadow it."""

    model: str

    @property
    def name(self) -> str:
        return f"shadow/{self.model}"


@dataclass(frozen=True)
class SettingsKey:
    """Appendix B.1's job: the interaction settings drawn."""

    @property
    def name(self) -> str:
        return "settings"


JobKey = RunKey | ShadowKey | SettingsKey


class MissingResultError(MidasError):
    """An experiment read a result that no job of the run has."""


class Results:
    """The jobs' results by key (:class:`JobKey`).

    Args:
        results: Job name → result.
        failed: The names of the jobs that ran and failed (their gaps in the tables); None
            where the results may be any part of a run (every absent job a gap).
    """

    def __init__(self, results: Mapping[str, Any], failed: Iterable[str] | None = None) -> None:
        self.results = results
        self.failed = None if failed is None else frozenset(failed)

    @classmethod
    def of(cls, results: Mapping[str, Any] | Results) -> Results:
        """``results`` as :class:`Results` (a plain mapping: any part of a run)."""
        return results if isinstance(results, Results) else cls(results)

    def get(self, key: JobKey) -> Mapping[str, Any] | None:
        """The result of the job ``key``, or None where it failed.

        Raises:
            MissingResultError: naming the job, where the run has no such job.
        """
        found = self.results.get(key.name)
        if found is None and self.failed is not None and key.name not in self.failed:
            raise MissingResultError(
                f"no result of job {key.name!r}: the run has no such job (the experiments read "
                "a job that the plan does not make)"
            )
        return found


#: One experiment's blocks of a planner's run job: the job, its blocks (as
#: :func:`midas.reproduce.tasks.run_task` reads them) and config fields of its own.
RunBlocks = tuple[RunJob, list[dict[str, Any]], dict[str, Any]]


@dataclass(frozen=True)
class Planning:
    """What the jobs of one run share.

    Attributes:
        sets: Role → data set (``NAME`` or ``NAME:KIND``, :data:`SPLITS`).
        common: The config fields of every job (``datasets_dir``, ``map``).
        inputs: ``dataset:SET`` → content hash of each data set of :data:`TABLE_SETS`.
        influence: Experiment 3's block (its seed and shifts).
    """

    sets: Mapping[str, str]
    common: Mapping[str, Any]
    inputs: Mapping[str, str]
    influence: Mapping[str, Any]

    def block(self, role: str, trials: int, **extra: Any) -> dict[str, Any]:
        """The block of a role's data set."""
        return {"name": role, "dataset": self.sets[role], "trials": trials, **extra}

    @staticmethod
    def trials(policy: Policy) -> int:
        """The trials of a planner: :data:`RULE_TRIALS` for a rule-based one, else 1."""
        return RULE_TRIALS if policy.rule_based else 1
