"""The TTC Oracle as the ego's planner.

Every non-ego agent is driven by this rule inside the world's step; the world evaluates it for the
ego too, from the same TTC tables, so the ego's Oracle reads that decision. For vehicle i and every
other vehicle j let τ₀₁ be the time to collision if i stops and j goes, and τ₁₀ if i goes and j
stops (over a 2 s horizon at 0.1 s; inf if none). The candidates of i are the vehicles with some
TTC (of the four hypotheses) within ``ttc_travel / v_i`` seconds. i stops iff some candidate has
τ₀₁ > τ₁₀, or τ₀₁ = τ₁₀ and the candidate has priority (smaller id; the ego ranks by its
per-episode ``ego_priority``). See :func:`midas.sim.kernels.predict_world`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from midas.sim.world import World


class Oracle:
    """The ego drives by the Oracle rule, with the global knowledge the rule needs."""

    name = "oracle"
    needs_observation = False

    def act(self, world: World) -> NDArray[np.int8]:
        """(B,) ego actions: go unless the Oracle stops."""
        return np.asarray(~world.state.oracle_stop[:, 0], dtype=np.int8)
