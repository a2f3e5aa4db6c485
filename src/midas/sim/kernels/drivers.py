# mypy: disable-error-code="no-untyped-def"
"""Batch drivers: each loops one per-world kernel over the worlds, in parallel (``prange``) for
large batches and serially for small ones.

Every driver takes the World's records whole, ``(state, buffers, constants)``
(:mod:`midas.sim.state`), then the arguments of the call. A step runs step, prediction and
observation world by world in one loop: worlds are independent, so this equals three loops over
the batch, with one parallel region (and one dispatch) instead of three.
"""

from __future__ import annotations

from typing import Any

from numba import njit, prange

from midas.sim.kernels.layout import RUNNING
from midas.sim.kernels.load import load_world
from midas.sim.kernels.observe import new_scene, observe_world
from midas.sim.kernels.predict import fill_horizon_world, predict_world
from midas.sim.kernels.step import step_vehicles_world, step_world


@njit(cache=True)
def observe_ego(st, buf, c, b):
    """The ego's observation of world b into ``buf.obs[b]`` and ``buf.mask[b]``, afresh."""
    new_scene(buf, b)
    observe_world(st, buf, c, b, 0, buf.obs[b], buf.mask[b])


def _make_drivers(parallel: bool):
    loop = prange if parallel else range

    def predict_batch(st, buf, c, which, observe):
        """For the worlds of ``which`` ((B,) bool), just loaded: the go-horizons from scratch, the
        prediction, then, with ``observe``, the ego's observation into ``buf.obs`` and
        ``buf.mask``."""
        for b in loop(which.shape[0]):
            if which[b]:
                fill_horizon_world(st, c, b)
                predict_world(st, buf, c, b)
                if observe:
                    observe_ego(st, buf, c, b)

    def load_batch(st, buf, c, worlds, episodes, pack):
        """Episode ``episodes[m]`` of ``pack`` into world ``worlds[m]`` ((M,) int64 each, the
        worlds distinct), then as :func:`predict_batch` with the observation."""
        for m in loop(worlds.shape[0]):
            b = worlds[m]
            load_world(st, buf, b, pack, episodes[m])
            fill_horizon_world(st, c, b)
            predict_world(st, buf, c, b)
            observe_ego(st, buf, c, b)

    def step_batch(st, buf, c, ego_action, observe):
        """The single-agent step of every world, the ego taking ``ego_action`` ((B,) int64); then,
        for each world that was running, the prediction for the next step and, with ``observe``,
        the ego's observation."""
        for b in loop(ego_action.shape[0]):
            running = st.outcome[b] == RUNNING
            step_world(st, buf, c, b, ego_action[b])
            if running:
                predict_world(st, buf, c, b)
                if observe:
                    observe_ego(st, buf, c, b)

    def observe_batch(st, buf, c, which):
        """The ego's observation into ``buf.obs`` and ``buf.mask`` for the worlds of ``which``."""
        for b in loop(which.shape[0]):
            if which[b]:
                observe_ego(st, buf, c, b)

    def step_vehicles_batch(st, buf, c, actions, controlled, every_vehicle):
        """The multi-agent step of every world (``actions`` (B, N) int64 for the vehicles of
        ``controlled`` (B, N) bool; ``every_vehicle``: a fleet's evaluation), then the
        prediction of each world that was running."""
        for b in loop(actions.shape[0]):
            running = st.outcome[b] == RUNNING
            step_vehicles_world(st, buf, c, b, actions[b], controlled[b], every_vehicle)
            if running:
                predict_world(st, buf, c, b)

    def observe_vehicles_batch(st, buf, c, observers, obs, mask):
        """Observations from vehicles ``observers`` ((B, M) int64; −1: none, its row not
        written) into ``obs`` ((B, M, N, F) float32) and ``mask`` ((B, M, N) bool); the observers
        of a world share its vehicles' waypoints."""
        for b in loop(observers.shape[0]):
            new_scene(buf, b)
            for m in range(observers.shape[1]):
                e = observers[b, m]
                if e >= 0:  # −1: the row is left as it is
                    observe_world(st, buf, c, b, e, obs[b, m], mask[b, m])

    def jit(fn: Any) -> Any:
        return njit(cache=True, parallel=parallel)(fn)

    return (
        jit(load_batch),
        jit(predict_batch),
        jit(step_batch),
        jit(observe_batch),
        jit(step_vehicles_batch),
        jit(observe_vehicles_batch),
    )


(
    load_serial,
    predict_serial,
    step_serial,
    observe_serial,
    step_vehicles_serial,
    observe_vehicles_serial,
) = _make_drivers(False)
(
    load_parallel,
    predict_parallel,
    step_parallel,
    observe_parallel,
    step_vehicles_parallel,
    observe_vehicles_parallel,
) = _make_drivers(True)
