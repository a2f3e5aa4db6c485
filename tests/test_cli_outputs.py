"""Issue 33, class 0: a command replaces an existing output file only where it wrote that file
itself, unchanged since (:mod:`midas.cli.outputs`); any other file is kept unless ``--force``."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from midas.cli import main
from midas.cli.outputs import LEDGER_COMPACT_BYTES, CommandOutputs, ledger_path, written_by
from tests.fuzzing import FUZZ


@pytest.fixture(scope="module")
def alone_suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tests.learn.scenes import write_alone_suite

    return write_alone_suite(tmp_path_factory.mktemp("alone-suite"))


def _run(argv: list[str]) -> tuple[int, str]:
    with (
        contextlib.redirect_stderr(io.StringIO()) as err,
        contextlib.redirect_stdout(io.StringIO()),
    ):
        code = main(argv)
    return code, err.getvalue()


EVAL = ["eval", "--planner", "oracle", "--dataset", "validation", "--datasets-dir", "{suite}"]
#: Commands and the output flag of each, ``{out}`` the output file, ``{suite}`` a small suite;
#: each runs in a second or two.
WRITERS: list[tuple[list[str], str]] = [
    (["simulate", "--episodes", "1", "--json", "{out}"], ".json"),
    ([*EVAL, "--json", "{out}"], ".json"),
    ([*EVAL, "--records", "{out}"], ".csv"),
    (["render", "--agents", "1", "--format", "html", "--out", "{out}"], ".html"),
    (["map", "show", "neighborhood", "--width", "400", "--out", "{out}"], ".png"),
]
#: Commands refused before any work, where running them to the end would take minutes.
REFUSED_ONLY: list[tuple[list[str], str]] = [
    (["bench", "sim", "--seconds", "0.1", "--json", "{out}"], ".json"),
    (["bench", "train", "--repeats", "1", "--json", "{out}"], ".json"),
    (["plot", "curves", "--out", "{stem}", "{suite}"], ".png"),
]


def _argv(template: list[str], out: Path, suite: Path) -> list[str]:
    stem = str(out.with_suffix(""))
    return [
        a.replace("{out}", str(out)).replace("{stem}", stem).replace("{suite}", str(suite))
        for a in template
    ]


@settings(FUZZ, max_examples=40)
@given(
    st.sampled_from(WRITERS + REFUSED_ONLY),
    st.sampled_from(["a user's file", "another command's output", "its own output, edited"]),
)
def test_an_existing_file_the_command_did_not_write_is_kept(
    alone_suite: Path, writer: tuple[list[str], str], prior: str
) -> None:
    """Whoever else wrote the file, the command is refused in one line naming it and
    ``--force``, before any work, and the file keeps its bytes."""
    import tempfile

    template, suffix = writer
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        out = Path(tmp) / f"result{suffix}"
        if prior == "a user's file":
            out.write_bytes(b"the user's own\n")
        elif prior == "another command's output":
            other = next((t for t, s in WRITERS if s == suffix and t[0] != template[0]), None)
            if other is None:
                return
            assert _run(_argv(other, out, alone_suite))[0] == 0
        else:
            if (template, suffix) in REFUSED_ONLY:
                return
            assert _run(_argv(template, out, alone_suite))[0] == 0
            out.write_bytes(out.read_bytes() + b"\n")
        before = out.read_bytes()
        argv = _argv(template, out, alone_suite)
        code, err = _run(argv)
        lines = [line for line in err.strip().splitlines() if line]
        assert code == 2 and len(lines) == 1 and "Traceback" not in err, (argv, err)
        assert f"{out}: exists, and is not a file `midas" in err and "--force" in err, err
        assert out.read_bytes() == before
        assert sorted(p.name for p in Path(tmp).iterdir()) == [out.name]


@pytest.mark.parametrize("template, suffix", WRITERS, ids=lambda v: " ".join(v[:2]) if v else "")
def test_a_command_replaces_its_own_output_and_force_any(
    tmp_path: Path, alone_suite: Path, template: list[str], suffix: str
) -> None:
    out = tmp_path / f"result{suffix}"
    argv = _argv(template, out, alone_suite)
    assert _run(argv) == (0, "")
    assert written_by(out, " ".join(template[:2]) if template[0] == "map" else template[0])
    assert _run(argv) == (0, "")  # its own output, unchanged since: replaced
    out.write_bytes(b"mine now")
    assert _run(argv)[0] == 2 and out.read_bytes() == b"mine now"
    assert _run([*argv, "--force"]) == (0, "")
    assert out.read_bytes() != b"mine now"
    assert _run(argv) == (0, "")  # written by --force: its own again


def test_replay_pages_and_the_default_map_name_are_claimed(
    tmp_path: Path, alone_suite: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    replays = tmp_path / "replays"
    replays.mkdir()
    (replays / "index.html").write_text("the user's index")
    base = ["eval", "--planner", "oracle", "--dataset", "validation"]
    argv = [*base, "--datasets-dir", str(alone_suite), "--replay", str(replays)]
    code, err = _run([*argv, "--replay-count", "2"])
    assert code == 2 and f"{replays / 'index.html'}: exists" in err, err
    assert sorted(p.name for p in replays.iterdir()) == ["index.html"]
    assert _run([*argv, "--replay-count", "2", "--force"]) == (0, "")
    pages = sorted(p.name for p in replays.iterdir())
    assert len(pages) == 3 and "index.html" in pages
    assert _run([*argv, "--replay-count", "2"]) == (0, "")  # its own pages now
    monkeypatch.chdir(tmp_path)
    Path("neighborhood.png").write_text("a photo")
    code, err = _run(["map", "show", "neighborhood", "--width", "400"])
    assert code == 2 and "neighborhood.png: exists" in err
    assert Path("neighborhood.png").read_text() == "a photo"


def test_a_report_directory_of_other_files_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / ".gitkeep").write_text("")  # hidden files alone: an empty directory
    code, err = _run(["reproduce", "--out", str(out), "--ray-address", "not a host:1"])
    assert code == 2 and "no report" not in err, err
    (out / "index.html").write_text("the user's site")
    code, err = _run(["reproduce", "--out", str(out), "--ray-address", "not a host:1"])
    assert code == 2 and "holds files but no report of `midas reproduce`" in err, err
    assert (out / "index.html").read_text() == "the user's site"
    # With --force the directory passes; the next check (the address) stops the run.
    code, err = _run(["reproduce", "--out", str(out), "--ray-address", "not a host:1", "--force"])
    assert code == 2 and "no report" not in err, err
    # A report's own directory (its results.json) and an interrupted one (its cache) pass.
    (out / "results.json").write_text(json.dumps({"provenance": {}, "results": {}}))
    code, err = _run(["reproduce", "--out", str(out), "--ray-address", "not a host:1"])
    assert code == 2 and "no report" not in err, err
    (out / "results.json").write_text("[]")
    (out / "cache").mkdir()
    code, err = _run(["reproduce", "--out", str(out), "--ray-address", "not a host:1"])
    assert code == 2 and "no report" not in err, err


def test_a_run_directory_of_other_files_is_refused(tmp_path: Path, alone_suite: Path) -> None:
    run = tmp_path / "mlp-smoke-seed0"
    run.mkdir()
    (run / "run.json").write_text("the user's notes")
    argv = ["train", "--model", "mlp", "--preset", "smoke", "--out", str(tmp_path)]
    code, err = _run([*argv, "--datasets-dir", str(alone_suite)])
    assert code == 2 and "holds files but no run (no last.pt)" in err, err
    assert (run / "run.json").read_text() == "the user's notes"


def test_the_ledger_survives_damage_and_is_compacted(tmp_path: Path) -> None:
    ledger = ledger_path()
    out = tmp_path / "a.json"
    outputs = CommandOutputs("eval")
    outputs.claim(out)
    out.write_text("{}")
    outputs.record()
    assert written_by(out, "eval") and not written_by(out, "simulate")
    with open(ledger, "a") as fh:  # damaged lines are skipped, never a reason to fail
        fh.write('not json\n[1, 2]\n{"path": 5}\n\x00\x01\n')
    assert written_by(out, "eval")
    gone = tmp_path / "gone.json"
    with open(ledger, "a") as fh:
        line = json.dumps({"path": str(gone), "command": "eval", "sha256": "0" * 64})
        fh.write((line + "\n") * (LEDGER_COMPACT_BYTES // len(line) + 1))
    second = tmp_path / "b.json"
    outputs.claim(second)
    second.write_text("[]")
    outputs.record()  # past the size: one line per existing file
    assert ledger.stat().st_size < 4096
    assert written_by(out, "eval") and written_by(second, "eval")
    ledger.unlink()
    ledger.mkdir()  # a ledger that cannot be written: the write is kept, the record lost
    third = tmp_path / "c.json"
    outputs.claim(third)
    third.write_text("[]")
    outputs.record()
    assert third.read_text() == "[]" and not written_by(third, "eval")
