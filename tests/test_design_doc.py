"""The design notes show the package's layers as ``tests/test_layering.py`` checks them."""

from __future__ import annotations

from pathlib import Path

from tests.test_layering import LAYERS

DESIGN = Path(__file__).resolve().parent.parent / "docs" / "design.md"


def test_the_design_notes_draw_the_checked_layers() -> None:
    """The picture after "Modules import only downward" is ``LAYERS``, lowest first, joined by ←."""
    text = DESIGN.read_text(encoding="utf-8")
    picture = text.split("Modules import only downward", 1)[1].split("```")[1]
    assert picture.split() == " ← ".join(LAYERS).split()
