"""A preallocated struct-of-arrays replay buffer of ego transitions."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from midas.errors import ConfigError
from midas.validate import require_int, require_memory, require_number

#: The fields of a stored transition (the arrays of the buffer, the tensors of a :class:`Batch`).
TRANSITION_FIELDS = (
    "obs",
    "mask",
    "beta",
    "action",
    "reward",
    "next_obs",
    "next_mask",
    "terminated",
    "discount",
    "repeat",
)


@dataclass
class Batch:
    """A sampled batch as tensors, padded only to its largest row count n ≤ N.

    Attributes: obs, next_obs (B, n, F) float32; mask, next_mask (B, n) bool; beta (B,) float32;
    action (B,) int64; reward (B,) float32 (the discounted sum of an n-step transition's
    rewards); terminated (B,) float32; discount (B,) float32, γᵐ for a transition of m rewards;
    repeat (B,) bool, the next observation equals the observation and every action of the
    transition's steps was ``action`` (the consistent operator's case). A batch drawn by
    prioritized replay also holds weight (B,) float32, each transition's importance-sampling
    weight in its loss, and index (B,), the transitions' places in the buffer (whose priorities
    the update's TD errors then set); None when drawn uniformly.
    """

    obs: Tensor
    mask: Tensor
    beta: Tensor
    action: Tensor
    reward: Tensor
    next_obs: Tensor
    next_mask: Tensor
    terminated: Tensor
    discount: Tensor
    repeat: Tensor
    weight: Tensor | None = None
    index: NDArray[np.int64] | None = None

    def to(self, device: torch.device) -> Batch:
        """The batch on ``device``."""
        if device.type == "cpu":
            return self
        return Batch(
            **{f: getattr(self, f).to(device, non_blocking=True) for f in TRANSITION_FIELDS},
            weight=None if self.weight is None else self.weight.to(device, non_blocking=True),
            index=self.index,
        )


#: The fields of a :class:`Batch` that hold rows (padded to the batch's largest row count).
ROW_FIELDS = ("obs", "mask", "next_obs", "next_mask")

#: The observation fields a checkpoint holds as their present rows only, each with the mask that
#: marks them: ``<field>_rows`` of shape (rows marked, F), the marked rows in order. An
#: observation's absent rows are zeros, and most of its N rows are absent (the ego sees a few
#: agents of up to N − 1), so this keeps a run's checkpoints several times smaller.
PRESENT_ROWS: dict[str, str] = {"obs": "mask", "next_obs": "next_mask"}


def stack_batches(batches: list[Batch]) -> Batch:
    """One batch of a group's members' batches (equal sizes): every field gains a leading member
    dimension, the rows padded (absent, zeros) to the largest row count among them."""
    n = max(b.obs.shape[1] for b in batches)

    def padded(t: Tensor) -> Tensor:
        missing = n - t.shape[1]
        if missing == 0:
            return t
        return torch.cat([t, t.new_zeros((t.shape[0], missing, *t.shape[2:]))], dim=1)

    stacked: dict[str, Any] = {
        f: torch.stack(
            [padded(getattr(b, f)) if f in ROW_FIELDS else getattr(b, f) for b in batches]
        )
        for f in TRANSITION_FIELDS
    }
    weights = [b.weight for b in batches if b.weight is not None]
    if len(weights) == len(batches):
        stacked["weight"] = torch.stack(weights)
    return Batch(**stacked)


def replay_bytes(capacity: int, num_rows: int, num_features: int) -> int:
    """The bytes a replay buffer of ``capacity`` transitions of N × F observations takes."""
    per_transition = 2 * num_rows * (4 * num_features + 1) + 4 + 8 + 4 + 4 + 4 + 1
    return capacity * per_transition


class ReplayBuffer:
    """Ring buffer of (o, mask, β, a, r, o′, mask′, terminated, γᵐ, repeat); uniform sampling.

    Args:
        capacity: Transitions kept.
        num_rows: N, rows of an observation.
        num_features: F, features of a row.
    """

    def __init__(self, capacity: int, num_rows: int, num_features: int) -> None:
        if capacity < 1:
            raise ConfigError(f"replay capacity must be positive, got {capacity}")
        # Filled as the run goes: the buffer must fit in the machine's memory, not in what is
        # free now.
        require_memory(
            f"a replay buffer of {capacity:,} transitions",
            replay_bytes(capacity, num_rows, num_features),
            touched=False,
        )
        self.capacity = capacity
        self.obs = np.zeros((capacity, num_rows, num_features), np.float32)
        self.mask = np.zeros((capacity, num_rows), np.bool_)
        self.beta = np.zeros(capacity, np.float32)
        self.action = np.zeros(capacity, np.int64)
        self.reward = np.zeros(capacity, np.float32)
        self.next_obs = np.zeros((capacity, num_rows, num_features), np.float32)
        self.next_mask = np.zeros((capacity, num_rows), np.bool_)
        self.terminated = np.zeros(capacity, np.float32)
        self.discount = np.zeros(capacity, np.float32)
        self.repeat = np.zeros(capacity, np.bool_)
        self.cursor = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: NDArray[np.float32],
        mask: NDArray[np.bool_],
        beta: NDArray[Any],
        action: NDArray[Any],
        reward: NDArray[Any],
        next_obs: NDArray[np.float32],
        next_mask: NDArray[np.bool_],
        terminated: NDArray[Any],
        discount: NDArray[Any] | float,
        repeat: NDArray[np.bool_] | None = None,
    ) -> NDArray[np.int64]:
        """Append k transitions (each argument has leading dimension k; a float ``discount`` is
        every transition's; ``repeat`` defaults to no repeats); returns their places."""
        k = len(action)
        idx = (self.cursor + np.arange(k)) % self.capacity
        self.obs[idx] = obs
        self.mask[idx] = mask
        self.beta[idx] = beta
        self.action[idx] = action
        self.reward[idx] = reward
        self.next_obs[idx] = next_obs
        self.next_mask[idx] = next_mask
        self.terminated[idx] = terminated
        self.discount[idx] = discount
        self.repeat[idx] = False if repeat is None else repeat
        self.cursor = int((self.cursor + k) % self.capacity)
        self.size = min(self.capacity, self.size + k)
        return idx

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly (with replacement) by ``rng``."""
        if self.size == 0:
            raise ConfigError("cannot sample from an empty replay buffer")
        return self.gather(rng.integers(0, self.size, size=batch_size))

    def gather(self, idx: NDArray[np.int64]) -> Batch:
        """The transitions at ``idx`` as a batch."""
        mask = self.mask[idx]
        next_mask = self.next_mask[idx]
        # Rows are filled from row 0 on (ego first), so the largest count bounds every row used.
        n = int(max(mask.sum(axis=1).max(), next_mask.sum(axis=1).max()))
        return Batch(
            obs=torch.from_numpy(self.obs[idx, :n]),
            mask=torch.from_numpy(np.ascontiguousarray(mask[:, :n])),
            beta=torch.from_numpy(self.beta[idx]),
            action=torch.from_numpy(self.action[idx]),
            reward=torch.from_numpy(self.reward[idx]),
            next_obs=torch.from_numpy(self.next_obs[idx, :n]),
            next_mask=torch.from_numpy(np.ascontiguousarray(next_mask[:, :n])),
            terminated=torch.from_numpy(self.terminated[idx]),
            discount=torch.from_numpy(self.discount[idx]),
            repeat=torch.from_numpy(self.repeat[idx]),
        )

    def state_dict(self) -> dict[str, Any]:
        """The filled part of the buffer as tensors (for checkpoints); the observations as their
        present rows (:data:`PRESENT_ROWS`), or whole where an absent row is not zeros."""
        out: dict[str, Any] = {"cursor": self.cursor, "size": self.size, "capacity": self.capacity}
        for f in TRANSITION_FIELDS:
            value = getattr(self, f)[: self.size]
            if f in PRESENT_ROWS:
                rows = value[getattr(self, PRESENT_ROWS[f])[: self.size]]
                if np.count_nonzero(rows) == np.count_nonzero(value):  # absent rows all zeros
                    out[f"{f}_rows"] = torch.from_numpy(rows)
                    continue
            out[f] = torch.from_numpy(value.copy())
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict` (the capacity must match; observations whole or as
        their present rows). Every field is checked (shape, dtype, actions 0 or 1, finite values,
        as many present rows as their mask marks, size and cursor within the capacity) before
        the buffer changes.

        Raises:
            ConfigError: naming the field that does not fit.
        """
        if not isinstance(state, Mapping) or "capacity" not in state:
            raise ConfigError("the saved replay buffer is not a record with a capacity")
        if require_int("replay capacity", state["capacity"]) != self.capacity:
            raise ConfigError(
                f"replay capacity {state['capacity']} in the checkpoint, {self.capacity} configured"
            )
        missing = [
            f
            for f in TRANSITION_FIELDS
            if f not in state and not (f in PRESENT_ROWS and f"{f}_rows" in state)
        ]
        if missing:
            raise ConfigError(
                f"the saved replay buffer lacks {', '.join(missing)} (written by an older release)"
            )
        size = require_int("replay size", state["size"])
        cursor = require_int("replay cursor", state["cursor"])
        if not (0 <= size <= self.capacity and 0 <= cursor < self.capacity):
            raise ConfigError(f"replay size {size} or cursor {cursor} outside the capacity")
        arrays: dict[str, NDArray[Any]] = {}
        # Whole fields first: the masks then say how many rows the present-rows fields hold.
        for f in sorted(TRANSITION_FIELDS, key=lambda f: f not in state):
            target = getattr(self, f)
            if f in state:
                shape = (size, *target.shape[1:])
                value = state[f]
            else:
                shape = (int(arrays[PRESENT_ROWS[f]].sum()), target.shape[2])
                value = state[f"{f}_rows"]
            source = value.numpy() if isinstance(value, torch.Tensor) else None
            if source is None or source.shape != shape:
                raise ConfigError(f"the saved replay field {f!r} does not fit the buffer")
            if source.dtype != target.dtype:
                raise ConfigError(
                    f"the saved replay field {f!r} is {source.dtype}, not {target.dtype}"
                )
            if source.dtype.kind == "f" and not np.isfinite(source).all():
                raise ConfigError(f"the saved replay field {f!r} holds NaN or inf")
            if f not in state:
                whole = np.zeros((size, *target.shape[1:]), target.dtype)
                whole[arrays[PRESENT_ROWS[f]]] = source
                source = whole
            arrays[f] = source
        if ((arrays["action"] != 0) & (arrays["action"] != 1)).any():
            raise ConfigError("the saved replay field 'action' holds actions other than 0 and 1")
        if not np.isin(arrays["terminated"], (0.0, 1.0)).all():
            raise ConfigError("the saved replay field 'terminated' holds values other than 0 and 1")
        if ((arrays["discount"] < 0) | (arrays["discount"] > 1)).any():
            raise ConfigError("the saved replay field 'discount' holds values outside [0, 1]")
        for f, source in arrays.items():
            getattr(self, f)[:size] = source
        self.size = size
        self.cursor = cursor


#: Added to |δ| before the exponent, so that no transition's probability falls to zero.
PRIORITY_FLOOR = 1e-3


class PrioritizedReplayBuffer(ReplayBuffer):
    """Proportional prioritized replay (Schaul et al., ICLR 2016).

    Transition i is drawn with probability P(i) = pᵢ / Σⱼ pⱼ, its priority pᵢ = (|δᵢ| + floor)^α
    set from the TD error δᵢ of the last update that used it (:meth:`update_priorities`); a new
    transition gets the largest priority so far, so that it is drawn at least once soon. Its
    loss is weighted by wᵢ = (size · P(i))^(−β), divided by the batch's largest weight, which
    undoes the bias of the drawing as β → 1. The draw is exact (a cumulative sum of the
    priorities and a binary search, O(size) per batch: tens of microseconds at 50k).

    Args:
        capacity, num_rows, num_features: as :class:`ReplayBuffer`'s.
        alpha: α, how much the priorities count (0 would be uniform).
    """

    def __init__(self, capacity: int, num_rows: int, num_features: int, alpha: float) -> None:
        super().__init__(capacity, num_rows, num_features)
        self.alpha = alpha
        self.priority = np.zeros(capacity, np.float64)
        self.max_priority = 1.0

    def add(self, *args: Any, **kwargs: Any) -> NDArray[np.int64]:
        """As :meth:`ReplayBuffer.add`; the new transitions get the largest priority so far."""
        idx = super().add(*args, **kwargs)
        self.priority[idx] = self.max_priority
        return idx

    def sample(self, batch_size: int, rng: np.random.Generator, beta: float = 1.0) -> Batch:
        """``batch_size`` transitions drawn (with replacement) by ``rng`` in proportion to their
        priorities, with their importance-sampling weights at exponent ``beta``."""
        if self.size == 0:
            raise ConfigError("cannot sample from an empty replay buffer")
        cumulative = np.cumsum(self.priority[: self.size])
        total = cumulative[-1]
        idx = np.searchsorted(cumulative, rng.random(batch_size) * total, side="right")
        idx = np.minimum(idx, self.size - 1)
        weight = (self.size * self.priority[idx] / total) ** -beta
        batch = self.gather(idx)
        batch.weight = torch.from_numpy((weight / weight.max()).astype(np.float32))
        batch.index = idx
        return batch

    def update_priorities(self, idx: NDArray[np.int64], td_error: NDArray[Any]) -> None:
        """Priorities (|δ| + floor)^α of the transitions at ``idx`` from their TD errors (a
        transition drawn twice in one batch keeps its last)."""
        priority = (np.abs(td_error.astype(np.float64)) + PRIORITY_FLOOR) ** self.alpha
        self.priority[idx] = priority
        self.max_priority = max(self.max_priority, float(priority.max()))

    def state_dict(self) -> dict[str, Any]:
        """As :meth:`ReplayBuffer.state_dict`, with the priorities."""
        out = super().state_dict()
        out["priority"] = torch.from_numpy(self.priority[: self.size].copy())
        out["max_priority"] = self.max_priority
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """As :meth:`ReplayBuffer.load_state_dict`; the priorities must be there (a buffer saved
        without prioritized replay has none), finite and positive.

        Raises:
            ConfigError: naming the field that does not fit.
        """
        if not isinstance(state, Mapping) or "priority" not in state:
            raise ConfigError(
                "the saved replay buffer has no priorities (it was trained without priority_alpha)"
            )
        value = state["priority"]
        size = require_int("replay size", state.get("size"))
        priority = value.numpy() if isinstance(value, torch.Tensor) else None
        if priority is None or priority.shape != (size,) or priority.dtype != np.float64:
            raise ConfigError("the saved replay priorities do not fit the buffer")
        if not (np.isfinite(priority).all() and (priority > 0).all()):
            raise ConfigError("the saved replay priorities must be finite and positive")
        max_priority = require_number("replay max_priority", state.get("max_priority"), 0.0)
        if size and max_priority < priority.max():
            raise ConfigError("the saved replay max_priority is below its largest priority")
        super().load_state_dict(state)
        self.priority[:size] = priority
        self.max_priority = float(max_priority)
