"""The labelled map drawing of ``midas map show``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image

from midas.errors import ConfigError
from midas.roads import RoadNetwork, builtin_map, load_map
from midas.roads.neighborhood import CENTER as C
from midas.roads.resolve import example_map_path
from midas.roads.twin_roundabouts import EAST_OFFSET as D
from midas.viz.mapview import CROSS_RGB, KIND_RGB, MARGIN_M, MERGE_RGB, draw_map, save_map_png
from midas.viz.shapes import lane_polyline

EXAMPLE = example_map_path("loop")
WIDTH = 600


def _has_colour(image: NDArray[np.uint8], rgb: tuple[int, int, int], tol: int = 12) -> bool:
    return bool(np.any(np.all(np.abs(image.astype(int) - np.array(rgb)) <= tol, axis=-1)))


@pytest.fixture(scope="module")
def neighborhood_image() -> NDArray[np.uint8]:
    return draw_map(builtin_map(), WIDTH)


def test_image_size_follows_the_map_aspect(neighborhood_image: NDArray[np.uint8]) -> None:
    twin = draw_map(builtin_map("twin-roundabouts"), WIDTH)
    assert neighborhood_image.dtype == np.uint8 and neighborhood_image.shape[1:] == (WIDTH, 3)
    assert twin.shape[1:] == (WIDTH, 3)
    # The neighborhood is square, the twin map wider than tall; both have one title band on top.
    # Its lanes span [0, D + 2C] × [0, 2C], the neighborhood's [0, 2C] × [0, 2C].
    wide, tall = D + 2 * C + 2 * MARGIN_M, 2 * C + 2 * MARGIN_M
    assert neighborhood_image.shape[0] - twin.shape[0] == WIDTH - round(WIDTH * tall / wide)


def test_kinds_and_conflict_points_are_drawn(
    neighborhood_image: NDArray[np.uint8], tmp_path: Path
) -> None:
    for rgb in (*KIND_RGB.values(), CROSS_RGB, MERGE_RGB):
        assert _has_colour(neighborhood_image, rgb), rgb
    # A map of corners only, without conflict points: neither marker colour nor the other kinds,
    # not even in the legend.
    loop = draw_map(load_map(EXAMPLE), WIDTH)
    assert _has_colour(loop, KIND_RGB["corner"])
    for rgb in (KIND_RGB["t-intersection"], KIND_RGB["roundabout"], CROSS_RGB, MERGE_RGB):
        assert not _has_colour(loop, rgb), rgb


def _lowercased(net: RoadNetwork) -> RoadNetwork:
    """``net`` with every lane id in lower case: the same drawing but for the lane labels."""
    return RoadNetwork(
        net.name,
        [
            type(ln)(ln.id.lower(), ln.start, ln.heading, ln.curvature, ln.length)
            for ln in net.lanes
        ],
        {ln.id.lower(): [s.lower() for s in net.successors(ln.id)] for ln in net.lanes},
        [type(it)(it.id, it.kind, tuple(i.lower() for i in it.lanes)) for it in net.intersections],
    )


def test_each_lane_id_is_drawn_beside_its_lane_on_its_right() -> None:
    """Renaming the lanes changes the drawing only at the lane labels: at each lane, 40 % along
    it, 1.1 m to the right of its direction of travel (its mirror on the left is 2.2 m away)."""
    net = load_map(EXAMPLE)
    drawn = draw_map(net, WIDTH)
    assert np.array_equal(drawn, draw_map(net, WIDTH))
    rows, cols = np.nonzero(np.any(drawn != draw_map(_lowercased(net), WIDTH), axis=-1))
    # Pixel centres in metres of the map: the map fills the image below the title band.
    points = np.concatenate([lane_polyline(ln) for ln in net.lanes])
    lo = points.min(axis=0) - MARGIN_M
    px_per_m = WIDTH / float(points.max(axis=0)[0] + MARGIN_M - lo[0])
    x = lo[0] + (cols + 0.5) / px_per_m
    y = lo[1] + (drawn.shape[0] - rows - 0.5) / px_per_m
    anchors = []
    for lane in net.lanes:
        ax, ay, heading = lane.pose_at(0.4 * lane.length)
        anchors.append((ax + 1.1 * np.sin(heading), ay - 1.1 * np.cos(heading)))
    anchor = np.array(anchors)
    dist = np.hypot(x[:, None] - anchor[None, :, 0], y[:, None] - anchor[None, :, 1])
    # A label "S0" at 0.85 m is about 1.3 m × 0.9 m: every changed pixel lies within 1.2 m of a
    # label's spot, and every lane's label changed.
    assert rows.size > 0 and np.all(dist.min(axis=1) <= 1.2)
    assert set(np.argmin(dist, axis=1).tolist()) == set(range(len(net.lanes)))


def test_png_holds_the_drawing_and_is_written_atomically(tmp_path: Path) -> None:
    path = tmp_path / "map.png"
    size = save_map_png(builtin_map(), path, WIDTH)
    with Image.open(path) as im:
        assert im.format == "PNG" and im.mode == "RGB" and im.size == size and size[0] == WIDTH
        np.testing.assert_array_equal(np.asarray(im), draw_map(builtin_map(), WIDTH))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.png"]
    with pytest.raises(ConfigError, match="does not exist"):
        save_map_png(builtin_map(), tmp_path / "missing" / "map.png", WIDTH)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.png"]


@pytest.mark.parametrize("width", [100, 10_000, 600.0, True])
def test_bad_widths_are_refused(width: object) -> None:
    with pytest.raises(ConfigError, match="width_px"):
        draw_map(builtin_map(), width)  # type: ignore[arg-type]
