"""What every test shares: its own ledger of written outputs (:mod:`midas.cli.outputs`), so
that no test reads or adds to the user's."""

from __future__ import annotations

from pathlib import Path

import pytest

from midas.cli.outputs import LEDGER_VARIABLE


@pytest.fixture(autouse=True)
def _own_outputs_ledger(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch):
    ledger: Path = tmp_path_factory.mktemp("ledger") / "outputs.jsonl"
    monkeypatch.setenv(LEDGER_VARIABLE, str(ledger))
    return ledger
