"""``make docs``: the measured tables of the README and the docs, written from one source.

Every such table lies between two markers in its Markdown file::

    <!-- generated: NAME -->
    ...
    <!-- end: NAME -->

and :func:`render` rewrites what lies between them from the committed results of ``midas
reproduce`` (:data:`RESULTS_PATH`, the ``results.json`` of its last full run) and the shipped
policies' cards. ``python -m midas.reproduce.docs --from DIR`` first copies a new report's
``results.json`` and figures into ``docs/results/``; ``--check`` writes nothing and fails where
a committed table differs from what it would write (the test suite runs it).

The names: ``report:TABLE`` is the report's own table ``TABLE`` (the ``TABLE.md`` that ``midas
reproduce`` writes, :func:`midas.reproduce.report.tables`); ``NAME/report:TABLE`` the same of a
report kept in ``docs/results/NAME/`` (``--from DIR --name NAME``: e.g. the run on another
map); and :data:`BLOCKS` the others.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from midas.errors import ConfigError
from midas.io import read_input, write_atomic
from midas.names import CLAIM_VERDICTS, MODELS, RULE_PLANNERS, display_name
from midas.reproduce import paper
from midas.reproduce.report import tables
from midas.reproduce.table import Table

#: The repository's root (the package lies in ``src/midas``).
ROOT = Path(__file__).resolve().parents[3]
#: The committed results of the last full ``midas reproduce``.
RESULTS_PATH = Path("docs/results/results.json")
#: The files whose tables are generated.
FILES: tuple[Path, ...] = (Path("README.md"), Path("docs/results.md"), Path("docs/maps.md"))
#: The figures of a report copied into ``docs/results/`` with its results.
FIGURES: tuple[str, ...] = (
    "fig1-map",
    "fig3-boxplots",
    "fig5-6-influence",
    "fig7-episodes",
    "fig7-interactive",
    "fig8-driver-type",
    "noise-sweep",
    "a1-reward-by-agents",
    "b1-interaction-settings",
)
_MARKED = re.compile(
    r"(?P<open><!-- generated: (?P<name>[a-z0-9:./-]+) -->\n)(?P<body>.*?)"
    r"(?P<close><!-- end: (?P=name) -->)",
    re.S,
)
_CARDS = Callable[[], list[dict[str, Any]]]


def _interval(entry: Mapping[str, Any], std: bool) -> str:
    low, high = entry["interval"]
    spread = f" ± {entry['std']:.2f}" if std else ""
    return f"{entry['mean']:.2f}{spread} [{low:.2f}, {high:.2f}]"


def headline(results: Mapping[str, Any]) -> str:
    """The README's Table 1: every planner on test without noise, success / collision /
    timeout % with their 95 % intervals (learned: mean ± std over the seeds), the paper's rows
    beside them."""
    lines = [
        "| Planner | Success | Collision | Timeout | The paper |",
        "|---|---|---|---|---|",
    ]
    for name, rows in results["table1"].items():
        row = rows.get("noise=0", {}).get("test")
        if row is None:
            continue
        learned = name not in RULE_PLANNERS
        cells = [_interval(row[m], learned) for m in ("success", "collision", "timeout")]
        ref = paper.TABLE1.get(name, {}).get("test")
        theirs = (
            " / ".join(f"{ref[m][0]:.2f}" for m in ("success", "collision", "timeout"))
            if ref
            else ""
        )
        lines.append(f"| {display_name(name)} | {' | '.join(cells)} | {theirs} |")
    return "\n".join(lines) + "\n"


def claims_summary(results: Mapping[str, Any]) -> str:
    """The README's "where we stand": each claim of the paper and its verdict, with a count."""
    rows = results.get("claims") or []
    counts = {v: sum(r["verdict"] == v for r in rows) for v in ("holds", "does not hold")}
    lines = [
        f"Of the paper's {len(rows)} checked claims {counts['holds']} hold, "
        f"{counts['does not hold']} do not hold and "
        f"{len(rows) - sum(counts.values())} are not resolved at 4 seeds and these episodes:",
        "",
        "| The paper's claim | Where | Verdict |",
        "|---|---|---|",
    ]
    lines += [f"| {r['claim']} | {r['section']} | {r['verdict']} |" for r in rows]
    return "\n".join(lines) + "\n"


def learned_aims(results: Mapping[str, Any]) -> str:
    """Issue 10's aims for the learned models (test, noise 0 unless said), met or not, from
    Table 1's learned rows."""
    table = results["table1"]

    def rate(model: str, metric: str, noise: str = "0", role: str = "test") -> Any:
        return table[model][f"noise={noise}"][role][metric]

    learned = [m for m in MODELS if m in table]
    if "midas" not in learned:
        return "(no MIDAS rows in the results)\n"
    success = rate("midas", "success")
    collision = {m: rate(m, "collision")["mean"] for m in learned}
    timeouts = {m: rate(m, "timeout")["mean"] for m in learned}
    noisy = rate("midas", "collision", "0.1")["mean"]
    inter = rate("midas", "success", role="test-interaction")["mean"]
    ratio = noisy / collision["midas"] if collision["midas"] > 0 else float("inf")
    others = ", ".join(f"{display_name(m)} {v:.2f}" for m, v in collision.items() if m != "midas")
    rows = [
        (
            "MIDAS success ≥ 97 %",
            f"{success['mean']:.2f} ± {success['std']:.2f}",
            success["mean"] >= 97.0,
        ),
        ("MIDAS success std ≤ 2 points", f"{success['std']:.2f}", success["std"] <= 2.0),
        ("MIDAS timeouts ≤ 1 %", f"{timeouts['midas']:.2f}", timeouts["midas"] <= 1.0),
        (
            "every model's timeouts ≤ 3 %",
            ", ".join(f"{display_name(m)} {v:.2f}" for m, v in timeouts.items()),
            max(timeouts.values()) <= 3.0,
        ),
        (
            "MIDAS collisions ≤ 2 % and the lowest mean of the four",
            f"{collision['midas']:.2f} ({others}; the ranking's intervals: the claims table)",
            collision["midas"] <= 2.0 and collision["midas"] == min(collision.values()),
        ),
        ("MIDAS test-interaction success ≥ 95 %", f"{inter:.2f}", inter >= 95.0),
        (
            "MIDAS collisions at action noise 0.1 ≤ 1.5× noise 0",
            f"{noisy:.2f} against {collision['midas']:.2f}: {ratio:.1f}×",
            ratio <= 1.5,
        ),
    ]
    lines = ["| Aim | Measured | |", "|---|---|---|"]
    lines += [f"| {aim} | {got} | {'met' if ok else 'not met'} |" for aim, got, ok in rows]
    return "\n".join(lines) + "\n"


def validation_table(cards: Sequence[Mapping[str, Any]]) -> str:
    """The shipped policies on the validation set (their cards' rows; what the recipe was
    chosen on)."""
    from midas.learn.cards import results_table

    return results_table([dict(c) for c in cards], datasets=("validation",)) + "\n"


def validation_timeouts(cards: Sequence[Mapping[str, Any]]) -> str:
    """Per model and seed, the highest timeout rate of the run's validations (the cards'
    histories) and the best checkpoint's."""
    lines = [
        "| Model | Seed | Validations | Highest validation timeout % (at env step) | "
        "Best checkpoint's validation timeout % |",
        "|---|---|---|---|---|",
    ]
    for card in cards:
        history = card.get("history") or []
        if not history:
            continue
        worst = max(history, key=lambda h: h["validation"]["timeout"])
        best = next((h for h in history if h["env_steps"] == card.get("best_env_steps")), None)
        lines.append(
            f"| {display_name(card['model'])} | {card['seed']} | {len(history)} | "
            f"{worst['validation']['timeout']:.1f} ({worst['env_steps']}) | "
            + (f"{best['validation']['timeout']:.1f} |" if best else " |")
        )
    return "\n".join(lines) + "\n"


#: The blocks other than the report's tables: name → (what it reads, its writer).
BLOCKS: dict[str, tuple[str, Callable[..., str]]] = {
    "headline": ("results", headline),
    "claims-summary": ("results", claims_summary),
    "learned-aims": ("results", learned_aims),
    "validation": ("cards", validation_table),
    "validation-timeouts": ("cards", validation_timeouts),
}


#: The sections of a report's results that are not one entry per planner.
_LISTED_SECTIONS = {"claims": list, "interaction_settings": list, "map": str, "split": str}


def results_problem(record: Any) -> str | None:
    """What makes ``record`` not the ``results.json`` of ``midas reproduce`` as the docs read
    it (None where nothing does): an object of ``provenance`` and ``results``; each section of
    the results an object of one entry per planner, but the claims (a list of rows, each with an
    ``id`` and a verdict of :data:`midas.names.CLAIM_VERDICTS`), the interaction settings (a
    list), the map (its name) and the split (``test`` or ``validation``). What a table reads
    inside an entry is checked as it is drawn (:meth:`Sources.block`)."""
    if not isinstance(record, Mapping):
        return "not a JSON object"
    for key in ("provenance", "results"):
        if not isinstance(record.get(key), Mapping):
            return f"field {key!r} must be an object"
    for name, section in record["results"].items():
        kind = _LISTED_SECTIONS.get(name, Mapping)
        if not isinstance(section, kind):
            what = {list: "a list", str: "a string"}.get(kind, "an object of one entry per planner")
            return f"field 'results.{name}' must be {what}"
    for k, row in enumerate(record["results"].get("claims", [])):
        if not (
            isinstance(row, Mapping)
            and isinstance(row.get("id"), str)
            and row.get("verdict") in CLAIM_VERDICTS
        ):
            return (
                f"field 'results.claims[{k}]' must be a claim with an id and a verdict "
                f"({', '.join(CLAIM_VERDICTS)})"
            )
    return None


class Sources:
    """The results and the cards, each read once when first asked for.

    Args:
        results_path: The main report's ``results.json``; a named report's lies in the
            directory of that name beside it.
        cards: Reads the cards (default: the shipped policies').
    """

    def __init__(self, results_path: Path, cards: _CARDS | None = None) -> None:
        self.results_path = results_path
        self._cards_reader = cards
        self._results: dict[str | None, dict[str, Any]] = {}
        self._cards: list[dict[str, Any]] | None = None
        self._tables: dict[str | None, dict[str, Table]] = {}

    def results_of(self, name: str | None = None) -> dict[str, Any]:
        """The results of the main report (None) or of the report kept as ``name``."""
        if name not in self._results:
            path = self._path_of(name)
            data = read_input(path, "results file", ConfigError)
            try:
                record = json.loads(data)
            except (ValueError, RecursionError) as exc:
                raise ConfigError(
                    f"{path}: not the results.json of midas reproduce ({exc})"
                ) from None
            problem = results_problem(record)
            if problem is not None:
                raise ConfigError(f"{path}: not the results.json of midas reproduce: {problem}")
            self._results[name] = dict(record["results"])
        return self._results[name]

    def _path_of(self, report: str | None) -> Path:
        """The results file of the main report (None) or of the report kept as ``report``."""
        if report is None:
            return self.results_path
        return self.results_path.parent / report / self.results_path.name

    @property
    def results(self) -> dict[str, Any]:
        return self.results_of(None)

    @property
    def cards(self) -> list[dict[str, Any]]:
        if self._cards is None:
            if self._cards_reader is None:
                from midas.learn.cards import list_policies

                self._cards = list_policies()
            else:
                self._cards = self._cards_reader()
        return self._cards

    def block(self, name: str) -> str:
        """The Markdown of block ``name``.

        Raises:
            ConfigError: an unknown block, or results it cannot be drawn from (naming the
                file, the block and the entry it missed).
        """
        report = name.rpartition("report:")[0].removesuffix("/") or None
        reads_results = "report:" in name or BLOCKS.get(name, ("results",))[0] == "results"
        try:
            return self._block(name)
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            if not reads_results or isinstance(exc, ConfigError):
                raise
            raise ConfigError(
                f"{self._path_of(report)}: block {name!r} cannot be drawn from it "
                f"({type(exc).__name__}: {exc})"
            ) from None

    def _block(self, name: str) -> str:
        prefix, marker, table_name = name.rpartition("report:")
        if marker:
            report = prefix.removesuffix("/") or None
            if report not in self._tables:
                self._tables[report] = {t.name: t for t in tables(self.results_of(report))}
            table = self._tables[report].get(table_name)
            if table is None:
                raise ConfigError(f"no report table {table_name!r}")
            return f"*{table.title}*\n\n{table.markdown()}"
        if name not in BLOCKS:
            raise ConfigError(f"unknown generated block {name!r}")
        reads, writer = BLOCKS[name]
        return writer(self.results if reads == "results" else self.cards)


def render(text: str, sources: Sources) -> str:
    """``text`` with every generated block rewritten."""

    def replace(match: re.Match[str]) -> str:
        body = sources.block(match["name"])
        return f"{match['open']}{body}{match['close']}"

    return _MARKED.sub(replace, text)


def block_names(text: str) -> list[str]:
    """The names of the generated blocks of ``text``, in order."""
    return [m["name"] for m in _MARKED.finditer(text)]


def copy_report(report_dir: Path, root: Path = ROOT, name: str | None = None) -> None:
    """Copy a report's ``results.json`` and :data:`FIGURES` into ``docs/results/``; of a named
    one its ``results.json`` alone into ``docs/results/NAME/`` (the docs draw only its tables)."""
    source = report_dir / "results.json"
    if not source.is_file():
        raise ConfigError(f"--from {str(report_dir)!r}: no results.json (run midas reproduce)")
    if name is not None and not re.fullmatch(r"[a-z0-9][a-z0-9-]*", name):
        raise ConfigError(f"--name {name!r}: lower-case letters, digits and hyphens only")
    data = read_input(source, "results file", ConfigError)
    try:
        problem = results_problem(json.loads(data))
    except (ValueError, RecursionError) as exc:
        problem = str(exc)
    if problem is not None:
        raise ConfigError(f"{source}: not the results.json of midas reproduce: {problem}")
    target = root / RESULTS_PATH
    if name is not None:
        target = target.parent / name / target.name
        target.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(target, source.read_bytes())
    if name is not None:
        return
    for figure in FIGURES:
        png = report_dir / f"{figure}.png"
        if png.is_file():
            shutil.copyfile(png, target.parent / png.name)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m midas.reproduce.docs",
        description="Write the generated tables of the README and docs/results.md.",
    )
    parser.add_argument(
        "--from", dest="report", help="a midas reproduce output directory to take first"
    )
    parser.add_argument(
        "--name", help="keep the report of --from as docs/results/NAME/ (e.g. another map's)"
    )
    parser.add_argument("--check", action="store_true", help="write nothing; fail on a difference")
    args = parser.parse_args(argv)
    try:
        if args.report is not None:
            if args.check:
                raise ConfigError("--check reads the committed results: leave --from out")
            copy_report(Path(args.report), name=args.name)
        elif args.name is not None:
            raise ConfigError("--name names the report of --from")
        sources = Sources(ROOT / RESULTS_PATH)
        stale = []
        for relative in FILES:
            path = ROOT / relative
            text = path.read_text()
            new = render(text, sources)
            if new != text:
                stale.append(str(relative))
                if not args.check:
                    write_atomic(path, new.encode())
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.check and stale:
        print(
            f"out of date: {', '.join(stale)} (their tables differ from {RESULTS_PATH} and the "
            "cards: run make docs)",
            file=sys.stderr,
        )
        return 1
    if args.check or not stale:
        print("the generated tables are up to date")
    else:
        print(f"rewrote the generated tables of {', '.join(stale)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
