"""Fuzzing the readers of user data (issue 13): generated mutations of valid map files, data-set
files, suite manifests and configs. Each must either give a correct result or raise a
:class:`MidasError` naming the problem; never another exception, and never a changed input file.
The examples are derandomized, so the suite is deterministic."""

from __future__ import annotations

import contextlib
import copy
import gzip
import io
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from midas.errors import MidasError
from midas.learn.config import TrainConfig, preset
from midas.roads import builtin_map
from midas.roads.mapfile import map_from_dict, map_to_dict
from midas.scenarios import GenericEpisodes
from midas.scenarios.datasets import Dataset, dataset_from_bytes, dataset_to_bytes
from midas.scenarios.suite import generic_record, load_suite_dataset, write_suite
from midas.sim.config import SimConfig
from tests.fuzzing import FUZZ

NET = builtin_map()

#: Values a hostile or careless file may hold where something else is expected.
HOSTILE: list[Any] = [
    None,
    True,
    False,
    0,
    -1,
    1.5,
    -0.5,
    10**400,
    -(10**400),
    2**64,
    math.nan,
    math.inf,
    -math.inf,
    "",
    "0.5",
    "x" * 300,
    [],
    {},
    [1, 2, 3],
    {"a": 1},
    [[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]],
]
VALUES = st.one_of(
    st.sampled_from(HOSTILE),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path to a value inside ``doc`` (dict keys and list indices)."""
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


def _mutated(doc: Any, data: st.DataObject, paths: list[tuple[Any, ...]]) -> Any:
    """``doc`` with one to three values replaced, deleted or duplicated."""
    doc = copy.deepcopy(doc)
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(paths))
        parent = doc
        try:
            for key in path[:-1]:
                parent = parent[key]
            action = data.draw(st.sampled_from(["replace", "replace", "delete"]))
            if action == "delete" and isinstance(parent, dict):
                del parent[path[-1]]
            elif action == "delete" and isinstance(parent, list):
                parent.pop(path[-1])
            else:
                parent[path[-1]] = data.draw(VALUES)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or replaced the path
    return doc


def _dataset() -> Dataset:
    gen = GenericEpisodes(NET)
    rng = np.random.default_rng(0)
    records = tuple(
        generic_record(NET, gen.draw(rng, n), f"generic-{k}", "generic")
        for k, n in enumerate((0, 2, 5))
    )
    return Dataset("fuzz", NET.name, NET.content_hash(), 0, records)


DATASET = _dataset()
DATASET_DOC = json.loads(dataset_to_bytes(DATASET, compress=False))
DATASET_PATHS = _paths(DATASET_DOC)
MAP_DOC = {k: v for k, v in map_to_dict(NET).items() if k != "content_hash"}
MAP_PATHS = [p for p in _paths(MAP_DOC) if len(p) <= 4]


def _with_hash(doc: Any) -> bytes:
    """The data-set document with its content hash recomputed, so that a mutation reaches the
    field checks instead of stopping at the hash."""
    from midas.scenarios.datasets import _episodes_hash

    if isinstance(doc, dict) and isinstance(doc.get("episodes"), list):
        with contextlib.suppress(TypeError, ValueError):
            doc["content_hash"] = _episodes_hash(doc["episodes"])
    return json.dumps(doc).encode()


@FUZZ
@given(st.data())
def test_mutated_data_sets_are_read_or_refused(data: st.DataObject) -> None:
    doc = _mutated(DATASET_DOC, data, DATASET_PATHS)
    try:
        raw = _with_hash(doc)
    except (ValueError, RecursionError):
        return  # not representable as JSON
    try:
        result = dataset_from_bytes(raw, NET)
    except MidasError:
        return
    for record in result.episodes:
        record.spec.validate(NET, SimConfig())


@FUZZ
@given(st.data())
def test_corrupted_data_set_bytes_are_refused(data: st.DataObject) -> None:
    raw = bytearray(dataset_to_bytes(DATASET, compress=True))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] ^= data.draw(st.integers(1, 255))
    cut = data.draw(st.integers(1, len(raw)))
    try:
        dataset_from_bytes(bytes(raw[:cut]), NET)
    except MidasError:
        return


@FUZZ
@given(st.data())
def test_mutated_maps_are_read_or_refused(data: st.DataObject) -> None:
    doc = _mutated(MAP_DOC, data, MAP_PATHS)
    try:
        json.dumps(doc)
    except (ValueError, RecursionError):
        return
    try:
        map_from_dict(doc)
    except MidasError:
        return


TRAIN_FIELDS = sorted(TrainConfig.__dataclass_fields__)
SIM_FIELDS = sorted(SimConfig.__dataclass_fields__)


@FUZZ
@given(st.sampled_from(TRAIN_FIELDS), VALUES)
def test_training_settings_are_taken_exactly_or_refused(field: str, value: Any) -> None:
    base = preset("smoke", "mlp")
    try:
        cfg = base.with_settings({field: value})
    except MidasError:
        return
    taken = getattr(cfg, field)
    assert taken == value or (isinstance(value, list) and tuple(value) == taken), (field, value)
    default = getattr(base, field)
    if isinstance(default, bool):
        assert isinstance(taken, bool), (field, value)
    elif isinstance(default, int):
        assert isinstance(taken, int) and not isinstance(taken, bool), (field, value)
    elif isinstance(default, float):
        assert isinstance(taken, int | float) and not isinstance(taken, bool), (field, value)
        assert math.isfinite(taken), (field, value)


@FUZZ
@given(st.sampled_from(SIM_FIELDS), VALUES)
def test_simulator_settings_are_taken_exactly_or_refused(field: str, value: Any) -> None:
    doc = json.loads(json.dumps(SimConfig().to_dict())) if hasattr(SimConfig, "to_dict") else None
    if doc is None:
        import dataclasses

        doc = json.loads(json.dumps(dataclasses.asdict(SimConfig())))
    doc[field] = value
    try:
        SimConfig.from_dict(doc)
    except MidasError:
        return


@pytest.fixture(scope="module")
def suite_copy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fuzz-suite")
    write_suite(out, {"test": DATASET}, 0, NET)
    return out


@FUZZ
@given(st.data())
def test_mutated_manifests_are_read_or_refused(suite_copy: Path, data: st.DataObject) -> None:
    manifest_path = suite_copy / "manifest.json"
    original = json.loads(manifest_path.read_text())
    data_file = suite_copy / "test.json.gz"
    before = data_file.read_bytes()
    doc = _mutated(original, data, _paths(original))
    try:
        manifest_path.write_text(json.dumps(doc))
    except (ValueError, RecursionError):
        return
    try:
        load_suite_dataset("test", NET, suite_copy)
    except MidasError:
        pass
    finally:
        manifest_path.write_text(json.dumps(original))
    assert data_file.read_bytes() == before  # reading never changes the input
    assert gzip.decompress(before)  # still the valid file


CALL_VALUES = st.one_of(
    st.sampled_from([0, 1, 2, -1, True, 0.5, 0.9, 1.7, "a", None, [1], np.int64(1), np.array(1)]),
    st.integers(min_value=-(2**70), max_value=2**70),
)


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(["reset", "step"]), CALL_VALUES), max_size=12))
def test_random_gymnasium_calls_work_or_fail_cleanly(calls: list[tuple[str, Any]]) -> None:
    import gymnasium as gym

    from midas.envs.gym import NeighborhoodEnv, NeighborhoodVectorEnv

    single, vector = NeighborhoodEnv(), NeighborhoodVectorEnv(num_envs=2)
    for method, value in calls:
        for env, batched in ((single, False), (vector, True)):
            arg = [value, value] if batched and method == "step" else value
            try:
                if method == "reset":
                    obs, _ = env.reset(seed=arg)
                else:
                    obs, reward, *_ = env.step(arg)
                    assert np.all(np.isfinite(reward))
                if not batched:
                    assert env.observation_space.contains(obs)
            except (MidasError, gym.error.Error):
                continue


CARD_DOC = json.loads(
    (
        Path(__file__).resolve().parents[1] / "src/midas/learn/pretrained/midas-seed0.json"
    ).read_text()
)
CARD_PATHS = [p for p in _paths(CARD_DOC) if len(p) <= 3]


@FUZZ
@given(st.data())
def test_mutated_policy_cards_are_read_or_refused(
    tmp_path_factory: pytest.TempPathFactory, data: st.DataObject
) -> None:
    """Issue 33, class 2: a card with a field dropped, retyped or mutated is refused by the
    readers (`policies table`, `policies list`, the loader) naming the file, or read; never a
    traceback."""
    from midas.learn.cards import list_policies, results_table

    doc = _mutated(CARD_DOC, data, CARD_PATHS)
    try:
        text = json.dumps(doc)
    except (ValueError, RecursionError):
        return
    directory = tmp_path_factory.mktemp("cards")
    (directory / "midas-seed0.json").write_text(text)
    try:
        results_table(list_policies(directory))
    except MidasError as exc:
        # One line naming the card: its file, or the policy (model/seed) a row belongs to.
        message = str(exc)
        named = isinstance(doc, dict) and f"{doc.get('model')}/{doc.get('seed')}" in message
        assert "\n" not in message and ("midas-seed0.json" in message or named), message


RUN_RECORD_DOC = {
    "config": {"model": "midas", "seed": 0},
    "counters": {"env_steps": 192000, "updates": 19200, "episodes": 2800},
    "best_validation": {
        "success": 99.5, "collision": 0.0, "timeout": 0.5, "time_to_finish": 70.1,
        "env_steps": 88000.0,
    },
    "timing": {"acting_s": 150.0, "updates_s": 1900.0, "validation_s": 230.0, "sampling_s": 12.0},
    "history": [{"env_steps": 4000, "validation": {"success": 90.0}}],
    "git_commit": "0" * 40,
    "versions": {"python": "3.11.7"},
}  # fmt: skip
RUN_RECORD_PATHS = _paths(RUN_RECORD_DOC)


@FUZZ
@given(st.data())
def test_mutated_run_records_are_judged_without_error(data: st.DataObject) -> None:
    """Issue 33, class 2: what ``policies export`` reads of a run's record is checked before any
    work; a mutated record is named by its problem or accepted, never a traceback."""
    from midas.learn.pretrained import run_record_problem

    doc = _mutated(RUN_RECORD_DOC, data, RUN_RECORD_PATHS)
    problem = run_record_problem(doc)
    assert problem is None or isinstance(problem, str)
    assert run_record_problem(RUN_RECORD_DOC) is None


# ---------------------------------------------------------------------- the CLI's inputs
def _refused_in_one_line(argv: list[str], err: str, code: int) -> None:
    """Exit 2 with one line of error (beside argparse's usage lines), no traceback."""
    lines = [line for line in err.strip().splitlines() if not line.startswith(("usage:", " "))]
    assert code == 2, (argv, err)
    assert len(lines) == 1 and "Traceback" not in err, (argv, err)


#: The inputs of a command whose output flag may name them (the flag, then what reads the file).
ALIASED_COMMANDS: list[tuple[str, list[str], str]] = [
    ("dataset", ["eval", "--planner", "oracle", "--dataset", "{input}"], "--dataset"),
    ("map", ["simulate", "--episodes", "1", "--map", "{input}"], "--map"),
    ("map", ["map", "show", "{input}"], "--map"),
    ("checkpoint", ["eval", "--planner", "checkpoint:{input}", "--dataset", "test"], "--planner"),
]


@FUZZ
@given(
    st.sampled_from(ALIASED_COMMANDS),
    st.sampled_from(["--json", "--records", "--out"]),
    st.sampled_from(["as given", "absolute", "relative", "dotted", "link", "hard link"]),
)
def test_an_output_spelled_as_any_input_is_refused_and_the_input_kept(
    command: tuple[str, list[str], str], flag: str, spelling: str
) -> None:
    """Issue 33, class 0: whatever spelling names an input file as an output (the path, its
    absolute or relative form, a path through ``..``, a symbolic or hard link), the command is
    refused in one line naming both flags, and no file is changed or added."""
    import contextlib
    import os
    import tempfile

    from midas.cli import main

    kind, template, source = command
    if (flag == "--out") != (template[:2] == ["map", "show"]):
        return  # --out belongs to map show; --json and --records to the others
    if flag == "--records" and template[0] != "eval":
        return
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        root = Path(tmp)
        target = root / f"mine-{kind}.json"
        target.write_text('{"not": "overwritten"}')
        (root / "sub").mkdir()
        output = {
            "as given": str(target),
            "absolute": str(target.resolve()),
            "relative": target.name,
            "dotted": str(root / "sub" / ".." / target.name),
            "link": str(root / "link.json"),
            "hard link": str(root / "hard.json"),
        }[spelling]
        if spelling == "link":
            (root / "link.json").symlink_to(target)
        elif spelling == "hard link":
            os.link(target, root / "hard.json")
        before = {p.name: p.read_bytes() for p in root.iterdir() if p.is_file()}
        argv = [a.replace("{input}", str(target)) for a in template] + [flag, output]
        with contextlib.redirect_stderr(io.StringIO()) as err:
            code = main(argv)
        _refused_in_one_line(argv, err.getvalue(), code)
        assert f"{flag} {output}: is also what {source} reads" in err.getvalue(), err.getvalue()
        after = {p.name: p.read_bytes() for p in root.iterdir() if p.is_file()}
        assert after == before and sorted(p.name for p in root.iterdir()) == sorted(
            [*before, "sub"]
        )


@pytest.fixture(scope="module")
def alone_suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tests.learn.scenes import write_alone_suite

    return write_alone_suite(tmp_path_factory.mktemp("alone-suite"))


#: Size-like inputs, the least value each is refused at on a machine of 16 GiB (8 GiB free)
#: and 2 usable CPUs, and what the refusal says (a pattern).
SIZE_INPUTS: list[tuple[str, int, str]] = [
    ("simulate --episodes", 10**7, "generic episodes needs"),
    (
        "eval --trials",
        10**6,
        r"episode runs \(.* trials of 12 episodes\) needs|trials must be an integer in \[1, 1000000\]",
    ),
    ("train num_worlds", 10**6, "more than this machine's"),
    ("train buffer_size", 10**7, "more than this machine's"),
    ("train updates_per_episode_step", 129, "updates_per_episode_step must be at most 128"),
    ("train n_step", 201, "n_step must be at most 200"),
    ("bench train --batch", 10**7, "batches of .* transitions needs"),
    ("bench train --repeats", 10_001, "expected at most 10,000 timed repeats"),
    ("bench sim --seconds", 3601, "expected at most 3,600 seconds per measurement"),
    ("eval --threads", 3, "--threads: must be at most 2"),
    ("train --threads", 3, "--threads: must be at most 2"),
]


@settings(FUZZ, max_examples=60)
@given(st.sampled_from(SIZE_INPUTS), st.integers(min_value=0, max_value=10**12))
def test_sizes_beyond_the_machine_are_refused_before_any_work(
    alone_suite: Path,
    tmp_path_factory: pytest.TempPathFactory,
    monkeypatch: pytest.MonkeyPatch,
    size: tuple[str, int, str],
    excess: int,
) -> None:
    """Issue 33, class 1: every size-like input beyond what the machine holds is refused in one
    line saying what it would need, before any work (no hang, no traceback, nothing written)."""
    import contextlib

    from midas.cli import main

    monkeypatch.setattr("midas.validate.memory_bytes", lambda: (16 << 30, 8 << 30))
    monkeypatch.setattr("midas.validate.usable_cpus", lambda: 2)
    what, least, message = size
    value = str(least + excess)
    out = tmp_path_factory.mktemp("out")
    suite = ["--datasets-dir", str(alone_suite)]
    train = ["train", "--model", "mlp", "--preset", "smoke", "--out", str(out / "runs"), *suite]
    argv = {
        "simulate --episodes": ["simulate", "--episodes", value],
        "eval --trials": ["eval", "--planner", "oracle", "--dataset", "validation", *suite,
                          "--trials", value],
        "train num_worlds": [*train, "--set", f"num_worlds={value}"],
        "train buffer_size": [*train, "--set", f"buffer_size={value}"],
        "train updates_per_episode_step": [*train, "--set", f"updates_per_episode_step={value}"],
        "eval --threads": ["eval", "--planner", "oracle", "--dataset", "validation", *suite,
                           "--threads", value],
        "train --threads": [*train, "--threads", value],
        "train n_step": [*train, "--set", f"n_step={value}"],
        "bench train --batch": ["bench", "train", "--models", "mlp", "--batch", value],
        "bench train --repeats": ["bench", "train", "--models", "mlp", "--repeats", value],
        "bench sim --seconds": ["bench", "sim", "--seconds", value],
    }[what]  # fmt: skip
    with contextlib.redirect_stderr(io.StringIO()) as err:
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's own refusals
            code = int(exc.code or 0)
    _refused_in_one_line(argv, err.getvalue(), code)
    assert re.search(message, err.getvalue()), (argv, err.getvalue())
    assert list(out.iterdir()) == []


RESULTS_DOC = json.loads((Path(__file__).parents[1] / "docs/results/results.json").read_text())
RESULTS_PATHS = _paths(RESULTS_DOC)


@settings(FUZZ, max_examples=40)
@given(st.data())
def test_mutated_results_files_draw_the_docs_or_are_refused(
    tmp_path_factory: pytest.TempPathFactory, data: st.DataObject
) -> None:
    """Issue 33, class 2, the results file: every block the docs draw from a mutated
    ``results.json`` of ``midas reproduce`` is drawn, or refused in one line naming the file
    (and the block, where the damage lies inside an entry), never a traceback."""
    from midas.reproduce import docs as D

    doc = _mutated(RESULTS_DOC, data, RESULTS_PATHS)
    path = tmp_path_factory.mktemp("report") / "results.json"
    try:
        path.write_text(json.dumps(doc))
    except (ValueError, RecursionError):
        return
    names = sorted(
        {n for f in D.FILES for n in D.block_names((D.ROOT / f).read_text()) if "/" not in n}
    )
    sources = D.Sources(path, cards=lambda: [])
    for name in names:
        if name in ("validation", "validation-timeouts"):
            continue  # drawn from the cards
        try:
            assert isinstance(sources.block(name), str)
        except MidasError as exc:
            message = str(exc)
            assert message.startswith(str(path)) and "\n" not in message, message


@settings(FUZZ, max_examples=60)
@given(
    st.one_of(
        st.text(max_size=70),
        st.sampled_from(["a" * 300, "..", ".", "[::1]", " ", "x\x00y", "héllo", "-", "a..b"]),
    ),
    st.one_of(st.integers(min_value=-5, max_value=70_000).map(str), st.text(max_size=6)),
    st.sampled_from(["", "ray://"]),
)
def test_any_ray_address_is_refused_in_one_line_or_answers(
    host: str, port: str, scheme: str
) -> None:
    """Issue 33, class 6: a ``--ray-address`` is checked at once, malformed or where nothing
    answers (refused with one line naming it), never a traceback; the connection is given 5 s
    at most (the check's timeout), not Ray's minutes of retries."""
    from midas.errors import ConfigError
    from midas.reproduce.jobs import RAY_CONNECT_TIMEOUT_S, check_ray_address

    assert RAY_CONNECT_TIMEOUT_S <= 5
    if any(c.isdigit() for c in host.replace("::1", "")) or host.strip("[]") in ("", "localhost"):
        return  # a numeric or local host may have something listening: not this test's subject
    address = f"{scheme}{host}:{port}"
    try:
        check_ray_address(address)
    except ConfigError as exc:
        assert "\n" not in str(exc).replace(repr(address), "") and "--ray-address" in str(exc)
