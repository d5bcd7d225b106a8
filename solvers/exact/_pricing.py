"""Pricing of the branch-and-price backend: an elementary orienteering problem on reduced prizes (numba).

One call prices one agent type on a *local* graph of ``n`` vertices (the type's candidate nodes):

- ``cs[v]``: cost start depot -> v, ``ce[v]``: cost v -> end depot, ``cc[u, v]``: cost u -> v; an arc that
  branching removed is ``inf`` (so is the diagonal). These are the instance's direct distances: no triangle
  inequality is assumed anywhere.
- ``sp[u, v]`` and ``tail[v]``: *lower bounds* on the length of any walk u ~> v and v ~> end (shortest paths
  of the full matrix); used only to prune and to declare nodes unreachable.
- ``prize[v]``: reward minus dual, any sign.
- ``budget``: the budget *relaxed* beyond the checker's tolerance (the caller adds a margin covering any
  difference between the checker's float summation and this code's left-to-right sums), so every route the
  checker accepts is generated or dominated here.

Labels ``(vertex, length, prize, U)`` grow from the start depot, where ``U`` holds the visited nodes plus
every node that can no longer be reached within the budget (Feillet et al. 2004). Label A dominates B at the
same vertex iff ``L_A <= L_B``, ``P_A >= P_B`` and ``U_A`` is a subset of ``U_B`` (float sums are monotone, so
every completion of B is a completion of A). A label is dropped when an upper bound on any of its completions,
``P + knapsack``, cannot beat ``thr`` (the fractional knapsack over unreached positive-prize nodes, each
weighing half its two cheapest arcs to distinct neighbours (:func:`_weights`), a lower bound on the length it
adds, with capacity
``budget - L - (min out-arc of the vertex + min in-arc of the end) / 2``), or, when smaller, ``P + F[v, k]``: the
best prize of a 2-cycle-free walk from the label's vertex to the end depot within the remaining length, from a
table over length buckets (:func:`_qpath_table`, ``qbuckets``; the knapsack is loose where the remaining budget
is short and the reachable prizes lie apart, the walk bound there). Both count every elementary completion, so
either bounds it; a relative margin of 1e-11 covers their other summation order.

**ng-route relaxation** (Baldacci, Mingozzi & Roberti 2011). ``ng[x]`` is a bitset over the local vertices,
holding ``x`` (its *neighbourhood*): a label extended to ``x`` keeps only the part of its set inside ``ng[x]``,
``U' = (U & ng[x]) | {x} | unreachable``, so it forgets the visits to vertices far from ``x`` and may visit them
again later. With every ``ng[x]`` full this is the elementary labelling above. Otherwise the search runs over a
superset of the elementary routes (the ng-routes): the sets are small, dominance prunes far more, and ``ub``
still bounds the best *elementary* route. The argument is the elementary one with "visited" replaced by
"remembered": every label admits, as a completion, any sequence of distinct vertices outside its ``U`` that
fits the budget (the mask never removes a vertex that such a completion could meet), dominance (``U_A`` within
``U_B``, or the skip rule) keeps a label admitting a completion at least as good, and the knapsack bound
counts exactly the vertices outside ``U``. Returned routes may repeat a vertex: the caller keeps only the
elementary ones as columns and grows the neighbourhoods on the cycles found (decremental state-space
relaxation), then prices again. :func:`ng_bits` packs a boolean neighbourhood matrix.

``stop`` is a one-element int64 array polled between labels: another thread sets it to end the search early
(the kernels release the GIL, so the caller's thread stays responsive to Ctrl-C and its clock).

The return value ``ub`` is a valid upper bound on the best route's prize whenever every successor was allowed
(``succ`` complete): ``max(thr, best found, the bounds of labels left unexpanded when the work limit hit)``.
With a reduced ``succ`` (the heuristic pricing) ``ub`` means nothing.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def ng_bits(mask: np.ndarray) -> np.ndarray:
    """``(n, W)`` uint64 bitsets of the rows of a boolean ``(n, n)`` matrix (bit ``j`` of row ``i`` is
    ``mask[i, j]``; ``W = max(1, ceil(n / 64))``), the ``ng`` argument of the kernels."""
    n = mask.shape[0]
    W = max(1, (n + 63) // 64)
    padded = np.zeros((n, 64 * W), dtype=bool)
    padded[:, : mask.shape[1]] = mask
    return np.ascontiguousarray(np.packbits(padded, axis=1, bitorder="little").view("<u8").astype(np.uint64))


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
#: Slack in the bucket arithmetic: arc weights are rounded down after subtracting it and a remaining length's
#: bucket rounded down after adding it, so float error in the divisions can only loosen the bound.
_QPATH_EPS = 1e-6


@njit(cache=True, nogil=True)
def _qpath_table(cc, ce, prize, budget, buckets, stop):
    """The q-path completion bound: ``F[v, k]``, an upper bound on the prize a walk from ``v`` to the end depot
    collects after ``v`` (vertices may repeat, but never ``u, w, u``: 2-cycle elimination) when its length is
    at most ``(k + eps) * delta``, and ``delta`` (``F`` is None-like and ``delta <= 0`` when the bound is off).

    Lengths are measured in buckets of ``delta = budget / buckets``: an arc weighs
    ``floor(c / delta - eps)`` (at most its length in buckets), and a walk of length ``<= r`` weighs at most
    ``floor(r / delta + eps)`` buckets, so every walk that fits is counted: a relaxation. Every elementary (and
    ng-) completion of a label is such a walk, so ``P + F[x, k]`` bounds it whatever the label's set ``U``. The
    bound needs every arc to weigh at least one bucket (a zero-weight cycle could be walked for ever); when the
    shortest arc is shorter than a bucket, ``delta`` shrinks to it, and below ``budget / (8 buckets)`` the bound
    is off. ``F[v, k]`` keeps the best value and the best over a different first vertex (``F2``), the standard
    2-cycle elimination of Christofides, Mingozzi & Toth (1981). The table costs ``O(K n^2)`` (seconds at a few
    hundred vertices): once ``stop[0]`` is set it is abandoned and the bound is off (no pruning, still valid),
    so a pricing call asked to stop returns within milliseconds."""
    n = ce.shape[0]
    off = (np.zeros((1, 1)), -1.0)
    if buckets <= 0 or n == 0 or not budget > 0.0:
        return off
    shortest = np.inf
    for v in range(n):
        for w in range(n):
            if v != w and cc[v, w] < shortest:
                shortest = cc[v, w]
    delta = budget / buckets
    if shortest < delta:
        delta = shortest
    if not delta >= budget / (8.0 * buckets) or not delta > 0.0:
        return off
    K = int(budget / delta + _QPATH_EPS)  # every remaining length's bucket is <= K (see the docstring)
    if K > 8 * buckets:
        return off
    big = K + 1
    W = np.empty((n, n), dtype=np.int64)
    for v in range(n):
        for w in range(n):
            c = cc[v, w]
            if v == w or not c < np.inf:
                W[v, w] = big
            else:
                W[v, w] = max(1, int(np.floor(c / delta - _QPATH_EPS)))
    wE = np.empty(n, dtype=np.int64)
    for v in range(n):
        wE[v] = max(0, int(np.floor(ce[v] / delta - _QPATH_EPS))) if ce[v] < np.inf else big
    neg = -np.inf
    F1 = np.full((n, K + 1), neg)
    F1at = np.full((n, K + 1), -1, dtype=np.int64)
    F2 = np.full((n, K + 1), neg)
    for k in range(K + 1):
        if stop[0] != 0:
            return off
        for v in range(n):
            b1 = 0.0 if wE[v] <= k else neg  # end the walk at v
            at = -2
            b2 = neg
            for u in range(n):
                w = W[v, u]
                if w > k:
                    continue
                r = k - w
                f = F1[u, r] if F1at[u, r] != v else F2[u, r]  # from u, not straight back to v
                if f == neg:
                    continue
                val = prize[u] + f
                if val > b1:
                    if at != u:
                        b2 = b1
                    b1 = val
                    at = u
                elif val > b2 and u != at:
                    b2 = val
            F1[v, k] = b1
            F1at[v, k] = at
            F2[v, k] = b2
    return F1, delta


_DEBRUIJN = 0x03F79D71B4CB0A89
_CTZ = np.zeros(64, dtype=np.int64)  # trailing-zero count of an isolated bit: _CTZ[(bit * _DEBRUIJN) >> 58]
for _b in range(64):
    _CTZ[(((1 << _b) * _DEBRUIJN) & 0xFFFFFFFFFFFFFFFF) >> 58] = _b
assert len(set(_CTZ.tolist())) == 64
_DEBRUIJN = np.uint64(_DEBRUIJN)


@njit(cache=True, nogil=True)
def _covers(Ua, Ub, W, skip, short_enough, slack, pos, ppos):
    """Whether label A (set ``Ua``) dominates B (set ``Ub``), given ``L_A <= L_B`` and ``P_A - P_B = slack >= 0``.

    Always when ``Ua`` is a subset of ``Ub``. With ``skip`` (metric matrix) also when the positive prizes of
    ``Ua \\ Ub`` sum to at most ``slack`` and ``short_enough`` (``L_A`` plus the skip margin is <= ``L_B``): B's
    completions, with those nodes skipped, are completions of A that are no longer and collect no less.
    """
    subset = True
    for w in range(W):
        if Ua[w] & ~Ub[w]:
            subset = False
            break
    if subset:
        return True
    if not skip or not short_enough:
        return False
    pen = 0.0
    for w in range(W):
        m = Ua[w] & ~Ub[w] & pos[w]
        while m:
            low = m & (~m + np.uint64(1))
            b = _CTZ[((low * _DEBRUIJN) >> np.uint64(58))]
            pen += ppos[w * 64 + b]
            if pen > slack:
                return False
            m ^= low
    return True


@njit(cache=True, nogil=True)
def _prize_bits(prize, n, W):
    """Bitset of the positive-prize vertices among ``0..n-1`` and their prizes by bit (for :func:`_covers`)."""
    one = np.uint64(1)
    pos = np.zeros(W, dtype=np.uint64)
    ppos = np.zeros(W * 64)
    for v in range(n):
        if prize[v] > 0.0:
            pos[v >> 6] |= one << np.uint64(v & 63)
            ppos[v] = prize[v]
    return pos, ppos


@njit(cache=True, nogil=True)
def _unreachable(Unew, x, L1, sp, tail, budget, n):
    """Add to ``Unew`` (which holds ``x``) every vertex that a label at ``x`` of length ``L1`` can no longer
    reach and still end within ``budget``."""
    one = np.uint64(1)
    for i in range(n):
        if not (Unew[i >> 6] >> np.uint64(i & 63)) & one:
            if not L1 + sp[x, i] + tail[i] <= budget:
                Unew[i >> 6] |= one << np.uint64(i & 63)


@njit(cache=True, nogil=True)
def _dominated(x, L1, P1, Unew, bucket, lnext, lL, lP, lU, lalive, W, skip, nskip, pos, ppos):
    """Dominance of a new label ``(x, L1, P1, Unew)`` against the labels stored at ``x``: the labels it
    dominates are unlinked from ``x``'s bucket and marked dead. Returns ``(dominated, work)``."""
    work = 0
    prev = -1
    e = bucket[x]
    while e >= 0:
        work += 1
        nxt = lnext[e]
        if lL[e] <= L1 and lP[e] >= P1:
            if _covers(lU[e], Unew, W, skip, lL[e] + nskip <= L1, lP[e] - P1, pos, ppos):
                return True, work
        if L1 <= lL[e] and P1 >= lP[e]:
            if _covers(Unew, lU[e], W, skip, L1 + nskip <= lL[e], P1 - lP[e], pos, ppos):
                lalive[e] = False
                if prev < 0:
                    bucket[x] = nxt
                else:
                    lnext[prev] = nxt
                e = nxt
                continue
        prev = e
        e = nxt
    return False, work


@njit(cache=True, nogil=True)
def _grow(lv, lL, lP, lB, lpar, lnext, lalive):
    """The label store's per-label arrays at twice their length."""
    cap = lv.shape[0]
    return (np.concatenate((lv, np.empty(cap, dtype=np.int32))), np.concatenate((lL, np.empty(cap))),
            np.concatenate((lP, np.empty(cap))), np.concatenate((lB, np.empty(cap))),
            np.concatenate((lpar, np.empty(cap, dtype=np.int32))),
            np.concatenate((lnext, np.empty(cap, dtype=np.int32))),
            np.concatenate((lalive, np.empty(cap, dtype=np.bool_))))


@njit(cache=True, nogil=True)
def _grow_sets(lU):
    """The label store's ``(cap, W)`` bitsets at twice the rows."""
    cap = lU.shape[0]
    lU2 = np.empty((2 * cap, lU.shape[1]), dtype=np.uint64)
    lU2[:cap] = lU
    return lU2


@njit(cache=True, nogil=True)
def _store(c, x, L1, P1, B1, parent, Unew, lv, lL, lP, lB, lpar, lalive, lU, lnext, bucket):
    """Write label ``c`` and link it at the head of ``x``'s bucket."""
    lv[c] = x
    lL[c] = L1
    lP[c] = P1
    lB[c] = B1
    lpar[c] = parent
    lalive[c] = True
    for w in range(Unew.shape[0]):
        lU[c, w] = Unew[w]
    lnext[c] = bucket[x]
    bucket[x] = c


@njit(cache=True, nogil=True)
def _depth(lpar, c):
    """The number of vertices on the path of label ``c`` (0 for ``c = -1``)."""
    depth = 0
    while c >= 0:
        depth += 1
        c = lpar[c]
    return depth


@njit(cache=True, nogil=True)
def _write_prefix(route, lv, lpar, c):
    """Write the path of label ``c`` (its vertices from the depot) at the start of ``route``; its length."""
    depth = _depth(lpar, c)
    pos = depth - 1
    while c >= 0:
        route[pos] = lv[c]
        pos -= 1
        c = lpar[c]
    return depth


@njit(cache=True, nogil=True)
def _best(kv, lo):
    """The largest of ``lo`` and the values ``kv``."""
    best = lo
    for q in range(kv.shape[0]):
        if kv[q] > best:
            best = kv[q]
    return best


@njit(cache=True, nogil=True)
def _assemble(kv, kf, kb, fv, fpar, bv, bpar, n):
    """The K best as ``(values, routes padded with -1, count)``: entry ``q`` joins forward label ``kf[q]``
    (its path from the start depot) and backward label ``kb[q]`` (its path back to the end depot); -1 = none."""
    K = kv.shape[0]
    width = n
    for q in range(K):
        if kv[q] != -np.inf:
            width = max(width, _depth(fpar, kf[q]) + _depth(bpar, kb[q]))
    routes = np.full((K, width), -1, dtype=np.int32)
    out_vals = np.full(K, -np.inf)
    m = 0
    for q in range(K):
        if kv[q] == -np.inf:
            continue
        pos = _write_prefix(routes[m], fv, fpar, kf[q])
        c = kb[q]
        while c >= 0:
            routes[m, pos] = bv[c]
            pos += 1
            c = bpar[c]
        out_vals[m] = kv[q]
        m += 1
    return out_vals, routes, m


@njit(cache=True, nogil=True)
def label_pricing(cs, cc, ce, sp, tail, prize, budget, thr, succ, nsucc, K, work_limit, max_labels, skip_delta,
                  ng, stop, qbuckets=QPATH_BUCKETS):
    """Best routes of prize > ``thr`` on the local graph; see the module docstring.

    Returns ``(vals (K,), routes (K, >= n) padded with -1, count, ub, work, complete, labels stored)``;
    ``complete`` is False when the work or label limit stopped the search (``ub`` still bounds every route).
    """
    n = cs.shape[0]
    vals = np.full(K, -np.inf)
    ends = np.full(K, -1, dtype=np.int32)
    unused = np.full(K, -1, dtype=np.int32)
    lv, _lL, _lP, lB, lpar, lalive, _lU, _lV, count, ptr, _kth, work, complete = _search(
        cs, cc, ce, sp, tail, prize, budget, np.inf, skip_delta, ng, vals, ends, unused, thr, False, work_limit,
        max_labels, stop, succ, nsucc, False, False, qbuckets)
    ub = _best(vals, thr)
    if not complete:
        for c in range(ptr, count):
            if lalive[c] and lB[c] > ub:
                ub = lB[c]
    out_vals, routes, m = _assemble(vals, ends, unused, lv, lpar, lv, lpar, n)
    return out_vals, routes, m, ub, work, complete, count


# --------------------------------------------------------------------------------------------- bidirectional


@njit(cache=True, nogil=True)
def _offer(kv, kf, kb, kth, val, f, b):
    """Put ``(val, forward label f, backward label b)`` among the K best; returns the new threshold."""
    K = kv.shape[0]
    worst = 0
    for q in range(1, K):
        if kv[q] < kv[worst]:
            worst = q
    kv[worst] = val
    kf[worst] = f
    kb[worst] = b
    mn = kv[0]
    for q in range(1, K):
        if kv[q] < mn:
            mn = kv[q]
    return max(kth, mn)


@njit(cache=True, nogil=True)
def _search(cs, cc, ce, sp, tail, prize, budget, half, skip_delta, ng, kv, kf, kb, kth0, backward, work_limit,
            max_labels, stop, succ, nsucc, full, track_v, qbuckets):
    """The labelling: labels of length <= ``half`` from the depot, each route closed at creation when it fits
    (entered into the K best ``kv``; ``backward``: as the backward label of the pair). The depot extends to every
    vertex; a label at ``v`` to every vertex when ``full``, else to ``succ[v, :nsucc]`` (the heuristic pricing).
    ``track_v``: keep each label's memory apart from ``U`` (the bidirectional join needs it). ``ng[x]``: the
    bitset of vertices that a label remembers across a visit to ``x`` (see the module docstring). Returns the
    label store, the threshold and whether the search finished."""
    n = cs.shape[0]
    W = max(1, (n + 63) // 64)
    one = np.uint64(1)
    skip = skip_delta >= 0.0
    nskip = (n + 1) * max(skip_delta, 0.0)
    pos, ppos = _prize_bits(prize, n, W)
    weight, order, minout, minin_end = _weights(cs, cc, ce, prize)
    qF, qdelta = _qpath_table(cc, ce, prize, budget, qbuckets, stop)
    qK = qF.shape[1] - 1

    cap = 1024
    lv, lL, lP, lB = np.empty(cap, dtype=np.int32), np.empty(cap), np.empty(cap), np.empty(cap)
    lpar, lnext = np.empty(cap, dtype=np.int32), np.empty(cap, dtype=np.int32)
    lalive = np.empty(cap, dtype=np.bool_)
    lU = np.empty((cap, W), dtype=np.uint64)
    lV = np.empty((cap if track_v else 1, W), dtype=np.uint64)  # the visited nodes alone (U: unreachable too)
    bucket = np.full(n, -1, dtype=np.int32)
    count = 0
    kth = kth0
    work = 0
    complete = True
    Unew = np.empty(W, dtype=np.uint64)
    Vnew = np.empty(W, dtype=np.uint64)
    zeroW = np.zeros(W, dtype=np.uint64)
    ptr = -1
    while True:
        if ptr < 0:
            v0, L0, P0, U0, V0 = -1, 0.0, 0.0, zeroW, zeroW
        else:
            if ptr >= count:
                break
            if not lalive[ptr] or lB[ptr] <= kth:
                ptr += 1
                continue
            if work > work_limit or count >= max_labels or stop[0] != 0:
                complete = False
                break
            v0 = lv[ptr]
            L0 = lL[ptr]
            P0 = lP[ptr]
            U0 = lU[ptr]
            if track_v:
                V0 = lV[ptr]
        every = v0 < 0 or full
        for k in range(n if every else nsucc):
            x = k if every else succ[v0, k]
            if (U0[x >> 6] >> np.uint64(x & 63)) & one:
                continue
            L1 = cs[x] if v0 < 0 else L0 + cc[v0, x]
            work += 1
            if not L1 <= half or not L1 + tail[x] <= budget:
                continue
            P1 = P0 + prize[x]
            for w in range(W):
                Unew[w] = U0[w] & ng[x, w]
            Unew[x >> 6] |= one << np.uint64(x & 63)
            if track_v:
                for w in range(W):
                    Vnew[w] = V0[w] & ng[x, w]
                Vnew[x >> 6] |= one << np.uint64(x & 63)
            _unreachable(Unew, x, L1, sp, tail, budget, n)
            work += n // 8 + 1
            rest = _knap(order, prize, weight, Unew, budget - L1 - 0.5 * (minout[x] + minin_end))
            if qdelta > 0.0:
                kq = min(qK, int(np.floor((budget - L1) / qdelta + _QPATH_EPS)))
                if kq >= 0 and qF[x, kq] < rest:
                    rest = max(qF[x, kq], 0.0)
            # the bounds sum prizes in another order than the labels do: a margin far above float error
            B1 = P1 + rest + 1e-11 * (abs(P1) + rest + 1.0)
            if B1 <= kth:
                continue
            dominated, dwork = _dominated(x, L1, P1, Unew, bucket, lnext, lL, lP, lU, lalive, W, skip, nskip,
                                          pos, ppos)
            work += dwork
            if dominated:
                continue
            if count >= cap:
                lv, lL, lP, lB, lpar, lnext, lalive = _grow(lv, lL, lP, lB, lpar, lnext, lalive)
                lU = _grow_sets(lU)
                if track_v:
                    lV = _grow_sets(lV)
                if ptr >= 0:
                    U0 = lU[ptr]
                    if track_v:
                        V0 = lV[ptr]
                cap = 2 * cap
            c = count
            count += 1
            _store(c, x, L1, P1, B1, ptr, Unew, lv, lL, lP, lB, lpar, lalive, lU, lnext, bucket)
            if track_v:
                for w in range(W):
                    lV[c, w] = Vnew[w]
            if P1 > kth and L1 + ce[x] <= budget:  # a closed route: the forward (or backward) half of a pair
                kth = _offer(kv, kf, kb, kth, P1, -1 if backward else c, c if backward else -1)
        ptr += 1
    return lv, lL, lP, lB, lpar, lalive, lU, lV, count, ptr, kth, work, complete


@njit(cache=True, nogil=True)
def _by_vertex(bv, bP, balive, bcount, n):
    """The live backward labels grouped by vertex, best prize first: ``(start (n+1,), labels, best prize per
    vertex)``; vertex ``v``'s labels are ``labels[start[v]:start[v + 1]]``."""
    bstart = np.zeros(n + 1, dtype=np.int64)
    for c in range(bcount):
        if balive[c]:
            bstart[bv[c] + 1] += 1
    for v in range(n):
        bstart[v + 1] += bstart[v]
    fill = bstart[:n].copy()
    blist = np.empty(bstart[n], dtype=np.int64)
    for c in range(bcount):
        if balive[c]:
            blist[fill[bv[c]]] = c
            fill[bv[c]] += 1
    bmax = np.full(n, -np.inf)
    for v in range(n):
        seg = blist[bstart[v]:bstart[v + 1]]
        if seg.shape[0]:
            o = np.argsort(-bP[seg])
            blist[bstart[v]:bstart[v + 1]] = seg[o]
            bmax[v] = bP[blist[bstart[v]]]
    return bstart, blist, bmax


@njit(cache=True, nogil=True)
def _join(fv, fL, fP, fB, falive, fU, fcount, bv, bL, bP, bV, balive, bcount, cc, budget, kv, kf, kb, kth, work,
          work_limit, stop):
    """Join every live forward label with the backward labels over each arc (disjoint visited sets, within
    ``budget``), entering the joins into the K best. Returns ``(kth, work, joined)``; ``joined`` is False when
    the work limit or ``stop`` ended the join early."""
    n = cc.shape[0]
    W = fU.shape[1]
    bstart, blist, bmax = _by_vertex(bv, bP, balive, bcount, n)
    for f in range(fcount):
        if not falive[f] or fB[f] <= kth:
            continue
        if work > work_limit or stop[0] != 0:
            return kth, work, False
        u = fv[f]
        Lf = fL[f]
        Pf = fP[f]
        for v in range(n):
            cuv = cc[u, v]
            if Pf + bmax[v] <= kth or not Lf + cuv <= budget:
                continue
            if (fU[f, v >> 6] >> np.uint64(v & 63)) & np.uint64(1):
                continue
            for q in range(bstart[v], bstart[v + 1]):
                b = blist[q]
                work += 1
                if Pf + bP[b] <= kth:
                    break
                if not Lf + cuv + bL[b] <= budget:
                    continue
                ok = True
                for w in range(W):
                    if fU[f, w] & bV[b, w]:
                        ok = False
                        break
                if ok:
                    kth = _offer(kv, kf, kb, kth, Pf + bP[b], f, b)
    return kth, work, True


@njit(cache=True, nogil=True)
def bidir_pricing(cs, cc, ce, sp, tail, head, prize, budget, thr, K, work_limit, max_labels, skip_delta, ng, stop,
                  qbuckets=QPATH_BUCKETS):
    """Exact pricing by bidirectional labelling (forward and backward labels up to half the budget, then
    joined over every arc); the same contract as :func:`label_pricing` with every successor allowed.

    Every route of length <= ``budget`` splits at its arc ``(u, v)`` where the forward length first exceeds
    ``budget / 2``: the prefix up to ``u`` is a forward label of length <= budget/2, the suffix from ``v`` a
    backward one shorter than budget/2 (or the route is closed by one side alone). Dominance on either side
    keeps a label whose join is at least as good: a dominating prefix's set ``U`` is within the dominated
    one's, so it meets the suffix's visited nodes no more than the dominated prefix did.
    """
    n = cs.shape[0]
    kv = np.full(K, -np.inf)
    kf = np.full(K, -1, dtype=np.int32)
    kb = np.full(K, -1, dtype=np.int32)
    half_f = 0.5 * budget
    half_b = 0.5 * budget * (1.0 + 1e-12) + 1e-300
    wl = work_limit // 3
    every = np.zeros((1, 1), dtype=np.int64)  # no successor lists: every vertex follows every vertex
    fv, fL, fP, fB, fpar, falive, fU, _fV, fcount, _fptr, kth, wf, cf = _search(
        cs, cc, ce, sp, tail, prize, budget, half_f, skip_delta, ng, kv, kf, kb, thr, False, wl, max_labels // 2,
        stop, every, n, True, True, qbuckets)
    ccT = np.ascontiguousarray(cc.T)
    spT = np.ascontiguousarray(sp.T)
    bv, bL, bP, bB, bpar, balive, _bU, bV, bcount, _bptr, kth, wb, cb = _search(
        ce, ccT, cs, spT, head, prize, budget, half_b, skip_delta, ng, kv, kf, kb, kth, True, work_limit - wf - wl,
        max_labels // 2, stop, every, n, True, True, qbuckets)
    work = wf + wb
    complete = cf and cb
    joined = False
    if complete:
        kth, work, joined = _join(fv, fL, fP, fB, falive, fU, fcount, bv, bL, bP, bV, balive, bcount, cc, budget,
                                  kv, kf, kb, kth, work, work_limit, stop)
    ub = _best(kv, thr)
    if not joined:
        complete = False
        for f in range(fcount):
            if falive[f] and fB[f] > ub:
                ub = fB[f]
        for c in range(bcount):  # a route closed by the backward side alone
            if balive[c] and bB[c] > ub:
                ub = bB[c]
    out_vals, routes, m = _assemble(kv, kf, kb, fv, fpar, bv, bpar, n)
    return out_vals, routes, m, ub, work, complete, fcount + bcount
