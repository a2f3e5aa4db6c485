"""Top-down rendering of a world to RGB frames (:func:`midas.viz.gif.save_gif` writes them as a
GIF).

The :class:`Renderer` draws the road network once (lanes as thin grey centrelines over a light road
surface, intersections shaded, their lanes darker) and on each :meth:`Renderer.frame` only updates
the vehicle artists, blitting them over the cached static background. Vehicles are oriented
rectangles: the ego (slot 0) filled cyan, agents blue; the edge colour shows the action each
vehicle executed in the last step (green go, red stop, dark grey before the first step); a pale
wedge marks each vehicle's front; a faint cyan disc sits behind the ego. The ego's remaining route
is a faint cyan line ending in a ring at its goal. :meth:`Renderer.world_to_pixel` maps map
coordinates to pixels of the last frame.

Everything is drawn on a private :class:`matplotlib.figure.Figure` with the Agg canvas; pyplot is
never imported, so no global matplotlib state changes.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PathCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon
from matplotlib.textpath import TextPath
from matplotlib.transforms import IdentityTransform
from numpy.typing import ArrayLike, NDArray

from midas.errors import ConfigError
from midas.roads.network import RoadNetwork
from midas.sim.config import SimConfig
from midas.sim.world import OUTCOMES, World
from midas.viz.shapes import (
    convex_hull,
    front_wedges,
    lane_polyline,
    map_limits,
    vehicle_corners,
)
from midas.viz.style import (
    AGENT_RGB,
    BACKGROUND_RGB,
    EGO_RGB,
    GO_RGB,
    INTERSECTION_LANE_RGB,
    INTERSECTION_RGB,
    LANE_RGB,
    NO_ACTION_RGB,
    OUTCOME_RGB,
    ROAD_RGB,
    ROAD_WIDTH_M,
    ROUTE_RGB,
    STOP_RGB,
    TEXT_RGB,
)

View = Literal["map", "ego"]
VIEWS: tuple[str, ...] = ("map", "ego")

#: Side of the square window of the ``"ego"`` view, metres.
EGO_VIEW_M = 60.0
#: Smallest accepted ``size_px``.
MIN_SIZE_PX = 64

#: Dots per inch of the figure: a power of two, so size_px / DPI · DPI is exactly size_px.
_DPI = 64.0
#: Sizes below are in pixels of a 600 px frame and scale with ``size_px``.
_REF_SIZE_PX = 600.0
_TITLE_PX = 26.0
_LANE_PX = 1.3
_EDGE_PX = 2.2
_ROUTE_PX = 3.5
_LABEL_PX = 11.0
_TITLE_FONT_PX = 14.0


def _rgb(colour: tuple[int, int, int]) -> tuple[float, float, float]:
    return (colour[0] / 255.0, colour[1] / 255.0, colour[2] / 255.0)


class Renderer:
    """Draws worlds on one road network as top-down RGB images.

    Args:
        network: The road network the worlds run on.
        config: Simulator settings; ``vehicle_length`` and ``vehicle_width`` size the vehicles.
        size_px: Width of the frame and height of its map area, pixels (≥ 64). A title band of
            about 4 % of ``size_px`` sits above the map, so frames are (H, W) = (size_px +
            title, size_px).
        view: Default view of :meth:`frame`: ``"map"`` (the whole map) or ``"ego"`` (a 60 m
            window centred on the ego).

    Raises:
        ConfigError: if ``size_px`` is too small or ``view`` unknown.

    The renderer keeps one figure; :meth:`frame` is not thread-safe.
    """

    def __init__(
        self,
        network: RoadNetwork,
        config: SimConfig,
        size_px: int = 600,
        view: View = "map",
    ) -> None:
        if not isinstance(size_px, int) or isinstance(size_px, bool) or size_px < MIN_SIZE_PX:
            raise ConfigError(f"size_px must be an integer ≥ {MIN_SIZE_PX}, got {size_px!r}")
        self._check_view(view)
        self.network = network
        self.config = config
        self.view: View = view
        self._map_hash: str | None = None
        scale = size_px / _REF_SIZE_PX
        self._scale = scale
        title_px = max(14, round(_TITLE_PX * scale))
        self.width_px = size_px
        self.height_px = size_px + title_px

        self._lane_lines = [lane_polyline(lane) for lane in network.lanes]
        self._map_limits = map_limits(self._lane_lines)

        self._figure = Figure(
            figsize=(self.width_px / _DPI, self.height_px / _DPI),
            dpi=_DPI,
            facecolor=_rgb(BACKGROUND_RGB),
        )
        # The Agg canvas has no type annotations; Any keeps mypy's strict untyped-call check quiet.
        self._canvas: Any = FigureCanvasAgg(self._figure)
        ax = self._figure.add_axes((0.0, 0.0, 1.0, size_px / self.height_px))
        ax.set_axis_off()
        ax.set_facecolor(_rgb(BACKGROUND_RGB))
        ax.set_autoscale_on(False)
        self._ax = ax
        self._draw_static()
        self._make_dynamic()
        self._background: Any = None
        self._background_key: tuple[float, float, float, float] | None = None

    # ------------------------------------------------------------------ set-up
    @staticmethod
    def _check_view(view: str) -> None:
        if view not in VIEWS:
            raise ConfigError(f"view must be one of {', '.join(VIEWS)}; got {view!r}")

    def _px(self, pixels_at_600: float) -> float:
        """Matplotlib points of a size given in pixels of a 600 px frame."""
        return pixels_at_600 * self._scale * 72.0 / _DPI

    def _draw_static(self) -> None:
        ax, net = self._ax, self.network
        in_intersection = [lane.id in net.intersection_of_lane for lane in net.lanes]
        self._road = LineCollection(
            self._lane_lines,
            colors=[_rgb(ROAD_RGB)],
            linewidths=1.0,
            capstyle="round",
            joinstyle="round",
            zorder=1,
        )
        ax.add_collection(self._road, autolim=False)
        for inter in net.intersections:
            pts = np.concatenate([self._lane_lines[net.index[lid]] for lid in inter.lanes])
            hull = convex_hull(pts)
            if len(hull) >= 3:
                ax.add_patch(
                    Polygon(
                        hull,
                        closed=True,
                        facecolor=_rgb(INTERSECTION_RGB),
                        edgecolor=_rgb(INTERSECTION_RGB),
                        linewidth=self._px(6.0),
                        joinstyle="round",
                        zorder=2,
                    )
                )
        plain = [
            ln for ln, inside in zip(self._lane_lines, in_intersection, strict=True) if not inside
        ]
        inner = [ln for ln, inside in zip(self._lane_lines, in_intersection, strict=True) if inside]
        for lines, colour in ((plain, LANE_RGB), (inner, INTERSECTION_LANE_RGB)):
            ax.add_collection(
                LineCollection(
                    lines, colors=[_rgb(colour)], linewidths=self._px(_LANE_PX), zorder=3
                )
            )
        map_top = self.width_px / self.height_px
        self._figure.add_artist(
            Line2D(
                [0.0, 1.0],
                [map_top, map_top],
                transform=self._figure.transFigure,
                color=_rgb(ROAD_RGB),
                linewidth=self._px(1.0),
            )
        )
        title_y = 1.0 - 0.5 * (self.height_px - self.width_px) / self.height_px
        font = self._px(_TITLE_FONT_PX)
        self._title = self._figure.text(
            0.015, title_y, "", fontsize=font, va="center", ha="left", color=_rgb(TEXT_RGB)
        )
        self._outcome_text = self._figure.text(
            0.0, title_y, "", fontsize=font, va="center", ha="left", fontweight="bold"
        )
        legend = [("go", GO_RGB), ("stop", STOP_RGB), ("agent", AGENT_RGB), ("ego", EGO_RGB)]
        x = 0.985
        renderer = self._canvas.get_renderer()
        for word, colour in legend:
            t = self._figure.text(
                x,
                title_y,
                word,
                fontsize=font,
                va="center",
                ha="right",
                color=_rgb(colour),
                fontweight="bold",
            )
            x -= (t.get_window_extent(renderer).width + 10.0 * self._scale) / self.width_px

    def _make_dynamic(self) -> None:
        ax = self._ax
        self._route = Line2D(
            [],
            [],
            color=_rgb(ROUTE_RGB),
            alpha=0.45,
            linewidth=self._px(_ROUTE_PX),
            solid_capstyle="round",
            zorder=4,
        )
        self._goal = Line2D(
            [],
            [],
            linestyle="none",
            marker="o",
            markersize=self._px(9.0),
            markerfacecolor="none",
            markeredgecolor=_rgb(ROUTE_RGB),
            markeredgewidth=self._px(2.0),
            zorder=4,
        )
        self._ego_halo = Line2D(
            [],
            [],
            linestyle="none",
            marker="o",
            markerfacecolor=_rgb(EGO_RGB),
            markeredgewidth=0.0,
            alpha=0.28,
            zorder=4,
        )
        self._bodies = PolyCollection(
            [], closed=True, linewidths=self._px(_EDGE_PX), joinstyle="miter", zorder=5
        )
        self._fronts = PolyCollection(
            [], closed=True, facecolors=[(1.0, 1.0, 1.0, 0.7)], linewidths=0.0, zorder=6
        )
        # Labels are glyph outlines in pixels (cached per string) placed at data offsets: one
        # collection draw per frame instead of a text layout per label, which cost more per label.
        self._label_paths: dict[str, TextPath] = {}
        self._label_font = FontProperties(size=_LABEL_PX)
        label_kw: dict[str, Any] = {
            "offsets": np.zeros((0, 2)),
            "offset_transform": ax.transData,
            "transform": IdentityTransform(),
            "zorder": 7,
        }
        self._label_halo = PathCollection(
            [],
            facecolors=[(1.0, 1.0, 1.0, 0.85)],
            edgecolors=[(1.0, 1.0, 1.0, 0.85)],
            linewidths=self._px(2.5),
            **label_kw,
        )
        self._label_ink = PathCollection(
            [], facecolors=[_rgb(TEXT_RGB)], linewidths=0.0, **label_kw
        )
        ax.add_line(self._route)
        ax.add_line(self._goal)
        ax.add_line(self._ego_halo)
        for collection in (self._bodies, self._fronts, self._label_halo, self._label_ink):
            ax.add_collection(collection, autolim=False)
        #: Drawn on every frame over the cached background, in this order.
        self._dynamic = (
            self._route,
            self._goal,
            self._ego_halo,
            self._bodies,
            self._fronts,
            self._label_halo,
            self._label_ink,
            self._title,
            self._outcome_text,
        )
        for artist in self._dynamic:
            artist.set_animated(True)

    def _label_path(self, text: str) -> TextPath:
        """Outline of ``text`` in pixels, its lower left corner at the origin."""
        path = self._label_paths.get(text)
        if path is None:
            path = TextPath((0.0, 0.0), text, size=_LABEL_PX * self._scale, prop=self._label_font)
            self._label_paths[text] = path
        return path

    # ------------------------------------------------------------------ frames
    def _set_limits(self, limits: tuple[tuple[float, float], tuple[float, float]]) -> None:
        (x0, x1), (y0, y1) = limits
        key = (x0, x1, y0, y1)
        if key == self._background_key:
            return
        self._ax.set_xlim(x0, x1)
        self._ax.set_ylim(y0, y1)
        px_per_m = self.width_px / (x1 - x0)
        self._road.set_linewidth(ROAD_WIDTH_M * px_per_m * 72.0 / _DPI)
        diagonal_px = math.hypot(self.config.vehicle_length, self.config.vehicle_width) * px_per_m
        self._ego_halo.set_markersize(max(26.0 * self._scale, 1.6 * diagonal_px) * 72.0 / _DPI)
        self._canvas.draw()
        self._background = self._canvas.copy_from_bbox(self._figure.bbox)
        self._background_key = key

    def _check_world(self, world: World, index: int) -> None:
        if not isinstance(index, int | np.integer) or not 0 <= index < world.num_worlds:
            raise ConfigError(f"world index must be in [0, {world.num_worlds}), got {index!r}")
        if world.network is not self.network:
            if self._map_hash is None:
                self._map_hash = self.network.content_hash()
            if world.network.content_hash() != self._map_hash:
                raise ConfigError(
                    f"the world runs on map {world.network.name!r}, not on the renderer's map "
                    f"{self.network.name!r}; build a Renderer for the world's network"
                )

    def frame(self, world: World, index: int = 0, view: View | None = None) -> NDArray[np.uint8]:
        """Render world ``index`` of ``world`` as it is now.

        Args:
            world: The batched world (on this renderer's map).
            index: Which of its B worlds to draw.
            view: ``"map"`` or ``"ego"``; default: the renderer's ``view``. The ego view falls
                back to the whole map while the ego's slot is empty.

        Returns:
            (H, W, 3) uint8 RGB image, H = :attr:`height_px`, W = :attr:`width_px`.

        Raises:
            ConfigError: if ``index`` is out of range, the world runs on another map or ``view``
                is unknown.
        """
        view = self.view if view is None else view
        self._check_view(view)
        self._check_world(world, index)
        st, cfg = world.state, self.config
        b = int(index)
        active = st.active[b]
        poses = world.poses()[b]
        ego_active = bool(active[0])
        if view == "ego" and ego_active:
            ex, ey = float(poses[0, 0]), float(poses[0, 1])
            h = EGO_VIEW_M / 2.0
            self._set_limits(((ex - h, ex + h), (ey - h, ey + h)))
        else:
            self._set_limits(self._map_limits)

        # Agents first so the ego is drawn on top.
        slots = np.flatnonzero(active)
        slots = np.concatenate([slots[slots != 0], slots[slots == 0]])
        p = poses[slots]
        length, width = cfg.vehicle_length, cfg.vehicle_width
        is_ego = slots == 0
        fill = np.where(is_ego[:, None], _rgb(EGO_RGB), _rgb(AGENT_RGB))
        t = int(st.t[b])
        if t == 0:
            edge = np.tile(_rgb(NO_ACTION_RGB), (len(slots), 1))
        else:
            went = world.action_taken[b, slots]
            edge = np.where(went[:, None], _rgb(GO_RGB), _rgb(STOP_RGB))
        self._bodies.set_verts(list(vehicle_corners(p, length, width)))
        self._bodies.set_facecolor(fill.tolist())
        self._bodies.set_edgecolor(edge.tolist())
        self._fronts.set_verts(list(front_wedges(p, length, width)))

        if ego_active:
            route = self._ego_route(world, b)
            self._route.set_data(route[:, 0], route[:, 1])
            self._goal.set_data(route[-1:, 0], route[-1:, 1])
            self._ego_halo.set_data(poses[:1, 0], poses[:1, 1])
        else:
            self._route.set_data([], [])
            self._goal.set_data([], [])
            self._ego_halo.set_data([], [])

        dx, dy = 0.55 * length + 0.3, 0.45 * width
        names = ["ego" if slot == 0 else str(int(st.agent_id[b, slot])) for slot in slots]
        label_paths = [self._label_path(name) for name in names]
        label_at = p[:, :2] + np.array([dx, dy])
        for labels in (self._label_halo, self._label_ink):
            labels.set_paths(label_paths)
            labels.set_offsets(label_at)

        code = int(st.outcome[b])
        outcome = OUTCOMES[code] if 0 <= code < len(OUTCOMES) else f"outcome {code}"
        suffix = "  · ego view" if view == "ego" and ego_active else ""
        self._title.set_text(f"step {t}  ({t * world.config.dt:.1f} s){suffix}  ·")
        self._outcome_text.set_text(outcome)
        self._outcome_text.set_color(_rgb(OUTCOME_RGB.get(outcome, TEXT_RGB)))
        renderer = self._canvas.get_renderer()
        title_box = self._title.get_window_extent(renderer)
        self._outcome_text.set_x((title_box.x1 + 6.0 * self._scale) / self.width_px)

        self._canvas.restore_region(self._background)
        for artist in self._dynamic:
            self._figure.draw_artist(artist)
        rgba = np.asarray(self._canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[:, :, :3])

    def _ego_route(self, world: World, b: int) -> NDArray[np.float64]:
        """The ego's route ahead of it, (P, 2) metres."""
        st = world.state
        n = int(st.route_n[b, 0])
        slot = int(st.lane_slot[b, 0])
        lanes = self.network.lanes
        first = int(st.route_lane[b, 0, slot])
        s_on_lane = float(st.s[b, 0] - st.route_start[b, 0, slot])
        parts = [lane_polyline(lanes[first], s_on_lane)]
        parts += [self._lane_lines[int(i)] for i in st.route_lane[b, 0, slot + 1 : n]]
        return np.concatenate(parts)

    def world_to_pixel(self, points: ArrayLike) -> NDArray[np.float64]:
        """Pixel coordinates of map points in the view of the last rendered frame.

        Args:
            points: (..., 2) x, y, metres.

        Returns:
            (..., 2) float64 (column, row) of the frame array: ``frame[int(row), int(col)]`` is
            the pixel that shows the point (rows count down from the top).
        """
        pts = np.asarray(points, dtype=np.float64)
        if pts.shape[-1:] != (2,):
            raise ConfigError(f"points must have shape (..., 2), got {pts.shape}")
        if self._background_key is None:
            self._set_limits(self._map_limits)
        disp = np.asarray(self._ax.transData.transform(pts.reshape(-1, 2)), dtype=np.float64)
        out = np.stack([disp[:, 0], self.height_px - disp[:, 1]], axis=-1)
        return out.reshape(pts.shape)
