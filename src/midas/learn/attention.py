"""Attention blocks with key-padding masks: MAB, SAB, ISAB, PMA (Set Transformer) and EgoAttention.

Definitions (Lee et al., 2019), with masks added:

- MAB(Q, K) = LN₁(H + relu(fc_o(H))), H = LN₀(q + Attention(q, k, v)), where q = fc_q(Q),
  k = fc_k(K), v = fc_v(K) are split into heads and Attention(q, k, v) = softmax(q kᵀ/√d_h) v
  over the keys that are present (d_h = dim / heads: the usual per-head scale; the reference
  implementation scales by √dim).
- SAB(X) = MAB(X, X); ISAB(X) = MAB(X, MAB(I, X)) with m learned inducing points I;
  PMA(X) = MAB(S, X) with k learned seeds S.

``mask`` is (B, N) bool, True where a row holds an element; masked rows are never attended to, so
their content cannot change any output. Callers guarantee at least one present row (the ego's).
Learned points and seeds are projected once per batch, not once per batch element.

Where the queries are few and the keys many (the set attending to an ISAB's 32 inducing points;
a PMA's two seeds), :class:`MAB` evaluates the same function in the cheaper order: with
k_j = W_k x_j + b_k, each head's score q·k_j = (W_kᵀ q)·x_j + q·b_k, whose last term is the same
for every key and cancels in the softmax; and with v_j = W_v x_j + b_v and weights a_j summing to
one, Σ a_j v_j = W_v (Σ a_j x_j) + b_v. The keys' projections are then never formed: the work
grows with the queries' count instead of the keys'. An ISAB's set attending to its inducing
points then computes its present rows only (``query_rows``); its absent rows come out as zeros.

Blocks of equal shapes that run side by side (MIDAS's two Q-value heads) can be held stacked
(:func:`stack_modules`) and evaluated together (:func:`grouped_pma`, :func:`grouped_sab`).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import TypeVar

import torch
import torch.nn.functional as F
from torch import Tensor, nn

_M = TypeVar("_M", bound=nn.Module)


class MAB(nn.Module):
    """Multihead attention block of queries ``Q`` (B|1, n, dim_q) over keys ``K`` (B, m, dim_k)."""

    #: Evaluate in the cheaper order with a CPU-friendly score layout. False: the plain evaluation
    #: (keys projected, ``scaled_dot_product_attention``), the same function, kept as the
    #: benchmark's baseline (see :func:`use_plain_evaluation`).
    optimized: bool = True

    def __init__(self, dim_q: int, dim_k: int, dim: int, heads: int, layer_norm: bool) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"dim {dim} must be divisible by heads {heads}")
        self.heads = heads
        self.fc_q = nn.Linear(dim_q, dim)
        self.fc_k = nn.Linear(dim_k, dim)
        self.fc_v = nn.Linear(dim_k, dim)
        self.fc_o = nn.Linear(dim, dim)
        self.ln0: nn.Module = nn.LayerNorm(dim) if layer_norm else nn.Identity()
        self.ln1: nn.Module = nn.LayerNorm(dim) if layer_norm else nn.Identity()

    def forward(
        self, Q: Tensor, K: Tensor, mask: Tensor | None = None, query_rows: Tensor | None = None
    ) -> Tensor:
        """``mask`` (B, m) marks the present keys. ``query_rows``, for queries that are a padded
        set (B, n, dim_q), holds the flat indices (into B·n) of the rows whose outputs matter
        (the present ones); where the queries are folded (:meth:`_through_queries`), only those
        rows are computed and the others' outputs are zeros. The plain evaluation ignores it."""
        B, n = K.shape[0], Q.shape[1]
        through_queries = self._through_queries(n, K.shape[1], K.shape[2])
        if query_rows is not None and through_queries:
            q = self.fc_q(Q.reshape(B * n, Q.shape[2]).index_select(0, query_rows))
            out = self._output(q + self._attention_of_rows(q, K, mask, query_rows, n))
            return out.new_zeros(B * n, out.shape[1]).index_copy(0, query_rows, out).view(B, n, -1)
        q = self.fc_q(Q)
        if through_queries:
            a = self._attention_through_queries(q, K, mask)
        else:
            a = self._attention(q if self.optimized else q.expand(B, -1, -1), K, mask)
        return self._output(q + a)  # shared queries broadcast over the batch

    def _output(self, o: Tensor) -> Tensor:
        """LN₁(H + relu(fc_o(H))), H = LN₀(o), for o = q + attention."""
        o = self.ln0(o)
        o = o + F.relu(self.fc_o(o))
        out: Tensor = self.ln1(o)
        return out

    def _through_queries(self, n: int, m: int, dim_k: int) -> bool:
        """Whether folding the key and value projections into the ``n`` queries costs fewer
        multiply-adds than projecting the ``m`` keys (see the module docstring); never in the
        plain evaluation."""
        if not self.optimized:
            return False
        dim = self.fc_o.in_features
        by_keys = 2 * m * dim * dim_k + 2 * n * m * dim
        by_queries = 2 * n * dim * dim_k + 2 * self.heads * n * m * dim_k
        return by_queries < by_keys

    def _attention(self, q: Tensor, K: Tensor, mask: Tensor | None) -> Tensor:
        """Heads' softmax(q kᵀ/√d_h) v, concatenated: (B, n, dim), keys projected first; ``q``
        may be shared by the batch (first dimension 1) except in the plain evaluation.

        The scores are laid out (B, heads, keys, queries) and normalised along the keys' axis:
        on CPUs, a softmax over a short last axis (a handful of agents) is several times slower.
        Shared queries meet all the batch's keys in one product per head, never copied B times.
        """
        B, m, _ = K.shape
        Bq, n, dim = q.shape
        h = self.heads
        dh = dim // h

        def split(x: Tensor) -> Tensor:
            return x.reshape(x.shape[0], x.shape[1], h, dh).transpose(1, 2)

        k, v = self.fc_k(K), self.fc_v(K)
        if not self.optimized:
            attn_mask = None if mask is None else mask[:, None, None, :]
            a = F.scaled_dot_product_attention(split(q), split(k), split(v), attn_mask=attn_mask)
            return a.transpose(1, 2).reshape(B, n, dim)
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

    def _attention_through_queries(self, q: Tensor, K: Tensor, mask: Tensor | None) -> Tensor:
        """The same as :meth:`_attention`, with W_k folded into the queries and W_v applied to
        the weighted keys; ``q`` may be shared by the batch (first dimension 1)."""
        B, m, dim_k = K.shape
        Bq, n, dim = q.shape
        h = self.heads
        dh = dim // h
        w_k = self.fc_k.weight.view(h, dh, dim_k)
        w_v = self.fc_v.weight.view(h, dh, dim_k)
        q_in_keys = torch.einsum("bnhe,hek->bhnk", q.view(Bq, n, h, dh), w_k) * dh**-0.5
        scores = torch.matmul(q_in_keys.reshape(Bq, h * n, dim_k), K.transpose(1, 2))
        if mask is not None:
            absent = ~mask[:, None, None, :]
            scores = scores.view(B, h, n, m).masked_fill(absent, float("-inf")).view(B, h * n, m)
        pooled = torch.matmul(torch.softmax(scores, dim=-1), K).view(B, h, n, dim_k)
        a = torch.einsum("bhnk,hek->bnhe", pooled, w_v) + self.fc_v.bias.view(h, dh)
        return a.reshape(B, n, dim)

    def _attention_of_rows(
        self, q: Tensor, K: Tensor, mask: Tensor | None, rows: Tensor, n: int
    ) -> Tensor:
        """:meth:`_attention_through_queries` for the query rows ``q`` (P, dim) that sit at the
        flat positions ``rows`` of a (B, n) query set: (P, dim). Only the batched products with
        each element's own keys see the padded layout; every row-wise step (folding W_k and
        W_v, and the caller's output layers) runs on the P rows alone."""
        B, _, dim_k = K.shape
        P, dim = q.shape
        h = self.heads
        dh = dim // h
        w_k = self.fc_k.weight.view(h, dh, dim_k)
        w_v = self.fc_v.weight.view(h, dh, dim_k)
        q_in_keys = torch.einsum("phe,hek->phk", q.view(P, h, dh), w_k) * dh**-0.5
        padded = q_in_keys.new_zeros(B * n, h, dim_k).index_copy(0, rows, q_in_keys)
        scores = torch.matmul(padded.view(B, n * h, dim_k), K.transpose(1, 2))  # (B, n·h, m)
        if mask is not None:
            scores = scores.masked_fill(~mask[:, None, :], float("-inf"))
        pooled = torch.matmul(torch.softmax(scores, dim=-1), K)  # (B, n·h, dim_k)
        pooled = pooled.view(B * n, h, dim_k).index_select(0, rows)
        a = torch.einsum("phk,hek->phe", pooled, w_v) + self.fc_v.bias.view(h, dh)
        return a.reshape(P, dim)


class SAB(nn.Module):
    """Set attention block: every element attends to every present element."""

    def __init__(self, dim_in: int, dim: int, heads: int, layer_norm: bool) -> None:
        super().__init__()
        self.mab = MAB(dim_in, dim_in, dim, heads, layer_norm)

    def forward(self, X: Tensor, mask: Tensor | None = None) -> Tensor:
        out: Tensor = self.mab(X, X, mask)
        return out


class ISAB(nn.Module):
    """Induced set attention block: ``m`` inducing points attend to the set, the set to them."""

    #: Evaluated under ``torch.func.vmap`` (:mod:`midas.learn.group`): every row is computed,
    #: since the count of present rows differs from member to member.
    vectorized: bool = False

    def __init__(self, dim_in: int, dim: int, heads: int, inducing: int, layer_norm: bool) -> None:
        super().__init__()
        self.inducing = nn.Parameter(torch.empty(1, inducing, dim))
        nn.init.xavier_uniform_(self.inducing)
        self.mab0 = MAB(dim, dim_in, dim, heads, layer_norm)
        self.mab1 = MAB(dim_in, dim, dim, heads, layer_norm)

    def forward(self, X: Tensor, mask: Tensor | None = None) -> Tensor:
        """(B, N, dim); rows absent in ``mask`` carry no information (zeros in the optimized
        evaluation on CPUs, which computes the set's present rows only: the ego sees a few
        agents, and a batch is padded to its largest count). Not on GPUs (padding is cheap
        there, the host's wait for the row count is not) nor under ``torch.compile`` (the row
        count would break the graph)."""
        H = self.mab0(self.inducing, X, mask)
        rows = None
        if (
            not self.vectorized
            and mask is not None
            and X.device.type == "cpu"
            and not torch.compiler.is_compiling()
        ):
            rows = mask.reshape(-1).nonzero().squeeze(1)
        out: Tensor = self.mab1(X, H, query_rows=rows)
        return out


class PMA(nn.Module):
    """Pooling by multihead attention: ``seeds`` learned queries attend to the present elements."""

    def __init__(self, dim: int, heads: int, seeds: int, layer_norm: bool) -> None:
        super().__init__()
        self.seeds = nn.Parameter(torch.empty(1, seeds, dim))
        nn.init.xavier_uniform_(self.seeds)
        self.mab = MAB(dim, dim, dim, heads, layer_norm)

    def forward(self, X: Tensor, mask: Tensor | None = None) -> Tensor:
        out: Tensor = self.mab(self.seeds, X, mask)
        return out


class EgoAttention(nn.Module):
    """The ego's embedding queries every present element (Leurent & Mercier, 2019).

    Bias-free projections; per head, out = q + softmax(q kᵀ/√d_h) v; heads concatenated.
    Input ``ego`` (B, dim), ``X`` (B, N, dim), ``mask`` (B, N); output (B, dim).
    """

    #: Evaluated under ``torch.func.vmap`` (:mod:`midas.learn.group`): the attention written
    #: out, since vmap has no batching rule for the fused ``scaled_dot_product_attention``.
    vectorized: bool = False

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"dim {dim} must be divisible by heads {heads}")
        self.heads = heads
        self.q = nn.Linear(dim, dim, bias=False)
        self.k = nn.Linear(dim, dim, bias=False)
        self.v = nn.Linear(dim, dim, bias=False)

    def forward(self, ego: Tensor, X: Tensor, mask: Tensor | None = None) -> Tensor:
        B, N, dim = X.shape
        h = self.heads
        dh = dim // h
        q = self.q(ego).reshape(B, 1, h, dh).transpose(1, 2)
        k = self.k(X).reshape(B, N, h, dh).transpose(1, 2)
        v = self.v(X).reshape(B, N, h, dh).transpose(1, 2)
        attn_mask = None if mask is None else mask[:, None, None, :]
        if self.vectorized:
            a = attention_reference(q, k, v, None if mask is None else mask[:, None, :])
        else:
            a = F.scaled_dot_product_attention(q, k, v, attn_mask=attn_mask)
        out: Tensor = (q + a).transpose(1, 2).reshape(B, dim)
        return out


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


def _grouped_output(mab: MAB, o: Tensor) -> Tensor:
    """A stacked MAB's LN₁(H + relu(fc_o(H))), H = LN₀(o), for o = q + attention (G, B, n, dim)."""
    G, B, n, dim = o.shape
    H = _grouped_layer_norm(mab.ln0, o)
    r = grouped_linear(mab.fc_o, H.reshape(G, B * n, dim)).view(G, B, n, dim)
    return _grouped_layer_norm(mab.ln1, H + F.relu(r))


def grouped_pma(pma: PMA, X: Tensor, mask: Tensor | None = None) -> Tensor:
    """G PMAs of equal shapes, stacked (:func:`stack_modules`), pooling the same set X (B, m,
    dim_k), as the two Q-value heads of MIDAS do: ``torch.stack([pma_g(X, mask) ...])`` (G, B,
    seeds, dim), evaluated together.

    Their seeds' key projections are folded into one (B·m, dim_k) × (dim_k, G·heads·seeds)
    product and their pooling is one batched product (see the module docstring); their output
    layers are batched over the group. Fewer, larger operations for the same function.
    """
    mab = pma.mab
    h = mab.heads
    B, _, dim_k = X.shape
    G, _, s, dim = pma.seeds.shape  # (G, 1, seeds, dim)
    dh = dim // h
    q = grouped_linear(mab.fc_q, pma.seeds[:, 0])  # (G, s, dim)
    w_k = mab.fc_k.weight.view(G, h, dh, dim_k)
    w_v = mab.fc_v.weight.view(G, h, dh, dim_k)
    q_in_keys = torch.einsum("gshe,ghek->ghsk", q.view(G, s, h, dh), w_k) * dh**-0.5
    scores = torch.matmul(X, q_in_keys.reshape(G * h * s, dim_k).t())  # (B, m, G·h·s)
    if mask is not None:
        scores = scores.masked_fill(~mask[:, :, None], float("-inf"))
    pooled = torch.matmul(torch.softmax(scores, dim=1).transpose(1, 2), X)  # (B, G·h·s, dim_k)
    a = torch.einsum("bghsk,ghek->gbshe", pooled.view(B, G, h, s, dim_k), w_v)
    a = a + mab.fc_v.bias.view(G, 1, 1, h, dh)
    return _grouped_output(mab, q[:, None] + a.reshape(G, B, s, dim))


def grouped_sab(sab: SAB, X: Tensor, mask: Tensor | None = None) -> Tensor:
    """G SABs of equal shapes, stacked (:func:`stack_modules`), member g on its own set X[g]
    (X (G, B, n, dim)): ``torch.stack([sab_g(X[g], mask) ...])``, evaluated together, one
    batched product projecting every member's queries, keys and values."""
    mab = sab.mab
    h = mab.heads
    G, B, n, dim_in = X.shape
    dim = mab.fc_o.in_features
    dh = dim // h
    weight = torch.cat([mab.fc_q.weight, mab.fc_k.weight, mab.fc_v.weight], dim=1)
    bias = torch.cat([mab.fc_q.bias, mab.fc_k.bias, mab.fc_v.bias], dim=1)
    qkv = torch.baddbmm(bias[:, None, :], X.reshape(G, B * n, dim_in), weight.transpose(1, 2))
    q, k, v = qkv.view(G, B, n, 3, h, dh).permute(3, 0, 1, 4, 2, 5).unbind(0)  # (G, B, h, n, dh)
    scores = torch.matmul(q, k.transpose(-1, -2)) * dh**-0.5
    if mask is not None:
        scores = scores.masked_fill(~mask[None, :, None, None, :], float("-inf"))
    a = torch.matmul(torch.softmax(scores, dim=-1), v).transpose(2, 3).reshape(G, B, n, dim)
    return _grouped_output(mab, qkv[..., :dim].view(G, B, n, dim) + a)


def use_plain_evaluation(module: nn.Module) -> None:
    """Make every :class:`MAB` inside ``module`` use the plain evaluation (benchmark baseline)."""
    for m in module.modules():
        if isinstance(m, MAB):
            m.optimized = False


def attention_reference(q: Tensor, k: Tensor, v: Tensor, mask: Tensor | None) -> Tensor:
    """softmax(q kᵀ/√d) v written out (the tests' reference; the vectorized
    :class:`EgoAttention`): q (…, n, d), k, v (…, m, d), mask (…, m)."""
    scores = q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1])
    if mask is not None:
        scores = scores.masked_fill(~mask[..., None, :], float("-inf"))
    out: Tensor = torch.softmax(scores, dim=-1) @ v
    return out
