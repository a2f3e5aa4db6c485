"""Throughput of the peer simulator highway-env, measured in the same run as ours.

highway-env is an optional extra (``pip install midas[peers]``): every function here imports it
lazily, so the package imports without it and the benchmark reports the peer as unavailable.
"""

from __future__ import annotations

import time
import warnings
from types import ModuleType
from typing import Any

from midas.errors import ConfigError

_ENV_ID = "intersection-v0"
_MIN_STEPS = 20


def _import_highway_env() -> ModuleType | None:
    """Imports highway_env, which registers its envs with gymnasium, or returns None if absent."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            import highway_env
        except ImportError:
            return None
    module: ModuleType = highway_env
    return module


def highway_env_available() -> bool:
    """Whether highway-env can be imported, so that `measure_highway_intersection` will run."""
    return _import_highway_env() is not None


def measure_highway_intersection(seconds: float = 10.0, seed: int = 0) -> dict[str, Any] | None:
    """Steps highway-env's ``intersection-v0`` with a fixed IDLE action and times it.

    The env is built with its default config and no rendering. The ego always plays IDLE (keep
    the current target speed); episodes that terminate or truncate are reset in the timed loop,
    with seed ``seed + episode index``, so the figure includes the resets an RL user pays for.
    Building the env and its first reset are not timed. The loop runs for at least ``seconds``
    of wall-clock time and at least 20 env steps.

    One ``env.step`` runs ``simulation_frequency // policy_frequency`` physics substeps of
    ``1 / simulation_frequency`` s each (15 × 1/15 s = 1 s with the defaults), plus one
    Kinematics observation, reward and termination check.

    Args:
        seconds: Minimum wall-clock time of the timed loop, in seconds; must be positive.
        seed: Seed of the first reset; episode ``k`` is reset with ``seed + k``.

    Returns:
        None when highway-env cannot be imported. Otherwise a dict with:
            ``env_steps_per_s``: env steps per wall-clock second.
            ``mean_vehicles``: vehicles on the road during a step (ego included), mean over steps.
            ``sim_seconds_per_step``: simulated seconds per env step.
            ``vehicle_seconds_per_s``: simulated vehicle-seconds per wall-clock second,
                ``env_steps_per_s * mean_vehicles * sim_seconds_per_step``.
            ``steps``: env steps timed.
            ``wall_s``: wall-clock seconds of the timed loop.
            ``highway_env_version``: highway-env's version string.

    Raises:
        ConfigError: If ``seconds`` is not positive.
    """
    if not seconds > 0:
        raise ConfigError(f"seconds must be positive, got {seconds!r}")
    highway_env = _import_highway_env()
    if highway_env is None:
        return None
    import gymnasium

    with warnings.catch_warnings():
        # gymnasium.make warns that intersection-v0 is superseded by v2; v0 is the peer anchor.
        warnings.simplefilter("ignore")
        env = gymnasium.make(_ENV_ID)
        try:
            # highway_env is untyped (mypy override), so its AbstractEnv attributes are Any.
            core: Any = env.unwrapped
            simulation_hz = float(core.config["simulation_frequency"])
            policy_hz = float(core.config["policy_frequency"])
            # What `_simulate` actually advances: an integer number of substeps per env step.
            substeps = int(simulation_hz // policy_hz)
            sim_seconds_per_step = substeps / simulation_hz
            episode = 0
            env.reset(seed=seed)
            idle = core.action_type.actions_indexes["IDLE"]

            steps = 0
            vehicle_count_sum = 0
            start = time.perf_counter()
            wall_s = 0.0
            while wall_s < seconds or steps < _MIN_STEPS:
                # Counted before the step: intersection-v0 removes arrived cars and spawns new
                # ones after the physics, so this is the set of cars the step simulated.
                vehicle_count_sum += len(core.road.vehicles)
                _, _, terminated, truncated, _ = env.step(idle)
                steps += 1
                if terminated or truncated:
                    episode += 1
                    env.reset(seed=seed + episode)
                wall_s = time.perf_counter() - start
        finally:
            env.close()

    env_steps_per_s = steps / wall_s
    mean_vehicles = vehicle_count_sum / steps
    return {
        "env_steps_per_s": env_steps_per_s,
        "mean_vehicles": mean_vehicles,
        "sim_seconds_per_step": sim_seconds_per_step,
        "vehicle_seconds_per_s": env_steps_per_s * mean_vehicles * sim_seconds_per_step,
        "steps": steps,
        "wall_s": wall_s,
        "highway_env_version": str(getattr(highway_env, "__version__", "unknown")),
    }
