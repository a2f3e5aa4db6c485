"""The generated tables of the README and docs/results.md: written from the committed results and
the cards, and no hand-written copy of a measured table beside them."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from midas.errors import ConfigError
from midas.reproduce import docs as D

#: Tables of the generated files that are not copies of the results or the cards, and why.
NOT_COPIES = {
    ("README.md", "| command | installs | disk |"): "the set-up's own footprint",
    (
        "docs/results.md",
        "| Ego | Action noise | Time-to-finish | Collision | Timeout | Success | "
        "Background collisions |",
    ): "the one record of midas simulate --episodes 1000, with its command",
    ("docs/maps.md", "| Field | Required | Meaning |"): "the map file's fields: no measurement",
}


def test_the_committed_tables_are_what_make_docs_writes(capsys: pytest.CaptureFixture[str]) -> None:
    assert D.main(["--check"]) == 0, capsys.readouterr().err


def test_every_table_of_the_generated_files_is_generated() -> None:
    for relative in D.FILES:
        text = (D.ROOT / relative).read_text()
        assert D.block_names(text), relative
        outside = D._MARKED.sub("", text)
        for match in re.finditer(r"^(\|.*\|)\n\|-", outside, re.M):
            header = match[1]
            assert (str(relative), header) in NOT_COPIES, f"{relative}: hand-written table {header}"


def _results(tmp_path: Path, midas_collision: float) -> Path:
    def row(mean: float, std: float = 0.5) -> dict[str, object]:
        return {"mean": mean, "std": std, "interval": [mean - 1.0, mean + 1.0]}

    def rates(success: float, collision: float, timeout: float) -> dict[str, object]:
        return {
            "success": row(success),
            "collision": row(collision),
            "timeout": row(timeout),
            "time_to_finish": row(70.0),
        }

    table = {
        "oracle": {"noise=0": {"test": rates(100.0, 0.0, 0.0)}},
        "mlp": {
            "noise=0": {"test": rates(96.0, 3.0, 1.0), "test-interaction": rates(93.0, 6, 1)},
            "noise=0.1": {"test": rates(94.0, 5.0, 1.0)},
        },
        "midas": {
            "noise=0": {
                "test": rates(99.0, midas_collision, 0.5),
                "test-interaction": rates(96.0, 3.0, 1.0),
            },
            "noise=0.1": {"test": rates(98.0, 1.2, 0.5)},
        },
    }
    claims = [
        {"id": "a", "section": "Table 1", "claim": "fewest", "paper": "", "ours": "", "verdict": v}
        for v in ("holds", "not resolved", "does not hold", "not resolved")
    ]
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"provenance": {}, "results": {"table1": table, "claims": claims}}))
    return path


def test_blocks_from_constructed_results(tmp_path: Path) -> None:
    sources = D.Sources(_results(tmp_path, 1.0), cards=lambda: [])
    text = "x\n<!-- generated: headline -->\nstale\n<!-- end: headline -->\ny\n"
    out = D.render(text, sources)
    assert out.startswith("x\n<!-- generated: headline -->\n| Planner |") and out.endswith(
        "<!-- end: headline -->\ny\n"
    )
    assert "| MIDAS | 99.00 ± 0.50 [98.00, 100.00] | 1.00 ± 0.50 [0.00, 2.00] |" in out
    assert "| Oracle | 100.00 [99.00, 101.00] |" in out  # rule-based: no std over seeds
    assert D.render(out, sources) == out  # written once, stable
    summary = sources.block("claims-summary")
    assert summary.startswith("Of the paper's 4 checked claims 1 hold, 1 do not hold and 2 are")
    aims = sources.block("learned-aims")
    assert (
        "| MIDAS collisions at action noise 0.1 ≤ 1.5× noise 0 | 1.20 against 1.00: 1.2× | met |"
        in aims
    )
    assert "| MIDAS collisions ≤ 2 % and the lowest mean of the four |" in aims
    # MIDAS no longer the lowest: that aim is not met (the noise ratio is now within 1.5×)
    worse = D.Sources(_results(tmp_path, 3.5), cards=lambda: []).block("learned-aims")
    assert "| MIDAS collisions ≤ 2 % and the lowest mean of the four | 3.50" in worse
    assert worse.count("not met") == 1


def test_unknown_blocks_and_bad_results_are_refused(tmp_path: Path) -> None:
    sources = D.Sources(_results(tmp_path, 1.0), cards=lambda: [])
    with pytest.raises(ConfigError, match="unknown generated block 'nope'"):
        D.render("<!-- generated: nope -->\n<!-- end: nope -->", sources)
    with pytest.raises(ConfigError, match="no report table 'nope'"):
        D.Sources(D.ROOT / D.RESULTS_PATH).block("report:nope")
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    with pytest.raises(ConfigError, match=r"not the results\.json of midas reproduce"):
        D.Sources(broken).block("headline")
    with pytest.raises(ConfigError, match=r"no results\.json"):
        D.copy_report(tmp_path / "missing", tmp_path)


def test_validation_timeouts_read_the_cards_histories() -> None:
    card = {
        "model": "social-attention",
        "seed": 1,
        "best_env_steps": 8000,
        "history": [
            {"env_steps": 4000, "validation": {"timeout": 93.5}},
            {"env_steps": 8000, "validation": {"timeout": 1.0}},
        ],
    }
    out = D.validation_timeouts([card])
    assert "| SocialAttention | 1 | 2 | 93.5 (4000) | 1.0 |" in out


def test_the_reproduce_command_counts_its_claims(tmp_path: Path) -> None:
    from midas.cli.experiments import _claims_count

    results = tmp_path / "results.json"
    claims = [{"verdict": v} for v in ("holds", "not resolved", "not resolved")]
    results.write_text(json.dumps({"results": {"claims": claims}}))
    assert _claims_count(results) == "1 holds, 0 does not hold, 2 not resolved"
    results.write_text("{")
    assert _claims_count(results) == ""
