"""Appendix B.1: one test-interaction episode of each interaction setting, drawn."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from midas.reproduce.figures import Figures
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


def figures(data: Mapping[str, Any]) -> Figures:
    if not data.get("interaction_settings") or data.get(SETTINGS_FRAMES_KEY) is None:
        return {}
    return {
        "b1-interaction-settings": (
            "Appendix B.1: the three interaction settings of the interaction data sets",
            _settings_figure(data),
        )
    }


def _settings_figure(data: Mapping[str, Any]) -> Any:
    """Appendix B.1: per interaction setting, its episode at the start and where the vehicles
    meet when the ego always goes."""
    import matplotlib.pyplot as plt

    settings = data["interaction_settings"]
    frames = data[SETTINGS_FRAMES_KEY]
    fig, axes = plt.subplots(
        2,
        len(settings),
        figsize=(max(7.0, 4.2 * len(settings)), 8.6),
        squeeze=False,
        constrained_layout=True,
    )
    words = {
        1: "the ego and agent 1 arrive together",
        2: "as 1, agent 2 following agent 1",
        3: "the ego and agents 1, 2 arrive together",
    }
    for col, entry in enumerate(settings):
        for row in range(2):
            ax = axes[row, col]
            ax.imshow(frames[col, row])
            ax.set_axis_off()
            step = entry["frame_steps"][row]
            when = "start" if row == 0 else "closest approach, ego always going"
            ax.set_title(
                f"Setting {entry['setting']}: {words.get(entry['setting'], '')}\n"
                f"{entry['episode']}, t = {step * 0.1:.1f} s ({when})"
                if row == 0
                else f"t = {step * 0.1:.1f} s ({when})",
                fontsize=10,
            )
    fig.suptitle("Appendix B.1: the interaction settings (test-interaction; ego cyan)", fontsize=12)
    return fig
