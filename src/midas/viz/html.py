"""The replay viewer: one self-contained HTML page per episode.

:func:`replay_page` fills the page template ``viewer.html`` (package data; its script and style
inline) with one episode, a :class:`Replay`, as JSON in a ``<script type="application/json">``
element. The page needs no network: it draws on a canvas the map (road surface, intersections
and lane centrelines, from the road network), every vehicle (the ego cyan, agents blue; the edge
shows the action each takes in the step: green go, red stop), the ego's route and goal, its
observation range, lines to the neighbours it has a TTC with, and below the map a timeline of
the ego's actions with its smallest TTCs and, for a learned planner, the advantage Q(go) −
Q(stop) of each head. Beside the map: the episode's facts, the step (actions, reward), the
Q-values per head and the TTC table. Play, pause, step, scrub (slider or timeline), speed and
follow-the-ego controls; keys: space, ← →, Home, End.

A fleet's page (:attr:`Replay.learned` given) draws the vehicles a policy drove in a colour of
their own and calls slot 0, the vehicle the page follows, "followed" instead of "ego".

Frame t (0 ≤ t ≤ T) shows the scene before step t; its actions, TTCs and Q-values are those of
step t. Frame T is the scene after the last step, with the outcome.
"""

from __future__ import annotations

import html
import json
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from midas.errors import ConfigError
from midas.io import write_atomic
from midas.roads.network import RoadNetwork
from midas.sim.config import SimConfig
from midas.viz import style
from midas.viz.render import EGO_VIEW_M
from midas.viz.shapes import convex_hull, lane_polyline, map_limits

REPLAY_FORMAT = "midas-replay"
REPLAY_VERSION = 1
#: Outcomes an episode's replay can end in.
REPLAY_OUTCOMES: tuple[str, ...] = ("success", "collision", "timeout")
#: The TTC hypotheses of :attr:`Replay.ttc`, in order (the ego's action first).
TTC_HYPOTHESES: tuple[str, ...] = ("current", "go-stop", "go-go")

_TEMPLATE = "viewer.html"
_TITLE_MARK = "@REPLAY_TITLE@"
_DATA_MARK = "@REPLAY_DATA@"
#: Decimals kept in the page: centimetres, milliradians, milliseconds.
_POSITION_DECIMALS = 2
_HEADING_DECIMALS = 3
_TIME_DECIMALS = 3


@dataclass(frozen=True)
class Replay:
    """One episode as the viewer plays it: T steps, T + 1 frames, N vehicle slots (slot 0 the
    ego). Frame t < T is the scene before step t, frame T the scene after the last step.

    Attributes:
        title: The page's heading.
        info: The episode's facts shown beside the map, (label, value) in order.
        outcome: How the episode ended: ``success``, ``collision`` or ``timeout``.
        poses: (T + 1, N, 3) float64: x, y (metres) and heading (radians) of every slot.
        active: (T + 1, N) bool: which slots hold a vehicle; slot 0 in every frame.
        agent_id: (N,) int: each slot's vehicle id (0 the ego, −1 never used).
        executed: (T, N) int8: the action each vehicle executed in step t (0 stop, 1 go; −1 no
            vehicle).
        ego_action: (T,) int8: the ego's action in step t (the planner's choice, or its
            exploration).
        reward: (T,) float64: the ego's reward for step t.
        ttc: (T, 3, N) float64, seconds: TTC between the ego and each slot under the
            hypotheses of :data:`TTC_HYPOTHESES`; inf: none within the horizon.
        near: (T, N) bool: the slots in the ego's observation range (slot 0 False).
        q_values: (T, H, 2) float32: the planner's Q-values per head and action (0 stop, 1 go);
            None for a planner without them (rule-based).
        ego_route: Lane ids of the ego's route.
        ego_start_s: Where the ego starts on ``ego_route[0]``, metres of arc length.
        learned: (N,) bool: in a fleet's replay, the slots a learned policy drove (slot 0 the
            vehicle followed, in the ego's place); None for a single ego's (its page holds no
            such field).
    """

    title: str
    info: tuple[tuple[str, str], ...]
    outcome: str
    poses: NDArray[np.float64]
    active: NDArray[np.bool_]
    agent_id: NDArray[np.int32]
    executed: NDArray[np.int8]
    ego_action: NDArray[np.int8]
    reward: NDArray[np.float64]
    ttc: NDArray[np.float64]
    near: NDArray[np.bool_]
    q_values: NDArray[np.float32] | None
    ego_route: tuple[str, ...]
    ego_start_s: float
    learned: NDArray[np.bool_] | None = None

    @property
    def num_steps(self) -> int:
        """T, the episode's length in steps."""
        return int(self.ego_action.shape[0])

    def validate(self, network: RoadNetwork | None = None) -> None:
        """Check the shapes and values against each other (and the route against ``network``).

        Raises:
            ConfigError: naming the field that is wrong.
        """
        if self.outcome not in REPLAY_OUTCOMES:
            raise ConfigError(
                f"replay outcome must be one of {', '.join(REPLAY_OUTCOMES)}, got {self.outcome!r}"
            )
        if self.ego_action.ndim != 1 or self.num_steps < 1:
            raise ConfigError(f"ego_action must be (T,) with T ≥ 1, got {self.ego_action.shape}")
        T = self.num_steps
        N = int(self.agent_id.shape[0]) if self.agent_id.ndim == 1 else -1
        if N < 1:
            raise ConfigError(f"agent_id must be (N,) with N ≥ 1, got {self.agent_id.shape}")
        shapes: dict[str, tuple[tuple[int, ...], tuple[int, ...]]] = {
            "poses": (self.poses.shape, (T + 1, N, 3)),
            "active": (self.active.shape, (T + 1, N)),
            "executed": (self.executed.shape, (T, N)),
            "reward": (self.reward.shape, (T,)),
            "ttc": (self.ttc.shape, (T, len(TTC_HYPOTHESES), N)),
            "near": (self.near.shape, (T, N)),
        }
        for name, (got, want) in shapes.items():
            if tuple(got) != want:
                raise ConfigError(f"replay field {name!r} must have shape {want}, got {got}")
        learned = self.learned
        if learned is not None and (learned.shape != (N,) or learned.dtype != np.bool_):
            raise ConfigError(
                f"replay field 'learned' must be an ({N},) bool array, got {learned.dtype} "
                f"{learned.shape}"
            )
        q = self.q_values
        if q is not None and (q.ndim != 3 or q.shape[0] != T or q.shape[1] < 1 or q.shape[2] != 2):
            raise ConfigError(
                f"replay field 'q_values' must have shape (T = {T}, heads ≥ 1, 2), got {q.shape}"
            )
        if not self.active[:, 0].all():
            raise ConfigError("replay field 'active': the ego (slot 0) must be in every frame")
        if not np.isfinite(self.poses[self.active]).all():
            raise ConfigError("replay field 'poses' holds NaN or inf for a vehicle")
        if (
            not np.isin(self.executed, (-1, 0, 1)).all()
            or not np.isin(self.ego_action, (0, 1)).all()
        ):
            raise ConfigError("replay actions must be 0 (stop) or 1 (go), −1 for no vehicle")
        if np.isnan(self.ttc).any() or (self.ttc < 0).any():
            raise ConfigError("replay field 'ttc' must hold times ≥ 0 or inf")
        if not self.ego_route:
            raise ConfigError("replay field 'ego_route' is empty")
        if network is not None:
            unknown = [lane for lane in self.ego_route if lane not in network.index]
            if unknown:
                raise ConfigError(
                    f"replay field 'ego_route': lanes {', '.join(unknown)} are not on map "
                    f"{network.name!r}"
                )


def _rounded(values: NDArray[np.floating[Any]], decimals: int) -> list[Any]:
    """Nested lists of ``values`` rounded, with None where a value is not finite (JSON has no
    infinity)."""
    a = np.asarray(values, dtype=np.float64)
    out = np.round(a, decimals).astype(object)
    out[~np.isfinite(a)] = None
    result: list[Any] = out.tolist()
    return result


def _flat_points(points: NDArray[np.float64]) -> list[float]:
    """(P, 2) points as [x0, y0, x1, y1, …], centimetres."""
    flat: list[float] = np.round(points, _POSITION_DECIMALS).reshape(-1).tolist()
    return flat


def map_data(network: RoadNetwork) -> dict[str, Any]:
    """The map as the viewer draws it: lane centrelines (flat [x, y, …] lists, metres), whether
    each lies in an intersection, the intersections' outlines, the map view's bounds and the
    road width."""
    lines = [lane_polyline(lane) for lane in network.lanes]
    (x0, x1), (y0, y1) = map_limits(lines)
    intersections = []
    for inter in network.intersections:
        hull = convex_hull(np.concatenate([lines[network.index[lid]] for lid in inter.lanes]))
        if len(hull) >= 3:
            intersections.append({"id": inter.id, "kind": inter.kind, "hull": _flat_points(hull)})
    return {
        "name": network.name,
        "bounds": [round(x0, 2), round(x1, 2), round(y0, 2), round(y1, 2)],
        "road_width": style.ROAD_WIDTH_M,
        "lanes": [
            {
                "id": lane.id,
                "inside": lane.id in network.intersection_of_lane,
                "points": _flat_points(line),
            }
            for lane, line in zip(network.lanes, lines, strict=True)
        ],
        "intersections": intersections,
    }


def _ego_route_points(network: RoadNetwork, replay: Replay) -> NDArray[np.float64]:
    first = network.lane(replay.ego_route[0])
    parts = [lane_polyline(first, replay.ego_start_s)]
    parts += [lane_polyline(network.lane(lid)) for lid in replay.ego_route[1:]]
    return np.concatenate(parts)


def _colour(rgb: tuple[int, int, int]) -> list[int]:
    return list(rgb)


def replay_data(
    network: RoadNetwork,
    config: SimConfig,
    replay: Replay,
    *,
    fps: float = 10.0,
    follow_ego: bool = False,
) -> dict[str, Any]:
    """The JSON document a replay page holds (see ``viewer.html`` for its use); a fleet's
    (:attr:`Replay.learned` given) also holds ``learned`` and its colour, a single ego's not.

    Args:
        network: The map the episode ran on.
        config: The simulator settings it ran with (vehicle size, observation range, dt).
        replay: The episode.
        fps: Frames per second played at speed 1×.
        follow_ego: Start in the view that follows the ego (a 60 m window) instead of the map.

    Raises:
        ConfigError: if the replay is inconsistent (:meth:`Replay.validate`) or ``fps`` is not
            a positive finite number.
    """
    replay.validate(network)
    if (
        isinstance(fps, bool)
        or not isinstance(fps, int | float)
        or not (math.isfinite(fps) and fps > 0)
    ):
        raise ConfigError(f"fps must be a positive number, got {fps!r}")
    T = replay.num_steps
    poses = np.concatenate(
        [
            np.round(replay.poses[..., :2], _POSITION_DECIMALS),
            np.round(replay.poses[..., 2:], _HEADING_DECIMALS),
        ],
        axis=-1,
    ).tolist()
    frames = [
        [pose if on else None for pose, on in zip(row, active, strict=True)]
        for row, active in zip(poses, replay.active.tolist(), strict=True)
    ]
    ttc_rows = []
    for t in range(T):
        keep = np.flatnonzero(replay.near[t] | np.isfinite(replay.ttc[t]).any(axis=0))
        ttc_rows.append(
            [
                [int(j), *_rounded(replay.ttc[t, :, j], _TIME_DECIMALS), bool(replay.near[t, j])]
                for j in keep
            ]
        )
    q = replay.q_values
    colours = {
        "background": _colour(style.BACKGROUND_RGB),
        "road": _colour(style.ROAD_RGB),
        "intersection": _colour(style.INTERSECTION_RGB),
        "lane": _colour(style.LANE_RGB),
        "intersection_lane": _colour(style.INTERSECTION_LANE_RGB),
        "ego": _colour(style.EGO_RGB),
        "agent": _colour(style.AGENT_RGB),
        "go": _colour(style.GO_RGB),
        "stop": _colour(style.STOP_RGB),
        "no_action": _colour(style.NO_ACTION_RGB),
        "text": _colour(style.TEXT_RGB),
        "outcome": {k: _colour(v) for k, v in style.OUTCOME_RGB.items()},
    }
    fleet: dict[str, Any] = {}
    if replay.learned is not None:  # a single ego's page stays as it was
        colours["learned"] = _colour(style.LEARNED_RGB)
        fleet["learned"] = [bool(v) for v in replay.learned]
    return {
        "format": REPLAY_FORMAT,
        "version": REPLAY_VERSION,
        "title": replay.title,
        "info": [[label, value] for label, value in replay.info],
        "outcome": replay.outcome,
        "steps": T,
        "dt": config.dt,
        "fps": float(fps),
        "follow_ego": bool(follow_ego),
        "vehicle": {"length": config.vehicle_length, "width": config.vehicle_width},
        "observation_range": config.observation_range,
        # Centre distance within which an agent can be in range (the footprint gap is what
        # counts): the circle drawn around the ego.
        "observation_reach": config.observation_range + 2.0 * config.footprint_radius,
        "ego_view_m": EGO_VIEW_M,
        "ttc_hypotheses": list(TTC_HYPOTHESES),
        "colours": colours,
        "map": map_data(network),
        "ego_route": _flat_points(_ego_route_points(network, replay)),
        "agent_id": [int(i) for i in replay.agent_id],
        **fleet,
        "poses": frames,
        "executed": replay.executed.astype(int).tolist(),
        "ego_action": replay.ego_action.astype(int).tolist(),
        "reward": _rounded(replay.reward, 4),
        "ttc": ttc_rows,
        "q_heads": 0 if q is None else int(q.shape[1]),
        "q_values": None if q is None else _rounded(q, 4),
    }


def _template() -> str:
    return resources.files("midas.viz").joinpath(_TEMPLATE).read_text(encoding="utf-8")


def _fill(template: str, mark: str, value: str) -> str:
    parts = template.split(mark)
    if len(parts) != 2:
        raise RuntimeError(f"{_TEMPLATE} must hold {mark} exactly once")  # a packaging bug
    return value.join(parts)


def replay_page(
    network: RoadNetwork,
    config: SimConfig,
    replay: Replay,
    *,
    fps: float = 10.0,
    follow_ego: bool = False,
) -> str:
    """The replay's self-contained HTML page (arguments as for :func:`replay_data`)."""
    data = json.dumps(
        replay_data(network, config, replay, fps=fps, follow_ego=follow_ego),
        allow_nan=False,
        ensure_ascii=False,
        separators=(",", ":"),
    )
    # Inside a <script> element only "</script" or "<!--" could end or change it; JSON allows
    # "<" escaped in its strings, the only place it can occur.
    data = data.replace("<", "\\u003c")
    page = _fill(_template(), _TITLE_MARK, html.escape(replay.title))
    return _fill(page, _DATA_MARK, data)


def save_replay(
    path: str | os.PathLike[str],
    network: RoadNetwork,
    config: SimConfig,
    replay: Replay,
    *,
    fps: float = 10.0,
    follow_ego: bool = False,
) -> None:
    """Write the replay's page to ``path`` (``.html``), atomically.

    Raises:
        ConfigError: if ``path`` does not end in ``.html``, its directory is missing, or the
            replay is inconsistent.
    """
    target = Path(path)
    if target.suffix.lower() != ".html":
        raise ConfigError(f"{target}: a replay page is written as .html; name it *.html")
    if not target.parent.is_dir():
        raise ConfigError(f"cannot write {target}: directory {target.parent} does not exist")
    page = replay_page(network, config, replay, fps=fps, follow_ego=follow_ego)
    write_atomic(target, page.encode("utf-8"))


def page_name(episode_id: str, suffix: str = "") -> str:
    """A file name for an episode's page: its id with characters other than letters, digits,
    ``.``, ``_`` and ``-`` replaced by ``_`` (never ``index.html``, the index's)."""
    safe = "".join(c if c.isascii() and (c.isalnum() or c in "._-") else "_" for c in episode_id)
    safe = safe.lstrip(".") or "episode"
    name = f"{safe}{suffix}"
    return f"{name}_.html" if name == "index" else f"{name}.html"


def save_replay_index(
    directory: str | os.PathLike[str], title: str, pages: list[tuple[str, Replay]]
) -> Path:
    """Write ``directory/index.html``: a list of the replay pages (file name, replay) with each
    episode's title, outcome and length, linked. Returns its path."""
    rows = "\n".join(
        f'<tr><td><a href="{html.escape(name)}">{html.escape(replay.title)}</a></td>'
        f'<td class="{html.escape(replay.outcome)}">{html.escape(replay.outcome)}</td>'
        f"<td>{replay.num_steps}</td></tr>"
        for name, replay in pages
    )
    outcome_css = "".join(
        f".{name}{{color:rgb{rgb}}}" for name, rgb in style.OUTCOME_RGB.items() if name != "running"
    )
    page = (
        '<!doctype html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>"
        "body{font:14px system-ui,sans-serif;margin:2em;color:#1e1e1e}"
        "td,th{padding:.2em .8em;text-align:left}"
        f"{outcome_css}</style></head><body>"
        f"<h1>{html.escape(title)}</h1><table><tr><th>episode</th><th>outcome</th>"
        f"<th>steps</th></tr>\n{rows}\n</table></body></html>\n"
    )
    target = Path(directory) / "index.html"
    write_atomic(target, page.encode("utf-8"))
    return target
