"""Heuristic pricing by local search: routes of the restricted master's LP solution, improved on the reduced
prizes of a pricing call's local :class:`~solvers.exact._pricing.search.Graph`.

Each seed route drops its vertices of non-positive prize, then takes, one at a time, the vertex outside it whose
prize per unit of added length is largest among those whose cheapest insertion still fits the budget, until
none fits: the first proposal. With ``moves`` it is then searched on: 2-opt (a segment reversed where that
shortens the route, measured arc by arc, so asymmetric matrices are fine), the insertions again in the length
saved, and the best exchange of a vertex inside for one outside of larger prize that still fits, until none of
them helps (at most ``moves`` rounds): the second proposal. A proposal is only that: the caller keeps it only
when it is elementary, its reduced cost is positive and the checker's length fits the budget (a dropped vertex
can make a non-metric route longer). It never bounds anything: the exact pricing alone ends column generation.
Where routes are long (TOP's sets with large budgets), the restricted labelling of the heuristic pricing, cut
off by its work limit, closes only short routes, while the LP's own routes, filled up and searched on, give
columns at once, and they carry the column generation between exact calls that take seconds each.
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
                d = _insertion(cs, cc, ce, route, m, v, p)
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
def _gap(cs, cc, ce, route, m, p):
    """The cost of the arc into position ``p`` of ``route[:m]`` (``p == m``: the arc to the end depot)."""
    if m == 0:
        return 0.0
    if p == 0:
        return cs[route[0]]
    if p == m:
        return ce[route[m - 1]]
    return cc[route[p - 1], route[p]]


@njit(cache=True, nogil=True)
def _insertion(cs, cc, ce, route, m, v, p):
    """The length that inserting ``v`` at position ``p`` of ``route[:m]`` adds."""
    a = cs[v] if p == 0 else cc[route[p - 1], v]
    b = ce[v] if p == m else cc[v, route[p]]
    return a + b - _gap(cs, cc, ce, route, m, p)


@njit(cache=True, nogil=True)
def _two_opt(cs, cc, ce, route, m):
    """First-improvement 2-opt on ``route[:m]``: reverse ``route[i..j]`` while that shortens it (both directions of
    every arc measured, no symmetry assumed); returns the length saved."""
    saved = 0.0
    again = True
    while again:
        again = False
        for i in range(m - 1):
            into = _gap(cs, cc, ce, route, m, i)
            fwd, bwd = 0.0, 0.0
            for j in range(i + 1, m):
                fwd += cc[route[j - 1], route[j]]
                bwd += cc[route[j], route[j - 1]]
                old = into + fwd + _gap(cs, cc, ce, route, m, j + 1)
                head = cs[route[j]] if i == 0 else cc[route[i - 1], route[j]]
                tail = ce[route[i]] if j == m - 1 else cc[route[i], route[j + 1]]
                new = head + bwd + tail
                if new < old - 1e-9 * (1.0 + old):
                    lo, hi = i, j
                    while lo < hi:
                        route[lo], route[hi] = route[hi], route[lo]
                        lo += 1
                        hi -= 1
                    saved += old - new
                    again = True
                    break
            if again:
                break
    return saved


@njit(cache=True, nogil=True)
def _exchange(cs, cc, ce, prize, budget, route, m, inside, gaps, costs):
    """The best exchange of a vertex of ``route[:m]`` for one outside of larger prize, put at its cheapest position
    in the route without the first, that fits ``budget`` (largest prize gain first); whether one was made.
    ``gaps``/``costs``: scratch ``(n, 3)``, each outside vertex's three cheapest insertion gaps in the route (a gap
    next to the removed vertex is measured again across the arc that bridges it)."""
    n = cs.shape[0]
    L = _length(cs, cc, ce, route, m)
    for v in range(n):
        gaps[v, :] = -1
        costs[v, :] = np.inf
        if inside[v] or not prize[v] > 0.0:
            continue
        for p in range(m + 1):
            d = _insertion(cs, cc, ce, route, m, v, p)
            if d < costs[v, 2]:
                k = 2
                while k > 0 and d < costs[v, k - 1]:
                    costs[v, k], gaps[v, k] = costs[v, k - 1], gaps[v, k - 1]
                    k -= 1
                costs[v, k], gaps[v, k] = d, p
    best, bu, bv, bp = 1e-12 * (1.0 + np.abs(prize).max()), -1, -1, -1
    for pu in range(m):
        u = route[pu]
        if m == 1:
            bridge = 0.0
        elif pu == 0:
            bridge = cs[route[1]]
        elif pu == m - 1:
            bridge = ce[route[m - 2]]
        else:
            bridge = cc[route[pu - 1], route[pu + 1]]
        base = L - _gap(cs, cc, ce, route, m, pu) - _gap(cs, cc, ce, route, m, pu + 1) + bridge  # without u
        for v in range(n):
            if gaps[v, 0] < 0 or not prize[v] - prize[u] > best:
                continue
            # across the bridge (v where u was), else the cheapest gap away from u
            a = (cs[v] if pu == 0 else cc[route[pu - 1], v]) + (ce[v] if pu == m - 1 else cc[v, route[pu + 1]])
            d, at = a - bridge, pu
            for k in range(3):
                p = gaps[v, k]
                if p >= 0 and p != pu and p != pu + 1 and costs[v, k] < d:
                    d, at = costs[v, k], (p if p < pu else p - 1)
                    break
            if base + d <= budget:
                best, bu, bv, bp = prize[v] - prize[u], pu, v, at
    if bu < 0:
        return False
    inside[route[bu]] = False
    inside[bv] = True
    for q in range(bu, m - 1):
        route[q] = route[q + 1]
    for q in range(m - 1, bp, -1):
        route[q] = route[q - 1]
    route[bp] = bv
    return True


@njit(cache=True, nogil=True)
def improve_routes(cs, cc, ce, prize, budget, seeds, thr, moves=0):
    """The seeds (rows of local vertex indices padded with -1), each emptied of non-positive prizes and filled
    by :func:`_fill`, then (``moves > 0``) searched on by :func:`_two_opt`, :func:`_fill` and :func:`_exchange` for
    at most ``moves`` rounds; returns ``(routes (2R, n) padded with -1, their prizes, count)`` of the filled and the
    searched routes whose prize exceeds ``thr`` (duplicates possible)."""
    n = cs.shape[0]
    R = seeds.shape[0]
    out = np.full((2 * R, n), -1, dtype=np.int32)
    vals = np.empty(2 * R)
    count = 0
    route = np.empty(n, dtype=np.int32)
    gaps, costs = np.empty((n, 3), dtype=np.int64), np.empty((n, 3))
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
        count = _emit(out, vals, count, route, m, prize, thr)
        if moves <= 0 or m == 0:
            continue
        changed = False
        for _ in range(moves):
            step = _two_opt(cs, cc, ce, route, m) > 0.0
            m2 = _fill(cs, cc, ce, prize, budget, route, m, inside)
            step = step or m2 > m
            m = m2
            if _exchange(cs, cc, ce, prize, budget, route, m, inside, gaps, costs):
                step = True
            changed = changed or step
            if not step:
                break
        if changed:
            count = _emit(out, vals, count, route, m, prize, thr)
    return out, vals, count


@njit(cache=True, nogil=True)
def _emit(out, vals, count, route, m, prize, thr):
    """Enter ``route[:m]`` into ``out`` when its prize exceeds ``thr``; the new count."""
    val = 0.0
    for k in range(m):
        val += prize[route[k]]
    if m > 0 and val > thr:
        out[count, :m] = route[:m]
        vals[count] = val
        count += 1
    return count
