"""The batched world: B independent worlds × N vehicle slots, stepped by compiled kernels.

One step of every world (dt = 0.1 s):

1. every non-ego agent takes its driver's action (``AgentSpec.driver``): the Oracle's, computed
   from the TTC tables of the state the step starts from, or the Car Follower's, from the gap to
   the car ahead; the ego takes the action given to :meth:`World.step`;
2. the stalemate breaker forces one agent of every waiting cycle to go;
3. action noise flips each agent's action with probability ``SimConfig.action_noise``;
4. vehicles that go advance v·dt along their routes (across lane joins); a vehicle reaching the
   end of its route has reached its goal: an agent leaves the world, the ego succeeds;
5. collisions: the ego's ends the episode; two agents that collide are counted (the background
   collision count) and removed;
6. the ego's reward terms; the time limit;
7. prediction for the next step: go-horizons, TTC tables, the Oracle's decisions, the gap to the
   car ahead of the ego; then, when asked, the ego's observation.

:meth:`World.step_vehicles` is the multi-agent step: the caller drives any set of vehicles, each
with its own outcome and reward; :meth:`World.observe_vehicles` observes from any vehicle.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.roads.network import RoadNetwork
from midas.sim import kernels as K
from midas.sim.config import SimConfig
from midas.sim.loading import RouteTable, write_vehicles
from midas.sim.snapshot import restore_snapshot, take_snapshot
from midas.sim.spec import EpisodeSpec
from midas.sim.state import Buffers, Constants, EpisodePack, WorldState, feature_slices
from midas.validate import require_memory

#: Batches of at least this many worlds are stepped with the parallel kernels.
PARALLEL_MIN_WORLDS = 8


def world_bytes(config: SimConfig) -> int:
    """The bytes one world's arrays take under ``config`` (its state and buffers)."""
    one = (*WorldState.empty(1, config), *Buffers.empty(1, config))
    return sum(a.nbytes for a in one)


def set_simulator_threads(threads: int) -> None:
    """Threads of the parallel kernels in this thread (at most numba's ``NUMBA_NUM_THREADS``,
    by default one per core). A process that shares the cores with others should keep to its
    share: the kernels' workers wait for each other at every step, and beside a busy core that
    wait adds to the work (``benchmarks/RESULTS.md``, "Sharing the cores", has the
    measurement). Results do not depend on it: worlds never
    read each other's state.
    """
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ConfigError(f"threads must be a positive integer, got {threads!r}")
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]


OUTCOMES = K.OUTCOMES

__all__ = ["OUTCOMES", "PARALLEL_MIN_WORLDS", "World", "WorldState", "set_simulator_threads"]


class World:
    """B independent worlds on one road network, stepped together.

    Args:
        network: The road network.
        config: Simulator settings.
        num_worlds: B.
        parallel: Use the multi-threaded kernels; default: when B ≥ ``PARALLEL_MIN_WORLDS``.

    After :meth:`reset` or :meth:`load` and after each :meth:`step`, the state holds the TTC tables
    and the Oracle's decisions for the next step, and :attr:`obs`, :attr:`mask` and
    :attr:`ego_beta` hold the ego's observation (when ``observe`` was requested).
    """

    def __init__(
        self,
        network: RoadNetwork,
        config: SimConfig | None = None,
        num_worlds: int = 1,
        parallel: bool | None = None,
    ) -> None:
        if not isinstance(num_worlds, int) or num_worlds < 1:
            raise ConfigError(f"num_worlds must be a positive integer, got {num_worlds!r}")
        self.network = network
        self.config = config if config is not None else SimConfig()
        self.num_worlds = num_worlds
        cfg = self.config
        require_memory(f"{num_worlds:,} worlds", num_worlds * world_bytes(cfg))
        self.state = WorldState.empty(num_worlds, cfg)
        use_parallel = num_worlds >= PARALLEL_MIN_WORLDS if parallel is None else parallel
        if use_parallel:
            self._predict, self._step, self._observe = (
                K.predict_parallel,
                K.step_parallel,
                K.observe_parallel,
            )
            self._step_vehicles, self._observe_vehicles = (
                K.step_vehicles_parallel,
                K.observe_vehicles_parallel,
            )
        else:
            self._predict, self._step, self._observe = (
                K.predict_serial,
                K.step_serial,
                K.observe_serial,
            )
            self._step_vehicles, self._observe_vehicles = (
                K.step_vehicles_serial,
                K.observe_vehicles_serial,
            )
        #: The kernels take these three records whole (:mod:`midas.sim.state`); the public
        #: arrays below are fields of ``_buffers``, never replaced.
        self._buffers = Buffers.empty(num_worlds, cfg)
        self._constants = Constants.build(network, cfg)
        self._routes = RouteTable(network, cfg.max_route_lanes)
        self._kernel_args = (self.state, self._buffers, self._constants)
        self.feature_slices: dict[str, slice] = feature_slices(cfg)
        buf = self._buffers
        #: (B, N, F) float32: the ego's observation rows, ego first, then agents nearest first.
        self.obs = buf.obs
        #: (B, N) bool: which rows of :attr:`obs` hold a vehicle.
        self.mask = buf.mask
        #: (B, len(REWARD_TERMS)) float64: the reward terms of the last step.
        self.reward_terms = buf.reward_terms
        #: (B, N) bool: the action each vehicle executed in the last step (True = go).
        self.action_taken = buf.action_taken
        #: (B, N) int8: each vehicle's own outcome under :meth:`step_vehicles` (codes of
        #: ``OUTCOMES``; 4 for an empty slot): running while in the world, success once it reached
        #: its goal, collision, timeout. :meth:`step` leaves it as :meth:`load` set it.
        self.vehicle_outcome = buf.vehicle_outcome
        #: (B, N, len(REWARD_TERMS)) float64: each controlled vehicle's reward terms of the last
        #: :meth:`step_vehicles` (zero for the others).
        self.vehicle_reward_terms = buf.vehicle_reward_terms
        self._vehicle_stalemate = buf.vehicle_stalemate
        self.vehicle_partner = buf.vehicle_partner
        self._all = np.ones(num_worlds, np.bool_)

    # ------------------------------------------------------------------ set-up
    def load(self, world: int, spec: EpisodeSpec, *, validate: bool = True) -> None:
        """Start episode ``spec`` in world ``world`` (the other worlds are untouched)."""
        if not 0 <= world < self.num_worlds:
            raise ConfigError(f"world index {world} out of range [0, {self.num_worlds})")
        if validate:
            spec.validate(self.network, self.config)
        self._write_spec(world, spec)
        which = np.zeros(self.num_worlds, np.bool_)
        which[world] = True
        # One world: the serial kernel, which does not wake the thread pool.
        K.predict_serial(*self._kernel_args, which, True)

    def reset(self, specs: Sequence[EpisodeSpec], *, validate: bool = True) -> None:
        """Start one episode in every world (``len(specs)`` must equal B)."""
        if len(specs) != self.num_worlds:
            raise ConfigError(f"reset needs {self.num_worlds} episode specs, got {len(specs)}")
        for b, spec in enumerate(specs):
            if validate:
                spec.validate(self.network, self.config)
            self._write_spec(b, spec)
        self._predict(*self._kernel_args, self._all, True)

    def _write_spec(self, b: int, spec: EpisodeSpec) -> None:
        """Start ``spec`` in world b: its vehicles (:func:`~midas.sim.loading.write_vehicles`),
        the world's counters and read-outs; the caller then predicts."""
        st = self.state
        write_vehicles(st, b, spec, self.config, self._routes)
        st.moving[b] = st.active[b]
        st.t[b] = 0
        st.outcome[b] = K.RUNNING
        st.bg_collisions[b] = 0
        st.stalemate_count[b] = 0
        self.reward_terms[b] = 0.0
        self.action_taken[b] = False
        self.vehicle_outcome[b] = K.EMPTY
        self.vehicle_outcome[b, : len(spec.vehicles)] = K.RUNNING
        self.vehicle_reward_terms[b] = 0.0
        self._vehicle_stalemate[b] = 0
        self.vehicle_partner[b] = -1

    def pack(self, specs: Sequence[EpisodeSpec], *, validate: bool = True) -> EpisodePack:
        """The episodes ``specs`` written once as state arrays, for :meth:`load_packed`."""
        pack = EpisodePack.empty(len(specs), self.config)
        for e, spec in enumerate(specs):
            if validate:
                spec.validate(self.network, self.config)
            write_vehicles(pack, e, spec, self.config, self._routes)
        return pack

    def start_contacts(self, pack: EpisodePack) -> NDArray[np.int64]:
        """(E, 2): for each episode of ``pack`` (of :meth:`pack`), the first pair of its
        vehicles (indices in ``EpisodeSpec.vehicles``, 0 the ego) whose footprints touch where
        they start, or (−1, −1). One compiled pass over the episodes."""
        found = np.full((pack.num_episodes, 2), -1, np.int64)
        K.start_contacts(pack, self._constants, found)
        return found

    def load_packed(
        self, worlds: NDArray[np.integer], episodes: NDArray[np.integer], pack: EpisodePack
    ) -> None:
        """Start episode ``episodes[m]`` of ``pack`` in world ``worlds[m]``, for every m, in one
        compiled call (the other worlds are untouched): the same state as :meth:`load` of the
        same specs, world by world.

        Args:
            worlds: (M,) distinct world indices.
            episodes: (M,) indices into ``pack``.
            pack: From :meth:`pack` of a World with this one's config.
        """
        w = np.asarray(worlds)
        e = np.asarray(episodes)
        if (
            w.ndim != 1
            or e.shape != w.shape
            or w.dtype.kind not in "iu"
            or e.dtype.kind not in "iu"
        ):
            raise ConfigError("worlds and episodes must be 1-D integer arrays of one length")
        if not isinstance(pack, EpisodePack) or pack.route_start.shape[1:] != (
            self.config.max_agents,
            self.config.max_route_lanes + 1,
        ):
            raise ConfigError("pack must be an EpisodePack of World.pack under this config")
        if w.size == 0:
            return
        if w.min() < 0 or w.max() >= self.num_worlds or np.unique(w).size != w.size:
            raise ConfigError(f"worlds must be distinct indices in [0, {self.num_worlds})")
        if e.min() < 0 or e.max() >= pack.num_episodes:
            raise ConfigError(f"episodes must be indices in [0, {pack.num_episodes})")
        load = K.load_parallel if w.size >= PARALLEL_MIN_WORLDS else K.load_serial
        load(*self._kernel_args, w.astype(np.int64), e.astype(np.int64), pack)

    # ------------------------------------------------------------------ stepping
    def step(
        self, ego_action: NDArray[np.integer] | Sequence[int], *, observe: bool = True
    ) -> None:
        """Advance every running world by one step; finished worlds stay as they are.

        Args:
            ego_action: (B,) ego actions, 0 = stop, 1 = go.
            observe: Also compute the ego's observation for the next step.
        """
        actions = np.asarray(ego_action)
        if actions.shape != (self.num_worlds,):
            raise ConfigError(
                f"ego_action must have shape ({self.num_worlds},), got {actions.shape}"
            )
        if not np.all((actions == 0) | (actions == 1)):
            raise ConfigError("ego actions must be 0 (stop) or 1 (go)")
        self._step(*self._kernel_args, np.ascontiguousarray(actions, np.int64), observe)

    def step_vehicles(
        self,
        actions: NDArray[np.integer] | NDArray[np.bool_],
        controlled: NDArray[np.bool_],
        *,
        every_vehicle: bool = False,
    ) -> None:
        """The multi-agent step: advance every running world by one step, the caller driving the
        vehicles of ``controlled``.

        Controlled vehicles take their actions as given (action noise and the stalemate breaker
        leave them alone); the other vehicles act by the Oracle. A vehicle that reaches its goal
        leaves the world (:attr:`vehicle_outcome` success), as does every vehicle of a colliding
        pair (collision; the Oracle-driven ones count in ``state.bg_collisions``). Each controlled
        vehicle that was running gets the reward terms of :class:`~midas.sim.config.RewardConfig`
        in :attr:`vehicle_reward_terms`, with its own β, its own stalemate count and the car
        ahead on its own route; at the time limit the running ones time out. A world's episode is
        over when none of its controlled vehicles is running; ``state.outcome`` then reads
        timeout if one timed out, else collision if one collided, else success. Nothing is
        observed: call :meth:`observe_vehicles`. (:meth:`snapshot` holds each vehicle's outcome and
        standstill count too, not the reward terms: they are the step's output.)

        A vehicle that collides records the slot it hit in :attr:`vehicle_partner`.

        Args:
            actions: (B, N) integers, 0 = stop, 1 = go, for every slot (read where controlled).
            controlled: (B, N) bool: the vehicles the caller drives; every running world must
                have one that is running (unless ``every_vehicle``).
            every_vehicle: A fleet's evaluation: every vehicle counts as a controlled one does
                for the episode's end (each running vehicle times out at the limit; the episode
                is over when no vehicle runs), so that a world may run with none controlled.
        """
        B, N = self.num_worlds, self.config.max_agents
        a = np.asarray(actions)
        c = np.asarray(controlled)
        if a.shape != (B, N) or a.dtype.kind not in "iub" or not np.all((a == 0) | (a == 1)):
            raise ConfigError(f"actions must be a ({B}, {N}) array of integers, each 0 or 1")
        if c.shape != (B, N) or c.dtype != np.bool_:
            raise ConfigError(f"controlled must be a ({B}, {N}) bool array")
        st = self.state
        running = st.outcome == K.RUNNING
        driven = (c & (self.vehicle_outcome == K.RUNNING)).any(axis=1)
        if not every_vehicle and (running & ~driven).any():
            b = int(np.flatnonzero(running & ~driven)[0])
            raise ConfigError(f"world {b} is running but none of its controlled vehicles is")
        self._step_vehicles(
            *self._kernel_args,
            np.ascontiguousarray(a, np.int64),
            np.ascontiguousarray(c),
            bool(every_vehicle),
        )

    def observe(self, which: NDArray[np.bool_] | None = None) -> None:
        """Compute the ego's observation into :attr:`obs` and :attr:`mask` (for ``which`` worlds)."""
        self._observe(*self._kernel_args, self._all if which is None else which)

    def observe_vehicles(
        self,
        vehicles: NDArray[np.integer],
        obs: NDArray[np.float32],
        mask: NDArray[np.bool_],
    ) -> None:
        """Observations from any vehicles, each in its own frame, batched over worlds.

        Vehicle ``vehicles[b, m]`` of world b observes as the ego does in :attr:`obs` (itself in
        row 0, then the vehicles in its range, nearest first; the same features, scales and TTC
        hypotheses, with itself in the ego's place) into ``obs[b, m]`` and ``mask[b, m]``. A vehicle
        that has left the world observes from where it left; −1 leaves its row as it is (a fleet's
        empty slots cost nothing).

        Args:
            vehicles: (B, M) integer slots in [−1, N).
            obs: (B, M, N, F) float32, written.
            mask: (B, M, N) bool, written.
        """
        B, N, F = self.num_worlds, self.config.max_agents, self.config.num_features
        v = np.asarray(vehicles)
        if v.ndim != 2 or v.shape[0] != B or v.dtype.kind not in "iu":
            raise ConfigError(f"vehicles must be a ({B}, M) integer array, got {v.dtype} {v.shape}")
        if v.size and (v.min() < -1 or v.max() >= N):
            raise ConfigError(f"vehicle slots must lie in [-1, {N}) (−1: none)")
        M = v.shape[1]
        for name, array, shape, dtype in (
            ("obs", obs, (B, M, N, F), np.float32),
            ("mask", mask, (B, M, N), np.bool_),
        ):
            if (
                not isinstance(array, np.ndarray)
                or array.shape != shape
                or array.dtype != dtype
                or not array.flags.c_contiguous
            ):
                raise ConfigError(f"{name} must be a C-contiguous {np.dtype(dtype)} array {shape}")
        self._observe_vehicles(*self._kernel_args, np.ascontiguousarray(v, np.int64), obs, mask)

    # ------------------------------------------------------------------ snapshots
    def snapshot(self) -> dict[str, NDArray[Any]]:
        """Copies of every array that determines the future of the worlds (for checkpoints):
        :func:`midas.sim.snapshot.take_snapshot`."""
        return take_snapshot(self.state, self._buffers)

    def restore(self, snapshot: dict[str, NDArray[Any]]) -> None:
        """Put the worlds back in the state of :meth:`snapshot` (same B and config).

        Every array is checked before any is copied, so that a snapshot from a damaged or
        hand-made file never reaches the compiled kernels: shapes and dtypes, the route indices
        within the map and the routes, outcomes among the known ones, finite positions
        (:func:`midas.sim.snapshot.restore_snapshot`).

        Raises:
            ConfigError: naming the first field that does not fit; the worlds are unchanged.
        """
        restore_snapshot(self.state, self._buffers, snapshot, self.config, len(self.network.lanes))

    # ------------------------------------------------------------------ read-outs
    @property
    def ego_beta(self) -> NDArray[np.float64]:
        """(B,) the ego's driver type."""
        return self.state.beta[:, 0]

    @property
    def reward(self) -> NDArray[np.float64]:
        """(B,) the ego's reward of the last step: the sum of :attr:`reward_terms`."""
        return np.asarray(self.reward_terms.sum(axis=1))

    @property
    def terminated(self) -> NDArray[np.bool_]:
        """(B,) the episode ended by success or the ego's collision."""
        o = self.state.outcome
        return np.asarray((o == K.SUCCESS) | (o == K.COLLISION))

    @property
    def truncated(self) -> NDArray[np.bool_]:
        """(B,) the episode reached the time limit."""
        return np.asarray(self.state.outcome == K.TIMEOUT)

    @property
    def done(self) -> NDArray[np.bool_]:
        """(B,) the episode is over."""
        return np.asarray(self.state.outcome != K.RUNNING)

    def poses(self) -> NDArray[np.float64]:
        """(B, N, 3) copy of the current x, y (metres) and heading (radians, unwrapped) of every
        slot; only slots with ``state.active`` hold a vehicle."""
        return self.state.horizon[:, :, 0, :].copy()
