"""``midas bench sim``: simulator throughput, with highway-env measured in the same run.

Every world is filled with 25 agents plus the ego, and every vehicle (the ego included) plans with
the Oracle each step, so the figure includes prediction, the TTC tables, planning, stepping and
the ego's observation. A world whose episode ends takes the next episode of a pre-drawn pool,
packed once (``World.pack``) and reloaded in one compiled call per step as ``midas eval`` does
(the reload is timed too). Agent-steps count the vehicles present at each step.

The Gymnasium vector env at the widest batch plays the same pool (:func:`measure_vector_env`);
``vector_env.share_of_world`` is its env-steps/s over the raw world's world-steps/s at that batch
size, in the same run; ``sb3_vec_env`` the same for SB3's ``VecEnv`` (None without SB3). With
``multi_agent``, the PettingZoo env is measured too, every vehicle an agent of the caller's
(:func:`measure_multi_agent_env`).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from midas.bench.highway import measure_highway_intersection
from midas.errors import ConfigError
from midas.planners.oracle import Oracle
from midas.roads.resolve import builtin_map
from midas.scenarios.generic import GenericEpisodes
from midas.sim.config import SimConfig
from midas.sim.spec import EpisodeSpec
from midas.sim.world import PARALLEL_MIN_WORLDS, World


def _episode_pool(size: int, seed: int) -> list[EpisodeSpec]:
    net = builtin_map()
    gen = GenericEpisodes(net)
    rng = np.random.default_rng(seed)
    return [gen.draw(rng, num_agents=25) for _ in range(size)]


def measure_world(
    num_worlds: int, pool: list[EpisodeSpec], seconds: float, observe: bool = True
) -> dict[str, float]:
    """Step ``num_worlds`` worlds with Oracle traffic and an Oracle ego for ``seconds``."""
    net = builtin_map()
    config = SimConfig()
    world = World(net, config, num_worlds=num_worlds)
    cursor = 0

    def next_spec() -> EpisodeSpec:
        nonlocal cursor
        spec = pool[cursor % len(pool)]
        cursor += 1
        return spec

    world.reset([next_spec() for _ in range(num_worlds)])
    pack = world.pack(pool, validate=False)
    oracle = Oracle()
    st = world.state
    # Warm-up: the first calls compile or load the kernels, the reload's serial and parallel
    # drivers included (a batch of 8 or more worlds takes the parallel one).
    for count in sorted({1, min(num_worlds, PARALLEL_MIN_WORLDS)}):
        world.load_packed(np.arange(count), np.arange(count) % len(pool), pack)
    for _ in range(3):
        world.step(oracle.act(world), observe=observe)
    agent_steps = 0
    world_steps = 0
    steps = 0
    start = time.perf_counter()
    elapsed = 0.0
    while elapsed < seconds or steps < 10:
        running = st.outcome == 0
        agent_steps += int(st.active[running].sum())
        world_steps += int(running.sum())
        world.step(oracle.act(world), observe=observe)
        steps += 1
        finished = np.flatnonzero(st.outcome != 0)
        world.load_packed(finished, (cursor + np.arange(finished.size)) % len(pool), pack)
        cursor += finished.size
        elapsed = time.perf_counter() - start
    return {
        "worlds": num_worlds,
        "agents": config.max_agents,
        "steps": steps,
        "wall_s": elapsed,
        "agent_steps_per_s": agent_steps / elapsed,
        "world_steps_per_s": world_steps / elapsed,
        "vehicle_seconds_per_s": agent_steps * config.dt / elapsed,
    }


def measure_gym_env(pool: list[EpisodeSpec], seconds: float) -> dict[str, float]:
    """Steps per second of one ``NeighborhoodEnv`` with the Oracle choosing the ego's action.

    Resets start episodes of the pool (``options={"episode": ...}``) and are timed too.
    """
    from midas.envs.gym import NeighborhoodEnv

    env = NeighborhoodEnv()
    oracle = Oracle()
    cursor = 0
    env.reset(seed=0, options={"episode": pool[0]})
    for _ in range(3):
        env.step(int(oracle.act(env.world)[0]))
    steps = 0
    vehicles = 0
    start = time.perf_counter()
    elapsed = 0.0
    done = True
    while elapsed < seconds or steps < 10:
        if done:
            cursor += 1
            env.reset(options={"episode": pool[cursor % len(pool)]})
        vehicles += int(env.world.state.active[0].sum())
        _, _, terminated, truncated, _ = env.step(int(oracle.act(env.world)[0]))
        done = terminated or truncated
        steps += 1
        elapsed = time.perf_counter() - start
    env.close()
    return {
        "env_steps_per_s": steps / elapsed,
        "steps": steps,
        "wall_s": elapsed,
        "vehicle_seconds_per_s": vehicles * env.sim_config.dt / elapsed,
    }


def measure_vector_env(num_envs: int, pool: list[EpisodeSpec], seconds: float) -> dict[str, float]:
    """Env-steps per second of ``NeighborhoodVectorEnv`` of ``num_envs`` sub-envs playing the
    pool's episodes (its batched resets), the Oracle choosing every ego's action; the same work
    as :func:`measure_world` at that batch size, through the Gymnasium vector API (its
    observations, rewards, flags and infos, and the autoresets)."""
    from midas.envs.gym import NeighborhoodVectorEnv

    venv = NeighborhoodVectorEnv(num_envs=num_envs, episodes=pool)
    oracle = Oracle()
    venv.reset(seed=0)
    for _ in range(3):
        venv.step(oracle.act(venv.world).astype(np.int64))
    env_steps = 0
    steps = 0
    start = time.perf_counter()
    elapsed = 0.0
    while elapsed < seconds or steps < 10:
        env_steps += int((venv.world.state.outcome == 0).sum())
        venv.step(oracle.act(venv.world).astype(np.int64))
        steps += 1
        elapsed = time.perf_counter() - start
    return {
        "envs": num_envs,
        "env_steps_per_s": env_steps / elapsed,
        "steps": steps,
        "wall_s": elapsed,
    }


def measure_sb3_vec_env(
    num_envs: int, pool: list[EpisodeSpec], seconds: float
) -> dict[str, float] | None:
    """:func:`measure_vector_env` through SB3's ``VecEnv`` (:mod:`midas.envs.sb3`: SB3's
    same-step autoreset, per-env info dicts); None where Stable-Baselines3 is not installed."""
    try:
        from midas.envs.sb3 import NeighborhoodSB3VecEnv
    except ImportError:
        return None
    venv = NeighborhoodSB3VecEnv(num_envs=num_envs, episodes=pool)
    oracle = Oracle()
    venv.seed(0)
    venv.reset()
    for _ in range(3):
        venv.step(oracle.act(venv.world).astype(np.int64))
    steps = 0
    start = time.perf_counter()
    elapsed = 0.0
    while elapsed < seconds or steps < 10:
        venv.step(oracle.act(venv.world).astype(np.int64))
        steps += 1
        elapsed = time.perf_counter() - start
    # Every sub-env runs in every step (the autoreset is in the same step).
    return {
        "envs": num_envs,
        "env_steps_per_s": steps * num_envs / elapsed,
        "steps": steps,
        "wall_s": elapsed,
    }


def measure_multi_agent_env(pool: list[EpisodeSpec], seconds: float) -> dict[str, float]:
    """Agent-steps per second of one ``NeighborhoodParallelEnv`` with every vehicle external.

    Every vehicle of the pool's episodes (the ego and 25 agents) is an agent of the env, and each
    agent's action is the Oracle's decision for it, read from the world: the figure is the env's
    own cost (the multi-agent step, one observation per agent, the PettingZoo dicts), not a
    policy's. Resets start the pool's episodes in turn and are timed too. Agent-steps count the
    agents acting at each step.

    Raises:
        ConfigError: PettingZoo is not installed.
    """
    try:
        from midas.envs.multi import NeighborhoodParallelEnv
    except ImportError:
        raise ConfigError(
            "the multi-agent benchmark needs PettingZoo: pip install 'midas[multi]'"
        ) from None

    env = NeighborhoodParallelEnv(controlled="all")
    stop = env.world.state.oracle_stop[0]
    slot = {agent: env.vehicle_of(agent) for agent in env.possible_agents}

    def oracle_actions() -> dict[str, int]:
        return {agent: int(not stop[slot[agent]]) for agent in env.agents}

    env.reset(seed=0, options={"episode": pool[0]})
    for _ in range(3):  # warm-up: first calls compile or load the kernels
        env.step(oracle_actions())
    cursor = 0
    steps = 0
    agent_steps = 0
    start = time.perf_counter()
    elapsed = 0.0
    while elapsed < seconds or steps < 10:
        if not env.agents:
            cursor += 1
            env.reset(options={"episode": pool[cursor % len(pool)]})
        agent_steps += len(env.agents)
        env.step(oracle_actions())
        steps += 1
        elapsed = time.perf_counter() - start
    env.close()
    return {
        "agents": env.sim_config.max_agents,
        "steps": steps,
        "wall_s": elapsed,
        "agent_steps_per_s": agent_steps / elapsed,
        "env_steps_per_s": steps / elapsed,
        "agents_per_step": agent_steps / steps,
    }


def run_sim_benchmark(
    worlds: tuple[int, ...] = (1, 64, 256),
    seconds: float = 3.0,
    pool_size: int = 64,
    seed: int = 0,
    peer_seconds: float = 10.0,
    multi_agent: bool = False,
) -> dict[str, Any]:
    """The full benchmark as one JSON-ready dict (see the module docstring)."""
    pool = _episode_pool(pool_size, seed)
    results = [measure_world(b, pool, seconds) for b in worlds]
    gym_env = measure_gym_env(pool, seconds)
    widest = max(worlds)
    vector_env = measure_vector_env(widest, pool, seconds)
    raw = next(r for r in results if r["worlds"] == widest)
    vector_env["share_of_world"] = vector_env["env_steps_per_s"] / raw["world_steps_per_s"]
    sb3_vec_env = measure_sb3_vec_env(widest, pool, seconds)
    if sb3_vec_env is not None:
        sb3_vec_env["share_of_world"] = sb3_vec_env["env_steps_per_s"] / raw["world_steps_per_s"]
    multi_agent_env = measure_multi_agent_env(pool, seconds) if multi_agent else None
    peer = measure_highway_intersection(seconds=peer_seconds, seed=seed)
    out: dict[str, Any] = {
        "results": results,
        "gym_env": gym_env,
        "vector_env": vector_env,
        "sb3_vec_env": sb3_vec_env,
        "highway_env": peer,
    }
    if multi_agent_env is not None:
        out["multi_agent_env"] = multi_agent_env
    if peer is not None:
        best = max(r["vehicle_seconds_per_s"] for r in results)
        out["speedup_vs_highway_env"] = {
            "batched": best / peer["vehicle_seconds_per_s"],
            "gym_env": gym_env["vehicle_seconds_per_s"] / peer["vehicle_seconds_per_s"],
        }
    return out
