"""Training curves from the records of training runs (``midas plot curves RUNS...``).

Each run's ``run.json`` holds a ``history``: one entry per validation with the environment step,
the validation metrics of the evaluated policy and those of the last 100 training episodes
(with their mean return). Runs are grouped by model; each panel shows the mean over a model's
seeds with a band of ± one standard deviation, at the validation steps the seeds share.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from midas.errors import MidasError
from midas.io import read_input, write_atomic
from midas.names import MODEL_DISPLAY_NAMES

#: Panels: (title, section of a history entry, metric).
PANELS: tuple[tuple[str, str, str], ...] = (
    ("Validation success %", "validation", "success"),
    ("Validation collision %", "validation", "collision"),
    ("Validation timeout %", "validation", "timeout"),
    ("Training return (last 100 episodes)", "training", "return"),
)


def mean_std_over_runs(rows: ArrayLike) -> tuple[list[float], list[float]]:
    """Per column of ``rows`` (runs × points): the mean and sample std of the runs that have a
    value there (NaN marks none); std 0 with one such run, NaN with none."""
    a = np.asarray(rows, np.float64)
    have = np.isfinite(a)
    n = have.sum(axis=0)
    total = np.where(have, a, 0.0).sum(axis=0)
    mean = np.divide(total, n, out=np.full(a.shape[1], np.nan), where=n > 0)
    dev = np.where(have, a - mean, 0.0)
    var = np.divide((dev**2).sum(axis=0), n - 1, out=np.zeros(a.shape[1]), where=n > 1)
    std = np.where(n > 0, np.sqrt(var), np.nan)
    return mean.tolist(), std.tolist()


def read_history(run_dir: str | os.PathLike[str]) -> tuple[str, list[dict[str, Any]]]:
    """(model, history) of a finished run.

    Raises:
        MidasError: if the run has no readable ``run.json`` or it holds no history.
    """
    path = Path(run_dir) / "run.json"
    try:
        record = json.loads(read_input(path, "run record"))
        model = str(record["config"]["model"])
        history = list(record["history"])
    except MidasError as exc:
        reason = str(exc).removeprefix(f"{path}: ")
        raise MidasError(f"{path}: not the record of a finished training run ({reason})") from None
    except (ValueError, KeyError, TypeError, RecursionError) as exc:
        raise MidasError(f"{path}: not the record of a finished training run ({exc})") from None
    if not history:
        raise MidasError(f"{path}: the run recorded no validation")
    return model, history


Histories = dict[str, list[list[dict[str, Any]]]]


def read_histories(runs: Sequence[str | os.PathLike[str]]) -> Histories:
    """Model → the histories of its runs (:func:`read_history`)."""
    by_model: Histories = {}
    for run in runs:
        model, history = read_history(run)
        by_model.setdefault(model, []).append(history)
    return by_model


def curves(runs: list[str | os.PathLike[str]]) -> dict[str, dict[str, Any]]:
    """Per model: the shared steps, and per panel the (seeds, steps) values."""
    return curves_of(read_histories(runs))


def curves_of(by_model: Histories) -> dict[str, dict[str, Any]]:
    """:func:`curves` from the histories themselves (model → one history per seed)."""
    out: dict[str, dict[str, Any]] = {}
    for model, histories in by_model.items():
        steps = sorted(set.intersection(*({h["env_steps"] for h in hs} for hs in histories)))
        entry: dict[str, Any] = {"steps": np.array(steps), "seeds": len(histories)}
        for _, section, metric in PANELS:
            rows = []
            for hs in histories:
                at = {h["env_steps"]: h[section].get(metric, np.nan) for h in hs}
                rows.append([at[s] for s in steps])
            entry[f"{section}/{metric}"] = np.array(rows, dtype=float)
        out[model] = entry
    return out


def plot_curves(runs: list[str | os.PathLike[str]], out: str | os.PathLike[str]) -> list[Path]:
    """Draw the training curves of ``runs`` into ``out``.png and ``out``.svg; returns the paths."""
    return plot_histories(read_histories(runs), out)


def plot_histories(by_model: Histories, out: str | os.PathLike[str]) -> list[Path]:
    """:func:`plot_curves` from the histories themselves (model → one history per seed)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = curves_of(by_model)
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 3.4), squeeze=False)
    order = [m for m in MODEL_DISPLAY_NAMES if m in data] + sorted(
        set(data) - set(MODEL_DISPLAY_NAMES)
    )
    for ax, (title, section, metric) in zip(axes[0], PANELS, strict=True):
        for model in order:
            entry = data[model]
            values = entry[f"{section}/{metric}"]
            mean, std = (np.array(x) for x in mean_std_over_runs(values))
            label = f"{MODEL_DISPLAY_NAMES.get(model, model)} ({entry['seeds']} seeds)"
            # A curve of one point (a run validated once) is a marker, not an invisible line.
            marker = "o" if len(entry["steps"]) == 1 else None
            (line,) = ax.plot(entry["steps"], mean, label=label, marker=marker)
            low, high = mean - std, mean + std
            if section == "validation":  # rates: a band past 0 or 100 % means nothing
                low, high = np.clip(low, 0.0, 100.0), np.clip(high, 0.0, 100.0)
            ax.fill_between(entry["steps"], low, high, alpha=0.2, color=line.get_color())
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    base = Path(out)
    written = []
    for suffix in (".png", ".svg"):
        buffer = io.BytesIO()
        fig.savefig(buffer, format=suffix[1:], dpi=120)
        path = base.with_name(base.name + suffix)
        write_atomic(path, buffer.getvalue())
        written.append(path)
    plt.close(fig)
    return written
