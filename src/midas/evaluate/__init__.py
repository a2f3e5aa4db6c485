"""Running planners over episodes and data sets, and the paper's metrics."""

from midas.evaluate.evaluation import EvalOptions, Evaluation, evaluate
from midas.evaluate.metrics import episode_metrics, mean_std, summarize
from midas.evaluate.runner import EpisodeRecords, rollout

__all__ = [
    "EpisodeRecords",
    "EvalOptions",
    "Evaluation",
    "episode_metrics",
    "evaluate",
    "mean_std",
    "rollout",
    "summarize",
]
