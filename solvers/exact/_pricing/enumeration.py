"""Route enumeration (Baldacci, Christofides & Mingozzi 2008): every elementary route of one agent type whose
reduced prize reaches a threshold, on the local :class:`~solvers.exact._pricing.search.Graph` of a pricing call.

The labelling is the exact one of :mod:`solvers.exact._pricing` with the ng-memory full (elementary) and
without dominance between different visited sets, so no route above the threshold is lost: labels grow one
vertex a level, and of two labels at the same vertex with the same visited set only the shorter is kept (every
completion of the longer one is a completion of the shorter, with the same prize). A label is dropped when its
completion bound (the knapsack and the q-path table of the pricing) cannot reach the threshold. The search
gives up (``complete`` False) when the labels or the routes would pass their limits, or when ``stop[0]`` is
set: then nothing may be concluded from what it returned.

Since issue 25's stop 41 the listing is bidirectional (:func:`enumerate_routes`): labels only up to half the
budget, from the start depot forward and from the end depot backward, joined over the arc on which the forward
length passes half. On TOP p4.3.o's root (98 vertices, the anchor's cutoff) the one-way search stored 2.54
million labels for 42,283 sets; the two halves store 0.36 and 0.45 million.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .bounds import _QPATH_EPS, _knap, _ng_state
from .labels import _unreachable
from .search import _prologue, _reverse

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
#: The memory of the enumeration's ng-path completion bound: each vertex's this many nearest (the pricing's
#: table has :data:`~solvers.exact._pricing.bounds.NG_WALK`; the table is built once a listing, and grows as
#: ``2 ** ENUM_WALK``).
ENUM_WALK = 6
#: The backward labels at a vertex are joined in chunks of this many by prize, each chunk scanned by length
#: (:func:`_by_vertex`): a chunk whose best prize misses the threshold ends the scan, a pair too long ends
#: the chunk's.
JOIN_CHUNK = 32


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
def _level(g, pre, q0F, budget, half, thr, lo, hi, count, lv, lL, lP, lpar, lV, stop, succ):
    """The labels one vertex longer than those in ``[lo, hi)`` (from the depot when ``lo == hi``; each label's
    extensions in the order ``succ`` of :func:`_successors`) whose length is at most ``half``, stored from
    ``count`` on; returns the new count, or -1 when the store is full or ``stop`` is set."""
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
        depot = hi == lo
        row = n if depot else lv[p]
        for k in range(n):
            x = succ[row, k]
            L1 = g.cs[x] if depot else lL[p] + g.cc[lv[p], x]
            if not L1 + g.tail[x] <= budget:
                if L1 + g.tail[x] > budget + 1e-9 * (abs(budget) + 1.0):
                    break  # (so are the rest, by more than float round-off: the order is by c(v, x) + tail(x))
                continue
            if L1 > half or (not depot and (lV[p, x >> 6] >> np.uint64(x & 63)) & one):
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
def _labels(g, budget, half, thr, start, lv, lL, lP, lpar, lV, stop, qbuckets):
    """Every label of ``g`` (the whole search's, or the backward one's on the reversed graph) no longer than
    ``half``, level by level from ``start`` on in the stores: returns their end, or -1 when the store is full or
    ``stop`` is set."""
    n = g.cs.shape[0]
    W = lV.shape[1]
    every = np.full((n, W), ~np.uint64(0), dtype=np.uint64)  # elementary: every vertex's memory is every vertex
    pre = _prologue(g, n, W, budget, qbuckets, stop, every, ENUM_WALK)
    succ = _successors(g)
    q0F = np.ascontiguousarray(pre[6][:, 0, :])  # (the table's memoryless state: an L2-sized copy)
    lo = hi = start
    while True:
        count = _level(g, pre, q0F, budget, half, thr, lo, hi, hi, lv, lL, lP, lpar, lV, stop, succ)
        if count < 0 or count == hi:
            return count
        lo, hi = hi, count


@njit(cache=True, nogil=True)
def enumerate_routes(g, budget, thr, max_labels, max_routes, stop, qbuckets):
    """Every elementary route on ``g`` within ``budget`` with prize ``>= thr`` (see the module docstring), each
    visited set once, by its shortest route.

    Bidirectional: the labels of the forward search no longer than half the budget, those of the backward search
    (on the reversed graph) no longer than half too, and the routes joined over the arc on which the forward
    length passes half (:func:`_join`; a route that never passes it is closed by the forward search). Of the
    shortest route through a set, each part is a label or has one of the same vertex, set and length (a shorter
    part would give a shorter route), so that route is found.

    Returns ``(starts (R + 1,), vertices, prizes (R,), lengths (R,), complete, labels)``: route ``q`` is
    ``vertices[starts[q]:starts[q + 1]]`` in visiting order, its length summed from the start depot on."""
    n = g.cs.shape[0]
    W = max(1, (n + 63) // 64)
    lv = np.empty(max_labels, dtype=np.int32)
    lL, lP = np.empty(max_labels), np.empty(max_labels)
    lpar = np.empty(max_labels, dtype=np.int64)
    lV = np.empty((max_labels, W), dtype=np.uint64)
    half = 0.5 * budget
    nf = _labels(g, budget, half, thr, 0, lv, lL, lP, lpar, lV, stop, qbuckets)
    nb = -1
    if nf >= 0:  # (backward parts are shorter than half: the slack only absorbs the sums' round-off)
        back = half + 1e-9 * (abs(half) + 1.0)
        nb = _labels(_reverse(g), budget, back, thr, nf, lv, lL, lP, lpar, lV, stop, qbuckets)
    if nb < 0:
        return _given_up(max(nf, 0))
    return _join(g, budget, half, thr, nf, nb, lv, lL, lP, lpar, lV, max_routes, stop)


@njit(cache=True, nogil=True)
def _given_up(labels):
    """What :func:`enumerate_routes` returns when it gives up after ``labels`` labels."""
    return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0), False, labels


@njit(cache=True, nogil=True)
def _by_vertex(n, nf, nb, lv, lL, lP):
    """The backward labels ``[nf, nb)`` grouped by vertex, each group by prize (largest first) in chunks of
    :data:`JOIN_CHUNK`, each chunk by length (shortest first): ``(first (n + 1,), labels, chunks, top, low,
    short)``, vertex ``j``'s chunks ``first[j]`` to ``first[j + 1]``, chunk ``c``'s labels
    ``labels[chunks[c]:chunks[c + 1]]``, its largest and smallest prizes ``top[c]``, ``low[c]`` and its shortest
    length ``short[c]``."""
    count = np.zeros(n + 1, dtype=np.int64)
    for b in range(nf, nb):
        count[lv[b] + 1] += 1
    for j in range(n):
        count[j + 1] += count[j]
    scale = 1.0
    for b in range(nf, nb):
        scale = max(scale, 4.0 * (abs(lP[b]) + 1.0))
    keys = np.empty(nb - nf)
    for b in range(nf, nb):
        keys[b - nf] = lv[b] * scale - lP[b]
    labels = np.argsort(keys, kind="mergesort") + nf
    first = np.zeros(n + 1, dtype=np.int64)
    for j in range(n):
        first[j + 1] = first[j] + (count[j + 1] - count[j] + JOIN_CHUNK - 1) // JOIN_CHUNK
    C = first[n]
    chunks = np.empty(C + 1, dtype=np.int64)
    chunks[C] = nb - nf
    top, low, short = np.empty(C), np.empty(C), np.empty(C)
    for j in range(n):
        for c in range(first[j], first[j + 1]):
            a = count[j] + (c - first[j]) * JOIN_CHUNK
            e = min(a + JOIN_CHUNK, count[j + 1])
            chunks[c] = a
            top[c], low[c] = lP[labels[a]], lP[labels[e - 1]]
            part = labels[a:e].copy()
            labels[a:e] = part[np.argsort(lL[part], kind="mergesort")]
            short[c] = lL[labels[a]]
    return first, labels, chunks, top, low, short


@njit(cache=True, nogil=True)
def _join(g, budget, half, thr, nf, nb, lv, lL, lP, lpar, lV, max_routes, stop):
    """The routes of :func:`enumerate_routes` from its forward labels ``[0, nf)`` and backward ones ``[nf, nb)``:
    a forward label (or the start depot) at ``i``, an arc ``(i, j)`` past half the budget, a backward label at
    ``j`` with no common vertex, prizes summing to ``thr`` or more, lengths to the budget or less (the backward
    labels at ``j`` are scanned by length and the scan stops at the budget: on TOP that test is what rejects most
    pairs); each set once (:func:`_slot` on the set alone), by its shortest route. Gives up when the store is
    full or ``stop`` is set."""
    n, W = g.cs.shape[0], lV.shape[1]
    first, blabels, chunks, top, low, short = _by_vertex(n, nf, nb, lv, lL, lP)
    rf = np.empty(max_routes, dtype=np.int64)  # each route's forward label (-1: the depot) and backward (-1: none)
    rb = np.empty(max_routes, dtype=np.int64)
    rL, rP = np.empty(max_routes), np.empty(max_routes)
    rV = np.empty((max_routes, W), dtype=np.uint64)
    rv = np.zeros(max_routes, dtype=np.int32)  # (one key vertex for every route: sets alone are hashed)
    size = 1024
    table = np.full(size, -1, dtype=np.int64)
    V = np.empty(W, dtype=np.uint64)
    R = 0
    for f in range(-1, nf):
        if stop[0] != 0:
            return _given_up(nb)
        Lf, Pf = (0.0, 0.0) if f < 0 else (lL[f], lP[f])
        if f >= 0 and Pf >= thr and Lf + g.ce[lv[f]] <= budget:  # a route that never passes half
            V[:] = lV[f]
            R, size, table = _keep(f, -1, Lf + g.ce[lv[f]], Pf, V, rf, rb, rL, rP, rV, rv, R, size, table)
            if R < 0:
                return _given_up(nb)
        for j in range(n):
            c = g.cs[j] if f < 0 else g.cc[lv[f], j]
            if not Lf + c > half or not Lf + c + g.tail[j] <= budget:
                continue
            if f >= 0 and (lV[f, j >> 6] >> np.uint64(j & 63)) & np.uint64(1):
                continue
            for h in range(first[j], first[j + 1]):
                if Pf + top[h] < thr:
                    break  # (so are the later chunks: by prize)
                if not Lf + c + short[h] <= budget:
                    continue
                every = Pf + low[h] >= thr
                for k in range(chunks[h], chunks[h + 1]):
                    b = blabels[k]
                    total = Lf + c + lL[b]
                    if not total <= budget:
                        break  # (so are the rest of the chunk: by length)
                    if not every and Pf + lP[b] < thr:
                        continue
                    clash = False
                    for w in range(W):
                        V[w] = lV[b, w]
                        if f >= 0:
                            clash = clash or (V[w] & lV[f, w]) != 0
                            V[w] |= lV[f, w]
                    if clash:
                        continue
                    R, size, table = _keep(f, b, total, Pf + lP[b], V, rf, rb, rL, rP, rV, rv, R, size, table)
                    if R < 0:
                        return _given_up(nb)
    starts, vertices = _joined(R, rf, rb, lv, lpar)
    return starts, vertices, rP[:R].copy(), rL[:R].copy(), True, nb


@njit(cache=True, nogil=True)
def _keep(f, b, length, prize, V, rf, rb, rL, rP, rV, rv, R, size, table):
    """Route ``(f, b)`` with set ``V`` into the store, or in place of the stored route with that set if shorter:
    ``(R, size, table)`` (R -1: the store is full)."""
    W = V.shape[0]
    s = _slot(table, size - 1, 0, V, rv, rV, W)
    e = table[s]
    if e >= 0:
        if length < rL[e]:
            rf[e], rb[e], rL[e] = f, b, length
        return R, size, table
    if R >= rf.shape[0]:
        return -1, size, table
    rf[R], rb[R], rL[R], rP[R] = f, b, length, prize
    rV[R, :] = V
    table[s] = R
    R += 1
    if 4 * R > size:
        size *= 2
        table = np.full(size, -1, dtype=np.int64)
        for e in range(R):
            table[_slot(table, size - 1, 0, rV[e], rv, rV, W)] = e
    return R, size, table


@njit(cache=True, nogil=True)
def _joined(R, rf, rb, lv, lpar):
    """The vertices of the stored routes: the forward label's back along its parents, then the backward label's
    along its parents (toward the end depot): ``(starts, vertices)``."""
    starts = np.zeros(R + 1, dtype=np.int64)
    for q in range(R):
        k = 0
        for e0 in (rf[q], rb[q]):
            e = e0
            while e >= 0:
                k += 1
                e = lpar[e]
        starts[q + 1] = starts[q] + k
    vertices = np.empty(starts[R], dtype=np.int64)
    for q in range(R):
        e, k = rf[q], starts[q]
        while e >= 0:
            k += 1
            e = lpar[e]
        e, at = rf[q], k - 1
        while e >= 0:
            vertices[at] = lv[e]
            at -= 1
            e = lpar[e]
        e = rb[q]
        while e >= 0:
            vertices[k] = lv[e]
            k += 1
            e = lpar[e]
    return starts, vertices
