"""Stage I encoder: MLP projections (eq. 6-7) and L layers of node->node, node->agent and agent->agent
multi-head attention with contextual fusion (eq. 8-14).

Shapes: ``B`` instances, ``N`` (padded) nodes, ``M`` (padded) agents, ``d`` = ``embed_dim``.

Departures from the printed equations, each stated where it happens:

- Eq. (10) as printed normalises the raw dot products ``t = u / sum u``; that is not a distribution (the
  products can be negative or sum to zero). We use softmax attention, ``t = softmax_n(u)``, the
  standard reading.
- Eq. (12) gives no residual or normalisation for the node stream; we apply the agent stream's eq. (14)
  to the nodes too (``h <- FC_n(BN_n(MHA_nn(h) + h))``), otherwise L stacked node layers would be a pure
  attention chain.
- Batch normalisation is *masked*: statistics are computed over the valid (unpadded) entries only. Plain
  ``BatchNorm1d`` over a padded tensor would count the padding in the mean and variance, so an instance's
  embedding would depend on how much padding its batch needed (on which other instances it was batched with);
  with the masked norm, the values of padded entries cannot influence any valid output (tested), and in eval
  mode (running statistics) an instance's output is independent of its batch altogether.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class MaskedBatchNorm(nn.Module):
    """Batch normalisation over the valid entries of a padded ``(B, T, d)`` tensor.

    ``forward(x (B, T, d), mask (B, T) bool) -> (B, T, d)``; padded outputs are exactly 0.
    """

    def __init__(self, dim: int, momentum: float = 0.1, eps: float = 1e-5) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(dim))
        self.bias = nn.Parameter(torch.zeros(dim))
        self.register_buffer("running_mean", torch.zeros(dim))
        self.register_buffer("running_var", torch.ones(dim))
        self.momentum = momentum
        self.eps = eps

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        if self.training:
            sel = x[mask]  # (K, d)
            if sel.shape[0] >= 2:
                mean = sel.mean(dim=0)
                var = sel.var(dim=0, unbiased=False)
                with torch.no_grad():
                    k = sel.shape[0]
                    self.running_mean.mul_(1 - self.momentum).add_(self.momentum * mean)
                    self.running_var.mul_(1 - self.momentum).add_(self.momentum * var * k / (k - 1))
            else:
                mean, var = self.running_mean, self.running_var
        else:
            mean, var = self.running_mean, self.running_var
        y = (x - mean) / torch.sqrt(var + self.eps) * self.weight + self.bias
        return torch.where(mask[..., None], y, torch.zeros((), dtype=y.dtype, device=y.device))


class MultiHeadAttention(nn.Module):
    """Multi-head softmax attention (eq. 8-12 with softmax in eq. 10).

    ``forward(q (B, Tq, d), kv (B, Tk, d), key_mask (B, Tk) bool) -> (B, Tq, d)``: queries ``W_q q``, keys
    ``W_y kv``, values ``W_s kv``, scores scaled by ``1/sqrt(d_head)``, masked keys excluded, heads
    combined by ``W_a``. A query with no valid key gets 0.
    """

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"embed_dim ({dim}) must be divisible by heads ({heads})")
        self.heads = heads
        self.dh = dim // heads
        self.wq = nn.Linear(dim, dim, bias=False)
        self.wy = nn.Linear(dim, dim, bias=False)
        self.ws = nn.Linear(dim, dim, bias=False)
        self.wa = nn.Linear(dim, dim, bias=False)

    def forward(self, q: torch.Tensor, kv: torch.Tensor, key_mask: torch.Tensor) -> torch.Tensor:
        B, Tq, d = q.shape
        Tk = kv.shape[1]
        K, dh = self.heads, self.dh
        Q = self.wq(q).view(B, Tq, K, dh).transpose(1, 2)  # (B, K, Tq, dh)
        Y = self.wy(kv).view(B, Tk, K, dh).transpose(1, 2)  # (B, K, Tk, dh)
        S = self.ws(kv).view(B, Tk, K, dh).transpose(1, 2)
        if Tk > 0 and not torch.is_grad_enabled() and bool(key_mask.all()):
            # no padding (e.g. one instance at inference): the fused kernel, same softmax attention
            out = torch.nn.functional.scaled_dot_product_attention(Q, Y, S)
            return self.wa(out.transpose(1, 2).reshape(B, Tq, d))
        u = Q @ Y.transpose(-1, -2) / math.sqrt(dh)  # (B, K, Tq, Tk)
        u = u.masked_fill(~key_mask[:, None, None, :], float("-inf"))
        t = torch.softmax(u, dim=-1)
        t = torch.nan_to_num(t, nan=0.0)  # rows without any valid key
        out = (t @ S).transpose(1, 2).reshape(B, Tq, d)
        return self.wa(out)


def _fc(dim: int, hidden: int) -> nn.Module:
    if hidden <= 0:
        return nn.Linear(dim, dim)
    return nn.Sequential(nn.Linear(dim, hidden), nn.ReLU(), nn.Linear(hidden, dim))


class EncoderLayer(nn.Module):
    """One layer: ``(h (B, N, d), f (B, M, d), node_mask, agent_mask) -> (h', f')``.

    ``h' = FC_n(BN_n(MHA_nn(h, h) + h))``; ``f^s = MHA_na(f, h)``, ``f^a = MHA_aa(f, f)``,
    ``f_hat = W_na f^s + W_aa f^a`` (eq. 13), ``f' = FC_a(BN_a(f_hat + f))`` (eq. 14). Both streams read the
    previous layer's embeddings. ``ff_hidden = 0`` makes FC the single linear layer of eq. (14).
    """

    def __init__(self, dim: int, heads: int, ff_hidden: int = 0) -> None:
        super().__init__()
        self.nn_att = MultiHeadAttention(dim, heads)
        self.na_att = MultiHeadAttention(dim, heads)
        self.aa_att = MultiHeadAttention(dim, heads)
        self.w_na = nn.Linear(dim, dim, bias=False)
        self.w_aa = nn.Linear(dim, dim, bias=False)
        self.bn_n = MaskedBatchNorm(dim)
        self.bn_a = MaskedBatchNorm(dim)
        self.fc_n = _fc(dim, ff_hidden)
        self.fc_a = _fc(dim, ff_hidden)

    def forward(
        self, h: torch.Tensor, f: torch.Tensor, node_mask: torch.Tensor, agent_mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        h_new = self.fc_n(self.bn_n(self.nn_att(h, h, node_mask) + h, node_mask))
        f_s = self.na_att(f, h, node_mask)
        f_a = self.aa_att(f, f, agent_mask)
        f_hat = self.w_na(f_s) + self.w_aa(f_a)
        f_new = self.fc_a(self.bn_a(f_hat + f, agent_mask))
        zero = torch.zeros((), dtype=h.dtype, device=h.device)
        return torch.where(node_mask[..., None], h_new, zero), torch.where(agent_mask[..., None], f_new, zero)


class Encoder(nn.Module):
    """Stage I: ``(nodes (B, N, 3), agents (B, M, 7), node_mask, agent_mask) -> (h (B, N, d), f (B, M, d))``.

    ``h^(0) = W_i h + b_i`` (eq. 7), ``f^(0) = W_j f + b_j`` (eq. 6), then ``layers`` :class:`EncoderLayer`.
    Padded rows of the outputs are 0.
    """

    def __init__(
        self,
        node_dim: int,
        agent_dim: int,
        dim: int = 128,
        heads: int = 8,
        layers: int = 3,
        ff_hidden: int = 0,
    ) -> None:
        super().__init__()
        self.node_in = nn.Linear(node_dim, dim)
        self.agent_in = nn.Linear(agent_dim, dim)
        self.layers = nn.ModuleList(EncoderLayer(dim, heads, ff_hidden) for _ in range(layers))

    def forward(
        self, nodes: torch.Tensor, agents: torch.Tensor, node_mask: torch.Tensor, agent_mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        zero = torch.zeros((), dtype=nodes.dtype, device=nodes.device)
        h = torch.where(node_mask[..., None], self.node_in(nodes), zero)
        f = torch.where(agent_mask[..., None], self.agent_in(agents), zero)
        for layer in self.layers:
            h, f = layer(h, f, node_mask, agent_mask)
        return h, f
