"""Appendix B.1: one test-interaction episode of each interaction setting, drawn."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from midas.reproduce.jobs import Job
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import SETTINGS_FRAMES_KEY, TASKS, Planning, SettingsKey
from midas.reproduce.sections import Context


def jobs(policies: Sequence[Policy], planning: Planning) -> list[Job]:
    dataset = planning.sets["test-interaction"]
    config = {**planning.common, "dataset": dataset}
    inputs = {f"dataset:{dataset}": planning.inputs[f"dataset:{dataset}"]}
    return [Job(SettingsKey().name, f"{TASKS}:settings_task", config, inputs)]


def assemble(context: Context) -> dict[str, Any]:
    drawn = context.results.get(SettingsKey())
    return {
        "interaction_settings": [] if drawn is None else list(drawn["settings"]),
        SETTINGS_FRAMES_KEY: None if drawn is None else np.asarray(drawn["frames"], np.uint8),
    }
