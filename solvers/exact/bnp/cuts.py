"""Subset-row cuts in the master of branch-and-price (Jepsen, Petersen, Spoorendonk & Pisinger 2008): the
rank-1 cuts with multiplier 1/2 on three nodes, with full memory.

For a node set ``S`` of three nodes, no two routes of an integral solution can both visit two of them (each
node is visited at most once in all), so ``sum_r floor(|r & S| / 2) lambda_r <= 1``, ``|r & S|`` counting a
cyclic ng-route's repeated visits (such a column is never in an integral solution, so the cut is valid
whatever its coefficient; the pricing counts the same way). The cuts are rows of the master after the node
and type rows, ``(-inf, 1]``; their duals ``sigma >= 0`` enter pricing (a route pays ``sigma`` at every
second visit to ``S``: :mod:`solvers.exact._pricing`) and the Lagrangian bound (``sum sigma``, each row's right
side being 1). Separation enumerates the triples of the nodes that fractional columns visit and keeps the most
violated, each node in at most :data:`PER_NODE` new cuts of a round.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

#: A triple is separated when its left side exceeds 1 by more than this.
MIN_VIOLATION = 0.05
#: At most this many new cuts of one round hold the same node (spreads a round's cuts over the graph).
PER_NODE = 3


@njit(cache=True, nogil=True)
def _violated(A, x, eps):
    """Every triple ``i < j < k`` of the columns of ``A`` (visits of each route to each node, ``(R, n)``) whose
    cut ``sum_r x_r floor((A_ri + A_rj + A_rk) / 2)`` exceeds ``1 + eps``: ``(triples (m, 3), left sides (m,))``."""
    R, n = A.shape
    cap = 1024
    out = np.empty((cap, 3), dtype=np.int64)
    val = np.empty(cap)
    m = 0
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                v = 0.0
                for r in range(R):
                    s = A[r, i] + A[r, j] + A[r, k]
                    if s >= 2:
                        v += x[r] * (s // 2)
                if v > 1.0 + eps:
                    if m == cap:
                        out = np.concatenate((out, np.empty((cap, 3), dtype=np.int64)))
                        val = np.concatenate((val, np.empty(cap)))
                        cap *= 2
                    out[m, 0], out[m, 1], out[m, 2], val[m] = i, j, k, v
                    m += 1
    return out[:m], val[:m]


def route_nodes(routes: list[tuple[int, ...]], lam: np.ndarray) -> float:
    """The mean number of visits of the fractional columns of ``lam`` (0 without any)."""
    frac = [c for c in np.flatnonzero((lam > 1e-9) & (lam < 1.0 - 1e-6)) if c < len(routes)]
    return float(np.mean([len(routes[c]) for c in frac])) if frac else 0.0


def coefficient(route: tuple[int, ...], S: tuple[int, ...], memory: frozenset[int] | None) -> int:
    """``route``'s coefficient in the cut on ``S`` with ``memory`` (None: full memory, ``floor(|route & S| / 2)``):
    walking the route, a vertex outside the memory resets the count of visits to ``S``, and every second visit
    of a count adds one (so never more than with full memory)."""
    if memory is None:
        return sum(1 for i in route if i in S) // 2
    coef = odd = 0
    for i in route:
        if i not in memory:
            odd = 0
        elif i in S:
            coef += odd
            odd ^= 1
    return coef


def memories(routes: list[tuple[int, ...]], lam: np.ndarray, sets: list[tuple[int, int, int]]) -> list[frozenset[int]]:
    """The limited memory of each cut on ``sets`` (Pecin, Pessoa, Poggi & Uchoa 2017): its three nodes and, on
    every route of the LP solution ``lam`` visiting the set twice or more, the nodes from its first visit to the
    set to its last, so that those routes keep their full-memory coefficient and the cut stays as violated."""
    support = [c for c in np.flatnonzero(lam > 1e-9) if c < len(routes)]
    out = []
    for S in sets:
        mem = set(S)
        for c in support:
            at = [p for p, i in enumerate(routes[c]) if i in S]
            if len(at) >= 2:
                mem.update(routes[c][at[0] : at[-1] + 1])
        out.append(frozenset(mem))
    return out


def separate(routes: list[tuple[int, ...]], lam: np.ndarray, known: set, limit: int) -> list[tuple[int, int, int]]:
    """Up to ``limit`` subset-row cuts the master LP's column values ``lam`` (over the pool's ``routes``) violate
    by more than :data:`MIN_VIOLATION`, most violated first, none in ``known``, each node in at most
    :data:`PER_NODE` of them."""
    support = [c for c in np.flatnonzero(lam > 1e-9) if c < len(routes)]
    frac = [c for c in support if lam[c] < 1.0 - 1e-6]
    nodes = sorted({i for c in frac for i in routes[c]})
    if len(nodes) < 3 or limit <= 0:
        return []
    local = {v: q for q, v in enumerate(nodes)}
    A = np.zeros((len(support), len(nodes)), dtype=np.int64)
    for row, c in enumerate(support):
        for i in routes[c]:
            q = local.get(i)
            if q is not None:
                A[row, q] += 1
    triples, vals = _violated(A, np.asarray(lam[support], dtype=np.float64), MIN_VIOLATION)
    out: list[tuple[int, int, int]] = []
    uses: dict[int, int] = {}
    for q in np.argsort(-vals, kind="stable"):
        S = tuple(nodes[int(v)] for v in triples[q])
        if S in known or any(uses.get(v, 0) >= PER_NODE for v in S):
            continue
        out.append(S)  # type: ignore[arg-type]
        for v in S:
            uses[v] = uses.get(v, 0) + 1
        if len(out) >= limit:
            break
    return out


class Cuts:
    """The cuts' part of :class:`~solvers.exact.bnp.core._BranchAndPrice`: the cut rows of the master, the
    coefficients of a route in them, and the cuts of one pricing call's local graph."""

    h: Any
    inf: float
    N: int
    T: int
    n_art: int
    stats: dict[str, Any]
    col_route: list[tuple[int, ...]]
    cuts: list[tuple[int, int, int]]
    cut_mem: list[frozenset[int] | None]
    node_cuts: dict[int, list[int]]

    def cut_coefficients(self, route: tuple[int, ...]) -> list[tuple[int, float]]:
        """``(cut, coefficient)`` of ``route`` in every cut where its coefficient is not 0."""
        if not self.cuts:
            return []
        count: dict[int, int] = {}
        for i in route:
            for k in self.node_cuts.get(i, ()):
                count[k] = count.get(k, 0) + 1
        out = []
        for k, c in sorted(count.items()):
            if c >= 2:
                a = c // 2 if self.cut_mem[k] is None else coefficient(route, self.cuts[k], self.cut_mem[k])
                if a:
                    out.append((k, float(a)))
        return out

    def add_cuts(self, sets: list[tuple[int, int, int]], mems: list[frozenset[int]] | None = None) -> None:
        """Add the cuts on ``sets`` (with the limited memories ``mems``; None: full memory) as rows of the master,
        with every pooled column's coefficient."""
        if not sets:
            return
        first = len(self.cuts)
        for q, S in enumerate(sets):
            self.cuts.append(S)
            self.cut_mem.append(None if mems is None else mems[q])
            for v in S:
                self.node_cuts.setdefault(v, []).append(first + q)
        starts, index, vals = [], [], []
        for q, S in enumerate(sets):
            starts.append(len(index))
            member = set(S)
            mem = None if mems is None else mems[q]
            for c, route in enumerate(self.col_route):
                k = sum(1 for i in route if i in member)
                if k >= 2:
                    a = coefficient(route, S, mem) if mem is not None else k // 2
                    if a:
                        index.append(self.n_art + c)
                        vals.append(float(a))
        k = len(sets)
        self.h.addRows(
            k,
            np.full(k, -self.inf),
            np.ones(k),
            len(index),
            np.asarray(starts, dtype=np.int32),
            np.asarray(index, dtype=np.int32),
            np.asarray(vals, dtype=np.float64),
        )
        self.stats["sr_cuts"] = len(self.cuts)

    def local_cuts(self, nodes: np.ndarray, sigma: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
        """The kernels' ``cuts`` argument on the local graph of ``nodes`` (global indices): the cuts of positive
        dual ``sigma`` holding one of them; None when there is none."""
        if sigma is None or not self.cuts:
            return None
        from .._pricing import cut_bits

        live = np.flatnonzero(sigma > 1e-12)
        if len(live) == 0:
            return None
        local = np.full(self.N, -1, dtype=np.int64)
        local[nodes] = np.arange(len(nodes))
        member = np.zeros((len(nodes), len(live)), dtype=bool)
        memory = np.ones((len(nodes), len(live)), dtype=bool)
        for q, k in enumerate(live):
            for v in self.cuts[int(k)]:
                if local[v] >= 0:
                    member[local[v], q] = True
            mem = self.cut_mem[int(k)]
            if mem is not None:
                memory[:, q] = [int(v) in mem for v in nodes]
        keep = member.any(axis=0)
        if not keep.any():
            return None
        return cut_bits(member[:, keep], sigma[live[keep]], memory[:, keep])

    def reset_cost(self, sigma: np.ndarray | None) -> np.ndarray | None:
        """Per node, the duals of the cuts of positive dual whose limited memory does not hold it: how much more a
        route may pay once the node is left out of it (it no longer resets those cuts' counts there); None when
        every such cut has full memory. A vertex of non-positive reduced prize may leave the metric pricing's
        graph only where its prize plus this is not positive."""
        if sigma is None or not self.cuts:
            return None
        out = np.zeros(self.N)
        for k in np.flatnonzero(sigma > 1e-12):
            mem = self.cut_mem[int(k)]
            if mem is not None:
                outside = np.ones(self.N, dtype=bool)
                outside[list(mem)] = False
                out[outside] += sigma[int(k)]
        return out if out.any() else None
