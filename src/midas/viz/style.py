"""The look of a top-down scene, shared by the frames (:mod:`midas.viz.render`) and the replay
page (:mod:`midas.viz.html`): colours (8-bit RGB) by what they show and the road surface's width."""

from __future__ import annotations

#: Colours, 8-bit RGB.
BACKGROUND_RGB = (247, 247, 244)
ROAD_RGB = (226, 226, 224)
INTERSECTION_RGB = (212, 212, 218)
LANE_RGB = (150, 150, 150)
INTERSECTION_LANE_RGB = (100, 100, 106)
EGO_RGB = (0, 210, 235)
AGENT_RGB = (52, 101, 214)
#: A vehicle a learned policy drives, in a fleet's replay (the Oracle's are ``AGENT_RGB``).
LEARNED_RGB = (150, 70, 190)
GO_RGB = (24, 170, 60)
STOP_RGB = (224, 40, 40)
NO_ACTION_RGB = (60, 60, 60)
ROUTE_RGB = EGO_RGB
TEXT_RGB = (30, 30, 30)
OUTCOME_RGB: dict[str, tuple[int, int, int]] = {
    "running": TEXT_RGB,
    "success": GO_RGB,
    "collision": STOP_RGB,
    "timeout": (220, 130, 0),
}
#: Road surface width drawn under each centreline, metres.
ROAD_WIDTH_M = 4.4
