"""n-step transitions from the batched worlds' one-step transitions.

Each world keeps a window of its last n ego transitions. A full window gives the n-step
transition of its oldest step, (o_t, a_t, Σ_{k<n} γᵏ r_{t+k}, o_{t+n}, γⁿ); when an episode ends
(goal, collision or time limit) every step still in its window gives a transition to the final
observation, with as many rewards as remain (m < n, discount γᵐ) and the episode's termination
flag, so a time limit inside the window bootstraps from the last observation and a termination
does not bootstrap at all. With n = 1 every step is its own transition, in world order.

A transition is a *repeat* (the consistent operator's case, :mod:`midas.learn.targets`) when each
of its steps left the observation unchanged and took its action.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.validate import require_memory

_WINDOW_FIELDS = ("obs", "mask", "beta", "action", "reward", "repeat", "start", "length")


def is_repeat(
    obs: NDArray[np.float32],
    mask: NDArray[np.bool_],
    next_obs: NDArray[np.float32],
    next_mask: NDArray[np.bool_],
) -> NDArray[np.bool_]:
    """(k,) whether each one-step transition's next observation equals its observation."""
    same_rows = (obs == next_obs).all(axis=(1, 2))
    return np.asarray(same_rows & (mask == next_mask).all(axis=1))


def window_bytes(n: int, num_windows: int, num_rows: int, num_features: int) -> int:
    """The bytes ``num_windows`` windows of ``n`` steps of N × F observations take."""
    per_step = num_rows * (4 * num_features + 1) + 4 + 8 + 4 + 1
    return num_windows * (n * per_step + 16)


class NStepWindows:
    """Windows of the last ``n`` one-step transitions of ``num_worlds`` worlds.

    Args:
        n: Steps per transition (1: one-step transitions).
        gamma: Discount γ.
        num_worlds: B.
        num_rows: N, rows of an observation.
        num_features: F, features of a row.
    """

    def __init__(
        self, n: int, gamma: float, num_worlds: int, num_rows: int, num_features: int
    ) -> None:
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f"n-step windows need n ≥ 1, got {n!r}")
        self.n = n
        self.gamma = gamma
        B = num_worlds
        require_memory(
            f"n-step windows of {B:,} worlds",
            window_bytes(n, B, num_rows, num_features),
            touched=False,
        )
        self.obs = np.zeros((B, n, num_rows, num_features), np.float32)
        self.mask = np.zeros((B, n, num_rows), np.bool_)
        self.beta = np.zeros((B, n), np.float32)
        self.action = np.zeros((B, n), np.int64)
        self.reward = np.zeros((B, n), np.float32)
        self.repeat = np.zeros((B, n), np.bool_)
        self.start = np.zeros(B, np.int64)  # slot of each window's oldest step
        self.length = np.zeros(B, np.int64)  # steps in each window

    def push(
        self,
        obs: NDArray[np.float32],
        mask: NDArray[np.bool_],
        beta: NDArray[np.float32],
        action: NDArray[np.int64],
        reward: NDArray[Any],
        next_obs: NDArray[np.float32],
        next_mask: NDArray[np.bool_],
        terminated: NDArray[np.bool_],
        done: NDArray[np.bool_],
        streams: NDArray[np.intp] | None = None,
    ) -> dict[str, NDArray[Any]]:
        """Add one step of every world (or of the windows ``streams`` only); returns the
        transitions it completes.

        Arguments have leading dimension B (or ``len(streams)``); ``done`` marks the worlds whose
        episode ended with this step (terminated or truncated). Returns the fields of
        :meth:`ReplayBuffer.add <midas.learn.replay.ReplayBuffer.add>` (obs, mask, beta, action,
        reward, next_obs, next_mask, terminated, discount, repeat), window by window (in the
        order given) and oldest step first.
        """
        n = self.n
        worlds = np.arange(len(action)) if streams is None else np.asarray(streams, np.intp)
        slot = (self.start[worlds] + self.length[worlds]) % n
        self.obs[worlds, slot] = obs
        self.mask[worlds, slot] = mask
        self.beta[worlds, slot] = beta
        self.action[worlds, slot] = action
        self.reward[worlds, slot] = reward
        self.repeat[worlds, slot] = is_repeat(obs, mask, next_obs, next_mask)
        self.length[worlds] += 1
        now = self.length[worlds]
        # A finished episode gives every step of its window; a full window its oldest.
        count = np.where(done, now, (now == n).astype(np.int64))
        given = np.repeat(np.arange(len(worlds)), count)  # the argument row of each transition
        world = worlds[given]
        first = np.concatenate([np.arange(c) for c in count]) if len(world) else world
        length = self.length[world]
        start = self.start[world]
        taken = self.action[world, (start + first) % n]
        ret = np.zeros(len(world))
        repeat = np.ones(len(world), np.bool_)
        for j in range(n):
            inside = (first <= j) & (j < length)
            s = (start + j) % n
            ret += np.where(
                inside, self.gamma ** np.maximum(j - first, 0) * self.reward[world, s], 0
            )
            repeat &= ~inside | (self.repeat[world, s] & (self.action[world, s] == taken))
        old = (start + first) % n
        out = {
            "obs": self.obs[world, old],
            "mask": self.mask[world, old],
            "beta": self.beta[world, old],
            "action": taken,
            "reward": ret.astype(np.float32),
            "next_obs": next_obs[given],
            "next_mask": next_mask[given],
            "terminated": np.where(done, terminated, False)[given].astype(np.float32),
            "discount": (self.gamma ** (length - first).astype(np.float64)).astype(np.float32),
            "repeat": repeat,
        }
        full = worlds[~done & (now == n)]
        self.start[full] = (self.start[full] + 1) % n
        self.length[full] -= 1
        ended = worlds[np.asarray(done, np.bool_)]
        self.start[ended] = 0
        self.length[ended] = 0
        return out

    def state_dict(self) -> dict[str, Any]:
        """The windows as tensors (for checkpoints)."""
        return {f: torch.from_numpy(getattr(self, f).copy()) for f in _WINDOW_FIELDS}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict` (shapes and dtypes must match, values be in range;
        nothing is restored otherwise).

        Raises:
            ConfigError: naming the field that does not fit.
        """
        values: dict[str, NDArray[Any]] = {}
        if not isinstance(state, dict):
            raise ConfigError("the saved n-step windows are not a record")
        for f in _WINDOW_FIELDS:
            if f not in state or not isinstance(state[f], torch.Tensor):
                raise ConfigError(f"the saved n-step windows lack {f}")
            value = state[f].numpy()
            if value.shape != getattr(self, f).shape or value.dtype != getattr(self, f).dtype:
                raise ConfigError(
                    f"the saved n-step windows' {f} is {value.dtype} of shape {value.shape}, "
                    f"expected {getattr(self, f).dtype} of shape {getattr(self, f).shape}"
                )
            if value.dtype.kind == "f" and not np.isfinite(value).all():
                raise ConfigError(f"the saved n-step windows' {f} holds NaN or inf")
            values[f] = value
        if not np.isin(values["action"], (0, 1)).all():
            raise ConfigError("the saved n-step windows' action holds actions other than 0 and 1")
        if (
            not ((values["start"] >= 0) & (values["start"] < self.n)).all()
            or not ((values["length"] >= 0) & (values["length"] <= self.n)).all()
        ):
            raise ConfigError(f"the saved n-step windows' start or length is outside 0 … {self.n}")
        for f, value in values.items():
            getattr(self, f)[...] = value
