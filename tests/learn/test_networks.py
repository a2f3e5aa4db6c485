"""The Q-networks: shapes, mask and permutation invariance, where β enters, parameter counts."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import Tensor
from torch.testing import assert_close

from midas.errors import ConfigError
from midas.learn import QNetworkPlanner, preset
from midas.learn.checkpoint import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    load_checkpoint,
    save_checkpoint,
)
from midas.learn.networks import QNetwork, _add_beta_to_ego, make_network
from midas.names import MODELS
from midas.sim import SimConfig

N, F = 26, 31  # the simulator's default rows and features
SET_MODELS = ("deepset", "social-attention", "midas")


@functools.cache
def network(model: str) -> QNetwork:
    """One network per model, built once (hypothesis reruns a test body many times)."""
    torch.manual_seed(0)
    return make_network(model, N, F).eval()


def observation(seed: int, present: list[int]) -> tuple[Tensor, Tensor, Tensor]:
    """Random (obs, mask, beta) like the world's: rows [0, present[i]) filled, the others zero."""
    g = torch.Generator().manual_seed(seed)
    b = len(present)
    mask = torch.arange(N)[None, :] < torch.tensor(present)[:, None]
    obs = torch.randn(b, N, F, generator=g) * mask[..., None]
    beta = torch.rand(b, generator=g)
    return obs, mask, beta


PRESENT = [1, 2, 5, 26]


@pytest.fixture(autouse=True, scope="module")
def _one_thread() -> Iterator[None]:
    """These tensors are tiny: with several threads on a busy machine, each op waits for a core
    (100 times slower here), with one it just runs."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)  # the ego alone, a few agents, a full world


def test_unknown_model_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="choose one of"):
        make_network("transformer", N, F)


@pytest.mark.parametrize("model", MODELS)
def test_output_is_two_heads_of_two_actions_each(model: str) -> None:
    obs, mask, beta = observation(0, PRESENT)
    q = network(model)(obs, mask, beta)
    assert q.shape == (len(PRESENT), 2, 2)
    assert q.dtype == torch.float32
    assert torch.isfinite(q).all()
    assert not torch.allclose(q[:, 0], q[:, 1]), "the two heads are separate parameters"


@pytest.mark.parametrize("model", MODELS)
def test_each_batch_element_is_computed_on_its_own(model: str) -> None:
    obs, mask, beta = observation(1, PRESENT)
    with torch.no_grad():
        q = network(model)(obs, mask, beta)
        for i in range(len(PRESENT)):
            one = network(model)(obs[i : i + 1], mask[i : i + 1], beta[i : i + 1])
            assert_close(one[0], q[i], atol=1e-6, rtol=1e-6)


@pytest.mark.parametrize("model", MODELS)
def test_padded_rows_change_no_output(model: str) -> None:
    obs, mask, beta = observation(2, PRESENT)
    garbage = torch.where(mask[..., None], obs, 50 * torch.randn_like(obs))
    with torch.no_grad():
        q, q_garbage = network(model)(obs, mask, beta), network(model)(garbage, mask, beta)
    assert_close(q_garbage, q, atol=1e-6, rtol=0)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("present", [[1, 1], [1, 3, 2], [4, 5, 1]])
def test_trimming_the_padding_changes_no_output(model: str, present: list[int]) -> None:
    """What the replay buffer does: pad a batch only to its largest row count n (the MLP pads
    back to N with zeros internally)."""
    obs, mask, beta = observation(3, present)
    n = max(present)
    with torch.no_grad():
        q, q_trimmed = (
            network(model)(obs, mask, beta),
            network(model)(obs[:, :n], mask[:, :n], beta),
        )
    assert_close(q_trimmed, q, atol=1e-6, rtol=1e-6)


@settings(max_examples=8, deadline=None)
@given(
    model=st.sampled_from(SET_MODELS),
    seed=st.integers(0, 2**16),
    present=st.lists(st.integers(1, N), min_size=1, max_size=4),
    order=st.permutations(range(1, N)),
)
def test_set_models_are_invariant_to_permuting_the_other_vehicles(
    model: str, seed: int, present: list[int], order: list[int]
) -> None:
    obs, mask, beta = observation(seed, present)
    perm = torch.tensor([0, *order])  # the ego stays first
    with torch.no_grad():
        q = network(model)(obs, mask, beta)
        q_perm = network(model)(obs[:, perm], mask[:, perm], beta)
    assert_close(q_perm, q, atol=1e-5, rtol=1e-5)


def test_the_mlp_is_not_permutation_invariant() -> None:
    obs, mask, beta = observation(4, [6, 26])
    perm = torch.tensor([0, 2, 1, *range(3, N)])  # swap the two nearest agents
    with torch.no_grad():
        q = network("mlp")(obs, mask, beta)
        q_perm = network("mlp")(obs[:, perm], mask[:, perm], beta)
    assert not torch.allclose(q_perm, q, atol=1e-3)


def test_add_beta_to_ego_changes_row_zero_only() -> None:
    tokens, embedding = torch.randn(3, 7, 4), torch.randn(3, 4)
    out = _add_beta_to_ego(tokens, embedding)
    assert out.shape == tokens.shape
    assert torch.equal(out[:, 1:], tokens[:, 1:])
    assert torch.equal(out[:, 0], tokens[:, 0] + embedding)


def _beta_tokens(model: str) -> torch.nn.Module:
    """The module whose input is the token set right after β was added to the ego's row."""
    net = network(model)
    if model == "midas":
        return net.heads  # type: ignore[no-any-return]
    return net.intermediate  # type: ignore[no-any-return]


@pytest.mark.parametrize("model", SET_MODELS)
def test_beta_enters_the_ego_token_only(model: str) -> None:
    obs, mask, _ = observation(5, [1, 3, 26])
    seen: list[Tensor] = []
    handle = _beta_tokens(model).register_forward_pre_hook(
        lambda _module, args: seen.append(args[0].detach().clone())
    )
    try:
        with torch.no_grad():
            for beta in (0.1, 0.9):
                network(model)(obs, mask, torch.full((3,), beta))
    finally:
        handle.remove()
    low, high = seen[0], seen[-1]
    assert torch.equal(low[:, 1:], high[:, 1:])
    assert (low[:, 0] != high[:, 0]).any(dim=-1).all()


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("present", [1, 4])
def test_beta_changes_the_q_values(model: str, present: int) -> None:
    """With the ego alone and with company: β reaches the output."""
    obs, mask, _ = observation(6, [present] * 2)
    with torch.no_grad():
        q_low = network(model)(obs, mask, torch.tensor([0.1, 0.1]))
        q_high = network(model)(obs, mask, torch.tensor([0.9, 0.9]))
    assert (q_low - q_high).abs().amax(dim=(1, 2)).min() > 1e-6


# Parameters of each network at N = 26 rows of F = 31 features (Linear(a, b) has a·b + b):
# - mlp: encoder 806·128+128 + 128·128+128 = 119 808; β 1→64→128 = 8 448; two heads
#   128→128→2 of 16 770 each = 33 540.                                           Total 161 796.
# - deepset: encoder 31→64→64→128 = 14 528; β 8 448; intermediate 128→128→128 = 33 024;
#   heads 33 540.                                                                 Total 89 540.
# - social-attention: encoder 31→64→64→64 = 10 368; β 1→64→64→64 = 8 448; intermediate
#   64→64→64 = 8 320; EgoAttention 3·64·64 = 12 288; heads 2·(64→64→2) = 8 580.   Total 48 004.
# - midas: ISAB(31→128) = 4 096 inducing + MAB(128, 31) 41 728 + MAB(31, 128) 54 144 = 99 968;
#   ISAB(128→128) = 4 096 + 2·66 560 = 137 216; β 1→64→128→128 = 24 960; two heads of
#   PMA 256 + 66 560, two SABs 2·66 560, out 129 = 200 065 each (the original's 200 065, and its
#   β-MLP's 24 960; its encoder differs because its rows had 651 features).       Total 662 274.
PARAMETERS = {"mlp": 161_796, "deepset": 89_540, "social-attention": 48_004, "midas": 662_274}


@pytest.mark.parametrize("model", MODELS)
def test_parameter_counts_are_stable(model: str) -> None:
    assert sum(p.numel() for p in network(model).parameters()) == PARAMETERS[model]


@pytest.mark.parametrize("order", ["plain", "vectorized"])
@pytest.mark.parametrize("model", ["social-attention", "midas"])
def test_every_evaluation_order_is_the_fast_ones_function(model: str, order: str) -> None:
    """The default (MIDAS: both heads' blocks evaluated together, attention in the cheaper
    order, absent rows skipped) against every block as written, each head on its own, and
    against the order vmap batches (every row computed, the attention written out)."""
    torch.manual_seed(1)
    net = make_network(model, N, F)
    assert net.evaluation_order == "fast"
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.1 * torch.randn_like(p))
    obs, mask, beta = observation(7, [1, 3, 9, 26])
    fast = net(obs, mask, beta)
    net.evaluation_order = order
    assert_close(net(obs, mask, beta), fast, atol=1e-5, rtol=1e-4)


def test_unknown_evaluation_order_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="evaluation order 'quick'; choose one of"):
        make_network("midas", N, F, evaluation_order="quick")  # type: ignore[arg-type]


def _one_entry_per_head(net: QNetwork) -> dict[str, Tensor]:
    """MIDAS's state dict laid out as before its heads were stacked (checkpoint version 1)."""
    old_layout = {}
    for key, value in net.state_dict().items():
        if key.startswith("heads.stacked."):
            name = key.removeprefix("heads.stacked.")
            old_layout.update({f"heads.{g}.{name}": value[g].clone() for g in range(len(value))})
        else:
            old_layout[key] = value.clone()
    return old_layout


def test_midas_loads_a_state_dict_with_one_entry_per_head() -> None:
    """Checkpoints written before the heads' parameters were stacked still load, to the same
    network."""
    net = make_network("midas", N, F)
    torch.manual_seed(5)
    other = make_network("midas", N, F)
    other.load_state_dict(_one_entry_per_head(net))
    obs, mask, beta = observation(3, [1, 4, 26])
    assert torch.equal(other(obs, mask, beta), net(obs, mask, beta))


def test_a_version_1_checkpoint_is_a_planner_and_the_current_version_is_written(
    tmp_path: Path,
) -> None:
    net = make_network("midas", N, F)
    state = _one_entry_per_head(net)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": 1,
        "train_config": preset("smoke", "midas").to_dict(),
        "sim_config": dataclasses.asdict(SimConfig()),
        "num_rows": N,
        "num_features": F,
        "network": state,
        "lagged": state,
        "counters": {"env_steps": 0, "updates": 0, "episodes": 0},
    }
    torch.save(payload, tmp_path / "v1.pt")
    planner = QNetworkPlanner.from_checkpoint(tmp_path / "v1.pt", SimConfig())
    obs, mask, beta = observation(3, [1, 4, 26])
    assert torch.equal(planner.network(obs, mask, beta), net(obs, mask, beta))
    save_checkpoint(
        {k: v for k, v in payload.items() if k not in ("format", "version")},
        tmp_path / "current.pt",
    )
    assert load_checkpoint(tmp_path / "current.pt")["version"] == CHECKPOINT_VERSION == 4
