"""``midas reproduce``: the jobs of the paper's section 4 and appendix D, and their results.

:func:`plan` lists the jobs for a set of policies; :func:`assemble` turns their results into the
tables and series of every experiment (plain data, JSON-ready); :mod:`midas.reproduce.report`
draws and writes them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.evaluate.metrics import (
    METRICS,
    episode_metrics,
    mean_std,
    metric_intervals,
    per_episode_metrics,
    with_intervals,
)
from midas.evaluate.stats import bootstrap_ratio
from midas.io import read_input
from midas.names import INTERSECTION_KINDS, MODELS, RULE_PLANNERS, TIE_BREAKS
from midas.reproduce import experiments as X
from midas.reproduce.jobs import Job
from midas.sim.config import SimConfig
from midas.viz.curves import mean_std_over_runs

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
class Policy:
    """A planner of the experiments: a rule-based one (``seed`` None) or a learned policy."""

    model: str
    seed: int | None
    planner: str
    sha256: str = ""

    @property
    def label(self) -> str:
        return self.model if self.seed is None else f"{self.model}-{self.seed}"


def rule_policies() -> list[Policy]:
    return [Policy(name, None, name) for name in RULE_PLANNERS]


def pretrained_policies() -> list[Policy]:
    """The shipped policies (``pretrained:MODEL/SEED``)."""
    from midas.learn.pretrained import list_policies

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


def plan(
    policies: Sequence[Policy],
    dataset_hashes: Mapping[str, str],
    datasets_dir: str,
    map_path: str | None = None,
    sets: Mapping[str, str] | None = None,
    influence_shifts: Sequence[int] | None = None,
    influence_seed: int = INFLUENCE_SEED,
) -> list[Job]:
    """Every job of the experiments for ``policies`` (rule-based and learned).

    Args:
        policies: The planners.
        dataset_hashes: Content hash of every data set read (keys of the cache).
        datasets_dir: Where the suite lies.
        map_path: A built-in map's name or a map file (None: the built-in neighborhood).
        sets: Role → data set (``NAME`` or ``NAME:KIND``, :data:`SPLITS`): ``test``,
            ``test-interaction`` (default: the suite's names; tests give smaller ones).
        influence_shifts: The agent's arrival shifts of experiment 3, steps (default:
            :data:`midas.scenarios.influence.INFLUENCE_SHIFTS`, −3 s … 3 s by 0.1 s).
        influence_seed: Their seed.
    """
    influence: dict[str, Any] = {"name": "influence", "influence": influence_seed, "trials": 1}
    if influence_shifts is not None:
        influence["shifts"] = [int(k) for k in influence_shifts]
    sets = dict(sets or {"test": "test", "test-interaction": "test-interaction"})
    common = {"datasets_dir": datasets_dir, "map": map_path}
    inputs = {f"dataset:{sets[r]}": dataset_hashes[dataset_name(sets[r])] for r in TABLE_SETS}
    jobs: list[Job] = []

    def block(role: str, trials: int, **extra: Any) -> dict[str, Any]:
        return {"name": role, "dataset": sets[role], "trials": trials, **extra}

    for policy in policies:
        trials = RULE_TRIALS if policy.seed is None else 1
        own = {**inputs, f"policy:{policy.label}": policy.sha256}
        base = {**common, "planner": policy.planner, "tie_break": "uniform"}
        for noise in NOISE_SWEEP:
            if noise == 0.0:
                blocks = [block("test", trials), block("test-interaction", trials)]
                blocks += [
                    {**block("test", 1, ego_beta=beta), "name": f"beta={beta:g}"}
                    for beta in BETA_SWEEP
                ]
                blocks.append(influence)
                extra: dict[str, Any] = {"trace_block": "test"}
            elif noise == 0.1:
                blocks, extra = [block("test", trials), block("test-interaction", trials)], {}
            else:
                blocks, extra = [block("test", trials)], {}
            config = {**base, "action_noise": noise, "blocks": blocks, **extra}
            jobs.append(
                Job(f"run/{policy.label}/noise={noise:g}", f"{TASKS}:run_task", config, own)
            )
        if policy.seed is not None:
            config = {
                **base,
                "action_noise": 0.0,
                "epsilon": PAPER_EPSILON,
                "blocks": [block("test", trials), block("test-interaction", trials)],
            }
            jobs.append(
                Job(
                    f"run/{policy.label}/noise=0/epsilon={PAPER_EPSILON:g}",
                    f"{TASKS}:run_task",
                    config,
                    own,
                )
            )
        if policy.seed is None:
            for noise in (0.0, 0.1):
                config = {
                    **base,
                    "tie_break": "original",
                    "action_noise": noise,
                    "blocks": [block("test", trials), block("test-interaction", trials)],
                }
                jobs.append(
                    Job(
                        f"run/{policy.label}/noise={noise:g}/tie-break=original",
                        f"{TASKS}:run_task",
                        config,
                        own,
                    )
                )
    jobs.append(
        Job(
            "settings",
            f"{TASKS}:settings_task",
            {**common, "dataset": sets["test-interaction"]},
            {"dataset:" + sets["test-interaction"]: inputs["dataset:" + sets["test-interaction"]]},
        )
    )
    learned = [p for p in policies if p.seed is not None]
    for model in MODELS:
        seeds = [p for p in learned if p.model == model]
        if not seeds:
            continue
        config = {
            **common,
            "driver": "oracle",
            "shadows": [p.planner for p in seeds],
            "dataset": sets["test"],
            "tie_break": "uniform",
        }
        own = {**inputs, **{f"policy:{p.label}": p.sha256 for p in seeds}}
        jobs.append(Job(f"shadow/{model}", f"{TASKS}:shadow_task", config, own))
    return jobs


#: Rough cost of a planner's step relative to the MLP's (its network's forward and the
#: simulator's step), for the order in which jobs start.
_STEP_COST = {"midas": 10.0, "social-attention": 2.0, "deepset": 2.0, "mlp": 1.0}


def by_cost(jobs: Sequence[Job]) -> list[Job]:
    """The jobs with their :attr:`Job.cost`, most expensive first (so that two workers do not
    end on one long job): the planner's step cost times the trials of the job's blocks,
    roughly."""

    def cost(job: Job) -> float:
        c = job.config
        planner = str(c.get("planner") or c.get("driver") or "")
        model = next((m for m in _STEP_COST if m in planner), "")
        step = _STEP_COST.get(model, 1.0) * max(1, len(c.get("shadows", [])))
        blocks = c.get("blocks", [{"trials": 1}])
        return step * sum(int(b.get("trials", 1)) for b in blocks)

    costed = [dataclasses.replace(job, cost=cost(job)) for job in jobs]
    return sorted(costed, key=lambda job: job.cost, reverse=True)


# ---------------------------------------------------------------------------------- assembly
def _over_trials(result: Mapping[str, Any], name: str, kind: int | None = None) -> dict[str, Any]:
    """Mean ± std over the block's trials (one trial: std 0), as Evaluation.result does."""
    b = result["blocks"].index(name)
    rows = []
    for t in np.unique(result["trial"][result["block"] == b]):
        keep = (result["block"] == b) & (result["trial"] == t)
        if kind is not None:
            keep &= result["intersection_kind"] == kind
        rows.append(episode_metrics(result["outcome"][keep], result["length"][keep]))
    return dict(mean_std(rows))


def _episode_values(
    result: Mapping[str, Any], name: str, kind: int | None = None
) -> tuple[dict[str, NDArray[np.float64]], NDArray[np.int8]]:
    """Each metric per episode of block ``name`` over its trials (at intersection kind
    ``kind``; None: all), and the episodes' kinds (the strata of the intervals)."""
    keep = result["block"] == result["blocks"].index(name)
    trials = np.unique(result["trial"][keep]).size
    shape = (trials, int(keep.sum()) // trials)  # trial-major within the block
    at = np.ones(shape[1], np.bool_)
    if kind is not None:
        at = result["intersection_kind"][keep].reshape(shape)[0] == kind
    values = per_episode_metrics(
        result["outcome"][keep].reshape(shape)[:, at], result["length"][keep].reshape(shape)[:, at]
    )
    return values, result["kind"][keep].reshape(shape)[0, at]


@dataclass(frozen=True)
class EpisodeStack:
    """One planner's per-episode metrics on one block: ``values`` metric → (S, E) (S runs: the
    seeds of a learned model, one for a rule-based planner; each entry an episode's value over
    its trials), ``strata`` (E,) the episodes' kinds."""

    values: dict[str, NDArray[np.float64]]
    strata: NDArray[np.int8]


def _found(
    policies: Sequence[Policy], results: Mapping[str, Any], job: str
) -> list[tuple[Policy, Mapping[str, Any]]]:
    return [
        (p, results[job.format(label=p.label)])
        for p in policies
        if job.format(label=p.label) in results
    ]


def episode_stack(
    policies: Sequence[Policy],
    results: Mapping[str, Any],
    job: str,
    block: str,
    kind: int | None = None,
) -> EpisodeStack | None:
    """The per-episode metrics of a planner's runs (``policies``: its seeds) of ``job`` (a
    template with ``{label}``) on ``block`` (at intersection kind ``kind``), or None where no
    run has finished, or its runs hold no such block or no episode at that kind."""
    found = [(p, r) for p, r in _found(policies, results, job) if block in r["blocks"]]
    if not found:
        return None
    per_run = [_episode_values(r, block, kind) for _, r in found]
    if per_run[0][1].size == 0:
        return None
    values = {m: np.stack([v[m] for v, _ in per_run]) for m in METRICS}
    return EpisodeStack(values, per_run[0][1])


def _row(
    policies: Sequence[Policy],
    results: Mapping[str, Any],
    job: str,
    block: str,
    kind: int | None = None,
) -> dict[str, Any] | None:
    """One model's row: over the trials of a rule-based planner, or over a learned model's
    seeds (each seed's value kept), each metric with its interval (:func:`episode_stack`)."""
    stack = episode_stack(policies, results, job, block, kind)
    if stack is None:
        return None
    found = _found(policies, results, job)
    first, result = found[0]
    if first.seed is None:
        trials = int(
            np.unique(result["trial"][result["block"] == result["blocks"].index(block)]).size
        )
        row = X.rule_row({**_over_trials(result, block, kind), "trials": trials})
    else:
        row = X.over_runs([_over_trials(r, block, kind) for _, r in found])
    return with_intervals(row, metric_intervals(stack.values, stack.strata))


#: Experiment 3's protocols, the figure's default first: which steps of each influence episode
#: count (the per-episode fields of the go steps and the steps of a run task's result).
INFLUENCE_PROTOCOLS: dict[str, tuple[str, str]] = {
    "window": ("window_go_steps", "window_length"),
    "all steps": ("go_steps", "length"),
}


def influence_stack(
    policies: Sequence[Policy], results: Mapping[str, Any], protocol: str, dt: float
) -> X.InfluenceStack | None:
    """The influence episodes of a planner's runs (``policies``: its seeds) under ``protocol``
    (:data:`INFLUENCE_PROTOCOLS`), or None where no run has finished."""
    go_key, steps_key = INFLUENCE_PROTOCOLS[protocol]
    found = [r for _, r in _found(policies, results, "run/{label}/noise=0")]
    found = [r for r in found if "influence" in r["blocks"]]
    if not found:
        return None
    keeps = [r["block"] == r["blocks"].index("influence") for r in found]
    return X.InfluenceStack(
        np.stack([r[go_key][k] for r, k in zip(found, keeps, strict=True)]).astype(np.float64),
        np.stack([r[steps_key][k] for r, k in zip(found, keeps, strict=True)]).astype(np.float64),
        np.asarray(found[0]["shift"][keeps[0]], np.int64),
        dt,
    )


def agreement_sums(result: Mapping[str, Any], below_s: float) -> tuple[Any, Any, Any]:
    """Of a shadow job's result (the Oracle drives the test set): (agreeing steps, steps) (S, E)
    per seed and episode over the steps with τ₁₀ below ``below_s`` (inf: every step), the
    numerators ×100 (a % once divided), and the episodes' kinds (the strata)."""
    count = len(result["episode_ids"])
    counted = (
        result["tau10"] < below_s
        if np.isfinite(below_s)
        else np.ones_like(result["tau10"], np.bool_)
    )
    num, den = [], []
    for row in result["shadow_actions"]:
        agree, steps = X.episode_sums(result["episode"], counted, row == result["action"], count)
        num.append(100.0 * agree)
        den.append(steps)
    kinds = np.unique(np.asarray(result["episode_kinds"]), return_inverse=True)[1]
    return np.stack(num), np.stack(den), kinds


def model_groups(policies: Sequence[Policy]) -> dict[str, list[Policy]]:
    """Planner name → its policies (one for a rule-based planner, the seeds of a model), rule
    planners first, then the models in the paper's order."""
    groups: dict[str, list[Policy]] = {}
    for p in policies:
        if p.seed is None:
            groups.setdefault(p.model, []).append(p)
    for model in MODELS:
        seeds = [p for p in policies if p.model == model and p.seed is not None]
        if seeds:
            groups[model] = seeds
    return groups


def assemble(
    policies: Sequence[Policy], results: Mapping[str, Any], sim: SimConfig | None = None
) -> dict[str, Any]:
    """Every table and series of the report from the jobs' results (missing jobs leave gaps):
    plain data, but for :data:`IMAGE_KEYS` (drawn into the figures and kept out of
    ``results.json``): :data:`FRAMES_KEY` (model → the rendered frames of its illustrations,
    (K, F, H, W, 3) uint8) and :data:`SETTINGS_FRAMES_KEY` (the settings' frames, (K, 2, H, W,
    3)); the caller adds :data:`MAP_IMAGE_KEY`."""
    sim = sim or SimConfig()
    groups = model_groups(policies)
    out: dict[str, Any] = {}
    # Table 1 and experiment 2 (fig. 3, fig. 4): per planner, data set and noise.
    table: dict[str, Any] = {}
    for name, members in groups.items():
        for noise in (0.0, 0.1):
            for role in TABLE_SETS:
                row = _row(members, results, f"run/{{label}}/noise={noise:g}", role)
                if row is not None:
                    table.setdefault(name, {}).setdefault(f"noise={noise:g}", {})[role] = row
    out["table1"] = table
    # Table 1's learned rows under the authors' evaluation protocol (ε = 0.01).
    explored: dict[str, Any] = {}
    for name, members in groups.items():
        for role in TABLE_SETS:
            job = f"run/{{label}}/noise=0/epsilon={PAPER_EPSILON:g}"
            row = _row(members, results, job, role)
            if row is not None:
                explored.setdefault(name, {})[role] = row
    out["table1_epsilon"] = explored
    # The tie-break modes of the rule-based planners.
    ties: dict[str, Any] = {}
    for name, members in groups.items():
        if members[0].seed is not None:
            continue
        for mode in TIE_BREAKS:
            for noise in (0.0, 0.1):
                suffix = "" if mode == "uniform" else f"/tie-break={mode}"
                for role in TABLE_SETS:
                    row = _row(members, results, f"run/{{label}}/noise={noise:g}{suffix}", role)
                    if row is not None:
                        ties.setdefault(name, {}).setdefault(mode, {}).setdefault(
                            f"noise={noise:g}", {}
                        )[role] = row
    out["tie_break"] = ties
    # The noise sweep (test).
    sweep: dict[str, Any] = {}
    for name, members in groups.items():
        for noise in NOISE_SWEEP:
            row = _row(members, results, f"run/{{label}}/noise={noise:g}", "test")
            if row is not None:
                sweep.setdefault(name, {})[f"{noise:g}"] = row
    out["noise_sweep"] = sweep
    # Experiment 5: the ego's driver type.
    betas: dict[str, Any] = {}
    for name, members in groups.items():
        for beta in BETA_SWEEP:
            row = _row(members, results, "run/{label}/noise=0", f"beta={beta:g}")
            if row is not None:
                betas.setdefault(name, {})[f"{beta:g}"] = row
    out["driver_type"] = betas
    # Experiment 6: per intersection kind (test).
    per_kind: dict[str, Any] = {}
    for name, members in groups.items():
        for k, kind in enumerate(INTERSECTION_KINDS):
            first = results.get(f"run/{members[0].label}/noise=0")
            if first is None:
                continue
            test = first["block"] == first["blocks"].index("test")
            if not np.any(test & (first["intersection_kind"] == k)):
                continue  # no test episode at this kind of intersection
            row = _row(members, results, "run/{label}/noise=0", "test", kind=k)
            if row is not None:
                per_kind.setdefault(name, {})[kind] = row
    out["per_intersection"] = per_kind
    # Experiment 3: influence (fig. 5, under each protocol) and go against τ₁₁ (fig. 6);
    # appendix A.1 rewards.
    influence: dict[str, Any] = {}
    go_ttc: dict[str, Any] = {}
    rewards: dict[str, Any] = {}
    for name, members in groups.items():
        for protocol in INFLUENCE_PROTOCOLS:
            stack = influence_stack(members, results, protocol, sim.dt)
            if stack is not None:
                influence.setdefault(name, {})[protocol] = X.influence_entry(stack)
        ttc_rows, reward_in, reward_r, traced = [], [], [], []
        for p in members:
            r = results.get(f"run/{p.label}/noise=0")
            if r is None or "episode" not in r:
                continue
            traced.append(p.label)
            near = r["in_range"] > 0
            ttc_rows.append(X.go_by_ttc(r["tau11"][near], r["action"][near]))
            reward_in.append(r["in_range"])
            reward_r.append(r["reward"])
        if ttc_rows:
            go_ttc[name] = {
                **ttc_rows[0],
                "go_pct": mean_std_over_runs([t["go_pct"] for t in ttc_rows])[0],
                "steps": np.sum([t["steps"] for t in ttc_rows], axis=0).tolist(),
            }
            # The paper's box plot is of one seed (the first); beside it, all seeds pooled.
            rewards[name] = {
                "one seed": X.reward_by_agents(reward_in[0], reward_r[0]),
                "pooled": X.reward_by_agents(np.concatenate(reward_in), np.concatenate(reward_r)),
                "seed": traced[0],
                "runs": len(traced),
            }
    out["influence"] = influence
    out["go_by_ttc"] = go_ttc
    out["reward_by_agents"] = rewards
    # Experiment 4: agreement with the Oracle in highly interactive situations.
    agree: dict[str, Any] = {}
    typical: dict[str, Any] = {}
    frames: dict[str, NDArray[np.uint8]] = {}
    for model in MODELS:
        r = results.get(f"shadow/{model}")
        if r is None:
            continue
        per_seed = [X.agreement(r["tau10"], r["action"], row) for row in r["shadow_actions"]]
        mean, std = mean_std_over_runs([a["agree_pct"] for a in per_seed])
        intervals: list[list[float] | None] = []
        for below in per_seed[0]["threshold_s"]:
            num, den, kinds = agreement_sums(r, below)
            if (den.sum(axis=1) == 0).any():
                intervals.append(None)
                continue
            ci = bootstrap_ratio(num, den, kinds)
            intervals.append([ci.low, ci.high])
        agree[model] = {
            "threshold_s": per_seed[0]["threshold_s"],
            "agree_pct": mean,
            "agree_pct_std": std,
            "agree_pct_interval": intervals,
            "steps": per_seed[0]["steps"],
        }
        typical[model] = []
        for pick in r["illustrations"]:
            rows = r["episode"] == pick["episode"]
            typical[model].append(
                {
                    "role": pick["role"],
                    "episode": r["episode_ids"][pick["episode"]],
                    "t": r["t"][rows].tolist(),
                    "oracle": r["action"][rows].tolist(),
                    "model": r["shadow_actions"][0][rows].tolist(),
                    "tau10": [float(x) for x in r["tau10"][rows]],
                    "front_gap": [float(x) for x in r["front_gap"][rows]],
                    "frame_steps": list(pick["frame_steps"]),
                }
            )
        frames[model] = np.asarray(r["frames"], np.uint8)
    out["agreement"] = agree
    out["typical_episodes"] = typical
    out[FRAMES_KEY] = frames
    # Appendix B.1: the interaction settings.
    drawn = results.get("settings")
    out["interaction_settings"] = [] if drawn is None else list(drawn["settings"])
    out[SETTINGS_FRAMES_KEY] = None if drawn is None else np.asarray(drawn["frames"], np.uint8)
    return out
