"""Training curves: grouping by model, shared steps, the written figures and bad runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from midas.cli import main
from midas.errors import MidasError
from midas.viz.curves import curves, plot_curves


def _run(directory: Path, model: str, steps: list[int], success: list[float]) -> Path:
    history = [
        {
            "env_steps": s,
            "validation": {"success": v, "collision": 100 - v, "timeout": 0.0},
            "training": {"return": v / 10},
        }
        for s, v in zip(steps, success, strict=True)
    ]
    directory.mkdir(parents=True)
    (directory / "run.json").write_text(
        json.dumps({"config": {"model": model}, "history": history})
    )
    return directory


def test_curves_average_the_seeds_at_their_shared_steps(tmp_path: Path) -> None:
    a = _run(tmp_path / "a", "midas", [1000, 2000, 3000], [10.0, 50.0, 90.0])
    b = _run(tmp_path / "b", "midas", [1000, 2000], [30.0, 70.0])  # stopped earlier
    c = _run(tmp_path / "c", "mlp", [1000], [5.0])
    data = curves([a, b, c])
    assert data["midas"]["seeds"] == 2 and data["midas"]["steps"].tolist() == [1000, 2000]
    np.testing.assert_array_equal(data["midas"]["validation/success"], [[10.0, 50.0], [30.0, 70.0]])
    np.testing.assert_array_equal(data["mlp"]["training/return"], [[0.5]])
    written = plot_curves([a, b, c], tmp_path / "fig")
    assert [p.name for p in written] == ["fig.png", "fig.svg"]
    assert written[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in written[1].read_bytes()[:2000]


def test_plot_curves_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _run(tmp_path / "run", "deepset", [500, 1000], [20.0, 40.0])
    assert main(["plot", "curves", str(run), "--out", str(tmp_path / "curves")]) == 0
    assert "curves.png" in capsys.readouterr().out
    assert main(["plot", "curves", str(tmp_path / "missing")]) == 2
    assert "not the record of a finished training run" in capsys.readouterr().err


def test_a_run_without_validations_is_an_error(tmp_path: Path) -> None:
    run = _run(tmp_path / "run", "mlp", [], [])
    with pytest.raises(MidasError, match="recorded no validation"):
        curves([run])


def test_a_curve_of_one_validation_is_drawn_as_a_marker(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from matplotlib.axes import Axes

    drawn: list[tuple[int, object]] = []
    plot = Axes.plot

    def recording(self: Axes, *args: object, **kwargs: object) -> object:
        drawn.append((len(args[0]), kwargs.get("marker")))  # type: ignore[arg-type]
        return plot(self, *args, **kwargs)

    monkeypatch.setattr(Axes, "plot", recording)
    once = _run(tmp_path / "once", "mlp", [1000], [40.0])
    twice = _run(tmp_path / "twice", "midas", [1000, 2000], [40.0, 60.0])
    plot_curves([once, twice], tmp_path / "fig")
    assert set(drawn) == {(1, "o"), (2, None)}  # in every panel
