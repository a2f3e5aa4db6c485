"""Compile the simulator's kernels once, ahead of first use: ``midas compile`` (``make setup``
runs it).

Numba compiles a kernel the first time it runs and keeps the machine code in its cache (the
user's cache directory, :func:`midas.io.use_user_numba_cache`); without this, the first
``gym.make`` + reset + step of a fresh install waits for every kernel it touches. Running each
kind of call once (one world and a batch large enough for the parallel drivers; the single- and
the multi-agent step; the observation from any vehicle; packed loads; the episode generators)
fills the cache, after which a new process loads the kernels instead of compiling them.
"""

from __future__ import annotations

import time

import numpy as np

from midas.envs.gym import NeighborhoodEnv, NeighborhoodVectorEnv
from midas.planners.oracle import Oracle
from midas.roads.resolve import builtin_map
from midas.scenarios.generic import GenericEpisodes
from midas.sim.config import SimConfig
from midas.sim.world import PARALLEL_MIN_WORLDS, World


def compile_kernels() -> float:
    """Run every kind of kernel call once; the seconds it took (compiling, or loading from the
    cache)."""
    start = time.perf_counter()
    env = NeighborhoodEnv()
    env.reset(seed=0)
    for action in (1, 0):
        env.step(action)
    vector = NeighborhoodVectorEnv(num_envs=PARALLEL_MIN_WORLDS)
    vector.reset(seed=0)
    for action in (1, 0):
        vector.step(np.full(PARALLEL_MIN_WORLDS, action))
    network, sim = builtin_map(), SimConfig()
    episodes = GenericEpisodes(network, sim)
    rng = np.random.default_rng(0)
    specs = [episodes.draw(rng, num_agents=4) for _ in range(PARALLEL_MIN_WORLDS + 1)]
    for worlds in (1, PARALLEL_MIN_WORLDS):
        world = World(network, sim, num_worlds=worlds)
        world.reset(specs[:worlds])
        world.step(Oracle().act(world))
        world.load_packed(np.zeros(1, np.int64), np.zeros(1, np.int64), world.pack(specs[-1:]))
        controlled = np.zeros((worlds, sim.max_agents), np.bool_)
        controlled[:, :2] = True
        world.step_vehicles(np.ones((worlds, sim.max_agents), np.int64), controlled)
        vehicles = np.tile(np.arange(2), (worlds, 1))
        obs = np.zeros((worlds, 2, sim.max_agents, sim.num_features), np.float32)
        mask = np.zeros((worlds, 2, sim.max_agents), np.bool_)
        world.observe_vehicles(vehicles, obs, mask)
    return time.perf_counter() - start
