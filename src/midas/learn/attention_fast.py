"""Faster evaluation orders of the attention blocks of :mod:`midas.learn.attention`, behind one switch.

Each function here takes a block of :mod:`midas.learn.attention` (or a stack of them) and its
inputs and computes the block's function: the same outputs and gradients up to float rounding
(the tests check it against the blocks' own ``forward``, which stays the readable definition).

The switch is :data:`EvaluationOrder`, held by each network as
:attr:`midas.learn.networks.QNetwork.evaluation_order`:

- ``"plain"``: every block's own ``forward``, as written; the benchmark's baseline.
- ``"fast"`` (the default: training, evaluation and the shipped policies): the orders below.
- ``"vectorized"``: ``"fast"`` less what ``torch.func.vmap`` cannot batch, for seeds trained
  together (:mod:`midas.learn.group`): an ISAB computes every row (the count of present rows
  differs from member to member) and the social attention is written out
  (:func:`ego_attention_written_out`: vmap has no batching rule for the fused kernel).

The orders:

- **Through the queries** (:func:`mab`, where :func:`through_queries` finds it cheaper: few
  queries, many keys, as a set attending to an ISAB's 32 inducing points or a PMA's two seeds).
  With k_j = W_k x_j + b_k, each head's score q·k_j = (W_kᵀ q)·x_j + q·b_k, whose last term is
  the same for every key and cancels in the softmax; and with v_j = W_v x_j + b_v and weights a_j
  summing to one, Σ a_j v_j = W_v (Σ a_j x_j) + b_v. The keys' projections are then never formed:
  the work grows with the queries' count instead of the keys'.
- **Scores laid out for CPUs** (the keys projected, otherwise): (B, heads, keys, queries),
  normalised along the keys' axis (on CPUs, a softmax over a short last axis, a handful of
  agents, is several times slower); shared queries meet all the batch's keys in one product per
  head, never copied B times.
- **Present rows only** (:func:`isab`): an ISAB's set attending to its inducing points computes
  its present rows only (the ego sees a few agents, and a batch is padded to its largest count);
  its absent rows come out as zeros. On CPUs, outside ``torch.compile`` (the row count would
  break the graph), not on GPUs (padding is cheap there, the host's wait for the row count is
  not) and not under vmap.
- **Blocks side by side** (:func:`stack_modules`, :func:`grouped_pma`, :func:`grouped_sab`):
  blocks of equal shapes that run side by side (MIDAS's two Q-value heads) held stacked and
  evaluated together, fewer and larger operations.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Literal, TypeVar

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from midas.learn.attention import ISAB, MAB, PMA, SAB, EgoAttention, attention_reference

#: How a network evaluates its attention blocks (see the module docstring).
EvaluationOrder = Literal["plain", "fast", "vectorized"]
EVALUATION_ORDERS: tuple[EvaluationOrder, ...] = ("plain", "fast", "vectorized")

_M = TypeVar("_M", bound=nn.Module)


def through_queries(block: MAB, n: int, m: int, dim_k: int) -> bool:
    """Whether folding ``block``'s key and value projections into its ``n`` queries costs fewer
    multiply-adds than projecting its ``m`` keys of ``dim_k`` features."""
    dim = block.fc_o.in_features
    by_keys = 2 * m * dim * dim_k + 2 * n * m * dim
    by_queries = 2 * n * dim * dim_k + 2 * block.heads * n * m * dim_k
    return by_queries < by_keys


def mab(
    block: MAB, Q: Tensor, K: Tensor, mask: Tensor | None = None, query_rows: Tensor | None = None
) -> Tensor:
    """``block(Q, K, mask)`` in the cheaper order: (B, n, dim).

    ``query_rows``, for queries that are a padded set (B, n, dim_q), holds the flat indices
    (into B·n) of the rows whose outputs matter (the present ones); where the queries are
    folded, only those rows are computed and the others' outputs are zeros (otherwise it is
    ignored).
    """
    B, n = K.shape[0], Q.shape[1]
    folded = through_queries(block, n, K.shape[1], K.shape[2])
    if query_rows is not None and folded:
        q = block.fc_q(Q.reshape(B * n, Q.shape[2]).index_select(0, query_rows))
        out = block.output_layers(q + _attention_of_rows(block, q, K, mask, query_rows, n))
        return out.new_zeros(B * n, out.shape[1]).index_copy(0, query_rows, out).view(B, n, -1)
    q = block.fc_q(Q)
    if folded:
        a = _attention_through_queries(block, q, K, mask)
    else:
        a = _attention_by_keys(block, q, K, mask)
    return block.output_layers(q + a)  # shared queries broadcast over the batch


def _attention_by_keys(block: MAB, q: Tensor, K: Tensor, mask: Tensor | None) -> Tensor:
    """Heads' softmax(q kᵀ/√d_h) v, concatenated: (B, n, dim), keys projected first, scores
    laid out (B, heads, keys, queries); ``q`` may be shared by the batch (first dimension 1)."""
    B, m, _ = K.shape
    Bq, n, dim = q.shape
    h = block.heads
    dh = dim // h

    def split(x: Tensor) -> Tensor:
        return x.reshape(x.shape[0], x.shape[1], h, dh).transpose(1, 2)

    k, v = block.fc_k(K), block.fc_v(K)
    if Bq == 1:
        per_head = torch.matmul(
            k.view(B * m, h, dh).transpose(0, 1), q.view(n, h, dh).permute(1, 2, 0)
        )
        scores = per_head.view(h, B, m, n).transpose(0, 1) * dh**-0.5  # (B, h, m, n)
    else:
        scores = torch.matmul(split(k), split(q).transpose(-1, -2)) * dh**-0.5
    if mask is not None:
        scores = scores.masked_fill(~mask[:, None, :, None], float("-inf"))
    a = torch.matmul(torch.softmax(scores, dim=-2).transpose(-1, -2), split(v))
    return a.transpose(1, 2).reshape(B, n, dim)


def _attention_through_queries(block: MAB, q: Tensor, K: Tensor, mask: Tensor | None) -> Tensor:
    """The same as :func:`_attention_by_keys`, with W_k folded into the queries and W_v applied
    to the weighted keys; ``q`` may be shared by the batch (first dimension 1)."""
    B, m, dim_k = K.shape
    Bq, n, dim = q.shape
    h = block.heads
    dh = dim // h
    w_k = block.fc_k.weight.view(h, dh, dim_k)
    w_v = block.fc_v.weight.view(h, dh, dim_k)
    q_in_keys = torch.einsum("bnhe,hek->bhnk", q.view(Bq, n, h, dh), w_k) * dh**-0.5
    scores = torch.matmul(q_in_keys.reshape(Bq, h * n, dim_k), K.transpose(1, 2))
    if mask is not None:
        absent = ~mask[:, None, None, :]
        scores = scores.view(B, h, n, m).masked_fill(absent, float("-inf")).view(B, h * n, m)
    pooled = torch.matmul(torch.softmax(scores, dim=-1), K).view(B, h, n, dim_k)
    a = torch.einsum("bhnk,hek->bnhe", pooled, w_v) + block.fc_v.bias.view(h, dh)
    return a.reshape(B, n, dim)


def _attention_of_rows(
    block: MAB, q: Tensor, K: Tensor, mask: Tensor | None, rows: Tensor, n: int
) -> Tensor:
    """:func:`_attention_through_queries` for the query rows ``q`` (P, dim) that sit at the
    flat positions ``rows`` of a (B, n) query set: (P, dim). Only the batched products with
    each element's own keys see the padded layout; every row-wise step (folding W_k and W_v,
    and the caller's output layers) runs on the P rows alone."""
    B, _, dim_k = K.shape
    P, dim = q.shape
    h = block.heads
    dh = dim // h
    w_k = block.fc_k.weight.view(h, dh, dim_k)
    w_v = block.fc_v.weight.view(h, dh, dim_k)
    q_in_keys = torch.einsum("phe,hek->phk", q.view(P, h, dh), w_k) * dh**-0.5
    padded = q_in_keys.new_zeros(B * n, h, dim_k).index_copy(0, rows, q_in_keys)
    scores = torch.matmul(padded.view(B, n * h, dim_k), K.transpose(1, 2))  # (B, n·h, m)
    if mask is not None:
        scores = scores.masked_fill(~mask[:, None, :], float("-inf"))
    pooled = torch.matmul(torch.softmax(scores, dim=-1), K)  # (B, n·h, dim_k)
    pooled = pooled.view(B * n, h, dim_k).index_select(0, rows)
    a = torch.einsum("phk,hek->phe", pooled, w_v) + block.fc_v.bias.view(h, dh)
    return a.reshape(P, dim)


def isab(block: ISAB, X: Tensor, mask: Tensor | None = None, every_row: bool = False) -> Tensor:
    """``block(X, mask)`` through :func:`mab`: (B, N, dim). The set attending to the inducing
    points computes its present rows only (its absent rows are zeros) unless ``every_row``
    (under vmap), on a GPU or under ``torch.compile`` (see the module docstring)."""
    H = mab(block.mab0, block.inducing, X, mask)
    rows = None
    if (
        not every_row
        and mask is not None
        and X.device.type == "cpu"
        and not torch.compiler.is_compiling()
    ):
        rows = mask.reshape(-1).nonzero().squeeze(1)
    return mab(block.mab1, X, H, query_rows=rows)


def ego_attention_written_out(
    block: EgoAttention, ego: Tensor, X: Tensor, mask: Tensor | None = None
) -> Tensor:
    """``block(ego, X, mask)`` with the attention written out (:func:`attention_reference`)
    instead of the fused kernel, which ``torch.func.vmap`` cannot batch: (B, dim)."""
    q, k, v = block.project(ego, X)
    a = attention_reference(q, k, v, None if mask is None else mask[:, None, :])
    return block.merge(q + a)


def stack_modules(modules: Sequence[_M]) -> _M:
    """A copy of ``modules[0]`` whose every parameter holds all the modules' values stacked
    along a new first (group) dimension, for the ``grouped_*`` functions below.

    The copy keeps the blocks' structure and names (``pool.mab.fc_q.weight`` of shape (G, dim,
    dim_q), ...), but its own ``forward`` no longer applies: evaluate it with the ``grouped_*``
    functions, or one group member at a time through ``torch.func.functional_call`` with the
    slices ``parameter[g]``.
    """
    structures = {
        tuple((name, tuple(p.shape)) for name, p in module.named_parameters()) for module in modules
    }
    if len(structures) != 1:
        raise ValueError("modules stacked into a group must have the same parameters and shapes")
    stacked = copy.deepcopy(modules[0])
    with torch.no_grad():
        for name, _ in modules[0].named_parameters():
            owner, _, leaf = name.rpartition(".")
            values = torch.stack([module.get_parameter(name) for module in modules])
            setattr(stacked.get_submodule(owner), leaf, nn.Parameter(values))
    return stacked


def grouped_linear(layer: nn.Linear, x: Tensor) -> Tensor:
    """A stacked Linear (weight (G, out, in), bias (G, out)): layer g applied to x[g], (G, R, in)
    → (G, R, out), in one batched product."""
    return torch.baddbmm(layer.bias[:, None, :], x, layer.weight.transpose(1, 2))


def _grouped_layer_norm(norm: nn.Module, x: Tensor) -> Tensor:
    """A stacked LayerNorm (or the identity) applied to x (G, …, dim), member g to x[g]."""
    if not isinstance(norm, nn.LayerNorm):
        return x
    shape = (x.shape[0],) + (1,) * (x.dim() - 2) + (x.shape[-1],)
    normalized = F.layer_norm(x, x.shape[-1:], eps=norm.eps)
    return torch.addcmul(norm.bias.view(shape), normalized, norm.weight.view(shape))


def _grouped_output_layers(block: MAB, o: Tensor) -> Tensor:
    """A stacked MAB's :meth:`~midas.learn.attention.MAB.output_layers` of o (G, B, n, dim)."""
    G, B, n, dim = o.shape
    H = _grouped_layer_norm(block.ln0, o)
    r = grouped_linear(block.fc_o, H.reshape(G, B * n, dim)).view(G, B, n, dim)
    return _grouped_layer_norm(block.ln1, H + F.relu(r))


def grouped_pma(pma: PMA, X: Tensor, mask: Tensor | None = None) -> Tensor:
    """G PMAs of equal shapes, stacked (:func:`stack_modules`), pooling the same set X (B, m,
    dim_k), as the two Q-value heads of MIDAS do: ``torch.stack([pma_g(X, mask) ...])`` (G, B,
    seeds, dim), evaluated together.

    Their seeds' key projections are folded into one (B·m, dim_k) × (dim_k, G·heads·seeds)
    product and their pooling is one batched product (through the queries, see the module
    docstring); their output layers are batched over the group.
    """
    block = pma.mab
    h = block.heads
    B, _, dim_k = X.shape
    G, _, s, dim = pma.seeds.shape  # (G, 1, seeds, dim)
    dh = dim // h
    q = grouped_linear(block.fc_q, pma.seeds[:, 0])  # (G, s, dim)
    w_k = block.fc_k.weight.view(G, h, dh, dim_k)
    w_v = block.fc_v.weight.view(G, h, dh, dim_k)
    q_in_keys = torch.einsum("gshe,ghek->ghsk", q.view(G, s, h, dh), w_k) * dh**-0.5
    scores = torch.matmul(X, q_in_keys.reshape(G * h * s, dim_k).t())  # (B, m, G·h·s)
    if mask is not None:
        scores = scores.masked_fill(~mask[:, :, None], float("-inf"))
    pooled = torch.matmul(torch.softmax(scores, dim=1).transpose(1, 2), X)  # (B, G·h·s, dim_k)
    a = torch.einsum("bghsk,ghek->gbshe", pooled.view(B, G, h, s, dim_k), w_v)
    a = a + block.fc_v.bias.view(G, 1, 1, h, dh)
    return _grouped_output_layers(block, q[:, None] + a.reshape(G, B, s, dim))


def grouped_sab(sab: SAB, X: Tensor, mask: Tensor | None = None) -> Tensor:
    """G SABs of equal shapes, stacked (:func:`stack_modules`), member g on its own set X[g]
    (X (G, B, n, dim)): ``torch.stack([sab_g(X[g], mask) ...])``, evaluated together, one
    batched product projecting every member's queries, keys and values."""
    block = sab.mab
    h = block.heads
    G, B, n, dim_in = X.shape
    dim = block.fc_o.in_features
    dh = dim // h
    weight = torch.cat([block.fc_q.weight, block.fc_k.weight, block.fc_v.weight], dim=1)
    bias = torch.cat([block.fc_q.bias, block.fc_k.bias, block.fc_v.bias], dim=1)
    qkv = torch.baddbmm(bias[:, None, :], X.reshape(G, B * n, dim_in), weight.transpose(1, 2))
    q, k, v = qkv.view(G, B, n, 3, h, dh).permute(3, 0, 1, 4, 2, 5).unbind(0)  # (G, B, h, n, dh)
    scores = torch.matmul(q, k.transpose(-1, -2)) * dh**-0.5
    if mask is not None:
        scores = scores.masked_fill(~mask[None, :, None, None, :], float("-inf"))
    a = torch.matmul(torch.softmax(scores, dim=-1), v).transpose(2, 3).reshape(G, B, n, dim)
    return _grouped_output_layers(block, qkv[..., :dim].view(G, B, n, dim) + a)
