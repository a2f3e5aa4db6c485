"""What the figures of ``midas reproduce``'s report share, drawn with matplotlib: their style,
the sweep figure (a curve per planner against the value swept) and §4.1's map. Each experiment
draws its own (its module's ``figures``, :mod:`midas.reproduce.sections`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from midas.names import display_name
from midas.reproduce.table import METRIC_TITLES

#: Figure name → (caption, matplotlib figure), as an experiment draws its figures.
Figures = dict[str, tuple[str, Any]]


def style(ax: Any) -> None:
    """The report's look of a matplotlib axes: a light grid, no top or right spine."""
    ax.grid(alpha=0.3)
    ax.spines[["top", "right"]].set_visible(False)


def sweep_figure(
    series: Mapping[str, Mapping[str, Any]], xs: Sequence[float], xlabel: str, title: str
) -> Any:
    """Collision, timeout and time-to-finish against a swept value, a curve per planner (mean
    ± std). ``series``: planner → value (``f"{x:g}"``) → its row of metrics; ``xs``: the values
    swept."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    for ax, metric in zip(axes, ("collision", "timeout", "time_to_finish"), strict=True):
        for name, by_x in series.items():
            keys = [f"{x:g}" for x in xs if f"{x:g}" in by_x]
            if not keys:
                continue
            m = [by_x[k][metric]["mean"] for k in keys]
            s = [by_x[k][metric]["std"] for k in keys]
            ax.errorbar(
                [float(k) for k in keys], m, yerr=s, marker="o", capsize=3, label=display_name(name)
            )
        ax.set_xlabel(xlabel)
        ax.set_title(METRIC_TITLES[metric])
        style(ax)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    return fig


def sweep_figures(
    name: str,
    caption: str,
    series: Mapping[str, Mapping[str, Any]],
    xs: Sequence[float],
    labels: tuple[str, str],
) -> Figures:
    """A sweep's figure (:func:`sweep_figure`, ``labels``: its x label and title) under its
    name and caption; none where no planner has a row."""
    return {name: (caption, sweep_figure(series, xs, *labels))} if series else {}


def map_figure(image: Any) -> Any:
    """§4.1, fig. 1: the map, as ``midas map show`` draws it (``image``: (H, W, 3) uint8)."""
    import matplotlib.pyplot as plt

    height, width = image.shape[:2]
    fig, ax = plt.subplots(figsize=(10, 10 * height / width), constrained_layout=True)
    ax.imshow(image)
    ax.set_axis_off()
    return fig
