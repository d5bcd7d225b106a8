"""Route enumeration (Baldacci, Christofides & Mingozzi 2008): every elementary route of one agent type whose
reduced prize reaches a threshold, on the local :class:`~solvers.exact._pricing.search.Graph` of a pricing call.

The labelling is the exact one of :mod:`solvers.exact._pricing` with the ng-memory full (elementary) and
without dominance between different visited sets, so no route above the threshold is lost: labels grow one
vertex a level, and of two labels at the same vertex with the same visited set only the shorter is kept (every
completion of the longer one is a completion of the shorter, with the same prize). A label is dropped when its
completion bound (the knapsack and the q-path table of the pricing) cannot reach the threshold. The search
gives up (``complete`` False) when the labels or the routes would pass their limits, or when ``stop[0]`` is
set: then nothing may be concluded from what it returned.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .bounds import _QPATH_EPS, _knap, _ng_state
from .labels import _unreachable
from .search import _prologue

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
#: The memory of the enumeration's ng-path completion bound: each vertex's this many nearest (the pricing's
#: table has :data:`~solvers.exact._pricing.bounds.NG_WALK`; the table is built once a listing, and grows as
#: ``2 ** ENUM_WALK``).
ENUM_WALK = 6


@njit(cache=True, nogil=True)
def _slot(table, mask, x, V, lv, lV, W):
    """The slot of the label ``(x, V)`` in the open-addressing ``table`` of label indices (-1: empty): the one
    holding a label at ``x`` with visited set ``V``, or the empty slot where it goes."""
    h = np.uint64(x + 1) * _GOLDEN
    for w in range(W):
        h ^= V[w] + _GOLDEN + (h << np.uint64(6)) + (h >> np.uint64(2))
    m = np.int64(mask)
    s = np.int64(h & np.uint64(mask))
    while True:
        e = table[s]
        if e < 0:
            return s
        if lv[e] == x:
            same = True
            for w in range(W):
                if lV[e, w] != V[w]:
                    same = False
                    break
            if same:
                return s
        s = (s + np.int64(1)) & m


@njit(cache=True, nogil=True)
def _bound(g, pre, q0F, x, L1, P1, V, U, budget, n, thr):
    """An upper bound on the prize of any elementary completion of a label ``(x, L1, P1, V)`` (the pricing's
    knapsack and q-path bounds over the vertices it can still reach; ``U`` is scratch room of ``V``'s size). The
    q-path bound at ``V``'s own memory state is tried first: it is one table entry, and where it already falls
    below ``thr`` the unreachable scan and the knapsack are skipped (the state of ``V``'s superset ``U`` only
    lowers the entry)."""
    _pos, _ppos, weight, order, minout, minin_end, qF, qdelta, qK, qN = pre
    kq = -1
    if qdelta > 0.0:
        kq = min(qK, int(np.floor((budget - L1) / qdelta + _QPATH_EPS)))
        if kq >= 0:
            for q0 in (q0F[x, kq], qF[x, _ng_state(qN, x, V), kq]):  # (the first: without memory, a small table)
                q0 = max(q0, 0.0)
                b0 = P1 + q0 + 1e-11 * (abs(P1) + q0 + 1.0)
                if b0 < thr:
                    return b0
    U[:] = V
    _unreachable(U, x, L1, g.sp, g.tail, budget, n)
    rest = _knap(order, g.prize, weight, U, budget - L1 - 0.5 * (minout[x] + minin_end))
    if kq >= 0:  # (an elementary completion avoids every visited vertex: the memory is U's)
        rest = min(rest, max(qF[x, _ng_state(qN, x, U), kq], 0.0))
    return P1 + rest + 1e-11 * (abs(P1) + rest + 1.0)


@njit(cache=True, nogil=True)
def _successors(g):
    """Each vertex's successors by the shortest way on to the end through them, ``c(v, x) + tail(x)``, nearest
    first (row ``n``: from the start depot, by ``cs(x) + tail(x)``): a label's extensions are tried in this order
    and stop at the first that cannot end within the budget."""
    n = g.cs.shape[0]
    order = np.empty((n + 1, n), dtype=np.int64)
    for v in range(n + 1):
        far = (g.cs if v == n else g.cc[v]) + g.tail
        order[v] = np.argsort(far, kind="mergesort")
    return order


@njit(cache=True, nogil=True)
def _level(g, pre, q0F, budget, thr, lo, hi, count, lv, lL, lP, lpar, lV, stop, succ):
    """The labels one vertex longer than those in ``[lo, hi)`` (from the depot when ``hi == 0``; each label's
    extensions in the order ``succ`` of :func:`_successors`), stored from ``count`` on; returns the new count, or
    -1 when the store is full or ``stop`` is set."""
    n, W = g.cs.shape[0], lV.shape[1]
    one = np.uint64(1)
    cap = lv.shape[0]
    size = 1024
    while size < 8 * (hi - lo):
        size *= 2
    table = np.full(size, -1, dtype=np.int64)
    first = count
    V1 = np.empty(W, dtype=np.uint64)
    U = np.empty(W, dtype=np.uint64)
    for p in range(lo, max(hi, lo + 1)):
        if stop[0] != 0:
            return -1
        depot = hi == 0
        row = n if depot else lv[p]
        for k in range(n):
            x = succ[row, k]
            L1 = g.cs[x] if depot else lL[p] + g.cc[lv[p], x]
            if not L1 + g.tail[x] <= budget:
                if L1 + g.tail[x] > budget + 1e-9 * (abs(budget) + 1.0):
                    break  # (so are the rest, by more than float round-off: the order is by c(v, x) + tail(x))
                continue
            if not depot and (lV[p, x >> 6] >> np.uint64(x & 63)) & one:
                continue
            P1 = g.prize[x] if depot else lP[p] + g.prize[x]
            for w in range(W):  # (not ``0 if depot else lV[p, w]``: numba unifies int64 and uint64 to float64,
                V1[w] = lV[p, w]  # which loses the low bits of a set holding a vertex of index 53 or more)
            if depot:
                V1[:] = 0
            V1[x >> 6] |= one << np.uint64(x & 63)
            if _bound(g, pre, q0F, x, L1, P1, V1, U, budget, n, thr) < thr:
                continue
            s = _slot(table, size - 1, x, V1, lv, lV, W)
            e = table[s]
            if e >= 0:  # the same vertex and visited set: keep the shorter
                if L1 < lL[e]:
                    lL[e], lP[e], lpar[e] = L1, P1, -1 if depot else p
                continue
            if count >= cap:
                return -1
            lv[count], lL[count], lP[count], lpar[count] = x, L1, P1, -1 if depot else p
            lV[count, :] = V1
            table[s] = count
            count += 1
            if 4 * (count - first) > size:  # (a quarter full: twice the room, this level's labels entered again)
                size *= 2
                table = np.full(size, -1, dtype=np.int64)
                for e in range(first, count):
                    table[_slot(table, size - 1, lv[e], lV[e], lv, lV, W)] = e
    return count


@njit(cache=True, nogil=True)
def enumerate_routes(g, budget, thr, max_labels, max_routes, stop, qbuckets):
    """Every elementary route on ``g`` within ``budget`` with prize ``>= thr`` (see the module docstring).

    Returns ``(starts (R + 1,), vertices, prizes (R,), lengths (R,), complete, labels)``: route ``q`` is
    ``vertices[starts[q]:starts[q + 1]]`` in visiting order, its length summed from the start depot on."""
    n = g.cs.shape[0]
    W = max(1, (n + 63) // 64)
    every = np.full((n, W), ~np.uint64(0), dtype=np.uint64)  # elementary: every vertex's memory is every vertex
    pre = _prologue(g, n, W, budget, qbuckets, stop, every, ENUM_WALK)
    lv = np.empty(max_labels, dtype=np.int32)
    lL, lP = np.empty(max_labels), np.empty(max_labels)
    lpar = np.empty(max_labels, dtype=np.int64)
    lV = np.empty((max_labels, W), dtype=np.uint64)
    closed = np.empty(max_routes, dtype=np.int64)
    succ = _successors(g)
    q0F = np.ascontiguousarray(pre[6][:, 0, :])  # (the table's memoryless state: an L2-sized copy)
    nclosed, lo, hi, complete = 0, 0, 0, True
    while True:
        count = _level(g, pre, q0F, budget, thr, lo, hi, hi, lv, lL, lP, lpar, lV, stop, succ)
        if count < 0:
            complete = False
            break
        for e in range(hi, count):
            if lP[e] >= thr and lL[e] + g.ce[lv[e]] <= budget:
                if nclosed >= max_routes:
                    complete = False
                    break
                closed[nclosed] = e
                nclosed += 1
        if not complete or count == hi:
            break
        lo, hi = hi, count
    if not complete:
        return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0), False, hi
    starts, vertices, prizes = _routes(closed[:nclosed], lv, lP, lpar)
    lengths = np.empty(nclosed)
    for q in range(nclosed):
        lengths[q] = lL[closed[q]] + g.ce[lv[closed[q]]]
    return starts, vertices, prizes, lengths, True, hi


@njit(cache=True, nogil=True)
def _routes(closed, lv, lP, lpar):
    """The routes ending at the labels ``closed``, read back along the parents: ``(starts, vertices, prizes)``."""
    R = closed.shape[0]
    starts = np.zeros(R + 1, dtype=np.int64)
    for q in range(R):
        k, e = 0, closed[q]
        while e >= 0:
            k += 1
            e = lpar[e]
        starts[q + 1] = starts[q] + k
    vertices = np.empty(starts[R], dtype=np.int64)
    prizes = np.empty(R)
    for q in range(R):
        e, k = closed[q], starts[q + 1] - 1
        prizes[q] = lP[e]
        while e >= 0:
            vertices[k] = lv[e]
            k -= 1
            e = lpar[e]
    return starts, vertices, prizes
