"""The world's multi-agent step and its observation from any vehicle."""

from __future__ import annotations

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.scenarios import GenericEpisodes
from midas.sim import REWARD_TERMS, AgentSpec, EpisodeSpec, SimConfig, World
from midas.sim import kernels as K
from tests.sim.scenes import EAST_STRAIGHT, FAR_AWAY, NET, conflict_point, make_spec, world_with

N = SimConfig().max_agents
F = SimConfig().num_features
T = {name: q for q, name in enumerate(REWARD_TERMS)}


def _observe(world: World, vehicles: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    v = np.array(vehicles, np.int64)
    obs = np.full((world.num_worlds, v.shape[1], N, F), 7.0, np.float32)
    mask = np.ones((world.num_worlds, v.shape[1], N), np.bool_)
    world.observe_vehicles(v, obs, mask)
    return obs, mask


def _generic(seed: int, num_agents: int | None = None) -> EpisodeSpec:
    return GenericEpisodes(NET).draw(np.random.default_rng(seed), num_agents)


def _as_ego(spec: EpisodeSpec, k: int) -> EpisodeSpec:
    """The same scene with vehicle k in the ego's slot (the old ego becomes an agent)."""
    vehicles = spec.vehicles
    spare = max(a.agent_id for a in spec.agents) + 1
    ego = AgentSpec(vehicles[k].route, vehicles[k].start_s, vehicles[k].beta, 0)
    old_ego = AgentSpec(spec.ego.route, spec.ego.start_s, spec.ego.beta, spare)
    agents = [old_ego if i == 0 else v for i, v in enumerate(vehicles) if i != k]
    return EpisodeSpec(ego, tuple(agents), spare + 0.5, spec.seed)


@pytest.mark.parametrize("num_worlds", [1, 12])
def test_observing_from_the_ego_is_the_ego_observation(num_worlds: int) -> None:
    world = World(NET, num_worlds=num_worlds)
    world.reset([_generic(s, 20) for s in range(num_worlds)])
    rng = np.random.default_rng(0)
    for _ in range(40):
        obs, mask = _observe(world, [[0, -1]] * num_worlds)
        running = ~world.done
        np.testing.assert_array_equal(obs[running, 0], world.obs[running])
        np.testing.assert_array_equal(mask[running, 0], world.mask[running])
        assert (obs[:, 1] == 7.0).all() and mask[:, 1].all()  # −1: no vehicle, row left as it was
        world.step(rng.integers(0, 2, num_worlds))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_any_vehicle_observes_as_it_would_in_the_ego_slot(seed: int) -> None:
    spec = _generic(seed, 12)
    world = world_with(spec)
    ks = [1, 4, len(spec.vehicles) - 1]
    obs, mask = _observe(world, [ks])
    for m, k in enumerate(ks):
        as_ego = world_with(_as_ego(spec, k))
        np.testing.assert_array_equal(obs[0, m], as_ego.obs[0])
        np.testing.assert_array_equal(mask[0, m], as_ego.mask[0])
        # Its own row: at the origin, heading along x.
        np.testing.assert_array_equal(obs[0, m, 0, world.feature_slices["position"]], [0.0, 0.0])
        np.testing.assert_array_equal(obs[0, m, 0, world.feature_slices["heading"]], [1.0, 0.0])


def test_controlling_only_the_ego_is_the_single_agent_step() -> None:
    # Action noise on: the Oracle-driven agents' actions are flipped, the ego's never.
    cfg = SimConfig(action_noise=0.2)
    B = 8
    specs = [_generic(10 + b, 25) for b in range(B)]
    single, multi = World(NET, cfg, num_worlds=B), World(NET, cfg, num_worlds=B)
    single.reset(specs)
    multi.reset(specs)
    controlled = np.zeros((B, N), np.bool_)
    controlled[:, 0] = True
    actions = np.zeros((B, N), np.int64)
    rng = np.random.default_rng(3)
    compared = ended = 0
    for _ in range(220):
        was_running = ~single.done
        actions[:, 0] = rng.integers(0, 2, B)
        single.step(actions[:, 0])
        multi.step_vehicles(actions, controlled)
        np.testing.assert_array_equal(single.state.outcome, multi.state.outcome)
        # While the ego runs, every vehicle moves, leaves and is rewarded exactly alike.
        same = was_running & ~single.done
        for name in ("s", "active", "moving", "horizon", "ttc", "oracle_stop", "t"):
            np.testing.assert_array_equal(
                getattr(single.state, name)[same], getattr(multi.state, name)[same], err_msg=name
            )
        np.testing.assert_array_equal(
            single.state.bg_collisions[same], multi.state.bg_collisions[same]
        )
        np.testing.assert_array_equal(
            single.reward_terms[same], multi.vehicle_reward_terms[same, 0]
        )
        assert not multi.vehicle_reward_terms[:, 1:].any()  # Oracle-driven: no reward
        compared += int(same.sum())
        ended += int((was_running & single.done).sum())
        if single.done.all():
            break
    assert compared > 300 and ended == B


def _crossing(beta_a: float, beta_b: float, back: float = 12.0) -> EpisodeSpec:
    """Vehicles 0 and 1 turn left across each other inside t4 and reach the conflict point
    together (each starts ``back`` seconds-of-8.3-m/s before it, scaled by its own speed)."""
    cfg = SimConfig()
    s1, s2, _ = conflict_point("B10", "B11")
    da = back * cfg.speed(beta_a) / cfg.speed(0.0)
    db = back * cfg.speed(beta_b) / cfg.speed(0.0)
    a = (("B3", "B10", "B0"), NET.lane("B3").length + s1 - da, beta_a)
    b = (("B5", "B11", "B2"), NET.lane("B5").length + s2 - db, beta_b)
    return make_spec(a, [b])


def test_two_controlled_vehicles_that_collide_both_leave_with_the_collision_term() -> None:
    beta = (0.5, -0.5)
    world = world_with(_crossing(*beta))
    controlled = np.zeros((1, N), np.bool_)
    controlled[0, :2] = True
    go = np.ones((1, N), np.int64)
    steps = 0
    while world.vehicle_outcome[0, 0] == K.RUNNING:
        world.step_vehicles(go, controlled)
        steps += 1
        assert steps < 40
    assert world.vehicle_outcome[0, :2].tolist() == [K.COLLISION, K.COLLISION]
    assert not world.state.active[0, :2].any()
    assert world.state.outcome[0] == K.COLLISION
    assert world.state.bg_collisions[0] == 0  # both were controlled
    for k, b in enumerate(beta):
        terms = world.vehicle_reward_terms[0, k]
        assert terms[T["time"]] == pytest.approx(-0.05 * b - 0.15)
        assert terms[T["speed"]] == pytest.approx(0.5 * b + 1.5)
        assert terms[T["collision"]] == pytest.approx(-5 * b - 45)
        assert terms[T["timeout"]] == terms[T["stalemate"]] == terms[T["follow"]] == 0.0
    # The world is over: a further step changes nothing.
    t = int(world.state.t[0])
    world.step_vehicles(go, controlled)
    assert world.state.t[0] == t and not world.vehicle_reward_terms.any()


def test_oracle_vehicles_stop_for_controlled_ones_and_count_when_they_collide() -> None:
    # Vehicle 1 (Oracle-driven, fast) drives into vehicle 0 (controlled), which stands still.
    world = world_with(make_spec((EAST_STRAIGHT, 14.0, -1.0), [(EAST_STRAIGHT, 0.0, 1.0)]))
    controlled = np.zeros((1, N), np.bool_)
    controlled[0, 0] = True
    world.step_vehicles(np.zeros((1, N), np.int64), controlled)
    # The Oracle does not drive into a standing car: it stops behind it.
    for _ in range(60):
        world.step_vehicles(np.zeros((1, N), np.int64), controlled)
    assert world.vehicle_outcome[0, 0] == K.RUNNING and world.state.active[0, 1]
    # Two agents placed overlapping collide at once; the controlled one ends the episode.
    spec = make_spec((EAST_STRAIGHT, 10.0, 0.0), [(EAST_STRAIGHT, 11.0, 0.0), (FAR_AWAY, 0.0, 0.0)])
    world = world_with(spec)
    world.step_vehicles(np.ones((1, N), np.int64), controlled)
    assert world.vehicle_outcome[0, :3].tolist() == [K.COLLISION, K.COLLISION, K.RUNNING]
    assert world.state.bg_collisions[0] == 1
    assert world.state.outcome[0] == K.COLLISION


def test_controlled_vehicles_waiting_on_each_other_are_never_forced() -> None:
    # Both stop: the Oracle would break this standstill; the caller's stops are kept.
    world = world_with(_crossing(0.0, 0.0, back=3.0))
    controlled = np.zeros((1, N), np.bool_)
    controlled[0, :2] = True
    s0 = world.state.s[0, :2].copy()
    for _ in range(30):
        world.step_vehicles(np.zeros((1, N), np.int64), controlled)
        assert not world.action_taken[0, :2].any()
    np.testing.assert_array_equal(world.state.s[0, :2], s0)
    assert world.vehicle_reward_terms[0, 0, T["stalemate"]] == pytest.approx(-1.5)


def test_stalemate_breaker_never_forces_controlled_vehicles() -> None:
    n = 4
    w = np.full((n, n), -1.0)
    w[1, 2], w[2, 3], w[3, 1] = 0.5, 1.5, 0.7  # a cycle 1 → 2 → 3 → 1
    scratch = (np.zeros(n, np.int64), np.zeros(n, np.int64))
    active = np.ones(n, np.bool_)
    for controlled, expected in (
        ([False, False, False, False], [False, False, True, False]),  # the heaviest edge's source
        ([False, False, True, False], [False, False, False, True]),  # the next heaviest
        ([False, True, True, True], [False, False, False, False]),  # all controlled: nobody
    ):
        act = np.zeros(n, np.bool_)
        forced = np.zeros(n, np.bool_)
        K.break_stalemates(w, act, active, forced, *scratch, np.array(controlled))
        np.testing.assert_array_equal(forced, expected)


def test_a_vehicle_at_its_goal_leaves_and_the_others_go_on() -> None:
    route = ("F0", "C3")
    spec = make_spec((route, NET.route_length(route) - 3.0, 0.0), [(FAR_AWAY, 0.0, 0.0)])
    world = world_with(spec)
    controlled = np.zeros((1, N), np.bool_)
    controlled[0, :2] = True
    for _ in range(4):  # 3 m at 0.83 m per step, within the 0.5 m tolerance
        world.step_vehicles(np.ones((1, N), np.int64), controlled)
    assert world.vehicle_outcome[0, :2].tolist() == [K.SUCCESS, K.RUNNING]
    assert not world.state.active[0, 0] and world.state.active[0, 1]
    assert world.state.outcome[0] == K.RUNNING


def test_bad_multi_agent_inputs_raise_project_errors() -> None:
    world = world_with(make_spec((EAST_STRAIGHT, 0.0, 0.0), [(FAR_AWAY, 0.0, 0.0)]))
    ok_actions = np.zeros((1, N), np.int64)
    ok_controlled = np.zeros((1, N), np.bool_)
    ok_controlled[0, 1] = True
    with pytest.raises(ConfigError, match="actions must be a"):
        world.step_vehicles(np.full((1, N), 2), ok_controlled)
    with pytest.raises(ConfigError, match="actions must be a"):
        world.step_vehicles(np.zeros((1, N), np.float64), ok_controlled)
    with pytest.raises(ConfigError, match="controlled must be"):
        world.step_vehicles(ok_actions, ok_controlled.astype(np.int64))
    # Slot 5 is empty: a running world needs a controlled vehicle that runs.
    empty = np.zeros((1, N), np.bool_)
    empty[0, 5] = True
    with pytest.raises(ConfigError, match="none of its controlled vehicles"):
        world.step_vehicles(ok_actions, empty)
    with pytest.raises(ConfigError, match="vehicle slots"):
        _observe(world, [[N]])
    with pytest.raises(ConfigError, match="vehicles must be"):
        world.observe_vehicles(
            np.zeros(3, np.int64), np.zeros((1, 3, N, F), np.float32), np.zeros((1, 3, N), np.bool_)
        )
    with pytest.raises(ConfigError, match="obs must be"):
        world.observe_vehicles(
            np.zeros((1, 2), np.int64),
            np.zeros((1, 3, N, F), np.float32),
            np.zeros((1, 2, N), np.bool_),
        )
