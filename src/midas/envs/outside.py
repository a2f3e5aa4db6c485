"""Policies made outside the package, as planners: ``midas eval --planner sb3:PATH`` and
``--planner python:MODULE:NAME``.

The protocol a planner follows is :class:`midas.planners.base.Planner`: a ``name``, a
``needs_observation`` flag and ``act(world) -> (B,)`` ego actions for every world of a batch.
A policy trained on the Gymnasium env needs none of the world's internals: it sees what the env
shows it, the env's observation (``agents`` (N, F), ``mask`` (N,), ``beta`` (1,)), and
:class:`ObservationPolicy` hands it exactly that, batched over the worlds:

- ``sb3:PATH``: a Stable-Baselines3 model saved with ``model.save(PATH)`` (any algorithm whose
  saved policy class names it: DQN, PPO, A2C, QR-DQN of sb3-contrib, …), trained on the env's
  ``Dict`` observation or on ``FlattenObservation`` of it, with the ``Discrete(2)`` action; it
  acts with ``model.predict(obs, deterministic=True)``. Loading a zip runs SB3's own loader,
  which unpickles what the file holds, as ``DQN.load`` does: score only files you trust.
- ``python:MODULE:NAME`` (MODULE an importable module or the path of a ``.py`` file): NAME is
  called with the simulator settings (:class:`~midas.sim.config.SimConfig`) and returns either a
  planner (an object with ``act``) or a policy ``policy(obs) -> actions`` over the batched
  observation, which :class:`ObservationPolicy` wraps.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import os
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from midas.envs.common import observation_space
from midas.errors import CheckpointError, ConfigError
from midas.io import check_input_file
from midas.sim.config import SimConfig
from midas.sim.world import World

#: A policy over the env's observation, batched over B worlds: ``agents`` (B, N, F) float32,
#: ``mask`` (B, N) int8, ``beta`` (B, 1) float32 → (B,) actions 0 (stop) or 1 (go).
BatchedPolicy = Callable[[dict[str, NDArray[Any]]], Any]


def ego_observations(world: World) -> dict[str, NDArray[Any]]:
    """Every world's ego observation as the Gymnasium env gives it, batched over the worlds."""
    return {
        "agents": world.obs.copy(),
        "mask": world.mask.astype(np.int8),
        "beta": world.ego_beta.astype(np.float32)[:, None],
    }


class ObservationPolicy:
    """A planner that acts by a policy over the env's batched observation (:data:`BatchedPolicy`).

    Raises (from :meth:`act`):
        ConfigError: if the policy's actions are not B integers 0 or 1.
    """

    needs_observation = True

    def __init__(self, policy: BatchedPolicy, name: str) -> None:
        self.policy = policy
        self.name = name

    def act(self, world: World) -> NDArray[np.int8]:
        b = world.num_worlds
        actions = np.asarray(self.policy(ego_observations(world)))
        if actions.shape not in ((b,), (b, 1)):
            raise ConfigError(
                f"planner {self.name!r}: the policy must give one action per world, shape ({b},), "
                f"got {actions.shape}"
            )
        actions = actions.reshape(b)
        if (
            not (np.issubdtype(actions.dtype, np.integer) or np.issubdtype(actions.dtype, np.bool_))
            or not np.isin(actions, (0, 1)).all()
        ):
            raise ConfigError(
                f"planner {self.name!r}: actions must be 0 (stop) or 1 (go), got "
                f"{np.unique(actions)[:5].tolist()} ({actions.dtype})"
            )
        return actions.astype(np.int8)


def _sb3_algorithm(path: Path) -> type[Any]:
    """The SB3 algorithm class of the saved model ``path``, from the module of the policy class
    its ``data`` entry names (read as JSON, nothing unpickled): ``stable_baselines3.dqn.…`` is
    DQN; the actor-critic policy of ``stable_baselines3.common`` loads with PPO (or A2C)."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        module = str(data["policy_class"]["__module__"])
        keys = set(data)
    except (zipfile.BadZipFile, KeyError, TypeError, ValueError, RecursionError):
        raise CheckpointError(
            f"{path}: not a Stable-Baselines3 model (a zip written by model.save with a "
            "'data' entry naming its policy class)"
        ) from None
    package, _, rest = module.partition(".")
    algorithm_dir = rest.partition(".")[0]
    if package not in ("stable_baselines3", "sb3_contrib") or not algorithm_dir:
        raise CheckpointError(
            f"{path}: its policy class comes from {module!r}, not from stable_baselines3 or "
            "sb3_contrib; score it with --planner python:MODULE:NAME"
        )
    try:
        library = importlib.import_module(package)
    except ImportError:
        raise ConfigError(
            f"{path} is a {package} model; install it to score it (pip install "
            f"{package.replace('_', '-')})"
        ) from None
    if module == "stable_baselines3.common.policies":
        # The actor-critic policy that PPO, A2C (and TRPO of sb3-contrib) share: their models
        # predict alike, so the one whose settings the file holds loads it.
        algorithm: type[Any] = library.PPO if "clip_range" in keys else library.A2C
        return algorithm
    prefix = f"{package}.{algorithm_dir}."
    for name in getattr(library, "__all__", ()):
        candidate = getattr(library, name, None)
        if (
            isinstance(candidate, type)
            and candidate.__module__.startswith(prefix)
            and hasattr(candidate, "load")
            and hasattr(candidate, "predict")
        ):
            return candidate
    raise CheckpointError(f"{path}: no algorithm of {package} lives in {prefix[:-1]!r}")


def sb3_planner(path: str | os.PathLike[str], sim: SimConfig, device: str = "cpu") -> Any:
    """The Stable-Baselines3 model saved at ``path`` as a planner (``sb3:PATH``).

    Raises:
        CheckpointError: the file is not an SB3 model, or its spaces are not the env's.
        ConfigError: Stable-Baselines3 is not installed.
    """
    p = Path(path)
    check_input_file(p, "checkpoint", CheckpointError)
    algorithm = _sb3_algorithm(p)
    try:
        model = algorithm.load(p, device=device)
    except Exception as exc:  # SB3's loader raises what its pickles raise
        raise CheckpointError(f"{p}: Stable-Baselines3 cannot load it ({exc})") from None
    ours = observation_space(sim)
    flat = spaces.flatten_space(ours)
    theirs = model.observation_space
    if not isinstance(model.action_space, spaces.Discrete) or model.action_space.n != 2:
        raise CheckpointError(
            f"{p}: its action space is {model.action_space}, the env's is Discrete(2)"
        )
    if theirs == ours:
        flatten = False
    elif isinstance(theirs, spaces.Box) and theirs.shape == flat.shape:
        flatten = True
    else:
        raise CheckpointError(
            f"{p}: its observation space is {theirs}; the env's is {ours} (or {flat.shape} "
            "flattened by FlattenObservation)"
        )

    def policy(obs: dict[str, NDArray[Any]]) -> NDArray[Any]:
        if flatten:
            batch = len(obs["beta"])
            rows = [
                np.asarray(spaces.flatten(ours, {k: v[b] for k, v in obs.items()}))
                for b in range(batch)
            ]
            actions, _ = model.predict(np.stack(rows).astype(theirs.dtype), deterministic=True)
        else:
            actions, _ = model.predict(obs, deterministic=True)
        return np.asarray(actions)

    return ObservationPolicy(policy, f"sb3:{p}")


def python_planner(target: str, sim: SimConfig) -> Any:
    """The planner ``python:MODULE:NAME`` names (see the module's doc).

    Raises:
        ConfigError: the module or name cannot be found, or NAME gives neither a planner nor a
            callable policy.
    """
    module_name, sep, attribute = target.rpartition(":")
    if not sep or not module_name or not attribute:
        raise ConfigError(f"python:{target}: expected python:MODULE:NAME (or python:FILE.py:NAME)")
    if module_name.endswith(".py"):
        file = Path(module_name)
        if not file.is_file():
            raise ConfigError(f"python:{target}: {file} is not a file")
        unique = "midas_outside_" + hashlib.sha256(str(file.resolve()).encode()).hexdigest()[:16]
        spec = importlib.util.spec_from_file_location(unique, file)
        if spec is None or spec.loader is None:
            raise ConfigError(f"python:{target}: cannot import {file}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[unique] = module
        spec.loader.exec_module(module)
    else:
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ConfigError(f"python:{target}: cannot import {module_name!r} ({exc})") from None
    factory = getattr(module, attribute, None)
    if not callable(factory):
        raise ConfigError(f"python:{target}: {module_name} has no callable {attribute!r}")
    made = factory(sim)
    if hasattr(made, "act"):
        if not isinstance(getattr(made, "needs_observation", None), bool):
            raise ConfigError(
                f"python:{target}: the planner needs a bool needs_observation (whether act "
                "reads the world's observation)"
            )
        if not isinstance(getattr(made, "name", None), str):
            made.name = f"python:{target}"
        return made
    if callable(made):
        return ObservationPolicy(made, f"python:{target}")
    raise ConfigError(
        f"python:{target}: {attribute}(sim_config) must return a planner (with act) or a "
        f"policy over the observation, got {type(made).__name__}"
    )
