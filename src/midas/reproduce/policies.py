"""The planners of the commands and of the experiments, by name.

:func:`named_planner` is the one dispatch from a planner's name to the planner that ``midas
eval`` and the jobs of ``midas reproduce`` drive: a rule-based planner without importing torch,
a loaded one (:data:`midas.names.LOADED_PLANNER_PREFIXES`) through
:func:`midas.learn.pretrained.planner_by_name`. It lives above ``learn`` (whose package imports
torch), where both the commands and the reproduce pipeline reach it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from midas.names import LOADED_PLANNER_PREFIXES

if TYPE_CHECKING:
    from midas.planners.base import Planner
    from midas.sim.config import SimConfig


def named_planner(name: str, sim: SimConfig, device: str = "cpu") -> Planner:
    """A planner by name: a rule-based one (:data:`midas.names.RULE_PLANNERS`), or one loaded
    from a file or a module (``checkpoint:``, ``pretrained:``, ``sb3:``, ``python:``,
    :func:`midas.learn.pretrained.planner_by_name`); torch is imported only for the latter.

    Raises:
        ConfigError: for an unknown name.
        CheckpointError: for a policy that does not load.
    """
    if name.startswith(LOADED_PLANNER_PREFIXES):
        from midas.learn.pretrained import planner_by_name

        return planner_by_name(name, sim, device=device)
    from midas.planners.base import make_planner

    return make_planner(name)
