"""The built-in ``neighborhood`` map against the original implementation's map and its constants.

The reference is the appendix table "all 96 lane segments" of the original implementation's notes
(values rounded to 3 decimals). Our map is built from the constants without the original's 1 cm
gaps between lanes, so a few reference coordinates differ by 0.01 m (or 0.009 m) on purpose:

* the 16 m T-intersection straights start or end at 62.340 / 46.320 in the reference (B6, B7, D6,
  D7 at 62.340; F6, F7, H6, H7 at 46.320); ours meet their neighbours at 62.330 / 46.330;
* the 23.33 m corner straights (A0–A3, C0–C3, G0–G3, I0–I3) start or end at 98.670 / 9.990 in the
  reference; ours meet the corner curves at 98.661 (= 2C − 10) and 10.000. Their length is
  23.330 in both (the reference's length field, not its points).

:data:`GAP_FIXES` maps those reference values to ours; every other number must agree to 3 decimals.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from midas.errors import MapError
from midas.roads import RoadNetwork, build_neighborhood, builtin_map
from midas.roads.geometry import wrap_angle
from midas.roads.neighborhood import CENTER, DX1, DX2, DY1, DY2, EXTENT

C = 54.330302779823

# The reference appendix table, verbatim.
REFERENCE_TABLE = """
| E0 | - | (36.000, 56.330) | (23.000, 56.330) | straight h=-3.1416 | 13.000 | 1301 | along | E8 | D3 |
| E1 | - | (23.000, 52.330) | (36.000, 52.330) | straight h=0.0000 | 13.000 | 1301 | along | D2 | E9 |
| E2 | - | (52.330, 36.000) | (52.330, 23.000) | straight h=-1.5708 | 13.000 | 1301 | along | E10 | H3 |
| E3 | - | (56.330, 23.000) | (56.330, 36.000) | straight h=1.5708 | 13.000 | 1301 | along | H2 | E11 |
| E4 | - | (72.661, 52.330) | (85.661, 52.330) | straight h=0.0000 | 13.000 | 1301 | along | E12 | F3 |
| E5 | - | (85.661, 56.330) | (72.661, 56.330) | straight h=-3.1416 | 13.000 | 1301 | along | F2 | E13 |
| E6 | - | (56.330, 72.661) | (56.330, 85.661) | straight h=1.5708 | 13.000 | 1301 | along | E14 | B3 |
| E7 | - | (52.330, 85.661) | (52.330, 72.661) | straight h=-1.5708 | 13.000 | 1301 | along | B2 | E15 |
| E8 | r1 | (41.499, 59.930) | (36.000, 56.330) | right r=6 c=(36.000,62.330) | 6.956 | 551 | x | E23 | E0 |
| E9 | r1 | (36.000, 52.330) | (41.499, 48.730) | right r=6 c=(36.000,46.330) | 6.956 | 551 | x | E1 | E17 |
| E10 | r2 | (48.730, 41.499) | (52.330, 36.000) | right r=6 c=(46.330,36.000) | 6.956 | 361 | x | E17 | E2 |
| E11 | r2 | (56.330, 36.000) | (59.930, 41.499) | right r=6 c=(62.330,36.000) | 6.956 | 361 | x | E3 | E19 |
| E12 | r3 | (67.162, 48.730) | (72.661, 52.330) | right r=6 c=(72.661,46.330) | 6.956 | 551 | x | E19 | E4 |
| E13 | r3 | (72.661, 56.330) | (67.162, 59.930) | right r=6 c=(72.661,62.330) | 6.956 | 551 | x | E5 | E21 |
| E14 | r4 | (59.930, 67.162) | (56.330, 72.661) | right r=6 c=(62.330,72.661) | 6.956 | 361 | x | E21 | E6 |
| E15 | r4 | (52.330, 72.661) | (48.730, 67.162) | right r=6 c=(46.330,72.661) | 6.956 | 361 | x | E7 | E23 |
| E16 | r1 | (41.499, 59.930) | (41.499, 48.730) | left r=14 c=(54.330,54.330) | 11.522 | 1121 | y | E23 | E17 |
| E17 | - | (41.499, 48.730) | (48.730, 41.499) | left r=14 c=(54.330,54.330) | 10.469 | 725 | x | E9,E16 | E10,E18 |
| E18 | r2 | (48.730, 41.499) | (59.930, 41.499) | left r=14 c=(54.330,54.330) | 11.522 | 1121 | x | E17 | E19 |
| E19 | - | (59.930, 41.499) | (67.162, 48.730) | left r=14 c=(54.330,54.330) | 10.469 | 725 | x | E18,E11 | E12,E20 |
| E20 | r3 | (67.162, 48.730) | (67.162, 59.930) | left r=14 c=(54.330,54.330) | 11.522 | 1121 | y | E19 | E21 |
| E21 | - | (67.162, 59.930) | (59.930, 67.162) | left r=14 c=(54.330,54.330) | 10.469 | 725 | x | E13,E20 | E14,E22 |
| E22 | r4 | (59.930, 67.162) | (48.730, 67.162) | left r=14 c=(54.330,54.330) | 11.522 | 1121 | x | E21 | E23 |
| E23 | - | (48.730, 67.162) | (41.499, 59.930) | left r=14 c=(54.330,54.330) | 10.469 | 725 | x | E15,E22 | E8,E16 |
| B0 | - | (46.330, 108.661) | (33.330, 108.661) | straight h=-3.1416 | 13.000 | 1301 | along | B6,B10 | A3 |
| B1 | - | (33.330, 104.661) | (46.330, 104.661) | straight h=0.0000 | 13.000 | 1301 | along | A2 | B7,B8 |
| B2 | - | (52.330, 98.661) | (52.330, 85.661) | straight h=-1.5708 | 13.000 | 1301 | along | B8,B11 | E7 |
| B3 | - | (56.330, 85.661) | (56.330, 98.661) | straight h=1.5708 | 13.000 | 1301 | along | E6 | B9,B10 |
| B4 | - | (62.330, 104.661) | (75.330, 104.661) | straight h=0.0000 | 13.000 | 1301 | along | B7,B9 | C1 |
| B5 | - | (75.330, 108.661) | (62.330, 108.661) | straight h=-3.1416 | 13.000 | 1301 | along | C0 | B6,B11 |
| B6 | t4 | (62.340, 108.661) | (46.330, 108.661) | straight h=-3.1416 | 16.000 | 1602 | along | B5 | B0 |
| B7 | t4 | (46.330, 104.661) | (62.340, 104.661) | straight h=0.0000 | 16.000 | 1602 | along | B1 | B4 |
| B8 | t4 | (46.330, 104.661) | (52.330, 98.661) | right r=6 c=(46.330,98.661) | 9.425 | 601 | x | B1 | B2 |
| B9 | t4 | (56.330, 98.661) | (62.330, 104.661) | right r=6 c=(62.330,98.661) | 9.425 | 601 | x | B3 | B4 |
| B10 | t4 | (56.330, 98.661) | (46.330, 108.661) | left r=10 c=(46.330,98.661) | 15.708 | 1001 | x | B3 | B0 |
| B11 | t4 | (62.330, 108.661) | (52.330, 98.661) | left r=10 c=(62.330,98.661) | 15.708 | 1001 | x | B5 | B2 |
| D0 | - | (0.000, 46.330) | (0.000, 33.330) | straight h=-1.5708 | 13.000 | 1301 | along | D6,D10 | G3 |
| D1 | - | (4.000, 33.330) | (4.000, 46.330) | straight h=1.5708 | 13.000 | 1301 | along | G2 | D7,D8 |
| D2 | - | (10.000, 52.330) | (23.000, 52.330) | straight h=0.0000 | 13.000 | 1301 | along | D8,D11 | E1 |
| D3 | - | (23.000, 56.330) | (10.000, 56.330) | straight h=-3.1416 | 13.000 | 1301 | along | E0 | D9,D10 |
| D4 | - | (4.000, 62.330) | (4.000, 75.330) | straight h=1.5708 | 13.000 | 1301 | along | D7,D9 | A1 |
| D5 | - | (0.000, 75.330) | (0.000, 62.330) | straight h=-1.5708 | 13.000 | 1301 | along | A0 | D6,D11 |
| D6 | t1 | (0.000, 62.340) | (0.000, 46.330) | straight h=-1.5708 | 16.000 | 1602 | along | D5 | D0 |
| D7 | t1 | (4.000, 46.330) | (4.000, 62.340) | straight h=1.5708 | 16.000 | 1602 | along | D1 | D4 |
| D8 | t1 | (4.000, 46.330) | (10.000, 52.330) | right r=6 c=(10.000,46.330) | 9.425 | 601 | y | D1 | D2 |
| D9 | t1 | (10.000, 56.330) | (4.000, 62.330) | right r=6 c=(10.000,62.330) | 9.425 | 601 | y | D3 | D4 |
| D10 | t1 | (10.000, 56.330) | (0.000, 46.330) | left r=10 c=(10.000,46.330) | 15.708 | 1001 | y | D3 | D0 |
| D11 | t1 | (0.000, 62.330) | (10.000, 52.330) | left r=10 c=(10.000,62.330) | 15.708 | 1001 | y | D5 | D2 |
| F0 | - | (108.661, 62.330) | (108.661, 75.330) | straight h=1.5708 | 13.000 | 1301 | along | F6,F10 | C3 |
| F1 | - | (104.661, 75.330) | (104.661, 62.330) | straight h=-1.5708 | 13.000 | 1301 | along | C2 | F7,F8 |
| F2 | - | (98.661, 56.330) | (85.661, 56.330) | straight h=-3.1416 | 13.000 | 1301 | along | F8,F11 | E5 |
| F3 | - | (85.661, 52.330) | (98.661, 52.330) | straight h=0.0000 | 13.000 | 1301 | along | E4 | F9,F10 |
| F4 | - | (104.661, 46.330) | (104.661, 33.330) | straight h=-1.5708 | 13.000 | 1301 | along | F7,F9 | I1 |
| F5 | - | (108.661, 33.330) | (108.661, 46.330) | straight h=1.5708 | 13.000 | 1301 | along | I0 | F6,F11 |
| F6 | t3 | (108.661, 46.320) | (108.661, 62.330) | straight h=1.5708 | 16.000 | 1602 | along | F5 | F0 |
| F7 | t3 | (104.661, 62.330) | (104.661, 46.320) | straight h=-1.5708 | 16.000 | 1602 | along | F1 | F4 |
| F8 | t3 | (104.661, 62.330) | (98.661, 56.330) | right r=6 c=(98.661,62.330) | 9.425 | 601 | y | F1 | F2 |
| F9 | t3 | (98.661, 52.330) | (104.661, 46.330) | right r=6 c=(98.661,46.330) | 9.425 | 601 | y | F3 | F4 |
| F10 | t3 | (98.661, 52.330) | (108.661, 62.330) | left r=10 c=(98.661,62.330) | 15.708 | 1001 | y | F3 | F0 |
| F11 | t3 | (108.661, 46.330) | (98.661, 56.330) | left r=10 c=(98.661,46.330) | 15.708 | 1001 | y | F5 | F2 |
| H0 | - | (62.330, 0.000) | (75.330, 0.000) | straight h=0.0000 | 13.000 | 1301 | along | H6,H10 | I3 |
| H1 | - | (75.330, 4.000) | (62.330, 4.000) | straight h=-3.1416 | 13.000 | 1301 | along | I2 | H7,H8 |
| H2 | - | (56.330, 10.000) | (56.330, 23.000) | straight h=1.5708 | 13.000 | 1301 | along | H8,H11 | E3 |
| H3 | - | (52.330, 23.000) | (52.330, 10.000) | straight h=-1.5708 | 13.000 | 1301 | along | E2 | H9,H10 |
| H4 | - | (46.330, 4.000) | (33.330, 4.000) | straight h=-3.1416 | 13.000 | 1301 | along | H7,H9 | G1 |
| H5 | - | (33.330, 0.000) | (46.330, 0.000) | straight h=0.0000 | 13.000 | 1301 | along | G0 | H6,H11 |
| H6 | t2 | (46.320, 0.000) | (62.330, 0.000) | straight h=0.0000 | 16.000 | 1602 | along | H5 | H0 |
| H7 | t2 | (62.330, 4.000) | (46.320, 4.000) | straight h=-3.1416 | 16.000 | 1602 | along | H1 | H4 |
| H8 | t2 | (62.330, 4.000) | (56.330, 10.000) | right r=6 c=(62.330,10.000) | 9.425 | 601 | x | H1 | H2 |
| H9 | t2 | (52.330, 10.000) | (46.330, 4.000) | right r=6 c=(46.330,10.000) | 9.425 | 601 | x | H3 | H4 |
| H10 | t2 | (52.330, 10.000) | (62.330, 0.000) | left r=10 c=(62.330,10.000) | 15.708 | 1001 | x | H3 | H0 |
| H11 | t2 | (46.330, 0.000) | (56.330, 10.000) | left r=10 c=(46.330,10.000) | 15.708 | 1001 | x | H5 | H2 |
| A0 | - | (0.000, 98.670) | (0.000, 75.330) | straight h=-1.5708 | 23.330 | 2335 | along | A5 | D5 |
| A1 | - | (4.000, 75.330) | (4.000, 98.670) | straight h=1.5708 | 23.330 | 2335 | along | D4 | A4 |
| A2 | - | (9.990, 104.661) | (33.330, 104.661) | straight h=0.0000 | 23.330 | 2335 | along | A4 | B1 |
| A3 | - | (33.330, 108.661) | (9.990, 108.661) | straight h=-3.1416 | 23.330 | 2335 | along | B0 | A5 |
| A4 | turn1 | (4.000, 98.661) | (10.000, 104.661) | right r=6 c=(10.000,98.661) | 9.425 | 601 | y | A1 | A2 |
| A5 | turn1 | (10.000, 108.661) | (0.000, 98.661) | left r=10 c=(10.000,98.661) | 15.708 | 1001 | y | A3 | A0 |
| C0 | - | (98.670, 108.661) | (75.330, 108.661) | straight h=-3.1416 | 23.330 | 2335 | along | C5 | B5 |
| C1 | - | (75.330, 104.661) | (98.670, 104.661) | straight h=0.0000 | 23.330 | 2335 | along | B4 | C4 |
| C2 | - | (104.661, 98.670) | (104.661, 75.330) | straight h=-1.5708 | 23.330 | 2335 | along | C4 | F1 |
| C3 | - | (108.661, 75.330) | (108.661, 98.670) | straight h=1.5708 | 23.330 | 2335 | along | F0 | C5 |
| C4 | turn2 | (98.661, 104.661) | (104.661, 98.661) | right r=6 c=(98.661,98.661) | 9.425 | 601 | x | C1 | C2 |
| C5 | turn2 | (108.661, 98.661) | (98.661, 108.661) | left r=10 c=(98.661,98.661) | 15.708 | 1001 | x | C3 | C0 |
| G0 | - | (9.990, 0.000) | (33.330, 0.000) | straight h=0.0000 | 23.330 | 2335 | along | G5 | H5 |
| G1 | - | (33.330, 4.000) | (9.990, 4.000) | straight h=-3.1416 | 23.330 | 2335 | along | H4 | G4 |
| G2 | - | (4.000, 9.990) | (4.000, 33.330) | straight h=1.5708 | 23.330 | 2335 | along | G4 | D1 |
| G3 | - | (0.000, 33.330) | (0.000, 9.990) | straight h=-1.5708 | 23.330 | 2335 | along | D0 | G5 |
| G4 | turn3 | (10.000, 4.000) | (4.000, 10.000) | right r=6 c=(10.000,10.000) | 9.425 | 601 | x | G1 | G2 |
| G5 | turn3 | (0.000, 10.000) | (10.000, 0.000) | left r=10 c=(10.000,10.000) | 15.708 | 1001 | x | G3 | G0 |
| I0 | - | (108.661, 9.990) | (108.661, 33.330) | straight h=1.5708 | 23.330 | 2335 | along | I5 | F5 |
| I1 | - | (104.661, 33.330) | (104.661, 9.990) | straight h=-1.5708 | 23.330 | 2335 | along | F4 | I4 |
| I2 | - | (98.670, 4.000) | (75.330, 4.000) | straight h=-3.1416 | 23.330 | 2335 | along | I4 | H1 |
| I3 | - | (75.330, 0.000) | (98.670, 0.000) | straight h=0.0000 | 23.330 | 2335 | along | H0 | I5 |
| I4 | turn4 | (104.661, 10.000) | (98.661, 4.000) | right r=6 c=(98.661,10.000) | 9.425 | 601 | y | I1 | I2 |
| I5 | turn4 | (98.661, 0.000) | (108.661, 10.000) | left r=10 c=(98.661,10.000) | 15.708 | 1001 | y | I3 | I0 |
"""

#: The reference's 1 cm gap coordinates and the values our gap-free map has instead.
GAP_FIXES = {62.340: 62.330, 46.320: 46.330, 98.670: 98.661, 9.990: 10.000}
#: Lanes whose reference start or end carries a gap coordinate (see the module docstring).
GAP_LANES = {
    *["B6", "B7", "D6", "D7", "F6", "F7", "H6", "H7"],
    *(f"{g}{i}" for g in "ACGI" for i in range(4)),
}

_POINT = re.compile(r"\(([-\d.]+), ([-\d.]+)\)")
_ARC = re.compile(r"(left|right) r=(\d+) c=\(([-\d.]+),([-\d.]+)\)")


def _parse_reference() -> dict[str, dict[str, object]]:
    rows: dict[str, dict[str, object]] = {}
    for line in REFERENCE_TABLE.strip().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        lane_id, grp, start, end, geometry, length, _pts, _axis, pred, succ = cells
        row: dict[str, object] = {
            "group": None if grp == "-" else grp,
            "start": tuple(float(v) for v in _POINT.fullmatch(start).groups()),  # type: ignore[union-attr]
            "end": tuple(float(v) for v in _POINT.fullmatch(end).groups()),  # type: ignore[union-attr]
            "length": float(length),
            "pred": set(pred.split(",")),
            "succ": set(succ.split(",")),
        }
        arc = _ARC.fullmatch(geometry)
        if arc:
            row["turn"] = arc.group(1)
            row["radius"] = float(arc.group(2))
            row["center"] = (float(arc.group(3)), float(arc.group(4)))
        else:
            row["turn"] = None
            row["heading"] = float(geometry.removeprefix("straight h="))
        rows[lane_id] = row
    return rows


REFERENCE = _parse_reference()
ROUND = 5e-4 + 1e-9  # half a unit in the third decimal


def _fix(value: float) -> float:
    return GAP_FIXES.get(round(value, 3), value)


def angle_gap(a: float, b: float) -> float:
    return abs(float(wrap_angle(a - b)))


# ----------------------------------------------------------------------------- size and order
def test_reference_table_is_complete() -> None:
    assert len(REFERENCE) == 96


def test_builtin_map_has_96_lanes_in_reference_order(neighborhood: RoadNetwork) -> None:
    assert neighborhood.name == "neighborhood"
    assert len(neighborhood.lanes) == 96
    assert [ln.id for ln in neighborhood.lanes] == list(REFERENCE)
    assert all(neighborhood.index[ln.id] == i for i, ln in enumerate(neighborhood.lanes))


def test_builtin_map_is_cached_and_unknown_names_fail() -> None:
    assert builtin_map() is builtin_map()
    assert builtin_map("neighborhood").lanes == builtin_map().lanes
    with pytest.raises(MapError, match="unknown built-in map 'town'"):
        builtin_map("town")


def test_building_twice_gives_the_same_map(neighborhood: RoadNetwork) -> None:
    again = build_neighborhood()
    assert again.lanes == neighborhood.lanes
    assert again.successor_index == neighborhood.successor_index
    assert again.intersections == neighborhood.intersections
    assert again.content_hash() == neighborhood.content_hash()


# ----------------------------------------------------------------------------- joins
def test_every_join_is_continuous_in_position_and_heading(neighborhood: RoadNetwork) -> None:
    joins = 0
    for lane in neighborhood.lanes:
        ex, ey = lane.end
        for nxt_id in neighborhood.successors(lane.id):
            nxt = neighborhood.lane(nxt_id)
            assert math.hypot(nxt.start[0] - ex, nxt.start[1] - ey) < 1e-9, (lane.id, nxt_id)
            assert angle_gap(nxt.heading, lane.end_heading) < 1e-9, (lane.id, nxt_id)
            # The pose a hair before the end and a hair after the start nearly coincide.
            x0, y0, h0 = lane.pose_at(lane.length - 1e-6)
            x1, y1, h1 = nxt.pose_at(1e-6)
            assert math.hypot(float(x1 - x0), float(y1 - y0)) < 2.1e-6
            assert angle_gap(float(h1), float(h0)) < 1e-6
            joins += 1
    assert joins == sum(len(s) for s in neighborhood.successor_index)
    assert all(neighborhood.successors(ln.id) for ln in neighborhood.lanes)
    assert all(neighborhood.predecessors(ln.id) for ln in neighborhood.lanes)


def test_map_spans_zero_to_two_c(neighborhood: RoadNetwork) -> None:
    assert pytest.approx(2 * C, abs=1e-12) == EXTENT
    xs, ys = [], []
    for lane in neighborhood.lanes:
        x, y, _ = lane.pose_at(np.linspace(0.0, lane.length, 50))
        xs.append(x)
        ys.append(y)
    x_all, y_all = np.concatenate(xs), np.concatenate(ys)
    assert x_all.min() == pytest.approx(0.0, abs=1e-9) and y_all.min() == pytest.approx(
        0.0, abs=1e-9
    )
    assert x_all.max() == pytest.approx(2 * C, abs=1e-9)
    assert y_all.max() == pytest.approx(2 * C, abs=1e-9)


def test_four_fold_rotational_symmetry(neighborhood: RoadNetwork) -> None:
    """Rotating quarter q by 90° counter-clockwise about (C, C) gives quarter q + 1."""
    t_letters, k_letters = "DHFB", "AGIC"

    def rotated_id(lane_id: str) -> str:
        letter, index = lane_id[0], int(lane_id[1:])
        if letter == "E":
            return f"E{(index // 8) * 8 + (index % 8 + 2) % 8}"
        letters = t_letters if letter in t_letters else k_letters
        return f"{letters[(letters.index(letter) + 1) % 4]}{index}"

    for lane in neighborhood.lanes:
        other = neighborhood.lane(rotated_id(lane.id))
        for s in (0.0, 0.5 * lane.length, lane.length):
            x, y, h = lane.pose_at(s)
            ox, oy, oh = other.pose_at(s)
            # (x, y) → (C − (y − C), C + (x − C))
            assert float(ox) == pytest.approx(C - (float(y) - C), abs=1e-9), lane.id
            assert float(oy) == pytest.approx(C + (float(x) - C), abs=1e-9), lane.id
            assert angle_gap(float(oh), float(h) + math.pi / 2) < 1e-9, lane.id
        assert other.length == pytest.approx(lane.length, abs=1e-12)
        assert {rotated_id(s) for s in neighborhood.successors(lane.id)} == set(
            neighborhood.successors(other.id)
        )


# ----------------------------------------------------------------------------- intersections
def test_twelve_intersections_with_kinds_and_lane_counts(neighborhood: RoadNetwork) -> None:
    expected = {
        **{f"t{i}": ("t-intersection", 6) for i in range(1, 5)},
        **{f"r{i}": ("roundabout", 3) for i in range(1, 5)},
        **{f"turn{i}": ("corner", 2) for i in range(1, 5)},
    }
    got = {it.id: (it.kind, len(it.lanes)) for it in neighborhood.intersections}
    assert got == expected
    assert neighborhood.intersection("r1").lanes == ("E8", "E9", "E16")
    assert set(neighborhood.intersection("t4").lanes) == {f"B{i}" for i in range(6, 12)}
    assert set(neighborhood.intersection("turn1").lanes) == {"A4", "A5"}
    with pytest.raises(MapError, match="'t9'"):
        neighborhood.intersection("t9")


def test_intersection_membership_matches_reference_groups(neighborhood: RoadNetwork) -> None:
    for lane_id, row in REFERENCE.items():
        assert neighborhood.intersection_of_lane.get(lane_id) == row["group"], lane_id


def test_lane_intersection_kind_table(neighborhood: RoadNetwork) -> None:
    from midas.names import INTERSECTION_KINDS

    kinds = neighborhood.lane_intersection_kind
    assert kinds.shape == (96,) and kinds.dtype == np.int8
    for i, lane in enumerate(neighborhood.lanes):
        inter = neighborhood.intersection_of_lane.get(lane.id)
        want = (
            -1 if inter is None else INTERSECTION_KINDS.index(neighborhood.intersection(inter).kind)
        )
        assert kinds[i] == want, lane.id


# ----------------------------------------------------------------------------- reference table
# At least two lanes of every letter group, including all the gap exceptions of B, D, F, H, A, C.
SAMPLED = [
    "E0", "E3", "E8", "E9", "E10", "E15", "E16", "E17", "E19", "E22",
    "B0", "B2", "B5", "B6", "B7", "B8", "B10", "B11",
    "D1", "D3", "D6", "D7", "D9", "D11",
    "F2", "F4", "F6", "F7", "F8", "F10",
    "H0", "H5", "H6", "H7", "H9", "H11",
    "A0", "A2", "A4", "A5",
    "C1", "C3", "C4", "C5",
    "G0", "G2", "G4", "G5",
    "I1", "I3", "I4", "I5",
]  # fmt: skip


def test_sample_spreads_over_all_letter_groups() -> None:
    assert len(SAMPLED) >= 20
    assert {lane_id[0] for lane_id in SAMPLED} == set("EBDFHACGI")


@pytest.mark.parametrize("lane_id", SAMPLED)
def test_lane_agrees_with_reference_table(neighborhood: RoadNetwork, lane_id: str) -> None:
    check_against_reference(neighborhood, lane_id)


def test_every_lane_agrees_with_reference_table(neighborhood: RoadNetwork) -> None:
    for lane_id in REFERENCE:
        check_against_reference(neighborhood, lane_id)


def check_against_reference(network: RoadNetwork, lane_id: str) -> None:
    ref = REFERENCE[lane_id]
    lane = network.lane(lane_id)
    ref_start = tuple(_fix(v) for v in ref["start"])  # type: ignore[attr-defined]
    ref_end = tuple(_fix(v) for v in ref["end"])  # type: ignore[attr-defined]
    if lane_id not in GAP_LANES:
        assert ref_start == ref["start"] and ref_end == ref["end"], "gap fix outside GAP_LANES"
    np.testing.assert_allclose(lane.start, ref_start, atol=ROUND, err_msg=f"{lane_id} start")
    np.testing.assert_allclose(lane.end, ref_end, atol=ROUND, err_msg=f"{lane_id} end")
    assert lane.length == pytest.approx(ref["length"], abs=ROUND), lane_id
    assert lane.turn == ref["turn"], lane_id
    if ref["turn"] is None:
        assert angle_gap(lane.heading, ref["heading"]) < 5e-5, lane_id  # type: ignore[arg-type]
    else:
        assert lane.radius == pytest.approx(ref["radius"], abs=1e-9), lane_id
        np.testing.assert_allclose(lane.center, ref["center"], atol=ROUND, err_msg=lane_id)
    assert set(network.predecessors(lane_id)) == ref["pred"], lane_id
    assert set(network.successors(lane_id)) == ref["succ"], lane_id


def test_gap_exceptions_are_exactly_one_centimetre_or_less(neighborhood: RoadNetwork) -> None:
    """Where we differ from the reference points, it is by the original's gap and no more."""
    for lane_id in sorted(GAP_LANES):
        ref, lane = REFERENCE[lane_id], neighborhood.lane(lane_id)
        for ours, theirs in ((lane.start, ref["start"]), (lane.end, ref["end"])):
            assert np.max(np.abs(np.subtract(ours, theirs))) <= 0.01 + ROUND, lane_id  # type: ignore[arg-type]
    # Named examples from the task: the t4 straights meet B5/B4 at x = C + 8 = 62.330.
    assert neighborhood.lane("B6").start[0] == pytest.approx(C + 8, abs=1e-9)
    assert neighborhood.lane("B7").end[0] == pytest.approx(C + 8, abs=1e-9)
    assert neighborhood.lane("A0").start[1] == pytest.approx(2 * C - 10, abs=1e-9)
    assert neighborhood.lane("A1").end[1] == pytest.approx(2 * C - 10, abs=1e-9)
    assert neighborhood.lane("A0").length == pytest.approx(23.330, abs=ROUND)


# ----------------------------------------------------------------------------- constants
def test_map_constants() -> None:
    assert pytest.approx(C, abs=1e-12) == CENTER
    assert pytest.approx(2.4, abs=1e-12) == DY1
    assert pytest.approx(5.6, abs=1e-12) == DY2
    assert pytest.approx(5.499090833947008, abs=1e-12) == DX1
    assert pytest.approx(12.831211945876353, abs=1e-12) == DX2
    assert pytest.approx(31.330302779823363, abs=1e-12) == CENTER - 23  # a3


def test_lengths_match_the_original_curve_constants(neighborhood: RoadNetwork) -> None:
    th2 = math.asin(DY2 / 14)
    assert th2 == pytest.approx(0.411516846067488, abs=1e-12)
    for q in range(4):
        assert neighborhood.lane(f"E{8 + 2 * q}").length == pytest.approx(
            6.955676884364452, abs=1e-9
        )
        assert neighborhood.lane(f"E{9 + 2 * q}").length == pytest.approx(
            6.955676884364452, abs=1e-9
        )
        assert neighborhood.lane(f"E{16 + 2 * q}").length == pytest.approx(
            11.522471689889665, abs=1e-9
        )
        assert neighborhood.lane(f"E{17 + 2 * q}").length == pytest.approx(
            10.468676885238887, abs=1e-9
        )
    for letter in "BDFH":
        for i, want in [
            (6, 16.0),
            (7, 16.0),
            (8, 3 * math.pi),
            (9, 3 * math.pi),
            (10, 5 * math.pi),
            (11, 5 * math.pi),
        ]:
            assert neighborhood.lane(f"{letter}{i}").length == pytest.approx(want, abs=1e-9)
        for i in range(6):
            assert neighborhood.lane(f"{letter}{i}").length == pytest.approx(13.0, abs=1e-9)


def test_roundabout_arcs_sum_to_the_circumference(neighborhood: RoadNetwork) -> None:
    arcs = [neighborhood.lane(f"E{i}") for i in range(16, 24)]
    assert sum(a.length for a in arcs) == pytest.approx(2 * math.pi * 14, abs=1e-9)
    for a in arcs:
        assert a.turn == "left" and a.radius == pytest.approx(14.0)
        np.testing.assert_allclose(a.center, (C, C), atol=1e-9)
    # They chain into one counter-clockwise circle: E16 → E17 → … → E23 → E16.
    for i in range(16, 24):
        nxt = 16 + (i - 15) % 8
        assert f"E{nxt}" in neighborhood.successors(f"E{i}")


def test_opposing_lanes_are_four_metres_apart(neighborhood: RoadNetwork) -> None:
    pairs = [("E6", "E7"), ("B2", "B3"), ("D0", "D1"), ("A2", "A3"), ("E0", "E1"), ("I0", "I1")]
    for a, b in pairs:
        la, lb = neighborhood.lane(a), neighborhood.lane(b)
        assert angle_gap(la.heading, lb.heading + math.pi) < 1e-12
        # Distance from b's start to a's line.
        dx, dy = lb.start[0] - la.start[0], lb.start[1] - la.start[1]
        perp = abs(-math.sin(la.heading) * dx + math.cos(la.heading) * dy)
        assert perp == pytest.approx(4.0, abs=1e-9), (a, b)
