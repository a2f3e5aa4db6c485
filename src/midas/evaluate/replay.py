"""Replays of episodes for the HTML viewer (:mod:`midas.viz.html`).

The episodes are traced with their whole scene (:func:`midas.evaluate.trace.trace` with
``scenes=True``), each as it would run alone; :func:`dataset_replays` runs a data set's episodes
exactly as :func:`midas.evaluate.evaluate` runs them in a given trial (the same seeds, action
noise, driver type and exploration), so a replay shows what the evaluation scored.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from midas.errors import ConfigError
from midas.evaluate.evaluation import EvalOptions, eval_config, trial_specs
from midas.evaluate.trace import SCENE_HYPOTHESES, StepTrace, trace
from midas.planners.base import Planner
from midas.roads.network import RoadNetwork
from midas.scenarios.datasets import Dataset
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import OUTCOMES
from midas.viz.html import TTC_HYPOTHESES, Replay

#: Worlds stepped at once while tracing replays (a replay's results do not depend on it).
REPLAY_WORLDS = 32

if SCENE_HYPOTHESES != TTC_HYPOTHESES:  # pragma: no cover - a mismatch is a programming error
    raise ImportError("the trace's scene and the viewer disagree on the TTC hypotheses")


def _replay_of(
    tr: StepTrace, e: int, spec: EpisodeSpec, title: str, info: Sequence[tuple[str, str]]
) -> Replay:
    scene = tr.scene
    if scene is None:
        raise ValueError("the trace holds no scenes (trace(..., scenes=True))")
    rows = np.flatnonzero(tr.episode == e)
    outcome = OUTCOMES[int(tr.outcome[e])]
    return Replay(
        title=title,
        info=(
            *info,
            ("outcome", outcome),
            ("steps", f"{len(rows)}"),
        ),
        outcome=outcome,
        poses=np.concatenate([scene.poses[rows], scene.final_poses[e][None]]),
        active=np.concatenate([scene.active[rows], scene.final_active[e][None]]),
        agent_id=scene.agent_id[e],
        executed=scene.executed[rows],
        ego_action=tr.action[rows],
        reward=tr.reward[rows],
        ttc=scene.ttc[rows],
        near=scene.near[rows],
        q_values=None if scene.q_values is None else scene.q_values[rows],
        ego_route=spec.ego.route,
        ego_start_s=spec.ego.start_s,
    )


def episode_replays(
    network: RoadNetwork,
    config: SimConfig,
    planner: Planner,
    specs: Sequence[EpisodeSpec],
    titles: Sequence[str],
    infos: Sequence[Sequence[tuple[str, str]]],
    *,
    epsilon: float = 0.0,
) -> list[Replay]:
    """Run ``planner`` as the ego of each episode and return each as a :class:`Replay` with the
    given title and facts (to which its outcome and length are added)."""
    if not len(specs) == len(titles) == len(infos):
        raise ConfigError(
            f"one title and one info per episode: {len(specs)} episodes, {len(titles)} titles, "
            f"{len(infos)} infos"
        )
    tr = trace(
        network, config, planner, specs, num_worlds=REPLAY_WORLDS, epsilon=epsilon, scenes=True
    )
    return [
        _replay_of(tr, e, spec, title, info)
        for e, (spec, title, info) in enumerate(zip(specs, titles, infos, strict=True))
    ]


def select_episodes(
    dataset: Dataset, episodes: Sequence[str] | None = None, count: int | None = None
) -> list[int]:
    """Positions in ``dataset`` of the episodes to replay: ``episodes`` names them, each by its
    position (0-based) or its id; ``count`` takes the first ``count``; neither: the first.

    Raises:
        ConfigError: for both given, an unknown id, a position out of range, a repeated
            episode, or a count outside [1, len(dataset)].
    """
    n = len(dataset)
    if episodes is not None and count is not None:
        raise ConfigError("name the episodes to replay or give a count, not both")
    if count is not None:
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= n:
            raise ConfigError(
                f"replay count must be an integer in [1, {n}] (data set {dataset.name!r} has "
                f"{n} episodes), got {count!r}"
            )
        return list(range(count))
    if episodes is None:
        return [0]
    if not episodes:
        raise ConfigError("no episodes named to replay")
    by_id = {ep.id: k for k, ep in enumerate(dataset.episodes)}
    chosen: list[int] = []
    for name in episodes:
        name = name.strip()
        if name in by_id:
            k = by_id[name]
        elif name.isdigit():
            k = int(name)
            if k >= n:
                raise ConfigError(
                    f"episode {k} is out of range: data set {dataset.name!r} has {n} episodes "
                    f"(positions 0–{n - 1})"
                )
        else:
            examples = ", ".join(ep.id for ep in dataset.episodes[:3])
            raise ConfigError(
                f"no episode {name!r} in data set {dataset.name!r}: name episodes by position "
                f"(0–{n - 1}) or id (e.g. {examples})"
            )
        if k in chosen:
            raise ConfigError(f"episode {name!r} named twice")
        chosen.append(k)
    return chosen


def dataset_replays(
    network: RoadNetwork,
    sim: SimConfig,
    planner: Planner,
    dataset: Dataset,
    indices: Sequence[int],
    options: EvalOptions | None = None,
    trial: int = 0,
) -> list[Replay]:
    """Replays of the episodes at ``indices`` of ``dataset`` in trial ``trial`` of an evaluation
    with ``options`` (:func:`midas.evaluate.evaluate`): the same episodes step for step.

    Raises:
        ConfigError: if an index or the trial is out of range.
    """
    options = options if options is not None else EvalOptions()
    if isinstance(trial, bool) or not isinstance(trial, int) or not 0 <= trial < options.trials:
        raise ConfigError(
            f"replay trial must be an integer in [0, {options.trials}) (the evaluation's "
            f"trials), got {trial!r}"
        )
    n = len(dataset)
    bad = [k for k in indices if not 0 <= k < n]
    if bad or not indices:
        raise ConfigError(f"episode positions must lie in [0, {n}), got {list(indices)}")
    subset = dataset.subset(dataset.name, list(indices))
    specs = trial_specs(subset, options, trial)
    config = eval_config(sim, options)
    hash12 = dataset.content_hash()[:12]
    titles, infos = [], []
    for k, ep, spec in zip(indices, subset.episodes, specs, strict=True):
        titles.append(f"{planner.name} · {dataset.name} · {ep.id}")
        facts = [
            ("planner", planner.name),
            ("data set", f"{dataset.name} ({hash12})"),
            ("episode", f"{ep.id} (#{k})"),
            ("kind", ep.kind),
            ("intersection", f"{ep.intersection} ({ep.intersection_kind})"),
            ("trial", f"{trial} (of 0–{options.trials - 1})"),
            ("agents", f"{len(ep.spec.agents)}"),
            ("ego β", f"{spec.ego.beta:.3f}"),
            ("action noise", f"{options.action_noise:g}"),
        ]
        if options.epsilon > 0:
            facts.append(("exploration ε", f"{options.epsilon:g}"))
        infos.append(facts)
    return episode_replays(network, config, planner, specs, titles, infos, epsilon=options.epsilon)


def generic_replay(
    network: RoadNetwork, config: SimConfig, planner: Planner, spec: EpisodeSpec, seed: int
) -> Replay:
    """The replay of one generic episode (``midas render --format html``), drawn from ``seed``."""
    title = f"{planner.name} · generic episode (seed {seed})"
    info = [
        ("planner", planner.name),
        ("episode", f"generic, seed {seed}"),
        ("agents", f"{len(spec.agents)}"),
        ("ego β", f"{spec.ego.beta:.3f}"),
        ("action noise", f"{config.action_noise:g}"),
    ]
    return episode_replays(network, config, planner, [spec], [title], [info])[0]
