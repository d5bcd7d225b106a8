"""Stage II: the node-to-agent assignment policy (eq. 15-17) on top of the Stage I encoder.

Shapes: ``B`` instances, ``N`` (padded) nodes, ``M`` (padded) agents, ``A = M`` (or ``M + 1`` with the
"leave unassigned" extension, whose extra column is the last one).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from mssbcr.exceptions import InvalidParameterError
from mssbcr.params import make_params

from .encoder import Encoder
from .features import AGENT_DIM, NODE_DIM, Batch


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of :class:`GripPolicy` (saved in every checkpoint).

    - ``embed_dim`` d, ``heads`` K, ``layers`` L of the encoder; ``ff_hidden``: 0 = the single linear FC of
      eq. (14) (faithful), > 0 = a two-layer ReLU MLP of that width (extension).
    - ``c1``: the tanh clipping constant C1 of eq. (16).
    - ``beta``: the potential scale of eq. (5), ``phi = beta * r``.
    - ``unassigned``: add a "leave unassigned" column to the softmax (extension; off = faithful).
    - ``edge_bias``: extension (off = faithful) -- add a learned function of the node-agent geometry inside
      the tanh of eq. (16): ``u_ij = C1 tanh(h_i . f_j + g(z_ij))`` with ``z_ij = [d(s_j, i) / B_j,
      d(i, e_j) / B_j, (d(s_j, i) + d(i, e_j)) / B_j, B_j]`` (normalised coordinates, ratios capped at 10,
      ``B_j`` floored at 0.01) and ``g`` a 4-32-1 ReLU MLP. The faithful head can only express proximity
      through dot products of embeddings; ``z`` gives it reachability under the budget directly.
    """

    embed_dim: int = 128
    heads: int = 8
    layers: int = 3
    ff_hidden: int = 0
    c1: float = 10.0
    beta: float = 1.0
    unassigned: bool = False
    edge_bias: bool = False

    def __post_init__(self) -> None:
        for name in ("embed_dim", "heads", "layers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InvalidParameterError(f"{name} must be an integer >= 1, got {v!r}")
        if self.embed_dim % self.heads:
            raise InvalidParameterError(f"embed_dim must be divisible by heads ({self.heads}), got {self.embed_dim}")
        if isinstance(self.ff_hidden, bool) or not isinstance(self.ff_hidden, int) or self.ff_hidden < 0:
            raise InvalidParameterError(f"ff_hidden must be an integer >= 0, got {self.ff_hidden!r}")
        for name in ("c1", "beta"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
                raise InvalidParameterError(f"{name} must be a number > 0, got {v!r}")
        for name in ("unassigned", "edge_bias"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidParameterError(f"{name} must be a bool, got {getattr(self, name)!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModelConfig:
        return make_params(cls, "grip", d, what="model config")


class GripPolicy(nn.Module):
    """Encoder + assignment head.

    ``forward(batch) -> log_probs (B, N, A)``: ``f = W_pa f^(L)``, ``h = W_pn h^(L)`` (eq. 15),
    ``u_ij = C1 tanh(h_i . f_j)`` (eq. 16), ``p_i = softmax_j(u_i)`` over the instance's real agents (eq. 17);
    padded agents get probability 0 (log -inf), padded node rows are all 0 (never used).
    With ``unassigned`` the last column is ``C1 tanh(h_i . f_null)`` for a learned vector ``f_null``.
    """

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = config or ModelConfig()
        c = self.config
        self.encoder = Encoder(NODE_DIM, AGENT_DIM, c.embed_dim, c.heads, c.layers, c.ff_hidden)
        self.w_pa = nn.Linear(c.embed_dim, c.embed_dim, bias=False)
        self.w_pn = nn.Linear(c.embed_dim, c.embed_dim, bias=False)
        if c.unassigned:
            self.f_null = nn.Parameter(torch.randn(c.embed_dim) / c.embed_dim**0.5)
        if c.edge_bias:
            self.g_edge = nn.Sequential(nn.Linear(4, 32), nn.ReLU(), nn.Linear(32, 1))

    def logits(self, batch: Batch) -> torch.Tensor:
        """``u (B, N, A)`` with ``-inf`` at padded agents (padded node rows: 0)."""
        h, f = self.encoder(batch.nodes, batch.agents, batch.node_mask, batch.agent_mask)
        hp = self.w_pn(h)  # (B, N, d)
        fp = self.w_pa(f)  # (B, M, d)
        score = hp @ fp.transpose(1, 2)  # (B, N, M)
        if self.config.edge_bias:
            score = score + self.g_edge(edge_features(batch))[..., 0]
        u = self.config.c1 * torch.tanh(score)
        u = u.masked_fill(~batch.agent_mask[:, None, :], float("-inf"))
        if self.config.unassigned:
            u0 = self.config.c1 * torch.tanh(hp @ self.f_null)  # (B, N)
            u = torch.cat([u, u0[..., None]], dim=-1)
        return torch.where(batch.node_mask[..., None], u, torch.zeros((), dtype=u.dtype))

    def forward(self, batch: Batch) -> torch.Tensor:
        return torch.log_softmax(self.logits(batch), dim=-1)


def edge_features(batch: Batch) -> torch.Tensor:
    """``z (B, N, M, 4)`` of the ``edge_bias`` extension from the normalised features of ``batch``."""
    xy = batch.nodes[..., :2]  # (B, N, 2)
    s = batch.agents[..., 2:4]  # (B, M, 2) start depot
    e = batch.agents[..., 4:6]  # end depot
    b = batch.agents[..., 6].clamp_min(0.01)[:, None, :]  # (B, 1, M)
    ds = torch.linalg.vector_norm(xy[:, :, None, :] - s[:, None, :, :], dim=-1)  # (B, N, M)
    de = torch.linalg.vector_norm(xy[:, :, None, :] - e[:, None, :, :], dim=-1)
    z = torch.stack([ds / b, de / b, (ds + de) / b], dim=-1).clamp_max(10.0)
    return torch.cat([z, b[..., None].expand((*z.shape[:-1], 1))], dim=-1)


def assignments_from(
    log_probs: torch.Tensor, batch: Batch, num_samples: int, greedy: bool, generator: torch.Generator | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Decode assignments.

    ``log_probs (B, N, A)`` -> ``(assign (B, S, N) int64, logp (B, S))``: ``S = num_samples`` draws per node
    (independent over nodes, eq. 22), or the argmax (``greedy``, then ``S = 1``). ``logp`` is the
    log-likelihood ``sum_i log p_{i, j_i}`` over real nodes. In ``assign`` the unassigned column (if any) is
    encoded as ``-1``; padded nodes are ``-1`` too.
    """
    B, N, A = log_probs.shape
    n_agents = batch.agent_mask.shape[1]
    if greedy:
        idx = log_probs.argmax(dim=-1)[:, None, :]  # (B, 1, N)
    else:
        probs = log_probs.exp().reshape(B * N, A)
        probs = torch.where(batch.node_mask.reshape(B * N, 1), probs, torch.full_like(probs, 1.0 / A))
        idx = torch.multinomial(probs, num_samples, replacement=True, generator=generator)  # (B*N, S)
        idx = idx.reshape(B, N, num_samples).transpose(1, 2)  # (B, S, N)
    lp = torch.gather(log_probs[:, None].expand(B, idx.shape[1], N, A), 3, idx[..., None])[..., 0]
    lp = torch.where(batch.node_mask[:, None, :], lp, torch.zeros((), dtype=lp.dtype))
    logp = lp.sum(dim=-1)
    assign = idx.clone()
    assign[assign >= n_agents] = -1
    assign = torch.where(batch.node_mask[:, None, :], assign, torch.full_like(assign, -1))
    return assign, logp
