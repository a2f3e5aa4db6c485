"""Hostile inputs as a user meets them (issue 33): how the ``midas`` command refuses each class.

Every probe runs the real console entry (``python -m midas.cli``) as a process of its own, in a
fresh directory holding its hostile files, under a timeout (an answer that does not come is a
hang). A probe passes when the command is refused: exit status 1 or 2, no traceback, exactly one
error line (argparse's ``usage:`` lines and indented lines aside), and every file of its
directory byte-identical afterwards (SHA-256), with no new file. The classes:

0. data loss and paths: an output naming an input, or over a file the command did not write;
1. resource bounds: sizes beyond the machine, endless or blocking files as data;
2. model cards and run records with a field missing or malformed;
3. resume state: a doctored ``last.pt`` (checksum made anew) given to ``train --resume``;
4. silent results: a checkpoint of huge or NaN weights given to ``eval``;
5. lax acceptance: settings and maps that would run but mean nothing;
6. failing late: a Ray address that answers nothing.

The suite (``midas datasets build``, or ``--datasets-dir``) and one short smoke run of ``midas
train`` (or ``--run``) are built once and copied where a probe alters them. Prints one JSON
object (or writes it to ``--json``) and a table on stderr; exit status 0 whatever the findings.

    python benchmarks/hostile_refusals.py --datasets-dir /tmp/suite-std --json refusals.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
#: Seconds a probe may take before it counts as a hang.
TIMEOUT_S = 60.0
#: A refusal slower than this is reported (a user waits for it).
SLOW_S = 5.0
# fmt: off
CLASSES = {0: "data loss and paths", 1: "resource bounds", 2: "cards and run records", 3: "resume state", 4: "silent results", 5: "lax acceptance", 6: "failing late"}
# fmt: on


@dataclass
class Fixtures:
    """What the probes share: the suite, a small data set, a map file, a finished run."""

    suite: Path
    dataset: Path
    map_file: Path
    run: Path
    card: Path


#: What a probe writes into its directory before the command runs.
Setup = Callable[[Path, Fixtures], object]


@dataclass(frozen=True)
class Probe:
    """One hostile input: ``setup`` writes its files into the probe's directory; ``argv`` (after
    ``midas``) runs there and may name the fixtures as ``{suite}`` and ``{dataset}``."""

    kind: int
    name: str
    argv: list[str]
    setup: Setup = lambda d, f: None


def _midas(*argv: str) -> list[str]:
    return [sys.executable, "-m", "midas.cli", *argv]


def _build_fixtures(work: Path, datasets_dir: str | None, run_dir: str | None) -> Fixtures:
    """The suite, an 8-episode data-set file, the built-in map as a file, a smoke run and the
    shipped card of mlp seed 0."""
    from midas.learn.cards import POLICY_DIR
    from midas.roads import builtin_map
    from midas.roads.mapfile import map_to_dict
    from midas.scenarios.datasets import load_dataset, save_dataset

    suite = Path(datasets_dir) if datasets_dir else work / "suite"
    if not datasets_dir:
        subprocess.run(_midas("datasets", "build", "--out", str(suite), "--quiet"), check=True)
    dataset = work / "episodes.json"
    episodes = load_dataset(suite / "validation.json.gz", builtin_map())
    save_dataset(episodes.subset("probe", range(8)), dataset)
    map_file = work / "neighborhood.json"
    map_file.write_text(json.dumps(map_to_dict(builtin_map())))
    run = Path(run_dir) if run_dir else work / "runs" / "mlp-smoke-seed0"
    if not run_dir:
        train = [*SMOKE_RUN, "--steps", "64", "--quiet", "--threads", "1"]
        out = ["--datasets-dir", str(suite), "--out", str(run.parent)]
        subprocess.run(_midas(*train, *out), check=True, stdout=subprocess.DEVNULL)
    return Fixtures(suite, dataset, map_file, run, POLICY_DIR / "mlp-seed0.json")


def _copy_run(d: Path, f: Fixtures) -> Path:
    """The run copied into ``d/runs/``, without its TensorBoard logs."""
    target = d / "runs" / f.run.name
    shutil.copytree(f.run, target, ignore=shutil.ignore_patterns("tb"))
    return target


def _scale_weights(factor: float) -> Callable[[dict[str, Any]], None]:
    def edit(data: dict[str, Any]) -> None:
        for key in ("network", "lagged", "policy"):
            for name, tensor in (data.get(key) or {}).items():
                if tensor.is_floating_point():
                    data[key][name] = tensor * factor

    return edit


def _wrong_exp_avg(data: dict[str, Any]) -> None:
    import torch

    state = next(iter(data["optimizer"]["state"].values()))
    state["exp_avg"] = torch.zeros(3)


def _huge_map(doc: dict[str, Any], lanes: int = 20_000, radius: float = 20_000.0) -> None:
    """A circle of ``lanes`` left arcs, each the next one's predecessor."""
    points = [(radius * math.cos(2 * math.pi * k / lanes), radius * math.sin(2 * math.pi * k / lanes)) for k in range(lanes)]  # fmt: skip
    doc["lanes"] = [
        {"id": f"L{k}", "shape": "arc", "start": points[k], "end": points[(k + 1) % lanes],
         "center": [0.0, 0.0], "turn": "left", "successors": [f"L{(k + 1) % lanes}"]}
        for k in range(lanes)
    ]  # fmt: skip
    doc["intersections"] = []


def _newline_ids(doc: dict[str, Any]) -> None:
    def spoil(name: str) -> str:
        return name[:1] + "\n" + name[1:]

    for lane in doc["lanes"]:
        lane["id"] = spoil(lane["id"])
        lane["successors"] = [spoil(s) for s in lane.get("successors", [])]
    for inter in doc.get("intersections", []):
        inter["lanes"] = [spoil(s) for s in inter["lanes"]]


def _scaled_map(doc: dict[str, Any], factor: float = 1e-3) -> None:
    for lane in doc["lanes"]:
        for key in ("start", "end", "center"):
            if key in lane:
                lane[key] = [factor * v for v in lane[key]]


def _edited(fixture: str, edit: Callable[[Any], Any]) -> Setup:
    """A setup: a fixture copied into the probe's directory and edited (``edit`` changes it in
    place, or returns what replaces a record): the model card (``cards/``), the map
    (``map.json``, without its content hash), the run's record or ``last.pt`` (``runs/``) or its
    ``final.pt`` (as ``policy.pt``); a checkpoint gets its checksum made anew (a careful forger)."""

    def setup(d: Path, f: Fixtures) -> None:
        if fixture == "card":
            (d / "cards").mkdir()
            card = json.loads(f.card.read_text())
            edit(card)
            (d / "cards" / f.card.name).write_text(json.dumps(card))  # NaN: the JSON token NaN
        elif fixture == "map":
            doc = json.loads(f.map_file.read_text())
            doc.pop("content_hash", None)
            edit(doc)
            (d / "map.json").write_text(json.dumps(doc))
        elif fixture == "record":
            record = _copy_run(d, f) / "run.json"
            record.write_text(json.dumps(edit(json.loads(record.read_text()))))
        else:
            from midas.learn.checkpoint import load_checkpoint, save_checkpoint

            path = _copy_run(d, f) / "last.pt" if fixture == "resume" else d / "policy.pt"
            data = load_checkpoint(f.run / "final.pt" if fixture == "policy" else path)
            edit(data)
            save_checkpoint(data, path)

    return setup


def _suite_of_zeros(d: Path, f: Fixtures) -> None:
    shutil.copytree(f.suite, d / "suite")
    (d / "suite" / "test.json.gz").unlink()
    (d / "suite" / "test.json.gz").symlink_to("/dev/zero")


def _files(contents: dict[str, str]) -> Setup:
    def setup(d: Path, f: Fixtures) -> None:
        for name, text in contents.items():
            (d / name).parent.mkdir(parents=True, exist_ok=True)
            (d / name).write_text(text)

    return setup


def _export_over_mine(d: Path, f: Fixtures) -> None:
    _copy_run(d, f)
    _files({"out/mlp-seed0.json": '{"mine": "a user\'s notes"}'})(d, f)


# fmt: off
SUITE = ["--datasets-dir", "{suite}"]
#: The run the probes resume and export: updates after every step, so that the optimizer holds
#: state by step 64; a short validation.
SMOKE_RUN = ["train", "--model", "mlp", "--preset", "smoke", "--set", "update_schedule=steps", "--set", "validation_episodes=4"]
EVAL = ["eval", "--planner", "oracle", "--quiet", "--threads", "1"]
SIM = ["simulate", "--episodes", "1", "--quiet"]
TRAIN = ["train", "--model", "mlp", "--preset", "smoke", "--steps", "64", "--quiet", "--out", "runs", *SUITE]
RESUME = [*SMOKE_RUN, "--steps", "128", "--threads", "1", "--resume", "--quiet", "--out", "runs", *SUITE]
EXPORT = ["policies", "export", "runs/mlp-smoke-seed0", "--out", "out", "--threads", "1", *SUITE]
REPRODUCE = ["reproduce", "--out", "report", "--quiet", "--workers", "0", *SUITE]

PROBES: list[Probe] = [
    Probe(0, "eval --json over its --dataset", ["eval", "--planner", "oracle", "--dataset", "X.json", "--json", "X.json", "--quiet"], lambda d, f: shutil.copy(f.dataset, d / "X.json")),
    Probe(0, "simulate --json over its --map", [*SIM, "--map", "M.json", "--json", "M.json"], lambda d, f: shutil.copy(f.map_file, d / "M.json")),
    Probe(0, "eval --json over its checkpoint", ["eval", "--planner", "checkpoint:C.pt", "--dataset", "{dataset}", "--json", "C.pt", "--quiet"], lambda d, f: shutil.copy(f.run / "final.pt", d / "C.pt")),
    Probe(0, "simulate --json over a user's file", [*SIM, "--json", "mine.json"], _files({"mine.json": '{"mine": 1}'})),
    Probe(0, "reproduce --out over a user's index.html", REPRODUCE, _files({"report/index.html": "<p>mine</p>"})),
    Probe(0, "policies export over a user's mlp-seed0.json", EXPORT, _export_over_mine),
    Probe(1, "eval --trials 10^8", [*EVAL, "--dataset", "test", *SUITE, "--trials", "100000000"]),
    Probe(1, "simulate --episodes 10^12", ["simulate", "--episodes", "1000000000000", "--quiet"]),
    Probe(1, "train num_worlds=10^8", [*TRAIN, "--set", "num_worlds=100000000"]),
    Probe(1, "train buffer_size=1e12", [*TRAIN, "--set", "buffer_size=1e12"]),
    Probe(1, "train buffer_size=10^12", [*TRAIN, "--set", "buffer_size=1000000000000"]),
    Probe(1, "train batch_size=1e9", [*TRAIN, "--set", "batch_size=1e9"]),
    Probe(1, "train batch_size=10^9", [*TRAIN, "--set", "batch_size=1000000000", "--set", "buffer_size=1000000000"]),
    Probe(1, "eval --threads 100000", [*EVAL, "--dataset", "{dataset}", "--threads", "100000"]),
    Probe(1, "eval --dataset /dev/zero", [*EVAL, "--dataset", "/dev/zero"]),
    Probe(1, "eval --dataset /dev/urandom", [*EVAL, "--dataset", "/dev/urandom"]),
    Probe(1, "eval --dataset FIFO", [*EVAL, "--dataset", "fifo.json"], lambda d, f: os.mkfifo(d / "fifo.json")),
    Probe(1, "simulate --map of 20,000 lanes", [*SIM, "--map", "map.json"], _edited("map", _huge_map)),
    Probe(1, "suite test.json.gz -> /dev/zero", [*EVAL, "--dataset", "test", "--datasets-dir", "suite"], _suite_of_zeros),
    Probe(2, "card without model", ["policies", "table", "--dir", "cards"], _edited("card", lambda c: c.pop("model"))),
    Probe(2, "card with a NaN score", ["policies", "table", "--dir", "cards"], _edited("card", lambda c: next(iter(c["scores"].values())).update(success=math.nan))),
    Probe(2, "card with a string seed", ["policies", "table", "--dir", "cards"], _edited("card", lambda c: c.update(seed="0"))),
    Probe(2, "card with num_features 10^12", ["policies", "table", "--dir", "cards"], _edited("card", lambda c: c.update(num_features=10**12))),
    Probe(2, "export: run.json a list", EXPORT, _edited("record", lambda r: [r])),
    Probe(2, "export: run.json without timing", EXPORT, _edited("record", lambda r: {k: v for k, v in r.items() if k != "timing"})),
    Probe(2, "export: run.json string counters", EXPORT, _edited("record", lambda r: {**r, "counters": {k: str(v) for k, v in r["counters"].items()}})),
    Probe(3, "resume: torch RNG state zeroed", RESUME, _edited("resume", lambda c: c["torch_rng"].zero_())),
    Probe(3, "resume: exp_avg of the wrong shape", RESUME, _edited("resume", _wrong_exp_avg)),
    Probe(3, "resume: pending_updates 1e12", RESUME, _edited("resume", lambda c: c.update(pending_updates=1e12))),
    Probe(4, "eval: weights x 1e38", ["eval", "--planner", "checkpoint:policy.pt", "--dataset", "{dataset}", "--quiet", "--threads", "1"], _edited("policy", _scale_weights(1e38))),
    Probe(4, "eval: weights NaN", ["eval", "--planner", "checkpoint:policy.pt", "--dataset", "{dataset}", "--quiet", "--threads", "1"], _edited("policy", _scale_weights(math.nan))),
    Probe(5, "train buffer_size=1", [*TRAIN, "--set", "buffer_size=1"]),
    Probe(5, "train learning_starts=1e9", [*TRAIN, "--set", "learning_starts=1e9"]),
    Probe(5, "train learning_starts=10^9 (never learns)", [*TRAIN, "--set", "learning_starts=1000000000"]),
    Probe(5, "train --model mlp --set model=deepset", [*TRAIN, "--set", "model=deepset"]),
    Probe(5, "map with a duplicated lane", [*SIM, "--map", "map.json"], _edited("map", lambda m: m["lanes"].append(m["lanes"][0]))),
    Probe(5, "map 1000x too small", [*SIM, "--map", "map.json"], _edited("map", _scaled_map)),
    Probe(5, "map lane ids with a newline", [*SIM, "--map", "map.json"], _edited("map", _newline_ids)),
    Probe(5, "policies table --dir missing", ["policies", "table", "--dir", "nowhere"]),
    Probe(5, "policies table --dir a file", ["policies", "table", "--dir", "cards.txt"], _files({"cards.txt": "mine"})),
    Probe(5, "policies table --dir empty", ["policies", "table", "--dir", "empty"], lambda d, f: (d / "empty").mkdir()),
    Probe(6, "reproduce --ray-address 127.0.0.1:1", [*REPRODUCE, "--ray-address", "127.0.0.1:1"]),
    Probe(6, "reproduce --ray-address not-a-host:xyz", [*REPRODUCE, "--ray-address", "not-a-host:xyz"]),
]
# fmt: on


def _snapshot(root: Path) -> dict[str, str]:
    """Every entry under ``root``: a file by its SHA-256, a link by its target (never followed:
    one leads to /dev/zero), a directory or a FIFO by its kind."""
    entries: dict[str, str] = {}
    for path in sorted(root.rglob("*")):
        name = str(path.relative_to(root))
        if path.is_symlink():
            entries[name] = "link:" + os.readlink(path)
        elif path.is_dir():
            entries[name] = "dir"
        elif path.is_file():
            entries[name] = hashlib.sha256(path.read_bytes()).hexdigest()
        else:
            entries[name] = "special"
    return entries


def _error_lines(stderr: str) -> list[str]:
    return [
        line
        for line in stderr.splitlines()
        if line.strip() and not line.startswith(("usage:", " ", "\t"))
    ]


def _run_probe(probe: Probe, fixtures: Fixtures, work: Path, number: int) -> dict[str, Any]:
    """Run one probe in a directory of its own and judge its refusal."""
    home = work / f"probe{number:02d}"
    home.mkdir()
    probe.setup(home, fixtures)
    names = {"{suite}": str(fixtures.suite), "{dataset}": str(fixtures.dataset)}
    argv = [names.get(a, a) for a in probe.argv]
    before = _snapshot(home)
    env = {**os.environ, "MIDAS_OUTPUTS_LEDGER": str(work / f"ledger{number:02d}.jsonl")}
    start = time.perf_counter()
    child = subprocess.Popen(
        _midas(*argv), cwd=home, env=env, text=True, start_new_session=True,
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    code: int | None
    try:
        stderr, code = child.communicate(timeout=TIMEOUT_S)[1], child.returncode
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)  # the command's own group: workers too
        stderr, code = child.communicate()[1], None
    seconds = time.perf_counter() - start
    after = _snapshot(home)
    lines = _error_lines(stderr)
    changed = sorted(n for n in before if after.get(n) != before[n])
    added = sorted(n for n in after if n not in before and after[n] != "dir")
    problems = []
    if code is None:
        problems.append(f"hang: no answer in {TIMEOUT_S:.0f} s")
    elif code == 0:
        problems.append("accepted: exit status 0")
    elif code not in (1, 2):
        problems.append(f"exit status {code}")
    if "Traceback" in stderr:
        problems.append(f"traceback: {lines[-1] if lines else '?'}")
    elif code is not None and len(lines) != 1:
        problems.append(f"{len(lines)} error lines")
    if changed:
        problems.append("changed: " + ", ".join(changed))
    if added:
        problems.append("new: " + ", ".join(added[:5]) + (" …" if len(added) > 5 else ""))
    short = {str(home): ".", str(fixtures.suite): "SUITE", str(fixtures.dataset): "DATASET"}
    shown = [short.get(a, a) for a in argv]
    error = lines[0] if len(lines) == 1 else " | ".join(lines[:3])
    rest = stderr.splitlines()[stderr.splitlines().index(lines[0]) + 1 :] if lines else []
    detail = [line.strip() for line in rest if line.startswith(" ")][:1]  # a list's first item
    return {
        "class": probe.kind,
        "name": probe.name,
        "argv": ["midas", *shown],
        "seconds": round(seconds, 2),
        "exit": code,
        "ok": not problems,
        "slow": seconds > SLOW_S,
        "error": error[:400],
        "detail": detail[0][:200] if detail else None,
        "reason": "; ".join(problems) or None,
        "new_directories": sorted(n for n in after if n not in before and after[n] == "dir"),
    }


def _commit() -> str:
    git = ["git", "-C", str(REPO)]
    head = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True).stdout
    dirty = subprocess.run([*git, "status", "--porcelain", "src"], capture_output=True, text=True)
    return head.strip() + ("+dirty" if dirty.stdout.strip() else "")


def _startup_s() -> float:
    """The baseline: median seconds of ``midas --version`` (the interpreter and the CLI's
    imports, before any command's own)."""
    times = []
    for _ in range(3):
        start = time.perf_counter()
        subprocess.run(_midas("--version"), check=True, capture_output=True)
        times.append(time.perf_counter() - start)
    return round(statistics.median(times), 2)


def _summary(results: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per class: probes, failures, refusals slower than SLOW_S, max and median seconds."""
    summary = {}
    for kind, title in CLASSES.items():
        rows = [r for r in results if r["class"] == kind]
        seconds = [r["seconds"] for r in rows]
        if rows:
            summary[str(kind)] = {"title": title, "probes": len(rows), "failures": sum(not r["ok"] for r in rows), "slow": sum(r["slow"] for r in rows), "max_s": max(seconds), "median_s": round(statistics.median(seconds), 2)}  # fmt: skip
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--datasets-dir", help="an existing suite (default: build one)")
    parser.add_argument("--run", help="an existing smoke run of mlp seed 0 (default: train one)")
    parser.add_argument("--only", type=int, action="append", help="run only this class")
    parser.add_argument("--json", help="write the JSON here instead of stdout")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="midas-hostile-") as tmp:
        work = Path(tmp)
        start = time.perf_counter()
        fixtures = _build_fixtures(work, args.datasets_dir, args.run)
        setup_s = time.perf_counter() - start
        startup_s = _startup_s()
        results = []
        for number, probe in enumerate(PROBES):
            if args.only and probe.kind not in args.only:
                continue
            results.append(_run_probe(probe, fixtures, work, number))
            r = results[-1]
            mark = "ok  " if r["ok"] else "FAIL"
            print(f"{mark} {r['seconds']:6.2f}s  [{r['class']}] {r['name']}: "
                  f"{r['reason'] or r['error']}", file=sys.stderr)  # fmt: skip
    summary = _summary(results)
    print(f"\nmidas --version: {startup_s:.2f} s (the start-up every probe pays)", file=sys.stderr)
    print(f"{'class':24s} probes  refused  slow  max s  median s", file=sys.stderr)
    for kind, s in summary.items():
        print(f"{kind} {s['title']:22s} {s['probes']:6d} {s['probes'] - s['failures']:8d} "
              f"{s['slow']:5d} {s['max_s']:6.2f} {s['median_s']:9.2f}", file=sys.stderr)  # fmt: skip
    load = [round(x, 2) for x in os.getloadavg()]
    from midas.provenance import cpu_model

    machine = {"cpu": cpu_model(), "cpus": os.cpu_count(), "load_average_at_end": load}
    report = {
        "benchmark": "hostile_refusals",
        "machine": machine,
        "commit": _commit(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "timeout_s": TIMEOUT_S,
        "setup_s": round(setup_s, 1),
        "startup_s": startup_s,
        "probes": results,
        "summary": summary,
    }
    text = json.dumps(report, indent=1, ensure_ascii=False)
    if args.json:
        Path(args.json).write_text(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
