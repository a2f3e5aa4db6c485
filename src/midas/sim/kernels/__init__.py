"""Compiled kernels of the batched world, one module per job; this package re-exports them.

- :mod:`~midas.sim.kernels.layout`: outcome codes, TTC hypotheses, reward and feature columns,
  each looked up by name in the tuple that orders it;
- :mod:`~midas.sim.kernels.hashing`: counter-hash noise (:func:`uniform_hash`);
- :mod:`~midas.sim.kernels.geometry`: poses along routes, the footprints' contact test;
- :mod:`~midas.sim.kernels.predict`: go-horizons, TTC tables, the Oracle, the gap to the car ahead;
- :mod:`~midas.sim.kernels.step`: the single- and multi-agent steps, with the stalemate breaker,
  action noise, motion and reward terms;
- :mod:`~midas.sim.kernels.observe`: the observation from any vehicle;
- :mod:`~midas.sim.kernels.load`: a packed episode into a world;
- :mod:`~midas.sim.kernels.drivers`: the batch drivers, serial and parallel.

Every kernel works on one world at a time (``*_world`` functions) and a driver loops over the
worlds, in parallel (``prange``) for large batches and serially for small ones. Worlds never read
each other's state, so world b of a batch evolves exactly as it would alone. State layout
(B worlds, N vehicle slots with the ego in slot 0, R route lanes, H horizon steps): see
:class:`midas.sim.state.WorldState`.

Numba's on-disk cache checks only the source file of the function it compiled: after editing one
of these modules (or :mod:`midas.roads.geometry`), a kernel of another module could load code
compiled with the old version. The cache therefore lives under a digest of all of them
(:func:`midas.io.kernel_sources_key`, :func:`midas.io.use_user_numba_cache`): other sources,
another directory.
"""

from midas.sim.kernels.drivers import (
    load_parallel,
    load_serial,
    observe_parallel,
    observe_serial,
    observe_vehicles_parallel,
    observe_vehicles_serial,
    predict_parallel,
    predict_serial,
    step_parallel,
    step_serial,
    step_vehicles_parallel,
    step_vehicles_serial,
)
from midas.sim.kernels.geometry import collides, route_pose
from midas.sim.kernels.hashing import uniform_hash, uniform_hash_batch
from midas.sim.kernels.layout import (
    CIRCLE,
    COLLISION,
    DRIVER_CAR_FOLLOWER,
    DRIVER_ORACLE,
    EMPTY,
    F_GAP,
    F_HEAD,
    F_POS,
    F_TTC,
    F_VEL,
    F_WP,
    HYP_CURRENT,
    HYP_GO_GO,
    HYP_GO_STOP,
    HYP_STOP_GO,
    HYPOTHESES,
    OUTCOMES,
    R_COLLISION,
    R_FOLLOW,
    R_SPEED,
    R_STALEMATE,
    R_TIME,
    R_TIMEOUT,
    RECTANGLE,
    RUNNING,
    SUCCESS,
    TIMEOUT,
)
from midas.sim.kernels.load import load_world, start_contacts
from midas.sim.kernels.observe import observe_world
from midas.sim.kernels.predict import fill_horizon_world, front_gap_world, predict_world
from midas.sim.kernels.step import break_stalemates, step_vehicles_world, step_world

__all__ = [
    "CIRCLE",
    "COLLISION",
    "DRIVER_CAR_FOLLOWER",
    "DRIVER_ORACLE",
    "EMPTY",
    "F_GAP",
    "F_HEAD",
    "F_POS",
    "F_TTC",
    "F_VEL",
    "F_WP",
    "HYPOTHESES",
    "HYP_CURRENT",
    "HYP_GO_GO",
    "HYP_GO_STOP",
    "HYP_STOP_GO",
    "OUTCOMES",
    "RECTANGLE",
    "RUNNING",
    "R_COLLISION",
    "R_FOLLOW",
    "R_SPEED",
    "R_STALEMATE",
    "R_TIME",
    "R_TIMEOUT",
    "SUCCESS",
    "TIMEOUT",
    "break_stalemates",
    "collides",
    "fill_horizon_world",
    "front_gap_world",
    "load_parallel",
    "load_serial",
    "load_world",
    "observe_parallel",
    "observe_serial",
    "observe_vehicles_parallel",
    "observe_vehicles_serial",
    "observe_world",
    "predict_parallel",
    "predict_serial",
    "predict_world",
    "route_pose",
    "start_contacts",
    "step_parallel",
    "step_serial",
    "step_vehicles_parallel",
    "step_vehicles_serial",
    "step_vehicles_world",
    "step_world",
    "uniform_hash",
    "uniform_hash_batch",
]
