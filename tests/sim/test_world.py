"""The batched world: motion along routes, goals, collisions, determinism, input validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from midas.errors import ConfigError, SpecError
from midas.planners import Oracle
from midas.scenarios import GenericEpisodes
from midas.sim import SimConfig, World
from midas.sim import kernels as K
from midas.sim.state import Constants
from midas.sim.world import set_simulator_threads
from tests.sim.scenes import EAST_STRAIGHT, FAR_AWAY, NET, go, make_spec, stop, world_with


def test_motion_follows_route_across_joins_at_desired_speed() -> None:
    world = world_with(make_spec((("B3", "B10", "B0"), 1.0, 0.5)))
    v = SimConfig().speed(0.5)
    for k in range(1, 20):
        world.step(go(world))
        s = 1.0 + k * v * 0.1
        x, y, h = NET.route_poses(("B3", "B10", "B0"), s)
        pose = world.poses()[0, 0]
        assert world.state.s[0, 0] == pytest.approx(s)
        assert pose[0] == pytest.approx(float(x), abs=1e-9)
        assert pose[1] == pytest.approx(float(y), abs=1e-9)
        assert math.cos(pose[2] - float(h)) == pytest.approx(1.0)


def test_stopped_vehicle_does_not_move_and_horizon_stays_exact() -> None:
    world = world_with(make_spec((EAST_STRAIGHT, 5.0, 0.0)))
    before = world.state.horizon.copy()
    world.step(stop(world))
    np.testing.assert_array_equal(world.state.horizon, before)
    for _ in range(7):
        world.step(go(world))
    st = world.state
    ks = np.arange(st.horizon.shape[2])
    x, y, _ = NET.route_poses(EAST_STRAIGHT, st.s[0, 0] + ks * st.speed[0, 0] * 0.1)
    np.testing.assert_allclose(st.horizon[0, 0, :, 0], x, atol=1e-9)
    np.testing.assert_allclose(st.horizon[0, 0, :, 1], y, atol=1e-9)


def test_ego_succeeds_at_the_end_of_its_route() -> None:
    route = ("F0", "C3")
    length = NET.route_length(route)
    world = world_with(make_spec((route, length - 3.0, 0.0)))
    steps = 0
    while not world.done[0]:
        world.step(go(world))
        steps += 1
    assert world.state.outcome[0] == K.SUCCESS
    assert bool(world.terminated[0]) and not bool(world.truncated[0])
    # 3 m at 0.83 m per step, within the 0.5 m goal tolerance: 3 steps.
    assert steps == math.ceil((3.0 - 0.5) / 0.83)


def test_agents_leave_at_their_goal() -> None:
    spec = make_spec((FAR_AWAY, 0.0, 0.0), [(("F0",), 11.0, 0.0)])
    world = world_with(spec)
    for _ in range(4):
        world.step(go(world))
    assert not world.state.active[0, 1]
    assert world.state.bg_collisions[0] == 0


def test_timeout_truncates() -> None:
    world = world_with(make_spec((EAST_STRAIGHT, 0.0, 0.0)), SimConfig(max_steps=5))
    for _ in range(5):
        world.step(stop(world))
    assert world.state.outcome[0] == K.TIMEOUT
    assert bool(world.truncated[0]) and not bool(world.terminated[0])
    t = world.state.t[0]
    world.step(go(world))  # finished worlds stay as they are
    assert world.state.t[0] == t


def test_collision_between_agents_is_counted_and_removes_both() -> None:
    spec = make_spec((FAR_AWAY, 0.0, 0.0), [(EAST_STRAIGHT, 10.0, 0.0), (EAST_STRAIGHT, 11.0, 0.0)])
    world = world_with(spec)
    world.step(go(world))
    assert world.state.bg_collisions[0] == 2
    assert not world.state.active[0, 1:3].any()
    assert world.state.outcome[0] == K.RUNNING


def test_ego_collision_ends_the_episode() -> None:
    # A slow agent ahead never stops for the fast ego behind it, which always goes.
    spec = make_spec((EAST_STRAIGHT, 0.0, 1.0), [(EAST_STRAIGHT, 12.0, -1.0)])
    world = world_with(spec)
    while not world.done[0]:
        world.step(go(world))
    assert world.state.outcome[0] == K.COLLISION
    assert bool(world.terminated[0])


@pytest.mark.parametrize("shape", ["circle", "rectangle"])
def test_collision_geometry(shape: str) -> None:
    cfg = SimConfig(collision_shape=shape)
    geom = Constants.build(NET, cfg)
    d = cfg.collision_distance
    if shape == "circle":
        assert K.collides(geom, 0.0, 0.0, 0.0, d - 1e-6, 0.0, 1.0)
        assert not K.collides(geom, 0.0, 0.0, 0.0, d + 1e-6, 0.0, 1.0)
    else:
        # Grown by half the 1 m margin, two 2 m squares touch at 3 m side by side, and at
        # 3·√2 m corner to corner when both are turned by 45°.
        assert K.collides(geom, 0.0, 0.0, 0.0, 3.0 - 1e-6, 0.0, 0.0)
        assert not K.collides(geom, 0.0, 0.0, 0.0, 3.0 + 1e-6, 0.0, 0.0)
        q = math.pi / 4
        assert K.collides(geom, 0.0, 0.0, q, 3.0 * math.sqrt(2) - 1e-6, 0.0, q)
        assert not K.collides(geom, 0.0, 0.0, q, 3.0 * math.sqrt(2) + 1e-6, 0.0, q)


def _run(world: World, steps: int) -> list[np.ndarray]:
    oracle = Oracle()
    trace = []
    for _ in range(steps):
        world.step(oracle.act(world))
        trace.append(
            np.concatenate(
                [
                    world.poses().reshape(world.num_worlds, -1),
                    world.reward_terms,
                    world.state.outcome[:, None],
                    world.obs.reshape(world.num_worlds, -1),
                ],
                axis=1,
            )
        )
    return trace


def test_same_seed_same_trajectories() -> None:
    cfg = SimConfig(action_noise=0.1)
    gen = GenericEpisodes(NET, cfg)
    traces = []
    for _ in range(2):
        rng = np.random.default_rng(7)
        world = World(NET, cfg, num_worlds=4)
        world.reset([gen.draw(rng) for _ in range(4)])
        traces.append(_run(world, 120))
    for a, b in zip(*traces, strict=True):
        np.testing.assert_array_equal(a, b)


def test_world_in_a_batch_equals_the_same_episode_alone() -> None:
    cfg = SimConfig(action_noise=0.1)
    gen = GenericEpisodes(NET, cfg)
    rng = np.random.default_rng(3)
    specs = [gen.draw(rng, num_agents=20) for _ in range(64)]
    batch = World(NET, cfg, num_worlds=64)
    assert batch._step is K.step_parallel
    batch.reset(specs)
    alone = World(NET, cfg, num_worlds=1)
    assert alone._step is K.step_serial
    alone.load(0, specs[0])
    for a, b in zip(_run(batch, 150), _run(alone, 150), strict=True):
        np.testing.assert_array_equal(a[0], b[0])


def test_parallel_kernels_give_the_same_worlds_on_one_thread() -> None:
    """``set_simulator_threads``: a process sharing the cores keeps to its share (the trainer's
    and ``--threads``'s validation and evaluations); the worlds do not depend on it."""
    import numba

    cfg = SimConfig(action_noise=0.1)
    gen = GenericEpisodes(NET, cfg)
    specs = [gen.draw(np.random.default_rng(s), num_agents=20) for s in range(16)]
    before = numba.get_num_threads()
    traces = []
    try:
        for threads in (1, numba.config.NUMBA_NUM_THREADS):
            set_simulator_threads(threads)
            assert numba.get_num_threads() == threads
            world = World(NET, cfg, num_worlds=16)
            assert world._step is K.step_parallel
            world.reset(specs)
            traces.append(_run(world, 100))
        set_simulator_threads(10_000)  # more than numba has: all of them
        assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
    finally:
        numba.set_num_threads(before)
    for a, b in zip(*traces, strict=True):
        np.testing.assert_array_equal(a, b)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ConfigError, match="threads must be a positive integer"):
            set_simulator_threads(bad)  # type: ignore[arg-type]


def test_action_noise_changes_behaviour_deterministically() -> None:
    gen = GenericEpisodes(NET)
    specs = [gen.draw(np.random.default_rng(s), num_agents=25) for s in range(8)]
    outcomes = []
    for p in (0.0, 0.5):
        world = World(NET, SimConfig(action_noise=p), num_worlds=8)
        world.reset(specs)
        trace = _run(world, 40)
        outcomes.append(np.stack(trace))
    assert not np.array_equal(outcomes[0], outcomes[1])


def test_uniform_hash_is_uniform_and_keyed() -> None:
    seed = np.uint64(12345)
    draws = np.array([K.uniform_hash(seed, t, i) for t in range(200) for i in range(26)])
    assert draws.min() >= 0.0 and draws.max() < 1.0
    assert abs(draws.mean() - 0.5) < 0.02
    assert K.uniform_hash(seed, 3, 4) != K.uniform_hash(np.uint64(12346), 3, 4)
    assert K.uniform_hash(seed, 3, 4) == K.uniform_hash(seed, 3, 4)


def test_bad_inputs_raise_project_errors() -> None:
    with pytest.raises(ConfigError, match="num_worlds"):
        World(NET, num_worlds=0)
    world = World(NET, num_worlds=2)
    with pytest.raises(ConfigError, match="shape"):
        world.step(np.ones(3, np.int64))
    with pytest.raises(ConfigError, match="0 \\(stop\\) or 1 \\(go\\)"):
        world.step(np.array([1, 2]))
    with pytest.raises(ConfigError, match="2 episode specs"):
        world.reset([make_spec((EAST_STRAIGHT, 0.0, 0.0))])
    with pytest.raises(SpecError, match="ego: field 'route'"):
        world.load(0, make_spec((("I0", "F0"), 0.0, 0.0)))
    with pytest.raises(SpecError, match="start_s"):
        world.load(0, make_spec((("I0",), 99.0, 0.0)))
    with pytest.raises(ConfigError, match="out of range"):
        world.load(5, make_spec((EAST_STRAIGHT, 0.0, 0.0)))


def test_a_world_without_an_episode_is_over_but_neither_terminated_nor_truncated() -> None:
    world = World(NET, num_worlds=3)
    assert (world.state.outcome == K.EMPTY).all()
    assert world.done.all() and not world.terminated.any() and not world.truncated.any()
    world.load(1, make_spec((EAST_STRAIGHT, 0.0, 0.5)))
    np.testing.assert_array_equal(world.done, [True, False, True])
    np.testing.assert_array_equal(world.truncated, [False, False, False])


def test_restore_refuses_a_snapshot_the_worlds_cannot_hold_and_changes_nothing() -> None:
    world = world_with(make_spec((EAST_STRAIGHT, 0.0, 0.0)), SimConfig())
    good = world.snapshot()
    before = world.snapshot()
    max_agents = world.config.max_agents
    cases = {
        "route_lane": lambda s: s["route_lane"].fill(10_000),
        "route_n": lambda s: s["route_n"].fill(0),
        "lane_slot": lambda s: s["lane_slot"].fill(99),
        "outcome": lambda s: s["outcome"].fill(99),
        "num_agents": lambda s: s["num_agents"].fill(max_agents),
        "beta": lambda s: s["beta"].fill(50.0),
        "speed": lambda s: s["speed"].fill(np.nan),
    }
    for field, damage in cases.items():
        bad = {k: v.copy() for k, v in good.items()}
        damage(bad)
        with pytest.raises(ConfigError, match=f"'{field}'"):
            world.restore(bad)
        for k, v in world.snapshot().items():
            np.testing.assert_array_equal(v, before[k])
    missing = {k: v for k, v in good.items() if k != "t"}
    with pytest.raises(ConfigError, match="lacks field 't'"):
        world.restore(missing)
    world.restore(good)


@pytest.mark.parametrize("parallel", [False, True])
def test_load_packed_equals_load_world_by_world(parallel: bool) -> None:
    """A batch reload from a pack leaves every array as loading the same specs one at a time,
    whatever the worlds held before (empty slots keep what ``load`` keeps)."""
    specs = [GenericEpisodes(NET).draw(np.random.default_rng(k)) for k in range(12)]
    one, many = (World(NET, SimConfig(), num_worlds=10, parallel=parallel) for _ in range(2))
    for w in (one, many):
        w.reset(specs[2:12])
        for _ in range(15):
            w.step(Oracle().act(w))
    worlds, episodes = np.array([7, 0, 3, 9, 1, 4, 8, 2, 5]), np.array([0, 1, 5, 2, 3, 4, 0, 1, 9])
    for b, e in zip(worlds, episodes, strict=True):
        one.load(int(b), specs[e])
    many.load_packed(worlds, episodes, many.pack(specs))
    expect, got = one.snapshot(), many.snapshot()
    for name in expect:
        np.testing.assert_array_equal(got[name], expect[name], err_msg=name)
    np.testing.assert_array_equal(many.vehicle_outcome, one.vehicle_outcome)
    for _ in range(20):
        one.step(Oracle().act(one))
        many.step(Oracle().act(many))
    for name, value in one.snapshot().items():
        np.testing.assert_array_equal(many.snapshot()[name], value, err_msg=name)


def test_load_packed_refuses_bad_indices() -> None:
    world = World(NET, SimConfig(), num_worlds=3)
    pack = world.pack([make_spec((EAST_STRAIGHT, 0.0, 0.0))])
    for worlds, episodes, message in (
        ([0, 0], [0, 0], "distinct"),
        ([3], [0], "distinct indices in"),
        ([0], [1], "episodes must be indices"),
        ([0.5], [0], "integer arrays"),
    ):
        with pytest.raises(ConfigError, match=message):
            world.load_packed(np.array(worlds), np.array(episodes), pack)
    other = World(NET, SimConfig(max_agents=8), num_worlds=1).pack([])
    with pytest.raises(ConfigError, match="under this config"):
        world.load_packed(np.array([0]), np.array([0]), other)
