"""A labelled drawing of a road network, for reading and checking maps (``midas map show``).

Every lane is drawn as its centreline with an arrowhead pointing the way traffic drives and its id
beside it, on the right of its direction of travel (the side away from the opposing lane).
Intersections are shaded in the colour of their kind and labelled with their id and kind; conflict
points are marked: a cross where two lanes cross, a ring where two lanes merge. Like
:mod:`midas.viz.render`, everything is drawn on a private matplotlib figure with the Agg canvas;
pyplot is never imported.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray
from PIL import Image

from midas.errors import ConfigError
from midas.io import atomic_writer
from midas.names import INTERSECTION_KINDS
from midas.roads.network import RoadNetwork
from midas.viz.shapes import lane_polyline

#: Smallest and largest accepted image width, pixels.
MIN_WIDTH_PX, MAX_WIDTH_PX = 400, 8000
#: How each intersection kind is written on the drawing.
KIND_LABELS: dict[str, str] = {
    "t-intersection": "T-intersection",
    "roundabout": "roundabout",
    "corner": "corner",
}
#: Colours, 8-bit RGB.
BACKGROUND_RGB = (250, 250, 247)
ROAD_RGB = (228, 228, 226)
LANE_RGB = (95, 95, 100)
KIND_RGB: dict[str, tuple[int, int, int]] = {
    "t-intersection": (230, 140, 30),
    "roundabout": (120, 80, 200),
    "corner": (30, 150, 140),
}
CROSS_RGB = (215, 30, 30)
MERGE_RGB = (20, 110, 220)
TEXT_RGB = (30, 30, 30)

_DPI = 100.0
#: Margin around the lanes, metres.
MARGIN_M = 6.0
#: Road surface width under each centreline, metres.
_ROAD_WIDTH_M = 4.4
#: Height of the title band (a title line, then the legend), as a fraction of the width.
_TITLE_FRACTION = 0.06
#: Where along a lane its id and its arrowhead sit (fractions of its length).
_LABEL_AT, _ARROW_AT = 0.4, 0.72
#: Lane-id text height and its offset to the right of the lane, metres.
_LANE_FONT_M, _LANE_OFFSET_M = 0.85, 1.1
#: Arrowhead length, metres.
_ARROW_M = 1.8
#: Distances of the candidate label spots from an intersection's centre, and how far a label's
#: centre stays inside the drawing, metres.
_LABEL_DISTANCES_M = (9.0, 13.0, 17.0)
_LABEL_HALF_M = 4.0


def _rgb(colour: tuple[int, int, int], alpha: float = 1.0) -> tuple[float, float, float, float]:
    return (colour[0] / 255.0, colour[1] / 255.0, colour[2] / 255.0, alpha)


def _pose(network: RoadNetwork, lane_index: int, fraction: float) -> tuple[float, float, float]:
    lane = network.lanes[lane_index]
    x, y, h = lane.pose_at(fraction * lane.length)
    return float(x), float(y), float(h)


def _label_spots(
    network: RoadNetwork,
    centres: list[NDArray[np.float64]],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
) -> list[NDArray[np.float64]]:
    """Where to put each intersection's label: greedily, in map order, the candidate spot around
    its centre farthest from every lane and from the labels already placed (distances in x count
    half, as a label is about twice as wide as it is tall)."""
    samples = np.concatenate(
        [
            np.stack(lane.pose_at(np.linspace(0.0, lane.length, 2 + int(lane.length)))[:2], -1)
            for lane in network.lanes
        ]
    )
    angles = np.arange(8) * (np.pi / 4)
    offsets = np.concatenate(
        [d * np.stack([np.cos(angles), np.sin(angles)], -1) for d in _LABEL_DISTANCES_M]
    )
    inner_lo, inner_hi = lo + _LABEL_HALF_M, hi - _LABEL_HALF_M
    placed: list[NDArray[np.float64]] = []
    spots = []
    for centre in centres:
        candidates = centre + offsets
        candidates = candidates[np.all((candidates >= inner_lo) & (candidates <= inner_hi), -1)]
        if len(candidates) == 0:
            candidates = centre[None, :]
        obstacles = np.concatenate([samples, *(p[None, :] for p in placed)])
        gap = (candidates[:, None, :] - obstacles[None, :, :]) * np.array([0.5, 1.0])
        clearance = np.sqrt((gap**2).sum(-1)).min(axis=1)
        best = candidates[int(np.argmax(clearance))]
        placed.append(best)
        spots.append(best)
    return spots


def draw_map(network: RoadNetwork, width_px: int = 2400) -> NDArray[np.uint8]:
    """The labelled drawing of ``network`` (see the module docstring).

    Args:
        network: The map.
        width_px: Image width, pixels (400–8000); the height follows the map's aspect ratio, plus
            a title band.

    Returns:
        (H, W, 3) uint8 RGB image.

    Raises:
        ConfigError: if ``width_px`` is out of range.
    """
    if isinstance(width_px, bool) or not isinstance(width_px, int):
        raise ConfigError(f"width_px must be an integer, got {width_px!r}")
    if not MIN_WIDTH_PX <= width_px <= MAX_WIDTH_PX:
        raise ConfigError(f"width_px must lie in [{MIN_WIDTH_PX}, {MAX_WIDTH_PX}], got {width_px}")
    lines = [lane_polyline(lane) for lane in network.lanes]
    pts = np.concatenate(lines)
    lo, hi = pts.min(axis=0) - MARGIN_M, pts.max(axis=0) + MARGIN_M
    span = hi - lo
    px_per_m = width_px / float(span[0])
    map_h = round(float(span[1]) * px_per_m)
    title_h = max(48, round(_TITLE_FRACTION * width_px))
    height_px = map_h + title_h
    points_per_m = px_per_m * 72.0 / _DPI  # matplotlib sizes are in points

    figure = Figure(figsize=(width_px / _DPI, height_px / _DPI), dpi=_DPI)
    figure.set_facecolor(_rgb(BACKGROUND_RGB))
    canvas: Any = FigureCanvasAgg(figure)  # untyped; Any keeps mypy's strict mode quiet
    ax = figure.add_axes((0.0, 0.0, 1.0, map_h / height_px))
    ax.set_axis_off()
    ax.set_xlim(float(lo[0]), float(hi[0]))
    ax.set_ylim(float(lo[1]), float(hi[1]))
    ax.set_autoscale_on(False)

    ax.add_collection(
        LineCollection(
            lines,
            colors=[_rgb(ROAD_RGB)],
            linewidths=_ROAD_WIDTH_M * points_per_m,
            capstyle="round",
            zorder=1,
        )
    )
    kind_of_lane = {
        lane_id: network.intersection(inter_id).kind
        for lane_id, inter_id in network.intersection_of_lane.items()
    }
    for kind in INTERSECTION_KINDS:
        inside = [lines[i] for i, ln in enumerate(network.lanes) if kind_of_lane.get(ln.id) == kind]
        if inside:
            ax.add_collection(
                LineCollection(
                    inside,
                    colors=[_rgb(KIND_RGB[kind], 0.28)],
                    linewidths=_ROAD_WIDTH_M * points_per_m,
                    capstyle="round",
                    zorder=2,
                )
            )
    ax.add_collection(
        LineCollection(
            lines,
            colors=[
                _rgb(KIND_RGB[kind_of_lane[ln.id]]) if ln.id in kind_of_lane else _rgb(LANE_RGB)
                for ln in network.lanes
            ],
            linewidths=max(0.6, 0.18 * points_per_m),
            zorder=3,
        )
    )

    arrows = np.array([_pose(network, i, _ARROW_AT) for i in range(len(network.lanes))])
    ax.quiver(
        arrows[:, 0] - 0.5 * _ARROW_M * np.cos(arrows[:, 2]),
        arrows[:, 1] - 0.5 * _ARROW_M * np.sin(arrows[:, 2]),
        _ARROW_M * np.cos(arrows[:, 2]),
        _ARROW_M * np.sin(arrows[:, 2]),
        angles="xy",
        scale_units="xy",
        scale=1.0,
        width=0.12 * px_per_m / width_px,
        headwidth=5.0,
        headlength=6.0,
        headaxislength=5.0,
        color=_rgb(TEXT_RGB),
        zorder=5,
    )
    lane_font = max(4.0, _LANE_FONT_M * points_per_m)
    for i, lane in enumerate(network.lanes):
        x, y, h = _pose(network, i, _LABEL_AT)
        # The right of the direction of travel: (sin h, −cos h).
        ax.text(
            x + _LANE_OFFSET_M * np.sin(h),
            y - _LANE_OFFSET_M * np.cos(h),
            lane.id,
            fontsize=lane_font,
            ha="center",
            va="center",
            color=_rgb(TEXT_RGB),
            zorder=6,
        )

    crosses = np.array([cp.point for cp in network.conflict_points if cp.kind == "cross"])
    merges = np.array([cp.point for cp in network.conflict_points if cp.kind == "merge"])
    marker = max(3.0, 1.3 * points_per_m)
    for where, style, colour in ((crosses, "x", CROSS_RGB), (merges, "o", MERGE_RGB)):
        if len(where):
            ax.plot(
                where[:, 0],
                where[:, 1],
                linestyle="none",
                marker=style,
                markersize=marker,
                markerfacecolor="none",
                markeredgecolor=_rgb(colour),
                markeredgewidth=max(1.0, 0.25 * points_per_m),
                zorder=7,
            )

    label_font = max(6.0, 1.5 * points_per_m)
    centres = [
        np.concatenate([lines[network.index[lane_id]] for lane_id in inter.lanes]).mean(axis=0)
        for inter in network.intersections
    ]
    spots = _label_spots(network, centres, lo, hi)
    for inter, centre, spot in zip(network.intersections, centres, spots, strict=True):
        edge = _rgb(KIND_RGB[inter.kind])
        ax.plot(
            [centre[0], spot[0]],
            [centre[1], spot[1]],
            color=edge,
            linewidth=max(0.8, 0.15 * points_per_m),
            zorder=8,
        )
        ax.text(
            float(spot[0]),
            float(spot[1]),
            f"{inter.id}\n{KIND_LABELS[inter.kind]}",
            fontsize=label_font,
            ha="center",
            va="center",
            color=_rgb(TEXT_RGB),
            fontweight="bold",
            linespacing=1.0,
            zorder=9,
            bbox={
                "boxstyle": "round,pad=0.25",
                "facecolor": _rgb((255, 255, 255), 0.9),
                "edgecolor": edge,
                "linewidth": 1.0,
            },
        )

    counts = {k: sum(it.kind == k for it in network.intersections) for k in INTERSECTION_KINDS}
    n_cross, n_merge = len(crosses), len(merges)
    title = (
        f"{network.name}: {len(network.lanes)} lanes; intersections: "
        + ", ".join(f"{n} {KIND_LABELS[k]}{'s' * (n != 1)}" for k, n in counts.items() if n)
        + f"; conflict points: {n_cross} cross, {n_merge} merge"
    )
    title_y = 1.0 - 0.3 * title_h / height_px
    title_font = 0.26 * title_h * 72.0 / _DPI
    figure.text(0.01, title_y, title, fontsize=title_font, va="center", color=_rgb(TEXT_RGB))
    legend = [
        Line2D([], [], color=_rgb(KIND_RGB[k]), linewidth=3.0, label=KIND_LABELS[k])
        for k, n in counts.items()
        if n
    ]
    if n_cross:
        legend.append(
            Line2D(
                [], [], linestyle="none", marker="x", markeredgecolor=_rgb(CROSS_RGB), label="cross"
            )
        )
    if n_merge:
        legend.append(
            Line2D(
                [],
                [],
                linestyle="none",
                marker="o",
                markerfacecolor="none",
                markeredgecolor=_rgb(MERGE_RGB),
                label="merge",
            )
        )
    figure.legend(
        handles=legend or [Line2D([], [], color=_rgb(LANE_RGB), label="lane")],
        loc="center left",
        ncols=max(1, len(legend)),
        fontsize=0.85 * title_font,
        frameon=False,
        bbox_to_anchor=(0.0, 1.0 - 0.72 * title_h / height_px),
    )

    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return np.ascontiguousarray(rgba[:, :, :3])


def save_map_png(
    network: RoadNetwork, path: str | os.PathLike[str], width_px: int = 2400
) -> tuple[int, int]:
    """Write :func:`draw_map`'s drawing as a PNG, atomically; returns its (width, height).

    Raises:
        ConfigError: if ``width_px`` is out of range or the directory of ``path`` is missing.
    """
    image = draw_map(network, width_px)
    target = Path(path)
    if not target.parent.is_dir():
        raise ConfigError(
            f"cannot write {str(target)!r}: directory {str(target.parent)!r} does not exist"
        )
    with atomic_writer(target) as fh:
        Image.fromarray(image).save(fh, format="PNG", optimize=True)
    return image.shape[1], image.shape[0]
