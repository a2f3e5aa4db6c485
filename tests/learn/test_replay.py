"""The replay buffer: ring overwrite, seeded sampling, trimmed padding, checkpoint round trip."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from midas.errors import ConfigError
from midas.learn.replay import TRANSITION_FIELDS as FIELDS
from midas.learn.replay import ReplayBuffer

N, F = 6, 3


def transitions(first: int, count: int) -> dict[str, np.ndarray]:
    """``count`` transitions tagged by their number t (reward = t): obs rows filled with t + row/10
    for the first 1 + t % N rows (mask likewise), next obs with the first 1 + (t + 2) % N rows."""
    t = np.arange(first, first + count)
    rows = np.arange(N)
    present = 1 + t % N
    next_present = 1 + (t + 2) % N
    mask = rows[None, :] < present[:, None]
    next_mask = rows[None, :] < next_present[:, None]
    values = (t[:, None] + rows[None, :] / 10)[..., None].repeat(F, axis=2).astype(np.float32)
    return {
        "obs": values * mask[..., None],
        "mask": mask,
        "beta": (t / 100).astype(np.float32),
        "action": t % 2,
        "reward": t.astype(np.float32),
        "next_obs": -values * next_mask[..., None],
        "next_mask": next_mask,
        "terminated": (t % 3 == 0).astype(np.float32),
        "discount": (0.9 ** (1 + t % 3)).astype(np.float32),
        "repeat": t % 4 == 1,
    }


def filled(capacity: int, count: int, chunk: int = 3) -> ReplayBuffer:
    buffer = ReplayBuffer(capacity, N, F)
    for first in range(0, count, chunk):
        buffer.add(**transitions(first, min(chunk, count - first)))
    return buffer


def test_bad_capacity_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="positive"):
        ReplayBuffer(0, N, F)


def test_sampling_an_empty_buffer_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="empty"):
        ReplayBuffer(4, N, F).sample(2, np.random.default_rng(0))


def test_the_ring_overwrites_the_oldest_transitions() -> None:
    buffer = ReplayBuffer(5, N, F)
    buffer.add(**transitions(0, 3))
    assert (len(buffer), buffer.cursor) == (3, 3)
    buffer.add(**transitions(3, 4))  # t = 3, 4 fill slots 3, 4; t = 5, 6 overwrite slots 0, 1
    assert (len(buffer), buffer.cursor) == (5, 2)
    assert buffer.reward.tolist() == [5, 6, 2, 3, 4]
    expected = transitions(5, 2)
    for field, values in expected.items():
        np.testing.assert_array_equal(getattr(buffer, field)[:2], values, err_msg=field)


def test_a_chunk_larger_than_the_free_space_wraps_in_one_add() -> None:
    buffer = ReplayBuffer(4, N, F)
    buffer.add(**transitions(0, 6))
    assert buffer.reward.tolist() == [4, 5, 2, 3]
    assert (len(buffer), buffer.cursor) == (4, 2)


def test_sampling_is_deterministic_given_the_rng() -> None:
    buffer = filled(50, 40)
    a = buffer.sample(16, np.random.default_rng(7))
    b = buffer.sample(16, np.random.default_rng(7))
    c = buffer.sample(16, np.random.default_rng(8))
    for field in FIELDS:
        assert torch.equal(getattr(a, field), getattr(b, field)), field
    assert not torch.equal(a.reward, c.reward)
    assert set(a.reward.tolist()) <= set(range(40))


def test_a_sample_is_padded_exactly_to_its_largest_row_count() -> None:
    buffer = filled(50, 40)
    rng = np.random.default_rng(3)
    widths = set()
    for _ in range(30):
        batch = buffer.sample(2, rng)
        t = batch.reward.numpy().astype(np.int64)
        n = int(max((1 + t % N).max(), (1 + (t + 2) % N).max()))
        widths.add(n)
        assert batch.obs.shape == (2, n, F) and batch.next_obs.shape == (2, n, F)
        assert batch.mask.shape == (2, n) and batch.next_mask.shape == (2, n)
        expected = transitions(0, 40)
        np.testing.assert_array_equal(batch.obs.numpy(), expected["obs"][t, :n])
        np.testing.assert_array_equal(batch.next_obs.numpy(), expected["next_obs"][t, :n])
        np.testing.assert_array_equal(batch.mask.numpy(), expected["mask"][t, :n])
        np.testing.assert_array_equal(batch.next_mask.numpy(), expected["next_mask"][t, :n])
        np.testing.assert_array_equal(batch.beta.numpy(), expected["beta"][t])
        np.testing.assert_array_equal(batch.action.numpy(), expected["action"][t])
        np.testing.assert_array_equal(batch.terminated.numpy(), expected["terminated"][t])
        np.testing.assert_array_equal(batch.discount.numpy(), expected["discount"][t])
        np.testing.assert_array_equal(batch.repeat.numpy(), expected["repeat"][t])
    assert len(widths) > 1, "the padding follows the batch"


def test_sample_dtypes() -> None:
    batch = filled(10, 10).sample(4, np.random.default_rng(0))
    assert batch.obs.dtype == batch.next_obs.dtype == torch.float32
    assert batch.mask.dtype == batch.next_mask.dtype == torch.bool
    assert batch.beta.dtype == batch.reward.dtype == batch.terminated.dtype == torch.float32
    assert batch.discount.dtype == torch.float32 and batch.repeat.dtype == torch.bool
    assert batch.action.dtype == torch.int64
    assert batch.mask.is_contiguous() and batch.next_mask.is_contiguous()
    assert batch.to(torch.device("cpu")) is batch


@pytest.mark.parametrize("count", [7, 13])  # part full, and wrapped around
def test_state_dict_round_trip(count: int) -> None:
    buffer = filled(10, count)
    file = io.BytesIO()
    torch.save(buffer.state_dict(), file)
    file.seek(0)
    restored = ReplayBuffer(10, N, F)
    restored.load_state_dict(torch.load(file, weights_only=True))
    assert (len(restored), restored.cursor) == (len(buffer), buffer.cursor)
    for field in FIELDS:
        np.testing.assert_array_equal(getattr(restored, field), getattr(buffer, field), field)
    a = buffer.sample(8, np.random.default_rng(1))
    b = restored.sample(8, np.random.default_rng(1))
    assert torch.equal(a.obs, b.obs) and torch.equal(a.reward, b.reward)
    buffer.add(**transitions(100, 2))
    restored.add(**transitions(100, 2))
    np.testing.assert_array_equal(restored.reward, buffer.reward)


def test_loading_into_a_different_capacity_is_a_config_error() -> None:
    state = filled(10, 4).state_dict()
    with pytest.raises(ConfigError, match="capacity"):
        ReplayBuffer(12, N, F).load_state_dict(state)
