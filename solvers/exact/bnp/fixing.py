"""Reduced-cost fixing of arcs at the root (Irnich, Desaulniers, Desrosiers & Hadjar 2010, here with completion
bounds in place of the labels).

At the duals ``pi >= 0``, ``sigma >= 0`` of a Lagrangian bound ``L = sum_i pi_i + sum_k sigma_k + sum_t m_t
max(0, ub_t)`` of the root (``ub_t`` bounding each type's best route prize ``sum_{i in c} (r_i - pi_i)``), a
solution ``S`` is worth at most ``L - max(0, ub_t) + p(c)`` for each of its routes ``c`` of type ``t`` (the other
routes of ``S`` are worth at most ``max(0, ub_t)`` each and the cuts' payments only lower a route's value). So
a route in a solution better than the incumbent's level ``z`` (by a reward unit at least with integer rewards)
has ``p(c) >= z + unit - L + max(0, ub_t)``, and an arc whose every route collects less,
:func:`~solvers.exact._pricing.bounds.arc_bounds` (the ng-path walk tables of the graph and of its reverse), is
in no such solution: the pricing of every node after the root leaves it out. The bounds are computed once, at
the root's duals; the threshold rises with the incumbent, so more arcs go as better solutions are found. The
tree's bound then holds for the solutions better than the incumbent, which is all a certificate needs (the
final bound is never below the incumbent).

Leaving arcs out breaks two rules of the metric pricing, which both assume that skipping a vertex never
lengthens a route: the skip dominance (off on a graph with fixed arcs) and the removal of the vertices of
non-positive prize, so the graph of a pricing call gets, for each fixed arc, the shortest detour through the
removed vertices alone (:func:`_through`): a route through them is then priced as the route without them,
whose length it keeps and whose prize it does not exceed.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .._skeleton import Incumbent
from .params import BnpParams
from .problem import _Type


class ArcFixing:
    """The reduced-cost fixing's part of :class:`~solvers.exact.bnp.core._BranchAndPrice`."""

    N: int
    T: int
    D: int
    types: list[_Type]
    r: np.ndarray
    unit: float
    scale: float
    dist: np.ndarray
    prm: BnpParams
    stats: dict[str, Any]
    _pricing_graph: Any
    arc_bound: list[np.ndarray | None]
    arc_need: list[float]
    fix_state: Incumbent | None
    _fixed_cache: dict[int, tuple[float, np.ndarray | None]]

    def fix_arcs(
        self, state: Incumbent, allowed: np.ndarray, lag: tuple[float, np.ndarray, list[float]] | None
    ) -> None:
        """Compute every arc's bound at the root's Lagrangian ``lag`` (``(L, pi, ubs)``, L unrounded) on the
        graphs of ``allowed``; from then on :meth:`fixed_arcs` says which arcs the incumbent's level fixes."""
        if lag is None or not self.prm.arc_fixing:
            return
        L, pi, ubs = lag
        if not math.isfinite(L) or not all(math.isfinite(u) for u in ubs):
            return
        from .._pricing.bounds import arc_bounds

        t0 = time.perf_counter()
        for t, ty in enumerate(self.types):
            nodes = np.flatnonzero(allowed[t])
            if nodes.size == 0:
                continue
            g = self._pricing_graph(t, nodes, set(), self.r - pi)
            A = arc_bounds(g.cs, g.cc, g.ce, g.prize, float(ty.relaxed), int(self.prm.qpath_buckets))
            if A is None:
                continue
            full = np.full((self.N + 1, self.N + 1), -np.inf)  # row N: from the start depot; column N: to the end
            at = np.append(nodes, self.N)
            full[np.ix_(at, at)] = A
            self.arc_bound[t] = full
            # a route of a better solution collects at least level + this (see the module docstring)
            self.arc_need[t] = self.unit - L + max(0.0, float(ubs[t])) - 1e-9 * self.scale * (self.N + 1)
        self.fix_state = state
        self.stats["time_fixing"] = time.perf_counter() - t0
        self.stats["arcs_fixed"] = sum(int(m.sum()) for t in range(self.T) if (m := self.fixed_arcs(t)) is not None)

    def fixed_arcs(self, t: int) -> np.ndarray | None:
        """``(N + 1, N + 1)`` bool: the arcs of type ``t`` that no solution better than the incumbent's level takes
        (row ``N``: from the start depot, column ``N``: to the end); None when none is fixed."""
        bound, state = self.arc_bound[t], self.fix_state
        if bound is None or state is None or not math.isfinite(state.level):
            return None
        level = state.level
        cached = self._fixed_cache.get(t)
        if cached is not None and cached[0] == level:
            return cached[1]
        mask = bound < level + self.arc_need[t]
        out = mask if mask.any() else None
        self._fixed_cache[t] = (level, out)
        return out

    def fixed_graph(self, t: int, nodes: np.ndarray, through: np.ndarray, forb: set) -> tuple | None:
        """``(cs, cc, ce)`` of type ``t``'s local graph on ``nodes`` without its fixed arcs, each with its shortest
        detour through the vertices of ``through`` left out of ``nodes`` (:func:`_through`), and without the arcs
        of ``forb`` (``-1``: the depot); None when no arc is fixed."""
        mask = self.fixed_arcs(t)
        if mask is None:
            return None
        ty = self.types[t]
        drop = np.setdiff1d(through, nodes)
        allv = np.concatenate([nodes, drop])
        m = len(allv)
        locs = allv + self.D
        M = np.full((m + 1, m + 1), np.inf)  # index m: the start depot as a row, the end depot as a column
        M[:m, :m] = self.dist[np.ix_(locs, locs)]
        np.fill_diagonal(M, np.inf)
        M[m, :m] = self.dist[ty.start, locs]
        M[:m, m] = self.dist[locs, ty.end]
        at = np.append(allv, self.N)
        M[mask[np.ix_(at, at)]] = np.inf
        if forb:
            pos = {int(i): k for k, i in enumerate(allv)}
            for a, b in forb:
                u = m if a == -1 else pos.get(a)
                v = m if b == -1 else pos.get(b)
                if u is not None and v is not None:
                    M[u, v] = np.inf
        n = len(nodes)
        _through(M, n, m)
        cc = M[:n, :n].copy()
        np.fill_diagonal(cc, np.inf)
        return M[m, :n].copy(), cc, M[:n, m].copy()


def _through(M: np.ndarray, n: int, m: int) -> None:
    """Shorten, in place, every entry of ``M`` (``(m + 1, m + 1)``, index ``m`` the depots) to its shortest path
    whose inner vertices are among ``n .. m - 1`` (Floyd-Warshall over those intermediates alone)."""
    for k in range(n, m):
        np.minimum(M, M[:, k : k + 1] + M[k : k + 1, :], out=M)
