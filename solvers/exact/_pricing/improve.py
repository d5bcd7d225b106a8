"""Heuristic pricing by local search: routes of the restricted master's LP solution, improved on the reduced
prizes of a pricing call's local :class:`~solvers.exact._pricing.search.Graph`.

Each seed route drops its vertices of non-positive prize, then takes, one at a time, the vertex outside it whose
prize per unit of added length is largest among those whose cheapest insertion still fits the budget, until
none fits. What comes out is a proposal: the caller keeps it only when it is elementary, its reduced cost is
positive and the checker's length fits the budget (a dropped vertex can make a non-metric route longer). It
never bounds anything: the exact pricing alone ends column generation. Where routes are long (TOP's sets with
large budgets), the restricted labelling of the heuristic pricing, cut off by its work limit, closes only short
routes, while the LP's own routes, filled up, give columns at once.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _length(cs, cc, ce, route, m):
    if m == 0:
        return 0.0
    L = cs[route[0]]
    for k in range(m - 1):
        L += cc[route[k], route[k + 1]]
    return L + ce[route[m - 1]]


@njit(cache=True, nogil=True)
def _fill(cs, cc, ce, prize, budget, route, m, inside):
    """Cheapest insertions into ``route[:m]`` (``inside`` marks its vertices), best prize per added length first,
    while one fits ``budget``; returns the new ``m``."""
    n = cs.shape[0]
    L = _length(cs, cc, ce, route, m)
    while True:
        best, bv, bp, bd = -1.0, -1, -1, 0.0
        for v in range(n):
            if inside[v] or not prize[v] > 0.0:
                continue
            for p in range(m + 1):
                a = cs[v] if p == 0 else cc[route[p - 1], v]
                b = ce[v] if p == m else cc[v, route[p]]
                if m == 0:
                    old = 0.0
                elif p == 0:
                    old = cs[route[0]]
                elif p == m:
                    old = ce[route[m - 1]]
                else:
                    old = cc[route[p - 1], route[p]]
                d = a + b - old
                if not L + d <= budget:
                    continue
                score = prize[v] / max(d, 1e-12)
                if score > best:
                    best, bv, bp, bd = score, v, p, d
        if bv < 0:
            return m
        for k in range(m, bp, -1):
            route[k] = route[k - 1]
        route[bp] = bv
        inside[bv] = True
        m += 1
        L += bd


@njit(cache=True, nogil=True)
def improve_routes(cs, cc, ce, prize, budget, seeds, thr):
    """The seeds (rows of local vertex indices padded with -1), each emptied of non-positive prizes and filled
    by :func:`_fill`; returns ``(routes (R, n) padded with -1, their prizes, count)`` of those whose prize exceeds
    ``thr`` (duplicates possible)."""
    n = cs.shape[0]
    R = seeds.shape[0]
    out = np.full((R, n), -1, dtype=np.int32)
    vals = np.empty(R)
    count = 0
    route = np.empty(n, dtype=np.int32)
    inside = np.zeros(n, dtype=np.bool_)
    for s in range(R):
        inside[:] = False
        m = 0
        for k in range(seeds.shape[1]):
            v = seeds[s, k]
            if v < 0:
                break
            if prize[v] > 0.0 and not inside[v]:
                route[m] = v
                inside[v] = True
                m += 1
        if not _length(cs, cc, ce, route, m) <= budget:
            continue  # dropping vertices lengthened it (no triangle inequality): leave it
        m = _fill(cs, cc, ce, prize, budget, route, m, inside)
        val = 0.0
        for k in range(m):
            val += prize[route[k]]
        if m > 0 and val > thr:
            out[count, :m] = route[:m]
            vals[count] = val
            count += 1
    return out, vals, count
