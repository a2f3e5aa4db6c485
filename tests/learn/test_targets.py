"""TD targets of every variant against hand-computed values, and greedy head-averaged actions."""

from __future__ import annotations

import pytest
import torch
from torch.testing import assert_close

from midas.errors import ConfigError
from midas.learn.networks import greedy_actions
from midas.learn.targets import TDRule, next_values, td_targets
from midas.names import TD_VARIANTS

# Two next observations; Q[b, head, action].
#   b = 0: current heads  Q₀ = [1, 3] (greedy 1), Q₁ = [4, 2] (greedy 0)
#          lagged heads   Q̄₀ = [2, 3],            Q̄₁ = [0.5, 7]
#   b = 1: current heads  Q₀ = [0, -1] (greedy 0), Q₁ = [-2, 5] (greedy 1)
#          lagged heads   Q̄₀ = [4, -1],            Q̄₁ = [6, -3]
Q_NEXT = torch.tensor([[[1.0, 3.0], [4.0, 2.0]], [[0.0, -1.0], [-2.0, 5.0]]])
Q_NEXT_LAGGED = torch.tensor([[[2.0, 3.0], [0.5, 7.0]], [[4.0, -1.0], [6.0, -3.0]]])

NEXT_VALUES = {
    # maxₐ Q̄ᵢ: b0 [max(2, 3), max(0.5, 7)] = [3, 7]; b1 [max(4, -1), max(6, -3)] = [4, 6]
    "dqn": [[3.0, 7.0], [4.0, 6.0]],
    # Q̄ᵢ at head i's own greedy action: b0 [Q̄₀(1), Q̄₁(0)] = [3, 0.5]; b1 [Q̄₀(0), Q̄₁(1)] = [4, -3]
    "double": [[3.0, 0.5], [4.0, -3.0]],
    # minᵢ maxₐ Q̄ᵢ for both heads: b0 min(3, 7) = 3; b1 min(4, 6) = 4
    "clipped": [[3.0, 3.0], [4.0, 4.0]],
    # min(Q̄₀ at head 1's greedy action, Q̄₁ at head 0's): b0 min(Q̄₀(0), Q̄₁(1)) = min(2, 7) = 2;
    # b1 min(Q̄₀(1), Q̄₁(0)) = min(-1, 6) = -1. (Without the cross, min of "double" would give
    # 0.5 and -3; with it but no min, [2, 7] and [-1, 6].)
    "twin": [[2.0, 2.0], [-1.0, -1.0]],
}


def test_every_variant_is_covered() -> None:
    assert set(NEXT_VALUES) == set(TD_VARIANTS)


@pytest.mark.parametrize("variant", TD_VARIANTS)
def test_next_values_by_hand(variant: str) -> None:
    assert_close(next_values(variant, Q_NEXT, Q_NEXT_LAGGED), torch.tensor(NEXT_VALUES[variant]))


def test_twin_cross_evaluates_the_heads() -> None:
    """Head 0's lagged copy evaluates head 1's greedy action and vice versa: with the lagged
    copies agreeing with the current heads except where the other head's action is read, the
    target follows exactly those entries."""
    q_next = torch.tensor([[[0.0, 1.0], [1.0, 0.0]]])  # head 0 picks 1, head 1 picks 0
    lagged = torch.tensor([[[-5.0, 9.0], [9.0, 8.0]]])  # Q̄₀(head 1's 0) = -5, Q̄₁(head 0's 1) = 8
    assert_close(next_values("twin", q_next, lagged), torch.tensor([[-5.0, -5.0]]))
    lagged = torch.tensor([[[7.0, 9.0], [9.0, -4.0]]])  # Q̄₀(0) = 7, Q̄₁(1) = -4
    assert_close(next_values("twin", q_next, lagged), torch.tensor([[-4.0, -4.0]]))


REWARD = torch.tensor([1.0, -2.0])
TERMINATED = torch.tensor([0.0, 1.0])
GAMMA = 0.5
# y = r + γ (1 − terminated) · next: b0 = 1 + 0.5 · next; b1 ends, so y = r = -2 for both heads.
TARGETS = {
    "dqn": [[2.5, 4.5], [-2.0, -2.0]],
    "double": [[2.5, 1.25], [-2.0, -2.0]],
    "clipped": [[2.5, 2.5], [-2.0, -2.0]],
    "twin": [[2.0, 2.0], [-2.0, -2.0]],
}


@pytest.mark.parametrize("variant", TD_VARIANTS)
def test_td_targets_by_hand(variant: str) -> None:
    y = td_targets(TDRule(variant), Q_NEXT, Q_NEXT_LAGGED, REWARD, TERMINATED, GAMMA)
    assert_close(y, torch.tensor(TARGETS[variant]))


@pytest.mark.parametrize("variant", TD_VARIANTS)
def test_termination_may_be_bool_and_stops_bootstrapping_only_where_set(variant: str) -> None:
    as_bool = td_targets(TDRule(variant), Q_NEXT, Q_NEXT_LAGGED, REWARD, TERMINATED.bool(), GAMMA)
    assert_close(as_bool, torch.tensor(TARGETS[variant]))
    never = td_targets(TDRule(variant), Q_NEXT, Q_NEXT_LAGGED, REWARD, torch.zeros(2), GAMMA)
    nxt = torch.tensor(NEXT_VALUES[variant])
    assert_close(never, REWARD[:, None] + GAMMA * nxt)
    always = td_targets(TDRule(variant), Q_NEXT, Q_NEXT_LAGGED, REWARD, torch.ones(2), GAMMA)
    assert_close(always, REWARD[:, None].expand(-1, 2))


@pytest.mark.parametrize("variant", TD_VARIANTS)
def test_targets_carry_no_gradient(variant: str) -> None:
    q_next = Q_NEXT.clone().requires_grad_(True)
    lagged = Q_NEXT_LAGGED.clone().requires_grad_(True)
    y = td_targets(TDRule(variant), q_next, lagged, REWARD, TERMINATED, GAMMA)
    assert not y.requires_grad


def test_unknown_variant_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="choose one of"):
        next_values("triple", Q_NEXT, Q_NEXT_LAGGED)


def test_greedy_actions_average_the_heads() -> None:
    # b0: head 0 prefers stop (1 > 0) a little, head 1 prefers go (3 > 0) a lot: mean [0.5, 1.5]
    #     → go, though head 0 alone says stop. (With two actions, heads that agree make the mean
    #     agree too, so the mean can differ from one head only.)
    # b1: head 0 prefers go a lot, head 1 stop a little: mean [0.5, 1.5] → go, as head 0.
    # b2: both prefer stop → stop.
    q = torch.tensor(
        [
            [[1.0, 0.0], [0.0, 3.0]],
            [[0.0, 3.0], [1.0, 0.0]],
            [[2.0, 1.0], [5.0, -1.0]],
        ]
    )
    actions = greedy_actions(q)
    assert actions.dtype == torch.int64
    assert actions.tolist() == [1, 1, 0]
    assert q[:, 0].argmax(dim=1).tolist() == [0, 1, 0]


# The consistent operator: b0 is a repeat (action 1), b1 is not. b0's lagged values of action 1
# are Q̄₀ = 3, Q̄₁ = 7; twin and clipped take min = 3 for both heads, dqn and double each head's.
REPEAT = torch.tensor([True, False])
ACTION = torch.tensor([1, 0])
CONSISTENT_B0 = {"dqn": [3.0, 7.0], "double": [3.0, 7.0], "clipped": [3.0, 3.0], "twin": [3.0, 3.0]}


@pytest.mark.parametrize("variant", TD_VARIANTS)
def test_consistent_operator_by_hand(variant: str) -> None:
    consistent = TDRule(variant, consistent_bellman=True)
    y = td_targets(consistent, Q_NEXT, Q_NEXT_LAGGED, REWARD, TERMINATED, GAMMA, REPEAT, ACTION)
    b0 = [1.0 + GAMMA * v for v in CONSISTENT_B0[variant]]
    assert_close(y, torch.tensor([b0, TARGETS[variant][1]]))
    # Without repeats it is the plain target.
    none = td_targets(
        consistent,
        Q_NEXT,
        Q_NEXT_LAGGED,
        REWARD,
        TERMINATED,
        GAMMA,
        torch.zeros(2, dtype=torch.bool),
        ACTION,
    )
    assert_close(none, torch.tensor(TARGETS[variant]))
    with pytest.raises(ConfigError, match="actions taken"):
        td_targets(consistent, Q_NEXT, Q_NEXT_LAGGED, REWARD, TERMINATED, GAMMA, REPEAT)
    # Without the consistent operator the repeats are plain transitions.
    plain = td_targets(TDRule(variant), Q_NEXT, Q_NEXT_LAGGED, REWARD, TERMINATED, GAMMA, REPEAT)
    assert_close(plain, torch.tensor(TARGETS[variant]))


def test_per_transition_discounts() -> None:
    """n-step transitions: each bootstraps with its own γᵐ."""
    discount = torch.tensor([0.25, 0.5])
    y = td_targets(TDRule("dqn"), Q_NEXT, Q_NEXT_LAGGED, REWARD, torch.zeros(2), discount)
    # b0: 1 + 0.25 · [3, 7]; b1: -2 + 0.5 · [4, 6]
    assert_close(y, torch.tensor([[1.75, 2.75], [0.0, 1.0]]))


TWIN_CONSISTENT = TDRule("twin", consistent_bellman=True)


def test_a_standing_still_fixed_point_is_r_over_one_minus_gamma() -> None:
    """Iterating the consistent target on a repeat of reward r converges to r / (1 − γ), whatever
    the other action is worth; the plain target converges to r + γ · max instead."""
    q = torch.tensor([[[0.0, 10.0], [0.0, 10.0]]])  # Q(s, stop) = 0, Q(s, go) = 10, both heads
    r, gamma = torch.tensor([-0.15]), 0.99
    stop, repeat = torch.tensor([0]), torch.tensor([True])
    for _ in range(3000):
        y = td_targets(TWIN_CONSISTENT, q, q, r, torch.zeros(1), gamma, repeat, stop)
        q = q.clone()
        q[0, :, 0] = y[0]
    assert_close(q[0, :, 0], torch.full((2,), -15.0), atol=1e-3, rtol=0)


def test_the_fixed_point_target_of_a_repeat_by_hand() -> None:
    """A repeat that does not terminate gets r / (1 − γᵐ); the others their usual target."""
    reward = torch.tensor([-0.15, -1.65, 1.0])
    repeat = torch.tensor([True, True, False])
    terminated = torch.tensor([0.0, 0.0, 0.0])
    discount = torch.tensor([0.99, 0.99**3, 0.5])
    q = torch.zeros(3, 2, 2)
    q[2] = torch.tensor([[1.0, 3.0], [4.0, 2.0]])
    rule = TDRule("dqn", consistent_bellman=True, repeat_fixed_point=True)
    y = td_targets(
        rule, q, q, reward, terminated, discount, repeat, torch.zeros(3, dtype=torch.long)
    )
    assert_close(y[0], torch.full((2,), -15.0))
    assert_close(y[1], torch.full((2,), -1.65 / (1 - 0.99**3)))
    assert_close(y[2], torch.tensor([1.0 + 0.5 * 3.0, 1.0 + 0.5 * 4.0]))
    ended = td_targets(
        rule, q, q, reward, torch.ones(3), discount, repeat, torch.zeros(3, dtype=torch.long)
    )
    assert_close(ended, reward[:, None].expand(-1, 2))


# Advantage learning: the lagged Q-values of s are Q_NEXT_LAGGED's, the actions taken b0 stop,
# b1 go. The lagged gaps maxₐ′ Q̄ᵢ(s, a′) − Q̄ᵢ(s, a): b0 head 0 3 − 2 = 1, head 1 7 − 0.5 = 6.5;
# b1 head 0 4 − (−1) = 5, head 1 6 − (−3) = 9.
AL_ACTION = torch.tensor([0, 1])
AL_GAPS = [[1.0, 6.5], [5.0, 9.0]]


@pytest.mark.parametrize("variant", TD_VARIANTS)
def test_advantage_learning_by_hand(variant: str) -> None:
    rule = TDRule(variant, advantage_learning=0.5)
    y = td_targets(
        rule,
        Q_NEXT,
        Q_NEXT_LAGGED,
        REWARD,
        TERMINATED,
        GAMMA,
        action=AL_ACTION,
        q_lagged=Q_NEXT_LAGGED,
    )
    plain = torch.tensor(TARGETS[variant])
    assert_close(y, plain - 0.5 * torch.tensor(AL_GAPS))
    # The greedy action's target is the plain one (its lagged gap is 0).
    greedy = Q_NEXT_LAGGED.argmax(dim=2)[:, 0]
    y = td_targets(
        rule,
        Q_NEXT,
        Q_NEXT_LAGGED,
        REWARD,
        TERMINATED,
        GAMMA,
        action=greedy,
        q_lagged=Q_NEXT_LAGGED,
    )
    assert_close(y[:, 0], plain[:, 0])
    with pytest.raises(ConfigError, match="advantage learning needs"):
        td_targets(rule, Q_NEXT, Q_NEXT_LAGGED, REWARD, TERMINATED, GAMMA)


def test_advantage_learning_widens_the_gap_by_one_over_one_minus_alpha() -> None:
    """One state, two terminal actions (stop earns 0, go 1): iterating the advantage-learning
    targets gives Q(go) = 1 and Q(stop) = −α/(1 − α), a gap of 1/(1 − α) instead of 1."""
    alpha = 0.75
    q = torch.zeros(1, 2, 2)
    done = torch.ones(1)
    for _ in range(200):
        new = q.clone()
        for a, r in ((0, 0.0), (1, 1.0)):
            y = td_targets(
                TDRule("twin", advantage_learning=alpha),
                q,
                q,
                torch.tensor([r]),
                done,
                0.99,
                action=torch.tensor([a]),
                q_lagged=q,
            )
            new[0, :, a] = y[0]
        q = new
    assert_close(q[0, :, 1], torch.ones(2))
    assert_close(q[0, :, 0], torch.full((2,), -alpha / (1 - alpha)), atol=1e-5, rtol=0)


def test_the_pessimistic_rule_acts_on_the_heads_minimum() -> None:
    # b0: head 0 values going far above stopping (5 > 1), head 1 below (0 < 2): the mean
    #     [1.5, 2.5] goes; the minimum per action [1, 0] stops.
    # b1: both heads value going more (4 > 1, 3 > 2): the minimum [1, 3] goes too.
    # b2: both prefer stop: both rules stop.
    q = torch.tensor(
        [
            [[1.0, 5.0], [2.0, 0.0]],
            [[1.0, 4.0], [2.0, 3.0]],
            [[2.0, 1.0], [5.0, -1.0]],
        ]
    )
    assert greedy_actions(q, "mean").tolist() == [1, 1, 0]
    assert greedy_actions(q, "min").tolist() == [0, 1, 0]
    with pytest.raises(ConfigError, match="action_heads must be one of mean, min"):
        greedy_actions(q, "max")


def test_the_rule_is_the_run_s_settings_passed_whole() -> None:
    from midas.learn.config import preset

    config = preset("cpu", "midas", loss="huber", consistent_bellman=True, advantage_learning=0.25)
    assert TDRule.of(config) == TDRule("twin", "huber", True, False, 0.25)
