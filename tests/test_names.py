"""The registry of names (:mod:`midas.names`) is the one list: the code's own spellings of a list
(typing literals, display names, builders) and the docs' usage lines agree with it."""

from __future__ import annotations

import re
from pathlib import Path
from typing import get_args

import pytest

from midas import names

ROOT = Path(__file__).resolve().parent.parent
#: The registry's list behind each option whose choices a usage line spells out (``--flag a|b``).
OPTION_NAMES = {
    "--model": names.MODELS,
    "--preset": names.PRESETS,
    "--budget": names.PRESETS,
    "--variant": names.TD_VARIANTS,
    "--device": names.DEVICES,
    "--tie-break": names.TIE_BREAKS,
    "--backend": names.JOB_BACKENDS,
    "--planner": names.RULE_PLANNERS,
    "--ego": names.RULE_PLANNERS,
    "--intersection-kind": names.INTERSECTION_KINDS,
    "--on": names.REPRODUCE_SPLITS,
}
_CHOICES = re.compile(r"(--[a-z-]+) ([a-z][a-z0-9-]*(?:\|[a-z][a-z0-9-]*)+)")


def test_the_lists_hold_distinct_names() -> None:
    for value in vars(names).values():
        if isinstance(value, tuple):
            assert len(set(value)) == len(value), value


def test_display_names_cover_their_lists() -> None:
    assert tuple(names.MODEL_DISPLAY_NAMES) == names.MODELS
    assert tuple(names.RULE_PLANNER_DISPLAY_NAMES) == names.RULE_PLANNERS
    assert names.DEFAULT_MAP in names.BUILTIN_MAPS


def test_typing_literals_spell_the_registry() -> None:
    from midas.roads.intersections import IntersectionKind
    from midas.scenarios.interaction import Variant

    assert get_args(IntersectionKind) == names.INTERSECTION_KINDS
    assert get_args(Variant) == names.INTERACTION_VARIANTS


def test_every_rule_planner_is_built_by_name() -> None:
    from midas.planners.base import make_planner

    assert [make_planner(name).name for name in names.RULE_PLANNERS] == list(names.RULE_PLANNERS)


@pytest.mark.parametrize(
    "page", [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))], ids=lambda p: p.name
)
def test_usage_lines_of_the_docs_list_the_registry(page: Path) -> None:
    for flag, choices in _CHOICES.findall(page.read_text(encoding="utf-8")):
        assert flag in OPTION_NAMES, f"{page.name}: {flag} {choices}: add the flag's list here"
        assert set(choices.split("|")) == set(OPTION_NAMES[flag]), f"{page.name}: {flag}"
