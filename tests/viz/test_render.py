"""Tests of the renderer and the GIF writer."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import GifImagePlugin, Image

from midas.errors import ConfigError
from midas.planners import make_planner
from midas.roads import RoadNetwork, builtin_map
from midas.scenarios import GenericEpisodes
from midas.sim import World
from midas.viz import Renderer, save_gif
from midas.viz.render import View
from midas.viz.style import EGO_RGB, GO_RGB, NO_ACTION_RGB, STOP_RGB

SIZE_PX = 400


@pytest.fixture(scope="module")
def network() -> RoadNetwork:
    return builtin_map()


@pytest.fixture(scope="module")
def renderer(network: RoadNetwork) -> Renderer:
    return Renderer(network, World(network).config, size_px=SIZE_PX)


def make_world(network: RoadNetwork, seed: int = 0, steps: int = 0) -> World:
    world = World(network, num_worlds=1)
    world.reset([GenericEpisodes(network).draw(np.random.default_rng(seed))])
    planner = make_planner("oracle")
    for _ in range(steps):
        world.step(planner.act(world))
    return world


def pixels_near(
    frame: NDArray[np.uint8], col_row: NDArray[np.float64], radius: int
) -> NDArray[np.uint8]:
    """The (K, 3) pixels of ``frame`` within ``radius`` pixels of (column, row)."""
    c, r = int(col_row[0]), int(col_row[1])
    return frame[r - radius : r + radius + 1, c - radius : c + radius + 1].reshape(-1, 3)


def has_colour(pixels: NDArray[np.uint8], rgb: tuple[int, int, int]) -> bool:
    return bool(np.any(np.all(pixels == np.array(rgb, np.uint8), axis=-1)))


def test_frame_shape_and_dtype(network: RoadNetwork, renderer: Renderer) -> None:
    frame = renderer.frame(make_world(network))
    assert frame.dtype == np.uint8
    assert frame.shape == (renderer.height_px, renderer.width_px, 3)
    assert renderer.width_px == SIZE_PX
    assert SIZE_PX < renderer.height_px < 1.1 * SIZE_PX
    assert frame.flags.c_contiguous


@pytest.mark.parametrize("view", ["map", "ego"])
def test_ego_colour_at_ego_position(network: RoadNetwork, renderer: Renderer, view: View) -> None:
    world = make_world(network, steps=3)
    frame = renderer.frame(world, view=view)
    ego_px = renderer.world_to_pixel(world.poses()[0, 0, :2])
    assert has_colour(pixels_near(frame, ego_px, 2), EGO_RGB)
    if view == "ego":
        centre = (renderer.width_px / 2, renderer.height_px - renderer.width_px / 2)
        np.testing.assert_allclose(ego_px, centre, atol=1.0)


def test_ego_colour_absent_without_ego(network: RoadNetwork, renderer: Renderer) -> None:
    empty = World(network, num_worlds=1)  # nothing loaded: every slot is empty
    frame = renderer.frame(empty, view="ego")
    map_area = frame[renderer.height_px - renderer.width_px :].reshape(-1, 3)
    assert not has_colour(map_area, EGO_RGB)


def test_edge_shows_last_action(network: RoadNetwork, renderer: Renderer) -> None:
    world = make_world(network)
    cfg = world.config

    def rear_edge_pixels() -> NDArray[np.uint8]:
        frame = renderer.frame(world, view="ego")
        x, y, h = world.poses()[0, 0]
        rear = (
            x - 0.5 * cfg.vehicle_length * math.cos(h),
            y - 0.5 * cfg.vehicle_length * math.sin(h),
        )
        return pixels_near(frame, renderer.world_to_pixel(rear), 2)

    assert has_colour(rear_edge_pixels(), NO_ACTION_RGB)
    planner = make_planner("oracle")
    seen = set()
    for _ in range(3):
        world.step(planner.act(world))
        went = bool(world.action_taken[0, 0])
        seen.add(went)
        pixels = rear_edge_pixels()
        assert has_colour(pixels, GO_RGB if went else STOP_RGB)
        assert not has_colour(pixels, STOP_RGB if went else GO_RGB)
    assert seen == {False, True}, "the scene should show the ego both stopping and going"


def test_frames_differ_after_a_step(network: RoadNetwork, renderer: Renderer) -> None:
    world = make_world(network)
    before = renderer.frame(world)
    planner = make_planner("oracle")
    world.step(planner.act(world))
    after = renderer.frame(world)
    map_rows = slice(renderer.height_px - renderer.width_px, None)  # below the title band
    assert not np.array_equal(before[map_rows], after[map_rows])


def test_deterministic(network: RoadNetwork, renderer: Renderer) -> None:
    world_a = make_world(network, seed=3, steps=5)
    world_b = make_world(network, seed=3, steps=5)
    first = renderer.frame(world_a)
    renderer.frame(make_world(network, seed=4), view="ego")  # a different view and world between
    assert renderer.frame(world_b).tobytes() == first.tobytes()
    fresh = Renderer(network, world_a.config, size_px=SIZE_PX)
    assert fresh.frame(world_a).tobytes() == first.tobytes()


def test_save_gif_round_trip(network: RoadNetwork, renderer: Renderer, tmp_path: Path) -> None:
    world = make_world(network)
    planner = make_planner("oracle")
    frames = []
    for _ in range(3):
        frames.append(renderer.frame(world))
        world.step(planner.act(world))
    path = tmp_path / "episode.gif"
    save_gif(frames, path, fps=5.0)
    assert [p.name for p in tmp_path.iterdir()] == ["episode.gif"]
    with Image.open(path) as gif:
        assert isinstance(gif, GifImagePlugin.GifImageFile)
        assert gif.n_frames == 3
        assert gif.size == (renderer.width_px, renderer.height_px)
        assert gif.info["duration"] == 200
        gif.seek(1)
        shown = np.asarray(gif.convert("RGB"), dtype=np.int16)
    # Quantised to at most 256 colours, so close to the frame rather than equal.
    assert np.abs(shown - frames[1]).mean() < 2.0


def test_save_gif_replaces_existing_file(tmp_path: Path) -> None:
    path = tmp_path / "out.gif"
    path.write_bytes(b"old")
    frame = np.zeros((8, 8, 3), np.uint8)
    save_gif([frame], str(path))
    with Image.open(path) as gif:
        assert isinstance(gif, GifImagePlugin.GifImageFile)
        assert gif.n_frames == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.gif"]


@pytest.mark.parametrize("fps", [0.0, -1.0, math.nan, math.inf, 1e-9, 1000.0])
def test_save_gif_rejects_bad_fps(tmp_path: Path, fps: float) -> None:
    with pytest.raises(ConfigError, match="fps"):
        save_gif([np.zeros((4, 4, 3), np.uint8)], tmp_path / "x.gif", fps=fps)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "frames",
    [
        [],
        [np.zeros((4, 4, 3), np.float32)],
        [np.zeros((4, 4), np.uint8)],
        [np.zeros((4, 4, 3), np.uint8), np.zeros((5, 4, 3), np.uint8)],
    ],
)
def test_save_gif_rejects_bad_frames(tmp_path: Path, frames: list[NDArray[np.generic]]) -> None:
    with pytest.raises(ConfigError):
        save_gif(frames, tmp_path / "x.gif")  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_save_gif_rejects_missing_directory(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        save_gif([np.zeros((4, 4, 3), np.uint8)], tmp_path / "missing" / "x.gif")


def test_renderer_rejects_bad_input(network: RoadNetwork, renderer: Renderer) -> None:
    world = make_world(network)
    with pytest.raises(ConfigError, match="size_px"):
        Renderer(network, world.config, size_px=10)
    with pytest.raises(ConfigError, match="view"):
        Renderer(network, world.config, view="bird")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="view"):
        renderer.frame(world, view="bird")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="index"):
        renderer.frame(world, index=1)
    with pytest.raises(ConfigError, match="index"):
        renderer.frame(world, index=-1)
    with pytest.raises(ConfigError, match=r"\(\.\.\., 2\)"):
        renderer.world_to_pixel([1.0, 2.0, 3.0])
