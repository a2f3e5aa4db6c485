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
#: How tables and figures write them.
RULE_PLANNER_DISPLAY_NAMES: dict[str, str] = {"oracle": "Oracle", "car-follower": "Car Follower"}


#: How a Q-network with two heads chooses its action (``TrainConfig.action_heads``): ``mean``,
#: the paper's eq. 7 (the action of the heads' average), or ``min``, pessimistic (the action of
#: the heads' minimum, per action: go only where both heads value it).
HEAD_RULES: tuple[str, ...] = ("mean", "min")
#: The verdicts of the claims table (:mod:`midas.reproduce.claims`).
CLAIM_VERDICTS: tuple[str, ...] = ("holds", "does not hold", "not resolved")
#: What ``midas reproduce --on`` runs the experiments on: the test sets (the paper's), or their
#: validation twins (the validation set, and an influence set of its own seed), on which a
#: learner's choices are made.
REPRODUCE_SPLITS: tuple[str, ...] = ("test", "validation")


def display_name(planner: str) -> str:
    """How tables, figures and claims name a planner (a model or a rule-based planner; any
    other name as it is)."""
    return MODEL_DISPLAY_NAMES.get(planner) or RULE_PLANNER_DISPLAY_NAMES.get(planner, planner)


#: How a planner loaded from a file or a module begins: ``checkpoint:PATH`` (a network of
#: ``midas train``), ``pretrained:MODEL[/SEED]`` (a shipped one, :mod:`midas.learn.pretrained`),
#: ``sb3:PATH`` (a Stable-Baselines3 model) or ``python:MODULE:NAME`` (:mod:`midas.envs.outside`).
LOADED_PLANNER_PREFIXES: tuple[str, ...] = ("checkpoint:", "pretrained:", "sb3:", "python:")
#: The built-in maps (:func:`midas.roads.resolve.builtin_map`).
BUILTIN_MAPS: tuple[str, ...] = ("neighborhood", "twin-roundabouts")
#: The example map files shipped with the package (``midas/roads/maps/NAME.json``), which a
#: ``--map`` names as it names a built-in map (:func:`midas.roads.resolve.resolve_map`).
EXAMPLE_MAPS: tuple[str, ...] = ("loop",)
#: The map of a command, env or function given none.
DEFAULT_MAP = BUILTIN_MAPS[0]
#: Kinds of intersection of a map.
INTERSECTION_KINDS: tuple[str, ...] = ("t-intersection", "roundabout", "corner")
#: Variants of an interaction episode (:mod:`midas.scenarios.interaction`).
INTERACTION_VARIANTS: tuple[str, ...] = ("essential", "basic")
#: Tie-breaks between the ego and an agent (:meth:`midas.scenarios.datasets.Dataset.with_tie_break`):
#: ``uniform`` (the suite's: the ego's rank drawn among the agents') or ``original`` (the authors'
#: rule: the ego outranks agents 1 … P − 1 for a pseudo-id P uniform in 0 … 25).
TIE_BREAKS: tuple[str, ...] = ("uniform", "original")
#: Where the jobs of ``midas reproduce`` run (:func:`midas.reproduce.jobs.run_jobs`): ``auto`` is
#: Ray where it is installed, else the local process pool.
JOB_BACKENDS: tuple[str, ...] = ("auto", "local", "ray")
#: torch devices a run may ask for.
DEVICES: tuple[str, ...] = ("cpu", "cuda")
#: The data sets of the standard suite (:mod:`midas.scenarios.suite`).
SUITE_NAMES: tuple[str, ...] = (
    "train-collision",
    "train-interaction",
    "validation",
    "test",
    "test-interaction",
    "fleet-validation",
    "fleet-test",
)
#: Where ``midas datasets build`` writes the standard suite, and where every command looks.
DEFAULT_DATASETS_DIR = "datasets"
