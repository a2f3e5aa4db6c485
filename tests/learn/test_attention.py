"""The attention blocks against their definitions, recomputed by hand from their parameters, and
their faster evaluation orders (:mod:`midas.learn.attention_fast`) against both."""

from __future__ import annotations

from collections.abc import Callable

import pytest
import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.testing import assert_close

from midas.learn import attention_fast as fast
from midas.learn.attention import ISAB, MAB, PMA, SAB, EgoAttention, attention_reference
from midas.learn.attention_fast import grouped_pma, grouped_sab, stack_modules

B, DIM, HEADS = 3, 8, 2


def _linear(layer: nn.Linear, x: Tensor) -> Tensor:
    out = x @ layer.weight.T
    return out if layer.bias is None else out + layer.bias


def _layer_norm(ln: nn.Module, x: Tensor) -> Tensor:
    if isinstance(ln, nn.Identity):
        return x
    assert isinstance(ln, nn.LayerNorm)
    return F.layer_norm(x, ln.normalized_shape, ln.weight, ln.bias, ln.eps)


def _split(x: Tensor, heads: int) -> Tensor:
    """(B, n, d) → (B, heads, n, d / heads): head h takes features [h·d_h, (h+1)·d_h)."""
    b, n, d = x.shape
    return x.reshape(b, n, heads, d // heads).transpose(1, 2)


def _merge(x: Tensor) -> Tensor:
    b, h, n, dh = x.shape
    return x.transpose(1, 2).reshape(b, n, h * dh)


def mab_by_hand(mab: MAB, Q: Tensor, K: Tensor, mask: Tensor | None) -> Tensor:
    """LN₁(H + relu(fc_o(H))), H = LN₀(q + softmax(q kᵀ/√d_h) v), heads split, present keys only."""
    q = _linear(mab.fc_q, Q).expand(K.shape[0], -1, -1)
    k, v = _linear(mab.fc_k, K), _linear(mab.fc_v, K)
    head_mask = None if mask is None else mask[:, None, :]  # (B, 1, m): the same for every head
    a = attention_reference(
        _split(q, mab.heads), _split(k, mab.heads), _split(v, mab.heads), head_mask
    )
    h = _layer_norm(mab.ln0, q + _merge(a))
    return _layer_norm(mab.ln1, h + torch.relu(_linear(mab.fc_o, h)))


def _randomize_(module: nn.Module) -> None:
    """Non-trivial LayerNorm affine parameters (they start at 1 and 0)."""
    with torch.no_grad():
        for p in module.parameters():
            p.add_(0.3 * torch.randn_like(p))


def _mask(b: int, n: int, present: list[int]) -> Tensor:
    """(b, n) bool: the first present[i] rows of element i (row 0 always)."""
    return torch.arange(n)[None, :] < torch.tensor(present)[:, None]


@pytest.fixture(autouse=True)
def _seed() -> None:
    torch.manual_seed(0)


def _evaluate_mab(order: str, mab: MAB, Q: Tensor, K: Tensor, mask: Tensor | None = None) -> Tensor:
    """The block as written (``plain``) or in the cheaper order (``fast``)."""
    out: Tensor = mab(Q, K, mask) if order == "plain" else fast.mab(mab, Q, K, mask)
    return out


ORDERS = ["plain", "fast"]


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("layer_norm", [True, False])
@pytest.mark.parametrize("masked", [True, False])
def test_mab_matches_the_formula(order: str, layer_norm: bool, masked: bool) -> None:
    mab = MAB(dim_q=5, dim_k=7, dim=DIM, heads=HEADS, layer_norm=layer_norm)
    _randomize_(mab)
    Q, K = torch.randn(B, 4, 5), torch.randn(B, 6, 7)
    mask = _mask(B, 6, [1, 3, 6]) if masked else None
    assert_close(_evaluate_mab(order, mab, Q, K, mask), mab_by_hand(mab, Q, K, mask))


@pytest.mark.parametrize("order", ORDERS)
def test_mab_broadcasts_shared_queries_over_the_batch(order: str) -> None:
    mab = MAB(dim_q=DIM, dim_k=7, dim=DIM, heads=HEADS, layer_norm=True)
    _randomize_(mab)
    Q, K = torch.randn(1, 2, DIM), torch.randn(B, 6, 7)
    mask = _mask(B, 6, [2, 4, 5])
    out = _evaluate_mab(order, mab, Q, K, mask)
    assert out.shape == (B, 2, DIM)
    assert_close(out, mab_by_hand(mab, Q, K, mask))
    assert_close(out[1], _evaluate_mab(order, mab, Q, K[1:2], mask[1:2])[0])


@pytest.mark.parametrize("order", ORDERS)
def test_mab_with_every_key_present_equals_no_mask(order: str) -> None:
    mab = MAB(dim_q=5, dim_k=7, dim=DIM, heads=HEADS, layer_norm=True)
    Q, K = torch.randn(B, 4, 5), torch.randn(B, 6, 7)
    every_key = torch.ones(B, 6, dtype=torch.bool)
    assert_close(_evaluate_mab(order, mab, Q, K, every_key), _evaluate_mab(order, mab, Q, K))


@pytest.mark.parametrize("through_queries", [True, False])
@pytest.mark.parametrize("masked", [True, False])
@pytest.mark.parametrize("shared_queries", [True, False])
def test_both_orders_of_evaluation_are_the_formula(
    through_queries: bool, masked: bool, shared_queries: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Keys projected first, or W_k folded into the queries and W_v applied after pooling."""
    monkeypatch.setattr(fast, "through_queries", lambda block, n, m, dim_k: through_queries)
    mab = MAB(dim_q=5, dim_k=7, dim=DIM, heads=HEADS, layer_norm=True)
    _randomize_(mab)
    Q, K = torch.randn(1 if shared_queries else B, 4, 5), torch.randn(B, 6, 7)
    mask = _mask(B, 6, [1, 3, 6]) if masked else None
    out = fast.mab(mab, Q, K, mask)
    assert_close(out, mab_by_hand(mab, Q, K, mask))
    assert_close(out, mab(Q, K, mask))


@pytest.mark.parametrize("every_row", [True, False])
@pytest.mark.parametrize("masked", [True, False])
def test_the_plain_evaluation_is_the_same_function(masked: bool, every_row: bool) -> None:
    isab = ISAB(dim_in=5, dim=DIM, heads=HEADS, inducing=3, layer_norm=True)
    _randomize_(isab)
    X = torch.randn(B, 6, 5)
    mask = _mask(B, 6, [1, 4, 6]) if masked else None
    assert_close(fast.isab(isab, X, mask, every_row), isab(X, mask))


@pytest.mark.parametrize("through_queries", [True, False])
def test_both_orders_have_the_same_gradients(
    through_queries: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    mab = MAB(dim_q=5, dim_k=7, dim=DIM, heads=HEADS, layer_norm=True)
    _randomize_(mab)
    Q, K = torch.randn(B, 4, 5), torch.randn(B, 6, 7, requires_grad=True)
    mask = _mask(B, 6, [2, 3, 6])
    mab_by_hand(mab, Q, K, mask).square().sum().backward()
    expected = {name: p.grad.clone() for name, p in mab.named_parameters() if p.grad is not None}
    expected["K"] = K.grad.clone()
    mab.zero_grad()
    K.grad = None
    monkeypatch.setattr(fast, "through_queries", lambda block, n, m, dim_k: through_queries)
    fast.mab(mab, Q, K, mask).square().sum().backward()
    for name, p in mab.named_parameters():
        grad = torch.zeros_like(p) if p.grad is None else p.grad
        assert_close(grad, expected[name], atol=1e-5, rtol=1e-4, msg=name)
    assert_close(K.grad, expected["K"], atol=1e-5, rtol=1e-4)


def test_the_cheaper_order_is_chosen() -> None:
    """MIDAS's shapes: a few agents attend to 32 inducing points through the queries; the
    inducing points attend to a few agents by projecting the keys."""
    isab = ISAB(dim_in=128, dim=128, heads=4, inducing=32, layer_norm=True)
    assert fast.through_queries(isab.mab1, n=5, m=32, dim_k=128)
    assert not fast.through_queries(isab.mab0, n=32, m=5, dim_k=128)
    assert not fast.through_queries(isab.mab1, n=26, m=32, dim_k=128)


def test_mab_rejects_a_dim_not_divisible_by_heads() -> None:
    with pytest.raises(ValueError, match="divisible"):
        MAB(4, 4, 6, heads=4, layer_norm=True)
    with pytest.raises(ValueError, match="divisible"):
        EgoAttention(6, heads=4)


def test_the_scale_is_per_head() -> None:
    """softmax(q kᵀ/√d_h) with d_h = dim / heads (the reference implementation used √dim)."""
    q, k, v = torch.randn(B, HEADS, 3, 4), torch.randn(B, HEADS, 5, 4), torch.randn(B, HEADS, 5, 4)
    by_hand = torch.softmax(q @ k.transpose(-1, -2) / 2.0, dim=-1) @ v  # √4 = 2
    assert_close(attention_reference(q, k, v, None), by_hand)
    assert_close(F.scaled_dot_product_attention(q, k, v), by_hand)


def test_attention_reference_ignores_absent_keys() -> None:
    q, k, v = torch.randn(2, 3, 4), torch.randn(2, 5, 4), torch.randn(2, 5, 4)
    mask = _mask(2, 5, [2, 5])
    out = attention_reference(q, k, v, mask)
    assert_close(out[0], attention_reference(q[:1], k[:1, :2], v[:1, :2], None)[0])
    assert_close(out[1], attention_reference(q[1:], k[1:], v[1:], None)[0])


@pytest.mark.parametrize("masked", [True, False])
def test_sab_is_mab_of_the_set_with_itself(masked: bool) -> None:
    sab = SAB(dim_in=5, dim=DIM, heads=HEADS, layer_norm=True)
    _randomize_(sab)
    X = torch.randn(B, 6, 5)
    mask = _mask(B, 6, [1, 4, 6]) if masked else None
    assert_close(sab(X, mask), mab_by_hand(sab.mab, X, X, mask))


@pytest.mark.parametrize("masked", [True, False])
def test_isab_is_the_set_attending_to_inducing_points_that_attended_to_it(masked: bool) -> None:
    isab = ISAB(dim_in=5, dim=DIM, heads=HEADS, inducing=3, layer_norm=True)
    _randomize_(isab)
    X = torch.randn(B, 6, 5)
    mask = _mask(B, 6, [1, 4, 6]) if masked else None
    H = mab_by_hand(isab.mab0, isab.inducing, X, mask)  # (B, 3, DIM): no padding left
    assert_close(isab(X, mask), mab_by_hand(isab.mab1, X, H, None))


@pytest.mark.parametrize("masked", [True, False])
def test_pma_is_the_seeds_attending_to_the_set(masked: bool) -> None:
    pma = PMA(dim=DIM, heads=HEADS, seeds=2, layer_norm=True)
    _randomize_(pma)
    X = torch.randn(B, 6, DIM)
    mask = _mask(B, 6, [1, 4, 6]) if masked else None
    out = pma(X, mask)
    assert out.shape == (B, 2, DIM)
    assert_close(out, mab_by_hand(pma.mab, pma.seeds, X, mask))


@pytest.mark.parametrize("masked", [True, False])
def test_ego_attention_matches_the_formula(masked: bool) -> None:
    """Per head q + softmax(q kᵀ/√d_h) v with bias-free projections; no output layer."""
    att = EgoAttention(DIM, HEADS)
    ego, X = torch.randn(B, DIM), torch.randn(B, 6, DIM)
    mask = _mask(B, 6, [1, 4, 6]) if masked else None
    q = _split((ego @ att.q.weight.T)[:, None, :], HEADS)
    k, v = _split(X @ att.k.weight.T, HEADS), _split(X @ att.v.weight.T, HEADS)
    head_mask = None if mask is None else mask[:, None, :]
    by_hand = _merge(q + attention_reference(q, k, v, head_mask))[:, 0]
    assert_close(att(ego, X, mask), by_hand)


@pytest.mark.parametrize("masked", [True, False])
def test_the_written_out_ego_attention_is_the_fused_one(masked: bool) -> None:
    """The order ``torch.func.vmap`` batches (``evaluation_order="vectorized"``)."""
    att = EgoAttention(DIM, HEADS)
    ego, X = torch.randn(B, DIM), torch.randn(B, 6, DIM)
    mask = _mask(B, 6, [1, 4, 6]) if masked else None
    assert_close(fast.ego_attention_written_out(att, ego, X, mask), att(ego, X, mask))


def test_ego_attention_with_only_the_ego_present_returns_q_plus_v_of_the_ego() -> None:
    att = EgoAttention(DIM, HEADS)
    ego, X = torch.randn(2, DIM), torch.randn(2, 5, DIM)
    mask = _mask(2, 5, [1, 1])
    assert_close(att(ego, X, mask), ego @ att.q.weight.T + X[:, 0] @ att.v.weight.T)


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("kind", ["SAB", "ISAB", "PMA"])
def test_padded_rows_reach_no_present_output(kind: str, order: str) -> None:
    sab = SAB(DIM, DIM, HEADS, layer_norm=True)
    isab = ISAB(DIM, DIM, HEADS, inducing=3, layer_norm=True)
    pma = PMA(DIM, HEADS, seeds=2, layer_norm=True)
    blocks: dict[str, dict[str, Callable[[Tensor, Tensor], Tensor]]] = {
        "plain": {"SAB": sab, "ISAB": isab, "PMA": pma},
        "fast": {
            "SAB": lambda X, mask: fast.mab(sab.mab, X, X, mask),
            "ISAB": lambda X, mask: fast.isab(isab, X, mask),
            "PMA": lambda X, mask: fast.mab(pma.mab, pma.seeds, X, mask),
        },
    }
    block = blocks[order][kind]
    X = torch.randn(B, 6, DIM)
    mask = _mask(B, 6, [1, 3, 6])
    X_other = torch.where(mask[..., None], X, 100 * torch.randn_like(X))
    out, out_other = block(X, mask), block(X_other, mask)
    if kind == "PMA":
        assert torch.equal(out, out_other)
    else:  # padded elements have output rows too, but no present row depends on them
        assert torch.equal(out[mask], out_other[mask])


def _grads(modules: list[nn.Module]) -> list[Tensor]:
    """Every parameter's gradient; zeros where it got none (the key bias, which cancels)."""
    return [
        torch.zeros_like(p) if p.grad is None else p.grad.clone()
        for module in modules
        for p in module.parameters()
    ]


def _stacked_grads(stacked: nn.Module) -> list[Tensor]:
    """The stacked parameters' gradients, in the order of :func:`_grads` of the members."""
    grads = [torch.zeros_like(p) if p.grad is None else p.grad for p in stacked.parameters()]
    return [g[member] for member in range(grads[0].shape[0]) for g in grads]


def test_stack_modules_stacks_every_parameter_under_its_name() -> None:
    pmas = [PMA(dim=DIM, heads=HEADS, seeds=2, layer_norm=True) for _ in range(3)]
    stacked = stack_modules(pmas)
    for name, p in stacked.named_parameters():
        assert p.shape == (3, *pmas[0].get_parameter(name).shape)
        for g, pma in enumerate(pmas):
            assert torch.equal(p[g], pma.get_parameter(name))
    assert stacked.mab.heads == HEADS
    with pytest.raises(ValueError, match="same parameters and shapes"):
        stack_modules([PMA(DIM, HEADS, seeds=2, layer_norm=True), PMA(DIM, HEADS, 3, True)])


@pytest.mark.parametrize("layer_norm", [True, False])
@pytest.mark.parametrize("masked", [True, False])
def test_grouped_pma_is_the_pmas_one_by_one(layer_norm: bool, masked: bool) -> None:
    pmas = [PMA(dim=DIM, heads=HEADS, seeds=2, layer_norm=layer_norm) for _ in range(3)]
    for pma in pmas:
        _randomize_(pma)
    X = torch.randn(B, 6, DIM, requires_grad=True)
    mask = _mask(B, 6, [1, 4, 6]) if masked else None
    separate = torch.stack([mab_by_hand(pma.mab, pma.seeds, X, mask) for pma in pmas])
    separate.square().sum().backward()
    expected, expected_x = _grads(list(pmas)), X.grad.clone()
    X.grad = None
    stacked = stack_modules(pmas)
    together = grouped_pma(stacked, X, mask)
    assert together.shape == (3, B, 2, DIM)
    assert_close(together, separate)
    together.square().sum().backward()
    for got, want in zip(_stacked_grads(stacked), expected, strict=True):
        assert_close(got, want, atol=1e-5, rtol=1e-4)
    assert_close(X.grad, expected_x, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("layer_norm", [True, False])
@pytest.mark.parametrize("masked", [True, False])
def test_grouped_sab_is_the_sabs_one_by_one(layer_norm: bool, masked: bool) -> None:
    sabs = [SAB(dim_in=DIM, dim=DIM, heads=HEADS, layer_norm=layer_norm) for _ in range(2)]
    for sab in sabs:
        _randomize_(sab)
    X = torch.randn(2, B, 5, DIM, requires_grad=True)
    mask = _mask(B, 5, [1, 3, 5]) if masked else None
    separate = torch.stack([mab_by_hand(sab.mab, X[g], X[g], mask) for g, sab in enumerate(sabs)])
    separate.square().sum().backward()
    expected, expected_x = _grads(list(sabs)), X.grad.clone()
    X.grad = None
    stacked = stack_modules(sabs)
    together = grouped_sab(stacked, X, mask)
    assert_close(together, separate)
    together.square().sum().backward()
    for got, want in zip(_stacked_grads(stacked), expected, strict=True):
        assert_close(got, want, atol=1e-5, rtol=1e-4)
    assert_close(X.grad, expected_x, atol=1e-5, rtol=1e-4)


def _rows(mask: Tensor) -> Tensor:
    return mask.reshape(-1).nonzero().squeeze(1)


@pytest.mark.parametrize("key_masked", [True, False])
def test_mab_computes_only_the_query_rows_asked_for(
    key_masked: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the queries folded, ``query_rows`` rows equal the formula, the others are zeros, and
    the parameters' gradients are those of the asked-for rows."""
    monkeypatch.setattr(fast, "through_queries", lambda block, n, m, dim_k: True)
    mab = MAB(dim_q=5, dim_k=7, dim=DIM, heads=HEADS, layer_norm=True)
    _randomize_(mab)
    Q, K = torch.randn(B, 6, 5), torch.randn(B, 4, 7)
    present = _mask(B, 6, [1, 3, 6])
    key_mask = _mask(B, 4, [2, 4, 1]) if key_masked else None
    out = fast.mab(mab, Q, K, key_mask, query_rows=_rows(present))
    expected = mab_by_hand(mab, Q, K, key_mask)
    assert_close(out[present], expected[present])
    assert torch.equal(out[~present], torch.zeros_like(out[~present]))
    expected[present].square().sum().backward()
    want = _grads([mab])
    mab.zero_grad(set_to_none=True)
    out[present].square().sum().backward()
    for got, grad in zip(_grads([mab]), want, strict=True):
        assert_close(got, grad, atol=1e-5, rtol=1e-4)


def test_query_rows_are_ignored_where_the_keys_are_projected(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(fast, "through_queries", lambda block, n, m, dim_k: False)
    mab = MAB(dim_q=5, dim_k=7, dim=DIM, heads=HEADS, layer_norm=True)
    Q, K = torch.randn(B, 6, 5), torch.randn(B, 4, 7)
    rows = _rows(_mask(B, 6, [1, 3, 6]))
    assert_close(fast.mab(mab, Q, K, query_rows=rows), mab_by_hand(mab, Q, K, None))


@pytest.mark.parametrize("order", ["plain", "fast", "every_row"])
def test_isab_computes_the_present_rows_only(order: str) -> None:
    """MIDAS's case, a few rows and many inducing points: the set's present rows are the
    formula's, its absent rows zeros (the plain evaluation, and the fast one asked for every
    row as under vmap, compute them too)."""
    isab = ISAB(dim_in=5, dim=DIM, heads=HEADS, inducing=16, layer_norm=True)
    assert fast.through_queries(isab.mab1, n=3, m=16, dim_k=DIM)
    _randomize_(isab)
    X = torch.randn(B, 3, 5)
    mask = _mask(B, 3, [1, 2, 3])
    H = mab_by_hand(isab.mab0, isab.inducing, X, mask)
    expected = mab_by_hand(isab.mab1, X, H, None)
    out = isab(X, mask) if order == "plain" else fast.isab(isab, X, mask, order == "every_row")
    assert_close(out[mask], expected[mask])
    skipped = order == "fast"
    assert_close(out[~mask], torch.zeros_like(out[~mask]) if skipped else expected[~mask])
