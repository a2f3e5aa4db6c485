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

This module is the definition: every block's ``forward`` evaluates its formula as written (keys
and values projected, heads attended to by :func:`torch.nn.functional.scaled_dot_product_attention`).
Cheaper orders of the same functions, and the order ``torch.func.vmap`` can batch, are in
:mod:`midas.learn.attention_fast`, which the networks choose by their one switch
(:attr:`midas.learn.networks.QNetwork.evaluation_order`); the tests check that they agree.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def _split_heads(x: Tensor, heads: int) -> Tensor:
    """(B, n, dim) → (B, heads, n, dim / heads): head h takes features [h·d_h, (h+1)·d_h)."""
    return x.reshape(x.shape[0], x.shape[1], heads, x.shape[2] // heads).transpose(1, 2)


def _merge_heads(x: Tensor) -> Tensor:
    """(B, heads, n, d_h) → (B, n, heads·d_h), the inverse of :func:`_split_heads`."""
    B, h, n, dh = x.shape
    return x.transpose(1, 2).reshape(B, n, h * dh)


def _key_padding(mask: Tensor | None) -> Tensor | None:
    """A (B, m) key mask as ``scaled_dot_product_attention``'s (B, 1 head, 1 query, m)."""
    return None if mask is None else mask[:, None, None, :]


class MAB(nn.Module):
    """Multihead attention block of queries ``Q`` (B|1, n, dim_q) over keys ``K`` (B, m, dim_k)."""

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
        """(B, n, dim); ``mask`` (B, m) marks the present keys. Queries shared by the batch
        (first dimension 1: learned points, seeds) are projected once."""
        B = K.shape[0]
        q = self.fc_q(Q)
        k, v = self.fc_k(K), self.fc_v(K)
        a = F.scaled_dot_product_attention(
            _split_heads(q.expand(B, -1, -1), self.heads),
            _split_heads(k, self.heads),
            _split_heads(v, self.heads),
            attn_mask=_key_padding(mask),
        )
        return self.output_layers(q + _merge_heads(a))  # shared queries broadcast over the batch

    def output_layers(self, o: Tensor) -> Tensor:
        """LN₁(H + relu(fc_o(H))), H = LN₀(o), for o = q + attention (…, dim)."""
        o = self.ln0(o)
        o = o + F.relu(self.fc_o(o))
        out: Tensor = self.ln1(o)
        return out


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
        """(B, N, dim); the outputs of rows absent in ``mask`` carry no information."""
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
        q, k, v = self.project(ego, X)
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=_key_padding(mask))
        return self.merge(q + a)

    def project(self, ego: Tensor, X: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The heads' query (B, heads, 1, d_h) of ``ego`` and keys and values (B, heads, N, d_h)
        of ``X``."""
        h = self.heads
        q = _split_heads(self.q(ego)[:, None, :], h)
        return q, _split_heads(self.k(X), h), _split_heads(self.v(X), h)

    @staticmethod
    def merge(out: Tensor) -> Tensor:
        """The heads' outputs (B, heads, 1, d_h) concatenated: (B, dim)."""
        return _merge_heads(out)[:, 0]


def attention_reference(q: Tensor, k: Tensor, v: Tensor, mask: Tensor | None) -> Tensor:
    """softmax(q kᵀ/√d) v written out (the tests' reference; the order ``torch.func.vmap``
    batches, :func:`midas.learn.attention_fast.ego_attention_written_out`): q (…, n, d),
    k, v (…, m, d), mask (…, m)."""
    scores = q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1])
    if mask is not None:
        scores = scores.masked_fill(~mask[..., None, :], float("-inf"))
    out: Tensor = torch.softmax(scores, dim=-1) @ v
    return out
