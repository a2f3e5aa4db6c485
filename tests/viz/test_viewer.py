"""The replay page in a real browser (headless Chromium): it loads without errors or requests,
draws the map and the vehicles, and its controls move the frame."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from midas.viz.html import Replay, save_replay
from midas.viz.style import AGENT_RGB, BACKGROUND_RGB, EGO_RGB, LANE_RGB, LEARNED_RGB, ROAD_RGB
from tests.viz.browser import Chromium, find_chromium
from tests.viz.replays import SIM, fleet_replay, network, oracle_replay, q_network_replay

WIDTH, HEIGHT = 1280, 960


@pytest.fixture(scope="module")
def browser() -> Iterator[Chromium]:
    executable = find_chromium()
    if executable is None:
        pytest.skip(
            "no Chromium on PATH: `make setup` installs Debian's chromium where apt-get and "
            "root are at hand; the browser tests of the replay viewer need it"
        )
    chromium = Chromium(executable, WIDTH, HEIGHT)
    try:
        yield chromium
    finally:
        chromium.close()


def _open(browser: Chromium, path: Path) -> None:
    browser.events.clear()
    browser.open(path.resolve().as_uri())


def _page(tmp_path: Path, replay: Replay, name: str = "episode.html") -> Path:
    path = tmp_path / name
    save_replay(path, network(), SIM, replay)
    return path


def _map_area(browser: Chromium, shot: NDArray[np.uint8]) -> NDArray[np.uint8]:
    left, top, width, height = browser.evaluate(
        "(() => { const r = document.getElementById('map').getBoundingClientRect();"
        " return [r.left, r.top, r.width, r.height]; })()"
    )
    assert width > 200 and height > 200
    return shot[int(top) + 2 : int(top + height) - 2, int(left) + 2 : int(left + width) - 2]


def _pixels_near(image: NDArray[np.uint8], rgb: tuple[int, int, int], tol: int = 12) -> int:
    diff = np.abs(image.astype(np.int16) - np.array(rgb, np.int16)).max(axis=-1)
    return int((diff <= tol).sum())


def _frame(browser: Chromium) -> int:
    shown = browser.evaluate("document.getElementById('frame').textContent")
    drawn = browser.evaluate("document.getElementById('map').dataset.frame")
    assert shown == drawn  # the counter and the canvas agree
    return int(shown)


def test_the_page_loads_draws_the_map_and_makes_no_request(
    browser: Chromium, tmp_path: Path
) -> None:
    page = _page(tmp_path, oracle_replay())
    _open(browser, page)
    assert browser.errors() == []
    # The page itself is the only thing loaded: no network, no other file.
    assert browser.requests() == [page.resolve().as_uri()]
    assert browser.evaluate("document.title") == oracle_replay().title
    vehicles = int(browser.evaluate("document.getElementById('map').dataset.vehicles"))
    assert vehicles == int(oracle_replay().active[0].sum())
    area = _map_area(browser, browser.screenshot())
    total = area.shape[0] * area.shape[1]
    background = _pixels_near(area, BACKGROUND_RGB, 3)
    assert background < 0.8 * total  # far from blank
    assert _pixels_near(area, ROAD_RGB, 4) > 0.1 * total  # the road surface
    assert _pixels_near(area, LANE_RGB, 30) > 500  # lane centrelines
    assert _pixels_near(area, EGO_RGB, 20) > 20  # the ego
    assert browser.evaluate("document.getElementById('frames').textContent") == str(
        oracle_replay().num_steps
    )


def test_the_controls_move_the_frame(browser: Chromium, tmp_path: Path) -> None:
    replay = oracle_replay()
    T = replay.num_steps
    _open(browser, _page(tmp_path, replay))
    assert _frame(browser) == 0
    before = _map_area(browser, browser.screenshot())
    browser.click("#next")
    assert _frame(browser) == 1
    browser.click("#next")
    assert _frame(browser) == 2
    after = _map_area(browser, browser.screenshot())
    assert np.any(before != after)  # the vehicles moved on the canvas
    browser.click("#prev")
    assert _frame(browser) == 1
    browser.click("#last")
    assert _frame(browser) == T
    assert replay.outcome in browser.evaluate("document.getElementById('step').textContent")
    browser.click("#first")
    assert _frame(browser) == 0
    # Keys step too, and space plays and pauses.
    browser.evaluate("document.activeElement.blur()")
    browser.press("ArrowRight", "ArrowRight", 39)
    browser.press("ArrowRight", "ArrowRight", 39)
    assert _frame(browser) == 2
    browser.press(" ", "Space", 32)
    assert browser.evaluate("window.midasReplay.playing") is True
    browser.press(" ", "Space", 32)
    assert browser.evaluate("window.midasReplay.playing") is False
    browser.evaluate("window.midasReplay.setFrame(2)")
    # The slider scrubs.
    browser.evaluate(
        "(() => { const s = document.getElementById('scrub'); s.value = '7';"
        " s.dispatchEvent(new Event('input')); })()"
    )
    assert _frame(browser) == 7
    # A click on the timeline jumps to the step under the pointer.
    left, top, width, height = browser.evaluate(
        "(() => { const r = document.getElementById('timeline').getBoundingClientRect();"
        " return [r.left, r.top, r.width, r.height]; })()"
    )
    pad = 34
    browser.click_at(left + pad + 0.5 * (width - 2 * pad), top + height / 2)
    assert abs(_frame(browser) - T / 2) <= 1
    # Play runs on by itself, faster at a higher speed, and stops at the last frame.
    browser.evaluate(
        "(() => { const s = document.getElementById('speed'); s.value = '8';"
        " s.dispatchEvent(new Event('change')); })()"
    )
    start = _frame(browser)
    browser.click("#play")
    assert browser.evaluate("document.getElementById('play').textContent") == "Pause"
    deadline = time.monotonic() + 30.0
    while browser.evaluate("window.midasReplay.playing") and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _frame(browser) == T > start
    assert browser.evaluate("document.getElementById('play').textContent") == "Play"
    browser.click("#play")  # from the end it starts over
    browser.click("#play")
    assert _frame(browser) < T
    assert browser.errors() == []


def test_the_ttc_and_q_value_panels_follow_the_frame(browser: Chromium, tmp_path: Path) -> None:
    replay = q_network_replay()
    assert replay.q_values is not None
    _open(browser, _page(tmp_path, replay))
    assert browser.errors() == []
    t = int(np.flatnonzero((np.isfinite(replay.ttc) & replay.near[:, None, :]).any(axis=(1, 2)))[0])
    browser.evaluate(f"window.midasReplay.setFrame({t})")
    assert _frame(browser) == t
    q_text = browser.evaluate("document.getElementById('qvalues').innerText")
    assert "head 1" in q_text and "head 2" in q_text and "mean" in q_text
    for head in range(2):
        for action in range(2):
            assert f"{replay.q_values[t, head, action]:.3f}" in q_text
    chosen = browser.evaluate("document.querySelector('#qvalues .chosen').cellIndex")
    assert chosen == 1 + int(replay.ego_action[t])  # the greedy action is marked
    ttc_text = browser.evaluate("document.getElementById('ttc').innerText")
    near = [j for j in np.flatnonzero(replay.near[t])]
    for j in near:
        assert str(int(replay.agent_id[j])) in ttc_text
    finite = replay.ttc[t][:, replay.near[t]]
    assert f"{finite[np.isfinite(finite)].min():.2f}" in ttc_text
    # A rule-based planner's page says it has no Q-values.
    _open(browser, _page(tmp_path, oracle_replay(), "oracle.html"))
    assert "rule-based" in browser.evaluate("document.getElementById('qvalues').innerText")
    assert browser.errors() == []


def test_a_fleet_page_draws_its_learned_vehicles_and_follows_one(
    browser: Chromium, tmp_path: Path
) -> None:
    replay = fleet_replay()
    assert replay.learned is not None and replay.learned[1:].any() and (~replay.learned).any()
    _open(browser, _page(tmp_path, replay, "fleet.html"))
    assert browser.errors() == []
    area = _map_area(browser, browser.screenshot())
    assert _pixels_near(area, LEARNED_RGB, 20) > 20 and _pixels_near(area, AGENT_RGB, 20) > 20
    legend = browser.evaluate("document.getElementById('legend').innerText")
    assert "followed" in legend and "learned" in legend and "Oracle" in legend
    assert "followed's action" in browser.evaluate("document.getElementById('step').innerText")
    assert "fleet" in browser.evaluate("document.getElementById('qvalues').innerText")
    follow = browser.evaluate("document.getElementById('follow').parentElement.innerText")
    assert follow.strip() == "follow the followed vehicle"
    browser.click("#last")
    assert _frame(browser) == replay.num_steps
    # A single ego's page keeps its words and colours.
    _open(browser, _page(tmp_path, oracle_replay(), "single.html"))
    legend = browser.evaluate("document.getElementById('legend').innerText")
    assert "ego" in legend and "learned" not in legend and "followed" not in legend
    assert _pixels_near(_map_area(browser, browser.screenshot()), LEARNED_RGB, 20) == 0
    assert browser.errors() == []


def test_the_harness_sees_a_broken_page(browser: Chromium, tmp_path: Path) -> None:
    """The checks above can fail: errors, console errors and requests are all caught."""
    page = tmp_path / "broken.html"
    page.write_text(
        "<!doctype html><html><body><img src='missing.png'><script>"
        "console.error('seen'); null.frame;</script></body></html>"
    )
    _open(browser, page)
    errors = browser.errors()
    assert any("seen" in e for e in errors)
    assert any("TypeError" in e for e in errors)
    assert any(url.endswith("missing.png") for url in browser.requests())
    # A page whose data is not valid JSON fails loudly too.
    good = _page(tmp_path, oracle_replay(), "good.html").read_text(encoding="utf-8")
    start = good.index('id="replay-data">') + len('id="replay-data">')
    (tmp_path / "bad-data.html").write_text(good[:start] + "{" + good[start:], encoding="utf-8")
    _open(browser, tmp_path / "bad-data.html")
    assert any("SyntaxError" in e for e in browser.errors())
