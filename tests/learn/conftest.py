"""Fixtures of the learners' tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.learn.scenes import write_alone_suite, write_must_stop_suite


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The suite of :func:`tests.learn.scenes.write_alone_suite`."""
    return write_alone_suite(tmp_path_factory.mktemp("alone-suite"))


@pytest.fixture(scope="module")
def must_stop_suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The suite of :func:`tests.learn.scenes.write_must_stop_suite`."""
    return write_must_stop_suite(tmp_path_factory.mktemp("must-stop-suite"))
