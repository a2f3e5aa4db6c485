"""The kernels' codes and column indices.

Every code and column index is looked up by name in the one tuple that orders it (``OUTCOMES``,
``HYPOTHESES``, ``midas.sim.config.REWARD_TERMS``, ``FEATURE_GROUPS``, ``COLLISION_SHAPES``,
``midas.sim.spec.AGENT_DRIVERS``), so
reordering a tuple renumbers the kernels with it; numba reads the results as int constants. The
scalar settings are fields of :class:`midas.sim.state.Constants`, read by name.
"""

from __future__ import annotations

from midas.sim.config import COLLISION_SHAPES, FEATURE_GROUPS, REWARD_TERMS
from midas.sim.spec import AGENT_DRIVERS


def _positions(names: tuple[str, ...], *wanted: str) -> tuple[int, ...]:
    """Where each of ``wanted`` sits in ``names`` (a misspelt name fails at import)."""
    return tuple(names.index(w) for w in wanted)


#: Outcomes of a world's episode and of each vehicle, in the order of their codes; the code after
#: them, ``EMPTY``, marks a world with no episode loaded (or an empty slot).
OUTCOMES: tuple[str, ...] = ("running", "success", "collision", "timeout")
RUNNING, SUCCESS, COLLISION, TIMEOUT = _positions(
    OUTCOMES, "running", "success", "collision", "timeout"
)
EMPTY = len(OUTCOMES)

#: Hypotheses of the TTC tables, first axis of ``ttc``: (i, j) = (current, current),
#: (stop, go) = τ₀₁, (go, stop) = τ₁₀, (go, go).
HYPOTHESES: tuple[str, ...] = ("current", "stop-go", "go-stop", "go-go")
HYP_CURRENT, HYP_STOP_GO, HYP_GO_STOP, HYP_GO_GO = _positions(
    HYPOTHESES, "current", "stop-go", "go-stop", "go-go"
)

# Reward term columns.
R_TIME, R_SPEED, R_TIMEOUT, R_STALEMATE, R_COLLISION, R_FOLLOW = _positions(
    REWARD_TERMS, "time", "speed", "timeout", "stalemate", "collision", "follow"
)

# Feature group offsets (``feat_off`` array; −1 when a group is off).
F_POS, F_VEL, F_HEAD, F_WP, F_TTC, F_GAP = _positions(
    FEATURE_GROUPS, "position", "velocity", "heading", "waypoints", "ttc", "gap"
)

# Footprint shapes (``Constants.shape``).
CIRCLE, RECTANGLE = _positions(COLLISION_SHAPES, "circle", "rectangle")

# Agents' drivers (``WorldState.driver``).
DRIVER_ORACLE, DRIVER_CAR_FOLLOWER = _positions(AGENT_DRIVERS, "oracle", "car-follower")
