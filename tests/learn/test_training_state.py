"""The counters and exploration state a resumed run restores are those a run can reach
(:func:`midas.learn.checkpoint.check_training_state`), each mutation refused naming its field."""

from __future__ import annotations

from typing import Any

import pytest
import torch

from midas.learn.checkpoint import check_training_state


def _state(**counters: int) -> dict[str, Any]:
    """A training state of 4 worlds, 400 steps, 40 of them taken."""
    return {
        "train_config": {"num_worlds": 4, "total_steps": 400},
        "sim_config": {},
        "num_rows": 26,
        "num_features": 31,
        "counters": {"env_steps": 40, "updates": 4, "episodes": 3, **counters},
        "episodes": {
            "length": torch.tensor([1, 2, 3, 4]),
            "return": torch.zeros(4),
            "kind": ["generic"] * 4,
            "explore_left": torch.tensor([0, 3, 0, 1]),
            "explore_action": torch.tensor([0, 1, 0, 1]),
        },
    }


def test_a_state_a_run_can_reach_is_taken() -> None:
    check_training_state(_state())
    check_training_state(_state(env_steps=400, episodes=400))  # the step that ends the run
    check_training_state(_state(env_steps=0, episodes=0, updates=0))


@pytest.mark.parametrize(
    "counters, match",
    [
        ({"env_steps": 42}, r"env_steps' \(42\) must be a multiple of train_config.num_worlds"),
        ({"env_steps": 404}, r"env_steps' \(404\) lies beyond the run's total_steps \(400\)"),
        ({"env_steps": 10**12}, "lies beyond the run's total_steps"),
        ({"episodes": 41}, r"episodes' \(41\) exceeds the 40 environment steps"),
    ],
)
def test_counters_a_run_cannot_reach_are_refused(counters: dict[str, int], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        check_training_state(_state(**counters))


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("explore_action", torch.tensor([0, 5, 0, 1]), "explore_action' must be 4 actions 0 or 1"),
        ("explore_left", torch.tensor([0, -1, 0, 1]), "explore_left' must be 4 integers ≥ 0"),
        ("explore_left", torch.tensor([0.0, 1.5, 0.0, 1.0]), "explore_left' must be 4 integers"),
        ("length", torch.tensor([1, -50, 3, 4]), "length' must be 4 integers ≥ 0"),
    ],
)
def test_exploration_state_a_run_cannot_reach_is_refused(
    field: str, value: torch.Tensor, match: str
) -> None:
    state = _state()
    state["episodes"][field] = value
    with pytest.raises(ValueError, match=match):
        check_training_state(state)
