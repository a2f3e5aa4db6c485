"""The project's names, in one place: what the command line offers, configs accept and the docs
list. Plain data, importing nothing (no torch), so that any layer may read it.
"""

from __future__ import annotations

#: The Q-networks of the paper, as the command line names them.
MODELS: tuple[str, ...] = ("mlp", "deepset", "social-attention", "midas")
#: How tables and figures write them (the paper's spelling).
MODEL_DISPLAY_NAMES: dict[str, str] = {
    "mlp": "MLP",
    "deepset": "DeepSet",
    "social-attention": "SocialAttention",
    "midas": "MIDAS",
}
#: TD targets of the twin-network DQN variants (:mod:`midas.learn.targets`).
TD_VARIANTS: tuple[str, ...] = ("twin", "double", "clipped", "dqn")
#: Training presets (:func:`midas.learn.config.preset`).
PRESETS: tuple[str, ...] = ("paper", "cpu", "smoke")
#: The rule-based planners (:mod:`midas.planners`).
RULE_PLANNERS: tuple[str, ...] = ("oracle", "car-follower")
#: The built-in maps (:func:`midas.roads.resolve.builtin_map`); the first is the default of
#: every command.
BUILTIN_MAPS: tuple[str, ...] = ("neighborhood", "twin-roundabouts")
#: Kinds of intersection of a map.
INTERSECTION_KINDS: tuple[str, ...] = ("t-intersection", "roundabout", "corner")
#: Variants of an interaction episode (:mod:`midas.scenarios.interaction`).
INTERACTION_VARIANTS: tuple[str, ...] = ("essential", "basic")
#: Tie-breaks between the ego and an agent (:meth:`midas.scenarios.datasets.Dataset.with_tie_break`):
#: ``uniform`` (the suite's: the ego's rank drawn among the agents') or ``original`` (the authors'
#: rule: the ego outranks agents 1 … P − 1 for a pseudo-id P uniform in 0 … 25).
TIE_BREAKS: tuple[str, ...] = ("uniform", "original")
#: torch devices a run may ask for.
DEVICES: tuple[str, ...] = ("cpu", "cuda")
#: Where ``midas datasets build`` writes the standard suite, and where every command looks.
DEFAULT_DATASETS_DIR = "datasets"
