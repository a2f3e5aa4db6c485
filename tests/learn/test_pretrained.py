"""Shipped policies: every one loads and scores what its card says; export, load and the errors."""

from __future__ import annotations

import json
from pathlib import Path

import numba
import pytest
import torch

from midas.cli import main
from midas.errors import CheckpointError
from midas.learn import Trainer, preset
from midas.learn.acting import TrainingSets
from midas.learn.cards import (
    CARD_ROWS,
    FLEET_CARD_ROWS,
    card_episode_values,
    card_policy,
    list_policies,
    read_card,
    results_table,
)
from midas.learn.pretrained import (
    check_policy,
    export_policy,
    load_policy,
    parse_policy_name,
    pretrained_planner,
    rescore_policies,
)
from midas.roads import builtin_map
from midas.scenarios.datasets import Dataset
from midas.scenarios.suite import write_suite
from midas.sim import SimConfig
from tests.learn.scenes import alone_record, collision_record

#: The shipped policies by name and seed: each model's, and each fleet's (``midas-fleet``).
SHIPPED = [(card_policy(c), c["seed"]) for c in list_policies(fleet=None)]


@pytest.mark.parametrize(("policy", "seed"), SHIPPED)
def test_every_shipped_policy_scores_what_its_card_says(policy: str, seed: int) -> None:
    outcome, steps, card = check_policy(policy, seed)
    assert outcome == card["check"]["outcome"] and steps == card["check"]["steps"]
    assert {f"{name}@{noise}" for name, noise in CARD_ROWS} <= set(card["scores"])
    if policy.endswith("-fleet"):
        assert set(card["fleet_scores"]) == {f"{name}@all" for name in FLEET_CARD_ROWS}


def test_the_shipped_set_is_consistent_and_small() -> None:
    """Every shipped model has seeds 0, 1, … without gaps (seed 0 is ``pretrained:MODEL``), every
    policy has its three files, and all of them weigh at most 25 MB."""
    from midas.learn.cards import POLICY_DIR
    from midas.names import MODELS

    if not SHIPPED:
        pytest.skip("no policies shipped in this tree")
    for policy in {m for m, _ in SHIPPED}:
        assert policy.removesuffix("-fleet") in MODELS
        seeds = sorted(s for m, s in SHIPPED if m == policy)
        assert seeds == list(range(len(seeds)))
    files = sorted(p.name for p in POLICY_DIR.iterdir() if p.is_file())
    expected = sorted(
        f"{m}-seed{s}{suffix}" for m, s in SHIPPED for suffix in (".pt", ".json", ".check.json.gz")
    )
    assert files == expected
    assert sum(p.stat().st_size for p in POLICY_DIR.iterdir()) <= 25 * 2**20
    model, seed = SHIPPED[-1]
    planner = pretrained_planner(f"{model}/{seed}", SimConfig())
    assert planner.name == f"pretrained:{model}/{seed}"
    assert pretrained_planner(model, SimConfig()).name == f"pretrained:{model}/0"


def test_names() -> None:
    assert parse_policy_name("midas") == ("midas", 0)
    assert parse_policy_name("social-attention/3") == ("social-attention", 3)
    assert parse_policy_name("midas-fleet") == ("midas-fleet", 0)
    assert parse_policy_name("deepset-fleet/2") == ("deepset-fleet", 2)
    for bad in ("transformer", "midas/", "midas/x", "/2", "", "fleet", "midas-fleet-fleet"):
        with pytest.raises(CheckpointError, match="unknown pretrained policy"):
            parse_policy_name(bad)


def _full_suite(out: Path) -> Path:
    """A tiny suite of lone-ego episodes with every set that export evaluates."""
    net = builtin_map()
    sets = {
        "train-collision": [collision_record(k) for k in range(3)],
        "train-interaction": [alone_record(k) for k in range(30)],
        "validation": [alone_record(100 + k) for k in range(12)],
        "test": [alone_record(200 + k) for k in range(8)],
        "test-interaction": [alone_record(300 + k) for k in range(6)],
        "fleet-validation": [alone_record(400 + k) for k in range(4)],
        "fleet-test": [alone_record(500 + k) for k in range(4)],
    }
    datasets = {
        name: Dataset(name, net.name, net.content_hash(), 0, tuple(records))
        for name, records in sets.items()
    }
    write_suite(out, datasets, 0, net)
    return out


def test_export_load_and_check_round_trip(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    suite = _full_suite(tmp_path / "suite")
    run = tmp_path / "run"
    config = preset("smoke", "mlp", seed=5, mix=(0.0, 0.0, 1.0), total_steps=200, policy_ema=0.9)
    Trainer(config, run, TrainingSets.load(suite), progress=False, tensorboard=False).train()
    shipped = tmp_path / "policies"
    card = export_policy(run, datasets_dir=suite, directory=shipped)
    assert (card["model"], card["seed"]) == ("mlp", 5)
    assert card["train_config"]["policy_ema"] == 0.9
    assert card["scores"]["validation@0.0"]["success"] == 100.0
    network, loaded = load_policy("mlp", 5, shipped)
    assert not network.training
    assert loaded == card
    outcome, steps, _ = check_policy("mlp", 5, shipped)
    assert (outcome, steps) == (card["check"]["outcome"], card["check"]["steps"])
    assert len(outcome) == 12  # the whole (small) validation set
    assert "| MLP | validation | 0 | 1 |" in results_table([card])
    # Each row holds each episode's outcome and length: the table's intervals come from them.
    row = card["scores"]["test-interaction@0.1"]
    assert len(row["outcomes"]) == len(row["lengths"].split()) == 6 and set(row["outcomes"]) <= set(
        "sct"
    )
    values = card_episode_values(row, "row")
    assert values is not None and values["success"].mean() == pytest.approx(row["success"])
    assert values["time_to_finish"].mean() == pytest.approx(row["time_to_finish"])
    assert "100.00 ± 0.00 [100.00, 100.00] |" in results_table([card])
    for bad in ({"outcomes": "sx", "lengths": "1 2"}, {"outcomes": "ss", "lengths": "1"}):
        with pytest.raises(CheckpointError, match="outcomes"):
            card_episode_values({**row, **bad}, "row")
    # A card of an older export gains them by `policies rescore`; a score that moved is refused.
    card_path = shipped / "mlp-seed5.json"
    exported = card_path.read_bytes()
    old = json.loads(exported)
    for r in old["scores"].values():
        del r["outcomes"], r["lengths"]
    card_path.write_text(json.dumps(old, indent=1) + "\n")
    assert "±" in results_table([old]) and "[" not in results_table([old]).splitlines()[2]
    assert main(["policies", "rescore", "--dir", str(shipped), "--datasets-dir", str(suite)]) == 0
    assert card_path.read_bytes() == exported
    old["scores"]["test@0.0"]["collision"] = 50.0
    card_path.write_text(json.dumps(old, indent=1) + "\n")
    with pytest.raises(CheckpointError, match=r"test@0\.0 scores"):
        rescore_policies(shipped, suite)
    assert json.loads(card_path.read_text())["scores"]["test@0.0"]["collision"] == 50.0
    card_path.write_bytes(exported)
    assert main(["policies", "table", "--dir", str(shipped)]) == 0
    assert "| MLP | test |" in capsys.readouterr().out
    # the command, keeping to one thread (as `make learned` runs it beside a training run)
    again = tmp_path / "again"
    argv = ["policies", "export", "--out", str(again), "--datasets-dir", str(suite), str(run)]
    before = (torch.get_num_threads(), numba.get_num_threads())
    try:
        assert main([*argv, "--threads", "1"]) == 0
        assert (torch.get_num_threads(), numba.get_num_threads()) == (1, 1)
    finally:
        torch.set_num_threads(before[0])
        numba.set_num_threads(before[1])
    assert (again / "mlp-seed5.json").read_bytes() == (shipped / "mlp-seed5.json").read_bytes()
    assert main(argv) == 0  # its own policy: replaced by the same export
    with pytest.raises(SystemExit):
        main([*argv, "--threads", "0"])

    weights = shipped / "mlp-seed5.pt"
    weights.write_bytes(weights.read_bytes()[:-10] + b"0123456789")
    with pytest.raises(CheckpointError, match="SHA-256"):
        load_policy("mlp", 5, shipped)
    with pytest.raises(CheckpointError, match="no pretrained policy mlp/6; shipped: mlp/5"):
        load_policy("mlp", 6, shipped)


def test_a_fleet_run_exports_as_a_fleet_policy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A run of ``controlled`` 2 exports as ``MODEL-fleet``: its card holds its single-ego rows
    and its fleet rows (every vehicle learned); it loads and checks by that name only, and
    beside a single-ego policy of the same model and seed neither replaces the other."""
    suite = _full_suite(tmp_path / "suite")
    shipped = tmp_path / "policies"
    for controlled in (1, 2):
        run = tmp_path / f"run{controlled}"
        config = preset(
            "smoke", "mlp", seed=5, mix=(0.0, 0.0, 1.0), total_steps=200, controlled=controlled
        )
        Trainer(config, run, TrainingSets.load(suite), progress=False, tensorboard=False).train()
        assert (
            main(
                [
                    "policies",
                    "export",
                    "--out",
                    str(shipped),
                    "--datasets-dir",
                    str(suite),
                    str(run),
                ]
            )
            == 0
        )
    assert "mlp-fleet-seed5: test success" in capsys.readouterr().out
    assert sorted(p.name for p in shipped.iterdir()) == sorted(
        f"mlp{fleet}-seed5{suffix}"
        for fleet in ("", "-fleet")
        for suffix in (".pt", ".json", ".check.json.gz")
    )
    card = read_card(shipped / "mlp-fleet-seed5.json")
    assert card_policy(card) == "mlp-fleet" and card["train_config"]["controlled"] == 2
    row = card["fleet_scores"]["fleet-test@all"]
    assert row["vehicles"] == 4 and row["success"] == 100.0  # four lone egos reach their goals
    assert row["success_interval"] == [100.0, 100.0] and row["by_agents"]["0"]["vehicles"] == 4
    assert "fleet_scores" not in read_card(shipped / "mlp-seed5.json")
    _, loaded = load_policy("mlp-fleet", 5, shipped)
    assert loaded == card
    outcome, steps, _ = check_policy("mlp-fleet", 5, shipped)
    assert (outcome, steps) == (card["check"]["outcome"], card["check"]["steps"])
    assert [card_policy(c) for c in list_policies(shipped, fleet=None)] == ["mlp", "mlp-fleet"]
    assert [card_policy(c) for c in list_policies(shipped)] == ["mlp"]
    assert "| MLP fleet | validation | 0 | 1 |" in results_table(list_policies(shipped, fleet=None))
    # A card under another policy's name is refused by that name.
    (shipped / "mlp-seed5.json").write_bytes((shipped / "mlp-fleet-seed5.json").read_bytes())
    with pytest.raises(CheckpointError, match="the card of mlp-fleet/5, not of mlp/5"):
        load_policy("mlp", 5, shipped)


@pytest.mark.parametrize("model", ["mlp", "midas"])
def test_every_policy_loader_refuses_weights_whose_q_values_overflow(
    model: str, tmp_path: Path
) -> None:
    """Issue 33, class 4: finite weights so large that every observation's Q-values are inf
    (the ego would always stop: "100 % timeout", exit 0) are refused by the shipped-policy
    loader, with the card's hash fixed to match, as by the checkpoint loader (the shared
    :func:`policy_network`)."""
    import hashlib
    import io
    import shutil

    from midas.learn.planner import policy_network

    network, card = load_policy(model, 0)
    state = {k: v.clone() for k, v in network.state_dict().items()}
    assert policy_network(model, card["num_rows"], card["num_features"], state, "ok") is not None
    huge = {k: v * 1e30 if v.ndim > 1 else v for k, v in state.items()}
    assert all(bool(torch.isfinite(v).all()) for v in huge.values())
    with pytest.raises(CheckpointError, match="Q-values overflow"):
        policy_network(model, card["num_rows"], card["num_features"], huge, "here")
    shipped = tmp_path / "policies"
    shipped.mkdir()
    buffer = io.BytesIO()
    torch.save(huge, buffer)
    (shipped / f"{model}-seed0.pt").write_bytes(buffer.getvalue())
    doctored = {**card, "weights_sha256": hashlib.sha256(buffer.getvalue()).hexdigest()}
    (shipped / f"{model}-seed0.json").write_text(json.dumps(doctored))
    with pytest.raises(CheckpointError, match=f"{model}-seed0.pt: the network's Q-values overflow"):
        load_policy(model, 0, shipped)
    shutil.rmtree(shipped)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("model", None),
        ("model", "gpt"),
        ("seed", "0"),
        ("num_rows", "26"),
        ("num_features", 10**15),
        ("weights_sha256", 7),
        ("scores", None),
        ("scores", {"test@0.0": {"success": "99", "collision": 0.0, "timeout": 1.0}}),
        ("scores", {"test@0.0": {"success": float("nan"), "collision": 0.0, "timeout": 1.0}}),
        ("scores", {"test@0.0": {"collision": 0.0, "timeout": 1.0}}),
        ("history", [{"env_steps": "4000"}]),
        ("check", {"outcome": "sss", "steps": [1]}),
    ],
)
def test_a_malformed_card_is_refused_naming_its_field(
    field: str, value: object, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 33, class 2: a card with a field missing (None drops it), retyped or out of range
    is refused where it is read, naming the file and the field, by the library and by the
    command that tabulates cards (before: KeyError / TypeError tracebacks)."""
    import shutil

    from midas.learn.cards import POLICY_DIR

    shipped = tmp_path / "policies"
    shipped.mkdir()
    for suffix in (".json", ".pt", ".check.json.gz"):
        shutil.copy(Path(POLICY_DIR) / f"mlp-seed0{suffix}", shipped / f"mlp-seed0{suffix}")
    card_path = shipped / "mlp-seed0.json"
    card = json.loads(card_path.read_text())
    assert read_card(card_path) == card
    if value is None:
        del card[field]
    else:
        card[field] = value
    card_path.write_text(json.dumps(card))
    with pytest.raises(
        CheckpointError, match=rf"mlp-seed0\.json: not a valid model card: field '{field}"
    ):
        read_card(card_path)
    assert main(["policies", "table", "--dir", str(shipped)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"field '{field}" in err[0]


def test_tampered_weights_get_no_advice_to_run_their_code(tmp_path: Path) -> None:
    """Issue 33, class 6: weights that hold objects other than tensors (a pickle that would run
    code) are refused without torch's advice to load them with ``weights_only=False``."""
    import hashlib
    import io
    import shutil

    from midas.learn.cards import POLICY_DIR

    shipped = tmp_path / "policies"
    shipped.mkdir()
    shutil.copy(Path(POLICY_DIR) / "mlp-seed0.json", shipped / "mlp-seed0.json")
    buffer = io.BytesIO()
    torch.save({"weight": torch.zeros(2), "payload": Path("x")}, buffer)
    (shipped / "mlp-seed0.pt").write_bytes(buffer.getvalue())
    card = json.loads((shipped / "mlp-seed0.json").read_text())
    card["weights_sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
    (shipped / "mlp-seed0.json").write_text(json.dumps(card))
    with pytest.raises(CheckpointError) as info:
        load_policy("mlp", 0, shipped)
    message = str(info.value)
    assert "not a MIDAS policy's weights: it holds objects other than tensors" in message
    assert "weights_only" not in message


@pytest.mark.parametrize(
    ("record", "message"),
    [
        ([], "the record is list"),
        ({"counters": {"env_steps": 1}, "history": []}, "timing.acting_s"),
        ({"counters": {"env_steps": "1"}, "timing": {}, "history": []}, "counters.env_steps"),
        (
            {
                "counters": {"env_steps": 1},
                "timing": {"acting_s": 1.0, "updates_s": 1.0, "validation_s": 1.0},
                "history": 3,
            },
            "field 'history'",
        ),
    ],
)
def test_run_records_an_export_cannot_use_are_refused(record: object, message: str) -> None:
    """Issue 33, classes 2 and 6: `policies export` over a run.json that is a list, lacks its
    timing or has string counters failed after the whole evaluation with a traceback; the record
    is checked before any work."""
    from midas.learn.pretrained import run_record_problem

    problem = run_record_problem(record)
    assert problem is not None and message in problem
    good = {
        "counters": {"env_steps": 10},
        "timing": {"acting_s": 1.0, "updates_s": 2.0, "validation_s": 0.5},
        "history": [{"env_steps": 10}],
    }
    assert run_record_problem(good) is None
