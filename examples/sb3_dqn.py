"""Stable-Baselines3's DQN (or PPO) on midas/Neighborhood-v0, then greedy on the test set.

Trains on generic episodes of the env as registered, its ``Dict`` observation read by SB3's
``MultiInputPolicy`` (``--flatten``: Gymnasium's ``FlattenObservation``, one (833,) float32
vector, and ``MlpPolicy``), then plays every episode of a data set (default ``test``, 500
episodes) once with the deterministic policy and prints success / collision / timeout in % and
the mean episode length in steps, the metrics of ``midas eval``.

    python examples/sb3_dqn.py                          # DQN, MultiInputPolicy, 24k steps
    python examples/sb3_dqn.py --flatten --seed 1       # DQN, MlpPolicy
    python examples/sb3_dqn.py --algo ppo --json out/sb3-ppo.json
    python examples/sb3_dqn.py --algo ppo --envs 64     # PPO on 64 sub-envs, one batched world

24k was the number of updates of our own learners' ``cpu`` preset (``midas train --preset cpu``)
when the comparison in docs/envs-and-tools.md was measured; it now makes 19.2k, from 192k
environment steps at a tenth of an update each. Every hyper-parameter is
SB3's default (DQN: lr 1e-4, batch 32, γ 0.99, an update every 4 steps, learning from step 100,
ε from 1 to 0.05 over the first 10 % of the steps, a hard target-network sync every 10k steps);
``--sb3-kwargs`` passes others, as JSON.
Needs the ``sb3`` extra (``pip install -e '.[sb3]'``) and the data-set suite (``midas datasets
build --seed 0 --out datasets``).
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import os
import platform
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from gymnasium.wrappers import FlattenObservation
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.base_class import BaseAlgorithm

from midas.envs import ENV_ID
from midas.envs.common import Episodes
from midas.errors import ConfigError, MidasError
from midas.evaluate.metrics import episode_metrics
from midas.io import write_atomic
from midas.names import DEFAULT_DATASETS_DIR

ALGOS = ("dqn", "ppo")
# Arguments of the SB3 algorithms that the settings fix.
_SET_HERE = {"self", "policy", "env", "seed", "device", "verbose", "_init_setup_model"}


def sb3_arguments(algo: str, text: str) -> dict[str, Any]:
    """The JSON object ``text``, checked against the arguments of SB3's ``algo``."""
    try:
        kwargs = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"sb3_kwargs is not JSON ({exc}): {text!r}") from None
    if not isinstance(kwargs, dict):
        raise ConfigError(f"sb3_kwargs must be a JSON object, got {text!r}")
    algo_class = DQN if algo == "dqn" else PPO
    allowed = set(inspect.signature(algo_class.__init__).parameters) - _SET_HERE
    unknown = sorted(set(kwargs) - allowed)
    if unknown:
        raise ConfigError(
            f"sb3_kwargs: {', '.join(unknown)} not an argument of SB3's {algo_class.__name__} "
            f"here; allowed: {', '.join(sorted(allowed))}"
        )
    return kwargs


def _setting(default: Any, doc: str) -> Any:
    """A field of :class:`Settings` whose ``doc`` is its ``--help`` text."""
    return dataclasses.field(default=default, metadata={"help": doc})


@dataclass(frozen=True)
class Settings:
    """One training run and its evaluation (each field's ``help`` is its command-line help)."""

    algo: str = _setting("dqn", "SB3 algorithm")
    flatten: bool = _setting(
        False, "train MlpPolicy on FlattenObservation instead of MultiInputPolicy on the Dict"
    )
    steps: int = _setting(24_000, "environment steps of training")
    envs: int = _setting(
        1,
        "sub-envs stepped as one batched world (midas.envs.sb3.NeighborhoodSB3VecEnv); "
        "1: the Gymnasium env",
    )
    sb3_kwargs: str = _setting(
        "{}", "keyword arguments of the SB3 algorithm as a JSON object, e.g. '{\"tau\": 0.2}'"
    )
    seed: int = _setting(0, "seed of SB3 (torch, NumPy, action space) and of the training episodes")
    dataset: str = _setting("test", "data set evaluated on: a suite name or a data-set file")
    datasets_dir: str = _setting(
        DEFAULT_DATASETS_DIR, "where `midas datasets build` wrote the suite"
    )
    eval_episodes: int | None = _setting(None, "evaluate on the first N episodes only")
    threads: int = _setting(1, "torch threads (1 leaves the simulator a core of two)")
    device: str = _setting("cpu", "torch device (SB3's small networks are fastest on the CPU)")

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ConfigError(f"algo must be one of {', '.join(ALGOS)}, got {self.algo!r}")
        for name, low in (("steps", 1), ("seed", 0), ("threads", 1), ("envs", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
        if self.eval_episodes is not None and (
            isinstance(self.eval_episodes, bool)
            or not isinstance(self.eval_episodes, int)
            or self.eval_episodes < 1
        ):
            raise ConfigError(
                f"eval_episodes must be None or an integer >= 1, got {self.eval_episodes!r}"
            )
        try:
            torch.device(self.device)
        except (RuntimeError, TypeError):
            raise ConfigError(
                f"device must be a torch device such as cpu or cuda, got {self.device!r}"
            ) from None
        sb3_arguments(self.algo, self.sb3_kwargs)  # fails here, before any training

    @property
    def policy(self) -> str:
        """The SB3 policy that reads this observation."""
        return "MlpPolicy" if self.flatten else "MultiInputPolicy"


def make_env(flatten: bool, **kwargs: Any) -> gym.Env[Any, Any]:
    """``midas/Neighborhood-v0`` as registered, with ``FlattenObservation`` when ``flatten``.

    The flat vector is the Dict's parts in its key order: ``agents`` (26 × 31, row-major),
    ``beta`` (1), ``mask`` (26), float32.
    """
    env = gym.make(ENV_ID, **kwargs)
    return FlattenObservation(env) if flatten else env


def algorithm(settings: Settings, env: Any, **overrides: Any) -> BaseAlgorithm:
    """The SB3 model of ``settings`` on ``env``: SB3's defaults but for ``sb3_kwargs`` and
    ``overrides`` (more SB3 keyword arguments: tests shrink the budgets with them)."""
    common: dict[str, Any] = {"seed": settings.seed, "device": settings.device, "verbose": 0}
    kwargs = {**sb3_arguments(settings.algo, settings.sb3_kwargs), **overrides}
    if settings.algo == "dqn":
        # Every transition of the run fits, as with SB3's default of 1M, without its arrays for 2M
        # observations (6.5 GB).
        kwargs.setdefault("buffer_size", min(max(settings.steps, 2), 1_000_000))
        return DQN(settings.policy, env, **common, **kwargs)
    return PPO(settings.policy, env, **common, **kwargs)


def train(settings: Settings, **overrides: Any) -> tuple[BaseAlgorithm, dict[str, float]]:
    """Train on generic episodes; the model and the training's wall and CPU seconds."""
    torch.set_num_threads(settings.threads)
    env: Any = make_env(settings.flatten)
    if settings.envs > 1:
        from midas.envs.sb3 import NeighborhoodSB3VecEnv

        env = NeighborhoodSB3VecEnv(num_envs=settings.envs, flatten=settings.flatten)
    model = algorithm(settings, env, **overrides)
    start, cpu = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=settings.steps)
    return model, {"train_s": time.perf_counter() - start, "train_cpu_s": time.process_time() - cpu}


def evaluation_env(
    flatten: bool,
    episodes: Episodes = "test",
    datasets_dir: str | os.PathLike[str] = DEFAULT_DATASETS_DIR,
) -> gym.Env[Any, Any]:
    """The env that plays a data set's episodes, one per reset (a missing data set fails here,
    before any training)."""
    return make_env(flatten, episodes=episodes, datasets_dir=datasets_dir)


def evaluate(
    model: BaseAlgorithm, env: gym.Env[Any, Any], limit: int | None = None
) -> dict[str, Any]:
    """Play each episode of ``env``'s data set once (the first ``limit``) with the greedy policy.

    Returns ``midas eval``'s metrics (``success``, ``collision``, ``timeout`` in %,
    ``time_to_finish``: mean episode length in steps over all episodes), ``episodes`` and the
    wall and CPU seconds ``eval_s``, ``eval_cpu_s``.
    """
    total = len(env.unwrapped.episodes.specs)  # type: ignore[attr-defined]
    count = total if limit is None else min(limit, total)
    outcome = np.zeros(count, np.int64)
    length = np.zeros(count, np.int64)
    start, cpu = time.perf_counter(), time.process_time()
    for k in range(count):
        obs, _ = env.reset(seed=k)  # the data set's episode k
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(int(action))
            done = terminated or truncated
        # Terminated: success or collision; truncated: the 200-step timeout.
        outcome[k], length[k] = info["outcome"], info["t"]
    return {
        "episodes": count,
        **episode_metrics(outcome, length),
        "eval_s": time.perf_counter() - start,
        "eval_cpu_s": time.process_time() - cpu,
    }


def run(settings: Settings) -> dict[str, Any]:
    """Train, evaluate and describe the run as a JSON-ready dict."""
    env = evaluation_env(settings.flatten, settings.dataset, settings.datasets_dir)
    model, timing = train(settings)
    result = evaluate(model, env, settings.eval_episodes)
    env.close()
    hyper = {
        name: getattr(model, name)
        for name in (
            "learning_rate",
            "buffer_size",
            "learning_starts",
            "batch_size",
            "gamma",
            "train_freq",
            "gradient_steps",
            "target_update_interval",
            "tau",
            "max_grad_norm",
            "exploration_fraction",
            "exploration_initial_eps",
            "exploration_final_eps",
            "n_steps",
            "n_epochs",
            "gae_lambda",
            "ent_coef",
        )
        if hasattr(model, name)
    }
    if "train_freq" in hyper:
        hyper["train_freq"] = [hyper["train_freq"].frequency, hyper["train_freq"].unit.value]
    return {
        **dataclasses.asdict(settings),
        "policy": settings.policy,
        "dataset": settings.dataset,
        **result,
        **timing,
        "hyperparameters": hyper,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "machine": platform.processor() or platform.machine(),
    }


def parse_args(argv: Sequence[str] | None = None) -> tuple[Settings, str | None]:
    """The run's settings and the ``--json`` path from the command line."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    for field in dataclasses.fields(Settings):
        flag, doc = f"--{field.name.replace('_', '-')}", field.metadata["help"]
        if field.name == "flatten":
            parser.add_argument(flag, action="store_true", help=doc)
        elif field.name == "algo":
            parser.add_argument(flag, choices=ALGOS, default=field.default, help=doc)
        else:
            kind = int if field.type in ("int", "int | None") else str
            shown = "all" if field.default is None else field.default
            parser.add_argument(
                flag, type=kind, default=field.default, help=f"{doc} (default: {shown})"
            )
    parser.add_argument("--json", metavar="PATH", help="also write the result as a JSON file")
    args = parser.parse_args(argv)
    try:
        settings = Settings(**{f.name: getattr(args, f.name) for f in dataclasses.fields(Settings)})
    except ConfigError as exc:
        parser.error(str(exc))
    return settings, args.json


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    settings, json_path = parse_args(argv)
    try:
        result = run(settings)
    except MidasError as exc:
        raise SystemExit(f"sb3_dqn.py: error: {exc}") from None
    print(
        f"SB3 {settings.algo.upper()} ({settings.policy}), {settings.steps:,} steps, seed "
        f"{settings.seed}: on {result['dataset']} ({result['episodes']} episodes) success "
        f"{result['success']:.2f} %, collision {result['collision']:.2f} %, timeout "
        f"{result['timeout']:.2f} %, mean {result['time_to_finish']:.1f} steps [training "
        f"{result['train_s']:.0f} s ({result['train_cpu_s']:.0f} s CPU), evaluation "
        f"{result['eval_s']:.0f} s ({result['eval_cpu_s']:.0f} s CPU)]"
    )
    if json_path:
        write_atomic(json_path, (json.dumps(result, indent=2) + "\n").encode())
    return result


if __name__ == "__main__":
    main()
