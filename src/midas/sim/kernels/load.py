# mypy: disable-error-code="no-untyped-def"
"""Loading: a packed episode (:class:`midas.sim.state.EpisodePack`) into a world.

:func:`load_world` writes what :meth:`midas.sim.world.World.load` writes for the same episode,
field by field, so that a batch of worlds reloads in one compiled call.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from midas.sim.kernels.geometry import collides, route_pose
from midas.sim.kernels.layout import EMPTY, RUNNING

if TYPE_CHECKING:
    from midas.sim.state import Buffers, Constants, EpisodePack, WorldState


@njit(cache=True)
def load_world(st: WorldState, buf: Buffers, b: int, pack: EpisodePack, e: int) -> None:
    """Start episode e of ``pack`` in world b: its vehicles, the world's counters and read-outs
    (the caller then fills the horizons and predicts). As ``World.load``, a slot past the
    episode's vehicles keeps its priority, TTC threshold, driver and reaction delay (no kernel
    reads them there)."""
    n_slots = st.active.shape[1]
    for i in range(n_slots):
        active = pack.active[e, i]
        st.active[b, i] = active
        st.moving[b, i] = active
        st.agent_id[b, i] = pack.agent_id[e, i]
        st.route_n[b, i] = pack.route_n[e, i]
        st.route_lane[b, i] = pack.route_lane[e, i]
        st.route_start[b, i] = pack.route_start[e, i]
        st.s[b, i] = pack.s[e, i]
        st.lane_slot[b, i] = pack.lane_slot[e, i]
        st.speed[b, i] = pack.speed[e, i]
        st.beta[b, i] = pack.beta[e, i]
        if active:
            st.priority[b, i] = pack.priority[e, i]
            st.ttc_threshold[b, i] = pack.ttc_threshold[e, i]
            st.driver[b, i] = pack.driver[e, i]
            st.reaction[b, i] = pack.reaction[e, i]
        buf.vehicle_outcome[b, i] = RUNNING if active else EMPTY
        buf.vehicle_partner[b, i] = -1
    st.seed[b] = pack.seed[e]
    st.t[b] = 0
    st.outcome[b] = RUNNING
    st.bg_collisions[b] = 0
    st.stalemate_count[b] = 0
    st.num_agents[b] = pack.num_agents[e]
    buf.reward_terms[b] = 0.0
    buf.action_taken[b] = False
    buf.vehicle_reward_terms[b] = 0.0
    buf.vehicle_stalemate[b] = 0


@njit(cache=True)
def start_contacts(pack: EpisodePack, c: Constants, found: np.ndarray) -> None:
    """For each episode e of ``pack``, the first pair of vehicle slots (i < j) whose footprints
    touch where they start, into ``found[e]`` ((−1, −1): none). A data set is checked with it at
    load: vehicles on top of each other would collide at the first step."""
    n_episodes, n_slots = pack.active.shape
    x = np.empty(n_slots)
    y = np.empty(n_slots)
    h = np.empty(n_slots)
    for e in range(n_episodes):
        found[e, 0] = -1
        found[e, 1] = -1
        for i in range(n_slots):
            if pack.active[e, i]:
                x[i], y[i], h[i], _ = route_pose(
                    c.lane_params,
                    pack.route_lane[e, i],
                    pack.route_start[e, i],
                    pack.route_n[e, i],
                    pack.lane_slot[e, i],
                    pack.s[e, i],
                )
        done = False
        for i in range(n_slots):
            if done or not pack.active[e, i]:
                continue
            for j in range(i + 1, n_slots):
                if pack.active[e, j] and collides(c, x[i], y[i], h[i], x[j], y[j], h[j]):
                    found[e, 0] = i
                    found[e, 1] = j
                    done = True
                    break
