"""Snapshots of the batched world: copies of every array that determines its future (for
checkpoints) and their restore, each value checked before any reaches the compiled kernels."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.sim import kernels as K
from midas.sim.config import SimConfig
from midas.sim.spec import AGENT_DRIVERS, MAX_REACTION_STEPS
from midas.sim.state import Buffers, WorldState

#: The read-outs a snapshot holds beside every field of :class:`~midas.sim.state.WorldState`:
#: the ego's, and each vehicle's own outcome and standstill count under the multi-agent step.
SNAPSHOT_READOUTS: tuple[str, ...] = (
    "obs",
    "mask",
    "reward_terms",
    "action_taken",
    "vehicle_outcome",
    "vehicle_stalemate",
    "vehicle_partner",
)


def take_snapshot(state: WorldState, buffers: Buffers) -> dict[str, NDArray[Any]]:
    """Copies of every field of ``state``, then of the read-outs :data:`SNAPSHOT_READOUTS` of
    ``buffers``."""
    arrays = {name: getattr(state, name).copy() for name in WorldState._fields}
    arrays.update({name: getattr(buffers, name).copy() for name in SNAPSHOT_READOUTS})
    return arrays


def restore_snapshot(
    state: WorldState,
    buffers: Buffers,
    snapshot: dict[str, NDArray[Any]],
    config: SimConfig,
    num_lanes: int,
) -> None:
    """Put ``state`` and ``buffers`` back as :func:`take_snapshot` found them (same B and
    ``config``; route lanes index a map of ``num_lanes`` lanes).

    Every array is checked before any is copied, so that a snapshot from a damaged or
    hand-made file never reaches the compiled kernels: shapes and dtypes, the route indices
    within the map and the routes, outcomes among the known ones, finite positions.

    Raises:
        ConfigError: naming the first field that does not fit; the worlds are unchanged.
    """
    names = [*WorldState._fields, *SNAPSHOT_READOUTS]
    arrays: dict[str, NDArray[Any]] = {}
    for name in ("driver", "reaction", "decisions"):
        if name not in snapshot:
            # A snapshot from before agents had drivers: every agent an Oracle without delay.
            snapshot = {**snapshot, name: np.zeros_like(getattr(state, name))}
    if "vehicle_outcome" not in snapshot:
        # A snapshot from before it held the multi-agent step's outcomes (of single-ego runs,
        # which never read them): every slot empty.
        snapshot = {
            **snapshot,
            "vehicle_outcome": np.full_like(buffers.vehicle_outcome, K.EMPTY),
            "vehicle_stalemate": np.zeros_like(buffers.vehicle_stalemate),
        }
    if "vehicle_partner" not in snapshot:  # from before it held the collisions' partners
        snapshot = {**snapshot, "vehicle_partner": np.full_like(buffers.vehicle_partner, -1)}
    for name in names:
        target = getattr(state if name in WorldState._fields else buffers, name)
        if name not in snapshot:
            raise ConfigError(f"snapshot lacks field {name!r}")
        source = np.asarray(snapshot[name])
        if source.shape != target.shape or source.dtype != target.dtype:
            raise ConfigError(
                f"snapshot field {name!r} is {source.dtype} {source.shape}, the world's "
                f"{target.dtype} {target.shape}"
            )
        arrays[name] = source
    _check_values(arrays, config, num_lanes)
    for name, source in arrays.items():
        target = getattr(state if name in WorldState._fields else buffers, name)
        target[...] = source


def _check_values(a: dict[str, NDArray[Any]], config: SimConfig, lanes: int) -> None:
    """The value checks of :func:`restore_snapshot` (shapes and dtypes already fit)."""
    R = config.max_route_lanes
    route_n, lane_slot, route_lane = a["route_n"], a["lane_slot"], a["route_lane"]
    if route_n.min(initial=1) < 1 or route_n.max(initial=1) > R:
        raise ConfigError(f"snapshot field 'route_n' outside 1…{R}")
    if lane_slot.min(initial=0) < 0 or (lane_slot >= route_n).any():
        raise ConfigError("snapshot field 'lane_slot' outside its route")
    used = np.arange(R)[None, None, :] < route_n[..., None]
    if (route_lane[used] < 0).any() or (route_lane[used] >= lanes).any():
        raise ConfigError(f"snapshot field 'route_lane' outside the map's {lanes} lanes")
    for name in ("outcome", "vehicle_outcome"):
        if not np.isin(a[name], (K.RUNNING, K.SUCCESS, K.COLLISION, K.TIMEOUT, K.EMPTY)).all():
            raise ConfigError(f"snapshot field {name!r} holds an unknown outcome")
    if (a["vehicle_stalemate"] < 0).any():
        raise ConfigError("snapshot field 'vehicle_stalemate' below 0")
    partner = a["vehicle_partner"]
    if ((partner < -1) | (partner >= config.max_agents)).any():
        raise ConfigError(f"snapshot field 'vehicle_partner' outside −1 … {config.max_agents - 1}")
    if (a["agent_id"] < -1).any() or (a["t"] < 0).any():
        raise ConfigError("snapshot fields 'agent_id' or 't' out of range")
    agents = config.max_agents - 1
    if (a["num_agents"] < 0).any() or (a["num_agents"] > agents).any():
        raise ConfigError(f"snapshot field 'num_agents' outside 0…{agents}")
    if not np.isin(a["driver"], np.arange(len(AGENT_DRIVERS))).all():
        raise ConfigError("snapshot field 'driver' holds an unknown driver")
    if a["reaction"].min(initial=0) < 0 or a["reaction"].max(initial=0) > MAX_REACTION_STEPS:
        raise ConfigError(f"snapshot field 'reaction' outside 0…{MAX_REACTION_STEPS}")
    if (np.abs(a["beta"]) > 1.0).any():
        raise ConfigError("snapshot field 'beta' outside [−1, 1]")
    for name in ("route_start", "s", "speed", "beta", "priority", "horizon", "obs"):
        if not np.isfinite(a[name]).all():
            raise ConfigError(f"snapshot field {name!r} holds NaN or inf")
