"""n-step windows against hand-computed transitions: full windows, terminations and time limits
inside the window, repeats, the one-step case, and the checkpoint round trip."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from midas.errors import ConfigError
from midas.learn.nstep import NStepWindows, is_repeat

B, N, F = 2, 2, 1
GAMMA = 0.5


def _obs(values: list[float]) -> np.ndarray:
    """(B, N, F) observations whose rows all hold the world's value."""
    return np.array(values, np.float32)[:, None, None].repeat(N, axis=1)


def _push(
    windows: NStepWindows,
    obs: list[float],
    next_obs: list[float],
    action: list[int],
    reward: list[float],
    terminated: list[bool] = (False, False),  # type: ignore[assignment]
    done: list[bool] = (False, False),  # type: ignore[assignment]
) -> dict[str, np.ndarray]:
    mask = np.ones((B, N), np.bool_)
    return windows.push(
        _obs(obs),
        mask,
        np.array([0.25, -0.5], np.float32),
        np.array(action, np.int64),
        np.array(reward),
        _obs(next_obs),
        mask,
        np.array(terminated),
        np.array(done),
    )


def _scalars(out: dict[str, np.ndarray], field: str) -> list[float]:
    values = out[field]
    if values.ndim == 3:  # observations: the value their rows hold
        values = values[:, 0, 0]
    return [float(v) for v in values]


def test_three_step_windows_by_hand() -> None:
    windows = NStepWindows(3, GAMMA, B, N, F)
    # World 0: observation 1 → 2, then it stands still at 2 (stop, stop, then go without moving)
    # and its episode reaches the time limit at step 4. World 1: 10 → 11 → 12, terminated at
    # step 2; a new episode from 20.
    out = _push(windows, [1, 10], [2, 11], [1, 1], [1, 10])
    assert len(out["action"]) == 0
    out = _push(windows, [2, 11], [2, 12], [0, 0], [2, 20], [False, True], [False, True])
    # World 1 ended: both of its steps, to its final observation 12, without bootstrapping.
    assert _scalars(out, "obs") == [10, 11] and _scalars(out, "next_obs") == [12, 12]
    assert _scalars(out, "reward") == [10 + 0.5 * 20, 20]
    assert _scalars(out, "discount") == [0.25, 0.5]
    assert _scalars(out, "terminated") == [1, 1]
    assert _scalars(out, "beta") == [-0.5, -0.5] and _scalars(out, "action") == [1, 0]
    out = _push(windows, [2, 20], [2, 21], [0, 1], [4, 30])
    # World 0's window is full: its oldest step, three rewards, bootstrapped with γ³.
    assert _scalars(out, "obs") == [1] and _scalars(out, "next_obs") == [2]
    assert _scalars(out, "reward") == [1 + 0.5 * 2 + 0.25 * 4]
    assert _scalars(out, "discount") == [0.125] and _scalars(out, "terminated") == [0]
    assert out["repeat"].tolist() == [False]  # its first step moved
    out = _push(windows, [2, 21], [2, 22], [1, 1], [8, 40], [False, False], [True, False])
    # World 0 reached the time limit: every step left, bootstrapped from the last observation.
    assert _scalars(out, "obs") == [2, 2, 2] and _scalars(out, "next_obs") == [2, 2, 2]
    assert _scalars(out, "reward") == [2 + 0.5 * 4 + 0.25 * 8, 4 + 0.5 * 8, 8]
    assert _scalars(out, "discount") == [0.125, 0.25, 0.5]
    assert _scalars(out, "terminated") == [0, 0, 0]
    assert _scalars(out, "action") == [0, 0, 1]
    # Standing still throughout, but only the last one took a single action all along.
    assert out["repeat"].tolist() == [False, False, True]
    assert windows.length.tolist() == [0, 2]


def test_one_step_windows_give_every_step_in_world_order() -> None:
    windows = NStepWindows(1, GAMMA, B, N, F)
    out = _push(windows, [1, 10], [1, 11], [0, 1], [3, 4], [False, True], [False, True])
    assert _scalars(out, "obs") == [1, 10] and _scalars(out, "next_obs") == [1, 11]
    assert _scalars(out, "reward") == [3, 4] and _scalars(out, "discount") == [0.5, 0.5]
    assert _scalars(out, "terminated") == [0, 1]
    assert out["repeat"].tolist() == [True, False]
    assert windows.length.tolist() == [0, 0]


def test_repeats_compare_rows_and_masks() -> None:
    obs = _obs([1, 1])
    mask = np.ones((B, N), np.bool_)
    other_mask = mask.copy()
    other_mask[1, 1] = False
    assert is_repeat(obs, mask, obs, other_mask).tolist() == [True, False]
    moved = obs.copy()
    moved[0, 1, 0] = 1.5
    assert is_repeat(obs, mask, moved, mask).tolist() == [False, True]


def test_state_dict_round_trip_continues_alike() -> None:
    a = NStepWindows(3, GAMMA, B, N, F)
    _push(a, [1, 10], [2, 11], [1, 1], [1, 10])
    _push(a, [2, 11], [3, 12], [0, 1], [2, 20])
    file = io.BytesIO()
    torch.save(a.state_dict(), file)
    file.seek(0)
    b = NStepWindows(3, GAMMA, B, N, F)
    b.load_state_dict(torch.load(file, weights_only=True))
    x = _push(a, [3, 12], [4, 13], [1, 0], [4, 30], [True, False], [True, False])
    y = _push(b, [3, 12], [4, 13], [1, 0], [4, 30], [True, False], [True, False])
    assert x.keys() == y.keys()
    for field in x:
        np.testing.assert_array_equal(x[field], y[field], err_msg=field)
    with pytest.raises(ConfigError, match="shape"):
        NStepWindows(2, GAMMA, B, N, F).load_state_dict(a.state_dict())
    with pytest.raises(ConfigError, match="n ≥ 1"):
        NStepWindows(0, GAMMA, B, N, F)
