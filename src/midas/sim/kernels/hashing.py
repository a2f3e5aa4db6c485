"""Counter-hash noise: uniform draws fixed by (seed, step, slot), so a world's draws never depend
on its batch."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def uniform_hash(seed: np.uint64, step: int, slot: int) -> float:
    """A uniform draw in [0, 1) fixed by (seed, step, slot): splitmix64 of the combined counter."""
    z = seed ^ (np.uint64(step) * np.uint64(0x9E3779B97F4A7C15))
    z = z ^ (np.uint64(slot) * np.uint64(0xD1B54A32D192ED03))
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def uniform_hash_batch(seed: np.ndarray, step: np.ndarray, slot: int, out: np.ndarray) -> None:
    """``out[b] = uniform_hash(seed[b], step[b], slot)`` for every world b."""
    for b in range(seed.shape[0]):
        out[b] = uniform_hash(seed[b], step[b], slot)
