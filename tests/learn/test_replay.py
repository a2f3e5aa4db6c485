"""The replay buffer: ring overwrite, seeded sampling, trimmed padding, checkpoint round trip."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from midas.errors import ConfigError
from midas.learn.replay import PRESENT_ROWS, PrioritizedReplayBuffer, ReplayBuffer
from midas.learn.replay import TRANSITION_FIELDS as FIELDS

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


def test_a_state_holds_the_observations_present_rows_only() -> None:
    """Absent rows are zeros, so a state keeps the rows its masks mark, in order, and loads back
    to the whole arrays (as a state of whole observations, written before, still does)."""
    buffer = filled(10, 13)
    state = buffer.state_dict()
    assert "obs" not in state and "next_obs" not in state
    present = buffer.mask.sum()
    assert state["obs_rows"].shape == (present, F) and present < buffer.mask.size
    np.testing.assert_array_equal(state["obs_rows"][:, 0], buffer.obs[buffer.mask][:, 0])
    whole = {k: v for k, v in state.items() if not k.endswith("_rows")}
    whole |= {f: torch.from_numpy(getattr(buffer, f).copy()) for f in ("obs", "next_obs")}
    for saved in (state, whole):
        restored = ReplayBuffer(10, N, F)
        restored.load_state_dict(saved)
        for field in FIELDS:
            np.testing.assert_array_equal(getattr(restored, field), getattr(buffer, field), field)


def test_observations_with_a_nonzero_absent_row_are_saved_whole() -> None:
    buffer = filled(10, 7)
    buffer.next_obs[2, N - 1, 0] = 5.0  # row N − 1 of transition 2 is absent (1 + 4 rows marked)
    assert not buffer.next_mask[2, N - 1]
    state = buffer.state_dict()
    assert "next_obs" in state and "next_obs_rows" not in state and "obs_rows" in state
    restored = ReplayBuffer(10, N, F)
    restored.load_state_dict(state)
    np.testing.assert_array_equal(restored.next_obs, buffer.next_obs)


@pytest.mark.parametrize("field", ["obs", "next_obs"])
def test_present_rows_that_do_not_match_their_mask_are_refused(field: str) -> None:
    state = filled(10, 7).state_dict()
    mask = PRESENT_ROWS[field]
    flipped = state[mask].clone()
    flipped[0, N - 1] = not bool(flipped[0, N - 1])
    target = filled(10, 3)
    before = target.obs.copy()
    for changed in ({mask: flipped}, {f"{field}_rows": state[f"{field}_rows"][1:]}):
        with pytest.raises(ConfigError, match=f"replay field '{field}' does not fit"):
            target.load_state_dict(state | changed)
    np.testing.assert_array_equal(target.obs, before)
    del state[f"{field}_rows"]
    with pytest.raises(ConfigError, match=f"lacks {field}"):
        target.load_state_dict(state)


def test_loading_into_a_different_capacity_is_a_config_error() -> None:
    state = filled(10, 4).state_dict()
    with pytest.raises(ConfigError, match="capacity"):
        ReplayBuffer(12, N, F).load_state_dict(state)


# ---------------------------------------------------------------- prioritized replay


def prioritized(count: int, alpha: float = 0.5, capacity: int = 10) -> PrioritizedReplayBuffer:
    buffer = PrioritizedReplayBuffer(capacity, N, F, alpha)
    buffer.add(**transitions(0, count))
    return buffer


def test_new_transitions_get_the_largest_priority_so_far() -> None:
    buffer = prioritized(3)
    np.testing.assert_array_equal(buffer.priority[:3], [1.0, 1.0, 1.0])
    # (|δ| + 0.001)^0.5: 3.999 → 2.0, 0.0 → 0.0316…, 0.249 → 0.5
    buffer.update_priorities(np.array([0, 1, 2]), np.array([-3.999, 0.0, 0.249]))
    np.testing.assert_allclose(buffer.priority[:3], [2.0, 0.001**0.5, 0.5], rtol=1e-12)
    assert buffer.max_priority == pytest.approx(2.0)
    buffer.add(**transitions(3, 2))
    np.testing.assert_allclose(buffer.priority[3:5], [2.0, 2.0])
    # A smaller TD error later does not lower the largest priority new transitions get.
    buffer.update_priorities(np.array([0]), np.array([0.0]))
    assert buffer.max_priority == pytest.approx(2.0)


def test_a_transition_drawn_twice_keeps_its_last_priority() -> None:
    buffer = prioritized(3, alpha=1.0)
    buffer.update_priorities(np.array([1, 1]), np.array([0.999, 2.999]))
    assert buffer.priority[1] == pytest.approx(3.0)


def test_prioritized_draws_and_weights_by_hand() -> None:
    """Priorities 1, 2, 3, 4 (α = 1): cumulative 1, 3, 6, 10; the draws u·10 pick the first
    cumulative sum above them; wᵢ = (4·pᵢ/10)^−β over the batch's largest."""
    buffer = prioritized(4, alpha=1.0)
    buffer.update_priorities(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]) - 0.001)
    u = np.random.default_rng(7).random(6) * 10
    expected = np.array([0 if x < 1 else 1 if x < 3 else 2 if x < 6 else 3 for x in u])
    batch = buffer.sample(6, np.random.default_rng(7), beta=0.5)
    assert batch.index is not None and batch.weight is not None
    np.testing.assert_array_equal(batch.index, expected)
    np.testing.assert_array_equal(batch.reward.numpy(), expected.astype(np.float32))
    raw = (4 * (expected + 1) / 10) ** -0.5
    np.testing.assert_allclose(batch.weight.numpy(), raw / raw.max(), rtol=1e-6)
    assert batch.weight.dtype == torch.float32


def test_prioritized_draws_follow_the_priorities() -> None:
    buffer = prioritized(4, alpha=1.0)
    buffer.update_priorities(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]) - 0.001)
    batch = buffer.sample(40_000, np.random.default_rng(0), beta=1.0)
    assert batch.index is not None
    share = np.bincount(batch.index, minlength=4) / 40_000
    np.testing.assert_allclose(share, [0.1, 0.2, 0.3, 0.4], atol=0.01)
    # β = 1 undoes the drawing exactly: wᵢ·P(i) is the same for every transition.
    assert batch.weight is not None
    scaled = batch.weight.numpy() * (batch.index + 1)
    np.testing.assert_allclose(scaled, scaled[0], rtol=1e-6)


def test_uniform_batches_carry_no_weights() -> None:
    batch = filled(10, 5).sample(4, np.random.default_rng(0))
    assert batch.weight is None and batch.index is None


def test_prioritized_state_dict_round_trip() -> None:
    buffer = prioritized(13, capacity=10)
    buffer.update_priorities(np.arange(10), np.linspace(0, 5, 10))
    file = io.BytesIO()
    torch.save(buffer.state_dict(), file)
    file.seek(0)
    restored = PrioritizedReplayBuffer(10, N, F, 0.5)
    restored.load_state_dict(torch.load(file, weights_only=True))
    np.testing.assert_array_equal(restored.priority, buffer.priority)
    assert restored.max_priority == buffer.max_priority
    a = buffer.sample(8, np.random.default_rng(3), beta=0.4)
    b = restored.sample(8, np.random.default_rng(3), beta=0.4)
    assert a.index is not None and b.index is not None and a.weight is not None
    np.testing.assert_array_equal(a.index, b.index)
    assert b.weight is not None and torch.equal(a.weight, b.weight)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda s: s.pop("priority"), "no priorities"),
        (lambda s: s.update(priority=s["priority"][:2]), "do not fit"),
        (lambda s: s.update(priority=s["priority"].float()), "do not fit"),
        (lambda s: s["priority"].__setitem__(1, float("nan")), "finite and positive"),
        (lambda s: s["priority"].__setitem__(1, 0.0), "finite and positive"),
        (lambda s: s.update(max_priority=0.5), "below its largest"),
        (lambda s: s.update(max_priority="big"), "max_priority"),
    ],
)
def test_bad_saved_priorities_are_refused_and_change_nothing(change, message) -> None:  # type: ignore[no-untyped-def]
    state = prioritized(5).state_dict()
    state["priority"][0] = 3.0
    state["max_priority"] = 3.0
    change(state)
    target = prioritized(2)
    before = (target.size, target.priority.copy(), target.reward.copy())
    with pytest.raises(ConfigError, match=message):
        target.load_state_dict(state)
    assert target.size == before[0]
    np.testing.assert_array_equal(target.priority, before[1])
    np.testing.assert_array_equal(target.reward, before[2])


def test_a_uniform_buffers_state_cannot_resume_a_prioritized_one() -> None:
    with pytest.raises(ConfigError, match="trained without priority_alpha"):
        PrioritizedReplayBuffer(10, N, F, 0.5).load_state_dict(filled(10, 4).state_dict())
