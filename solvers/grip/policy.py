"""Stage II: the node-to-agent assignment policy (eq. 15-17) on top of the Stage I encoder.

Shapes: ``B`` instances, ``N`` (padded) nodes, ``M`` (padded) agents, ``A = M`` (or ``M + 1`` with the
"leave unassigned" extension, whose extra column is the last one).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import torch
from torch import nn

from .encoder import Encoder
from .features import AGENT_DIM, NODE_DIM, Batch
from .model_config import ROUND_NODES, ModelConfig, default_rounds

__all__ = [
    "ROUND_NODES",
    "FeedbackHead",
    "Geometry",
    "GripPolicy",
    "ModelConfig",
    "assignments_from",
    "decode",
    "decode_rounds",
    "default_rounds",
    "edge_features",
    "reach_features",
]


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
        if c.feedback:
            self.feedback_head = FeedbackHead(c.embed_dim, c.c1)

    def logits(self, batch: Batch, committed: torch.Tensor | None = None) -> torch.Tensor:
        """``u (B, N, A)`` with ``-inf`` at padded agents (padded node rows: 0).

        ``committed (B, N)`` (feedback models only): the agent each node is committed to, ``-1`` for none;
        ``None`` = nothing committed (the first round)."""
        h, f = self.encoder(batch.nodes, batch.agents, batch.node_mask, batch.agent_mask)
        if self.config.feedback:
            geo = Geometry.of(batch)
            return self.head(batch, geo, h, f, committed)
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

    def forward(self, batch: Batch, committed: torch.Tensor | None = None) -> torch.Tensor:
        return torch.log_softmax(self.logits(batch, committed), dim=-1)

    def head(
        self,
        batch: Batch,
        geo: Geometry,
        h: torch.Tensor,
        f: torch.Tensor,
        committed: torch.Tensor | None,
        rows: torch.Tensor | None = None,
        proj: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """The feedback head's logits ``(B, N, M + 1)`` for encoder outputs ``h, f`` (feedback models).

        ``rows (B, K)``: score only these nodes (distinct indices per row), ``(B, K, M + 1)``; the commitments
        still count every node. ``proj``: ``(w_pn(h), w_pa(f))`` when the caller already has them (a decoding
        computes them once for all its rounds)."""
        if committed is None:
            committed = torch.full(batch.node_mask.shape, -1, dtype=torch.long, device=h.device)
        hp, fp = (self.w_pn(h), self.w_pa(f)) if proj is None else proj
        u = self.feedback_head(hp, fp, self.f_null, h, batch, geo, committed, rows)
        mask = batch.node_mask if rows is None else batch.node_mask.gather(1, rows)
        return torch.where(mask[..., None], u, torch.zeros((), dtype=u.dtype))


@dataclass(frozen=True, eq=False)
class Geometry:
    """Distances of a batch in its normalised coordinates: ``dnn (B, N, N)`` node-node, ``ds``/``de``
    ``(B, N, M)`` node to each agent's start / end depot, ``b (B, M)`` budgets (floored at 0.01), ``dse (B, M)``
    start to end depot. Padded nodes are at distance ``1e4`` from everything, and so is every node from itself."""

    dnn: torch.Tensor
    ds: torch.Tensor
    de: torch.Tensor
    b: torch.Tensor
    dse: torch.Tensor
    cache: dict = dataclasses.field(default_factory=dict)

    @classmethod
    def of(cls, batch: Batch) -> Geometry:
        xy = batch.nodes[..., :2]
        s, e = batch.agents[..., 2:4], batch.agents[..., 4:6]
        dnn = torch.cdist(xy, xy)
        pad = ~batch.node_mask
        eye = torch.eye(dnn.shape[1], dtype=torch.bool, device=dnn.device)[None]
        dnn = dnn.masked_fill(pad[:, None, :] | pad[:, :, None] | eye, 1e4)
        ds = torch.cdist(xy, s)
        de = torch.cdist(xy, e)
        b = batch.agents[..., 6].clamp_min(0.01)
        dse = torch.linalg.vector_norm(s - e, dim=-1)
        return cls(dnn, ds, de, b, dse)


#: Columns of ``z`` (see :class:`FeedbackHead`) that do not depend on the commitments, and those that do.
STATIC = [0, 1, 2, 6]
DYNAMIC = [3, 4, 5, 7]


class FeedbackHead(nn.Module):
    """The ``feedback`` extension's assignment head (see :class:`ModelConfig`).

    Given the committed agent per node ``c (B, N)`` (``-1`` = none), per agent ``j``: ``S_j`` the mean encoder
    embedding of its committed nodes, ``n_j`` their count, ``L_j`` an estimate of their tour length (the sum
    over them of the distance to the nearest other point of ``{committed nodes of j, s_j, e_j}``, plus
    ``d(s_j, e_j)`` when none); per pair ``(i, j)``: ``m_ij`` the distance from node ``i`` to the nearest of
    those points. Then ``f'_j = f_j + MLP([S_j, L_j / B_j, log(1 + n_j), [n_j > 0]])``,
    ``u_ij = C1 tanh(h_i . f'_j + g(z_ij))`` with ``z_ij = [d(s_j, i), d(i, e_j), d(s_j, i) + d(i, e_j), m_ij,
    L_j, L_j + 2 m_ij] / B_j`` (capped at 10) ``+ [B_j, log(1 + n_j)]``, and the "leave unassigned" column
    ``u_i0 = C1 tanh(h_i . f_null + g0([min_j m_ij / B_j, min_j (L_j + 2 m_ij) / B_j, phi_i]))``.
    """

    def __init__(self, dim: int, c1: float) -> None:
        super().__init__()
        self.c1 = c1
        self.agent_update = nn.Sequential(nn.Linear(dim + 3, dim), nn.ReLU(), nn.Linear(dim, dim))
        self.g = nn.Sequential(nn.Linear(8, 64), nn.ReLU(), nn.Linear(64, 1))
        self.g0 = nn.Sequential(nn.Linear(3, 32), nn.ReLU(), nn.Linear(32, 1))

    def _static_part(self, geo: Geometry, bb: torch.Tensor) -> torch.Tensor:
        """``W_static z_static + b`` of ``g``'s first layer: the commitment-free features, computed once per
        batch (cached on ``geo`` while the weights are not being trained)."""
        first = self.g[0]
        key = ("g_static", id(self))
        if not torch.is_grad_enabled() and key in geo.cache:
            return geo.cache[key]
        out = reach_features(geo.ds, geo.de, bb) @ first.weight[:, STATIC].T + first.bias
        if not torch.is_grad_enabled():
            geo.cache[key] = out
        return out

    def forward(
        self,
        hp: torch.Tensor,
        fp: torch.Tensor,
        f_null: torch.Tensor,
        h: torch.Tensor,
        batch: Batch,
        geo: Geometry,
        committed: torch.Tensor,
        rows: torch.Tensor | None = None,
    ) -> torch.Tensor:
        B, N, M = geo.ds.shape
        c = torch.where(batch.node_mask, committed, torch.full_like(committed, -1))
        onehot = torch.nn.functional.one_hot(c + 1, M + 1)[..., 1:].to(h.dtype)  # (B, N, M)
        count = onehot.sum(dim=1)  # (B, M)
        pooled = onehot.transpose(1, 2) @ h / count.clamp_min(1.0)[..., None]  # (B, M, d)
        big = torch.tensor(1e4, dtype=h.dtype, device=h.device)
        with torch.no_grad():  # geometry of the commitments: inputs, no parameters
            m, length = _commitment_geometry(geo, c, onehot, count)
        b = geo.b
        lr = (length / b).clamp_max(10.0)
        has = (count > 0).to(h.dtype)
        lc = torch.log1p(count)
        f2 = fp + self.agent_update(torch.cat([pooled, lr[..., None], lc[..., None], has[..., None]], dim=-1))
        bb = b[:, None, :]
        static = self._static_part(geo, bb)
        phi = batch.nodes[..., 2]
        if rows is not None:  # only these nodes are scored
            m, hp, static, phi = (_take_rows(t, rows) for t in (m, hp, static, phi))
            N = rows.shape[1]
        zm = (m / bb).clamp_max(10.0)
        zl = ((length[:, None, :] + 2 * m) / bb).clamp_max(10.0)
        dyn = torch.stack([zm, lr[:, None, :].expand(B, N, M), zl, lc[:, None, :].expand(B, N, M)], dim=-1)
        first, last = self.g[0], self.g[2]
        pre = static + dyn @ first.weight[:, DYNAMIC].T  # = first(z), z in the documented order
        score = hp @ f2.transpose(1, 2) + last(torch.relu(pre))[..., 0]
        u = self.c1 * torch.tanh(score)
        u = u.masked_fill(~batch.agent_mask[:, None, :], float("-inf"))
        amask = batch.agent_mask[:, None, :]
        z0 = torch.stack(
            [
                torch.where(amask, zm, big).amin(dim=-1),
                torch.where(amask, zl, big).amin(dim=-1),
                phi,
            ],
            dim=-1,
        ).clamp_max(10.0)
        u0 = self.c1 * torch.tanh(hp @ f_null + self.g0(z0)[..., 0])
        return torch.cat([u, u0[..., None]], dim=-1)


def _take_rows(x: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
    """``x[b, rows[b]]`` for ``x (B, N, ...)`` and ``rows (B, K)``: ``(B, K, ...)`` (one ``index_select`` of
    whole rows, much faster than ``gather`` on the wide ``(B, N, M, 64)`` tensors)."""
    B, N = x.shape[:2]
    flat = (rows + torch.arange(B, device=rows.device)[:, None] * N).reshape(-1)
    return x.reshape(B * N, *x.shape[2:]).index_select(0, flat).reshape(B, rows.shape[1], *x.shape[2:])


def _commitment_geometry(
    geo: Geometry, c: torch.Tensor, onehot: torch.Tensor, count: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(m (B, N, M), L (B, M))`` of :class:`FeedbackHead`, in one ``O(B N^2)`` pass (``dnn`` has ``1e4`` on
    its diagonal, so a committed node's own entry is its distance to the *other* points of its agent). The
    per-agent minima are kept on ``geo.cache``: when the previous call's commitments are a subset of ``c``
    (the rounds of one decoding), only the new commitments are folded in."""
    B, N, M = geo.ds.shape
    bins = torch.where(c >= 0, c, torch.full_like(c, M))  # uncommitted nodes into a dump bin
    prev = geo.cache.get("commitments")
    if prev is not None and prev[0].shape == c.shape and bool(((prev[0] < 0) | (prev[0] == c)).all()):
        # the previous call's commitments are a subset of these (a decoding adds commitments round by round):
        # fold in only the new ones, O(B N K) for K new nodes instead of O(B N^2)
        to_committed = prev[1].clone()
        fresh = torch.nonzero(((prev[0] < 0) & (c >= 0)).any(dim=0))[:, 0]
        if fresh.numel():
            sub_bins = torch.where(prev[0][:, fresh] < 0, bins[:, fresh], torch.full_like(bins[:, fresh], M))
            to_committed.scatter_reduce_(
                2,
                sub_bins[:, None, :].expand(B, N, fresh.numel()),
                geo.dnn[:, :, fresh],
                reduce="amin",
                include_self=True,
            )
    else:
        to_committed = torch.full((B, N, M + 1), 1e4, dtype=geo.dnn.dtype, device=c.device)
        to_committed.scatter_reduce_(2, bins[:, None, :].expand(B, N, N), geo.dnn, reduce="amin", include_self=True)
    geo.cache["commitments"] = (c.clone(), to_committed)
    m = torch.minimum(to_committed[..., :M], torch.minimum(geo.ds, geo.de))
    near = m.gather(2, c.clamp_min(0)[..., None])[..., 0]  # (B, N)
    length = (onehot * near[..., None]).sum(dim=1)  # (B, M)
    return m, torch.where(count > 0, length, geo.dse)


def decode(
    model: GripPolicy,
    batch: Batch,
    *,
    greedy: bool = True,
    num_samples: int = 1,
    generator: torch.Generator | None = None,
    rounds: int | None = None,
    deadline: float | None = None,
    unassigned_bias: float = 0.0,
) -> torch.Tensor:
    """Assignments ``(B, S, N)`` int64 (``-1`` = unassigned or padding) of ``model`` on ``batch``: the greedy
    decoding (``S = 1``) or ``num_samples`` samples. Independent per node (eq. 17, 22) for a faithful model; in
    ``rounds`` rounds for a ``feedback`` model (see :func:`decode_rounds`; default :func:`default_rounds` of the
    batch's padded size; ``unassigned_bias`` as there, feedback models only).

    ``deadline`` (a :func:`time.perf_counter` value; sampling of ``feedback`` models only, which costs a
    decoding per sample): the first chunk is one sample, and no later chunk starts that the slowest seconds per
    sample so far would take past it, so fewer than ``num_samples`` (maybe none) come back."""
    if not model.config.feedback:
        return assignments_from(model(batch), batch, num_samples, greedy, generator)[0]
    R = rounds or default_rounds(model.config.rounds, batch.node_mask.shape[1])
    if greedy:
        return decode_rounds(model, batch, R, True, 1, None, unassigned_bias=unassigned_bias)
    B, N = batch.node_mask.shape
    chunk = max(1, min(MAX_DECODE_CHUNK, MAX_DECODE_ENTRIES // max(1, B * N * N)))  # samples side by side
    parts = [torch.empty((B, 0, N), dtype=torch.long, device=batch.node_mask.device)]
    done = 0
    per_sample = 0.0  # seconds per sample so far (with a deadline: the first chunk is one sample)
    while done < num_samples:
        size = min(chunk, num_samples - done)
        if deadline is not None:
            left = deadline - time.perf_counter()
            if left <= 0.0:
                break
            size = 1 if done == 0 else min(size, int(left / max(per_sample, 1e-9)))
            if size < 1:
                break
        t = time.perf_counter()
        parts.append(decode_rounds(model, batch, R, False, size, generator, unassigned_bias=unassigned_bias))
        per_sample = max(per_sample, (time.perf_counter() - t) / size)
        done += size
    return torch.cat(parts, dim=1)


#: Sampled decodings of a ``feedback`` model run side by side up to this many node-node distances (2**22:
#: 16 samples at N = 500, 4 at N = 1000) and this many samples (the deadline is checked between chunks).
MAX_DECODE_ENTRIES = 2**22
MAX_DECODE_CHUNK = 32


def _biased(u: torch.Tensor, bias: float) -> torch.Tensor:
    """Logits ``u (..., M + 1)`` with ``bias`` added to the last ("leave unassigned") column."""
    if not bias:
        return u
    return torch.cat([u[..., :-1], u[..., -1:] + bias], dim=-1)


def _seed_twins(
    model: GripPolicy,
    batch: Batch,
    geo: Geometry,
    h: torch.Tensor,
    f: torch.Tensor,
    committed: torch.Tensor,
    unassigned_bias: float = 0.0,
) -> torch.Tensor:
    """Break the ties of identical agents (same depots and budget: every logit equal) before the rounds.

    For each agent ``j`` that has a twin, in index order: the head is re-run and ``j`` gets the free node it
    is most likely to take, unless "unassigned" is likelier for that node. Without this, round 1 would give all
    the twins' nodes to the first of them (the argmax of equal logits) and commit a scattered set; with a seed
    each twin has a place to grow from, chosen knowing the earlier seeds. ``M`` head calls at most, none when
    no two agents are alike (as in the training distribution)."""
    a = batch.agents[..., 2:]  # start, end, budget
    real = batch.agent_mask[:, :, None] & batch.agent_mask[:, None, :]
    same = (a[:, :, None, :] == a[:, None, :, :]).all(dim=-1) & real
    twin = same.sum(dim=2) > 1  # (B, M)
    if not bool(twin.any()):
        return committed
    M = a.shape[1]
    for j in range(M):
        rows = twin[:, j]
        if not bool(rows.any()):
            continue
        logp = torch.log_softmax(_biased(model.head(batch, geo, h, f, committed), unassigned_bias), dim=-1)
        free = batch.node_mask & (committed < 0) & (logp[..., j] >= logp[..., M])
        score = torch.where(free, logp[..., j], torch.full_like(logp[..., j], float("-inf")))
        best = score.argmax(dim=1)  # (B,)
        ok = rows & free.any(dim=1)
        idx = torch.arange(batch.node_mask.shape[0], device=h.device)[ok]
        committed[idx, best[ok]] = j
    return committed


def _encode_replicated(model: GripPolicy, batch: Batch, S: int) -> tuple[Batch, torch.Tensor, torch.Tensor]:
    """The encoder run once on ``batch``; ``(batch, node embeddings, agent embeddings)`` with every instance
    repeated ``S`` times in a row (``B * S`` rows, the samples of an instance side by side)."""
    rep = (lambda t: t.repeat_interleave(S, dim=0)) if S > 1 else (lambda t: t)
    h, f = model.encoder(batch.nodes, batch.agents, batch.node_mask, batch.agent_mask)
    big = Batch(
        rep(batch.nodes),
        rep(batch.node_mask),
        rep(batch.agents),
        rep(batch.agent_mask),
        tuple(sz for sz in batch.sizes for _ in range(S)),
    )
    return big, rep(h), rep(f)


def _round_logp(
    model: GripPolicy,
    big: Batch,
    geo: Geometry,
    h: torch.Tensor,
    f: torch.Tensor,
    committed: torch.Tensor,
    proj: tuple[torch.Tensor, torch.Tensor],
    free: torch.Tensor,
    K: int,
    unassigned_bias: float,
) -> torch.Tensor:
    """One round's log-probabilities ``(BS, N, M + 1)`` given ``committed``; with fewer than ``N`` free nodes per
    row (``K`` at most) the head scores the free ones only and the committed nodes' rows are 0 (ignored)."""
    nmask = big.node_mask
    M = big.agent_mask.shape[1]
    if K < nmask.shape[1]:  # score the free nodes only (first in each row; the rest are committed nodes, ignored)
        rows = free.to(torch.uint8).argsort(dim=1, descending=True, stable=True)[:, :K]
        sub = torch.log_softmax(_biased(model.head(big, geo, h, f, committed, rows, proj), unassigned_bias), -1)
        return torch.zeros((*nmask.shape, M + 1), dtype=sub.dtype, device=sub.device).scatter(
            1, rows[..., None].expand(*rows.shape, M + 1), sub
        )
    return torch.log_softmax(_biased(model.head(big, geo, h, f, committed, None, proj), unassigned_bias), -1)


def _choose(logp: torch.Tensor, nmask: torch.Tensor, greedy: bool, generator: torch.Generator | None) -> torch.Tensor:
    """Each node's choice ``(BS, N)``: the argmax of ``logp`` (greedy) or a draw from it (padding nodes: uniform)."""
    if greedy:
        return logp.argmax(dim=-1)
    M1 = logp.shape[-1]
    probs = torch.nan_to_num(logp.exp(), nan=0.0).reshape(-1, M1)
    probs = torch.where(nmask.reshape(-1, 1), probs, torch.full_like(probs, 1.0 / M1))
    return torch.multinomial(probs, 1, generator=generator).reshape(nmask.shape)


def decode_rounds(
    model: GripPolicy,
    batch: Batch,
    rounds: int,
    greedy: bool,
    num_samples: int,
    generator: torch.Generator | None,
    with_logp: bool = False,
    unassigned_bias: float = 0.0,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """Round-based decoding of a ``feedback`` model: ``(B, S, N)``.

    The encoder runs once. In round ``r`` of ``R`` the head scores every uncommitted node given the current
    commitments; each node's choice is its argmax (greedy) or a draw from its distribution; of the nodes whose
    choice is an agent, the ``ceil(k / (R - r + 1))`` most confident (largest probability of the choice) are
    committed, ``k`` being their number. In the last round every uncommitted node takes its choice (an agent
    or "unassigned"). Samples are decoded side by side as a batch of ``B * S``.

    ``unassigned_bias`` is added to the "leave unassigned" logit before every softmax (0: the trained policy;
    negative: fewer nodes left to Stage IV).

    ``with_logp``: also return ``(B, S)`` the log-likelihood of each decoding, the sum over nodes of the
    log-probability of the choice it was committed with in the round that committed it (a node left
    unassigned: its choice in the last round); the twins' seeds count 0. This is what round-based REINFORCE
    differentiates (the draws of nodes that a round does not commit are discarded, so they count nothing).
    """
    B, N = batch.node_mask.shape
    S = num_samples
    big, h, f = _encode_replicated(model, batch, S)
    geo = Geometry.of(big)
    M = batch.agent_mask.shape[1]
    nmask = big.node_mask
    committed = torch.full(nmask.shape, -1, dtype=torch.long, device=h.device)
    committed = _seed_twins(model, big, geo, h, f, committed, unassigned_bias)
    lp_sum = torch.zeros(nmask.shape[0], dtype=h.dtype, device=h.device)
    proj = (model.w_pn(h), model.w_pa(f))  # the same in every round
    N = nmask.shape[1]
    for r in range(rounds):
        free = nmask & (committed < 0)
        K = int(free.sum(dim=1).max())
        if K == 0:  # every node committed
            break
        logp = _round_logp(model, big, geo, h, f, committed, proj, free, K, unassigned_bias)
        choice = _choose(logp, nmask, greedy, generator)
        conf = logp.gather(2, choice[..., None])[..., 0]
        if r == rounds - 1:
            committed = torch.where(free & (choice < M), choice, committed)
            if with_logp:
                lp_sum = lp_sum + torch.where(free, conf, torch.zeros_like(conf)).sum(dim=1)
            break
        cand = free & (choice < M)
        k = cand.sum(dim=1)  # (BS,)
        take = torch.ceil(k.to(conf.dtype) / (rounds - r)).long()
        score = torch.where(cand, conf, torch.full_like(conf, float("-inf")))
        order = score.argsort(dim=1, descending=True)
        rank = torch.empty_like(order).scatter_(1, order, torch.arange(N, device=order.device).expand_as(order))
        pick = cand & (rank < take[:, None])
        committed = torch.where(pick, choice, committed)
        if with_logp:
            lp_sum = lp_sum + torch.where(pick, conf, torch.zeros_like(conf)).sum(dim=1)
    committed = torch.where(nmask, committed, torch.full_like(committed, -1)).reshape(B, S, N)
    return (committed, lp_sum.reshape(B, S)) if with_logp else committed


def edge_features(batch: Batch) -> torch.Tensor:
    """``z (B, N, M, 4)`` of the ``edge_bias`` extension from the normalised features of ``batch``."""
    xy = batch.nodes[..., :2]  # (B, N, 2)
    s = batch.agents[..., 2:4]  # (B, M, 2) start depot
    e = batch.agents[..., 4:6]  # end depot
    b = batch.agents[..., 6].clamp_min(0.01)[:, None, :]  # (B, 1, M)
    ds = torch.linalg.vector_norm(xy[:, :, None, :] - s[:, None, :, :], dim=-1)  # (B, N, M)
    de = torch.linalg.vector_norm(xy[:, :, None, :] - e[:, None, :, :], dim=-1)
    return reach_features(ds, de, b)


def reach_features(ds: torch.Tensor, de: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``[d(s_j, i), d(i, e_j), d(s_j, i) + d(i, e_j)] / B_j`` (capped at 10) and ``B_j``, ``(B, N, M, 4)``, from
    the node-depot distances ``(B, N, M)`` and the floored budgets ``b (B, 1, M)``: the ``edge_bias`` term's
    input and the commitment-free part of the ``feedback`` head's."""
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
