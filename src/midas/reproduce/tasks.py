"""The job functions of ``midas reproduce``: each takes a JSON config, returns a dict (JSON values
and NumPy arrays), and runs in a worker of :func:`midas.reproduce.jobs.run_jobs`.

Common config fields: ``map`` (a built-in map's name or a map file, or None for the built-in
neighborhood), ``datasets_dir`` and ``tie_break`` (:data:`midas.names.TIE_BREAKS`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from midas.errors import ConfigError, MidasError
from midas.evaluate.evaluation import trial_seed
from midas.evaluate.trace import StepTrace, trace
from midas.names import DEFAULT_DATASETS_DIR, INTERSECTION_KINDS
from midas.reproduce.policies import named_planner
from midas.roads.network import RoadNetwork
from midas.scenarios.datasets import EPISODE_KINDS, with_tie_break
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec

#: ``shift`` of an episode that is not an influence episode.
NO_SHIFT = -(10**6)


def _network(config: dict[str, Any]) -> RoadNetwork:
    from midas.roads.resolve import resolve_map

    return resolve_map(config.get("map"))


def load_block_dataset(
    spec: str, network: RoadNetwork, datasets_dir: str, sim: SimConfig
) -> list[Any]:
    """The episodes of a data set of the suite named ``NAME`` or ``NAME:KIND`` (only its
    episodes of that kind, :data:`midas.scenarios.datasets.EPISODE_KINDS`), in order."""
    from midas.scenarios.suite import load_suite_dataset

    name, _, kind = spec.partition(":")
    if kind and kind not in EPISODE_KINDS:
        raise ConfigError(
            f"data set {spec!r}: unknown episode kind {kind!r} (one of {', '.join(EPISODE_KINDS)})"
        )
    episodes = list(load_suite_dataset(name, network, datasets_dir, sim).episodes)
    return [ep for ep in episodes if ep.kind == kind] if kind else episodes


@dataclasses.dataclass
class _Episodes:
    """The episodes of a run task, with per-episode labels."""

    specs: list[EpisodeSpec] = dataclasses.field(default_factory=list)
    block: list[int] = dataclasses.field(default_factory=list)
    trial: list[int] = dataclasses.field(default_factory=list)
    kind: list[int] = dataclasses.field(default_factory=list)
    intersection_kind: list[int] = dataclasses.field(default_factory=list)
    shift: list[int] = dataclasses.field(default_factory=list)
    opens_t: list[int] = dataclasses.field(default_factory=list)
    site_s: list[float] = dataclasses.field(default_factory=list)


@dataclasses.dataclass(frozen=True)
class _Listed:
    """An episode of a block, before trials: an influence episode carries the bounds of its
    interaction window (the step it opens at the latest, the site point's arc length along the
    ego's route; NaN elsewhere)."""

    spec: EpisodeSpec
    kind: str
    intersection_kind: str
    shift: int = NO_SHIFT
    opens_t: int = 0
    site_s: float = float("nan")


def _block_episodes(
    block: dict[str, Any],
    network: RoadNetwork,
    sim: SimConfig,
    datasets_dir: str,
) -> list[_Listed]:
    """The episodes of one block, before trials."""
    if block.get("influence") is not None:
        from midas.scenarios.influence import INFLUENCE_SHIFTS, influence_episodes
        from midas.scenarios.interaction import InteractionEpisodes

        rng = np.random.default_rng(int(block["influence"]))
        shifts = tuple(block.get("shifts", INFLUENCE_SHIFTS))
        return [
            _Listed(
                ep.spec,
                "interaction",
                ep.intersection_kind,
                ep.shift,
                max(0, ep.ego_arrival - sim.horizon_steps),
                ep.ego_site_s,
            )
            for ep in influence_episodes(InteractionEpisodes(network, sim), rng, shifts)
        ]
    beta = block.get("ego_beta")
    out = []
    for ep in load_block_dataset(block["dataset"], network, datasets_dir, sim):
        spec = ep.spec
        if beta is not None:
            spec = dataclasses.replace(spec, ego=dataclasses.replace(spec.ego, beta=float(beta)))
        out.append(_Listed(spec, ep.kind, ep.intersection_kind))
    return out


def run_task(config: dict[str, Any]) -> dict[str, Any]:
    """``planner`` as the ego of every episode of ``blocks``, ``trials`` times, under action noise
    ``action_noise`` on the other agents, in one batched rollout (the ego exploring with
    probability ``epsilon``, default 0: greedy).

    A block is a data set of the suite (``{"name", "dataset"}``, the data set ``NAME`` or
    ``NAME:KIND`` as :func:`load_block_dataset` reads it, optionally ``ego_beta``: the
    ego's driver type fixed) or the influence episodes (``{"name", "influence": SEED}``,
    optionally ``shifts``); either may have ``trials`` of its own. Trial t of an episode draws its in-episode randomness from ``trial_seed(seed, t)``, as
    :func:`midas.evaluate.evaluate` does.

    Returns per episode (trial-major within each block, blocks in order): ``block``, ``trial``,
    ``outcome``, ``length``, ``go_steps``, ``kind`` (index into :data:`EPISODE_KINDS`),
    ``intersection_kind`` (into :data:`midas.names.INTERSECTION_KINDS`), ``shift``,
    ``window_length`` and ``window_go_steps`` (experiment 3's interaction window; 0 outside
    influence blocks); and per
    step of trial 0 of the block named ``trace_block`` (if any): ``episode`` (index into the
    per-episode arrays), ``action``, ``tau10``, ``tau11``, ``in_range`` and ``reward``.
    """
    network = _network(config)
    sim = dataclasses.replace(SimConfig(), action_noise=float(config.get("action_noise", 0.0)))
    mode = config.get("tie_break", "uniform")
    trials = int(config.get("trials", 1))
    blocks: Sequence[dict[str, Any]] = config["blocks"]
    names = [b["name"] for b in blocks]
    if len(set(names)) != len(names):
        raise ConfigError(f"block names must be unique, got {names}")
    episodes = _Episodes()
    for b, block in enumerate(blocks):
        listed = _block_episodes(
            block, network, sim, config.get("datasets_dir", DEFAULT_DATASETS_DIR)
        )
        for t in range(int(block.get("trials", trials))):
            for ep in listed:
                spec = with_tie_break(ep.spec, mode)
                episodes.specs.append(dataclasses.replace(spec, seed=trial_seed(spec.seed, t)))
                episodes.block.append(b)
                episodes.trial.append(t)
                episodes.kind.append(EPISODE_KINDS.index(ep.kind))
                episodes.intersection_kind.append(INTERSECTION_KINDS.index(ep.intersection_kind))
                episodes.shift.append(ep.shift)
                episodes.opens_t.append(ep.opens_t)
                episodes.site_s.append(ep.site_s)
    tr = trace(
        network,
        sim,
        named_planner(config["planner"], sim),
        episodes.specs,
        num_worlds=int(config.get("num_worlds", 2048)),
        epsilon=float(config.get("epsilon", 0.0)),
    )
    out: dict[str, Any] = {
        "blocks": names,
        "block": np.array(episodes.block, np.int16),
        "trial": np.array(episodes.trial, np.int16),
        "kind": np.array(episodes.kind, np.int8),
        "intersection_kind": np.array(episodes.intersection_kind, np.int8),
        "shift": np.array(episodes.shift, np.int64),
        **_per_episode(tr, len(episodes.specs)),
        **_windows(tr, episodes),
    }
    traced = config.get("trace_block")
    if traced is not None:
        keep = np.flatnonzero((out["block"] == names.index(traced)) & (out["trial"] == 0))
        out.update(_steps_of(tr, keep))
    return out


def _per_episode(tr: StepTrace, count: int) -> dict[str, Any]:
    return {
        "outcome": tr.outcome.astype(np.int8),
        "length": np.bincount(tr.episode, minlength=count).astype(np.int64),
        "go_steps": np.bincount(tr.episode, weights=tr.action == 1, minlength=count).astype(
            np.int64
        ),
    }


def _windows(tr: StepTrace, episodes: _Episodes) -> dict[str, Any]:
    """Per episode, the steps of its interaction window and those of them at which the ego
    went (:func:`midas.reproduce.experiments.interaction_window`; 0 outside influence blocks)."""
    from midas.reproduce.experiments import interaction_window

    count = len(episodes.specs)
    site = np.asarray(episodes.site_s, np.float64)
    influence = np.isfinite(site)
    if not influence.any():
        zeros = np.zeros(count, np.int64)
        return {"window_length": zeros, "window_go_steps": zeros.copy()}
    rows = influence[tr.episode]
    window = np.zeros(tr.episode.size, np.bool_)
    window[rows] = interaction_window(
        tr.episode[rows],
        tr.t[rows],
        tr.in_range[rows],
        tr.ego_s[rows],
        episodes.opens_t,
        np.nan_to_num(site, nan=-np.inf),
    )
    return {
        "window_length": np.bincount(tr.episode, weights=window, minlength=count).astype(np.int64),
        "window_go_steps": np.bincount(
            tr.episode, weights=window & (tr.action == 1), minlength=count
        ).astype(np.int64),
    }


def _steps_of(tr: StepTrace, episodes: np.ndarray) -> dict[str, Any]:
    rows = np.isin(tr.episode, episodes)
    return {
        "episode": tr.episode[rows].astype(np.int32),
        "action": tr.action[rows],
        "tau10": tr.tau10[rows].astype(np.float32),
        "tau11": tr.tau11[rows].astype(np.float32),
        "in_range": tr.in_range[rows].astype(np.int16),
        "reward": tr.reward[rows].astype(np.float32),
    }


def shadow_task(config: dict[str, Any]) -> dict[str, Any]:
    """Experiment 4: ``driver`` (the Oracle) drives every episode of ``dataset`` (trial 0); each
    of ``shadows`` (planner names) records what it would have done at every step.

    Returns per step: ``episode``, ``t``, ``action`` (the driver's), ``shadow_actions`` (one row
    per shadow), ``tau10``, ``front_gap``; per episode: ``episode_ids``, ``episode_kinds``,
    ``left_turn``, ``outcome``; and the typical episodes of the first shadow
    (:func:`midas.reproduce.experiments.illustrative_episodes`): ``illustrations`` (role,
    episode index, the steps drawn) and ``frames`` ((K, F, H, W, 3) uint8: F frames of each of
    the K illustrations, the ego's view, replayed with the driver).
    """
    from midas.reproduce import experiments as X

    network, sim = _network(config), SimConfig()
    listed = load_block_dataset(
        config["dataset"], network, config.get("datasets_dir", DEFAULT_DATASETS_DIR), sim
    )
    mode = config.get("tie_break", "uniform")
    specs = [
        dataclasses.replace(with_tie_break(ep.spec, mode), seed=trial_seed(ep.spec.seed, 0))
        for ep in listed
    ]
    shadows = [named_planner(name, sim) for name in config["shadows"]]
    driver = named_planner(config["driver"], sim)
    tr = trace(network, sim, driver, specs, shadows, num_worlds=2048)
    kinds = [ep.kind for ep in listed]
    left_turn = [_turns_left_at_t_intersection(network, spec.ego.route) for spec in specs]
    picks = X.illustrative_episodes(
        tr.episode,
        tr.tau10,
        tr.front_gap,
        tr.action,
        tr.shadow_actions[0],
        kinds,
        left_turn,
        sim.observation_range,
    )
    illustrations: list[dict[str, Any]] = []
    frames = []
    for role in X.ILLUSTRATIONS:
        e = picks[role]
        if e is None:
            continue
        rows = tr.episode == e
        steps = X.illustration_steps(
            tr.t[rows], tr.tau10[rows], tr.action[rows], tr.shadow_actions[0][rows]
        )
        frames.append(_replay_frames(network, sim, driver, specs[e], tr.action[rows], steps))
        illustrations.append({"role": role, "episode": int(e), "frame_steps": steps})
    return {
        "episode": tr.episode.astype(np.int32),
        "t": tr.t.astype(np.int16),
        "action": tr.action,
        "shadow_actions": tr.shadow_actions,
        "tau10": tr.tau10.astype(np.float32),
        "front_gap": tr.front_gap.astype(np.float32),
        "outcome": tr.outcome,
        "episode_ids": [ep.id for ep in listed],
        "episode_kinds": kinds,
        "left_turn": left_turn,
        "illustrations": illustrations,
        "frames": np.stack(frames) if frames else np.zeros((0, 0, 0, 0, 3), np.uint8),
    }


def settings_task(config: dict[str, Any]) -> dict[str, Any]:
    """Appendix B.1: one episode of each interaction setting of ``dataset`` (the first without
    add-on agents, at a T-intersection where there is one), drawn in the ego's view at its start
    and at the step where the ego, always going, comes closest to another vehicle (where they
    meet).

    Returns: ``settings`` (each: ``setting``, ``episode`` id, ``frame_steps``) and ``frames``
    ((K, 2, H, W, 3) uint8).
    """
    from midas.sim.world import World
    from midas.viz.render import Renderer

    network, sim = _network(config), SimConfig()
    listed = load_block_dataset(
        config["dataset"], network, config.get("datasets_dir", DEFAULT_DATASETS_DIR), sim
    )
    renderer = Renderer(network, sim, size_px=ILLUSTRATION_FRAME_PX, view="ego")
    settings: list[dict[str, Any]] = []
    frames = []
    for setting in (1, 2, 3):
        found = [ep for ep in listed if ep.setting == setting and not ep.addon]
        if not found:
            continue
        ep = next((e for e in found if e.intersection_kind == "t-intersection"), found[0])
        spec = dataclasses.replace(ep.spec, seed=trial_seed(ep.spec.seed, 0))
        meeting = _closest_approach(network, sim, spec)
        world = World(network, sim, num_worlds=1)
        world.reset([spec])
        images = [renderer.frame(world)]
        for _ in range(meeting):
            world.step(np.ones(1, np.int64), observe=False)
        images.append(renderer.frame(world))
        settings.append({"setting": setting, "episode": ep.id, "frame_steps": [0, meeting]})
        frames.append(np.stack(images))
    return {
        "settings": settings,
        "frames": np.stack(frames) if frames else np.zeros((0, 0, 0, 0, 3), np.uint8),
    }


def _closest_approach(network: RoadNetwork, sim: SimConfig, spec: EpisodeSpec) -> int:
    """The step, before the episode ends, at which the ego (always going) is closest to another
    vehicle (centre to centre)."""
    from midas.sim import kernels as K
    from midas.sim.world import World

    world = World(network, sim, num_worlds=1)
    world.reset([spec])
    st = world.state
    best, best_t = np.inf, 0
    while st.outcome[0] == K.RUNNING:
        xy = st.horizon[0, :, 0, :2]
        others = st.active[0].copy()
        others[0] = False
        if others.any():
            gap = float(np.min(np.linalg.norm(xy[others] - xy[0], axis=1)))
            if gap < best:
                best, best_t = gap, int(st.t[0])
        world.step(np.ones(1, np.int64), observe=False)
    return best_t


#: Side of an illustration's frames, pixels (the ego's view, :data:`midas.viz.render.EGO_VIEW_M`).
ILLUSTRATION_FRAME_PX = 320


def _turns_left_at_t_intersection(network: RoadNetwork, route: Sequence[str]) -> bool:
    """Whether a route takes a left-turning lane inside a T-intersection."""
    inside = {
        lane
        for inter in network.intersections
        if inter.kind == "t-intersection"
        for lane in inter.lanes
    }
    return any(lane in inside and network.lane(lane).turn == "left" for lane in route)


def _replay_frames(
    network: RoadNetwork,
    sim: SimConfig,
    driver: Any,
    spec: EpisodeSpec,
    actions: np.ndarray,
    steps: Sequence[int],
) -> np.ndarray:
    """Drive ``spec`` alone with ``driver`` again and render the ego's view before the action
    of each of ``steps`` (steps of the traced episode): (len(steps), H, W, 3) uint8.

    Raises:
        MidasError: if the replay's actions differ from the traced ``actions`` (the episode would
            not be the one traced).
    """
    from midas.sim import kernels as K
    from midas.sim.world import World
    from midas.viz.render import Renderer

    world = World(network, sim, num_worlds=1)
    world.reset([spec], validate=False)
    renderer = Renderer(network, sim, size_px=ILLUSTRATION_FRAME_PX, view="ego")
    wanted = set(steps)
    images: dict[int, np.ndarray] = {}
    observe = bool(getattr(driver, "needs_observation", False))
    for t, traced in enumerate(actions):
        if t in wanted:
            images[t] = renderer.frame(world)
        action = np.asarray(driver.act(world), np.int64)
        if int(action[0]) != int(traced) or world.state.outcome[0] != K.RUNNING:
            raise MidasError(f"replaying an illustration diverged from its trace at step {t}")
        world.step(action, observe=observe)
    return np.stack([images[t] for t in steps])


def train_task(config: dict[str, Any]) -> dict[str, Any]:
    """Train ``model`` with ``preset`` and ``seed`` into ``out``/``name`` (resuming a run that
    was stopped); returns the run directory and its best checkpoint's SHA-256."""
    import hashlib
    from pathlib import Path

    from midas.learn.acting import TrainingSets
    from midas.learn.config import preset
    from midas.learn.trainer import Trainer

    overrides = dict(config.get("overrides", {}))
    train_config = preset(config["preset"], config["model"], seed=int(config["seed"]), **overrides)
    run_dir = Path(config["out"]) / config["name"]
    if (run_dir / "run.json").is_file() and (run_dir / "best.pt").is_file():
        pass  # finished before the cache entry was written
    else:
        resume = (run_dir / "last.pt").is_file()
        trainer = Trainer(
            train_config,
            run_dir,
            TrainingSets.load(config.get("datasets_dir", DEFAULT_DATASETS_DIR)),
            progress=False,
            tensorboard=False,
            resume=resume,
        )
        trainer.train()
    best = run_dir / "best.pt"
    return {"run_dir": str(run_dir), "best_sha256": hashlib.sha256(best.read_bytes()).hexdigest()}
