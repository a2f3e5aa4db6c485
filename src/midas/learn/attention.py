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
grows with the queries' count instead of the keys'.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn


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

    def forward(self, Q: Tensor, K: Tensor, mask: Tensor | None = None) -> Tensor:
        B = K.shape[0]
        q = self.fc_q(Q)
        if self._through_queries(q.shape[1], K.shape[1], K.shape[2]):
            a = self._attention_through_queries(q, K, mask)
        else:
            a = self._attention(q if self.optimized else q.expand(B, -1, -1), K, mask)
        o = self.ln0(q + a)  # shared queries broadcast over the batch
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

    def __init__(self, dim_in: int, dim: int, heads: int, inducing: int, layer_norm: bool) -> None:
        super().__init__()
        self.inducing = nn.Parameter(torch.empty(1, inducing, dim))
        nn.init.xavier_uniform_(self.inducing)
        self.mab0 = MAB(dim, dim_in, dim, heads, layer_norm)
        self.mab1 = MAB(dim_in, dim, dim, heads, layer_norm)

    def forward(self, X: Tensor, mask: Tensor | None = None) -> Tensor:
        H = self.mab0(self.inducing, X, mask)
        out: Tensor = self.mab1(X, H)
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
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=attn_mask)
        out: Tensor = (q + a).transpose(1, 2).reshape(B, dim)
        return out


#: The query, key and value projections' weights and biases of a MAB, in that order.
_QKV_WEIGHT: tuple[Callable[[MAB], Tensor], ...] = (
    lambda mab: mab.fc_q.weight,
    lambda mab: mab.fc_k.weight,
    lambda mab: mab.fc_v.weight,
)
_QKV_BIAS: tuple[Callable[[MAB], Tensor], ...] = (
    lambda mab: mab.fc_q.bias,
    lambda mab: mab.fc_k.bias,
    lambda mab: mab.fc_v.bias,
)


def _stacked(mabs: Sequence[MAB], parameter: Callable[[MAB], Tensor]) -> Tensor:
    """One parameter of every MAB of a group, stacked along a new first (group) dimension."""
    return torch.stack([parameter(mab) for mab in mabs])


def grouped_linear(x: Tensor, layers: Sequence[nn.Linear]) -> Tensor:
    """Layer g (with bias) applied to x[g]: (G, R, in) → (G, R, out), one batched product."""
    weight = torch.stack([layer.weight for layer in layers])
    bias = torch.stack([layer.bias for layer in layers])
    return torch.baddbmm(bias[:, None, :], x, weight.transpose(1, 2))


def _grouped_layer_norm(x: Tensor, norms: Sequence[nn.Module]) -> Tensor:
    """LayerNorm g (or the identity) applied to x[g] (G, …, dim)."""
    layer_norms = [norm for norm in norms if isinstance(norm, nn.LayerNorm)]
    if not layer_norms:
        return x
    if len(layer_norms) != len(norms):
        raise ValueError("a group of MABs must all have LayerNorms or none")
    shape = (len(norms),) + (1,) * (x.dim() - 2) + (x.shape[-1],)
    weight = torch.stack([norm.weight for norm in layer_norms]).view(shape)
    bias = torch.stack([norm.bias for norm in layer_norms]).view(shape)
    normalized = F.layer_norm(x, x.shape[-1:], eps=layer_norms[0].eps)
    return torch.addcmul(bias, normalized, weight)


def _grouped_output(o: Tensor, mabs: Sequence[MAB]) -> Tensor:
    """The MABs' LN₁(H + relu(fc_o(H))), H = LN₀(o), with o = q + attention (G, B, n, dim)."""
    G, B, n, dim = o.shape
    H = _grouped_layer_norm(o, [mab.ln0 for mab in mabs])
    r = grouped_linear(H.reshape(G, B * n, dim), [mab.fc_o for mab in mabs])
    return _grouped_layer_norm(H + F.relu(r.view(G, B, n, dim)), [mab.ln1 for mab in mabs])


def _check_group(mabs: Sequence[MAB]) -> int:
    """The group's head count, after checking that its MABs have the same shapes."""
    shapes = {(m.heads, tuple(m.fc_q.weight.shape), tuple(m.fc_k.weight.shape)) for m in mabs}
    if len(shapes) != 1:
        raise ValueError(f"a group of MABs must share their shapes, got {sorted(shapes)}")
    return mabs[0].heads


def grouped_pma(pmas: Sequence[PMA], X: Tensor, mask: Tensor | None = None) -> Tensor:
    """``torch.stack([pma(X, mask) for pma in pmas])`` (G, B, seeds, dim), evaluated together.

    G PMAs of equal shapes pooling the same set, as the two Q-value heads of MIDAS do: their
    seeds' key projections are folded into one (B·m, dim_k) × (dim_k, G·heads·seeds) product and
    their pooling is one batched product (see the module docstring); their output layers are
    batched over the group. Fewer, larger operations: the same function as the separate PMAs.
    """
    mabs = [pma.mab for pma in pmas]
    h = _check_group(mabs)
    B, _, dim_k = X.shape
    G = len(pmas)
    seeds = torch.stack([pma.seeds[0] for pma in pmas])  # (G, s, dim)
    s, dim = seeds.shape[1:]
    dh = dim // h
    q = grouped_linear(seeds, [mab.fc_q for mab in mabs])
    w_k = _stacked(mabs, lambda mab: mab.fc_k.weight).view(G, h, dh, dim_k)
    w_v = _stacked(mabs, lambda mab: mab.fc_v.weight).view(G, h, dh, dim_k)
    b_v = _stacked(mabs, lambda mab: mab.fc_v.bias).view(G, 1, 1, h, dh)
    q_in_keys = torch.einsum("gshe,ghek->ghsk", q.view(G, s, h, dh), w_k) * dh**-0.5
    scores = torch.matmul(X, q_in_keys.reshape(G * h * s, dim_k).t())  # (B, m, G·h·s)
    if mask is not None:
        scores = scores.masked_fill(~mask[:, :, None], float("-inf"))
    pooled = torch.matmul(torch.softmax(scores, dim=1).transpose(1, 2), X)  # (B, G·h·s, dim_k)
    a = torch.einsum("bghsk,ghek->gbshe", pooled.view(B, G, h, s, dim_k), w_v) + b_v
    return _grouped_output(q[:, None] + a.reshape(G, B, s, dim), mabs)


def grouped_sab(sabs: Sequence[SAB], X: Tensor, mask: Tensor | None = None) -> Tensor:
    """``torch.stack([sab(X[g], mask) for g, sab in enumerate(sabs)])`` for X (G, B, n, dim),
    evaluated together: one batched product projects every group's queries, keys and values."""
    mabs = [sab.mab for sab in sabs]
    h = _check_group(mabs)
    G, B, n, dim_in = X.shape
    dim = mabs[0].fc_o.in_features
    dh = dim // h
    weight = torch.cat([_stacked(mabs, _QKV_WEIGHT[fc]) for fc in range(3)], 1)
    bias = torch.cat([_stacked(mabs, _QKV_BIAS[fc]) for fc in range(3)], 1)
    qkv = torch.baddbmm(bias[:, None, :], X.reshape(G, B * n, dim_in), weight.transpose(1, 2))
    q, k, v = qkv.view(G, B, n, 3, h, dh).permute(3, 0, 1, 4, 2, 5).unbind(0)  # (G, B, h, n, dh)
    scores = torch.matmul(q, k.transpose(-1, -2)) * dh**-0.5
    if mask is not None:
        scores = scores.masked_fill(~mask[None, :, None, None, :], float("-inf"))
    a = torch.matmul(torch.softmax(scores, dim=-1), v).transpose(2, 3).reshape(G, B, n, dim)
    return _grouped_output(qkv[..., :dim].view(G, B, n, dim) + a, mabs)


def use_plain_evaluation(module: nn.Module) -> None:
    """Make every :class:`MAB` inside ``module`` use the plain evaluation (benchmark baseline)."""
    for m in module.modules():
        if isinstance(m, MAB):
            m.optimized = False


def attention_reference(q: Tensor, k: Tensor, v: Tensor, mask: Tensor | None) -> Tensor:
    """softmax(q kᵀ/√d) v written out, for tests: q (…, n, d), k, v (…, m, d), mask (…, m)."""
    scores = q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1])
    if mask is not None:
        scores = scores.masked_fill(~mask[..., None, :], float("-inf"))
    out: Tensor = torch.softmax(scores, dim=-1) @ v
    return out
