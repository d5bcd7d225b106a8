"""Completion bounds of the pricing labels: the fractional knapsack over the unreached prizes (with its
weights, :func:`_weights`) and the q-path table of 2-cycle-free walks to the end depot (:func:`_qpath_table`)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _knap(order, prize, weight, U, cap):
    """Fractional knapsack over positive-prize vertices (in ``order``: best ratio first) outside ``U``."""
    if cap < 0.0:
        return 0.0
    acc = 0.0
    for k in range(order.shape[0]):
        v = order[k]
        if (U[v >> 6] >> np.uint64(v & 63)) & np.uint64(1):
            continue
        w = weight[v]
        if w <= cap:
            acc += prize[v]
            cap -= w
        else:
            acc += prize[v] * (cap / w)
            break
    return acc


@njit(cache=True, nogil=True)
def _two_cheapest(first, first_at, costs):
    """``(cheapest, where, second cheapest)`` of ``first`` (at index ``first_at``) and ``costs[u]`` (at ``u``),
    taken in that order (ties keep the earlier one)."""
    c1 = first
    at = first_at
    c2 = np.inf
    for u in range(costs.shape[0]):
        c = costs[u]
        if c < c1:
            c2 = c1
            c1 = c
            at = u
        elif c < c2:
            c2 = c
    return c1, at, c2


@njit(cache=True, nogil=True)
def _weights(cs, cc, ce, prize):
    """Knapsack weights of the completion bound: ``w_v = min over predecessor p != successor s of
    (c(p, v) + c(v, s)) / 2`` (p may be the start depot, s the end depot: distinct vertices even at one
    location), a lower bound on the length a path's visit to ``v`` takes when each arc is split half to its
    tail and half to its head. Returns ``(weights, positive-prize vertices by ratio, min out-arc, min in-arc
    of the end depot)``."""
    n = cs.shape[0]
    weight = np.empty(n)
    minout = np.empty(n)
    for v in range(n):
        i1, i1a, i2 = _two_cheapest(cs[v], -1, cc[:, v])  # arcs into v: from the start depot or a vertex
        o1, o1a, o2 = _two_cheapest(ce[v], -2, cc[v])  # arcs out of v: to the end depot or a vertex
        minout[v] = o1
        if i1a != o1a:
            weight[v] = 0.5 * (i1 + o1)
        else:
            weight[v] = 0.5 * min(i1 + o2, i2 + o1)
    minin_end = np.inf
    for v in range(n):
        if ce[v] < minin_end:
            minin_end = ce[v]
    if not minin_end < np.inf:
        minin_end = 0.0
    ratio = np.empty(n)
    npos = 0
    for v in range(n):
        if prize[v] > 0.0 and weight[v] < np.inf:
            npos += 1
            ratio[v] = np.inf if weight[v] <= 0.0 else prize[v] / weight[v]
        else:
            ratio[v] = -1.0
    order = np.argsort(-ratio)[:npos]
    return weight, order, minout, minin_end


#: Length buckets of the q-path completion bound (:func:`_qpath_table`); 0 turns it off.
QPATH_BUCKETS = 256
#: The memory of the pricing's ng-path completion bound (:func:`_ngpath_table`): each vertex's this many nearest
#: ng-neighbours (the table grows as ``2 ** NG_WALK``).
NG_WALK = 3
#: Slack in the bucket arithmetic: arc weights are rounded down after subtracting it and a remaining length's
#: bucket rounded down after adding it, so float error in the divisions can only loosen the bound.
_QPATH_EPS = 1e-6


@njit(cache=True, nogil=True)
def _bucket_width(cc, budget, buckets):
    """The bucket width ``delta`` of the q-path and join tables: ``budget / buckets``, or the shortest arc when
    that is shorter, so that every arc weighs at least one bucket; -1 (the tables are off) when ``buckets <= 0``,
    there is no vertex or budget, or ``delta`` would fall below ``budget / (8 buckets)``."""
    n = cc.shape[0]
    if buckets <= 0 or n == 0 or not budget > 0.0:
        return -1.0
    shortest = np.inf
    for v in range(n):
        for w in range(n):
            if v != w and cc[v, w] < shortest:
                shortest = cc[v, w]
    delta = budget / buckets
    if shortest < delta:
        delta = shortest
    if not delta >= budget / (8.0 * buckets) or not delta > 0.0:
        return -1.0
    return delta


@njit(cache=True, nogil=True)
def _qpath_table(cc, ce, prize, budget, buckets, stop):
    """The q-path completion bound: ``F[v, k]``, an upper bound on the prize a walk from ``v`` to the end depot
    collects after ``v`` (vertices may repeat, but never ``u, w, u``: 2-cycle elimination) when its length is
    at most ``(k + eps) * delta``, and ``delta`` (``F`` is None-like and ``delta <= 0`` when the bound is off):
    :func:`_ngpath_table` without memory."""
    F, delta = _ngpath_table(cc, ce, prize, budget, buckets, stop, np.zeros((cc.shape[0], 0), dtype=np.int64))
    return F[:, 0, :], delta


@njit(cache=True, nogil=True)
def _ng_nearest(cc, ng, m):
    """For each vertex ``v`` its (at most) ``m`` nearest others by ``c(v, u) + c(u, v)`` within its ng-neighbourhood
    (bitsets ``ng``), -1 where there are fewer: the memory of :func:`_ngpath_table`, within every label's."""
    n = cc.shape[0]
    N = np.full((n, m), -1, dtype=np.int64)
    for v in range(n):
        d = np.full(n, np.inf)
        for u in range(n):
            if u != v and (ng[v, u >> 6] >> np.uint64(u & 63)) & np.uint64(1):
                d[u] = cc[v, u] + cc[u, v]
        o = np.argsort(d)
        for i in range(min(m, n)):
            if d[o[i]] < np.inf:
                N[v, i] = o[i]
    return N


@njit(cache=True, nogil=True)
def _ng_moves(N):
    """``T[v, s, x]``: the memory state at ``x`` after the move ``v -> x`` from state ``s`` at ``v`` (bit ``i`` of a
    state at ``v``: ``N[v, i]`` is remembered), -1 where the move is forbidden (``x`` is remembered, or ``x = v``)."""
    n, m = N.shape
    T = np.full((n, 1 << m, n), -1, dtype=np.int64)
    for v in range(n):
        for s in range(1 << m):
            for x in range(n):
                if x == v:
                    continue
                forbidden = False
                for i in range(m):
                    if (s >> i) & 1 and N[v, i] == x:
                        forbidden = True
                if forbidden:
                    continue
                s2 = 0
                for j in range(m):
                    y = N[x, j]
                    if y < 0:
                        continue
                    if y == v:
                        s2 |= 1 << j
                    else:
                        for i in range(m):
                            if (s >> i) & 1 and N[v, i] == y:
                                s2 |= 1 << j
                T[v, s, x] = s2
    return T


@njit(cache=True, nogil=True)
def _ng_state(N, x, U):
    """The memory state at ``x`` of a label whose set is ``U`` (bit ``i``: ``N[x, i]`` is in ``U``)."""
    s = 0
    for i in range(N.shape[1]):
        y = N[x, i]
        if y >= 0 and (U[y >> 6] >> np.uint64(y & 63)) & np.uint64(1):
            s |= 1 << i
    return s


@njit(cache=True, nogil=True)
def _ng_split(T):
    """For each vertex ``v`` of the moves ``T`` (:func:`_ng_moves`), the successors whose move is the same from
    every state (``free``, ``nfree[v]`` of them: their state after the move, or that it is forbidden, does not
    depend on what ``v`` remembers) and the others (``tied``): a table row scans the first once for all states."""
    n, S, _ = T.shape
    free = np.empty((n, n), dtype=np.int64)
    tied = np.empty((n, n), dtype=np.int64)
    nfree = np.zeros(n, dtype=np.int64)
    ntied = np.zeros(n, dtype=np.int64)
    for v in range(n):
        for u in range(n):
            same = T[v, 0, u] >= 0
            for st in range(1, S):
                if T[v, st, u] != T[v, 0, u]:
                    same = False
            if same:
                free[v, nfree[v]] = u
                nfree[v] += 1
            elif u != v:
                tied[v, ntied[v]] = u
                ntied[v] += 1
    return free, nfree, tied, ntied


@njit(cache=True, nogil=True)
def _top2(b1, at, b2, val, u):
    """The best value ``b1`` (at ``at``) and the best at another vertex ``b2``, after offering ``val`` at ``u``."""
    if val > b1:
        if at != u:
            b2 = b1
        return val, u, b2
    if val > b2 and u != at:
        b2 = val
    return b1, at, b2


@njit(cache=True, nogil=True)
def _arc_buckets(cc, ce, delta, big):
    """The arcs' weights in buckets of ``delta``, rounded down (``floor(c / delta - eps)``; at least 1 between
    vertices, ``big`` on the diagonal and removed arcs), and those of the arcs to the end (at least 0)."""
    n = cc.shape[0]
    W = np.empty((n, n), dtype=np.int64)
    for v in range(n):
        for w in range(n):
            c = cc[v, w]
            W[v, w] = big if v == w or not c < np.inf else max(1, int(np.floor(c / delta - _QPATH_EPS)))
    wE = np.empty(n, dtype=np.int64)
    for v in range(n):
        wE[v] = max(0, int(np.floor(ce[v] / delta - _QPATH_EPS))) if ce[v] < np.inf else big
    return W, wE


@njit(cache=True, nogil=True)
def _walk_row(F1, F1at, F2, v, k, base, W, T, split, prize):
    """Entries ``(v, s, k)`` of a walk table (:func:`_ngpath_table`, :func:`_join_table`) for every state ``s``:
    the best of ``base`` (the walk ends at ``v``: no first vertex) and of every move ``v -> u`` allowed from ``s``
    that fits ``k`` buckets, ``prize[u]`` plus the table at ``u`` not straight back to ``v``; ``F1at`` the best one's
    first vertex, ``F2`` the best with another. The moves no state changes (``split``: :func:`_ng_split`) are
    scanned once for all states."""
    free, nfree, tied, ntied = split
    neg = -np.inf
    i1, i1at, i2, i2at = neg, -1, neg, -1  # the best two free moves
    for q in range(nfree[v]):
        u = free[v, q]
        w = W[v, u]
        if w > k:
            continue
        s2, r = T[v, 0, u], k - w
        f = F1[u, s2, r] if F1at[u, s2, r] != v else F2[u, s2, r]  # from u, not straight back to v
        if f == neg:
            continue
        val = prize[u] + f
        if val > i1:
            i2, i2at, i1, i1at = i1, i1at, val, u
        elif val > i2:
            i2, i2at = val, u
    for s in range(T.shape[1]):
        b1, at, b2 = _top2(base, -2, neg, i1, i1at)
        b1, at, b2 = _top2(b1, at, b2, i2, i2at)
        for q in range(ntied[v]):
            u = tied[v, q]
            w = W[v, u]
            s2 = T[v, s, u]
            if w > k or s2 < 0:
                continue
            r = k - w
            f = F1[u, s2, r] if F1at[u, s2, r] != v else F2[u, s2, r]
            if f != neg:
                b1, at, b2 = _top2(b1, at, b2, prize[u] + f, u)
        F1[v, s, k], F1at[v, s, k], F2[v, s, k] = b1, at, b2


@njit(cache=True, nogil=True)
def _ngpath_table(cc, ce, prize, budget, buckets, stop, N):
    """The ng-path completion bound: ``F[v, s, k]``, an upper bound on the prize a walk from ``v`` to the end depot
    collects after ``v`` when its length is at most ``(k + eps) * delta`` and it starts with memory ``s`` (bits
    over ``N[v]``), and ``delta`` (``F`` is None-like and ``delta <= 0`` when the bound is off).

    The walks are ng-walks over the small neighbourhoods ``N`` (:func:`_ng_nearest`: a vertex's memory is within
    its ng-neighbourhood, so every ng-route's completion is such a walk, its memory within the label's), kept free
    of 2-cycles (``u, w, u``) besides: ``F`` keeps the best value and the best over a different first vertex
    (``F2``), the elimination of Christofides, Mingozzi & Toth (1981). With ``N`` of no column it is the q-path
    bound: walks without memory.

    Lengths are measured in buckets of ``delta = budget / buckets`` (:func:`_bucket_width`): an arc weighs
    ``floor(c / delta - eps)`` (at most its length in buckets), and a walk of length ``<= r`` weighs at most
    ``floor(r / delta + eps)`` buckets, so every walk that fits is counted: a relaxation. The bound needs every arc
    to weigh at least one bucket (a zero-weight cycle could be walked for ever). The table costs ``O(2^m K n^2)``
    for ``m`` columns of ``N`` (seconds at a few hundred vertices): once ``stop[0]`` is set it is abandoned and
    the bound is off (no pruning, still valid), so a pricing call asked to stop returns within milliseconds."""
    n = ce.shape[0]
    off = (np.zeros((1, 1, 1)), -1.0)
    delta = _bucket_width(cc, budget, buckets)
    if not delta > 0.0:
        return off
    K = int(budget / delta + _QPATH_EPS)  # every remaining length's bucket is <= K (see the docstring)
    if K > 8 * buckets:
        return off
    W, wE = _arc_buckets(cc, ce, delta, K + 1)
    T = _ng_moves(N)
    split = _ng_split(T)
    F = (np.full((n, T.shape[1], K + 1), -np.inf), np.full((n, T.shape[1], K + 1), -1, dtype=np.int64))
    F1, F1at, F2 = F[0], F[1], F[0].copy()
    for k in range(K + 1):
        if stop[0] != 0:
            return off
        for v in range(n):
            _walk_row(F1, F1at, F2, v, k, 0.0 if wE[v] <= k else -np.inf, W, T, split, prize)  # (0: end at v)
    return F1, delta


@njit(cache=True, nogil=True)
def _join_table(fv, fL, fP, fcount, gr, off, half, delta, stop, N):
    """The join completion bound of the backward labels: ``H[w, s, k]``, an upper bound on what a backward label at
    ``w`` with memory state ``s`` (over ``N[w]``, as :func:`_ngpath_table`) and length ``Lb`` with ``half - Lb <=
    (k + eps) * delta`` still collects (the prizes of the vertices its
    extensions add, then the prize of the forward label it is joined with), from the complete forward search's
    labels ``fv, fL, fP`` (their first ``fcount``; at most ``half_f``, so that ``off = budget - half`` bounds
    them) on ``gr``, the graph of the backward search; ``(H, last bucket)``; ``(zeros, -1)`` when ``delta <= 0``
    (no q-path buckets) or ``stop[0]`` is set.

    Every route through a backward label ``b`` (a suffix from ``w``) has a first arc ``(u, v)`` past the forward
    split (:func:`_bidir_pricing`): its prefix up to ``u`` is a forward label, and the route's part from ``v`` to
    ``w``, walked by ``b``'s extensions, has length at most ``half - Lb`` (the suffix from ``v`` is a backward
    label). ``H`` relaxes that part to a walk (as :func:`_qpath_table`) and the forward label to the best one at
    ``u`` of length at most what is left: ``J[x, k]``, the best forward prize at a vertex ``u`` with an arc to
    ``x`` (or 0 from the depot), of length at most ``off + (k + 1) delta - c(u, x)``, then ``H[w, k] = max(J[w,
    k], max_x prize[x] + H[x, k - w(w, x)])`` with arc weights rounded down in buckets, the walk kept free of
    2-cycles and an ng-walk over ``N`` as in :func:`_ngpath_table`. Cut duals and the halves'
    overlap are left out (both only lower a join), and a forward label pruned by its bound was at most the
    threshold then, so the table bounds every join a backward label's extensions can make; dominated forward
    labels are counted beside their dominators (no shorter, no better). ``O(2^m K n^2)`` for ``K`` buckets."""
    n = gr.cs.shape[0]
    off_tab = (np.zeros((1, 1, 1)), -1)
    if not delta > 0.0 or n == 0:
        return off_tab
    K = int(half / delta + _QPATH_EPS)
    Kf = int((off + half) / delta + _QPATH_EPS) + 1  # every forward label's bucket floor(L / delta - eps) <= Kf
    neg = -np.inf
    Fb = np.full((n, Kf + 1), neg)
    for c in range(fcount):
        j = min(Kf, max(0, int(np.floor(fL[c] / delta - _QPATH_EPS))))
        u = fv[c]
        if fP[c] > Fb[u, j]:
            Fb[u, j] = fP[c]
    for u in range(n):  # best forward prize of length in bucket <= j
        for j in range(1, Kf + 1):
            if Fb[u, j - 1] > Fb[u, j]:
                Fb[u, j] = Fb[u, j - 1]
    cc, ce, prize = gr.cc, gr.ce, gr.prize
    Wa, _ = _arc_buckets(cc, ce, delta, K + 1)
    T = _ng_moves(N)
    split = _ng_split(T)
    H, Hat = np.full((n, T.shape[1], K + 1), neg), np.full((n, T.shape[1], K + 1), -1, dtype=np.int64)
    H2 = H.copy()
    for k in range(K + 1):
        if stop[0] != 0:
            return off_tab
        room = off + (k + 1) * delta  # the most a forward label plus its arc may take
        for w in range(n):
            j0 = 0.0 if ce[w] <= room else neg  # from the depot: the backward label closes the route
            for u in range(n):
                c = cc[w, u]  # (the backward graph's arc w -> u is the route's arc u -> w)
                if not c < np.inf or c > room:
                    continue
                f = Fb[u, min(int(np.floor((room - c) / delta + _QPATH_EPS)), Kf)]
                if f > j0:
                    j0 = f
            _walk_row(H, Hat, H2, w, k, j0, Wa, T, split, prize)  # (the join at w itself: no first vertex)
    return H, K


@njit(cache=True, nogil=True)
def _join_at(H, hK, delta, x, s, half, L1):
    """:func:`_join_table`'s bound for a backward label at ``x`` with memory state ``s`` and length ``L1`` (may be
    ``-inf``: no join); ``inf`` without the table."""
    if hK >= 0:
        k = min(hK, int(np.floor((half - L1) / delta + _QPATH_EPS)))
        if k >= 0:
            return H[x, s, k]
        return -np.inf
    return np.inf


@njit(cache=True, nogil=True)
def _arc_bounds(F, G, cs, cc, ce, prize, budget, delta):
    """Reduced-cost fixing's bound of every arc: ``A[u, v]``, an upper bound on the prize of every route that takes
    the arc ``u -> v`` (``A[n, v]``: the arc from the start depot, ``A[u, n]``: to the end), from the walk tables of
    the graph (``F[v, k]``: after ``v`` to the end depot, :func:`_ngpath_table`) and of its reverse (``G[u, k]``:
    from the start depot to ``u``, before ``u``) over buckets of ``delta``: the best ``G[u, k1] + prize[u] + prize[v]
    + F[v, k2]`` with ``k2`` the most buckets the rest of the budget allows after a prefix of weight ``k1`` (a prefix
    of length ``a`` weighs at most ``a / delta + eps`` buckets, so ``a >= (k1 - eps) delta``); ``-inf`` where no
    route fits."""
    n = cs.shape[0]
    K = F.shape[1] - 1
    neg = -np.inf
    A = np.full((n + 1, n + 1), neg)
    for v in range(n):  # from the start depot (the rest after v: F), and to the end (the part before v: G)
        if cs[v] <= budget:
            f = F[v, min(K, int(np.floor((budget - cs[v]) / delta + _QPATH_EPS)))]
            if f > neg:
                A[n, v] = prize[v] + f
        if ce[v] <= budget:
            g = G[v, min(K, int(np.floor((budget - ce[v]) / delta + _QPATH_EPS)))]
            if g > neg:
                A[v, n] = prize[v] + g
    for u in range(n):
        for v in range(n):
            c = cc[u, v]
            if u == v or not c <= budget:
                continue
            best = neg
            for k1 in range(K + 1):
                g = G[u, k1]
                rest = budget - (k1 - _QPATH_EPS) * delta - c
                if rest < 0.0:
                    break
                if g == neg:
                    continue
                f = F[v, min(K, int(np.floor(rest / delta + _QPATH_EPS)))]
                if f > neg and g + f > best:
                    best = g + f
            if best > neg:
                A[u, v] = best + prize[u] + prize[v]
    return A


def arc_bounds(cs, cc, ce, prize, budget: float, buckets: int) -> np.ndarray | None:
    """:func:`_arc_bounds` of the graph ``cs, cc, ce`` (``inf``: no arc) with ``prize`` under ``budget``, from its
    ng-path tables over each vertex's :data:`NG_WALK` nearest (every elementary route is such a walk); None when
    the tables are off (no buckets, or arcs too short for them)."""
    from .labels import ng_bits

    n = cs.shape[0]
    stop = np.zeros(1, dtype=np.int64)
    full = ng_bits(np.ones((n, n), dtype=bool))  # every vertex in every neighbourhood: the nearest overall
    ccT = np.ascontiguousarray(cc.T)
    Fo, d1 = _ngpath_table(cc, ce, prize, budget, buckets, stop, _ng_nearest(cc, full, NG_WALK))
    Go, d2 = _ngpath_table(ccT, cs, prize, budget, buckets, stop, _ng_nearest(ccT, full, NG_WALK))
    if not d1 > 0.0 or d1 != d2:
        return None
    return _arc_bounds(Fo[:, 0, :], Go[:, 0, :], cs, cc, ce, prize, budget, d1)
