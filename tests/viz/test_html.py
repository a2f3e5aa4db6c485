"""The replay page builder: the episode's JSON in the page, self-contained, validated."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from midas.errors import ConfigError
from midas.viz.html import (
    REPLAY_FORMAT,
    TTC_HYPOTHESES,
    Replay,
    page_name,
    replay_data,
    replay_page,
    save_replay,
    save_replay_index,
)
from tests.viz.replays import SIM, network, oracle_replay, q_network_replay

_DATA = re.compile(r'<script type="application/json" id="replay-data">(.*?)</script>', re.S)


def embedded(page: str) -> dict[str, Any]:
    """The JSON document a page holds."""
    found = _DATA.findall(page)
    assert len(found) == 1
    data: dict[str, Any] = json.loads(found[0])
    return data


def test_the_page_holds_the_episode_as_json() -> None:
    replay = oracle_replay()
    page = replay_page(network(), SIM, replay, fps=5.0, follow_ego=True)
    data = embedded(page)
    # What the page holds is replay_data's document, exactly.
    assert data == json.loads(
        json.dumps(replay_data(network(), SIM, replay, fps=5.0, follow_ego=True))
    )
    T, N = replay.num_steps, len(replay.agent_id)
    assert data["format"] == REPLAY_FORMAT and data["steps"] == T > 10
    assert data["fps"] == 5.0 and data["follow_ego"] is True and data["dt"] == SIM.dt
    assert data["outcome"] == replay.outcome
    assert len(data["poses"]) == T + 1 and all(len(frame) == N for frame in data["poses"])
    for t in (0, T // 2, T):
        for j in range(N):
            pose = data["poses"][t][j]
            assert (pose is None) == (not replay.active[t, j])
            if pose is not None:
                np.testing.assert_allclose(pose, replay.poses[t, j], atol=0.006)
    assert data["executed"] == replay.executed.tolist()
    assert data["ego_action"] == replay.ego_action.tolist()
    assert data["agent_id"][0] == 0 and sorted(data["agent_id"][1:21]) == list(range(1, 21))
    assert data["q_values"] is None and data["q_heads"] == 0  # the Oracle has none
    net = network()
    assert len(data["map"]["lanes"]) == len(net.lanes)
    assert {i["id"] for i in data["map"]["intersections"]} == {i.id for i in net.intersections}
    x0, x1, y0, y1 = data["map"]["bounds"]
    assert x1 - x0 == pytest.approx(y1 - y0) and x1 > x0
    assert data["observation_reach"] == pytest.approx(
        SIM.observation_range + 2 * SIM.footprint_radius
    )
    # The route starts at the ego's first pose and ends at its goal.
    route = data["ego_route"]
    np.testing.assert_allclose(route[:2], replay.poses[0, 0, :2], atol=0.01)
    assert data["ttc_hypotheses"] == list(TTC_HYPOTHESES)


def test_ttcs_are_listed_for_the_neighbours_and_infinity_is_null() -> None:
    replay = oracle_replay()
    data = replay_data(network(), SIM, replay)
    finite = 0
    for t, rows in enumerate(data["ttc"]):
        listed = {row[0] for row in rows}
        expected = set(np.flatnonzero(replay.near[t] | np.isfinite(replay.ttc[t]).any(axis=0)))
        assert listed == expected
        for slot, cur, go_stop, go_go, near in rows:
            assert near == bool(replay.near[t, slot])
            for value, want in zip((cur, go_stop, go_go), replay.ttc[t, :, slot], strict=True):
                assert (value is None) == np.isinf(want)
                finite += value is not None
    assert finite > 0  # the episode has some TTCs to show
    json.dumps(data, allow_nan=False)  # no inf or NaN left: strict JSON


def test_q_values_of_a_learned_planner_are_in_the_page() -> None:
    replay = q_network_replay()
    assert replay.q_values is not None
    data = embedded(replay_page(network(), SIM, replay))
    assert data["q_heads"] == 2
    q = np.array(data["q_values"], dtype=np.float64)
    assert q.shape == (replay.num_steps, 2, 2)
    np.testing.assert_allclose(q, replay.q_values, atol=6e-5)
    # The planner is greedy in the heads' mean (no exploration here).
    np.testing.assert_array_equal(q.mean(axis=1).argmax(axis=1), replay.ego_action)


def test_the_page_is_self_contained() -> None:
    page = replay_page(network(), SIM, q_network_replay())
    assert "http://" not in page and "https://" not in page
    assert re.search(r"\b(src|href)\s*=", page) is None
    for reference in ("<link", "@import", "url(", "fetch(", "XMLHttpRequest", "import("):
        assert reference not in page, reference
    # Two scripts, both inline: the data and the viewer.
    assert page.count("<script") == 2 and page.count("</script>") == 2
    assert page.startswith("<!doctype html>") and page.rstrip().endswith("</html>")


def test_text_cannot_break_out_of_the_page() -> None:
    hostile = '</script><script>alert("x")</script><!-- & "quotes"'
    replay = dataclasses.replace(
        oracle_replay(), title=hostile, info=(("note", hostile), *oracle_replay().info)
    )
    page = replay_page(network(), SIM, replay)
    assert page.count("</script>") == 2  # the data's and the viewer's, no more
    assert "<!--" not in page.split('id="replay-data">', 1)[1]
    data = embedded(page)
    assert data["title"] == hostile and data["info"][0] == ["note", hostile]
    assert "<title>&lt;/script&gt;&lt;script&gt;alert(&quot;x&quot;)" in page


def _broken(**changes: Any) -> Replay:
    return dataclasses.replace(oracle_replay(), **changes)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"outcome": "crashed"}, "outcome must be one of"),
        ({"poses": np.zeros((3, 26, 3))}, "'poses' must have shape"),
        ({"agent_id": np.zeros((2, 2), np.int32)}, "agent_id must be (N,)"),
        ({"ego_action": np.zeros(0, np.int8)}, "T ≥ 1"),
        ({"ego_route": ("no-such-lane",)}, "'ego_route': lanes no-such-lane are not on map"),
        ({"ego_route": ()}, "'ego_route' is empty"),
    ],
)
def test_a_bad_replay_is_refused(changes: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        replay_page(network(), SIM, _broken(**changes))


def test_bad_values_inside_a_replay_are_refused() -> None:
    base = oracle_replay()
    actions = base.executed.copy()
    actions[0, 0] = 2
    ttc = base.ttc.copy()
    ttc[0, 0, 1] = np.nan
    poses = base.poses.copy()
    poses[1, 0, 0] = np.inf
    active = base.active.copy()
    active[2, 0] = False
    q = np.zeros((base.num_steps, 2, 3), np.float32)
    for changes, message in (
        ({"executed": actions}, "actions must be 0 (stop) or 1 (go)"),
        ({"ttc": ttc}, "'ttc' must hold times"),
        ({"poses": poses}, "'poses' holds NaN or inf"),
        ({"active": active}, "the ego (slot 0) must be in every frame"),
        ({"q_values": q}, "'q_values' must have shape"),
    ):
        with pytest.raises(ConfigError, match=re.escape(message)):
            _broken(**changes).validate()
    for fps in (0.0, -1.0, float("nan"), float("inf"), True):
        with pytest.raises(ConfigError, match="fps must be a positive number"):
            replay_data(network(), SIM, base, fps=fps)


def test_save_replay_writes_the_page_and_checks_the_path(tmp_path: Path) -> None:
    target = tmp_path / "episode.html"
    save_replay(target, network(), SIM, oracle_replay(), fps=4.0)
    assert target.read_text(encoding="utf-8") == replay_page(
        network(), SIM, oracle_replay(), fps=4.0
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode.html"]  # no temporary left
    with pytest.raises(ConfigError, match=r"written as \.html"):
        save_replay(tmp_path / "episode.gif", network(), SIM, oracle_replay())
    with pytest.raises(ConfigError, match="does not exist"):
        save_replay(tmp_path / "missing" / "e.html", network(), SIM, oracle_replay())


def test_page_names_are_safe_file_names() -> None:
    assert page_name("interaction-0007") == "interaction-0007.html"
    assert page_name("generic-test-001", "-trial2") == "generic-test-001-trial2.html"
    assert page_name("t4:I0+F5") == "t4_I0_F5.html"
    assert page_name("../../etc/passwd") == "_.._etc_passwd.html"
    assert page_name("index") == "index_.html"
    assert page_name("...") == "episode.html"
    assert page_name("β-ü") == "_-_.html"


def test_the_index_links_every_page(tmp_path: Path) -> None:
    pages = [("a.html", oracle_replay()), ("b <c>.html", q_network_replay())]
    index = save_replay_index(tmp_path, "replays <of> tests", pages)
    text = index.read_text(encoding="utf-8")
    assert index == tmp_path / "index.html"
    assert '<a href="a.html">' in text and '<a href="b &lt;c&gt;.html">' in text
    assert "<title>replays &lt;of&gt; tests</title>" in text
    assert text.count("<tr>") == 3 and f"<td>{oracle_replay().num_steps}</td>" in text
