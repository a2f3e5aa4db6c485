"""The four Q-networks of the paper (appendix C, table C.1), each with two Q-value heads.

Every network maps the padded observation ``obs`` (B, N, F) float32, its presence mask ``mask``
(B, N) bool (row 0, the ego, always present) and the ego's driver type ``beta`` (B,) float32 to
Q-values (B, 2, 2): [head, action], action 0 = stop, 1 = go. β is encoded separately and added
to the first row of the encoded observation (the ego's token; for the MLP, to its encoding).
Padded rows are masked out everywhere (the MLP sees them as the zeros they are), and every model
but the MLP is invariant to permutations of the non-ego rows.

How the attention blocks are evaluated is each network's one switch,
:attr:`QNetwork.evaluation_order` (:data:`~midas.learn.attention_fast.EvaluationOrder`): their
readable definition (:mod:`midas.learn.attention`) or the faster orders of the same function
(:mod:`midas.learn.attention_fast`, the default).
"""

from __future__ import annotations

import itertools

import torch
from torch import Tensor, nn
from torch.func import functional_call

from midas.errors import ConfigError
from midas.learn import attention_fast as fast
from midas.learn.attention import ISAB, PMA, SAB, EgoAttention
from midas.learn.attention_fast import EVALUATION_ORDERS, EvaluationOrder
from midas.names import HEAD_RULES, MODELS

NUM_ACTIONS = 2
NUM_HEADS = 2


def _mlp(*sizes: int) -> nn.Sequential:
    """Linear layers of the given sizes with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for k, (a, b) in enumerate(itertools.pairwise(sizes)):
        layers.append(nn.Linear(a, b))
        if k < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class QNetwork(nn.Module):
    """Base class: ``forward(obs, mask, beta) -> (B, 2 heads, 2 actions)``."""

    model_name: str = ""
    #: How the attention blocks are evaluated: ``"fast"`` (the default, in training and
    #: evaluation), ``"plain"`` (each block as written: the benchmark's baseline) or
    #: ``"vectorized"`` (the order ``torch.func.vmap`` batches); the same function whichever
    #: (:mod:`midas.learn.attention_fast`). Models without attention ignore it. Not saved in the
    #: state dict: set it on the network, or through :func:`make_network`.
    evaluation_order: EvaluationOrder = "fast"

    def forward(self, obs: Tensor, mask: Tensor, beta: Tensor) -> Tensor:
        raise NotImplementedError


def _add_beta_to_ego(tokens: Tensor, beta_embedding: Tensor) -> Tensor:
    """Add β's embedding (B, d) to row 0 of ``tokens`` (B, N, d), without touching the others."""
    ego = tokens[:, :1] + beta_embedding[:, None, :]
    return torch.cat([ego, tokens[:, 1:]], dim=1)


class MLPQNet(QNetwork):
    """[|o|, 128] ReLU [128, 128] on the flattened rows; β [1, 64] ReLU [64, 128]; heads
    [128, 128] ReLU [128, 2]."""

    model_name = "mlp"

    def __init__(self, num_rows: int, num_features: int) -> None:
        super().__init__()
        self.num_rows = num_rows
        self.encoder = _mlp(num_rows * num_features, 128, 128)
        self.beta_encoder = _mlp(1, 64, 128)
        self.heads = nn.ModuleList([_mlp(128, 128, NUM_ACTIONS) for _ in range(NUM_HEADS)])

    def forward(self, obs: Tensor, mask: Tensor, beta: Tensor) -> Tensor:
        B, N, F = obs.shape
        obs = obs * mask[..., None].to(obs.dtype)  # padded rows count as zeros, whatever they hold
        if self.num_rows > N:  # a batch padded only to its largest row count
            obs = torch.cat([obs, obs.new_zeros(B, self.num_rows - N, F)], dim=1)
        z = self.encoder(obs.reshape(B, -1)) + self.beta_encoder(beta.reshape(B, 1))
        return torch.stack([head(z) for head in self.heads], dim=1)


class DeepSetQNet(QNetwork):
    """Per-row [|oᵏ|, 64] ReLU [64, 64] ReLU [64, 128]; β [1, 64] ReLU [64, 128] added to the
    ego's row; intermediate [128, 128] ReLU [128, 128]; masked mean; heads [128, 128] ReLU [128, 2].
    (The original's two heads were one and the same; here they are two.)"""

    model_name = "deepset"

    def __init__(self, num_features: int) -> None:
        super().__init__()
        self.encoder = _mlp(num_features, 64, 64, 128)
        self.beta_encoder = _mlp(1, 64, 128)
        self.intermediate = _mlp(128, 128, 128)
        self.heads = nn.ModuleList([_mlp(128, 128, NUM_ACTIONS) for _ in range(NUM_HEADS)])

    def forward(self, obs: Tensor, mask: Tensor, beta: Tensor) -> Tensor:
        B = obs.shape[0]
        tokens = _add_beta_to_ego(self.encoder(obs), self.beta_encoder(beta.reshape(B, 1)))
        tokens = self.intermediate(tokens)
        weights = mask.to(tokens.dtype)[..., None]
        pooled = (tokens * weights).sum(dim=1) / weights.sum(dim=1)
        return torch.stack([head(pooled) for head in self.heads], dim=1)


class SocialAttentionQNet(QNetwork):
    """Per-row [|oᵏ|, 64] ReLU [64, 64] ReLU [64, 64]; β [1, 64] ReLU [64, 64] ReLU [64, 64] added
    to the ego's row; intermediate [64, 64] ReLU [64, 64]; EgoAttention(64, 2 heads) of the ego's
    row over all present rows; heads [64, 64] ReLU [64, 2]."""

    model_name = "social-attention"

    def __init__(self, num_features: int) -> None:
        super().__init__()
        self.encoder = _mlp(num_features, 64, 64, 64)
        self.beta_encoder = _mlp(1, 64, 64, 64)
        self.intermediate = _mlp(64, 64, 64)
        self.attention = EgoAttention(64, 2)
        self.heads = nn.ModuleList([_mlp(64, 64, NUM_ACTIONS) for _ in range(NUM_HEADS)])

    def forward(self, obs: Tensor, mask: Tensor, beta: Tensor) -> Tensor:
        B = obs.shape[0]
        tokens = _add_beta_to_ego(self.encoder(obs), self.beta_encoder(beta.reshape(B, 1)))
        tokens = self.intermediate(tokens)
        if self.evaluation_order == "vectorized":
            z = fast.ego_attention_written_out(self.attention, tokens[:, 0], tokens, mask)
        else:  # the fused kernel is the fast evaluation too
            z = self.attention(tokens[:, 0], tokens, mask)
        return torch.stack([head(z) for head in self.heads], dim=1)


class MidasHead(nn.Module):
    """PMA(128, 4 heads, 2 seeds, LN) → SAB(128, 4, LN) → SAB(128, 4, LN) → [128, 1]: one seed
    per action, so the output is the Q-value of each action (B, 2)."""

    def __init__(self, dim: int = 128, heads: int = 4) -> None:
        super().__init__()
        self.pool = PMA(dim, heads, NUM_ACTIONS, layer_norm=True)
        self.sab1 = SAB(dim, dim, heads, layer_norm=True)
        self.sab2 = SAB(dim, dim, heads, layer_norm=True)
        self.out = nn.Linear(dim, 1)

    def forward(self, tokens: Tensor, mask: Tensor) -> Tensor:
        seeds = self.sab2(self.sab1(self.pool(tokens, mask)))
        q: Tensor = self.out(seeds)[..., 0]
        return q


class MidasHeads(nn.Module):
    """The Q-value heads of MIDAS: ``forward(tokens, mask, order) -> (B, heads, 2)``.

    The heads' parameters are held stacked (``stacked``, a :class:`MidasHead` whose parameters
    have a leading head dimension; :func:`midas.learn.attention_fast.stack_modules`). In the
    ``"plain"`` evaluation order each head runs on its own, as written; otherwise their blocks
    are evaluated together (:func:`~midas.learn.attention_fast.grouped_pma`,
    :func:`~midas.learn.attention_fast.grouped_sab`: half the operations, the same values).
    Checkpoints with one entry per head (``heads.0.pool…``) load unchanged.
    """

    def __init__(self, count: int, dim: int, heads: int) -> None:
        super().__init__()
        self.count = count
        self.stacked: MidasHead = fast.stack_modules([MidasHead(dim, heads) for _ in range(count)])
        with torch.device("meta"):  # structure only: functional_call supplies the parameters
            template = MidasHead(dim, heads)
        self._template = [template]  # in a list: not a submodule, no parameters of its own
        self.register_load_state_dict_pre_hook(_stack_per_head_entries)  # type: ignore[no-untyped-call]

    def forward(self, tokens: Tensor, mask: Tensor, order: EvaluationOrder) -> Tensor:
        if order != "plain":
            return self._grouped(tokens, mask)
        # Slices detached without grad (a view of a parameter made under no_grad still says it
        # requires grad, which module hooks such as FlopCounterMode's trip over).
        grad = torch.is_grad_enabled()
        stacked = {n: p if grad else p.detach() for n, p in self.stacked.named_parameters()}
        per_head = [
            functional_call(
                self._template[0], {n: p[g] for n, p in stacked.items()}, (tokens, mask)
            )
            for g in range(self.count)
        ]
        return torch.stack(per_head, dim=1)

    def _grouped(self, tokens: Tensor, mask: Tensor) -> Tensor:
        """The heads' blocks evaluated together."""
        st = self.stacked
        x = fast.grouped_pma(st.pool, tokens, mask)
        x = fast.grouped_sab(st.sab1, x)
        x = fast.grouped_sab(st.sab2, x)
        G, B, seeds, dim = x.shape
        q = fast.grouped_linear(st.out, x.reshape(G, B * seeds, dim))
        return q.view(G, B, seeds).transpose(0, 1)


def _stack_per_head_entries(
    module: MidasHeads, state_dict: dict[str, Tensor], prefix: str, *_args: object
) -> None:
    """Load-state-dict hook: entries saved one per head (``{prefix}{g}.{name}``, before the
    heads were stacked) become the stacked entry ``{prefix}stacked.{name}``."""
    for name, _ in module.stacked.named_parameters():
        keys = [f"{prefix}{g}.{name}" for g in range(module.count)]
        if all(key in state_dict for key in keys):
            state_dict[f"{prefix}stacked.{name}"] = torch.stack([state_dict.pop(k) for k in keys])


class MidasQNet(QNetwork):
    """ISAB(|oᵏ|, 128, 4 heads, 32 inducing points, LN) → ISAB(128, 128, 4, 32, LN); β [1, 64]
    ReLU [64, 128] ReLU [128, 128] added to the ego's token; two :class:`MidasHead` heads."""

    model_name = "midas"

    def __init__(
        self, num_features: int, dim: int = 128, heads: int = 4, inducing: int = 32
    ) -> None:
        super().__init__()
        self.encoder1 = ISAB(num_features, dim, heads, inducing, layer_norm=True)
        self.encoder2 = ISAB(dim, dim, heads, inducing, layer_norm=True)
        self.beta_encoder = _mlp(1, 64, 128, dim)
        self.heads = MidasHeads(NUM_HEADS, dim, heads)

    def forward(self, obs: Tensor, mask: Tensor, beta: Tensor) -> Tensor:
        B = obs.shape[0]
        if self.evaluation_order == "plain":
            tokens = self.encoder2(self.encoder1(obs, mask), mask)
        else:
            every_row = self.evaluation_order == "vectorized"
            tokens = fast.isab(self.encoder1, obs, mask, every_row)
            tokens = fast.isab(self.encoder2, tokens, mask, every_row)
        tokens = _add_beta_to_ego(tokens, self.beta_encoder(beta.reshape(B, 1)))
        out: Tensor = self.heads(tokens, mask, self.evaluation_order)
        return out


def make_network(
    model: str, num_rows: int, num_features: int, evaluation_order: EvaluationOrder = "fast"
) -> QNetwork:
    """The network called ``model`` (one of :data:`MODELS`) for observations (N, F), its
    attention blocks evaluated in ``evaluation_order`` (:attr:`QNetwork.evaluation_order`)."""
    if evaluation_order not in EVALUATION_ORDERS:
        raise ConfigError(
            f"unknown evaluation order {evaluation_order!r}; choose one of: "
            f"{', '.join(EVALUATION_ORDERS)}"
        )
    network: QNetwork
    if model == "mlp":
        network = MLPQNet(num_rows, num_features)
    elif model == "deepset":
        network = DeepSetQNet(num_features)
    elif model == "social-attention":
        network = SocialAttentionQNet(num_features)
    elif model == "midas":
        network = MidasQNet(num_features)
    else:
        raise ConfigError(f"unknown model {model!r}; choose one of: {', '.join(MODELS)}")
    network.evaluation_order = evaluation_order
    return network


def greedy_actions(q: Tensor, rule: str = "mean") -> Tensor:
    """q (B, 2 heads, 2 actions) → (B,) int64: the action of the average of the two heads (the
    paper's eq. 7, ``rule`` ``mean``), or of their minimum per action (``min``:
    argmaxₐ minₕ Qₕ(s, a), a pessimistic choice where the heads disagree;
    :data:`midas.names.HEAD_RULES`)."""
    if rule == "mean":
        return q.mean(dim=1).argmax(dim=1)
    if rule == "min":
        return q.min(dim=1).values.argmax(dim=1)
    raise ConfigError(f"action_heads must be one of {', '.join(HEAD_RULES)}, got {rule!r}")
