"""Running planners over episodes and summarising the outcomes."""

from midas.evaluate.runner import EpisodeRecords, rollout, summarize

__all__ = ["EpisodeRecords", "rollout", "summarize"]
